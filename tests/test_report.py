"""gendgrl-report on hand-made run folders: aggregates equal rliable's, incomplete sweeps are never averaged
silently, the paper's numbers sit beside ours, hyperparameters are selected by the paper's rule."""

import json
import shutil
import warnings

import numpy as np
import pytest
from report_runs import write_run
from rliable import library as rly
from rliable import metrics

from gendgrl.envs import procgen
from gendgrl.report import build_report, main
from gendgrl.report.paper import paper_results

GAMES = ["bigfish", "coinrun", "maze", "miner"]  # sorted: the report's game (column) order


def _rliable(matrix, reps):
    np.random.seed(0)  # rliable 1.2 resamples with numpy's global RNG, not with random_state
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)  # arch: random_state is deprecated
        points, intervals = rly.get_interval_estimates(
            {"a": matrix},
            lambda x: np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x)]),
            reps=reps,
            random_state=np.random.RandomState(0),
        )
    return points["a"], intervals["a"]


def _raw(game, normalized):
    """The raw return whose min-max normalized score is `normalized`."""
    lo, hi = procgen.NORMALIZATION["cobbe2020_easy"][game]
    return lo + normalized * (hi - lo)


def test_iqm_gap_and_intervals_equal_rliable_on_a_hand_made_matrix(tmp_path):
    rng = np.random.default_rng(0)
    matrices = {}
    for algo, offset in (("bc", 0.5), ("cql", 0.2)):
        train = offset + rng.random((3, len(GAMES))) * 0.3  # seeds x games, normalized
        test = train - 0.1 - rng.random((3, len(GAMES))) * 0.2
        matrices[algo] = (train, test)
        for s in range(3):
            for g, game in enumerate(GAMES):
                returns = {"train": _raw(game, train[s, g]), "test": _raw(game, test[s, g])}
                write_run(tmp_path / "runs", algo, game, s, returns)
    report = build_report([tmp_path / "runs"], tmp_path / "out", reps=300, figures=False)
    rows = {(r["algo"], r["split"]): r for r in report["aggregate"]}
    for algo, (train, test) in matrices.items():
        for split, matrix in (("train", train), ("test", test), ("gap", train - test)):
            (iqm, mean), interval = _rliable(matrix, reps=300)
            row = rows[(algo, split)]
            assert row["iqm"] == pytest.approx(iqm) and row["mean"] == pytest.approx(mean)
            assert row["iqm_ci"] == pytest.approx(list(interval[:, 0]))
            assert row["mean_ci"] == pytest.approx(list(interval[:, 1]))
            assert row["runs"] == 12 and row["games"] == GAMES and row["seeds"] == [0, 1, 2]
    assert report["complete"] and not report["dropped"]
    per_game = [
        r for r in report["per_game"] if (r["algo"], r["game"], r["split"]) == ("bc", "miner", "train")
    ]
    assert per_game[0]["return_mean"] == pytest.approx(
        np.mean([_raw("miner", v) for v in matrices["bc"][0][:, 3]])
    )


def _small_sweep(root, seeds=(0, 1)):
    for algo in ("bc", "cql"):
        for game in ("coinrun", "miner"):
            for seed in seeds:
                write_run(root, algo, game, seed, {"train": 8.0 + seed, "val": 7.0, "test": 6.0 + seed})


def test_an_incomplete_sweep_is_reported_and_dropped_only_when_allowed(tmp_path, capsys):
    runs = tmp_path / "runs"
    _small_sweep(runs)
    (runs / "miner/procgen_expert_1m/cql/seed1/job0/results.json").unlink()  # failed or deleted: folder stays
    shutil.rmtree(runs / "coinrun/procgen_expert_1m/bc/seed0")  # never ran
    with pytest.raises(SystemExit) as exit_info:
        main([str(runs), "--reps", "50", "--out", str(tmp_path / "out")])
    assert exit_info.value.code == 2
    message = capsys.readouterr().err
    assert "2 of 8 runs missing or unfinished" in message and "--allow-incomplete" in message
    assert "cql on miner, seed 1: unfinished" in message and "bc on coinrun, seed 0: missing" in message
    problems = json.loads((tmp_path / "out" / "completeness.json").read_text())["problems"]
    assert {(p["setting"], p["game"], p["seed"], p["status"]) for p in problems} == {
        ("cql", "miner", 1, "unfinished"),
        ("bc", "coinrun", 0, "missing"),
    }
    assert not (tmp_path / "out" / "report.md").exists()

    main([str(runs), "--reps", "50", "--out", str(tmp_path / "out"), "--allow-incomplete", "--no-figures"])
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert not report["complete"]
    dropped = "\n".join(report["dropped"])
    assert "bc on coinrun, seed 0: missing" in dropped
    assert "seeds [1] of coinrun (not finished in every game)" in dropped  # cql keeps seed 0 only
    cql_train = next(r for r in report["aggregate"] if (r["algo"], r["split"]) == ("cql", "train"))
    assert cql_train["seeds"] == [0] and cql_train["runs"] == 2
    markdown = (tmp_path / "out" / "report.md").read_text()
    assert "INCOMPLETE" in markdown and "## Left out" in markdown
    assert "(n=1/2)" in (tmp_path / "out" / "tables" / "expert_1m-procgen_expert_1m_train.md").read_text()


