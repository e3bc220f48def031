# Order matters: online evaluation logs val/return, then checkpointing and early stopping read it.
# `callbacks.online_evaluation.every_n_epochs=N` evaluates every N epochs; the best-checkpoint and
# early-stopping callbacks follow it, so early-stopping patience counts evaluations (on env=webshop:
# `callbacks.webshop_evaluation.every_n_epochs`, conf/env_overrides/webshop.yaml).
online_evaluation:
  _target_: gendgrl.callbacks.online_eval.OnlineEvaluation
  game: ${env.game}
  split: ${env.splits.val}
  episodes: 50
  num_envs: 16
  seed: ${seed}
  every_n_epochs: 1
  distribution_mode: ${env.distribution_mode}
  normalization: ${env.normalization}
  max_episode_steps: ${env.max_episode_steps}
  curve_path: ${paths.output_dir}/curve.json  # every evaluation: updates, time, returns (the learning curve)
model_checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: "epoch{epoch:03d}"
  auto_insert_metric_name: false
  monitor: val/return
  mode: max
  save_top_k: 1
  save_last: false  # Lightning only refreshes last.ckpt when a best one is saved; see last_checkpoint
  save_on_train_epoch_end: true
  every_n_epochs: ${oc.select:callbacks.online_evaluation.every_n_epochs,${oc.select:callbacks.webshop_evaluation.every_n_epochs,1}}  # only epochs that evaluated (Procgen's or WebShop's evaluation)
# last.ckpt after every epoch: what `ckpt_path=last` resumes from
last_checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: last
  monitor: null
  save_top_k: 1
  every_n_epochs: 1
  save_on_train_epoch_end: true
  enable_version_counter: false
early_stopping:
  _target_: gendgrl.callbacks.online_eval.EvaluationEarlyStopping
  every_n_epochs: ${oc.select:callbacks.online_evaluation.every_n_epochs,${oc.select:callbacks.webshop_evaluation.every_n_epochs,1}}  # checked at evaluations only
  monitor: val/return
  mode: max
  patience: 10  # the paper's rule: stop when validation return has not improved for 10 evaluations
  min_delta: 0.0  # protocol=paper: the official absolute 0.1 in raw return (docs/protocol.md)
  check_on_train_epoch_end: true
  strict: true
learning_rate_monitor:
  _target_: lightning.pytorch.callbacks.LearningRateMonitor
  logging_interval: epoch
progress_bar:
  _target_: lightning.pytorch.callbacks.RichProgressBar
