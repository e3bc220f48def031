# @package _global_
# What every part of the second mini-study shares (docs/results/mini2/README.md: fixed before any result).
# The parts: experiment=mini2_expert (F1, F4; F2's many-level point), mini2_levels (F2), mini2_single_level
# (F3). They write into the same folders, multirun/mini2/<dataset>/<algo>/seed<k>.
defaults:
  - override /mini_condition: mini2_levels200
env:
  game: starpilot
# updates per run = 100 x mini2.evaluations[algo family]: the learning-budget study's budgets
# (conf/experiment/budget.yaml, docs/results/budget/), within which every algorithm's curve flattened there
mini2:
  evaluations: {bc: 20, bct: 5, dt: 5, bcq: 15, cql: 15, iql: 10}
algo:
  epochs: ${mini2.evaluations.${algo.family}}
dataset:
  in_memory: true
  steps_per_epoch: 100  # updates between validations
callbacks:
  online_evaluation:
    episodes: 20
    num_envs: 20
  # early_stopping: the paper's rule (patience 10 evaluations), conf/callbacks/default.yaml
final_eval:
  episodes: 100
  splits: [train, test]
  train_levels: data  # "train" = the training levels the run's data covers (docs/protocol.md row 24)
  # each method's own rule decides (the paper's protocol); the same checkpoint is also played with every
  # method sampling from the softmax of its scores, and the verdicts under that one rule are reported beside
  also_action_selection: sample
trainer:
  log_every_n_steps: 10
threads: 1
ckpt_path: last  # a finished run is kept, an interrupted one resumes from its last.ckpt
report:
  experiment: mini2
hydra:
  sweep:
    dir: multirun/mini2
    subdir: ${dataset.name}/${algo.name}${oc.select:protocol.dir_suffix,""}${gendgrl_overrides:${hydra.overrides.task},${hydra.sweeper.params},study}/seed${seed}