def test_compare_paper_shows_the_papers_coinrun_values(tmp_path):
    for seed, value in ((0, 9.0), (1, 9.4)):
        for algo in ("bc", "cql"):
            write_run(
                tmp_path / "runs",
                algo,
                "coinrun",
                seed,
                {"train": value, "test": value - 1},
                dataset_returns=[9.5],
            )
    report = build_report([tmp_path / "runs"], tmp_path / "out", reps=50, compare_with="paper", figures=False)
    rows = {(r["algo"], r["split"]): r for r in report["compare_paper"]}
    bc_train = rows[("bc", "train")]
    assert (bc_train["paper_mean"], bc_train["paper_std"], bc_train["paper_seeds"]) == (9.48, 0.14, 5)
    assert bc_train["table"] == "table:1m_expert"
    assert bc_train["z"] == pytest.approx((9.2 - 9.48) / 0.14)
    assert (rows[("bc", "test")]["paper_mean"], rows[("bc", "test")]["table"]) == (
        8.26,
        "table:1m_expert_test",
    )
    assert (rows[("cql", "train")]["paper_mean"], rows[("cql", "test")]["paper_mean"]) == (8.58, 7.22)
    assert rows[("dataset", "data")]["paper_mean"] == 9.64  # the expert (seed 1) dataset of the experiments
    table = (tmp_path / "out" / "tables" / "compare_paper.md").read_text()
    assert (
        "| procgen_expert_1m | coinrun | bc | train | 9.20 ± 0.20, n=2 | 9.48 ± 0.14, n=5 | -2.0 |" in table
    )


def test_the_papers_numbers_cover_every_game_algorithm_and_table():
    paper = paper_results()
    assert set(paper["tables"]) == {"1m_expert_train", "1m_expert_test", "1m_mixed_train", "1m_mixed_test"}
    for table in paper["tables"].values():
        assert sorted(table["games"]) == sorted(procgen.GAMES)
        assert all(set(row) == {"bc", "bct", "dt", "bcq", "cql", "iql"} for row in table["games"].values())
    # spot checks against the PDF, including the mixed tables' own column order (IQL before CQL)
    assert paper["tables"]["1m_mixed_test"]["algos"][-2:] == ["iql", "cql"]
    assert paper["tables"]["1m_mixed_test"]["games"]["starpilot"]["bcq"] == {"mean": 21.86, "std": 2.07}
    assert paper["tables"]["1m_expert_train"]["games"]["bigfish"]["bc"] == {"mean": 10.94, "std": 0.75}
    assert paper["dataset_returns"]["games"]["fruitbot"]["mixed_seed1"] == 22.36


def test_select_ranks_hyperparameters_by_normalized_train_plus_validation(tmp_path):
    for lr, quality in (("5e-4", 1.0), ("1e-4", 0.8), ("5e-3", 0.9)):
        for game in ("coinrun", "miner"):
            for seed in (0, 1):
                v = _raw(game, 0.6 * quality)
                write_run(
                    tmp_path / "runs" / lr,
                    "bc",
                    game,
                    seed,
                    {"train": v, "val": v, "test": v},
                    experiment="hparams_bc",
                    overrides=[f"algo.module.lr={lr}", "algo.batch_size=256"],
                )
    report = build_report([tmp_path / "runs"], tmp_path / "out", reps=20, selection=True, figures=False)
    ranked = [r for r in report["select"] if r["algo"] == "bc"]
    # labelled by what differs (batch 256 is common to all); the overrides to pass are beside
    assert [r["variant"] for r in ranked] == ["lr=0.0005", "lr=0.005", "lr=0.0001"]
    assert [r["overrides"] for r in ranked][0] == "algo.module.lr=0.0005"
    assert ranked[0]["best"] and ranked[0]["score"] == pytest.approx(0.6)
    assert "**algo.module.lr=0.0005**" in (tmp_path / "out" / "tables" / "select.md").read_text()


