# Behavioural cloning. Final Procgen settings (paper Table "hyperparameters used in Procgen experiments").
name: bc
batch_size: 256
epochs: 100
# bf16 autocast + channels-last: same loss and returns as fp32 in benchmarks/bench_train.py, faster on CPU
precision: bf16-mixed
module:
  _target_: gendgrl.algos.bc.BC
  num_actions: ${env.num_actions}
  hidden: 256
  lr: 5.0e-4
  action_selection: greedy  # greedy | sample | epsilon_greedy (the official code sampled BC: eval_eps 0.001)
  epsilon: 0.0
  scale_pixels: true        # false = the official 0..255 inputs
  channels_last: true
