# python train.py algo=cql dataset=procgen_expert_1m env.game=miner
defaults:
  - _self_
  - env: procgen
  - dataset: procgen_expert_1m
  - algo: bc
  # per-(algorithm, env) values, e.g. algo_env/bc_webshop.yaml (the paper's WebShop table)
  - optional algo_env: ${algo}_${env}
  # per-(algorithm, dataset) values from the paper's hyperparameter table, e.g. algo_dataset/cql_procgen_mixed_1m.yaml
  - optional algo_dataset: ${algo}_${dataset}
  - trainer: default
  - logger: tensorboard
  - callbacks: default
  - paths: default
  - hydra: default
  # evaluation protocol: default (this project's) | paper (the official code's choices); docs/protocol.md
  - protocol: default
  - optional protocol_env: ${protocol}_${env}
  - optional protocol_algo: ${protocol}_${algo}
  # what an env changes in other groups, e.g. env_overrides/webshop.yaml (validation rollouts on goals)
  - optional env_overrides: ${env}
  - sweep: null
  # after sweep, so an experiment can pick a sweep (conf/experiment/hparams_*.yaml)
  - experiment: null
  - optional local: default

task_name: train
seed: 0
# torch intra-op threads (null = one per CPU this process may use: its affinity mask and cgroup quota)
threads: null
# resume: `ckpt_path=last` continues the run in the same run folder from its last.ckpt; or a path to a .ckpt
ckpt_path: null
# true: start this run folder again (its old checkpoints, TensorBoard events and results are removed)
overwrite: false
# signals that save a mid-epoch last.ckpt and stop the run with exit code 128+signum (callbacks/preemption.py)
preemption:
  signals: [SIGTERM, SIGUSR1]
# final evaluation of the best (by val/return) checkpoint on train / val / test levels
final_eval:
  episodes: 100
  num_envs: 32
  splits: [train, val, test]
  checkpoint: best  # best | last (last = the official code's "final model")
