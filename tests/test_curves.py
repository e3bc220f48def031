"""Learning curves: every validation is recorded in curve.json, and the curves report rebuilds the same
figure data from the committed copies of the runs."""

from __future__ import annotations

import json

import pytest
from tiny_runs import tiny_config

from gendgrl.report import curves
from gendgrl.train import train


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    root = tmp_path_factory.mktemp("sweep")
    for seed in (0, 1):
        cfg = tiny_config(
            root,
            "trainer.max_epochs=3",
            "callbacks.early_stopping=null",
            f"seed={seed}",
            run=f"bc/seed{seed}",
        )
        train(cfg)
    return root


def test_every_validation_is_a_point_of_the_runs_curve(sweep):
    curve = json.loads((sweep / "bc" / "seed0" / "curve.json").read_text())
    assert [p["epoch"] for p in curve["points"]] == [0, 1, 2]
    assert [p["updates"] for p in curve["points"]] == [2, 4, 6]  # dataset.steps_per_epoch=2
    for point in curve["points"]:
        assert len(point["returns"]) == 2 and point["distinct_trajectories"] >= 1
        assert point["eval_seconds"] >= 0 and point["time"] > 0
    assert curve["split"] == {"name": "val", "start": 200, "stop": 250}


def test_the_report_rebuilds_the_same_curves_from_the_committed_copies(sweep, tmp_path, capsys):
    out = tmp_path / "report"
    curves.main([str(sweep), "--out", str(out), "--copy-runs", "--baseline-episodes", "2"])
    first = json.loads((out / "curves.json").read_text())
    bc = first["algorithms"]["bc"]
    assert bc["seeds"] == [0, 1] and bc["finished"] == 2
    assert [c["updates"] for c in bc["curve"]] == [2, 4, 6]
    assert all(c["low"] <= c["mean"] <= c["high"] for c in bc["curve"])
    # what `precision: auto` gave the runs on this machine (bf16-mixed on a CPU with bf16 units)
    resolved = json.loads((sweep / "bc" / "seed0" / "results.json").read_text())["precision"]["resolved"]
    assert bc["precision"] == [resolved] and resolved in ("32-true", "bf16-mixed")
    assert bc["seconds_per_update"] > 0
    assert (out / "curves.png").stat().st_size > 0 and "| bc | 2 (2) |" in (out / "curves.md").read_text()
    committed = out / "runs" / "bc" / "seed1"
    assert sorted(p.name for p in committed.iterdir()) == ["curve.json", "results.json", "run.json"]
    assert json.loads((committed / "run.json").read_text()) == {
        "algo": "bc", "seed": 1, "precision_requested": "auto", "behaviour_checkpoint": None
    }  # fmt: skip

    again = tmp_path / "again"
    curves.main([str(out / "runs"), "--out", str(again), "--baseline-episodes", "2"])
    assert json.loads((again / "curves.json").read_text())["algorithms"] == first["algorithms"]
    capsys.readouterr()


def test_a_folder_without_curves_is_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        curves.main([str(tmp_path), "--out", str(tmp_path / "out")])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert "no run with a curve.json" in err and err.count("\n") == 1
