"""Does an algorithm learn the same in bf16 autocast as in fp32? The evidence behind each `bf16_validated`.

    python -m benchmarks.bench_precision [--quick] [algo ...]      # default: bc bcq cql iql bct dt

For each algorithm (its conf/algo network and loss, via Lightning, as `train.py` runs it): one initial
model, copied, trained twice on the same batches of real Procgen frames (bigfish, training levels; actions
from a deterministic labeller, rewards from the game), once in `32-true` and once in `bf16-mixed`. Recorded:
the two loss curves, the greedy actions of the two final models on the same frames (and their agreement
with the labeller), how often bf16 *inference* alone flips the argmax of one model's scores (Q-values and
logits stay fp32: `keep_scores_fp32`), and validation returns of both on the same levels.

Verdict (`bf16_matches_fp32`): final losses within 15% (or 0.02 absolute), labeller agreement within 0.05,
and bf16 inference flipping at most 5% of greedy actions. Returns are reported beside it but not gated:
a few short episodes cannot resolve small differences. The runs are short (minutes on a shared CPU), so a
pass is evidence for this data scale, not proof for a 1M-transition, 100-epoch run.
"""

from __future__ import annotations

import copy
import sys
import tempfile
import time
from pathlib import Path

import lightning as L
import numpy as np
import torch
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate

from benchmarks.bench_train import _labelled_store, _labeller
from benchmarks.timing_trainer import timing_trainer
from gendgrl import hardware
from gendgrl.data.modules import OfflineDataModule
from gendgrl.envs import procgen

CONF_DIR = Path(__file__).resolve().parents[1] / "conf"
ALGOS = ("bc", "bcq", "cql", "iql", "bct", "dt")
# batch sizes and context lengths smaller than the paper's, so every algorithm runs in a minute or two
SIZES = {"bc": 64, "bcq": 64, "cql": 64, "iql": 32, "bct": 16, "dt": 16}
CONTEXT_LEN = 10
LOSS_TOLERANCE, ABS_LOSS_TOLERANCE, AGREEMENT_TOLERANCE, MAX_FLIPS = 0.15, 0.02, 0.05, 0.05


class _Losses(L.Callback):
    """Records the loss of each batch and stops after `batches` (not optimizer steps: IQL takes 4 a batch)."""

    def __init__(self, batches: int):
        self.batches, self.losses = batches, []

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        loss = outputs["loss"] if isinstance(outputs, dict) else outputs
        self.losses.append(float(loss))
        if len(self.losses) >= self.batches:
            trainer.should_stop = True


def _module_config(algo: str):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        overrides = [f"algo={algo}", "dataset=synthetic"]
        if algo in ("bct", "dt"):
            overrides.append(f"algo.module.context_len={CONTEXT_LEN}")
        return compose(config_name="train", overrides=overrides).algo.module


def _fit(module, store_dir: Path, algo: str, precision: str, steps: int) -> list[float]:
    kind = type(module).batch_kind
    datamodule = OfflineDataModule(
        name="labelled",
        store_dir=str(store_dir),
        batch_size=SIZES[algo],
        batch_kind=kind,
        context_len=CONTEXT_LEN if kind == "windows" else None,
        seed=0,
    )
    datamodule.setup()
    if hasattr(module, "configure_from_data"):
        module.configure_from_data(datamodule)
    losses = _Losses(steps)
    trainer = timing_trainer(losses, precision)
    L.seed_everything(0, verbose=False)  # the same dropout masks in both precisions
    trainer.fit(module, datamodule=datamodule)
    return losses.losses


def _greedy(module, frames: np.ndarray, bf16: bool) -> np.ndarray:
    module.eval()
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
        scores = module.action_scores(module.preprocess(torch.as_tensor(frames)))
    assert scores.dtype == torch.float32, "scores must stay fp32 under autocast"
    return scores.argmax(-1).numpy()


