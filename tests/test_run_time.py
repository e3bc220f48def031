"""A run measures its own time over all its invocations (results.json "run_time"), so a study's committed
results.json files measure the study (benchmarks/study_time) on whatever machines its runs ran."""

from __future__ import annotations

import json

import pytest
from tiny_runs import tiny_config

from benchmarks.study_time import main as study_time
from gendgrl.runs import INVOCATIONS, record_invocation, run_time
from gendgrl.train import train


def test_an_interrupted_invocation_counts_up_to_its_last_curve_point(tmp_path, monkeypatch):
    clock = iter([100.0, 500.0])
    monkeypatch.setattr("gendgrl.runs.time.time", lambda: next(clock))
    record_invocation(tmp_path)  # the first invocation, killed after its evaluation at 160
    record_invocation(tmp_path)  # resumed at 500, finished at 620
    points = [{"time": 130.0}, {"time": 160.0}, {"time": 560.0}]
    (tmp_path / "curve.json").write_text(json.dumps({"points": points}))
    record = run_time(tmp_path, finished_at=620.0)
    assert record["invocations"] == 2 and record["seconds"] == pytest.approx(60.0 + 120.0)


def test_a_run_records_its_time_and_the_study_time_reads_it_without_logs(tmp_path, capsys):
    results = train(tiny_config(tmp_path, "final_eval.episodes=4"))
    record = results["run_time"]
    assert record["invocations"] == 1 and 0 < record["seconds"] < 600
    assert json.loads((tmp_path / "run" / INVOCATIONS).read_text())["started"] == record["started"]
    # a committed copy: results.json alone, in a cell folder
    copy = tmp_path / "committed" / "bc" / "seed0"
    copy.mkdir(parents=True)
    (copy / "results.json").write_text((tmp_path / "run" / "results.json").read_text())
    out = tmp_path / "time.json"
    study_time([str(tmp_path / "committed"), "--parallel", "1", "--json", str(out)])
    measured = json.loads(out.read_text())
    assert measured["finished_runs"] == 1
    assert measured["run_hours"] == pytest.approx(record["seconds"] / 3600)
    (machine,) = measured["machines"]
    assert results["precision"]["resolved"] in machine and measured["machines"][machine]["runs"] == 1


@pytest.mark.parametrize(
    "damaged",
    ['{"started": 5}', '{"started": null}', '{"started": "abc"}', '{"started": [1, "x"]}', "[1, 2]",
     '{"started": [NaN]}', "{trunc"],
)  # fmt: skip
def test_a_damaged_invocations_json_does_not_stop_the_run_and_the_time_counts_from_now(tmp_path, damaged):
    (tmp_path / INVOCATIONS).write_text(damaged)
    record_invocation(tmp_path)
    (started,) = json.loads((tmp_path / INVOCATIONS).read_text())["started"]
    record = run_time(tmp_path, finished_at=started + 30.0)
    assert record["invocations"] == 1 and record["seconds"] == pytest.approx(30.0)


def _committed(root, name, results):
    folder = root / name / "seed0"
    folder.mkdir(parents=True)
    (folder / "results.json").write_text(results if isinstance(results, str) else json.dumps(results))


def test_the_study_time_counts_only_run_times_that_are_durations(tmp_path, capsys):
    good = {"run_time": {"seconds": 3600.0}, "cpu": "CPU A", "precision": {"resolved": "32-true"}}
    _committed(tmp_path, "good", good)
    for name, record in (("negative", {"seconds": -5.0}), ("nan", {"seconds": float("nan")}),
                           ("text", {"seconds": "3600"}), ("flag", {"seconds": True}), ("listed", [3600]),
                           ("number", 3600)):  # fmt: skip
        _committed(tmp_path, name, {"run_time": record})
    _committed(tmp_path, "not_a_dict", "[1, 2, 3]")
    out = tmp_path / "time.json"
    study_time([str(tmp_path), "--parallel", "1", "--json", str(out)])
    measured = json.loads(out.read_text())
    assert measured["finished_runs"] == 1 and measured["run_hours"] == pytest.approx(1.0)
    assert measured["machines"] == {"CPU A; 32-true": {"runs": 1, "run_hours": 1.0}}
    assert len(measured["not_counted"]) == 7
    assert any("run_time.seconds is -5.0" in n for n in measured["not_counted"])
    capsys.readouterr()
