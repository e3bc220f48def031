# 80 episodes of the page-reading demonstrator with human-like noise on training goals (the webshop_reader
# recipe, a fifth of its size): the data of experiment=webshop_mini, generated on first use. Its own name, so a
# cached file of the scripted expert's (dataset=webshop_mini_expert) is never read for it.
defaults:
  - _webshop
  - /recipe@generate: webshop_reader
  - _self_
name: webshop_mini_reader
generate:
  name: webshop_mini_reader
  episodes: 80
  validation_episodes: 20
