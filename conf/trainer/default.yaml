_target_: lightning.Trainer
accelerator: cpu
devices: 1
max_epochs: ${algo.epochs}
# per algorithm (algo.precision); `auto` is resolved from the hardware at start-up (gendgrl.hardware)
precision: ${algo.precision}
deterministic: false
log_every_n_steps: 50
num_sanity_val_steps: 0
limit_val_batches: 0
enable_progress_bar: true
default_root_dir: ${paths.output_dir}
