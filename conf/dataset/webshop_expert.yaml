# Demonstrations of the omniscient scripted expert with human-calibrated noise on the training goals, generated
# on first use (conf/recipe/webshop_expert.yaml). The expert knows the target and pages with `next >` until it
# shows, so about half its results-page labels are `next >` that no page-only policy can predict: an upper
# bound, not the default training data (that is dataset=webshop_reader).
defaults:
  - _webshop
  - /recipe@generate: webshop_expert
  - _self_
name: webshop_expert
