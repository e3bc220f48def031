"""Issue 22's attack cases that were silent or circular; each test fails on the code before its fix.
(The download cases are in tests/test_download.py.)

- episode files: `dones` = 7.0 and fractional pixel values were accepted; the `.npz` and `.npy` of one
  episode were stored twice; a dangling symlink was skipped without a word; a file vanishing or a full disk
  mid-convert gave a bare errno line;
- stores: a zeroed `frames.npy` opened and `info` called it valid (no checksums);
- training: Ctrl-C exited 1 without last.ckpt; `ckpt_path=last` without a usable last.ckpt gave circular
  advice; `lr=-1`, `lr=1e38`, `env.max_episode_steps=0` failed after the run folder was written;
  `+algo.learning_rat=0.1` was ignored; a batch larger than the data was capped without a word;
- the report accepted `schema_version: 99` and NaN means.
"""

from __future__ import annotations

import errno
import json
import logging
import os
import shutil
import signal
from pathlib import Path

import lightning as L
import numpy as np
import pytest
from tiny_runs import tiny_config

import gendgrl.train as train_mod
from gendgrl.callbacks.preemption import Preempted
from gendgrl.data import cli
from gendgrl.data import convert as convert_mod
from gendgrl.data.convert import convert_episodes
from gendgrl.data.episodes import EpisodeFormatError, load_episode
from gendgrl.data.store import EpisodeStore, StoreError, verify_store
from gendgrl.data.synthetic import write_synthetic_episodes
from gendgrl.train import ConfigError, train

NAME = "20230101T000000_0_5_3_5.00"


def _episode(**override) -> dict:
    rng = np.random.default_rng(0)
    episode = {
        "observations": rng.integers(0, 256, (6, 64, 64, 3), dtype=np.uint8),
        "actions": rng.integers(0, 15, 5),
        "rewards": np.ones(5, np.float32),
        "dones": np.eye(5)[-1],
    }
    return episode | override


@pytest.fixture
def raw(tmp_path):
    src = tmp_path / "procgen" / "miner"
    write_synthetic_episodes(src, num_episodes=4, levels=3, min_len=3, max_len=5)
    return src


# ---------------------------------------------------------------------------------------------- episodes


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ({"dones": np.array([0, 0, 7.0, 0, 1])}, r"dones has 7.0 at step 2; a done flag is 0 or 1"),
        ({"dones": np.array([0, 0, np.nan, 0, 1])}, r"dones has nan at step 2"),
        (
            {"observations": np.full((6, 3, 64, 64), 12.5, np.float32)},
            r"fractional pixel values \(12.5 in frame 0\)",
        ),
        ({"observations": np.full((6, 64, 64, 3), 0.5, np.float32)}, "look normalized to"),
    ],
)
def test_bad_dones_and_fractional_pixels_are_refused(tmp_path, override, message):
    path = tmp_path / f"{NAME}.npz"
    np.savez(path, **_episode(**override))
    with pytest.raises(EpisodeFormatError, match=message) as err:
        load_episode(path)
    assert str(path) in str(err.value)
    # whole-number float pixels (the official collector's float32 frames) still load
    np.savez(path, **_episode(observations=np.full((6, 3, 64, 64), 12.0, np.float32)))
    assert load_episode(path)["observations"].max() == 12


def test_the_npz_and_npy_of_one_episode_are_stored_once_and_counted(raw, tmp_path, capsys):
    first = sorted(raw.glob("*.npz"))[0]
    episode = load_episode(first)
    np.save(raw / (first.stem + ".npy"), {k: episode[k] for k in episode}, allow_pickle=True)
    assert cli.main(["convert", str(raw), str(tmp_path / "store")]) == 0
    out = capsys.readouterr().out
    store = EpisodeStore.open(tmp_path / "store")
    assert store.num_episodes == 4  # not 5
    assert store.meta["num_skipped"] == 1
    assert f"{first.stem}.npy: the same episode as {first.name}" in out


def test_a_dangling_symlink_is_named_and_listed_when_skipped(raw, tmp_path, capsys):
    link = raw / f"{NAME}.npz"
    link.symlink_to(tmp_path / "gone.npz")
    assert cli.main(["convert", str(raw), str(tmp_path / "store")]) == 2
    err = capsys.readouterr().err
    assert f"{link}: a symbolic link to {tmp_path / 'gone.npz'}, which does not exist" in err
    assert "--skip-bad" in err
    assert cli.main(["convert", str(raw), str(tmp_path / "store"), "--skip-bad"]) == 0
    assert f"{link.name}: {link}: a symbolic link" in capsys.readouterr().out
    assert EpisodeStore.open(tmp_path / "store").meta["num_skipped"] == 1


