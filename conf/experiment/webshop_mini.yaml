# @package _global_
# The WebShop study at CPU scale: BC, BCQ and CQL on 80 page-reading demonstrations with human-like noise
# (conf/dataset/webshop_mini.yaml), on the default generated shop, 3 seeds; score and success rate on test
# goals and train_eval goals. docs/results/webshop_mini/ was made on the scripted expert's 80 episodes
# (add dataset=webshop_mini_expert to reproduce it).
#   python train.py -m experiment=webshop_mini hydra/launcher=local
#   gendgrl-report multirun/train/<date>     # results: docs/results/webshop_mini/ (BC below random, BCQ and CQL 0)
# Scaled from the paper's WebShop setup (every other value is the paper's table: lr 5e-5, AdamW, linear decay,
# BCQ threshold 0.5 / target every 100 updates, CQL alpha 7 / target every 1000 updates, tau 0.005):
# - encoder: the first 2 of MiniLM-L6's 6 pretrained layers (a third of the transformer's cost per token);
# - updates of 8 transitions (a batch of 8, no accumulation) instead of 32 (a batch of 1, 32 accumulated),
#   so the small dataset gives 4x as many updates per epoch;
# - 4 epochs for every algorithm (the paper: BC 10, BCQ and CQL 15); validation on the first 30 validation
#   goals after every epoch (best checkpoint by validation score).
defaults:
  - override /env: webshop
  - override /dataset: webshop_mini
algo:
  batch_size: 8
  epochs: 4
  webshop_module:
    encoder_layers: 2
trainer:
  accumulate_grad_batches: 1
env:
  val_goals: 30
threads: 1
report:
  experiment: webshop_mini
hydra:
  sweeper:
    params:
      algo: bc,bcq,cql
      seed: 0,1,2
