# A run folder is named by what the run is (no timestamp), so re-running the same command with
# ckpt_path=last resumes it. protocol=paper runs get their own folder (`<algo>-paper`, conf/protocol/).
run:
  dir: ${paths.log_dir}/${task_name}/${env.game}/${dataset.name}/${algo.name}${oc.select:protocol.dir_suffix,""}/seed${seed}
sweep:
  dir: multirun/${task_name}/${now:%Y-%m-%d_%H-%M-%S}
  # job number: stable for the same sweep command, so `ckpt_path=last` resumes each job of a requeued sweep
  subdir: ${env.game}/${dataset.name}/${algo.name}${oc.select:protocol.dir_suffix,""}/seed${seed}/job${hydra.job.num}
job:
  chdir: false
# a multirun prepares the stores its jobs read once, before it launches them (gendgrl/sweep_stores.py)
callbacks:
  prepare_stores:
    _target_: gendgrl.sweep_stores.PrepareStores
