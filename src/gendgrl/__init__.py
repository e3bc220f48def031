"""gendgrl: generalization in offline reinforcement learning (Procgen and WebShop)."""

import os
import sys

# OpenMP reads its wait policy once, when torch loads it, so this must come before any `import torch`:
# passive threads sleep at a barrier instead of spinning, which keeps a multi-thread train step from
# collapsing when another process takes a core (benchmarks/bench_threads.py). A user's own value wins.
TORCH_LOADED_BEFORE_GENDGRL = "torch" in sys.modules
if not TORCH_LOADED_BEFORE_GENDGRL:
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from omegaconf import OmegaConf  # noqa: E402

from gendgrl import quiet  # noqa: E402

__version__ = "0.1.0"

# Config arithmetic for experiments (e.g. level ranges that follow the number of training levels).
OmegaConf.register_new_resolver("add", lambda *xs: sum(int(x) for x in xs), replace=True)


# the shipped behaviour policies, ppo_<game>[_<kind>].pt (assets/README.md)
ASSETS_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "assets")


def shipped_policy(game: str, kind: str = "") -> str:
    """The behaviour policy shipped for `game` (`gendgrl/assets/ppo_<game>[_<kind>].pt`), as
    `${shipped_policy:${env.game}}` or `${shipped_policy:${env.game},suboptimal}` in configs; relative to the
    working directory when inside it, so saved configs name no machine's paths. A missing one is reported by
    whoever reads it (the dataset lists the shipped policies)."""
    from pathlib import Path

    path = Path(ASSETS_DIR).resolve() / f"ppo_{game}{'_' + kind if kind else ''}.pt"
    try:
        return str(path.relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


OmegaConf.register_new_resolver("shipped_policy", shipped_policy, replace=True)

# Third-party notices a user cannot act on (Lightning's litlogger tip and SLURM hint, a deprecation inside
# Lightning): filtered by their exact message and logger/module, nothing else (gendgrl.quiet).
quiet.install()
