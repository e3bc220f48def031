# Parallel runs on this machine (joblib processes), at most n_jobs at a time:
#   python train.py -m experiment=expert_1m env.game=miner hydra/launcher=local hydra.launcher.n_jobs=4
# Each job should use few threads: add threads=1 (or cores / n_jobs).
defaults:
  - joblib
n_jobs: 2
# joblib's default backend: one process per job (torch threads and signal handlers stay per job)
backend: loky
