# @package _global_
# Learning budgets (docs/results/budget/): how many updates each algorithm needs before its validation return
# stops rising, on a development setting that no findings study uses. Starpilot, 10,000 expert transitions
# of the shipped PPO policy from levels [1000, 1200), validation on [1200, 1250): the mini-studies' data size
# and game on other levels. Each run evaluates every 50 updates (20 validation episodes, one seeded draw of
# levels for every evaluation) for a fixed number of updates, without early stopping, and writes its curve to
# <run>/curve.json. Every other setting is the paper's (conf/algo/), the target networks included (the
# official rule counted in updates: CQL and BCQ copy every 1000, IQL every 100).
#   python train.py -m experiment=budget hydra/launcher=local    # all 18 runs, 2 at a time; again = resume
#   python train.py experiment=budget algo=cql seed=1             # one run
#   python -m gendgrl.report.curves multirun/budget --out docs/results/budget --copy-runs   # figure, data, table
defaults:
  - override /dataset: procgen_budget
env:
  game: starpilot
  splits:
    train: {name: train, start: 1000, stop: 1200}
    val: {name: val, start: 1200, stop: 1250}
    test: {name: test, start: 1250, stop: null, any_level: false}
# updates per run = 50 x budget.evaluations[algo family], fixed before any curve was seen: the issue's
# measurements put sampled CQL and IQL at the data's return within 120-240 updates and greedy CQL still
# rising at 400, so each budget is several times that, as far as the CPU time per update allows
# (BC 2,000 updates; BCQ, CQL 1,500; IQL 1,000). BCT and DT: 500, cut from 1,500 once BCT's first
# evaluations measured 7.7 s per update (a batch is 512 windows of 30 frames, 60 times BC's 256 frames):
# 1,500 would take 3.2 hours per run. 500 updates are 25 passes over the data's windows.
budget:
  evaluations: {bc: 40, bct: 10, dt: 10, bcq: 30, cql: 30, iql: 20}
algo:
  epochs: ${budget.evaluations.${algo.family}}
dataset:
  in_memory: true
  steps_per_epoch: 50  # updates between evaluations
callbacks:
  early_stopping: null  # the curve runs its whole budget
  online_evaluation:
    episodes: 20
    num_envs: 20
final_eval:
  episodes: 20
  splits: [val]
trainer:
  log_every_n_steps: 10
threads: 1
ckpt_path: last  # a finished run is kept, an interrupted one resumes from its last.ckpt
hydra:
  sweep:
    dir: multirun/budget
    subdir: ${algo.name}/seed${seed}
  sweeper:
    params:  # seed-major: a partly run study has every algorithm's first seeds first
      seed: 0,1,2
      algo: bc,cql,iql,bcq,bct,dt
