# 80 episodes of the scripted expert with human-calibrated noise on training goals (the webshop_expert recipe,
# a fifth of its size): the data of experiment=webshop_mini, generated on first use.
defaults:
  - _webshop
  - /recipe@generate: webshop_expert
  - _self_
name: webshop_mini
generate:
  name: webshop_mini
  episodes: 80
