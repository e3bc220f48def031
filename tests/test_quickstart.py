"""The quickstart's numbers: bootstrap intervals over episodes, its inputs refused before any work."""

import numpy as np
import pytest

from gendgrl import quickstart


def test_mean_interval_holds_the_mean_and_narrows_with_more_episodes():
    rng = np.random.default_rng(0)
    few = rng.choice([0.0, 10.0], size=50)
    many = rng.choice([0.0, 10.0], size=800)
    mean, low, high = quickstart.mean_interval(few)
    assert low < mean < high and mean == pytest.approx(few.mean())
    _, many_low, many_high = quickstart.mean_interval(many)
    assert many_high - many_low < (high - low) / 2
    assert quickstart.mean_interval([10.0] * 5) == (10.0, 10.0, 10.0)  # every episode the same


def test_gap_interval_tells_a_real_gap_from_none():
    rng = np.random.default_rng(1)
    train = rng.choice([0.0, 10.0], size=200, p=[0.1, 0.9])  # ~9
    test = rng.choice([0.0, 10.0], size=200, p=[0.6, 0.4])  # ~4
    gap, low, high = quickstart.gap_interval(train, test)
    assert gap == pytest.approx(train.mean() - test.mean()) and 0 < low < gap < high
    same_gap, same_low, same_high = quickstart.gap_interval(train, rng.permutation(train))
    assert same_gap == pytest.approx(0.0) and same_low < 0 < same_high


@pytest.mark.parametrize("levels", [(0, 200), (10, 201), (10, 10), ()])
def test_bad_level_counts_are_refused_before_any_work(tmp_path, levels):
    with pytest.raises(ValueError, match=r"--levels.*distinct level counts in \[1, 200\]"):
        quickstart.run(tmp_path / "out", levels=levels)
    assert not (tmp_path / "out").exists()


def test_a_game_without_a_shipped_policy_names_the_shipped_ones():
    with pytest.raises(
        FileNotFoundError, match=r"no behaviour policy shipped for 'maze' \(shipped: .*coinrun"
    ):
        quickstart.shipped_checkpoint("maze")
    assert quickstart.shipped_checkpoint().name == f"ppo_{quickstart.QUICKSTART_GAME}.pt"


@pytest.mark.parametrize("argv", [["--epochs", "0"], ["--transitions", "-5"], ["--levels", "300"]])
def test_the_command_says_a_bad_argument_in_one_line(tmp_path, capsys, argv):
    with pytest.raises(SystemExit) as exit_:
        quickstart.main(["--out", str(tmp_path / "out"), *argv])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error: --" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_intervals_refuse_no_episodes_and_give_the_point_for_one():
    with pytest.raises(ValueError, match="non-empty list of finite numbers"):
        quickstart.mean_interval([])
    with pytest.raises(ValueError, match="non-empty list of finite numbers"):
        quickstart.gap_interval([1.0, float("nan")], [1.0, 2.0])
    assert quickstart.gap_interval([5.0], [1.0, 2.0, 3.0]) == (3.0, 3.0, 3.0)


@pytest.mark.slow
def test_a_tiny_quickstart_writes_the_table_the_plot_and_every_episode(tmp_path, capsys):
    """The main job end to end at toy sizes: a row per BC run and per baseline on each run's levels."""
    import json

    summary = quickstart.run(
        tmp_path / "out",
        quickstart.shipped_checkpoint("starpilot"),
        transitions=300,
        epochs=1,
        eval_episodes=3,
        levels=(1, 3),
        threads=1,
    )
    written = json.loads((tmp_path / "out" / "quickstart.json").read_text())
    assert written["rows"] == json.loads(json.dumps(summary["rows"]))
    by_policy = {(row["policy"], row["train_levels"]) for row in written["rows"]}
    assert by_policy == {
        ("BC, 1 level", 1), ("BC, 3 levels", 3),
        ("PPO behaviour (online)", 1), ("PPO behaviour (online)", 3),
        ("random policy", 1), ("random policy", 3),
    }  # fmt: skip
    for row in written["rows"]:
        assert len(row["train_returns"]) == len(row["test_returns"]) == 3
        mean, low, high = row["gap"]
        assert low <= mean <= high
        assert mean == pytest.approx(np.mean(row["train_returns"]) - np.mean(row["test_returns"]))
    # the baselines' test episodes are the same levels for every row: one evaluation, reused
    ppo = [row for row in written["rows"] if row["policy"].startswith("PPO")]
    assert ppo[0]["test_returns"] == ppo[1]["test_returns"]
    assert (tmp_path / "out" / written["plot"].rsplit("/", 1)[-1]).stat().st_size > 0
    assert written["runs"]["1"]["dataset"]["transitions"] >= 300
    out = capsys.readouterr().out
    assert "BC's gap from 1 level:" in out and "from 3 levels" in out
