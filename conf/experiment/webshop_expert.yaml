# @package _global_
# The human-demonstration experiment on what can run anywhere: the generated catalogue and the scripted
# expert's human-calibrated demonstrations (conf/dataset/webshop_expert.yaml) in place of the human data.
# Numbers are not comparable with the paper's (another catalogue, other demonstrators).
#   python train.py -m experiment=webshop_expert
defaults:
  - override /env: webshop
  - override /dataset: webshop_expert
report:
  experiment: webshop_expert
hydra:
  sweeper:
    params:
      algo: bc,bcq,cql
      seed: 0,1,2
