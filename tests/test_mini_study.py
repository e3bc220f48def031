"""The paper's findings at CPU scale (conf/experiment/mini_all.yaml): the study's grid, its three data
conditions, their per-epoch target-network rule, and a cell trained end to end from the data it collects."""

from __future__ import annotations

import contextlib
import io
import json
import re

import pytest
from hydra import compose, initialize_config_dir
from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
from hydra.core.override_parser.overrides_parser import OverridesParser
from omegaconf import OmegaConf
from tiny_runs import CONF_DIR

from gendgrl import shipped_policy
from gendgrl.data.modules import DatasetNotFoundError
from gendgrl.sweep_stores import store_overrides
from gendgrl.train import train

ALGOS = ["bc", "bct", "dt", "bcq", "cql", "iql"]


def _refused(main, argv, message):
    """The command exits 2 with one line on stderr that matches `message` (a user error, no traceback)."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2, stop.value.code
    assert re.search(message, err.getvalue()) and err.getvalue().count("\n") == 1, err.getvalue()


def _compose(*overrides: str, hydra: bool = False):
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        return compose("train", overrides=["paths.output_dir=unused", *overrides], return_hydra_config=hydra)


def _settings(*overrides: str) -> dict:
    return OmegaConf.to_container(_compose("experiment=mini_all", *overrides), resolve=True)


def _jobs(experiment: str) -> list[list[str]]:
    cfg = _compose(f"experiment={experiment}", hydra=True)
    params = [f"{k}={v}" for k, v in cfg.hydra.sweeper.params.items()]
    (jobs,) = BasicSweeper.split_arguments(OverridesParser.create().parse_overrides(params), None)
    return jobs


def test_the_study_is_every_algorithm_in_every_condition_with_three_seeds():
    jobs = _jobs("mini_all")
    cells = {tuple(sorted(job)) for job in jobs}
    assert len(jobs) == len(cells) == 3 * len(ALGOS) * 3
    for condition in ("levels200", "levels10", "level40_mixed"):
        for algo in ALGOS:
            seeds = [j for j in jobs if f"mini_condition={condition}" in j and f"algo={algo}" in j]
            assert sorted(s for j in seeds for s in j if s.startswith("seed=")) == [
                "seed=0",
                "seed=1",
                "seed=2",
            ]
    # the parts are slices of the same grid
    assert {tuple(j) for j in _jobs("mini_expert")} == {
        tuple(j) for j in jobs if "mini_condition=levels200" in j
    }
    assert (
        len(_jobs("mini_levels")) == 2 * len(ALGOS) * 3 and len(_jobs("mini_single_level")) == len(ALGOS) * 3
    )
    # one store per condition, collected once before the jobs start
    cfg = _compose("experiment=mini_all", hydra=True)
    cfg.hydra.overrides.task = ["experiment=mini_all"]
    assert len(store_overrides(cfg)) == 3


def test_a_part_trains_exactly_what_the_whole_study_trains():
    for part, condition in (("mini_expert", "levels200"), ("mini_single_level", "level40_mixed")):
        alone = OmegaConf.to_container(
            _compose(f"experiment={part}", f"mini_condition={condition}", "algo=cql"), resolve=True
        )
        assert alone == _settings(f"mini_condition={condition}", "algo=cql")


def test_the_study_its_parts_and_a_rerun_share_run_folders_and_other_settings_get_their_own():
    def folder(*overrides: str) -> str:
        return OmegaConf.select(_compose(*overrides, hydra=True), "hydra.sweep.subdir")

    cell = ["mini_condition=levels10", "algo=cql", "seed=1", "ckpt_path=last"]
    assert folder("experiment=mini_all", *cell) == "starpilot/procgen_mini_levels10/cql/seed1"
    assert folder("experiment=mini_levels", *cell) == folder("experiment=mini_all", *cell[:3])
    assert folder("experiment=mini_all", *cell, "algo.module.alpha=8") == (
        "starpilot/procgen_mini_levels10/cql/algo.module.alpha=8/seed1"
    )
    assert _compose("experiment=mini_single_level", hydra=True).hydra.sweep.dir == "multirun/mini"


def test_the_few_level_condition_differs_from_the_many_level_one_only_in_its_training_levels():
    many, few = _settings("mini_condition=levels200"), _settings("mini_condition=levels10")
    assert few["env"]["splits"]["train"] == {"name": "train", "start": 0, "stop": 10}
    assert (
        few["env"]["splits"]["val"]
        == many["env"]["splits"]["val"]
        == {"name": "val", "start": 200, "stop": 250}
    )
    assert few["env"]["splits"]["test"] == many["env"]["splits"]["test"]
    assert few["dataset"]["collect"]["overrides"] == [
        "recipe.levels.stop=10", "recipe.num_transitions=10000", "num_envs=16"
    ]  # fmt: skip
    assert many["dataset"]["collect"]["overrides"][1:] == few["dataset"]["collect"]["overrides"][1:]
    assert few["dataset"]["store_dir"] != many["dataset"]["store_dir"]
    assert (few["report"]["x"], many["report"]["x"]) == (10, 200)
    assert many["algo"]["epochs"] == few["algo"]["epochs"] == 3


def test_the_single_level_condition_trains_validates_and_tests_on_level_40_from_two_policies():
    single = _settings("mini_condition=level40_mixed", "algo=iql")
    level40 = {"start": 40, "stop": 41}
    assert all(
        {k: v for k, v in split.items() if k in level40} == level40
        for split in single["env"]["splits"].values()
    )
    assert single["dataset"]["selection"]["levels"] == [40]
    sources = single["dataset"]["collect"]["sources"]
    assert [s["checkpoint"] for s in sources] == ["final", shipped_policy("starpilot", "suboptimal")]
    assert [s["fraction"] for s in sources] == [0.5, 0.5]
    # IQL uses Polyak averaging on a single level, as in the paper, with tau scaled to the epoch
    assert single["algo"]["module"]["target_update"] == "polyak"
    assert single["algo"]["module"]["tau"] == pytest.approx(1 - (1 - 0.005) ** 10, abs=1e-4)


@pytest.mark.parametrize(
    "algo, condition, period",
    [
        ("cql", "levels200", 10),
        ("bcq", "levels10", 10),
        ("iql", "levels200", 1),
        ("cql", "level40_mixed", 100),
    ],
)
def test_target_networks_are_copied_as_often_per_epoch_as_in_the_paper(algo, condition, period):
    module = _settings(f"mini_condition={condition}", f"algo={algo}")["algo"]["module"]
    assert module["target_update"] == "hard" and module["target_update_freq"] == period
    paper = _compose(f"algo={algo}").algo.module.target_update_freq
    transitions, batch = 10_000, _settings(f"algo={algo}")["algo"]["batch_size"]
    paper_transitions = 100_000 if condition == "level40_mixed" else 1_000_000
    # copies per epoch: the paper's (its dataset / batch / period) and ours agree within rounding
    assert transitions / batch / period == pytest.approx(paper_transitions / batch / paper, rel=0.05)


@pytest.mark.parametrize(
    "game, missing",
    [("maze", r"ppo_maze.pt \(checkpoint\), which does not exist"),
     ("coinrun", r"ppo_coinrun_suboptimal.pt \(sources\[1\]\), which does not exist")],
)  # fmt: skip
def test_a_missing_policy_is_named_with_the_shipped_ones_before_any_work(tmp_path, game, missing):
    from hydra.utils import instantiate

    cfg = _compose(
        "experiment=mini_all",
        "mini_condition=level40_mixed",
        f"env.game={game}",
        f"paths.data_dir={tmp_path}",
    )
    datamodule = instantiate(cfg.dataset, _convert_="all")
    with pytest.raises(DatasetNotFoundError, match=missing + r" \(not shipped: the shipped policy files are"):
        datamodule.check_available()
    assert not any(tmp_path.iterdir())


@pytest.mark.slow
def test_a_single_level_cell_collects_its_mixed_data_and_trains(tmp_path):
    cfg = _compose(
        "experiment=mini_all",
        "mini_condition=level40_mixed",
        "algo=cql",
        f"paths.data_dir={tmp_path / 'data'}",
        f"paths.output_dir={tmp_path / 'run'}",
        'dataset.collect.overrides=["recipe.num_transitions=300","num_envs=4","threads=1"]',
        "env.max_episode_steps=30",
        "callbacks.online_evaluation.episodes=2",
        "callbacks.online_evaluation.num_envs=2",
        "final_eval.episodes=2",
        "final_eval.num_envs=2",
        "algo.epochs=1",
        "dataset.steps_per_epoch=2",
        "algo.batch_size=16",
        "logger=none",
        "~callbacks.progress_bar",
        "trainer.enable_progress_bar=false",
    )
    results = train(cfg)
    assert set(results["splits"]) == {"train", "test"}
    manifest = json.loads(
        (tmp_path / "data/procgen/mini_mixed_level40_n10000/starpilot.collection.json").read_text()
    )
    assert [s["selector"] for s in manifest["sources"]] == ["final", "file"]
    assert manifest["sources"][1]["path"].endswith("ppo_starpilot_suboptimal.pt")
    assert manifest["levels"]["start"] == 40 and manifest["levels"]["stop"] == 41
    assert manifest["transitions"] >= 300


def _report(**cells) -> dict:
    """A report whose every (dataset, algo, split) IQM is 0.5 [0.4, 0.6], except `cells`:
    `<condition>_<algo>_<split>=(iqm, low, high)`."""
    from gendgrl.report import findings as f

    rows = []
    for condition, dataset in (("many", f.MANY), ("few", f.FEW), ("single", f.SINGLE)):
        for algo in f.ALGOS:
            for split in ("train", "test", "gap"):
                iqm, low, high = cells.get(f"{condition}_{algo}_{split}", (0.5, 0.4, 0.6))
                row = {"experiment": "mini", "dataset": dataset, "algo": algo, "split": split, "iqm": iqm,
                       "iqm_ci": [low, high], "interval": "ci95"}  # fmt: skip
                rows.append(row)
    return {"aggregate": rows}


def test_findings_follow_the_rules_fixed_before_the_results():
    from gendgrl.report.findings import findings

    result = findings(_report())  # every interval overlaps every other, and every gap lies above 0
    assert {k: v["verdict"] for k, v in result.items()} == {
        "F1": "inconclusive", "F2": "inconclusive", "F3": "inconclusive", "F4": "reproduced"
    }  # fmt: skip
    below = {f"many_{a}_test": (0.1, 0.05, 0.2) for a in ("bcq", "cql", "iql")}
    assert findings(_report(**below))["F1"]["verdict"] == "reproduced"
    # one offline RL method clearly above BC is enough to say "not reproduced"
    reversed_ = {**below, "many_iql_test": (0.9, 0.8, 0.95)}
    assert findings(_report(**reversed_))["F1"]["verdict"] == "not reproduced"
    # F2 needs BC's test return higher and its gap lower with 200 levels, both apart
    f2 = {"few_bc_test": (0.2, 0.1, 0.3), "few_bc_gap": (0.9, 0.8, 0.95)}
    assert findings(_report(**f2))["F2"]["verdict"] == "reproduced"
    assert findings(_report(few_bc_test=(0.2, 0.1, 0.3)))["F2"]["verdict"] == "inconclusive"
    # F4: a gap whose interval holds 0 makes it inconclusive; one below 0, not reproduced
    assert findings(_report(many_dt_gap=(0.0, -0.1, 0.1)))["F4"]["verdict"] == "inconclusive"
    assert findings(_report(many_dt_gap=(-0.2, -0.3, -0.1)))["F4"]["verdict"] == "not reproduced"
    f3 = findings(_report(single_cql_test=(0.9, 0.8, 0.95), single_iql_test=(0.1, 0.0, 0.2)))["F3"]
    assert [c["verdict"] for c in f3["comparisons"]] == ["reproduced", "not reproduced"]


def test_a_comparison_with_a_one_trajectory_side_is_degenerate_and_never_decides():
    from gendgrl.report.findings import findings

    # CQL clearly above BC on level 40, but BC's test episodes were one trajectory replayed in a run
    cells = {"single_cql_test": (0.9, 0.8, 0.95), "single_iql_test": (0.9, 0.8, 0.95)}
    report = _report(**cells)
    assert findings(report)["F3"]["verdict"] == "reproduced"
    for row in report["aggregate"]:
        if (row["dataset"], row["algo"], row["split"]) == (findings.__globals__["SINGLE"], "bc", "test"):
            row.update(one_trajectory_runs=1, runs=3)
    f3 = findings(report)["F3"]
    assert [c["verdict"] for c in f3["comparisons"]] == ["degenerate", "degenerate"]
    assert "second: 1 of 3 runs one trajectory" in f3["comparisons"][0]["measured"]
    assert f3["verdict"] == "inconclusive"


def test_a_condition_not_yet_run_leaves_only_its_findings_unmeasured(tmp_path):
    from gendgrl.report.findings import FEW, SINGLE, main

    report = _report(**{f"many_{a}_test": (0.1, 0.05, 0.2) for a in ("bcq", "cql", "iql")})
    report["aggregate"] = [r for r in report["aggregate"] if r["dataset"] != SINGLE]
    (tmp_path / "report.json").write_text(json.dumps(report))
    main([str(tmp_path)])
    result = json.loads((tmp_path / "findings.json").read_text())
    assert {k: v["verdict"] for k, v in result.items()} == {
        "F1": "reproduced", "F2": "inconclusive", "F3": "not measured yet", "F4": "reproduced"
    }  # fmt: skip
    assert f"no run of {SINGLE} in the report: run the whole study" in (tmp_path / "findings.md").read_text()
    # a report with none of the study's conditions is refused, not read as three unmeasured findings
    report["aggregate"] = [
        {**r, "dataset": "procgen_1m_expert"} for r in report["aggregate"] if r["dataset"] == FEW
    ]
    (tmp_path / "report.json").write_text(json.dumps(report))
    _refused(main, [str(tmp_path)], "no condition of the mini-study that a finding needs")
    # only the few-level condition: no finding can be measured, so none is written
    report["aggregate"] = [r for r in _report()["aggregate"] if r["dataset"] == FEW]
    (tmp_path / "report.json").write_text(json.dumps(report))
    _refused(main, [str(tmp_path)], "no condition of the mini-study that a finding needs")


@pytest.mark.parametrize(
    "iqm_ci, message",
    [([0.1, float("nan")], r"aggregate\[5\].iqm_ci is \[0.1, nan\]: .* two finite numbers"),
     ([0.6, 0.4], r"aggregate\[5\].iqm_ci is \[0.6, 0.4\]: .* low end above its high end"),
     (None, r"aggregate\[5\].iqm_ci is None"), ([0.4], r"aggregate\[5\].iqm_ci is \[0.4\]")],
)  # fmt: skip
def test_a_report_row_the_rules_cannot_read_is_refused_and_the_old_findings_kept(tmp_path, iqm_ci, message):
    from gendgrl.report.findings import main

    (tmp_path / "findings.md").write_text("the last findings")
    report = _report()
    report["aggregate"][5]["iqm_ci"] = iqm_ci
    (tmp_path / "report.json").write_text(json.dumps(report))
    _refused(main, [str(tmp_path)], message)
    for broken in ("{not json", "[1, 2]"):
        (tmp_path / "report.json").write_text(broken)
        _refused(main, [str(tmp_path)], "not JSON|not a gendgrl-report report.json")
    assert (tmp_path / "findings.md").read_text() == "the last findings"


def test_the_findings_table_gives_the_numbers_each_verdict_rests_on():
    from gendgrl.report.findings import findings, markdown

    below = {f"many_{a}_test": (0.1, 0.05, 0.2) for a in ("bcq", "cql", "iql")}
    table = markdown(findings(_report(**below))).splitlines()
    f1_row = next(line for line in table if line.startswith("| F1"))
    assert "bc vs iql: " in f1_row and "[0.050, 0.200]" in f1_row
    assert "bct vs" not in f1_row  # the sequence models' pairs are beside the verdict, not under it


def test_findings_of_an_unfinished_study_say_what_is_missing(tmp_path):
    from gendgrl.report.findings import main

    report = _report()
    report["aggregate"] = [r for r in report["aggregate"] if r["algo"] != "iql"]
    (tmp_path / "report.json").write_text(json.dumps(report))
    _refused(main, [str(tmp_path)], r"no test row for iql on procgen_mini_levels200: run the whole study")
    assert not (tmp_path / "findings.md").exists()
    _refused(main, [str(tmp_path / "nowhere")], r"report.json does not exist: run `gendgrl-report")
    for broken, message in (
        ({"complete": False}, "incomplete study"),
        ({"aggregate": [{**r, "interval": "iqr"} for r in _report()["aggregate"]]}, "intervals are 'iqr'"),
        ({"aggregate": _report()["aggregate"] * 2}, "two train rows for bc"),
    ):
        (tmp_path / "report.json").write_text(json.dumps({**_report(), **broken}))
        _refused(main, [str(tmp_path)], message)
    # rows of another experiment on the same datasets are not the study's
    other = [{**r, "experiment": "ablation", "iqm_ci": [9.0, 9.5]} for r in _report()["aggregate"]]
    (tmp_path / "report.json").write_text(json.dumps({"aggregate": _report()["aggregate"] + other}))
    main([str(tmp_path)])
    assert json.loads((tmp_path / "findings.json").read_text())["F1"]["verdict"] == "inconclusive"


def test_the_study_time_sums_each_runs_invocations_and_skips_the_gaps_between_them(tmp_path):
    import os
    from datetime import datetime

    from benchmarks.study_time import main, measure

    def log(run, *lines):
        run.mkdir(parents=True)
        text = "".join(f"[2026-12-17 {t},000][{src}][INFO] - {msg}\n" for t, src, msg in lines)
        (run / "train.log").write_text(text)

    start = ("gendgrl.train", "accelerator cpu (requested auto)")
    done = tmp_path / "starpilot/levels10/bc/seed0"
    log(done, ("10:00:00", *start), ("10:20:00", "lightning", "epoch 1"),  # killed, resumed an hour later
        ("11:00:00", *start), ("11:04:00", "lightning", "`Trainer.fit` stopped"),
        # a rerun of the sweep hours later finds the run finished: seconds, not the hours since
        ("15:00:00", "gendgrl.runs", "run/results.json exists: the run is complete"))  # fmt: skip
    (done / "results.json").write_text("{}")
    finished = datetime(2026, 12, 17, 11, 5).timestamp()
    os.utime(done / "results.json", (finished, finished))
    log(tmp_path / "starpilot/levels10/bc/seed1", ("12:00:00", *start), ("12:30:00", "lightning", "epoch 0"))

    # a finished run whose log has no invocation start is listed, not counted as 0 minutes
    log(tmp_path / "starpilot/levels10/bc/seed2", ("13:00:00", "lightning", "epoch 0"))
    (tmp_path / "starpilot/levels10/bc/seed2/results.json").write_text("{}")

    out = measure(tmp_path)
    assert out["finished_runs"] == 1
    assert out["cells"]["starpilot/levels10/bc"]["mean_minutes"] == pytest.approx(25.0)
    assert out["run_hours"] == pytest.approx(25 / 60)
    assert out["unfinished"] == ["starpilot/levels10/bc/seed1"]
    (not_counted,) = out["not_counted"]
    assert not_counted.startswith(
        "starpilot/levels10/bc/seed2 (no line of its train.log starts an invocation"
    )
    # a TensorBoard file made hours from any start: the log is being read in another time zone
    (done / "tensorboard").mkdir()
    (done / "tensorboard" / f"events.out.tfevents.{int(finished) + 5 * 3600}.host.1.0").write_bytes(b"")
    _refused(main, [str(tmp_path)], r"disagree by -\d+\.\d h; read the log in the time zone it was written")
