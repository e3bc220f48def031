# python train.py algo=cql dataset=procgen_expert_1m env.game=miner
defaults:
  - _self_
  # the algorithm's family: set by conf/algo/<base>.yaml (`override /algo_family...`), so a variant file
  # (`defaults: [cql, _self_]`, its own name) keeps the groups keyed by it below. Listed before algo: Hydra
  # reads algo's defaults (and that override) first.
  - algo_family: null
  # the algorithm with its per-(algorithm, env) values (algo_env/bc_webshop.yaml: the paper's WebShop
  # table), per-(algorithm, dataset) values (the paper's hyperparameter table, e.g.
  # algo_dataset/cql_procgen_mixed_1m.yaml) and protocol=paper choices (protocol_algo/), composed by
  # conf/algo/<algo>.yaml itself: a variant's own values come after them. Listed before env and dataset, so
  # their choices are known when Hydra reads it (its keys are algo.* only).
  - algo: bc
  - env: procgen
  - dataset: procgen_expert_1m
  - trainer: default
  - logger: tensorboard
  - callbacks: default
  - paths: default
  - hydra: default
  # evaluation protocol: default (this project's) | paper (the official code's choices); docs/protocol.md
  - protocol: default
  - optional protocol_env: ${protocol}_${env}
  # what a protocol changes in the dataset per algorithm (protocol_dataset/paper_bct.yaml: whole episodes)
  - optional protocol_dataset: ${protocol}_${algo_family}
  # what an env changes in other groups, e.g. env_overrides/webshop.yaml (validation rollouts on goals)
  - optional env_overrides: ${env}
  # a condition of the mini-study (conf/experiment/mini_all.yaml): its dataset and level splits
  - mini_condition: null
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
  # data = the "train" split draws from the training levels the data covers (recorded in results.json);
  # split = from all of env.splits.train, seen or not (the official code)
  train_levels: data
  # a second evaluation of the same checkpoint on the same splits and levels by one rule for every method
  # (greedy | sample | epsilon_greedy), recorded beside the first as results.json "also_evaluated": a
  # comparison of methods whose own rules differ can then also be read under one rule (docs/protocol.md)
  also_action_selection: null
# the action rule of every evaluation (validation and final; docs/protocol.md row 23): auto = each
# algorithm's own (algo.module.action_selection), except on data from one level, where every method samples
# from the softmax of its scores (a deterministic rule there replays one trajectory); algorithm | greedy |
# sample | epsilon_greedy = that rule for every method
eval_action_selection: auto
