"""gendgrl: generalization in offline reinforcement learning (Procgen and WebShop)."""

from omegaconf import OmegaConf

__version__ = "0.1.0"

# Config arithmetic for experiments (e.g. level ranges that follow the number of training levels).
OmegaConf.register_new_resolver("add", lambda *xs: sum(int(x) for x in xs), replace=True)