def test_a_file_vanishing_mid_convert_is_one_line_with_the_path(raw, tmp_path):
    files = sorted(raw.iterdir())

    def delete_a_later_file(done, total):
        if done == 1:
            for f in files:
                f.unlink(missing_ok=f.name != files[-1].name)  # (the plan's order is not the listing's)
            files[:] = []

    with pytest.raises(StoreError, match=r"disappeared during the conversion .* Rerun the same command"):
        convert_episodes(raw, tmp_path / "store", progress=delete_a_later_file)
    assert not (tmp_path / "store").exists() and not (tmp_path / ".store.converting").exists()


def test_a_full_disk_mid_convert_names_the_folder_and_a_rerun_resumes(raw, tmp_path, monkeypatch):
    real_append = convert_mod._NpyAppender.append
    calls = {"frames": 0}

    def append(self, rows):
        if self.path.name == "frames.npy":
            calls["frames"] += 1
            if calls["frames"] == 3:
                raise OSError(errno.ENOSPC, "No space left on device")
        return real_append(self, rows)

    monkeypatch.setattr(convert_mod._NpyAppender, "append", append)
    store_dir = tmp_path / "store"
    with pytest.raises(StoreError) as err:
        convert_episodes(raw, store_dir, checkpoint_every=1)
    message = str(err.value)
    assert message.startswith(
        f"the disk is full (No space left on device) while writing the store {store_dir}"
    )
    assert "B are free" in message and "rerun the same command" in message
    assert (tmp_path / ".store.converting" / "progress.json").exists()  # kept for the rerun
    monkeypatch.setattr(convert_mod._NpyAppender, "append", real_append)
    store = convert_episodes(raw, store_dir, checkpoint_every=1)  # resumes after episode 2
    assert store.num_episodes == 4
    assert verify_store(store_dir)["files"] == 8  # the resumed checksums cover the rows from before


# ---------------------------------------------------------------------------------------------- checksums


def test_verify_names_a_zeroed_frames_file_and_the_rebuild(raw, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "250")  # info's table cells on one line
    store_dir = tmp_path / "store"
    convert_episodes(raw, store_dir)
    assert cli.main(["verify", str(store_dir)]) == 0
    assert "verified" in capsys.readouterr().out
    frames = np.load(store_dir / "frames.npy", mmap_mode="r+")
    frames[:] = 0  # the attack: zeroed in place, shapes and meta.json untouched
    frames.flush()
    del frames
    assert cli.main(["info", str(store_dir)]) == 0  # opening stays instant and says nothing of contents
    assert "check: --verify" in capsys.readouterr().out
    for command in (["verify", str(store_dir)], ["info", str(store_dir), "--verify"]):
        assert cli.main(command) == 2
        err = capsys.readouterr().err
        assert f"{store_dir}: frames.npy does not match the checksum recorded" in err
        assert f"gendgrl-dataset convert {raw} {store_dir} --overwrite" in err


def test_a_store_without_checksums_says_so(raw, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "250")
    store_dir = tmp_path / "store"
    convert_episodes(raw, store_dir)
    meta = json.loads((store_dir / "meta.json").read_text())
    del meta["checksums"]  # a store built before they were recorded
    (store_dir / "meta.json").write_text(json.dumps(meta))
    assert cli.main(["verify", str(store_dir)]) == 1
    assert "records no checksums (it was built before stores recorded them)" in capsys.readouterr().err
    assert cli.main(["info", str(store_dir)]) == 0
    assert "none (built before stores recorded them" in capsys.readouterr().out


# ---------------------------------------------------------------------------------------------- config values


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("algo.module.lr=-1", r"algo.module.lr=-1: must be a finite number in \(0, 1\] \(the learning rate"),
        ("algo.module.lr=1e38", r"algo.module.lr=1e\+38: must be a finite number in \(0, 1\]"),
        ("algo.module.lr=nan", r"algo.module.lr=nan: must be a finite number in \(0, 1\]"),
        ("env.max_episode_steps=0", r"env.max_episode_steps=0: must be an integer >= 1 .* or null"),
        ("+algo.learning_rat=0.1", r"algo.learning_rat: not a key of an algorithm's config .* algo.module"),
        ("+algo.module.learning_rat=0.1", r"algo.module.learning_rat: BC has no parameter 'learning_rat'"),
        (
            "+algo.module.hiden=64",
            r"BC has no parameter 'hiden' \(a typo\?\); did you mean algo.module.hidden\?",
        ),
    ],
)
def test_bad_config_values_fail_before_anything_is_written(tmp_path, override, message):
    with pytest.raises(ConfigError, match=message):
        train(tiny_config(tmp_path, override))
    assert sorted(os.listdir(tmp_path)) == []  # no run folder (config_resolved.yaml, tensorboard/), no data


