"""The second mini-study's findings tool: verdicts from run folders by the fixed rules, its random baselines
cached, a rebuild from the committed copies, bad input refused in one line, and the detectability simulation.

The runs are results.json files of gendgrl.train's shape (a committed budget run's, with this study's
datasets, algorithms, seeds and splits); a pre-written baselines.json stands in for the random policy."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gendgrl.report import mini2
from gendgrl.report.aggregate import hierarchical_difference_interval, hierarchical_interval
from gendgrl.report.mini2 import FEW, FEW_MORE_DATA, MANY, SINGLE

PROJECT = Path(__file__).resolve().parents[1]
BUDGET_RUN = PROJECT / "docs/results/budget/runs/cql/seed0/results.json"
MULTI = ((0, 200), (250, None))
RANGES = {MANY: MULTI, FEW: ((0, 10), (250, None)), FEW_MORE_DATA: ((0, 10), (250, None)),
          SINGLE: ((40, 41), (40, 41))}  # fmt: skip
RANDOM = 2.0  # the stand-in random policy's mean return on every level range
EPISODES = 40

# (train, test) mean returns of a study whose every finding is reproduced
CLEAR = {
    **{(MANY, a): (25.0, 20.0) for a in ("bc", "bct", "dt")},
    **{(MANY, a): (15.0, 8.0) for a in ("bcq", "cql", "iql")},
    (FEW, "bc"): (30.0, 5.0),
    (FEW, "cql"): (30.0, 3.0),
    (FEW_MORE_DATA, "bc"): (30.0, 10.0),
    (FEW_MORE_DATA, "cql"): (30.0, 5.0),
    (SINGLE, "bc"): (10.0, 10.0),
    (SINGLE, "cql"): (20.0, 20.0),
    (SINGLE, "iql"): (20.0, 20.0),
}


def write_run(root, dataset, algo, seed, train, test, sd=1.0, one_trajectory=(), game="starpilot", also=None):
    """A finished run: `train` and `test` mean returns, episodes spread by `sd` (the same draws for every cell
    of one seed, so equal means give equal intervals); a split in `one_trajectory` replays one episode."""
    results = json.loads(BUDGET_RUN.read_text())
    results.update(algo=algo, seed=seed)
    results["dataset"]["name"] = dataset
    results["env"]["game"] = game
    noise = np.random.default_rng(seed).normal(size=EPISODES)
    splits = {}
    for name, mean, (start, stop) in zip(("train", "test"), (train, test), RANGES[dataset]):
        one = name in one_trajectory
        returns = [float(mean)] * EPISODES if one else [float(mean + sd * z) for z in noise]
        value = float(np.mean(returns))
        splits[name] = {"game": game, "split": {"start": start, "stop": stop, "any_level": False},
                        "episodes": EPISODES, "return_mean": value, "returns": returns,
                        "distinct_trajectories": 1 if one else EPISODES, "one_trajectory": one,
                        "levels_from": "data" if name == "train" else "split", "mean": value,
                        "std": float(np.std(returns)), "normalized_mean": value / 64.0}  # fmt: skip
    results["splits"] = splits
    if also is not None:  # (rule, train, test) of a second evaluation, or (rule, None, None): the run's own
        rule, also_train, also_test = also
        if also_train is None:
            results["also_evaluated"] = {"action_selection": rule, "same_as_first": True}
        else:
            shifted = {
                name: _shifted(split, mean)
                for (name, split), mean in zip(splits.items(), (also_train, also_test))
            }
            results["also_evaluated"] = {"action_selection": rule, "same_as_first": False, "splits": shifted}
    folder = root / dataset / algo / f"seed{seed}"
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "results.json").write_text(json.dumps(results))
    (folder / "curve.json").write_text(json.dumps({"game": game, "points": []}))
    (folder / "config_resolved.yaml").write_text(f"seed: {seed}\n")  # not copied: results.json says it all
    return folder


def _shifted(split, mean):
    """`split` played again with mean return `mean` (its episodes shifted): a second evaluation's split."""
    returns = [r - split["mean"] + mean for r in split["returns"]]
    value = float(np.mean(returns))
    return {**split, "returns": returns, "mean": value, "return_mean": value, "normalized_mean": value / 64.0}


