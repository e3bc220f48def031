# A run folder is named by what the run is (no timestamp), so re-running the same command with
# ckpt_path=last resumes it.
run:
  dir: ${paths.log_dir}/${task_name}/${env.game}/${dataset.name}/${algo.name}/seed${seed}
sweep:
  dir: multirun/${task_name}/${now:%Y-%m-%d_%H-%M-%S}
  subdir: ${env.game}/${dataset.name}/${algo.name}/${hydra.job.override_dirname}/seed${seed}
job:
  chdir: false
  config:
    override_dirname:
      exclude_keys: [seed, env.game, algo, dataset, ckpt_path]
