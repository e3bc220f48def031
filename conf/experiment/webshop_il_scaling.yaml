# @package _global_
# Paper §"Generalization to New Instructions using Suboptimal Demonstrations in WebShop" (Figure
# "webshop_scaling"): BC, BCQ and CQL on IL-policy datasets of 100, 1k, 1.5k, 5k and 10k episodes, 3 seeds;
# BCQ/CQL take the table's IL values (conf/algo_dataset/{bcq,cql}_webshop_il_*.yaml). The datasets are
# generated on first use from the BC checkpoint at dataset.generate.checkpoint (conf/recipe/webshop_il_*.yaml).
#   python train.py env=webshop dataset=webshop_expert algo=bc      # the IL policy, then copy its best ckpt
#   python train.py -m experiment=webshop_il_scaling
defaults:
  - override /env: webshop
  - override /dataset: webshop_il_1000
report:
  experiment: webshop_il_scaling
  curve: webshop_dataset_size
  x: ${dataset.generate.episodes}
hydra:
  sweeper:
    params:
      dataset: webshop_il_100,webshop_il_1000,webshop_il_1500,webshop_il_5000,webshop_il_10000
      algo: bc,bcq,cql
      seed: 0,1,2
