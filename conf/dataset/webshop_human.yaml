# gen_dgrl's WebShop human demonstrations (human_data_rewards.jsonl: 452 episodes, 398 in the train goals),
# with WebShop's real catalogue. Neither can be shipped or downloaded here.
defaults:
  - _webshop
  - _self_
name: webshop_human
fetch_hint: >-
  download gen_dgrl's human_data_rewards.jsonl (its README's Google Drive link) and WebShop's data files
  (items_shuffle.json, items_ins_v2.json, items_human_ins.json); run with env.catalogue=<the data folder>
  env.tag=real and put the JSONL file at ${paths.data_dir}/webshop/real/webshop_human.jsonl.
  Without them, train on generated demonstrations: dataset=webshop_expert
