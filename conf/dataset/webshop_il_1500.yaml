# 1500 episodes of the IL policy (conf/recipe/webshop_il_1500.yaml), generated on first use from the BC checkpoint
# at generate.checkpoint: python train.py env=webshop dataset=webshop_expert algo=bc, then copy its best
# checkpoint there (or pass dataset.generate.checkpoint=...).
defaults:
  - _webshop
  - /recipe@generate: webshop_il_1500
  - _self_
name: webshop_il_1500