def write_study(root, means=CLEAR, seeds=(0, 1, 2), changes=None):
    """Every cell of `means` for `seeds`; `changes[(dataset, algo, seed)]`: write_run's keywords."""
    for (dataset, algo), (train, test) in means.items():
        for seed in seeds:
            write_run(
                root, dataset, algo, seed, train, test, **(changes or {}).get((dataset, algo, seed), {})
            )
    return root


def write_baselines(out):
    keys = {(start, stop) for ranges in RANGES.values() for start, stop in ranges}
    entries = [
        {
            "key": {
                "game": "starpilot",
                "distribution_mode": "easy",
                "start": start,
                "stop": stop,
                "any_level": False,
                "episodes": 100,
            },
            "mean": RANDOM,
            "returns": [RANDOM],
        }  # fmt: skip
        for start, stop in sorted(keys, key=str)
    ]
    out.mkdir(parents=True, exist_ok=True)
    (out / "baselines.json").write_text(json.dumps({"random": entries}))


def report(root, out, *args):
    write_baselines(out)
    mini2.main([str(root), "--out", str(out), *args])
    return json.loads((out / "findings.json").read_text())


def by_label(finding):
    return {c["compare"]: c for c in finding["comparisons"]}


@pytest.fixture(scope="module")
def clear(tmp_path_factory):
    root = write_study(tmp_path_factory.mktemp("clear") / "multirun")
    out = root.parent / "out"
    return root, out, report(root, out, "--copy-runs")


def test_a_clear_study_reproduces_every_finding(clear, capsys):
    _, out, result = clear
    assert {k: f["verdict"] for k, f in result["findings"].items()} == dict.fromkeys(
        ("F1", "F2a", "F2b", "F3", "F4"), "reproduced"
    )
    f1 = result["findings"]["F1"]
    assert f1["headline"] == ["BC vs BCQ", "BC vs CQL", "BC vs IQL"] and len(f1["comparisons"]) == 9
    assert result["findings"]["F2a"]["headline"] == [
        "BC on MANY vs BC on FEW, test",
        "BC on MANY vs BC on FEW, gap",
    ]
    assert [c["relation"] for c in result["findings"]["F2b"]["context"]] == ["above", "above"]
    assert all(c["learned"] for c in result["cells"])
    bc = next(c for c in result["cells"] if (c["dataset"], c["algo"]) == (MANY, "bc"))
    assert bc["seeds"] == [0, 1, 2] and bc["train"]["random"] == RANDOM
    assert bc["test"]["low"] < 20.0 < bc["test"]["high"] and bc["gap"]["low"] < 5.0 < bc["gap"]["high"]
    assert bc["checkpoint_updates"] == {"0": 850, "1": 850, "2": 850} and bc["precision"] == ["32-true"]
    assert "## F1: reproduced" in (out / "findings.md").read_text()
    cells = (out / "cells.md").read_text()
    assert cells.count("| 3 of 3 |") == 13 and f"| {SINGLE} | iql | 3 of 3 |" in cells
    capsys.readouterr()


def test_the_committed_copies_rebuild_the_same_findings_without_the_environment(clear):
    _, out, first = clear
    copied = out / "runs" / MANY / "cql" / "seed2"
    assert sorted(p.name for p in copied.iterdir()) == ["curve.json", "results.json"]
    again = out.parent / "again"
    again.mkdir()
    (again / "baselines.json").write_bytes((out / "baselines.json").read_bytes())
    check = (
        "import sys; from gendgrl.report import mini2; "
        f"mini2.main([{str(out / 'runs')!r}, '--out', {str(again)!r}]); "
        "assert not {'torch', 'procgen', 'gym3'} & set(sys.modules), 'the cached rebuild imported the env'"
    )
    env = {**os.environ, "PYTHONPATH": str(PROJECT / "src"), "OMP_NUM_THREADS": "1"}
    subprocess.run([sys.executable, "-c", check], check=True, env=env, capture_output=True)
    assert json.loads((again / "findings.json").read_text()) == first


