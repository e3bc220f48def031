"""Entry point: make a dataset from PPO checkpoints with a recipe, then build its store.

    python collect.py recipe=expert env.game=starpilot ppo_run=outputs/ppo/starpilot/levels0-200/seed0
    python collect.py recipe=mixed env.game=starpilot ppo_run=...           # half expert, half the ~50% one
    python collect.py recipe=level_40_expert env.game=starpilot checkpoint=path/to/final.pt
    python collect.py recipe=diversity recipe.num_train_levels=800 ppo_run=<PPO run trained on 800 levels>
    gendgrl-collect recipe=training_log recipe.num_transitions=1e6 ppo_run=...

A recipe (conf/recipe/*.yaml) names the levels, the size (`num_transitions`, or `episodes_per_level`) and its
sources: checkpoints and the share of the data each gives. A source's `checkpoint` is one of
  final         the run's final.pt (or the `checkpoint=` file): the expert
  closest:R     the scored checkpoint whose training-level score is closest to R x the final's score
  all           every scored checkpoint of the run, equal shares (episodes sampled across the whole PPO run)
  <path>        a checkpoint file
Episodes go to `out_dir` (default: where `conf/dataset/*` looks for the category), collected in a hidden side
folder and renamed into place when complete, so a killed collection leaves no part that reads as a dataset;
`<out_dir>.collection.json` next to it records the recipe, the checkpoints used, their scores and the data's
returns.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

import gendgrl
from gendgrl import config_schema, hardware
from gendgrl.envs import procgen
from gendgrl.errors import ConfigError
from gendgrl.online import ppo
from gendgrl.online.collect import collect_episodes
from gendgrl.runs import remove_unstarted_run_folder
from gendgrl.utils import atomic_write_json

log = logging.getLogger(__name__)
CONF_DIR = Path(__file__).resolve().parents[2] / "conf"
SELECTORS = ("final", "closest:<ratio>", "all", "<checkpoint file>")


class RecipeError(ConfigError):
    """A recipe or a source that cannot be collected from (one line, exit 2)."""


def _final_checkpoint(cfg: DictConfig) -> Path:
    if cfg.checkpoint:
        return Path(cfg.checkpoint)
    if cfg.ppo_run:
        return Path(cfg.ppo_run) / "final.pt"
    raise RecipeError(
        "no behaviour policy given: pass ppo_run=<PPO run folder> or checkpoint=<file> "
        "(train one with: python -m gendgrl.online.ppo env.game=<game>)"
    )


def resolve_sources(cfg: DictConfig) -> list[dict[str, Any]]:
    """Turn the recipe's sources into concrete checkpoint files with their shares, before any rollout."""
    recipe = cfg.recipe
    sources = list(recipe.sources)
    if not sources:
        raise RecipeError(f"recipe {recipe.name!r} has no sources")
    total = sum(float(s.fraction) for s in sources)
    if abs(total - 1.0) > 1e-6:
        raise RecipeError(f"recipe {recipe.name!r}: source fractions sum to {total}, not 1")
    resolved = []
    for source in sources:
        selector, fraction = str(source.checkpoint), float(source.fraction)
        if selector == "final":
            resolved.append({"selector": selector, "path": str(_final_checkpoint(cfg)), "fraction": fraction})
        elif selector.startswith("closest:") or selector == "all":
            if not cfg.ppo_run:
                raise RecipeError(
                    f"recipe {recipe.name!r} picks checkpoints by score ({selector!r}): "
                    "pass ppo_run=<PPO run folder>"
                )
            index = ppo.read_index(cfg.ppo_run)
            final = [e for e in index if e.get("final")]
            scored = [e for e in index if not e.get("final")]
            if selector == "all":
                chosen = scored + final
                resolved += [
                    {
                        "selector": selector,
                        "path": e["path"],
                        "fraction": fraction / len(chosen),
                        "score": e["score"],
                    }
                    for e in chosen
                ]
                continue
            if not final or not scored:
                raise RecipeError(
                    f"{cfg.ppo_run} needs a final.pt and at least one intermediate checkpoint for "
                    f"{selector!r} "
                    "(lower checkpoint.every_updates when training PPO)"
                )
            try:
                ratio = float(selector.split(":", 1)[1])
            except ValueError:
                raise RecipeError(
                    f"bad selector {selector!r}; write closest:<ratio>, e.g. closest:0.5"
                ) from None
            target = ratio * final[-1]["score"]
            best = min(scored, key=lambda e: abs(e["score"] - target))
            resolved.append(
                {
                    "selector": selector,
                    "path": best["path"],
                    "fraction": fraction,
                    "score": best["score"],
                    "target_score": target,
                    "final_score": final[-1]["score"],
                }
            )
        else:
            path = Path(selector)
            if not path.is_file():
                raise RecipeError(
                    f"source checkpoint {selector!r} is not a file; valid selectors: {', '.join(SELECTORS)}"
                )
            resolved.append({"selector": "file", "path": str(path), "fraction": fraction})
    for source in resolved:  # refuse another game's or another architecture's checkpoint before collecting
        meta = ppo.load_checkpoint(source["path"], game=cfg.env.game)
        source["score"] = source.get("score", meta.get("score"))
        source["update"] = meta.get("update")
        source["env_steps"] = meta.get("env_steps")
        source["train_levels"] = meta.get("train_levels")
    return resolved


