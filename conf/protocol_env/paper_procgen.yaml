# @package _global_
# protocol=paper on Procgen: the official offline training and evaluation scripts (docs/protocol.md).
final_eval:
  checkpoint: last            # the official evaluate_offline_agent.py scored final_model.pt (the last epoch)
  train_levels: split         # the official train env: all of [0, 200), whatever the data covered
eval_action_selection: algorithm  # each algorithm's own rule, on one level too (degenerate runs are flagged)
env:
  normalization: gen_dgrl     # the official utils/plot.py constants (jumper, leaper differ from Cobbe et al.)
  splits:
    test: {any_level: true}   # the official test env: procgen num_levels=0, any level (train/val included)
callbacks:
  online_evaluation:
    episodes: 10              # the official 10 validation episodes per evaluation
    num_envs: 10
    fixed_levels: false       # the official code drew new levels at every evaluation (ours: seeded per epoch)
  early_stopping:
    min_delta: 0.1            # the official EarlyStop(wait_epochs=10, min_delta=0.1): absolute, raw return
