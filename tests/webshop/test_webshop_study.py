"""The WebShop study's report (gendgrl.report.webshop_study): phase 1's learning-rate rule reads validation
curves only, the table's intervals come from seeds and goals, the verdicts follow the stated rules, and the
baselines are played on the runs' shop once and cached."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from gendgrl.report import webshop_study as study

ENV = {"num_products": 1000, "catalogue_seed": 0, "tagger": "heuristic", "search": "bm25", "catalogue": None,
       "cache_dir": None, "query": {"source": "rule"}, "split_stops": None, "step_limit": 15,
       "reduce_actions": True, "val_goals": 5, "eval_goals": 8, "human_goals": True, "price_seed": 0,
       "splits": {"train": {"name": "train_eval"}, "val": {"name": "validation"},
                  "test": {"name": "test"}}}  # fmt: skip


def _points(scores: list[float], goals: int = 5) -> list[dict]:
    return [{"epoch": k, "updates": 100 * (k + 1), "time": float(k), "eval_seconds": 0.1, "return": s,
             "success_rate": 0.0, "purchase_rate": 100.0, "returns": [s] * goals,
             "goal_indices": list(range(goals)),
             "held_out_accuracy": {"accuracy_product": 0.1 * k, "accuracy_buy": 1.0}}
            for k, s in enumerate(scores)]  # fmt: skip


def _results(test: list[float], bought: float = 100.0) -> dict:
    split = {"returns": [x / 10 for x in test], "purchase_rate": bought, "success_rate": 0.0,
             "never_buys": bought == 0.0}  # fmt: skip
    return {"splits": {"test": split, "train": dict(split)}, "checkpoint": {"global_step": 300}}


def make_run(
    root: Path, algo: str, lr: float, seed: int, scores: list[float], test=None, bought=100.0
) -> Path:
    folder = root / algo / f"lr{lr:g}" / f"seed{seed}"
    folder.mkdir(parents=True)
    (folder / "run.json").write_text(json.dumps({"algo": algo, "seed": seed, "lr": lr, "env": ENV}))
    (folder / "curve.json").write_text(json.dumps({"game": "webshop", "split": {"name": "val"},
                                                   "points": _points(scores)}))  # fmt: skip
    if test is not None:
        (folder / "results.json").write_text(json.dumps(_results(test, bought)))
    return folder


def test_phase_one_chooses_the_higher_plateau_of_the_last_three_validation_scores(tmp_path):
    # 2e-4 has the best single evaluation, 5e-5 the higher last three
    make_run(tmp_path, "bc", 5e-5, 0, [10, 20, 40, 41, 42, 43], test=[0.0] * 8)
    make_run(tmp_path, "bc", 2e-4, 0, [10, 60, 44, 30, 30, 30], test=[100.0] * 8)  # its test score is unread
    choice = study.select_lr(study.find_runs(tmp_path))
    assert choice["chosen_lr"] == 5e-5
    assert choice["candidates"]["5e-05"]["plateau"] == pytest.approx(42.0)
    assert choice["candidates"]["0.0002"]["plateau"] == pytest.approx(30.0)


def test_a_tie_goes_to_the_papers_rate_and_an_unfinished_phase_is_refused(tmp_path, capsys):
    make_run(tmp_path, "bc", 2e-4, 0, [30, 30, 30], test=[0.0] * 8)
    make_run(tmp_path, "bc", 5e-5, 0, [30, 30, 30], test=[0.0] * 8)
    assert study.select_lr(study.find_runs(tmp_path))["chosen_lr"] == 5e-5
    make_run(tmp_path / "more", "bc", 1e-3, 0, [30, 30])  # still running: no results.json
    with pytest.raises(SystemExit) as exit_:
        study.main([str(tmp_path), "--select"])
    assert exit_.value.code == 2
    assert "phase 1 is not finished" in capsys.readouterr().err
    with pytest.raises(
        study.StudyError, match="phase 1 is not finished: lr 5e-05: 3 evaluations.*lr 0.001: 2"
    ):
        study.select_lr(study.find_runs(tmp_path))


def _cached_baselines(out: Path, rule: list[float], random: list[list[float]]) -> None:
    names = study.SHOP_KEYS
    played = {
        "random": [{"scores": r, "bought": [True] * len(r)} for r in random],
        "rule": [{"scores": rule, "bought": [True] * len(rule)}],
        "expert": [{"scores": [100.0] * len(rule), "bought": [True] * len(rule)}],
    }
    goals = {"val": list(range(5)), "test": list(range(len(rule))), "train": list(range(len(rule)))}
    record = {"key": {k: ENV.get(k) for k in names}, "goals": goals,
              "baselines": {split: played for split in ("test", "train", "val")}}  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)
    (out / "baselines.json").write_text(json.dumps(record))


def test_the_table_and_verdicts_follow_the_stated_rules(tmp_path):
    runs, out = tmp_path / "runs", tmp_path / "out"
    rng = np.random.default_rng(0)
    rule = list(rng.choice([0.0, 50.0, 60.0], size=40))  # about 37 +- 8
    random = [list(rng.choice([0.0, 30.0], size=40)) for _ in range(3)]  # about 15
    _cached_baselines(out, rule, random)
    for seed in range(3):
        make_run(runs, "bc", 5e-5, seed, [50, 60, 70], test=[80.0, 90.0] * 20)  # far above the rule
        make_run(runs, "bcq", 5e-5, seed, [0, 0, 0], test=[0.0] * 40, bought=0.0)  # never buys
        make_run(runs, "cql", 5e-5, seed, [20, 30, 40], test=[40.0, 50.0] * 20, bought=90.0)
    study.main([str(runs), "--out", str(out)])
    report = json.loads((out / "study.json").read_text())
    verdicts = report["verdicts"]
    assert verdicts["bc (lr 5e-05)"] == "above the rule baseline (intervals apart)"
    assert (
        verdicts["bcq (lr 5e-05)"].startswith("does not buy")
        and "never buys in a seed" in verdicts["bcq (lr 5e-05)"]
    )
    assert (
        verdicts["cql (lr 5e-05)"].startswith("buys")
        and "; above random clicking" in verdicts["cql (lr 5e-05)"]
    )
    bc = report["rows"]["bc (lr 5e-05)"]["test"]
    assert bc["mean"] == pytest.approx(85.0) and bc["low"] < 85.0 < bc["high"]  # goals resampled: not a point
    assert report["rows"]["rule"]["test"]["mean"] == pytest.approx(np.mean(rule))
    table = (out / "study.md").read_text()
    assert "| bc (lr 5e-05) | 3 | 85.0 [" in table and "| random | 3 |" in table
    assert table.splitlines()[5].endswith("| 300, 300, 300 |")  # BC's row: each seed's checkpoint
    assert (out / "study.png").stat().st_size > 0
    curve = report["rows"]["bc (lr 5e-05)"]["curve"]
    assert [c["updates"] for c in curve] == [100, 200, 300]
    assert curve[2]["held_out_accuracy"]["product"] == pytest.approx(0.2)


def test_bc_inside_the_rules_interval_is_not_separated_and_one_below_is_below(tmp_path):
    rule = [0.0, 100.0] * 20  # 50, wide
    verdicts = {}
    for name, score in (("inside", 50.0), ("below", 1.0)):
        runs, out = tmp_path / name / "runs", tmp_path / name / "out"
        _cached_baselines(out, rule, [[0.0] * 40] * 3)
        for seed in range(3):
            make_run(runs, "bc", 5e-5, seed, [1, 2, 3], test=[score] * 40)
        study.main([str(runs), "--out", str(out)])
        verdicts[name] = json.loads((out / "study.json").read_text())["verdicts"]["bc (lr 5e-05)"]
    assert verdicts == {"inside": "not separated from the rule baseline",
                        "below": "below the rule baseline (intervals apart)"}  # fmt: skip


def test_a_verdict_from_fewer_than_three_seeds_is_provisional_and_never_buying_is_named(tmp_path):
    runs, out = tmp_path / "runs", tmp_path / "out"
    _cached_baselines(out, [50.0] * 40, [[0.0] * 40] * 3)
    make_run(runs, "bc", 5e-5, 0, [1, 2, 3], test=[0.0] * 40, bought=0.0)
    make_run(runs, "bc", 5e-5, 1, [1, 2, 3])  # still running
    study.main([str(runs), "--out", str(out)])
    verdict = json.loads((out / "study.json").read_text())["verdicts"]["bc (lr 5e-05)"]
    assert (
        verdict
        == "provisional, 1 of 3 seeds: below the rule baseline (intervals apart) (never buys in a seed)"
    )


def test_two_rates_without_phase_ones_recorded_choice_are_refused(tmp_path, capsys):
    runs, out = tmp_path / "runs", tmp_path / "out"
    _cached_baselines(out, [50.0] * 40, [[0.0] * 40] * 3)
    make_run(runs, "bc", 5e-5, 0, [1, 2, 3], test=[50.0] * 40)
    make_run(runs, "bc", 2e-4, 0, [1, 2, 3], test=[50.0] * 40)
    with pytest.raises(SystemExit) as exit_:
        study.main([str(runs), "--out", str(out)])
    assert exit_.value.code == 2 and "record phase 1's choice first" in capsys.readouterr().err
    assert not (out / "study.json").exists()


def test_the_paired_difference_with_the_rule_is_per_goal(tmp_path):
    runs, out = tmp_path / "runs", tmp_path / "out"
    rule = [0.0, 100.0] * 20  # the rule gets every other goal right
    _cached_baselines(out, rule, [[0.0] * 40] * 3)
    for seed in range(3):
        make_run(runs, "bc", 5e-5, seed, [1, 2, 3], test=[r + 1.0 if r == 0 else r for r in rule])
    study.main([str(runs), "--out", str(out)])
    paired = json.loads((out / "study.json").read_text())["paired_with_rule"]["bc (lr 5e-05)"]
    # one point above the rule on half the goals and equal on the rest: 0.5
    assert paired["mean"] == pytest.approx(0.5) and 0.0 < paired["low"] <= 0.5 <= paired["high"] < 1.0


def test_committed_copies_rebuild_the_same_report(tmp_path):
    runs, out = tmp_path / "multirun", tmp_path / "docs"
    _cached_baselines(out, [40.0, 50.0] * 20, [[10.0, 20.0] * 20] * 3)
    for seed in range(2):
        make_run(runs, "bc", 5e-5, seed, [50, 60], test=[60.0, 70.0] * 20)
    make_run(runs, "cql", 5e-5, 0, [10, 20])  # unfinished: copied, counted, not in the verdicts
    study.main([str(runs), "--out", str(out), "--copy-runs"])
    first = json.loads((out / "study.json").read_text())
    assert sorted(p.parent.name for p in (out / "runs").rglob("curve.json")) == ["seed0", "seed0", "seed1"]
    assert "| cql (lr 5e-05) | 0 of 1 finished |" in (out / "study.md").read_text()
    study.main([str(out / "runs"), "--out", str(out)])
    assert json.loads((out / "study.json").read_text()) == first


def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_:
        study.main([str(tmp_path), "--out", str(tmp_path / "out")])
    assert exit_.value.code == 2 and "no WebShop run with a curve.json under" in capsys.readouterr().err
    folder = make_run(tmp_path, "bc", 5e-5, 0, [1, 2])
    (folder / "curve.json").write_text("{not json")
    with pytest.raises(SystemExit):
        study.main([str(tmp_path), "--out", str(tmp_path / "out")])
    assert "unreadable run (JSONDecodeError" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        study.main([str(tmp_path)])
    assert "pass --out OUT" in capsys.readouterr().err


def test_the_baselines_are_played_on_the_runs_shop_once_and_cached(tmp_path, monkeypatch):
    runs, out = tmp_path / "runs", tmp_path / "out"
    make_run(runs, "bc", 5e-5, 0, [1, 2], test=[0.0] * 8)
    found = study.find_runs(runs)
    lines = study.baselines(found, out)
    test = lines["baselines"]["test"]
    assert len(lines["goals"]["test"]) == 8 and len(lines["goals"]["val"]) == 5  # eval_goals, val_goals
    assert len(test["random"]) == 3 and all(len(p["scores"]) == 8 for p in test["random"])
    assert np.mean(test["expert"][0]["scores"]) > np.mean(test["rule"][0]["scores"])  # the upper bound
    assert all(test["rule"][0]["bought"])  # the rule always buys
    import gendgrl.envs.webshop.factory as factory

    monkeypatch.setattr(factory, "make_shop", lambda env: pytest.fail("played again instead of cached"))
    assert study.baselines(found, out) == lines


def _complete_results() -> dict:
    return _results([10.0] * 8)


@pytest.mark.parametrize(
    ("damage", "named"),
    [
        (
            lambda f: (f / "run.json").write_text(json.dumps({"algo": "bc"})),
            "run.json: unreadable run (KeyError",
        ),
        (lambda f: (f / "run.json").write_text("[1]"), "run.json: unreadable run (TypeError"),
        (
            lambda f: (f / "results.json").write_text(json.dumps({"splits": {}})),
            "results.json: unreadable run",
        ),
        (
            lambda f: (f / "results.json").write_text(json.dumps({"splits": {"test": {"returns": [1]}}})),
            "results.json: unreadable run (KeyError: 'purchase_rate')",
        ),
        (lambda f: _drop_from_first_point(f, "purchase_rate"), "curve.json: unreadable run (KeyError"),
        (lambda f: _drop_from_first_point(f, "held_out_accuracy"), "curve.json: unreadable run (KeyError"),
    ],
)
def test_a_run_whose_files_lack_what_the_report_reads_is_named_in_one_line(tmp_path, capsys, damage, named):
    runs, out = tmp_path / "runs", tmp_path / "out"
    _cached_baselines(out, [10.0] * 8, [[0.0] * 8] * 3)
    folder = make_run(runs, "bc", 5e-5, 0, [1, 2, 3], test=[0.0] * 8)
    make_run(runs, "bc", 2e-4, 0, [1, 2, 3], test=[0.0] * 8)
    damage(folder)
    for args in ([str(runs), "--select"], [str(runs), "--out", str(out)]):
        with pytest.raises(SystemExit) as exit_:
            study.main(args)
        err = capsys.readouterr().err
        assert exit_.value.code == 2 and len(err.strip().splitlines()) == 1
        assert f"bc/lr5e-05/seed0/{named}" in err
    assert not (out / "study.json").exists()


def _drop_from_first_point(folder: Path, key: str) -> None:
    curve = json.loads((folder / "curve.json").read_text())
    del curve["points"][0][key]
    (folder / "curve.json").write_text(json.dumps(curve))


def test_a_run_found_twice_is_refused_not_counted_as_two_seeds(tmp_path, capsys):
    # e.g. the report's own copies under the sweep folder, or a run copied by hand beside its original
    make_run(tmp_path, "bc", 5e-5, 0, [1, 2, 3], test=[0.0] * 8)
    make_run(tmp_path / "copy", "bc", 5e-5, 0, [1, 2, 3], test=[0.0] * 8)
    with pytest.raises(SystemExit) as exit_:
        study.main([str(tmp_path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and "are both bc at lr 5e-05, seed 0" in err


def test_runs_on_another_shop_are_refused(tmp_path, capsys):
    make_run(tmp_path, "bc", 5e-5, 0, [1, 2, 3], test=[0.0] * 8)
    other = make_run(tmp_path, "bc", 2e-4, 0, [1, 2, 3], test=[0.0] * 8)
    record = json.loads((other / "run.json").read_text())
    record["env"] = {**ENV, "val_goals": 30}
    (other / "run.json").write_text(json.dumps(record))
    with pytest.raises(SystemExit) as exit_:
        study.main([str(tmp_path), "--select"])
    assert exit_.value.code == 2 and "different shops" in capsys.readouterr().err


def test_the_table_says_how_many_runs_have_not_finished(tmp_path):
    runs, out = tmp_path / "runs", tmp_path / "out"
    _cached_baselines(out, [10.0] * 8, [[0.0] * 8] * 3)
    make_run(runs, "bc", 5e-5, 0, [1, 2, 3], test=[0.0] * 8)
    make_run(runs, "bc", 5e-5, 1, [1, 2])  # still running
    study.main([str(runs), "--out", str(out)])
    assert "| bc (lr 5e-05) | 1 of 2 finished | 0.0 [" in (out / "study.md").read_text()


def test_an_unreadable_baselines_cache_is_played_again(tmp_path, monkeypatch):
    from gendgrl.envs.webshop import factory

    class WouldPlay(Exception):
        pass

    def make_shop(env):
        raise WouldPlay

    runs, out = tmp_path / "runs", tmp_path / "out"
    found = study.find_runs(make_run(runs, "bc", 5e-5, 0, [1, 2, 3], test=[0.0] * 8).parent)
    out.mkdir()
    monkeypatch.setattr(factory, "make_shop", make_shop)
    for cache in ("{half a fi", json.dumps({"key": study._shop_key(ENV)}), "[]"):  # cut, incomplete, other
        (out / "baselines.json").write_text(cache)
        with pytest.raises(WouldPlay):  # played again, not a JSONDecodeError / KeyError
            study.baselines(found, out)
    _cached_baselines(out, [10.0] * 8, [[0.0] * 8] * 3)  # a complete cache of this shop: read, not played
    assert study.baselines(found, out)["baselines"]["test"]["rule"][0]["scores"] == [10.0] * 8


def test_copy_runs_twice_gives_the_same_copies_and_the_same_study(tmp_path):
    runs, out = tmp_path / "runs", tmp_path / "out"
    _cached_baselines(out, [10.0] * 8, [[0.0] * 8] * 3)
    for seed in range(2):
        make_run(runs, "bc", 5e-5, seed, [1, 2, 3], test=[float(seed)] * 8)
    study.main([str(runs), "--out", str(out), "--copy-runs"])
    first = {p.relative_to(out): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}
    study.main([str(runs), "--out", str(out), "--copy-runs"])
    study.main([str(out / "runs"), "--out", str(out)])  # rebuilt from the copies
    again = {p.relative_to(out): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}
    assert set(first) == set(again) and not [p for p in again if p.name.endswith(".tmp")]
    assert first[Path("study.json")] == again[Path("study.json")]
    copied = Path("runs/bc/lr5e-05/seed1/results.json")
    assert first[copied] == again[copied] == (runs / "bc" / "lr5e-05" / "seed1" / "results.json").read_bytes()


def test_phase_ones_other_rate_is_shown_but_draws_no_verdict(tmp_path):
    runs, out = tmp_path / "runs", tmp_path / "out"
    _cached_baselines(out, [10.0] * 8, [[0.0] * 8] * 3)
    make_run(runs, "bc", 5e-5, 0, [30, 30, 30], test=[0.0] * 8)
    make_run(runs, "bc", 2e-4, 0, [1, 2, 3], test=[90.0] * 8)  # lost on validation, better on test
    study.main([str(runs), "--select", "--out", str(out)])
    study.main([str(runs), "--out", str(out)])
    report = json.loads((out / "study.json").read_text())
    assert report["verdicts"] == {
        "bc (lr 5e-05)": "provisional, 1 of 3 seeds: below the rule baseline (intervals apart)"
    }
    assert "| bc (lr 0.0002), not chosen in phase 1 | 1 | 90.0 [" in (out / "study.md").read_text()
    (out / "selection.json").write_text("{")
    with pytest.raises(SystemExit) as exit_:
        study.main([str(runs), "--out", str(out)])
    assert exit_.value.code == 2
