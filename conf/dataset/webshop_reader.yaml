# Demonstrations of the page-reading demonstrator with human-like noise on the training goals, generated on
# first use (conf/recipe/webshop_reader.yaml): the default stand-in for the human data. Its labels follow from
# what the page shows (<out>.recipe.json records the share of `next >` labels and a page-only matcher's
# agreement with them); dataset=webshop_expert is the omniscient expert's (an upper bound).
defaults:
  - _webshop
  - /recipe@generate: webshop_reader
  - _self_
name: webshop_reader
