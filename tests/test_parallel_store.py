"""Parallel first use: four processes (a sweep's jobs) build and open the same store at once and all end
with one correct store, as if it had been built once."""

from __future__ import annotations

import multiprocessing as mp
from pathlib import Path

import numpy as np

from gendgrl.data.convert import convert_episodes
from gendgrl.data.store import EpisodeStore
from gendgrl.data.synthetic import decode_frame, write_synthetic_episodes
from gendgrl.datasets import procgen_data

SYNTHETIC = {"num_episodes": 30, "levels": {"start": 0, "stop": 10}, "min_len": 30, "max_len": 60, "seed": 3}


def _first_use(root: str, barrier) -> tuple[int, int]:
    """What every job of a sweep does: build the DataModule and set it up (generate, convert, open)."""
    data = procgen_data(
        name="synthetic",
        store_dir=f"{root}/stores/bigfish",
        raw_dir=f"{root}/raw/bigfish",
        synthetic=SYNTHETIC,
    )
    barrier.wait()  # all four start together
    data.setup()
    return data.store.num_episodes, data.store.num_transitions


def _job(target, args, barrier, results, slot) -> None:
    try:
        results.put((slot, target(*args, barrier)))
    except BaseException as exc:  # reported to the test, not lost in a child's stderr
        results.put((slot, f"{type(exc).__name__}: {exc}"))


def _run_four(target, *args) -> list:
    ctx = mp.get_context("fork")  # the children only run numpy code
    barrier, results = ctx.Barrier(4), ctx.Queue()
    jobs = [ctx.Process(target=_job, args=(target, args, barrier, results, i)) for i in range(4)]
    for job in jobs:
        job.start()
    out = dict(results.get(timeout=300) for _ in jobs)
    for job in jobs:
        job.join(timeout=60)
        assert job.exitcode == 0
    return [out[i] for i in range(4)]


def test_four_processes_on_first_use_end_with_one_correct_store(tmp_path):
    results = _run_four(_first_use, str(tmp_path))
    reference_src = tmp_path / "reference" / "bigfish"
    write_synthetic_episodes(reference_src, **{**SYNTHETIC, "levels": range(10)})
    reference = convert_episodes(reference_src, tmp_path / "reference_store")

    store = EpisodeStore.open(tmp_path / "stores" / "bigfish")
    assert results == [(reference.num_episodes, reference.num_transitions)] * 4
    for name in ("frames", "actions", "rewards", "dones", "episode_ids", "timesteps"):
        np.testing.assert_array_equal(getattr(store, name), getattr(reference, name), err_msg=name)
    # every frame is the one its row says (no zero or foreign rows from an interleaved build)
    stamps = np.array([decode_frame(f) for f in store.frames[:: max(1, store.num_transitions // 200)]])
    rows = np.arange(0, store.num_transitions, max(1, store.num_transitions // 200))
    np.testing.assert_array_equal(stamps[:, 1], store.timesteps[rows])
    leftovers = sorted(p.name for p in (tmp_path / "stores").iterdir())
    assert leftovers == ["bigfish"], "no build folder or lock file is left behind"
    assert len(list((tmp_path / "raw" / "bigfish").iterdir())) == SYNTHETIC["num_episodes"]


def _convert(src: str, dst: str, barrier) -> int:
    barrier.wait()
    return convert_episodes(Path(src), Path(dst), exist_ok=True).num_transitions


def test_four_concurrent_converts_of_one_folder_publish_one_store(tmp_path):
    src = tmp_path / "raw" / "bigfish"
    write_synthetic_episodes(src, **{**SYNTHETIC, "levels": range(10)})
    counts = _run_four(_convert, str(src), str(tmp_path / "store"))
    store = EpisodeStore.open(tmp_path / "store")
    assert counts == [store.num_transitions] * 4
    assert store.num_episodes == SYNTHETIC["num_episodes"]
    assert int(np.count_nonzero(store.frames.reshape(store.num_transitions, -1).any(axis=1))) == len(
        store.frames
    )
