defaults:
  - default
accelerator: gpu
devices: 1
# precision stays ${algo.precision}: `auto` gives bf16-mixed only to algorithms validated in bf16
# (bf16-rounded Q-values change the greedy action), 32-true to the others
