# A run folder is named by what the run is (no timestamp), so re-running the same command with
# ckpt_path=last resumes it.
run:
  dir: ${paths.log_dir}/${task_name}/${env.game}/${dataset.name}/${algo.name}/seed${seed}
sweep:
  dir: multirun/${task_name}/${now:%Y-%m-%d_%H-%M-%S}
  # job number: stable for the same sweep command, so `ckpt_path=last` resumes each job of a requeued sweep
  subdir: ${env.game}/${dataset.name}/${algo.name}/seed${seed}/job${hydra.job.num}
job:
  chdir: false
