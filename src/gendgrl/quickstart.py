"""The generalization gap in minutes on a laptop: BC trained offline on few and on many training levels.

    make quickstart                        # = python -m gendgrl.quickstart
    python -m gendgrl.quickstart --levels 1 10 200 --transitions 4000 --epochs 10 --out quickstart
    python -m gendgrl.quickstart --checkpoint src/gendgrl/assets/ppo_coinrun.pt   # another game
    python -m gendgrl.quickstart --precision 32-true   # what a CPU without AMX / AVX512-BF16 gets from auto

The default takes 7.5 minutes of wall clock (13 of CPU time) on 2 quiet cores in fp32 (a CPU with AVX2 only,
where `precision: auto` resolves to 32-true), evaluation included (README, "Set-up"); bf16 on a CPU with AMX
is faster.

1. The behaviour policy: the small PPO checkpoint for starpilot shipped in `gendgrl/assets/` (trained on
   levels [0, 200) with this package's own command; see assets/README.md), or `--checkpoint` (a
   `python -m gendgrl.online.ppo` run's final.pt, or another shipped policy).
2. For each level count N of `--levels` (default 1 and 200): `--transitions` sampled-action transitions of
   the policy on training levels [0, N) (`python collect.py recipe=expert recipe.levels.stop=N`): about the
   same amount of data, from few or from many levels. With little data and 10 epochs BC fits its levels, so
   the run on one level shows how little of that fit carries to new ones (docs/quickstart.md: the settings
   tried).
3. BC trained offline on each through `gendgrl.train.train` for `--epochs` epochs (sampled actions), the
   final model evaluated on the training levels its data covers and on test levels [250, 2^31). No
   checkpoint is selected on validation levels: with 16 validation episodes the choice of a 23-update
   checkpoint made or broke the gap depending on the CPU's precision (docs/quickstart.md); the last model,
   as the official code scored, takes the selection out of the result.
4. A table of train return, test return and the generalization gap with 95% bootstrap intervals over
   episodes, beside the PPO policy and a random policy on the same training levels as each BC run, and a
   plot (`<out>/quickstart.png`); `<out>/quickstart.json` holds the numbers and every episode's return.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np

from gendgrl import ASSETS_DIR
from gendgrl.envs import procgen
from gendgrl.utils import recorded_path

ASSETS = Path(ASSETS_DIR)
CONF_DIR = Path(__file__).resolve().parents[2] / "conf"
QUICKSTART_GAME = "starpilot"  # dense rewards: tight intervals from 100 episodes (docs/quickstart.md)
TEST_LEVELS = procgen.LevelSplit("test", 250, None)


class QuickstartArgumentError(ValueError):
    """A bad quickstart argument, found before any work."""


def _errors() -> tuple[type[Exception], ...]:
    """What a bad argument raises (said in one line by main): ours, and the project's config errors."""
    from gendgrl.errors import ConfigError
    from gendgrl.hardware import HardwareConfigError
    from gendgrl.online.ppo import CheckpointError

    return QuickstartArgumentError, FileNotFoundError, CheckpointError, ConfigError, HardwareConfigError


def shipped_checkpoint(game: str = QUICKSTART_GAME) -> Path:
    """The behaviour policy shipped for `game` (assets/ppo_<game>.pt)."""
    path = ASSETS / f"ppo_{game}.pt"
    if not path.is_file():
        games = (p.stem.removeprefix("ppo_") for p in ASSETS.glob("ppo_*.pt"))
        shipped = ", ".join(sorted(g for g in games if "_" not in g)) or "none"  # not ppo_<game>_suboptimal
        raise FileNotFoundError(
            f"no behaviour policy shipped for {game!r} (shipped: {shipped}); pass --checkpoint (train one "
            f"with `python -m gendgrl.online.ppo env.game={game}`)"
        )
    return path


def _compose(config_name: str, overrides: list[str]):
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config_name=config_name, overrides=overrides)


def _episodes(returns: Any) -> np.ndarray:
    x = np.asarray(returns, dtype=float)
    if x.ndim != 1 or len(x) == 0 or not np.isfinite(x).all():
        raise ValueError(f"episode returns must be a non-empty list of finite numbers, got {returns!r:.80}")
    return x


def mean_interval(returns: Any, seed: int = 0, resamples: int = 2000) -> tuple[float, float, float]:
    """Mean and its 95% percentile-bootstrap interval over episodes."""
    from scipy.stats import bootstrap

    x = _episodes(returns)
    if len(x) < 2 or np.ptp(x) == 0:  # one episode, or every episode the same: the interval is the point
        return float(x.mean()), float(x.mean()), float(x.mean())
    ci = bootstrap((x,), np.mean, n_resamples=resamples, method="percentile", random_state=seed)
    return float(x.mean()), float(ci.confidence_interval.low), float(ci.confidence_interval.high)