def test_the_known_extension_points_are_accepted(tmp_path):
    from gendgrl.config_checks import check_config_values

    # a constructor parameter that conf/algo/dt.yaml does not set, and Hydra's own keys
    check_config_values(
        tiny_config(tmp_path, "algo=dt", "+algo.module.cnn_channels=[16,32,32]", "+algo.module._convert_=all")
    )
    check_config_values(tiny_config(tmp_path, "algo.module.lr=1", "env.max_episode_steps=null"))


def test_a_batch_larger_than_the_data_is_said(tmp_path, caplog):
    from hydra.utils import instantiate

    from gendgrl.config_checks import check_batch_size

    cfg = tiny_config(tmp_path, "algo.batch_size=100000000")
    datamodule = instantiate(cfg.dataset, batch_kind="transitions", _convert_="all")
    datamodule.setup()
    n = datamodule.selection.num_transitions
    with caplog.at_level(logging.WARNING, logger="gendgrl.config_checks"):
        check_batch_size(datamodule, cfg)
    assert f"the batch size 100000000 (algo.batch_size) is larger than the {n} transitions" in caplog.text
    assert f"algo.batch_size={n} or less" in caplog.text


# ---------------------------------------------------------------------------------------------- resume


@pytest.fixture(scope="module")
def one_epoch(tmp_path_factory):
    """A run after its first epoch (results.json removed: as if killed in the second): last.ckpt and the
    best checkpoint epoch000.ckpt."""
    root = tmp_path_factory.mktemp("one_epoch")
    train(tiny_config(root, "trainer.max_epochs=1"))
    (root / "run" / "results.json").unlink()
    assert sorted(p.name for p in (root / "run" / "checkpoints").iterdir()) == ["epoch000.ckpt", "last.ckpt"]
    return root


def _copy(one_epoch: Path, tmp_path: Path) -> Path:
    shutil.copytree(one_epoch / "run", tmp_path / "run")
    shutil.copytree(one_epoch / "data", tmp_path / "data")
    return tmp_path / "run" / "checkpoints"


def test_ckpt_path_last_without_last_ckpt_names_the_epoch_checkpoint(one_epoch, tmp_path):
    checkpoints = _copy(one_epoch, tmp_path)
    (checkpoints / "last.ckpt").unlink()
    with pytest.raises(ConfigError) as err:
        train(tiny_config(tmp_path, "trainer.max_epochs=2", "ckpt_path=last"))
    epoch_file = checkpoints / "epoch000.ckpt"
    assert (
        f"has no last.ckpt, but a checkpoint saved at epoch 0: resume from it with ckpt_path={epoch_file}"
        in str(err.value)
    )
    assert not (tmp_path / "run" / "results.json").exists()
    # the advice works
    results = train(tiny_config(tmp_path, "trainer.max_epochs=2", f"ckpt_path={epoch_file}"))
    assert results["epochs_trained"] == 2


def test_a_truncated_last_ckpt_names_the_file_to_use(one_epoch, tmp_path):
    checkpoints = _copy(one_epoch, tmp_path)
    last = checkpoints / "last.ckpt"
    last.write_bytes(last.read_bytes()[: last.stat().st_size // 2])
    with pytest.raises(ConfigError) as err:
        train(tiny_config(tmp_path, "trainer.max_epochs=2", "ckpt_path=last"))
    assert f"{last} is not a complete checkpoint: truncated" in str(err.value)
    assert f"with ckpt_path={checkpoints / 'epoch000.ckpt'}" in str(err.value)
    (checkpoints / "epoch000.ckpt").unlink()
    with pytest.raises(ConfigError, match="no other good checkpoint: start again: overwrite=true instead"):
        train(tiny_config(tmp_path, "trainer.max_epochs=2", "ckpt_path=last"))


class _SignalAtBatch(L.Callback):
    def __init__(self, batch: int, signum: int):
        self.batch, self.signum, self.seen = batch, signum, 0

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx):
        if self.seen == self.batch:
            os.kill(os.getpid(), self.signum)  # what Ctrl-C in the terminal sends
        self.seen += 1


def test_ctrl_c_mid_epoch_saves_last_ckpt_and_exits_130_with_the_resume_hint(tmp_path, monkeypatch, capfd):
    real = train_mod.instantiate

    def instantiate(config, *args, **kwargs):
        obj = real(config, *args, **kwargs)
        if isinstance(obj, L.Trainer):
            obj.callbacks.insert(0, _SignalAtBatch(1, signal.SIGINT))
        return obj

    monkeypatch.setattr(train_mod, "instantiate", instantiate)
    before = signal.getsignal(signal.SIGINT)
    with pytest.raises(Preempted) as stopped:
        train(tiny_config(tmp_path, "trainer.max_epochs=2"))
    assert stopped.value.exit_code == 130  # gendgrl-train exits with it (main: SystemExit(exit_code))
    assert "received SIGINT at epoch 0, batch 1" in str(stopped.value) and "ckpt_path=last" in str(
        stopped.value
    )
    assert "Ctrl-C: saving last.ckpt after this batch" in capfd.readouterr().err
    assert signal.getsignal(signal.SIGINT) == before
    assert (tmp_path / "run" / "checkpoints" / "last.ckpt").is_file()
    monkeypatch.setattr(train_mod, "instantiate", real)
    results = train(tiny_config(tmp_path, "trainer.max_epochs=2", "ckpt_path=last"))
    assert results["epochs_trained"] == 2


# ---------------------------------------------------------------------------------------------- report


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"schema_version": 99}, "has schema_version 99; this gendgrl-report reads version 1"),
        (
            {"splits": {"test": {"mean": float("nan"), "normalized_mean": 0.1, "returns": [1.0]}}},
            "splits.test.mean is nan",
        ),
        (
            {"splits": {"test": {"mean": 1.0, "normalized_mean": 0.1, "returns": [float("inf")]}}},
            "splits.test.returns is a list with",
        ),
    ],
)
def test_the_report_refuses_results_it_cannot_trust(tmp_path, change, message, capsys):
    from report_runs import write_run

    from gendgrl.report import main as report_main

    run = write_run(tmp_path / "sweep", "bc", "miner", 0, {"train": 5.0, "test": 3.0})
    results = json.loads((run / "results.json").read_text()) | change
    (run / "results.json").write_text(json.dumps(results))  # json writes NaN/Infinity, and reads them back
    with pytest.raises(SystemExit) as stop:
        report_main([str(tmp_path / "sweep"), "--no-figures"])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and err.count("\n") == 1, err
    # the only run is unreadable: skipped and listed, and with no other run the report is refused
    assert err.startswith(f"gendgrl-report: no readable run: 1 skipped: {run / 'results.json'}")
    assert message in err


