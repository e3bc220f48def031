# 1,000 episodes of the page-reading demonstrator with human-like noise on training goals, and 40 on
# validation goals (held out: BC's val/accuracy_<kind>): the data of experiment=webshop_cpu, generated on
# first use (conf/recipe/webshop_reader.yaml, 2.5 times its default size).
defaults:
  - _webshop
  - /recipe@generate: webshop_reader
  - _self_
name: webshop_reader_1k
generate:
  name: webshop_reader_1k
  episodes: 1000
  validation_episodes: 40
