# @package _global_
# What env=webshop changes in other groups (train.yaml composes this after callbacks and protocol):
# validation rollouts on goals instead of levels, and gen_dgrl's 32-step gradient accumulation.
# `callbacks.webshop_evaluation.every_n_epochs=N` evaluates every N epochs; the best checkpoint and early
# stopping follow it (conf/callbacks/default.yaml: only evaluation epochs are read, patience counts
# evaluations), as on Procgen.
callbacks:
  online_evaluation: null   # Procgen's level rollouts
  webshop_evaluation:
    _target_: gendgrl.callbacks.webshop_eval.WebShopEvaluation
    env: ${env}
    split: val
    goals: ${env.val_goals}
    seed: ${seed}
    every_n_epochs: 1
    curve_path: ${paths.output_dir}/curve.json  # every evaluation: updates, score, held-out accuracy
trainer:
  accumulate_grad_batches: 32  # the original steps the optimizer every 32 batches of 1
final_eval:
  splits: [train, test]        # the paper reports train [1500, 2000) and test [0, 500)