def test_verify_refuses_a_changed_array_header(raw, tmp_path):
    """One byte of an .npy header ('<f4' -> '>f4') makes every reward another number: the data bytes match
    their checksum, so the format's dtypes must be checked too."""
    store_dir = tmp_path / "store"
    convert_episodes(raw, store_dir)
    path = store_dir / "rewards.npy"
    data = bytearray(path.read_bytes())
    at = data.index(b"'<f4'")
    data[at + 1 : at + 2] = b">"
    path.write_bytes(bytes(data))
    with pytest.raises(StoreError, match=r"rewards\.npy does not match the checksum"):  # headers covered
        verify_store(store_dir)
    with pytest.raises(StoreError, match=r"rewards\.npy holds >f4, the format says float32"):
        EpisodeStore.open(store_dir)  # and opening checks the format's dtypes
    assert cli.main(["verify", str(store_dir)]) == 2


def test_a_refused_command_leaves_no_run_folder_and_the_resume_hint_is_shell_quoted(tmp_path, monkeypatch):
    import subprocess
    import sys

    from tiny_runs import TINY

    repo = Path(__file__).resolve().parents[1]
    logs = tmp_path / "logs"
    base = [sys.executable, str(repo / "train.py"), *TINY, f"paths.data_dir={tmp_path / 'data'}"]
    bad = subprocess.run(
        [*base, f"paths.log_dir={logs}", "algo.module.lr=-1"], cwd=tmp_path, capture_output=True, text=True,
        timeout=600,
    )  # fmt: skip
    assert bad.returncode == 2, bad.stderr[-2000:]
    assert not any(p.name == ".hydra" for p in logs.rglob("*")), "a refused run left its folder behind"

    from types import SimpleNamespace

    from hydra.core.hydra_config import HydraConfig

    from gendgrl import runs

    hydra_cfg = SimpleNamespace(
        overrides=SimpleNamespace(task=["algo=bc", "final_eval.splits=[train, test]", "ckpt_path=last"]),
        runtime=SimpleNamespace(config_sources=[SimpleNamespace(path="/my/conf", provider="command-line")]),
    )
    monkeypatch.setattr(HydraConfig, "get", staticmethod(lambda: hydra_cfg))
    command = runs.resume_command(None)
    assert (
        command
        == "gendgrl-train --config-dir /my/conf algo=bc 'final_eval.splits=[train, test]' ckpt_path=last"
    )


def test_a_resume_on_another_accelerator_finds_its_run_folder():
    """The CUDA error's advice (add trainer.accelerator=cpu) must resume the same run, not start another."""
    from gendgrl.runs import overrides_dirname

    named = overrides_dirname(["algo.module.lr=0.001"])
    assert named == "/algo.module.lr=0.001"
    assert (
        overrides_dirname(["algo.module.lr=0.001", "trainer.accelerator=cpu", "trainer.devices=1"]) == named
    )