def gap_interval(train: Any, test: Any, seed: int = 0, resamples: int = 2000) -> tuple[float, float, float]:
    """Train minus test mean return, with a 95% bootstrap interval (the two episode sets resampled apart)."""
    from scipy.stats import bootstrap

    a, b = _episodes(train), _episodes(test)
    gap = float(a.mean() - b.mean())
    if min(len(a), len(b)) < 2 or (np.ptp(a) == 0 and np.ptp(b) == 0):
        return gap, gap, gap
    ci = bootstrap(
        (a, b),
        lambda x, y, axis=-1: np.mean(x, axis=axis) - np.mean(y, axis=axis),
        n_resamples=resamples,
        method="percentile",
        paired=False,
        random_state=seed,
    )
    return gap, float(ci.confidence_interval.low), float(ci.confidence_interval.high)


# the PPO side (collection, the behaviour policy's evaluation) names precisions its own way
_PPO_PRECISION = {"auto": "auto", "32-true": "fp32", "bf16-mixed": "bf16"}


def _row(name: str, levels: int, train: Any, test: Any, seed: int) -> dict[str, Any]:
    return {
        "policy": name,
        "train_levels": levels,
        "train": mean_interval(train, seed),
        "test": mean_interval(test, seed + 1),
        "gap": gap_interval(train, test, seed + 2),
        "train_returns": [float(r) for r in train],
        "test_returns": [float(r) for r in test],
    }


