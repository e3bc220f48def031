# Demonstrations of the scripted expert with human-calibrated noise on the training goals, generated on
# first use (conf/recipe/webshop_expert.yaml): the stand-in for the human data.
defaults:
  - _webshop
  - /recipe@generate: webshop_expert
  - _self_
name: webshop_expert
