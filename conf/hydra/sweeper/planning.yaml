# Hydra's basic sweeper (the grid of hydra.sweeper.params and the command line), except that a dry run
# (hydra.launcher.dry_run=true) composes and validates one job per distinct swept value instead of every job
# (gendgrl.launchers.PlanningSweeper): a 480-run plan prints in seconds. Chosen in conf/hydra/default.yaml.
_target_: hydra_plugins.gendgrl_launchers.PlanningBasicSweeper
max_batch_size: null
params: null
