"""Issue 32, stores: verified whole, first-use builds published complete or not at all, training opens only
a store whose cheap checks pass, a resumed run keeps its store, conversion refuses what would train twice
or on impossible levels."""

from __future__ import annotations

import json
import logging
import multiprocessing as mp
import os
import shutil
import signal
from pathlib import Path

import numpy as np
import pytest
from tiny_runs import tiny_config

from gendgrl.data import cli
from gendgrl.data import synthetic as synthetic_mod
from gendgrl.data.convert import convert_episodes
from gendgrl.data.episodes import EpisodeError, EpisodeNameError
from gendgrl.data.modules import OfflineDataModule
from gendgrl.data.store import StoreError, verify_store
from gendgrl.data.synthetic import make_synthetic_store, write_synthetic_episodes
from gendgrl.datasets import procgen_data
from gendgrl.runs import ConfigError
from gendgrl.train import train


@pytest.fixture
def store_dir(tmp_path) -> Path:
    return make_synthetic_store(tmp_path, num_episodes=6, min_len=5, max_len=9, game="bigfish").path


def _flip_fortran_order(path: Path) -> None:
    data = path.read_bytes()
    assert b"'fortran_order': False" in data[:128]
    path.write_bytes(data.replace(b"'fortran_order': False", b"'fortran_order': True ", 1))  # same length


def _edit_game(path: Path) -> None:
    meta = json.loads((path / "meta.json").read_text())
    meta["game"] = "coinrun"
    (path / "meta.json").write_text(json.dumps(meta))


def _edit_meta(path: Path, **values) -> None:
    meta = json.loads((path / "meta.json").read_text())
    meta.update(values)
    (path / "meta.json").write_text(json.dumps(meta))


def _remove_checksum(path: Path, name: str = "frames.npy") -> None:
    meta = json.loads((path / "meta.json").read_text())
    del meta["checksums"]["files"][name]
    (path / "meta.json").write_text(json.dumps(meta))


def _swap_episodes(path: Path) -> None:
    with np.load(path / "episodes.npz") as table:
        columns = {key: table[key].copy() for key in table.files}
    for values in columns.values():
        values[[0, 1]] = values[[1, 0]]
    np.savez(path / "episodes.npz", **columns)


DAMAGE = {
    "header flip (fortran_order)": (lambda p: _flip_fortran_order(p / "frames.npy"), "frames.npy"),
    "meta.json edit (game)": (_edit_game, "meta.json"),
    "removed checksum entry": (_remove_checksum, "frames.npy"),
    "truncated file": (
        lambda p: os.truncate(p / "rewards.npy", (p / "rewards.npy").stat().st_size - 8),
        "rewards.npy",
    ),  # fmt: skip
    "swapped episodes": (_swap_episodes, "episodes.npz"),
}


