# 80 episodes of the omniscient scripted expert with human-calibrated noise on training goals (the
# webshop_expert recipe, a fifth of its size): the data the committed docs/results/webshop_mini/ table was
# made with (experiment=webshop_mini dataset=webshop_mini_expert reproduces it), generated on first use.
defaults:
  - _webshop
  - /recipe@generate: webshop_expert
  - _self_
name: webshop_mini
generate:
  name: webshop_mini
  episodes: 80