def run(
    out: Path,
    checkpoint: Path | None = None,
    transitions: int = 2_000,
    epochs: int = 10,
    eval_episodes: int = 100,
    seed: int = 0,
    threads: int | None = None,
    precision: str = "auto",
    levels: tuple[int, ...] = (1, 200),
) -> dict[str, Any]:
    from gendgrl import hardware
    from gendgrl.collect import collect
    from gendgrl.online.ppo import load_checkpoint, load_policy
    from gendgrl.train import train

    started, cpu_started = time.time(), time.process_time()
    if precision not in _PPO_PRECISION:
        raise QuickstartArgumentError(
            f"unknown precision {precision!r}; choose one of {', '.join(_PPO_PRECISION)}"
        )
    for name, value in (("transitions", transitions), ("epochs", epochs), ("eval-episodes", eval_episodes)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise QuickstartArgumentError(f"--{name} {value}: must be an integer >= 1")
    levels = tuple(int(n) for n in levels)
    if not levels or any(not 1 <= n <= 200 for n in levels) or len(set(levels)) != len(levels):
        raise QuickstartArgumentError(
            f"--levels {' '.join(map(str, levels))}: give distinct level counts in [1, 200] (training levels "
            "are [0, N); validation starts at 200)"
        )
    checkpoint = Path(checkpoint) if checkpoint else shipped_checkpoint()
    meta = load_checkpoint(checkpoint)  # a bad checkpoint fails here, before any work
    game = meta["game"]
    bc_validated = bool(_compose("train", ["algo=bc"]).algo.bf16_validated)
    resolved = hardware.resolve_precision(precision, "cpu", bf16_validated=bc_validated)
    thread_choice = hardware.resolve_threads(threads)
    hardware.apply_threads(thread_choice)
    steps = 2 + 2 * len(levels)
    print(
        f"[0/{steps}] {hardware.cpu_info().summary()}: precision {resolved.resolved} ({resolved.reason}); "
        f"torch threads {thread_choice.resolved} ({thread_choice.reason})"
    )
    out = Path(out).resolve()
    print(
        f"[1/{steps}] behaviour policy: {recorded_path(checkpoint)} (PPO on {game}, {meta.get('env_steps')} "
        f"env steps, training-level score {meta.get('score', float('nan')):.2f})"
    )
    stage_seconds: dict[str, float] = {}
    runs: dict[int, dict[str, Any]] = {}
    seen: dict[int, list[int]] = {}
    rows: list[dict[str, Any]] = []
    step = 1
    for n in levels:
        step += 1
        mark = time.time()
        print(f"[{step}/{steps}] collecting {transitions} transitions on training levels [0, {n})")
        data_dir = out / f"levels{n}" / "data"
        collection = collect(
            _compose(
                "collect",
                [
                    "recipe=expert",
                    f"recipe.levels.stop={n}",
                    f"recipe.num_transitions={transitions}",
                    f"env.game={game}",
                    f"checkpoint={checkpoint}",
                    f"paths.data_dir={data_dir}",
                    f"paths.output_dir={out / f'levels{n}' / 'collect'}",
                    f"seed={seed}",
                    "overwrite=true",
                    "num_envs=32",
                    f"precision={_PPO_PRECISION[precision]}",
                ],
            )
        )
        stage_seconds[f"collect_levels{n}"] = time.time() - mark
        step += 1
        mark = time.time()
        print(f"[{step}/{steps}] training BC on {collection['transitions']} transitions from {_levels(n)}")
        overrides = [
            "algo=bc",
            "dataset=procgen_expert_1m",  # category 1M_E: the folder the expert recipe wrote
            f"env.game={game}",
            f"env.splits.train.stop={n}",
            f"paths.data_dir={data_dir}",
            f"paths.output_dir={out / f'levels{n}' / 'bc'}",
            f"seed={seed}",
            f"trainer.max_epochs={epochs}",
            # the final model, no selection on validation levels (the module docstring says why)
            "final_eval.checkpoint=last",
            "~callbacks.online_evaluation",
            "~callbacks.model_checkpoint",
            "~callbacks.early_stopping",
            f"final_eval.episodes={eval_episodes}",
            "final_eval.num_envs=32",
            "final_eval.splits=[train,test]",
            "dataset.in_memory=true",
            # sample from BC's softmax, as the official BC did: the behaviour policy is stochastic, and greedy
            # actions of its imitation score far below its return
            "algo.module.action_selection=sample",
            "++overwrite=true",  # `++`: add the key or override it
            f"algo.precision={precision}",
        ]
        if threads:  # else train() resolves the same default itself, and records why
            overrides.append(f"++threads={threads}")
        bc = train(_compose("train", overrides))
        stage_seconds[f"train_and_evaluate_bc_levels{n}"] = time.time() - mark
        runs[n] = {
            "dataset": {
                "episodes": collection["episodes"],
                "transitions": collection["transitions"],
                "mean_return": collection["mean_return"],
            },
            "results": recorded_path(out / f"levels{n}" / "bc" / "results.json"),
        }
        splits = bc["splits"]
        seen[n] = bc["evaluation"]["train_levels"]["levels"]  # the levels its data covers
        row = _row(f"BC, {_levels(n)}", n, splits["train"]["returns"], splits["test"]["returns"], seed)
        rows.append({**row, "train_levels_seen": len(seen[n])})

    mark = time.time()
    # the baselines on each BC run's training levels (those its data covers): a few levels can be easier or
    # harder than test levels for any policy; their rows show how much of BC's gap is the levels themselves
    behaviour = load_policy(checkpoint, game, precision=_PPO_PRECISION[precision], seed=seed)
    for name, policy in (("PPO behaviour (online)", behaviour), ("random policy", None)):
        policy = policy or procgen.RandomPolicy(seed)
        on_test = procgen.evaluate(policy, game, TEST_LEVELS, eval_episodes, num_envs=32, seed=seed + 1)
        for n in levels:
            split = procgen.LevelSplit("train", 0, n)
            on_train = procgen.evaluate(
                policy, game, split, eval_episodes, num_envs=32, seed=seed, level_pool=seen[n]
            )
            row = _row(name, n, on_train.returns, on_test.returns, seed)
            rows.append({**row, "train_levels_seen": len(seen[n])})
    stage_seconds["evaluate_baselines"] = time.time() - mark

    print(f"[{steps}/{steps}] results")
    summary = {
        "game": game,
        "seed": seed,
        "levels": list(levels),
        "checkpoint": recorded_path(checkpoint),
        "transitions_per_run": transitions,
        "epochs": epochs,
        "eval_episodes": eval_episodes,
        "runs": {str(n): r for n, r in runs.items()},
        "rows": rows,
        "seconds": time.time() - started,
        "stage_seconds": stage_seconds,
        # CPU time of this process: what the run costs on a busy machine, where wall time includes waiting
        "cpu_seconds": time.process_time() - cpu_started,
        "machine": hardware.machine_description(precision=resolved.resolved),
        "precision": resolved.to_dict(),
        "threads": thread_choice.to_dict(),
    }
    _print_table(game, rows)
    summary["plot"] = recorded_path(_plot(out / "quickstart.png", game, rows))
    from gendgrl.utils import atomic_write_json

    atomic_write_json(out / "quickstart.json", summary)
    few, most = rows[levels.index(min(levels))], rows[levels.index(max(levels))]
    if len(levels) == 1:  # nothing to compare with
        verdict = f"BC's gap from {_levels(levels[0])}: {_fmt(few['gap'])}"
    else:
        apart = few["gap"][1] > most["gap"][2]
        verdict = (
            f"BC's gap from {_levels(min(levels))}: {_fmt(few['gap'])}; from {_levels(max(levels))}: "
            f"{_fmt(most['gap'])} ({'intervals apart' if apart else 'intervals overlap'})"
        )
    print(
        f"{verdict}. plot: {summary['plot']}; total {summary['seconds'] / 60:.1f} min "
        f"({summary['cpu_seconds'] / 60:.1f} min of CPU time)"
    )
    return summary


def _levels(n: int) -> str:
    return "1 level" if n == 1 else f"{n} levels"


def _fmt(stat: tuple[float, float, float]) -> str:
    return f"{stat[0]:.2f} [{stat[1]:.2f}, {stat[2]:.2f}]"


def _print_table(game: str, rows: list[dict[str, Any]]) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(
        title=f"quickstart: {game}; train = the levels of [0, N) that BC's data covers, test = levels "
        "[250, 2^31); mean [95% bootstrap interval over episodes]"
    )
    for col in ("policy", "train levels", "train return", "test return", "gap (train - test)"):
        table.add_column(col)
    for row in rows:
        table.add_row(
            row["policy"],
            f"[0, {row['train_levels']}): {row['train_levels_seen']} seen",
            _fmt(row["train"]),
            _fmt(row["test"]),
            _fmt(row["gap"]),
        )
    console = Console()
    Console(width=max(console.width, 110)).print(table)  # one line per row, also in an 80-column log


def _bar_label(row: dict[str, Any]) -> str:
    """The text under a bar: the policy (its parenthesis on a line of its own), then its training levels."""
    name = row["policy"].split(",")[0].replace(" (", "\n(")
    return f"{name}\nlevels [0, {row['train_levels']})"


def _plot(path: Path, game: str, rows: list[dict[str, Any]]) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.arange(len(rows))
    fig, ax = plt.subplots(figsize=(7.5, 3.8))
    for offset, key, label in ((-0.2, "train", "training levels"), (0.2, "test", "test levels")):
        means = np.array([r[key][0] for r in rows])
        errors = np.array([[r[key][0] - r[key][1] for r in rows], [r[key][2] - r[key][0] for r in rows]])
        ax.bar(x + offset, means, 0.4, yerr=errors, capsize=3, label=label)
    for i, row in enumerate(rows):
        top = max(row["train"][2], row["test"][2])
        ax.annotate(f"gap {row['gap'][0]:.1f}", (i, top), textcoords="offset points", xytext=(0, 4),
                    ha="center", fontsize=8)  # fmt: skip
    ax.set_xticks(x, [_bar_label(r) for r in rows], fontsize=7)
    ax.set_ylim(top=1.25 * max(r[k][2] for r in rows for k in ("train", "test")))
    ax.set_ylabel("mean episode return (95% CI)")
    ax.set_title(f"{game}: BC's generalization gap from few and from many training levels")
    ax.legend(loc="upper right", fontsize=8, ncols=2)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m gendgrl.quickstart", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--out", default="outputs/quickstart", help="folder for data, runs, table and plot")
    parser.add_argument("--checkpoint", default=None, help="behaviour policy (default: the shipped one)")
    parser.add_argument(
        "--transitions",
        type=int,
        default=2_000,
        help="dataset size, at least (the 32 running episodes then finish: ~6k on starpilot)",
    )
    parser.add_argument("--epochs", type=int, default=10, help="BC epochs (the final model is evaluated)")
    parser.add_argument(
        "--eval-episodes", type=int, default=100, help="episodes per split in the final table"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--levels",
        type=int,
        nargs="+",
        default=[1, 200],
        help="level counts N: one dataset and one BC run on training levels [0, N) each (the paper: 200)",
    )
    parser.add_argument(
        "--threads", type=int, default=None, help="torch threads (default: the CPUs this process may use)"
    )
    parser.add_argument(
        "--precision",
        default="auto",
        choices=sorted(_PPO_PRECISION),
        help="auto = bf16 only on a CPU with AMX / AVX512-BF16, else 32-true",
    )
    args = parser.parse_args(argv)
    try:
        run(
            Path(args.out),
            args.checkpoint,
            args.transitions,
            args.epochs,
            args.eval_episodes,
            seed=args.seed,
            levels=tuple(args.levels),
            threads=args.threads,
            precision=args.precision,
        )
    except _errors() as exc:  # what a bad argument raises: one line, not a traceback
        parser.exit(2, f"{parser.prog}: error: {exc}\n")


if __name__ == "__main__":
    main()
