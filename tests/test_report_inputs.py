"""The readers (gendgrl-report, the findings tool, benchmarks/study_time) turn malformed input into one line
that names the file and the key, and skip-and-list a bad run instead of dying (issue 32, "silent, reports"
and "unclear")."""

from __future__ import annotations

import json
import re
import shutil

import pytest
from report_runs import write_run

from gendgrl.report import main as report_main

RETURNS = {"train": 8.0, "test": 5.0}


def _report(capsys, *argv: str) -> tuple[int, str]:
    with pytest.raises(SystemExit) as stop:
        report_main([*argv, "--no-figures", "--reps", "50"])
    return stop.value.code, capsys.readouterr().err


def _damage(path, edit):
    results = json.loads(path.read_text())
    edit(results)
    path.write_text(json.dumps(results))


def _del_splits(r):
    del r["splits"]


def _del_normalized(r):
    del r["splits"]["test"]["normalized_mean"]


def _empty_returns(r):
    r["splits"]["test"]["returns"] = []


def _float_seed(r):
    r["seed"] = 1.5


def _env_string(r):
    r["env"] = "procgen"


def _algo_number(r):
    r["algo"] = 3


def _test_split_number(r):
    r["splits"]["test"] = 5


def _string_mean(r):
    r["splits"]["test"]["mean"] = "5"


def _mean_not_of_returns(r):
    r["splits"]["test"]["mean"] = 99.0  # beside returns [5.0] (attack F7)


def _negative_std(r):
    r["splits"]["test"]["std"] = -1.0


def _episodes_not_returns(r):
    r["splits"]["test"]["episodes"] = 3  # beside 1 return


def _return_mean_not_of_returns(r):
    r["splits"]["test"]["return_mean"] = 50.0  # beside returns [5.0] (the second attack)


# (how a results.json or config_resolved.yaml is damaged, the line that names it)
DAMAGE = [
    (_del_splits, r"results.json: has no 'splits' a mapping"),
    (_del_normalized, r"results.json: splits.test has no normalized_mean"),
    (_empty_returns, r"results.json: splits.test.returns is empty beside a mean of 5.0"),
    (_float_seed, r"results.json: seed is 1.5, not an integer"),
    (_env_string, r"results.json: env is 'procgen', not a mapping"),
    (_algo_number, r"results.json: algo is 3, not an algorithm's name"),
    (_test_split_number, r"results.json: 'splits' is .*, not a mapping of split names to their results"),
    (_string_mean, r"results.json: splits.test.mean is '5'; a finished run's returns are finite numbers"),
    (_mean_not_of_returns, r"results.json: splits.test.mean is 99.0, but the mean of its 1 returns is 5:"),
    (_negative_std, r"results.json: splits.test.std is -1.0, below 0"),
    (_episodes_not_returns, r"results.json: splits.test.episodes is 3 beside 1 returns"),
    (
        _return_mean_not_of_returns,
        r"results.json: splits.test.return_mean is 50.0, but its 1 returns' mean is 5",
    ),
]


@pytest.mark.parametrize(("edit", "message"), DAMAGE, ids=[d[0].__name__ for d in DAMAGE])
def test_a_damaged_run_is_skipped_and_listed_not_a_traceback(tmp_path, capsys, edit, message):
    good = write_run(tmp_path, "bc", "miner", 0, RETURNS, per_level=False)
    bad = write_run(tmp_path, "bc", "miner", 1, RETURNS, per_level=False)
    _damage(bad / "results.json", edit)
    code, err = _report(capsys, str(tmp_path))  # without --allow-incomplete: refused, the bad run named
    assert code == 2 and "Traceback" not in err
    assert "1 unreadable" in err and str(bad / "results.json") in err
    assert re.search(message, err), err
    report_main([str(tmp_path), "--no-figures", "--reps", "50", "--allow-incomplete"])
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["runs"] == 1 and report["complete"] is False  # not "1 runs, complete"
    assert any(str(bad) in d and d.startswith("skipped (unreadable)") for d in report["dropped"])
    assert str(good) not in " ".join(report["dropped"])
    assert "skipped (unreadable)" in (tmp_path / "report.md").read_text()