def test_tables_follow_the_papers_layout_in_markdown_csv_and_latex(tmp_path):
    _small_sweep(tmp_path / "runs")
    build_report([tmp_path / "runs"], tmp_path / "out", reps=20, figures=False)
    stem = tmp_path / "out" / "tables" / "expert_1m-procgen_expert_1m_test"
    markdown = stem.with_suffix(".md").read_text()
    assert "| Environment | bc | cql |" in markdown
    assert "| coinrun | **6.50 ± 0.50** | **6.50 ± 0.50** |" in markdown  # the best of the row in bold
    assert stem.with_suffix(".csv").read_text().splitlines()[1] == "coinrun,6.50 ± 0.50,6.50 ± 0.50"
    latex = stem.with_suffix(".tex").read_text()
    assert r"coinrun & $\mathbf{6.50\pm0.50}$ & $\mathbf{6.50\pm0.50}$ \\" in latex
    assert r"\label{table:expert_1m-procgen_expert_1m_test}" in latex


def test_figures_for_an_experiment_a_scaling_curve_and_ppo(tmp_path):
    for algo in ("bc", "cql"):
        for game in ("coinrun", "miner"):
            for seed in (0, 1):
                write_run(tmp_path / "runs", algo, game, seed, {"train": 8.0, "val": 7.0, "test": 6.5})
                for levels in (200, 1000):
                    write_run(
                        tmp_path / "div",
                        algo,
                        game,
                        seed,
                        {"train": 8.0, "val": 7.0, "test": 5.0 + levels / 1000},
                        dataset=f"procgen_levels_{levels}",
                        experiment="level_diversity",
                        curve="levels_fixed_transitions",
                        x=levels,
                    )
    for game in ("coinrun", "miner"):
        write_run(
            tmp_path / "ppo", "ppo", game, 0, {"train": 9.0, "test": 8.0}, dataset=None, experiment=None
        )
    report = build_report([tmp_path / "runs", tmp_path / "div", tmp_path / "ppo"], tmp_path / "out", reps=20)
    pngs = {p.rsplit("/", 1)[1] for p in report["figures"] if p.endswith(".png")}
    assert pngs == {
        "procgen_1m_expert_iqm.png",
        "procgen_mean_gen_gaps_expert.png",
        "procgen_expert_16envs.png",
        "procgen_expert_16envs_test.png",
        "procgen_gen_gaps_expert.png",
        "num_eps_procgen.png",
        "num_trans_procgen.png",
        "dataset_returns_procgen.png",
        "procgen_scale_levels.png",
    }
    assert all((tmp_path / "out" / "figures" / p.replace(".png", ".pdf")).exists() for p in pngs)
    assert "level_diversity (procgen_levels_200): a point of a scaling curve" in "\n".join(
        report["figures_skipped"]
    )
    assert all(r["algo"] != "ppo" for r in report["aggregate"])  # PPO: the reference bar and lines only


def test_a_split_replayed_as_one_trajectory_is_counted_and_marked_not_shown_as_a_sample(tmp_path):
    _small_sweep(tmp_path / "runs")
    # bc seed 0 on miner: every train episode was one trajectory (one level, a greedy policy)
    path = next((tmp_path / "runs" / "miner").glob("*/bc/seed0/job0/results.json"))
    results = json.loads(path.read_text())
    results["splits"]["train"]["one_trajectory"] = True
    path.write_text(json.dumps(results))
    report = build_report([tmp_path / "runs"], tmp_path / "out", reps=20, figures=False)
    per_game = {(r["algo"], r["game"], r["split"]): r["one_trajectory_runs"] for r in report["per_game"]}
    assert per_game[("bc", "miner", "train")] == 1 and per_game[("bc", "miner", "gap")] == 1
    assert per_game[("bc", "miner", "test")] == 0 and per_game[("cql", "miner", "train")] == 0
    aggregate = {(r["algo"], r["split"]): r["one_trajectory_runs"] for r in report["aggregate"]}
    assert (
        aggregate[("bc", "train")] == 1 and aggregate[("bc", "test")] == 0 and aggregate[("cql", "gap")] == 0
    )
    text = (tmp_path / "out" / "report.md").read_text()
    assert "†1" in text and "a replay, not a sample" in text
