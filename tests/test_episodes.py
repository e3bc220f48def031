"""Episode files: the paper's naming, both containers (.npz, pickled-dict .npy), normalization, bad files."""

from __future__ import annotations

import numpy as np
import pytest

from gendgrl.data import episodes as ep
from gendgrl.data.episodes import (
    EpisodeFormatError,
    EpisodeName,
    EpisodeNameError,
    format_episode_name,
    load_episode,
    parse_episode_name,
    save_episode,
)


def _episode(t: int = 7, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    return {
        "observations": rng.integers(0, 256, size=(t + 1, 64, 64, 3), dtype=np.uint8),
        "actions": rng.integers(0, 15, size=t),
        "rewards": rng.random(t).astype(np.float32),
        "dones": np.arange(t) == t - 1,
    }


def _assert_canonical(loaded: dict, source: dict) -> None:
    t = len(source["actions"])
    assert loaded["observations"].dtype == np.uint8 and loaded["observations"].shape == (t + 1, 64, 64, 3)
    assert loaded["actions"].dtype == np.int64 and loaded["actions"].shape == (t,)
    assert loaded["rewards"].dtype == np.float32 and loaded["rewards"].shape == (t,)
    assert loaded["dones"].dtype == np.bool_ and loaded["dones"].shape == (t,)
    np.testing.assert_array_equal(loaded["observations"], source["observations"])
    np.testing.assert_array_equal(loaded["actions"], source["actions"])
    np.testing.assert_array_equal(loaded["rewards"], source["rewards"])
    np.testing.assert_array_equal(loaded["dones"], source["dones"])


def test_parse_the_papers_example_name():
    name = parse_episode_name("some/dir/20230329T092246_3161_1154_45_40.00.npz")
    assert name == EpisodeName("20230329T092246", 3161, 1154, 45, 40.0)
    assert parse_episode_name("20230329T092246_3161_1154_45_-1.50.npy").ret == -1.5
    assert parse_episode_name("20230329T092246_3161_1154_45_40.00").length == 1154  # no extension


def test_format_then_parse_round_trips():
    text = format_episode_name("20230329T092246", 3161, 1154, 45, 40.0)
    assert text == "20230329T092246_3161_1154_45_40.00.npz"
    assert format_episode_name("20230329T092246", 1, 2, 3, -0.0, fmt="npy").endswith("_0.00.npy")
    assert parse_episode_name(format_episode_name(None, 5, 10, 7, 2.345)).ret == pytest.approx(
        2.35, abs=0.006
    )


@pytest.mark.parametrize(
    "bad", ["episode.npz", "a_b_c_d_e.npz", "20230329T092246_1_x_3_4.00.npz", "2023_1_-5_3_4.0.npz"]
)
def test_unparsable_names_raise_with_the_name(bad):
    with pytest.raises(EpisodeNameError, match="naming") as info:
        parse_episode_name(bad)
    assert bad in str(info.value)


@pytest.mark.parametrize(
    "fmt, layout, dtype, compress",
    [
        ("npz", "chw", "float32", True),
        ("npz", "hwc", "uint8", False),
        ("npy", "hwc", "uint8", True),
        ("npy", "chw", "float32", True),
    ],
)
def test_save_then_load_round_trips(tmp_path, fmt, layout, dtype, compress):
    source = _episode()
    path = save_episode(
        tmp_path, **source, index=12, level=45, fmt=fmt, obs_layout=layout, obs_dtype=dtype, compress=compress
    )
    name = parse_episode_name(path)
    assert path.suffix == f".{fmt}"
    assert (name.index, name.length, name.level) == (12, 7, 45)
    assert name.ret == pytest.approx(float(source["rewards"].sum()), abs=0.005)
    _assert_canonical(load_episode(path), source)
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temporary file left behind


def test_save_writes_the_requested_layout_and_dtype(tmp_path):
    path = save_episode(tmp_path, **_episode(), index=0, level=0, obs_layout="chw", obs_dtype="float32")
    with np.load(path) as raw:
        assert raw["observations"].shape == (8, 3, 64, 64) and raw["observations"].dtype == np.float32
        assert raw["actions"].shape == (7, 1) and raw["dones"].dtype == np.float32


def test_loads_official_collector_npz(tmp_path):
    """Written the way the official collector does: float32 CHW frames, (T, 1) actions and rewards."""
    source = _episode(5)
    path = tmp_path / "20230329T092246_0_5_3_1.00.npz"
    np.savez_compressed(
        path,
        observations=source["observations"].transpose(0, 3, 1, 2).astype(np.float32),
        actions=source["actions"].reshape(-1, 1),
        rewards=source["rewards"].reshape(-1, 1),
        dones=source["dones"].astype(np.float32),
    )
    _assert_canonical(load_episode(path), source)


def test_loads_released_pickled_dict_npy(tmp_path):
    source = _episode(5)
    path = tmp_path / "20230329T092246_0_5_3_1.00.npy"
    np.save(path, {**source, "actions": source["actions"].reshape(-1, 1)}, allow_pickle=True)
    _assert_canonical(load_episode(path), source)
    with pytest.raises(EpisodeFormatError, match="allow_pickle=False"):
        load_episode(path, allow_pickle=False)


def test_truncated_file_raises_naming_it(tmp_path):
    path = save_episode(tmp_path, **_episode(), index=0, level=0)
    path.write_bytes(path.read_bytes()[:5000])
    with pytest.raises(EpisodeFormatError, match="truncated or corrupt") as info:
        load_episode(path)
    assert path.name in str(info.value)
    garbage = tmp_path / "20230329T092246_1_7_0_0.00.npy"
    garbage.write_bytes(b"not a numpy file at all")
    with pytest.raises(EpisodeFormatError, match="truncated or corrupt"):
        load_episode(garbage)


def test_wrong_contents_raise(tmp_path):
    source = _episode()
    with pytest.raises(EpisodeFormatError, match="T\\+1 frames"):
        ep.normalize_episode({**source, "observations": source["observations"][:-1]}, "x.npz")
    with pytest.raises(EpisodeFormatError, match="missing keys \\['dones'\\]"):
        ep.normalize_episode({k: v for k, v in source.items() if k != "dones"}, "x.npz")
    with pytest.raises(EpisodeFormatError, match="rewards has shape"):
        ep.normalize_episode({**source, "rewards": source["rewards"][:-1]}, "x.npz")
    with pytest.raises(EpisodeFormatError, match="normalized"):
        ep.normalize_episode({**source, "observations": source["observations"] / 255.0}, "x.npz")
    with pytest.raises(EpisodeFormatError, match="HWC"):
        ep.normalize_episode({**source, "observations": source["observations"][..., 0]}, "x.npz")


def test_failed_save_leaves_no_file(tmp_path, monkeypatch):
    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez_compressed", boom)
    with pytest.raises(OSError, match="disk full"):
        save_episode(tmp_path, **_episode(), index=0, level=0)
    assert list(tmp_path.iterdir()) == []