def test_a_sweep_of_only_damaged_runs_is_one_line_naming_them(tmp_path, capsys):
    bad = write_run(tmp_path, "bc", "miner", 0, RETURNS, per_level=False)
    _damage(bad / "results.json", _del_splits)
    code, err = _report(capsys, str(tmp_path))
    assert code == 2 and err.count("\n") == 1
    assert err.startswith("gendgrl-report: no readable run: 1 skipped: ") and str(bad) in err


def test_a_malformed_config_resolved_yaml_is_named(tmp_path, capsys):
    write_run(tmp_path, "bc", "miner", 0, RETURNS, per_level=False)
    bad = write_run(tmp_path, "bc", "miner", 1, RETURNS, per_level=False)
    (bad / "config_resolved.yaml").write_text("algo: [unclosed\n  name: : :\n")
    code, err = _report(capsys, str(tmp_path))
    assert code == 2 and "Traceback" not in err
    assert f"{bad / 'config_resolved.yaml'} is not valid YAML" in err
    (bad / "config_resolved.yaml").write_text("- a list\n- not a config\n")
    code, err = _report(capsys, str(tmp_path))
    assert f"{bad / 'config_resolved.yaml'} holds a YAML list, not a run's config" in err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--seed", "-1"], r"--seed -1: must be an integer in \[0, 2\*\*32\)"),
        (["--reps", "0"], r"--reps 0: must be an integer >= 1"),
        (["--out", "{file}/report"], r"--out .*/afile/report: .*/afile is a file; give a folder"),
        (["--out", "{file}"], r"--out .*/afile: is a file; give a folder"),
    ],
)
def test_a_bad_argument_is_one_line_before_any_run_is_read(tmp_path, capsys, argv, message):
    write_run(tmp_path, "bc", "miner", 0, RETURNS, per_level=False)
    (tmp_path / "afile").write_text("not a folder")
    argv = [a.replace("{file}", str(tmp_path / "afile")) for a in argv]
    with pytest.raises(SystemExit) as stop:
        report_main([str(tmp_path), *argv])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and err.count("\n") == 1 and re.search(message, err), err
    assert not (tmp_path / "report.json").exists()


# ------------------------------------------------------------------------------------------ findings


def _findings_report():
    rows = []
    for dataset in ("procgen_mini_levels200", "procgen_mini_levels10", "procgen_mini_level40_mixed"):
        for algo in ("bc", "bct", "dt", "bcq", "cql", "iql"):
            for split in ("train", "test", "gap"):
                rows.append(
                    {"dataset": dataset, "algo": algo, "split": split, "iqm": 0.5, "iqm_ci": [0.4, 0.6]}
                )
    return {"complete": True, "aggregate": rows}


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        ({"iqm": 0.9}, r"aggregate\[4\].iqm is 0.9, outside its own interval \[0.4, 0.6\]"),
        ({"iqm": True}, r"aggregate\[4\].iqm is True: .* needs a finite number"),
        ({"iqm_ci": [0.4, True]}, r"aggregate\[4\].iqm_ci is \[0.4, True\]"),
    ],
)
def test_the_findings_tool_refuses_a_row_no_report_writes(tmp_path, capsys, edit, message):
    from gendgrl.report.findings import main

    report = _findings_report()
    report["aggregate"][4].update(edit)
    (tmp_path / "report.json").write_text(json.dumps(report))
    with pytest.raises(SystemExit) as stop:
        main([str(tmp_path)])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and err.count("\n") == 1, err
    assert err.startswith(f"findings: {tmp_path / 'report.json'}: ") and re.search(message, err)
    assert not (tmp_path / "findings.json").exists()


# ------------------------------------------------------------------------------------------ study_time


