"""Paper experiments as multiruns: every experiment composes, a sweep prepares its stores once before its
jobs, and a tiny sweep through the joblib launcher gives a report with its tables and figures."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from tiny_runs import CONF_DIR, FAST

from gendgrl.report import main as report_main
from gendgrl.sweep_stores import store_overrides

REPO = Path(__file__).resolve().parents[1]
# the paper's Procgen experiments (WebShop's are tested with WebShop learning, the CPU-scale mini-study in
# test_mini_study.py)
EXPERIMENTS = sorted(
    p.stem
    for p in (REPO / "conf" / "experiment").glob("*.yaml")
    # the paper's experiments, not the CPU-scale studies (mini_*, mini2_* and their shared _mini2; budget, a
    # development setting on one game)
    if not p.stem.startswith(("webshop", "mini_", "mini2_", "_")) and p.stem != "budget"
)


def _compose(*overrides: str):
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        # output_dir is the Hydra job's (resolved only inside a job)
        return compose("train", overrides=["paths.output_dir=unused", *overrides], return_hydra_config=True)


def _job_settings(cfg) -> dict:
    resolved = OmegaConf.to_container(
        OmegaConf.masked_copy(cfg, [k for k in cfg if k != "hydra"]), resolve=True
    )
    return resolved


@pytest.mark.parametrize("experiment", EXPERIMENTS)
def test_every_experiment_is_a_complete_multirun(experiment):
    cfg = _compose(f"experiment={experiment}")
    params = dict(cfg.hydra.sweeper.params)
    assert "env.game" in params and len(params["env.game"].split(",")) == 16  # all of Procgen
    assert "seed" in params
    resolved = _job_settings(cfg)
    assert resolved["report"]["experiment"] == experiment
    splits = resolved["env"]["splits"]
    assert splits["train"]["stop"] <= splits["val"]["start"] or splits["train"] == {
        **splits["val"],
        "name": "train",
    }


def test_experiments_follow_the_papers_training_rules():
    ten = _job_settings(_compose("experiment=expert_10m", "dataset.selection.num_transitions=5000000"))
    assert ten["trainer"]["max_epochs"] == 3 and ten["callbacks"]["early_stopping"] is None
    assert ten["dataset"]["name"] == "procgen_expert_10m"
    diversity = _job_settings(_compose("experiment=level_diversity", "num_train_levels=800"))
    assert diversity["env"]["splits"]["val"] == {"name": "val", "start": 800, "stop": 850}
    assert (
        diversity["env"]["splits"]["test"]["start"] == 850
        and diversity["dataset"]["category"] == "1M_E_levels800"
    )
    scaled = _job_settings(_compose("experiment=level_diversity_val_scaled", "levels={train:400,val:40}"))
    assert scaled["env"]["splits"]["val"] == {"name": "val", "start": 400, "stop": 440}
    single = _job_settings(_compose("experiment=single_level_40_mixed", "algo=iql"))
    assert (
        single["env"]["splits"]["test"]["start"] == 40
        and single["algo"]["module"]["target_update"] == "polyak"
    )
    sweep = _compose("experiment=hparams_cql")
    assert sweep.algo.name == "cql" and "algo.module.alpha" in sweep.hydra.sweeper.params


def test_a_sweep_needs_one_store_per_game_and_dataset():
    cfg = _compose("experiment=expert_1m")  # sweeps over 6 algorithms x 16 games x 5 seeds
    cfg.hydra.overrides.task = ["experiment=expert_1m", "seed=0,1", "env.game=miner,coinrun", "algo.lr=1,2"]
    jobs = store_overrides(cfg)
    assert sorted(jobs) == [
        ["env.game=coinrun", "experiment=expert_1m"],
        ["env.game=miner", "experiment=expert_1m"],
    ]


@pytest.mark.slow
def test_a_tiny_sweep_through_joblib_gives_a_report(tmp_path):
    sweep = tmp_path / "sweep"
    command = [
        sys.executable,
        str(REPO / "train.py"),
        "-m",
        "experiment=expert_1m",
        "dataset=synthetic",
        "algo=bc,cql",
        "seed=0,1",
        "env.game=bigfish",
        "hydra/launcher=local",
        "hydra.launcher.n_jobs=2",
        f"hydra.sweep.dir={sweep}",
        f"paths.data_dir={tmp_path / 'data'}",
        *FAST,
    ]
    done = subprocess.run(command, cwd=REPO, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert "1 store(s) ready for the sweep" in done.stdout + done.stderr  # prepared once, before the jobs
    runs = sorted(p.parent.relative_to(sweep) for p in sweep.rglob("results.json"))
    assert [str(r) for r in runs] == [
        "bigfish/synthetic/bc/seed0/job0",
        "bigfish/synthetic/bc/seed1/job1",
        "bigfish/synthetic/cql/seed0/job2",
        "bigfish/synthetic/cql/seed1/job3",
    ]

    report_main([str(sweep), "--reps", "100"])
    report = json.loads((sweep / "report.json").read_text())
    assert report["complete"] and report["runs"] == 4
    tables = {p.name for p in (sweep / "tables").iterdir()}
    for stem in ["aggregate", *(f"expert_1m-synthetic_{s}" for s in ("train", "val", "test", "gap"))]:
        assert {f"{stem}.md", f"{stem}.csv", f"{stem}.tex"} <= tables
    figures = {Path(p).name for p in report["figures"]}
    assert {
        "procgen_1m_expert_iqm.png",
        "procgen_mean_gen_gaps_expert.png",
        "procgen_expert_16envs.png",
        "procgen_expert_16envs_test.png",
        "procgen_gen_gaps_expert.png",
        "num_eps_procgen.png",
        "num_trans_procgen.png",
        "dataset_returns_procgen.png",
    } <= figures
    rows = {(r["algo"], r["split"]): r for r in report["aggregate"]}
    assert rows[("bc", "test")]["seeds"] == [0, 1] and rows[("cql", "test")]["games"] == ["bigfish"]

    (sweep / "bigfish/synthetic/cql/seed1/job3/results.json").unlink()  # a deleted result: incomplete
    with pytest.raises(SystemExit) as exit_info:
        report_main([str(sweep), "--reps", "100", "--out", str(tmp_path / "again")])
    assert exit_info.value.code == 2
    problems = json.loads((tmp_path / "again" / "completeness.json").read_text())["problems"]
    assert [(p["setting"], p["game"], p["seed"], p["status"]) for p in problems] == [
        ("cql", "bigfish", 1, "unfinished")
    ]


def _children(pid: int) -> list[int]:
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            found.append(int(stat.parent.name))
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads process parents from /proc")
def test_a_killed_local_sweep_takes_its_workers_with_it(tmp_path):
    # the attack: `train.py -m hydra/launcher=local hydra.launcher.n_jobs=2 seed=0,1 ...` killed with SIGTERM
    # left its 2 loky workers training with parent pid 1 for over 5 minutes
    sweep = tmp_path / "sweep"
    command = [
        sys.executable, str(REPO / "train.py"), "-m", "dataset=synthetic", "algo=bc", "seed=0,1",
        "env.game=bigfish", "hydra/launcher=local", "hydra.launcher.n_jobs=2", f"hydra.sweep.dir={sweep}",
        f"paths.data_dir={tmp_path / 'data'}", *FAST, "trainer.max_epochs=100000",
    ]  # fmt: skip
    sweep_process = subprocess.Popen(command, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and len(list(sweep.rglob("checkpoints/*.ckpt"))) < 2:
            time.sleep(1)  # both jobs are training (each has saved a checkpoint)
        assert len(list(sweep.rglob("checkpoints/*.ckpt"))) >= 2, "the sweep's jobs never trained"
        workers = _children(sweep_process.pid)
        assert workers
        sweep_process.send_signal(signal.SIGTERM)
        sweep_process.wait(timeout=30)
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and any(_alive(w) for w in workers):
            time.sleep(1)
        assert not any(_alive(w) for w in workers), "workers outlived the sweep"
        assert len(list(sweep.rglob("checkpoints/last.ckpt"))) == 2  # each stopped resumably
    finally:
        for pid in [sweep_process.pid, *workers]:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
