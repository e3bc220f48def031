"""The quickstart's several-run table: which runs show the gap, read from their quickstart.json."""

import json

import pytest

from gendgrl.report import quickstart_runs


def _summary(seed, precision, bc_few_gap, bc_many_gap):
    def row(policy, n, gap):
        return {"policy": f"{policy}, {n} levels", "train_levels": n, "gap": gap}

    return {
        "seed": seed,
        "levels": [1, 200],
        "runs": {"1": {}, "200": {}},
        "rows": [
            row("BC", 1, bc_few_gap),
            row("BC", 200, bc_many_gap),
            row("PPO behaviour (online)", 1, [2.0, 1.0, 3.0]),
            row("PPO behaviour (online)", 200, [0.0, -1.0, 1.0]),
        ],
        "seconds": 600.0,
        "cpu_seconds": 900.0,
        "machine": {"cpu": {"summary": "AMD EPYC (AVX512-BF16)"}},
        "precision": {"resolved": precision},
        "plot": "outputs/qs/quickstart.png",
    }


def test_table_says_which_runs_have_their_intervals_apart(tmp_path):
    files = []
    for name, summary in {
        "a": _summary(0, "bf16-mixed", [3.0, 2.0, 4.0], [0.5, -0.5, 1.5]),  # apart
        "b": _summary(1, "bf16-mixed", [1.0, 0.0, 2.0], [0.5, -0.5, 1.5]),  # overlap
    }.items():
        files.append(tmp_path / f"{name}.json")
        files[-1].write_text(json.dumps(summary))
    quickstart_runs.main([str(f) for f in files] + ["--out", str(tmp_path / "out")])
    lines = (tmp_path / "out" / "table.md").read_text().splitlines()[2:]
    assert len(lines) == 2
    assert "| yes |" in lines[0] and lines[0].startswith("| 0 |")
    assert "| no |" in lines[1] and lines[1].startswith("| 1 |")
    copies = sorted(p.name for p in (tmp_path / "out" / "runs").iterdir())
    assert copies == ["bf16-mixed_seed0.json", "bf16-mixed_seed1.json"]
    # the committed copies rebuild the same table
    before = (tmp_path / "out" / "table.md").read_text()
    quickstart_runs.main(
        [str(p) for p in sorted((tmp_path / "out" / "runs").iterdir())] + ["--out", str(tmp_path / "out")]
    )
    assert (tmp_path / "out" / "table.md").read_text() == before


def test_a_file_that_is_not_a_summary_is_one_line(tmp_path, capsys):
    bad = tmp_path / "x.json"
    bad.write_text(json.dumps({"rows": []}))
    with pytest.raises(SystemExit) as exit_:
        quickstart_runs.main([str(bad), "--out", str(tmp_path / "out")])
    assert exit_.value.code == 2
    assert "x.json: not a quickstart.json" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_each_bc_runs_results_json_is_committed_beside_its_summary(tmp_path):
    summary = _summary(0, "32-true", [3.0, 2.0, 4.0], [0.5, -0.5, 1.5])
    summary["plot"] = "outputs/qs/quickstart.png"
    summary["runs"] = {n: {"results": f"outputs/qs/levels{n}/bc/results.json"} for n in ("1", "200")}
    run = tmp_path / "qs"
    for n in ("1", "200"):
        (run / f"levels{n}" / "bc").mkdir(parents=True)
        (run / f"levels{n}" / "bc" / "results.json").write_text(json.dumps({"seed": 0, "levels": n}))
    (run / "quickstart.json").write_text(json.dumps(summary))
    quickstart_runs.main([str(run / "quickstart.json"), "--out", str(tmp_path / "out")])
    copied = tmp_path / "out" / "runs" / "32-true_seed0_levels200" / "results.json"
    assert json.loads(copied.read_text()) == {"seed": 0, "levels": "200"}