def diversity_split_overrides(num_train_levels: int, num_val_levels: int = 50) -> list[str]:
    """env.splits overrides for offline training on a diversity dataset: train [0, n), val [n, n+50),
    test [n+50, inf) (paper §4.4, whose test levels start at 250, 450, ..., 100050)."""
    n = num_train_levels
    return [
        f"env.splits.train.stop={n}",
        f"env.splits.val.start={n}",
        f"env.splits.val.stop={n + num_val_levels}",
        f"env.splits.test.start={n + num_val_levels}",
    ]


def manifest_path(out_dir: str | Path) -> Path:
    """`<category>/<game>.collection.json` for episodes in `<category>/<game>/`."""
    out_dir = Path(out_dir)
    return out_dir.parent / f"{out_dir.name}.collection.json"


def _check_episode_files_only(out_dir: Path) -> None:
    """overwrite=true replaces `out_dir`: only a folder of episode files may go."""
    from gendgrl.data.episodes import EPISODE_SUFFIXES

    others = [p.name for p in out_dir.iterdir() if p.suffix.lower() not in EPISODE_SUFFIXES]
    if others:
        raise RecipeError(
            f"{out_dir} holds files that are not episodes ({others[:3]}); choose another out_dir"
        )


def _side_folder(out_dir: Path) -> Path:
    return out_dir.parent / f".{out_dir.name}.collecting"


def _publish_episodes(work: Path, out_dir: Path) -> None:
    """The collected folder replaces `out_dir` by renames: a collection killed before this leaves the old
    folder (or none) and a side folder the next one removes, never a part that reads as the dataset."""
    import shutil

    old = out_dir.parent / f".{out_dir.name}.old"
    shutil.rmtree(old, ignore_errors=True)
    if out_dir.exists():
        out_dir.replace(old)
    work.replace(out_dir)
    shutil.rmtree(old, ignore_errors=True)


def _shares(total: int, fractions: list[float]) -> list[int]:
    """Split `total` by `fractions` into integers that add up to `total`."""
    shares = [int(total * f) for f in fractions]
    shares[-1] += total - sum(shares)
    return shares


