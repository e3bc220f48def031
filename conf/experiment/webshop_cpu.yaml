# @package _global_
# WebShop at CPU scale (docs/results/webshop_cpu/README.md, its settings fixed before any run): BC, BCQ and
# CQL on 1,000 page-reading demonstrations (dataset=webshop_reader_1k) on the default generated shop, 600
# updates of 8 transitions, validation on the first 30 validation goals every 100 updates, the best
# checkpoint by validation score, then every test and train_eval goal.
#   phase 1, BC's learning rate on validation goals:
#     python train.py -m experiment=webshop_cpu algo=bc seed=0 algo.webshop_module.lr=5e-5,2e-4 hydra/launcher=local
#     python -m gendgrl.report.webshop_study multirun/webshop_cpu --select --out docs/results/webshop_cpu
#   phase 2, three seeds of each algorithm at the chosen rate (BC seed 0 is phase 1's run, found again):
#     python train.py -m experiment=webshop_cpu algo.webshop_module.lr=<chosen> hydra/launcher=local
#     python -m gendgrl.report.webshop_study multirun/webshop_cpu --out docs/results/webshop_cpu --copy-runs
defaults:
  - override /env: webshop
  - override /dataset: webshop_reader_1k
algo:
  batch_size: 8
  epochs: 6  # evaluations; x dataset.steps_per_epoch = 600 updates
  webshop_module:
    encoder_layers: 2  # MiniLM-L6's first 2 layers: a third of its cost per token
dataset:
  steps_per_epoch: 100  # updates between validation rollouts
trainer:
  accumulate_grad_batches: 1  # an update per batch of 8
env:
  val_goals: 30
callbacks:
  early_stopping: null  # every run trains its 600 updates; the best checkpoint is kept
threads: 1
ckpt_path: last  # a finished run is kept, an interrupted one resumes from its last.ckpt
report:
  experiment: webshop_cpu
hydra:
  sweep:
    dir: multirun/webshop_cpu
    subdir: ${algo.name}/lr${algo.webshop_module.lr}/seed${seed}
  sweeper:
    params:  # seed-major: a partly run study has every algorithm's first seed first
      seed: 0,1,2
      algo: bc,bcq,cql