def test_study_time_lists_a_run_without_its_start_line_and_never_divides_by_zero(tmp_path, capsys):
    from benchmarks.study_time import main

    run = tmp_path / "miner/levels10/bc/seed0"
    run.mkdir(parents=True)
    (run / "train.log").write_text("[2026-12-17 13:00:00,000][lightning][INFO] - epoch 0\n")
    (run / "results.json").write_text("{}")
    with pytest.raises(SystemExit) as stop:
        main([str(tmp_path), "--json", str(tmp_path / "time.json")])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and err.count("\n") == 1, err
    assert "no finished run to measure" in err and "miner/levels10/bc/seed0 (no line of its train.log" in err
    assert not (tmp_path / "time.json").exists()


# ------------------------------------------------------------------------------------------ messages


@pytest.mark.parametrize(
    ("size", "shown"),
    [
        (0, "0 B"),
        (512, "512 B"),
        (40e6, "40 MB"),
        (48_213_000, "48.2 MB"),
        (1.25e9, "1.25 GB"),
        (3e12, "3 TB"),
    ],
)
def test_a_size_in_a_message_has_the_unit_that_shows_it(size, shown):
    """The disk pre-check said "needs 0.0 GB more ... only 0.0 GB are free" for a small store."""
    from gendgrl.utils import format_bytes

    assert format_bytes(size) == shown


def test_the_disk_pre_check_names_real_sizes(tmp_path, monkeypatch):
    import shutil
    from collections import namedtuple

    from gendgrl.data import convert
    from gendgrl.data.store import StoreError

    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda path: usage(10**9, 10**9 - 30_000, 30_000))
    writer = convert._StoreWriter.__new__(convert._StoreWriter)
    writer.folder, writer.capacity, writer.appenders = tmp_path / "store", 1000, {}
    writer.folder.mkdir()
    with pytest.raises(StoreError, match=r"the store needs \d[\d.]* MB more in .*, but only 30 kB are free"):
        writer._open((64, 64, 3), start_row=None)


@pytest.mark.parametrize("hydra_folder", [True, False], ids=["hydra_run", "paths_output_dir"])
def test_a_finished_run_without_its_config_is_skipped_and_named_the_others_reported(
    tmp_path, capsys, hydra_folder
):
    # attack F6: the run without config_resolved.yaml became a second setting ("bc =∅" vs "bc ={}") and
    # the good runs were called missing, the file never named; also for a run trained with
    # paths.output_dir=..., which has no .hydra/ folder (the second attack)
    good = [write_run(tmp_path, "bc", "miner", seed, RETURNS, per_level=False) for seed in (0, 2)]
    bad = write_run(tmp_path, "bc", "miner", 1, RETURNS, per_level=False)
    (bad / "config_resolved.yaml").unlink()
    if not hydra_folder:
        for run in (*good, bad):
            shutil.rmtree(run / ".hydra")
    code, err = _report(capsys, str(tmp_path))
    assert code == 2 and "Traceback" not in err and "1 unreadable" in err
    assert f"{bad / 'config_resolved.yaml'} is missing beside its results.json" in err
    assert "1 setting x 1 game x 2 seeds = 2 runs, 2 finished" in err  # not a second setting, none missing
    report_main([str(tmp_path), "--no-figures", "--reps", "50", "--allow-incomplete"])
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["runs"] == 2
    assert any(str(bad) in d and d.startswith("skipped (unreadable)") for d in report["dropped"])
    assert not any(str(g) in " ".join(report["dropped"]) for g in good)
    assert "=∅" not in (tmp_path / "report.md").read_text()


def test_study_time_lists_a_log_that_goes_back_in_time_instead_of_counting_zero(tmp_path, capsys):
    # the attack: a log whose second timestamp is before the first was counted as 0.0 min, rc 0, silently
    from benchmarks.study_time import main

    run = tmp_path / "miner/levels10/bc/seed0"
    run.mkdir(parents=True)
    (run / "train.log").write_text(
        "[2026-12-17 13:00:00,000][gendgrl.train][INFO] - accelerator cpu\n"
        "[2026-12-17 12:00:00,000][lightning][INFO] - epoch 0\n"
    )
    (run / "results.json").write_text("{}")
    with pytest.raises(SystemExit) as stop:
        main([str(tmp_path)])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and err.count("\n") == 1, err
    assert "seed0 (its train.log goes back in time at line 2 (2026-12-17 12:00:00,000 after" in err
