"""Procgen layer: vector env semantics, level splits, exact-episode evaluation, normalization."""

import json

import numpy as np
import pytest

from gendgrl.envs.procgen import (
    GAMES,
    MAX_LEVEL,
    NORMALIZATION,
    EvalResult,
    FunctionPolicy,
    LevelSplit,
    ProcgenVecEnv,
    RandomPolicy,
    check_game,
    evaluate,
    normalize,
    paper_splits,
)

_WEIGHTS = np.random.default_rng(0).integers(1, 2**20, size=16 * 16 * 3)


def frame_hash_actions(obs: np.ndarray) -> np.ndarray:
    """Deterministic, frame-dependent actions: the same frame always gives the same action."""
    x = obs[:, ::4, ::4, :].reshape(len(obs), -1).astype(np.int64)
    return (x @ _WEIGHTS) % 15


class RecordingPolicy:
    """Frame-hash actions; records what evaluate passes in."""

    def __init__(self):
        self.calls = []

    def initial_state(self, num_envs):
        return np.zeros(num_envs, np.int64)  # steps taken in the current episode, per slot

    def act(self, observations, state, episode_start, last_reward, *, slots):
        self.calls.append(
            (observations.shape, observations.dtype, episode_start.copy(), last_reward.copy(), slots)
        )
        state[slots[episode_start]] = 0
        state[slots] += 1
        return frame_hash_actions(observations), state


# ---- vector env ----


def test_vec_env_shapes_dtypes_and_spaces():
    with ProcgenVecEnv("bigfish", num_envs=3, num_levels=200, rand_seed=0, num_threads=0) as env:
        assert env.observation_space.shape == (64, 64, 3) and env.observation_space.dtype == np.uint8
        assert env.action_space.n == 15 and env.single_action_space is env.action_space
        obs, info = env.reset()
        assert obs.shape == (3, 64, 64, 3) and obs.dtype == np.uint8
        assert ((info["level_seed"] >= 0) & (info["level_seed"] < 200)).all()
        obs, rew, terminated, truncated, infos = env.step(np.zeros(3, np.int64))
        assert obs.shape == (3, 64, 64, 3) and obs.dtype == np.uint8
        assert rew.shape == (3,) and rew.dtype == np.float32
        assert terminated.dtype == bool and truncated.dtype == bool and not truncated.any()
        assert {"level_seed", "prev_level_seed", "episode_return", "episode_length"} <= set(infos)
        with pytest.raises(ValueError, match="shape"):
            env.step(np.zeros(2, np.int64))
        with pytest.raises(ValueError, match=r"\[0, 15\)"):
            env.step(np.full(3, 15))


def test_vec_env_auto_reset_returns_next_episodes_first_frame():
    # one level only, so every episode starts from the same first frame
    env = ProcgenVecEnv("coinrun", num_envs=1, start_level=3, num_levels=1, rand_seed=0, num_threads=0)
    first_frame, info = env.reset()
    assert info["level_seed"][0] == 3
    rng = np.random.default_rng(0)
    total = 0.0
    for t in range(1, 1001):  # noqa: B007 (t is used after the loop) procgen ends coinrun episodes after 1000 steps at the latest
        obs, rew, terminated, _, infos = env.step(rng.choice([7, 8], size=1))  # RIGHT / RIGHT+UP
        total += rew[0]
        if terminated[0]:
            break
    assert terminated[0], "episode should end within procgen's 1000-step limit"
    assert np.array_equal(obs, first_frame), (
        "after the last step obs is already the next episode's first frame"
    )
    assert infos["prev_level_seed"][0] == 3
    assert infos["episode_length"][0] == t and infos["episode_return"][0] == pytest.approx(total)
    _, _, terminated, _, infos = env.step(np.array([4]))
    assert not terminated[0] and infos["episode_length"][0] == 0  # accumulators restarted
    env.close()