def test_a_reversed_order_is_not_reproduced_and_overlapping_intervals_are_inconclusive(tmp_path):
    many = {k: v for k, v in CLEAR.items() if k[0] == MANY}
    reversed_ = {**many, (MANY, "bc"): (25.0, 3.0)}
    result = report(write_study(tmp_path / "reversed", reversed_), tmp_path / "out1")
    assert result["findings"]["F1"]["verdict"] == "not reproduced"
    assert by_label(result["findings"]["F1"])["BC vs CQL"]["verdict"] == "not reproduced"
    overlap = {**many, (MANY, "bc"): (25.0, 8.0)}  # the same episodes as the offline RL cells
    result = report(write_study(tmp_path / "overlap", overlap), tmp_path / "out2")
    f1 = result["findings"]["F1"]
    assert f1["verdict"] == "inconclusive"
    assert [by_label(f1)[c]["verdict"] for c in f1["headline"]] == ["inconclusive"] * 3


def test_a_one_trajectory_split_is_degenerate_and_never_decides(tmp_path):
    # BCQ's test above BC's would make F1 not reproduced, but one of BCQ's runs replayed one trajectory
    means = {**{k: v for k, v in CLEAR.items() if k[0] == MANY}, (MANY, "bcq"): (35.0, 30.0)}
    root = write_study(tmp_path / "runs", means, changes={(MANY, "bcq", 1): {"one_trajectory": ("test",)}})
    f1 = report(root, tmp_path / "out")["findings"]["F1"]
    bcq = by_label(f1)["BC vs BCQ"]
    assert bcq["verdict"] == "degenerate" and bcq["degenerate"] and "one trajectory" in bcq["text"]
    assert f1["verdict"] == "inconclusive" and f1["degenerate"] == ["BC vs BCQ"]
    assert "degenerate, counted as inconclusive: BC vs BCQ" in f1["text"]
    assert "degenerate" in (tmp_path / "out" / "findings.md").read_text()


def test_two_seeds_are_provisional_and_a_missing_cell_is_not_yet_run(tmp_path):
    means = {k: v for k, v in CLEAR.items() if k[0] == MANY}
    result = report(write_study(tmp_path / "runs", means, seeds=(0, 1)), tmp_path / "out")
    f1 = result["findings"]["F1"]
    assert f1["verdict"] == "reproduced" and f1["provisional"]
    assert f1["text"] == "reproduced, provisional (2 of 3 seeds)"
    assert by_label(f1)["BC vs CQL"]["text"] == "reproduced, provisional (2 of 3 seeds)"
    assert result["findings"]["F3"]["verdict"] == "not yet run"
    assert by_label(result["findings"]["F2a"])["BC on MANY vs BC on FEW, test"]["verdict"] == "not yet run"
    assert "| 0 of 3 |" in (tmp_path / "out" / "cells.md").read_text()


def test_a_cell_that_did_not_learn_is_named_beside_its_verdicts(tmp_path):
    means = {**CLEAR, (MANY, "cql"): (1.0, 0.5)}  # train below the random policy's 2.0
    result = report(write_study(tmp_path / "runs", means), tmp_path / "out")
    cql = next(c for c in result["cells"] if (c["dataset"], c["algo"]) == (MANY, "cql"))
    assert cql["learned"] is False
    named = [c for f in result["findings"].values() for c in f["comparisons"] if c["did_not_learn"]]
    assert {c["compare"] for c in named} >= {"BC vs CQL (did not learn)", "CQL (did not learn) vs 0",
                                            "CQL on MANY (did not learn) vs CQL on FEW, test"}  # fmt: skip
    assert "BC vs CQL (did not learn)" in (tmp_path / "out" / "findings.md").read_text()
    assert f"| {MANY} | cql | 3 of 3 |" in (tmp_path / "out" / "cells.md").read_text()
    assert "**no**" in (tmp_path / "out" / "cells.md").read_text()


