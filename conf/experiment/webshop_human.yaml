# @package _global_
# Paper §"Generalization to New Instructions in WebShop" (Figure "Performance on WebShop"): BC, BCQ and CQL on
# the human demonstrations (train goals [1500, N)), 3 seeds; score and success rate on test [0, 500) and
# train [1500, 2000). Needs the real WebShop files and gen_dgrl's human_data_rewards.jsonl (see
# conf/dataset/webshop_human.yaml), and a GPU in practice (MiniLM costs seconds per step on a CPU).
#   python train.py -m experiment=webshop_human env.catalogue=<WebShop data folder> env.tag=real
#   gendgrl-report multirun/train/<date>
defaults:
  - override /env: webshop
  - override /dataset: webshop_human
report:
  experiment: webshop_human
hydra:
  sweeper:
    params:
      algo: bc,bcq,cql
      seed: 0,1,2
