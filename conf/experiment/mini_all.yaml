# @package _global_
# The paper's findings at CPU scale: one game (starpilot), the package's shipped behaviour policies, every
# algorithm x 3 data conditions x 3 seeds = 54 runs. On a shared 2-core CPU they took 12.0 h of run time
# (6.0 h at 2 at a time; about 4.8 h projected for a quiet one; over the 4 h aimed for): docs/results/mini/.
#   python train.py -m experiment=mini_all hydra/launcher=local     # the study; run it again to resume it
#   gendgrl-report multirun/mini --out docs/results/mini
#   python train.py experiment=mini_all mini_condition=levels10 algo=cql seed=1   # one cell
# Parts: experiment=mini_expert (F1, F4), mini_levels (F2), mini_single_level (F3): the same runs, in the
# same folders (a part already run is not run again by mini_all).
#
# Conditions (conf/mini_condition/, datasets collected on first use from src/gendgrl/assets/):
#   levels200      10,000 expert transitions from training levels [0, 200)   F1, F4, F2
#   levels10       10,000 expert transitions from training levels [0, 10)    F2
#   level40_mixed  10,000 transitions on level 40, half expert, half suboptimal F3
# Fixed before any result, to fit the CPU (the paper's values otherwise: networks, batch sizes, learning
# rates, CQL alpha, BCQ threshold, IQL expectile and temperature, the sequence models' context lengths):
# - 10,000 transitions per run (the paper: 1M, and 100k on a single level), drawn under the seed from the
#   collected episodes (at least 10,000: collection lets the running episodes end);
# - 3 epochs for every algorithm (the paper: up to 100-1000, with early stopping); the best of the 3 by
#   validation return is evaluated (early stopping's patience of 10 never triggers);
# - target networks copied as often per epoch as in the paper (conf/algo_dataset/*_procgen_mini_*.yaml);
# - validation on 20 episodes per epoch, final evaluation on 50 episodes per split (the paper: 100).
defaults:
  - override /mini_condition: levels200
env:
  game: starpilot
algo:
  epochs: 3
dataset:
  in_memory: true
callbacks:
  online_evaluation:
    episodes: 20
    num_envs: 20
final_eval:
  episodes: 50
  splits: [train, test]
trainer:
  log_every_n_steps: 10  # an epoch is 20-40 updates (Lightning's default of 50 would log none)
threads: 1
ckpt_path: last  # a finished run is kept, an interrupted one resumes from its last.ckpt
report:
  experiment: mini
hydra:
  sweep:
    dir: multirun/mini
    # no job number: the parts (mini_expert, ...) and a rerun of any of them find the same run folders
    subdir: ${env.game}/${dataset.name}/${algo.name}${oc.select:protocol.dir_suffix,""}${gendgrl_overrides:${hydra.overrides.task},${hydra.sweeper.params},study}/seed${seed}
  sweeper:
    params:
      mini_condition: levels200,levels10,level40_mixed
      algo: bc,bct,dt,bcq,cql,iql
      seed: 0,1,2
