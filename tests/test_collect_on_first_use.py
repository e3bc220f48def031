"""A Procgen dataset collected on first use (`dataset.collect`): collect.py runs once, under the lock."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gendgrl.data import store as store_lib
from gendgrl.data.modules import DatasetNotFoundError
from gendgrl.datasets import procgen_data
from gendgrl.quickstart import shipped_checkpoint


def datamodule(tmp_path, checkpoint):
    spec = {
        "recipe": "expert",
        "game": "starpilot",
        "checkpoint": str(checkpoint),
        "seed": 3,
        "overrides": ["recipe.num_transitions=200", "recipe.levels.stop=5", "num_envs=4", "threads=1"],
    }
    return procgen_data(
        name="mini",
        store_dir=str(tmp_path / "stores" / "mini"),
        raw_dir=str(tmp_path / "raw" / "mini"),
        batch_size=8,
        collect=spec,
    )


def test_a_missing_dataset_is_collected_once_from_its_behaviour_policy(tmp_path):
    dm = datamodule(tmp_path, shipped_checkpoint("starpilot"))
    dm.check_available()  # nothing there yet, but it can be made
    dm.setup()
    stats = dm.statistics()
    assert stats["num_transitions"] >= 200 and {int(lv) for lv in stats["per_level"]} <= set(range(5))
    assert store_lib.is_store(tmp_path / "stores" / "mini")
    # the collection's manifest lies beside its episodes, under their name (not the side folder's)
    assert sorted(p.name for p in (tmp_path / "raw").iterdir()) == [
        "mini",
        "mini.collect",
        "mini.collect_spec.json",
        "mini.collection.json",
    ]
    made = (tmp_path / "stores" / "mini").stat().st_mtime_ns
    again = datamodule(tmp_path, shipped_checkpoint("starpilot"))
    again.setup()  # found: not collected again
    assert (tmp_path / "stores" / "mini").stat().st_mtime_ns == made


def test_a_missing_behaviour_policy_is_said_before_any_work(tmp_path):
    dm = datamodule(tmp_path, tmp_path / "nope.pt")
    with pytest.raises(
        DatasetNotFoundError, match=r"collected on first use from the behaviour policy .*nope.pt"
    ):
        dm.check_available()
    assert not (tmp_path / "raw").exists() and not (tmp_path / "stores").exists()


def test_a_failed_collection_names_the_command_and_leaves_no_store(tmp_path):
    dm = datamodule(tmp_path, shipped_checkpoint("starpilot"))
    dm.source.collect["recipe"] = "no_such_recipe"
    with pytest.raises(
        store_lib.StoreError, match=r"collecting dataset 'mini' failed .* recipe=no_such_recipe"
    ):
        dm.prepare_data()
    assert not store_lib.is_store(tmp_path / "stores" / "mini")
    assert not (tmp_path / "raw" / "mini").exists() and not (tmp_path / "raw" / ".mini.partial").exists()


def test_a_dataset_collected_with_other_settings_is_not_reused(tmp_path):
    datamodule(tmp_path, shipped_checkpoint("starpilot")).setup()
    made = (tmp_path / "stores" / "mini").stat().st_mtime_ns
    bigger = datamodule(tmp_path, shipped_checkpoint("starpilot"))
    bigger.source.collect["overrides"] = ["recipe.num_transitions=400", "recipe.levels.stop=5", "num_envs=4"]
    with pytest.raises(
        store_lib.StoreError, match=r"collected with other dataset.collect settings .*overrides"
    ):
        bigger.setup()
    other_policy = datamodule(tmp_path, shipped_checkpoint("coinrun"))
    other_policy.source.collect["game"] = "starpilot"
    with pytest.raises(
        store_lib.StoreError, match=r"differ in: checkpoints; checkpoints: .* now\); delete both"
    ):
        other_policy.check_available()
    # how collect.py runs (threads, progress) and the order of the overrides are not what it collects
    same = datamodule(tmp_path, shipped_checkpoint("starpilot"))
    same.source.collect["overrides"] = [
        "threads=2",
        "num_envs=4",
        "recipe.levels.stop=5",
        "recipe.num_transitions=200",
    ]
    same.check_available()
    assert (tmp_path / "stores" / "mini").stat().st_mtime_ns == made  # nothing removed or rebuilt


@pytest.mark.skipif(
    not sys.platform.startswith("linux"), reason="the collector dies with its parent on Linux"
)
def test_a_killed_training_process_takes_its_collector_with_it(tmp_path):
    script = f"""
import sys
sys.path.insert(0, {str(Path(__file__).parent)!r})
from pathlib import Path
from test_collect_on_first_use import datamodule
from gendgrl.quickstart import shipped_checkpoint
dm = datamodule(Path({str(tmp_path)!r}), shipped_checkpoint("starpilot"))
dm.source.collect["overrides"] = ["recipe.num_transitions=200000", "num_envs=2", "threads=1"]
dm.prepare_data()
"""
    parent = subprocess.Popen([sys.executable, "-c", script])
    child = None
    for _ in range(600):  # the collector starts within seconds
        procs = [p for p in Path("/proc").iterdir() if p.name.isdigit()]
        found = [int(p.name) for p in procs if _parent_pid(p) == parent.pid]
        if found:
            child = found[0]
            break
        time.sleep(0.1)
    assert child is not None, "the collector did not start"
    parent.send_signal(signal.SIGKILL)
    parent.wait()
    for _ in range(100):
        if not Path(f"/proc/{child}").exists() or "Z" in Path(f"/proc/{child}/stat").read_text().split()[2]:
            break
        time.sleep(0.1)
    else:
        os.kill(child, signal.SIGKILL)
        pytest.fail("the collector outlived the training process that started it")


def test_a_checkpoint_path_hydra_would_misread_is_refused_before_any_work(tmp_path):
    odd = tmp_path / "it's" / "policy.pt"
    odd.parent.mkdir()
    odd.write_bytes(shipped_checkpoint("starpilot").read_bytes())
    with pytest.raises(store_lib.StoreError, match=r"cannot be passed to collect.py .*\(checkpoint\)"):
        datamodule(tmp_path, odd).check_available()
    assert not (tmp_path / "raw").exists()


def _parent_pid(proc: Path) -> int | None:
    try:  # /proc/<pid>/stat: "pid (name) state ppid ...", the name may hold spaces
        return int(proc.joinpath("stat").read_text().rsplit(")", 1)[1].split()[1])
    except (OSError, IndexError, ValueError):
        return None