def test_vec_env_is_seeded_and_reset_rebuilds():
    a = ProcgenVecEnv("bigfish", num_envs=4, num_levels=200, rand_seed=7, num_threads=0)
    b = ProcgenVecEnv("bigfish", num_envs=4, num_levels=200, rand_seed=7, num_threads=0)
    obs_a, info_a = a.reset()
    obs_b, info_b = b.reset()
    assert np.array_equal(info_a["level_seed"], info_b["level_seed"]) and np.array_equal(obs_a, obs_b)
    a.step(np.zeros(4, np.int64))
    _, info = a.reset(seed=11)
    _, info_c = ProcgenVecEnv("bigfish", num_envs=4, num_levels=200, rand_seed=11, num_threads=0).reset()
    assert np.array_equal(info["level_seed"], info_c["level_seed"])


def test_vec_env_from_split_uses_the_splits_levels():
    split = paper_splits()["val"]
    env = ProcgenVecEnv.from_split("bigfish", split, num_envs=8, rand_seed=0, num_threads=0)
    _, info = env.reset()
    assert split.contains(info["level_seed"]).all()


def test_unknown_game_error_lists_valid_games():
    with pytest.raises(ValueError, match="valid games: bigfish, bossfight.*starpilot"):
        check_game("coinrunn")
    with pytest.raises(ValueError, match="valid games"):
        ProcgenVecEnv("pong", num_envs=1)
    with pytest.raises(ValueError, match="valid games"):
        evaluate(RandomPolicy(0), "pong", paper_splits()["val"], episodes=1)
    with pytest.raises(ValueError, match="valid modes: easy"):
        ProcgenVecEnv("coinrun", num_envs=1, distribution_mode="eazy")
    assert len(GAMES) == 16


# ---- level splits ----


def test_paper_splits_and_test_split_never_yields_train_or_val_levels():
    splits = paper_splits()
    assert (splits["train"].start, splits["train"].stop) == (0, 200)
    assert (splits["val"].start, splits["val"].stop) == (200, 250)
    test = splits["test"]
    assert (test.low, test.high, test.any_level) == (250, MAX_LEVEL, False)
    rng = np.random.default_rng(0)
    for name, split in splits.items():
        levels = split.sample(5000, rng)
        assert levels.dtype == np.int64 and split.contains(levels).all(), name
    assert (test.sample(100_000, rng) >= 250).all()
    assert not test.contains(249) and test.contains(250) and not test.contains(MAX_LEVEL)
    assert np.array_equal(
        test.sample(10, np.random.default_rng(3)), test.sample(10, np.random.default_rng(3))
    )


def test_any_level_split_matches_procgen_num_levels_zero():
    test = paper_splits(test_any_level=True)["test"]
    assert test.any_level and test.procgen_levels() == {"start_level": 250, "num_levels": 0}
    assert (test.low, test.high) == (0, MAX_LEVEL) and test.contains(0)
    levels = test.sample(1000, np.random.default_rng(0))
    assert ((levels >= 0) & (levels < MAX_LEVEL)).all() and levels.max() > 2**30  # the whole 31-bit range


def test_level_split_from_config():
    from omegaconf import OmegaConf

    cfg = OmegaConf.create({"name": "val", "start": 200, "stop": 250})
    split = LevelSplit.from_config(cfg)
    assert split == LevelSplit("val", 200, 250) and split.procgen_levels() == {
        "start_level": 200,
        "num_levels": 50,
    }
    assert LevelSplit.from_config(split.to_config()) == split
    assert LevelSplit.from_config({"name": "test", "start": 250, "stop": None}).high == MAX_LEVEL
    with pytest.raises(ValueError, match="unknown"):
        LevelSplit.from_config({"name": "val", "start": 200, "num_levels": 50})
    with pytest.raises(ValueError, match="start < stop"):
        LevelSplit("bad", 250, 200)


# ---- evaluation ----


