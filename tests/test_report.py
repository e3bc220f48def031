import json

import numpy as np
import pytest
from scipy.stats import trim_mean

from gendgrl.report import aggregate, load_results, main


def _write_run(root, algo, game, seed, train, test):
    run = root / algo / game / f"seed{seed}"
    run.mkdir(parents=True)
    splits = {
        name: {"mean": 10 * v, "normalized_mean": v, "returns": [10 * v]}
        for name, v in (("train", train), ("test", test))
    }
    results = {
        "algo": algo,
        "dataset": {"name": "d"},
        "env": {"game": game},
        "seed": seed,
        "splits": splits,
        "normalization": "cobbe2020_easy",
    }
    (run / "results.json").write_text(json.dumps(results))


def test_iqm_gap_and_intervals_over_seeds_and_games(tmp_path):
    rng = np.random.default_rng(0)
    scores = {}
    for algo, offset in (("bc", 0.5), ("cql", 0.2)):
        matrix = np.zeros((3, 4, 2))
        for s in range(3):
            for g, game in enumerate(["bigfish", "coinrun", "miner", "maze"]):
                train, test = offset + rng.random() * 0.3, offset * 0.5 + rng.random() * 0.3
                matrix[s, g] = train, test
                _write_run(tmp_path, algo, game, s, train, test)
        scores[algo] = matrix
    report = aggregate(load_results(tmp_path), reps=500)
    by_algo = {s["algo"]: s for s in report["aggregate"]}
    for algo, matrix in scores.items():
        test = by_algo[algo]["splits"]["test"]
        assert test["iqm"] == pytest.approx(trim_mean(matrix[:, :, 1].ravel(), 0.25))
        assert test["iqm_ci"][0] <= test["iqm"] <= test["iqm_ci"][1]
        gap = by_algo[algo]["generalization_gap"]["iqm"]
        assert gap == pytest.approx(trim_mean(matrix[:, :, 0].ravel(), 0.25) - test["iqm"])
    per_game = [
        g for g in report["per_game"] if g["algo"] == "bc" and g["game"] == "miner" and g["split"] == "train"
    ]
    assert per_game[0]["seeds"] == 3
    assert per_game[0]["return_mean"] == pytest.approx(10 * scores["bc"][:, 2, 0].mean())


def test_command_writes_report_files_and_rejects_an_empty_folder(tmp_path, capsys):
    _write_run(tmp_path, "bc", "miner", 0, 0.8, 0.4)
    _write_run(tmp_path, "ppo", "miner", 0, 0.9, 0.5)
    ppo = tmp_path / "ppo" / "miner" / "seed0" / "results.json"
    ppo.write_text(ppo.read_text().replace('{"name": "d"}', "null"))  # online runs carry no dataset
    main([str(tmp_path), "--reps", "200"])
    assert (tmp_path / "report.json").exists()
    report = (tmp_path / "report.md").read_text()
    assert "| bc | d | test |" in report and "| ppo | online | test |" in report
    with pytest.raises(FileNotFoundError, match="no results.json"):
        main([str(tmp_path / "nothing")])