def _tail(losses: list[float]) -> float:
    return float(np.mean(losses[-max(1, len(losses) // 5) :]))


def validate(algo: str, store_dir: Path, frames: np.ndarray, steps: int, episodes: int) -> dict:
    torch.manual_seed(0)
    initial = instantiate(_module_config(algo), _convert_="all")
    runs, models = {}, {}
    for precision in ("32-true", "bf16-mixed"):
        module = copy.deepcopy(initial)
        start = time.perf_counter()
        losses = _fit(module, store_dir, algo, precision, steps)
        seconds = time.perf_counter() - start
        result = procgen.evaluate(
            module,
            "bigfish",
            procgen.LevelSplit("val", 200, 250),
            episodes=episodes,
            num_envs=episodes,
            seed=0,
            max_episode_steps=150,
        )
        greedy = _greedy(module, frames, bf16=precision != "32-true")
        models[precision] = (module, greedy)
        runs[precision] = {
            "train_seconds": seconds,
            "losses": losses,
            "first_loss": float(np.mean(losses[:5])),
            "final_loss": _tail(losses),
            "label_agreement": float((greedy == _labeller(frames)).mean()),
            "val_return": result.mean,
            "val_returns": result.returns,
        }
    fp32, bf16 = runs["32-true"], runs["bf16-mixed"]
    fp32_model, fp32_greedy = models["32-true"]
    flips = float((_greedy(fp32_model, frames, bf16=True) != fp32_greedy).mean())
    loss_diff = abs(bf16["final_loss"] - fp32["final_loss"])
    checks = {
        "final_loss_close": loss_diff <= max(LOSS_TOLERANCE * abs(fp32["final_loss"]), ABS_LOSS_TOLERANCE),
        "label_agreement_close": abs(bf16["label_agreement"] - fp32["label_agreement"])
        <= AGREEMENT_TOLERANCE,
        "bf16_inference_flips_few": flips <= MAX_FLIPS,
    }
    summary = {
        "steps": steps,
        "batch_size": SIZES[algo],
        "final_loss_relative_difference": loss_diff / max(abs(fp32["final_loss"]), 1e-8),
        "greedy_agreement_between_models": float((models["bf16-mixed"][1] == fp32_greedy).mean()),
        "bf16_inference_argmax_flips": flips,
        "bf16_over_fp32_train_speed": fp32["train_seconds"] / bf16["train_seconds"],
        "checks": checks,
        "bf16_matches_fp32": all(checks.values()),
        "runs": runs,
    }
    print(
        f"  {algo}: loss fp32 {fp32['first_loss']:.3f}->{fp32['final_loss']:.3f}, "
        f"bf16 {bf16['first_loss']:.3f}->{bf16['final_loss']:.3f}; labeller agreement "
        f"{fp32['label_agreement']:.3f} / {bf16['label_agreement']:.3f}; flips {flips:.3f}; "
        f"val return {fp32['val_return']:.2f} / {bf16['val_return']:.2f}; "
        f"bf16 speed {summary['bf16_over_fp32_train_speed']:.2f}x -> "
        f"{'MATCHES' if summary['bf16_matches_fp32'] else 'DIFFERS'}",
        flush=True,
    )
    return summary


def main(quick: bool = False, algos: tuple[str, ...] = ALGOS, threads: int = 1) -> dict:
    torch.set_num_threads(threads)  # ratios and losses do not need more; the machine is shared
    steps, episodes, transitions = (10, 2, 1500) if quick else (120, 8, 4000)
    with tempfile.TemporaryDirectory() as tmp:
        store = _labelled_store(Path(tmp), transitions)
        frames = np.asarray(store.frames[-1000:])  # the labeller's actions on these are the target
        result = {
            "machine": hardware.machine_description(precision="32-true and bf16-mixed, side by side"),
            "data": {"game": "bigfish", "transitions": store.num_transitions, "labeller": "bench_train"},
            "algos": {algo: validate(algo, Path(tmp) / "store", frames, steps, episodes) for algo in algos},
        }
    verdicts = {a: r["bf16_matches_fp32"] for a, r in result["algos"].items()}
    print("bf16 matches fp32: " + ", ".join(f"{a} {'yes' if v else 'NO'}" for a, v in verdicts.items()))
    return result


if __name__ == "__main__":
    names = tuple(a for a in sys.argv[1:] if not a.startswith("--")) or ALGOS
    unknown = set(names) - set(ALGOS)
    if unknown:
        raise SystemExit(f"unknown algorithm(s) {sorted(unknown)}; choose from {', '.join(ALGOS)}")
    from gendgrl.utils import atomic_write_json

    out = main(quick="--quick" in sys.argv, algos=names)
    path = Path(__file__).parent / "results" / f"precision{'_quick' if '--quick' in sys.argv else ''}.json"
    if path.exists() and set(names) != set(ALGOS):  # a rerun of some algorithms keeps the others' entries
        import json

        out["algos"] = {**json.loads(path.read_text())["algos"], **out["algos"]}
    atomic_write_json(path, out)