def test_the_gap_of_identical_splits_contains_zero(tmp_path):
    rng = np.random.default_rng(3)
    episodes = [rng.normal(10, 4, size=50) for _ in range(3)]
    center, low, high = hierarchical_difference_interval(episodes, episodes)
    assert low < 0 < high and abs(center) < 1e-12
    shifted = hierarchical_difference_interval([e + 3 for e in episodes], episodes)
    assert shifted[1] > 0 and shifted[0] == pytest.approx(3)
    assert hierarchical_interval(episodes)[1] < 10 < hierarchical_interval(episodes)[2]
    result = report(write_study(tmp_path / "runs", {(MANY, "bc"): (12.0, 12.0)}), tmp_path / "out")
    f4 = by_label(result["findings"]["F4"])["BC vs 0"]
    assert f4["a"]["low"] < 0 < f4["a"]["high"] and f4["verdict"] == "inconclusive"


def test_an_unfinished_run_is_listed_and_not_used(tmp_path):
    root = write_study(tmp_path / "runs", {(MANY, "bc"): (25.0, 20.0)}, seeds=(0, 1))
    waiting = root / MANY / "bc" / "seed2"
    waiting.mkdir()
    (waiting / "config_resolved.yaml").write_text(f"seed: 2\nalgo: {{name: bc}}\ndataset: {{name: {MANY}}}\n")
    result = report(root, tmp_path / "out")
    assert [(u["dataset"], u["algo"], u["seed"]) for u in result["unfinished"]] == [(MANY, "bc", 2)]
    assert next(c for c in result["cells"] if c["algo"] == "bc")["seeds"] == [0, 1]


def _damaged(path):
    path.write_text("{not json")


def _other_game(path):
    results = json.loads(path.read_text())
    results["env"]["game"] = "coinrun"
    path.write_text(json.dumps(results))


def _other_dataset(path):
    results = json.loads(path.read_text())
    results["dataset"]["name"] = "procgen_mini_levels200"
    path.write_text(json.dumps(results))


def _no_test(path):
    results = json.loads(path.read_text())
    del results["splits"]["test"]
    path.write_text(json.dumps(results))


def _twice(path):  # the same cell and seed in a second folder
    (path.parent.parent / "seed0-again").mkdir()
    (path.parent.parent / "seed0-again" / "results.json").write_bytes(path.read_bytes())


def _also(change):
    """A second evaluation (every method sampling) whose splits `change` damages."""

    def damage(path):
        results = json.loads(path.read_text())
        splits = {name: _shifted(split, split["mean"] - 1.0) for name, split in results["splits"].items()}
        change(splits)
        results["also_evaluated"] = {"action_selection": "sample", "same_as_first": False, "splits": splits}
        path.write_text(json.dumps(results))

    return damage


def _also_rule(path):
    _also(lambda splits: None)(path)
    results = json.loads(path.read_text())
    results["also_evaluated"]["action_selection"] = ["sample"]
    path.write_text(json.dumps(results))


@pytest.mark.parametrize(
    "damage, says",
    [(_damaged, "not valid JSON"), (_other_game, "coinrun"), (_other_dataset, "not one of the study's"),
     (_no_test, "no test split"), (_twice, "pass a ROOT that holds each run once"),
     (_also(lambda s: s["test"].update(returns=[math.nan] * EPISODES)), "also_evaluated.splits.test.returns"),
     (_also(lambda s: s["test"].update(returns=[])), "also_evaluated.splits.test"),
     (_also(lambda s: s["test"].update(returns=["a"] * EPISODES)), "also_evaluated.splits.test.returns"),
     (_also(lambda s: s["test"].pop("distinct_trajectories")), "lacks distinct_trajectories"),
     (_also(lambda s: s["test"].pop("normalized_mean")), "also_evaluated.splits.test has no normalized_mean"),
     (_also(lambda s: s.pop("test")), "no test split"),
     (_also_rule, "also_evaluated.action_selection is ['sample']")],
)  # fmt: skip
def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys, damage, says):
    root = write_study(tmp_path / "runs", {(MANY, "bc"): (25.0, 20.0)}, seeds=(0,))
    damage(root / MANY / "bc" / "seed0" / "results.json")
    with pytest.raises(SystemExit) as stop:
        mini2.main([str(root), "--out", str(tmp_path / "out"), "--copy-runs"])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and says in err and "results.json" in err and err.count("\n") == 1
    assert not (tmp_path / "out").exists()


