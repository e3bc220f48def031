# python train.py algo=cql dataset=procgen_expert_1m env.game=miner
defaults:
  - _self_
  - env: procgen
  - dataset: procgen_expert_1m
  - algo: bc
  # per-(algorithm, dataset) values from the paper's hyperparameter table, e.g. algo_dataset/cql_procgen_mixed_1m.yaml
  - optional algo_dataset: ${algo}_${dataset}
  - trainer: default
  - logger: tensorboard
  - callbacks: default
  - paths: default
  - hydra: default
  - experiment: null
  - sweep: null
  - optional local: default

task_name: train
seed: 0
# torch intra-op threads (null = torch's default)
threads: null
# resume: `ckpt_path=last` continues the run in the same run folder from its last.ckpt; or a path to a .ckpt
ckpt_path: null
# final evaluation of the best (by val/return) checkpoint on train / val / test levels
final_eval:
  episodes: 100
  num_envs: 32
  splits: [train, val, test]
  checkpoint: best  # best | last (last = the official code's "final model")