def test_evaluate_runs_exactly_k_episodes_on_the_drawn_levels():
    split = paper_splits()["train"]
    policy = RecordingPolicy()
    result = evaluate(policy, "bigfish", split, episodes=7, num_envs=3, seed=5, max_episode_steps=25)
    assert len(result) == 7
    assert np.array_equal(result.levels, split.sample(7, np.random.default_rng(5)))
    assert sum(int(start.sum()) for _, _, start, _, _ in policy.calls) == 7  # 7 episodes started, no more
    assert ((result.lengths >= 1) & (result.lengths <= 25)).all()
    assert not result.truncated[result.lengths < 25].any()
    for shape, dtype, start, last_reward, slots in policy.calls:
        assert shape[1:] == (64, 64, 3) and dtype == np.uint8 and 1 <= shape[0] <= 3
        assert len(start) == len(last_reward) == len(slots) == shape[0]
        assert ((slots >= 0) & (slots < 3)).all()
        assert (last_reward[start] == 0).all()
    d = result.to_dict()
    assert json.loads(json.dumps(d))["levels"] == [int(x) for x in result.levels]
    assert d["return_mean"] == pytest.approx(result.mean)


def test_evaluate_is_reproducible_and_independent_of_num_envs():
    split = paper_splits()["val"]
    policy = FunctionPolicy(frame_hash_actions)
    kwargs = dict(episodes=6, seed=1, max_episode_steps=120)
    one = evaluate(policy, "bigfish", split, num_envs=1, **kwargs)
    four = evaluate(policy, "bigfish", split, num_envs=4, **kwargs)
    again = evaluate(policy, "bigfish", split, num_envs=4, **kwargs)
    for other in (four, again):
        assert np.array_equal(one.levels, other.levels)
        assert np.array_equal(one.returns, other.returns)
        assert np.array_equal(one.lengths, other.lengths)
    assert one.returns.sum() > 0  # bigfish pays for eaten fish: the comparison is not all zeros
    other_seed = evaluate(policy, "bigfish", split, num_envs=4, episodes=6, seed=2, max_episode_steps=1)
    assert not np.array_equal(one.levels, other_seed.levels)


def test_evaluate_progress_bar_and_bad_policy_output():
    split = paper_splits()["train"]
    result = evaluate(
        RandomPolicy(0), "coinrun", split, episodes=2, num_envs=2, max_episode_steps=3, progress=True
    )
    assert isinstance(result, EvalResult) and result.truncated.all() and (result.lengths == 3).all()
    bad = FunctionPolicy(lambda obs: np.zeros(len(obs) + 1, np.int64))
    with pytest.raises(ValueError, match="one per observation"):
        evaluate(bad, "coinrun", split, episodes=2, num_envs=2, max_episode_steps=3)
    with pytest.raises(ValueError, match=r"outside \[0, 15\)"):
        evaluate(FunctionPolicy(lambda obs: np.full(len(obs), 15)), "coinrun", split, episodes=1)
    with pytest.raises(TypeError, match="FunctionPolicy"):
        evaluate(frame_hash_actions, "coinrun", split, episodes=1)


# ---- normalization ----


def test_normalization_constant_sets():
    assert set(NORMALIZATION["cobbe2020_easy"]) == set(GAMES) == set(NORMALIZATION["gen_dgrl"])
    assert NORMALIZATION["cobbe2020_easy"]["jumper"] != NORMALIZATION["gen_dgrl"]["jumper"]
    assert NORMALIZATION["gen_dgrl"]["jumper"] == (1.0, 10.0) and NORMALIZATION["gen_dgrl"]["leaper"] == (
        1.5,
        10.0,
    )
    differ = [g for g in GAMES if NORMALIZATION["cobbe2020_easy"][g] != NORMALIZATION["gen_dgrl"][g]]
    assert differ == ["jumper", "leaper"]
    assert normalize("coinrun", 10.0) == 1.0 and normalize("coinrun", 5.0) == 0.0
    np.testing.assert_allclose(normalize("jumper", [3.0, 10.0]), [0.0, 1.0])
    assert normalize("jumper", 3.0, constants="gen_dgrl") == pytest.approx(2 / 9)
    with pytest.raises(ValueError, match="valid: cobbe2020_easy, gen_dgrl"):
        normalize("jumper", 3.0, constants="cobbe")
    with pytest.raises(ValueError, match="valid games"):
        normalize("jumpr", 3.0)