def test_no_run_folder_is_one_line(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    with pytest.raises(SystemExit) as stop:
        mini2.main([str(tmp_path / "empty"), "--out", str(tmp_path / "out")])
    assert stop.value.code == 2 and "no run folder" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_detectable_differences_grow_with_episode_noise_and_are_small_when_easy(tmp_path, capsys):
    small = dict(studies=100, resamples=200)
    quiet = mini2.detectable(episode_sd=2.0, seed_sd=0.5, **small)
    noisy = mini2.detectable(episode_sd=8.0, seed_sd=0.5, **small)
    assert noisy["difference"]["80%"] > quiet["difference"]["80%"] > quiet["difference"]["50%"] > 0
    assert noisy["gap"]["80%"] > quiet["gap"]["80%"] > 0
    easy = mini2.detectable(episode_sd=1.0, seed_sd=0.0, episodes=1000, studies=50, resamples=100)
    assert easy["difference"]["80%"] < 0.25 and easy["gap"]["80%"] < 0.25
    mini2.main(["--detectable", "--episode-sd", "2", "--seed-sd", "0.5", "--studies", "50", "--resamples",
                "100", "--out", str(tmp_path)])  # fmt: skip
    written = json.loads((tmp_path / "detectable.json").read_text())
    assert written["inputs"]["seeds"] == 3 and set(written["difference"]) == {"80%", "50%"}
    assert "bootstrap" in written["method"] and "80%" in capsys.readouterr().out


def test_the_random_baseline_is_played_once_per_level_range_and_cached(tmp_path, capsys):
    root = write_study(tmp_path / "runs", {(MANY, "bc"): (25.0, 20.0), (FEW, "bc"): (25.0, 5.0)}, seeds=(0,))
    out = tmp_path / "out"
    mini2.main([str(root), "--out", str(out), "--random-episodes", "4"])  # plays starpilot: a second
    cached = json.loads((out / "baselines.json").read_text())["random"]
    # train [0, 200), train [0, 10) and the test levels [250, ...) the two conditions share
    assert sorted((e["key"]["start"], e["key"]["stop"]) for e in cached) == [(0, 10), (0, 200), (250, None)]
    assert all(e["key"]["episodes"] == 4 and len(e["returns"]) == 4 for e in cached)
    result = json.loads((out / "findings.json").read_text())
    assert result["random"][f"{MANY}/test"]["mean"] == result["random"][f"{FEW}/test"]["mean"]
    before = (out / "baselines.json").stat().st_mtime_ns
    mini2.main([str(root), "--out", str(out), "--random-episodes", "4"])
    assert (out / "baselines.json").stat().st_mtime_ns == before
    capsys.readouterr()


def test_the_one_rule_reading_gives_its_own_verdicts_beside_the_first(tmp_path):
    # by their own rules imitation is above offline RL; played by one rule (sample), CQL is above BC
    changes = {}
    for seed in (0, 1, 2):
        for (dataset, algo), (train, test) in CLEAR.items():
            own = algo in ("bc", "bct", "dt") or dataset == SINGLE
            swapped = (
                (25.0, 30.0) if (dataset, algo) == (MANY, "cql") else (None, None) if own else (train, test)
            )
            changes[(dataset, algo, seed)] = {"also": ("sample", *swapped)}
    root = write_study(tmp_path / "runs", changes=changes)
    result = report(root, tmp_path / "out")
    assert result["findings"]["F1"]["verdict"] == "reproduced"
    one_rule = result["one_rule"]
    assert one_rule["action_selection"] == "sample"
    f1 = by_label(one_rule["findings"]["F1"])
    assert f1["BC vs CQL"]["verdict"] == "not reproduced" and f1["BC vs BCQ"]["verdict"] == "reproduced"
    assert one_rule["findings"]["F1"]["verdict"] == "not reproduced"
    # a run whose own rule is the one rule counts there with its first splits
    same = {(c["dataset"], c["algo"]): c for c in one_rule["cells"]}[(MANY, "bc")]
    first = {(c["dataset"], c["algo"]): c for c in result["cells"]}[(MANY, "bc")]
    assert same["test"]["mean"] == first["test"]["mean"]
    text = (tmp_path / "out" / "findings.md").read_text()
    assert "every method: sample" in text and "not reproduced" in text


def test_runs_evaluated_once_have_no_one_rule_reading_and_two_rules_are_refused(tmp_path):
    result = report(write_study(tmp_path / "once"), tmp_path / "out1")
    assert result["one_rule"] is None
    mixed = {
        (MANY, "bc", 0): {"also": ("sample", 20.0, 10.0)},
        (MANY, "cql", 0): {"also": ("greedy", 9.0, 8.0)},
    }
    root = write_study(tmp_path / "mixed", changes=mixed)
    out = tmp_path / "out2"
    write_baselines(out)
    before = sorted(p.name for p in out.iterdir())
    with pytest.raises(SystemExit) as exit_info:
        mini2.main([str(root), "--out", str(out)])
    assert exit_info.value.code == 2 and sorted(p.name for p in out.iterdir()) == before


def test_copies_into_a_root_beside_their_runs_are_refused_and_a_rebuild_copies_nothing(tmp_path, capsys):
    root = write_study(tmp_path / "multirun", {(MANY, "bc"): (25.0, 20.0)}, seeds=(0,))
    swept = tmp_path / "o"  # ROOT = OUT/runs, holding a sweep's layout rather than the copies'
    write_run(swept / "runs" / "sweep", MANY, "bc", 0, 25.0, 20.0)
    for root_, out in ((root, root / "out"), (swept / "runs", swept)):  # and OUT inside ROOT
        write_baselines(out)
        before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
        with pytest.raises(SystemExit) as stop:
            mini2.main([str(root_), "--out", str(out), "--copy-runs"])
        err = capsys.readouterr().err
        assert stop.value.code == 2 and "pass an --out outside the ROOTs" in err and err.count("\n") == 1
        assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before
    # the committed copies rebuilt with --copy-runs: each run is its own copy, nothing is written beside it
    first = tmp_path / "first"
    report(root, first, "--copy-runs")
    report(first / "runs", first, "--copy-runs")
    assert len(list((first / "runs").rglob("results.json"))) == 1
    capsys.readouterr()


def test_one_run_named_by_two_roots_is_one_run(tmp_path, monkeypatch, capsys):
    root = write_study(tmp_path / "runs", {(MANY, "bc"): (25.0, 20.0)}, seeds=(0,))
    write_baselines(tmp_path / "out")
    monkeypatch.chdir(tmp_path)
    mini2.main(["runs", str(root), str(root / MANY), "--out", str(tmp_path / "out")])
    result = json.loads((tmp_path / "out" / "findings.json").read_text())
    assert next(c for c in result["cells"] if c["algo"] == "bc")["seeds"] == [0]
    capsys.readouterr()


@pytest.mark.parametrize("mean", ["NaN", None, float("inf")])
def test_a_baselines_json_with_a_mean_that_is_not_a_number_is_refused(tmp_path, capsys, mean):
    root = write_study(tmp_path / "runs", {(MANY, "bc"): (25.0, 20.0)}, seeds=(0,))
    out = tmp_path / "out"
    write_baselines(out)
    cache = json.loads((out / "baselines.json").read_text())
    cache["random"][0]["mean"] = mean
    (out / "baselines.json").write_text(json.dumps(cache))
    with pytest.raises(SystemExit) as stop:
        mini2.main([str(root), "--out", str(out), "--copy-runs"])
    err = capsys.readouterr().err
    assert (
        stop.value.code == 2 and "baselines.json is not this tool's baselines" in err and "delete it" in err
    )
    assert sorted(p.name for p in out.iterdir()) == ["baselines.json"]