def collect(cfg: DictConfig) -> dict[str, Any]:
    config_schema.check_values(cfg)  # every value's type and range, the levels: before any rollout
    recipe = cfg.recipe
    split = procgen.LevelSplit.from_config(dict(recipe.levels))
    if (recipe.num_transitions is None) == (recipe.episodes_per_level is None):
        raise RecipeError(f"recipe {recipe.name!r}: set exactly one of num_transitions or episodes_per_level")
    out_dir = Path(cfg.out_dir)
    if out_dir.is_dir() and any(out_dir.iterdir()):
        if not cfg.overwrite:
            raise RecipeError(
                f"{out_dir} already holds files; pass overwrite=true to replace them or set out_dir"
            )
        _check_episode_files_only(out_dir)  # replaced once the new collection is complete
    if cfg.build_store and Path(cfg.store_dir).exists() and not cfg.overwrite:
        raise RecipeError(
            f"store {cfg.store_dir} already exists; pass overwrite=true to rebuild it or set store_dir"
        )
    device = ppo.resolve_device(cfg)  # the policy's device, as train.py resolves its accelerator
    sources = resolve_sources(cfg)
    for source in sources:
        trained = source.get("train_levels")
        if trained and (trained["start"], trained["stop"]) != (split.start, split.stop):
            log.warning(
                "%s was trained on levels [%s, %s); collecting on %s",
                source["path"],
                trained["start"],
                trained["stop"],
                split,
            )

    if recipe.num_transitions is not None:
        sizes = _shares(int(float(recipe.num_transitions)), [s["fraction"] for s in sources])
        size_key = "num_transitions"
    else:
        sizes = [max(1, round(int(recipe.episodes_per_level) * s["fraction"])) for s in sources]
        size_key = "episodes_per_level"
    if cfg.get("threads"):
        import torch

        torch.set_num_threads(int(cfg.threads))
    import shutil

    work = _side_folder(out_dir)  # episodes are collected here and renamed into place when complete
    shutil.rmtree(work, ignore_errors=True)  # a killed collection's part
    next_index = 0
    for i, (source, size) in enumerate(zip(sources, sizes)):
        policy = ppo.load_policy(
            source["path"], cfg.env.game, cfg.action_selection, cfg.precision, cfg.seed + i, device.device
        )
        log.info("collecting %s=%d with %s (score %s)", size_key, size, source["path"], source.get("score"))
        stats = collect_episodes(
            policy,
            cfg.env.game,
            split,
            work,
            **{size_key: size},
            num_envs=cfg.num_envs,
            seed=cfg.seed * 1000 + i,
            start_index=next_index,
            distribution_mode=cfg.env.distribution_mode,
            fmt=cfg.format,
            obs_layout=cfg.obs_layout,
            obs_dtype=cfg.obs_dtype,
            compress=cfg.compress,
            finish_running=cfg.finish_running,
            progress=cfg.progress,
        )
        next_index += stats.episodes
        source.update(stats.summary())
        log.info(
            "  %d episodes, %d transitions, mean return %.2f",
            stats.episodes,
            stats.transitions,
            stats.mean_return,
        )

    episodes = sum(s["episodes"] for s in sources)
    transitions = sum(s["transitions"] for s in sources)
    mean_return = sum(s["mean_return"] * s["episodes"] for s in sources) / max(episodes, 1)
    manifest = {
        "package_version": gendgrl.__version__,
        "game": cfg.env.game,
        "distribution_mode": cfg.env.distribution_mode,
        "recipe": OmegaConf.to_container(recipe, resolve=True),
        "levels": split.to_config(),
        "sources": sources,
        "episodes": episodes,
        "transitions": transitions,
        "mean_return": mean_return,
        "seed": cfg.seed,
        "device": device.to_dict(),
    }
    # next to the episode folder, not in it: the folder holds episode files only, as in the release
    atomic_write_json(manifest_path(out_dir), manifest)
    _publish_episodes(work, out_dir)
    if cfg.paths.get("output_dir"):
        atomic_write_json(Path(cfg.paths.output_dir) / "collection.json", manifest)
    if cfg.build_store:
        from gendgrl.data.convert import convert_episodes

        convert_episodes(out_dir, Path(cfg.store_dir), overwrite=cfg.overwrite)
        manifest["store_dir"] = str(cfg.store_dir)
    log.info(
        "%s: %d episodes, %d transitions, mean return %.2f -> %s",
        recipe.name,
        episodes,
        transitions,
        mean_return,
        out_dir,
    )
    if recipe.get("num_train_levels"):
        log.info(
            "train offline on it with: %s", " ".join(diversity_split_overrides(int(recipe.num_train_levels)))
        )
    return manifest


def main() -> None:
    import hydra

    @hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="collect")
    def _main(cfg: DictConfig) -> None:
        try:
            collect(cfg)
        except (hardware.NoGpuError, ConfigError, ppo.CheckpointError) as exc:  # one line, no traceback
            log.error("%s: %s", type(exc).__name__, exc)
            remove_unstarted_run_folder(cfg)  # a refused command leaves no log folder behind
            raise SystemExit(2) from None

    _main()


if __name__ == "__main__":
    main()
