"""gendgrl: generalization in offline reinforcement learning (Procgen and WebShop)."""

__version__ = "0.1.0"
