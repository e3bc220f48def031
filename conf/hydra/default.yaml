# the sweeper: Hydra's basic one, with a dry run that composes one job per swept value (sweeper/planning.yaml)
defaults:
  - override sweeper: planning

# A run folder is named by what the run is (no timestamp), so re-running the same command with
# ckpt_path=last resumes it: game, dataset, algorithm (or variant), protocol=paper runs as `<algo>-paper`
# (conf/protocol/), then the command's other overrides (`algo.module.alpha=8`; cut with a hash past 64
# characters; gendgrl/runs.py, overrides_dirname), then the seed. Runs that differ in a hyperparameter never
# share a folder.
run:
  dir: ${paths.log_dir}/${task_name}/${env.game}/${dataset.name}/${algo.name}${oc.select:protocol.dir_suffix,""}${gendgrl_overrides:${hydra.overrides.task},null,run}/seed${seed}
sweep:
  dir: multirun/${task_name}/${now:%Y-%m-%d_%H-%M-%S}
  # a job's folder names the values of the keys its experiment sweeps (hydra.sweeper.params, not the game
  # or seed), and its job number: stable for the same sweep command, so `ckpt_path=last` resumes each job
  # of a requeued sweep
  subdir: ${env.game}/${dataset.name}/${algo.name}${oc.select:protocol.dir_suffix,""}${gendgrl_overrides:${hydra.overrides.task},${hydra.sweeper.params},sweep}/seed${seed}/job${hydra.job.num}
job:
  chdir: false
# a multirun checks every value first (gendgrl/config_schema.py: one line, exit 2, dry runs included), then
# prepares the stores its jobs read once, before it launches them (gendgrl/sweep_stores.py)
callbacks:
  check_values:
    _target_: gendgrl.config_schema.CheckSweepValues
  prepare_stores:
    _target_: gendgrl.sweep_stores.PrepareStores
  # a local sweep's worker processes stop (saving last.ckpt) when the sweep's process is killed
  stop_with_the_sweep:
    _target_: gendgrl.sweep_workers.StopWithTheSweep