@pytest.mark.parametrize("case", DAMAGE)
def test_verify_names_the_damaged_file_in_one_line_exit_2(store_dir, case, capsys):
    damage, file = DAMAGE[case]
    assert cli.main(["verify", str(store_dir)]) == 0
    capsys.readouterr()
    damage(store_dir)
    assert cli.main(["verify", str(store_dir)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and file in err and "Traceback" not in err, err


def test_a_whole_store_verifies_every_file_including_meta(store_dir):
    report = verify_store(store_dir)
    assert report["files"] == 8 and report["whole"]  # 6 arrays, episodes.npz and meta.json


@pytest.mark.parametrize(
    "block", ["abc", {"algorithm": "xxh3_64", "files": ["frames.npy"]}, {"files": {}}, {"algorithm": 3}]
)
def test_a_malformed_checksums_block_is_one_line_exit_2(store_dir, block, capsys):
    meta = json.loads((store_dir / "meta.json").read_text())
    meta["checksums"] = block
    (store_dir / "meta.json").write_text(json.dumps(meta))
    assert cli.main(["verify", str(store_dir)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "checksums block" in err and "Traceback" not in err, err


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            {"covers": "data-only"},
            "meta.json: its checksums block says covers='data-only'; this gendgrl knows 'whole-files'",
        ),
        ({"algorithm": "md99"}, "meta.json: checksum algorithm 'md99' is not known"),
    ],
)
def test_a_checksums_block_of_unknown_kind_names_the_store_and_the_reason(store_dir, edit, message, capsys):
    # the attack: covers=data-only said "lists files a store has not: meta.json"; md99 named no store
    meta = json.loads((store_dir / "meta.json").read_text())
    meta["checksums"].update(edit)
    (store_dir / "meta.json").write_text(json.dumps(meta))
    assert cli.main(["verify", str(store_dir)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{store_dir}/{message}" in err, err


def test_a_checksums_block_listing_a_file_the_store_has_not_is_damage(store_dir, capsys):
    meta = json.loads((store_dir / "meta.json").read_text())
    meta["checksums"]["files"]["extra.npy"] = "0"
    (store_dir / "meta.json").write_text(json.dumps(meta))
    assert cli.main(["verify", str(store_dir)]) == 2
    assert "extra.npy" in capsys.readouterr().err


# ---------------------------------------------------------------------------------------------- training


def _synthetic_module(root: Path, **spec) -> OfflineDataModule:
    recipe = {"num_episodes": 12, "levels": {"start": 0, "stop": 5}, "min_len": 5, "max_len": 9, "seed": 0}
    return procgen_data(
        name="synthetic",
        store_dir=str(root / "stores" / "bigfish"),
        raw_dir=str(root / "raw" / "bigfish"),
        synthetic={**recipe, **spec},
    )


@pytest.mark.parametrize(
    "case, damage, named",
    [
        ("meta", _edit_game, "meta.json"),
        ("header", lambda p: _flip_fortran_order(p / "actions.npy"), "actions.npy (header)"),
        ("size", lambda p: open(p / "dones.npy", "ab").write(b"\0" * 16), "dones.npy (size)"),  # noqa: SIM115
        ("entry", lambda p: _remove_checksum(p, "rewards.npy"), "lists no checksum for rewards.npy"),
        # the attack: these were found while opening the store, and named no `verify`
        ("frames header", lambda p: _flip_fortran_order(p / "frames.npy"), "frames.npy"),
        (
            "truncated",
            lambda p: os.truncate(p / "rewards.npy", (p / "rewards.npy").stat().st_size - 8),
            "rewards.npy",
        ),  # fmt: skip
        ("missing", lambda p: (p / "dones.npy").unlink(), "dones.npy"),
        ("num_transitions", lambda p: _edit_meta(p, num_transitions=7), "meta.json says"),
    ],
)
def test_training_opens_a_store_only_if_its_cheap_checks_pass(tmp_path, case, damage, named):
    module = _synthetic_module(tmp_path)
    module.setup()
    store = module.store.path
    damage(store)
    meta = json.loads((store / "meta.json").read_text())
    # the dataset is not synthetic here (it would be rebuilt): a converted one, as users train on
    data = OfflineDataModule(name="d", store_dir=str(store))
    assert meta["checksums"]
    with pytest.raises(StoreError) as err:
        data.setup()
    assert named in str(err.value) and f"gendgrl-dataset verify {store}" in str(err.value)


def test_training_refuses_a_store_without_checksums(tmp_path):
    store = make_synthetic_store(tmp_path, num_episodes=3, min_len=3, max_len=5).path
    meta = json.loads((store / "meta.json").read_text())
    del meta["checksums"]
    (store / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(StoreError, match="records no checksums .* rebuild it"):
        OfflineDataModule(name="d", store_dir=str(store)).setup()


def _killed_mid_build(root: str) -> None:
    """A first-use build killed by SIGKILL after 5 of its 12 episode files."""
    real, written = synthetic_mod.save_episode, []

    def save_then_die(*args, **kwargs):
        if len(written) == 5:
            os.kill(os.getpid(), signal.SIGKILL)
        written.append(real(*args, **kwargs))
        return written[-1]

    synthetic_mod.save_episode = save_then_die
    _synthetic_module(Path(root)).setup()


def test_a_synthetic_build_killed_part_way_is_rebuilt_not_reused(tmp_path):
    child = mp.get_context("fork").Process(target=_killed_mid_build, args=(str(tmp_path),))
    child.start()
    child.join(60)
    assert child.exitcode == -signal.SIGKILL
    assert not (tmp_path / "stores" / "bigfish").exists() and not (tmp_path / "raw" / "bigfish").exists()
    module = _synthetic_module(tmp_path)
    module.setup()
    assert module.store.num_episodes == 12
    assert sorted(p.name for p in (tmp_path / "raw").iterdir()) == ["bigfish", "bigfish.synthetic.json"]


def test_a_raw_folder_without_its_completion_marker_is_generated_again(tmp_path):
    """What an older version's killed build left: 5 episode files, no marker (and a store of them)."""
    write_synthetic_episodes(tmp_path / "raw" / "bigfish", 5, levels=5, min_len=5, max_len=9)
    convert_episodes(tmp_path / "raw" / "bigfish", tmp_path / "stores" / "bigfish")
    module = _synthetic_module(tmp_path)
    module.setup()
    assert module.store.num_episodes == 12 and len(list((tmp_path / "raw" / "bigfish").iterdir())) == 12


def test_a_changed_synthetic_recipe_rebuilds_the_store_naming_the_difference(tmp_path, caplog):
    first = _synthetic_module(tmp_path)
    first.setup()
    assert first.store.num_episodes == 12
    with caplog.at_level(logging.WARNING, logger="gendgrl.datasets"):
        second = _synthetic_module(tmp_path, num_episodes=7)
        second.setup()
    assert second.store.num_episodes == 7
    assert "dataset.synthetic differs: num_episodes: 12 then, 7 now" in caplog.text
    assert caplog.text.count("rebuilding the synthetic store") == 1  # not again under the build lock
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="gendgrl.datasets"):
        _synthetic_module(tmp_path, num_episodes=7).setup()  # the same recipe: reused, nothing said
    assert "rebuilding" not in caplog.text


def test_the_synthetic_raw_folder_is_regenerated_only_if_it_holds_only_episodes(tmp_path):
    raw = tmp_path / "raw" / "bigfish"
    raw.mkdir(parents=True)
    (raw / "notes.txt").write_text("mine")
    with pytest.raises(StoreError, match="notes.txt.*regenerating it would delete them"):
        _synthetic_module(tmp_path).setup()
    assert (raw / "notes.txt").read_text() == "mine"


def test_ckpt_path_last_refuses_another_store_naming_both(tmp_path):
    train(tiny_config(tmp_path, "trainer.max_epochs=1"))
    (tmp_path / "run" / "results.json").unlink()  # as if killed in the second epoch
    record = tmp_path / "run" / "store.json"
    older = {k: v for k, v in json.loads(record.read_text()).items() if k != "recipe"}
    record.write_text(json.dumps(older))  # as older versions wrote it: the store is told by its contents
    other = tmp_path / "other_data"
    with pytest.raises(ConfigError) as err:
        train(tiny_config(tmp_path, "trainer.max_epochs=2", "ckpt_path=last",
                          "dataset.synthetic.num_episodes=21", data_dir=other))  # fmt: skip
    message = str(err.value)
    assert "stores/procgen/synthetic/bigfish" in message and str(other.name) in message
    assert "resuming would continue on other data" in message
    assert not (tmp_path / "run" / "results.json").exists()
    results = train(tiny_config(tmp_path, "trainer.max_epochs=2", "ckpt_path=last"))  # its own store: fine
    assert results["epochs_trained"] == 2


# ---------------------------------------------------------------------------------------------- convert


def test_convert_takes_upper_case_npz(tmp_path):
    src = tmp_path / "src"
    paths = write_synthetic_episodes(src, 3, levels=2, min_len=3, max_len=5)
    paths[0].rename(paths[0].with_name(paths[0].stem + ".NPZ"))
    store = convert_episodes(src, tmp_path / "store")
    assert store.num_episodes == 3 and paths[0].stem + ".NPZ" in set(store.episodes.source)


def test_convert_refuses_one_episode_under_two_names(tmp_path):
    src = tmp_path / "src"
    paths = write_synthetic_episodes(src, 3, levels=2, min_len=3, max_len=5)
    copy = src / paths[1].name.replace("20240101T000001", "20250101T000001")  # another timestamp
    shutil.copy(paths[1], copy)
    with pytest.raises(EpisodeError, match=f"holds the same episode as {paths[1].name}"):
        convert_episodes(src, tmp_path / "store")
    assert not (tmp_path / "store").exists()
    store = convert_episodes(src, tmp_path / "store", skip_bad=True)
    assert store.num_episodes == 3 and [s["file"] for s in store.meta["skipped"]] == [copy.name]


def test_convert_refuses_a_level_outside_procgens(tmp_path):
    src = tmp_path / "src"
    paths = write_synthetic_episodes(src, 2, levels=2, min_len=3, max_len=5)
    parts = paths[0].name.split("_")
    parts[3] = "99999999999"
    paths[0].rename(src / "_".join(parts))
    with pytest.raises(EpisodeNameError, match=r"level 99999999999 is outside Procgen's \[0, 2147483647\)"):
        convert_episodes(src, tmp_path / "store")


def test_resume_with_another_synthetic_recipe_is_refused_before_the_store_is_rebuilt(tmp_path):
    # attack F1: the shared store was rebuilt (20 -> 25 episodes) before the resume was refused
    train(tiny_config(tmp_path, "trainer.max_epochs=1"))
    (tmp_path / "run" / "results.json").unlink()  # as if killed in the second epoch
    meta = tmp_path / "data" / "stores" / "procgen" / "synthetic" / "bigfish" / "meta.json"
    before = meta.read_bytes()
    with pytest.raises(ConfigError) as err:
        train(tiny_config(tmp_path, "trainer.max_epochs=2", "ckpt_path=last",
                          "dataset.synthetic.num_episodes=25"))  # fmt: skip
    message = str(err.value)
    assert "num_episodes: 20 then, 25 now" in message and "dataset.synthetic.num_episodes=20" in message
    assert meta.read_bytes() == before  # the shared store is untouched
    assert json.loads(meta.read_text())["num_episodes"] == 20


def test_resume_without_store_json_still_refuses_another_store(tmp_path):
    # attack F8: the store's identity lived only in store.json; the checkpoint carries it too
    train(tiny_config(tmp_path, "trainer.max_epochs=1"))
    (tmp_path / "run" / "results.json").unlink()
    (tmp_path / "run" / "store.json").unlink()
    with pytest.raises(ConfigError, match="num_episodes: 20 then, 21 now.*continue on other data"):
        train(tiny_config(tmp_path, "trainer.max_epochs=2", "ckpt_path=last",
                          "dataset.synthetic.num_episodes=21", data_dir=tmp_path / "other_data"))  # fmt: skip
    assert not (tmp_path / "run" / "store.json").exists()  # not overwritten with the other store
