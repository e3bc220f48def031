"""gendgrl's Hydra launchers (conf/hydra/launcher/slurm*.yaml) and sweeper (conf/hydra/default.yaml). Hydra
accepts plugin classes only from the `hydra_plugins` namespace package; the behaviour lives in
gendgrl.launchers and gendgrl.sweep_plan."""

from hydra._internal.core_plugins import basic_sweeper
from hydra_plugins.hydra_submitit_launcher import submitit_launcher

from gendgrl.launchers import ClusterLauncher, PlanningSweeper


class SlurmLauncher(ClusterLauncher, submitit_launcher.SlurmLauncher):
    pass


class LocalLauncher(ClusterLauncher, submitit_launcher.LocalLauncher):
    pass


class PlanningBasicSweeper(PlanningSweeper, basic_sweeper.BasicSweeper):
    pass
