"""Roll a behaviour policy out on chosen levels into episode files, in the paper's format and naming.

Two ways to choose episodes, both writing whole episodes only (one still running at the end is dropped):

* `num_transitions=N` (like the official collector): `num_envs` envs on one procgen vector env, levels drawn
  by procgen from the split, until the finished episodes hold >= N transitions. Then no new episode starts;
  with `finish_running=True` the running ones play to their end and are kept (a few more than N
  transitions, but no bias towards short episodes, which finish first); `finish_running=False` drops them
  as the official collector did, which lowers the mean return of small datasets.
* `episodes_per_level=k` (the paper's "fixed episodes per level" study): exactly k episodes on every level of
  the split, `num_envs` single-level envs side by side.

Actions come from `policy.act` (for a PPO policy: sampled from pi, as the official collector did). Each
episode is written by `gendgrl.data.episodes.save_episode` as `<time>_<index>_<length>_<level>_<return>.npz`
with T+1 frames (the last is the next episode's first frame), its level the `prev_level_seed` at the end.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gendgrl.data.episodes import save_episode
from gendgrl.envs import procgen

MAX_LEVELS_PER_LEVEL_MODE = 1_000_000  # episodes_per_level walks every level of the split


@dataclass
class CollectStats:
    returns: list[float] = field(default_factory=list)
    lengths: list[int] = field(default_factory=list)
    levels: list[int] = field(default_factory=list)
    files: list[str] = field(default_factory=list)
    env_steps: int = 0  # including the dropped unfinished episodes
    seconds: float = 0.0

    @property
    def episodes(self) -> int:
        return len(self.returns)

    @property
    def transitions(self) -> int:
        return int(sum(self.lengths))

    @property
    def mean_return(self) -> float:
        return float(np.mean(self.returns)) if self.returns else float("nan")

    def summary(self) -> dict[str, Any]:
        return {
            "episodes": self.episodes,
            "transitions": self.transitions,
            "mean_return": self.mean_return,
            "std_return": float(np.std(self.returns)) if self.returns else float("nan"),
            "num_levels": len(set(self.levels)),
            "env_steps": self.env_steps,
            "seconds": self.seconds,
            "transitions_per_second": self.transitions / self.seconds if self.seconds else float("nan"),
        }


class _Episodes:
    """Per-lane buffers of the episode in progress; `finish` writes one lane's episode."""

    def __init__(self, num_lanes: int, out_dir: Path, start_index: int, split: procgen.LevelSplit, **save_kw):
        self.frames: list[list[np.ndarray]] = [[] for _ in range(num_lanes)]
        self.actions: list[list[int]] = [[] for _ in range(num_lanes)]
        self.rewards: list[list[float]] = [[] for _ in range(num_lanes)]
        self.out_dir, self.next_index, self.split, self.save_kw = out_dir, start_index, split, save_kw
        self.stats = CollectStats()

    def step(self, lane: int, obs: np.ndarray, action: int, reward: float) -> None:
        self.frames[lane].append(obs)
        self.actions[lane].append(int(action))
        self.rewards[lane].append(float(reward))

    def finish(self, lane: int, next_obs: np.ndarray, level: int) -> None:
        if not self.split.contains(level):  # procgen drew a level outside the split: a bug, never silent
            raise RuntimeError(f"episode on level {level}, outside the requested levels {self.split}")
        length = len(self.actions[lane])
        rewards = np.asarray(self.rewards[lane], np.float32)
        path = save_episode(
            self.out_dir,
            observations=np.stack([*self.frames[lane], next_obs]),
            actions=np.asarray(self.actions[lane], np.int64),
            rewards=rewards,
            dones=np.eye(1, length, length - 1, dtype=np.float32)[0],  # done at the last step only
            index=self.next_index,
            level=int(level),
            **self.save_kw,
        )
        self.next_index += 1
        self.stats.returns.append(float(rewards.sum(dtype=np.float64)))
        self.stats.lengths.append(length)
        self.stats.levels.append(int(level))
        self.stats.files.append(path.name)
        self.drop(lane)

    def drop(self, lane: int) -> None:
        self.frames[lane], self.actions[lane], self.rewards[lane] = [], [], []


def collect_episodes(
    policy: procgen.Policy,
    game: str,
    split: procgen.LevelSplit,
    out_dir: str | Path,
    *,
    num_transitions: int | None = None,
    episodes_per_level: int | None = None,
    num_envs: int = 64,
    seed: int = 0,
    start_index: int = 0,
    distribution_mode: str = "easy",
    fmt: str = "npz",
    obs_layout: str = "hwc",
    obs_dtype: str = "uint8",
    compress: bool = True,
    finish_running: bool = True,
    progress: bool = False,
) -> CollectStats:
    """Write whole episodes of `policy` on `split` into `out_dir`; see the module docstring for the two modes.
    Episode indices start at `start_index` (so several sources can share one folder)."""
    procgen.check_game(game)
    if (num_transitions is None) == (episodes_per_level is None):
        raise ValueError("give exactly one of num_transitions (the official collector) or episodes_per_level")
    if num_envs < 1:
        raise ValueError(f"num_envs must be >= 1, got {num_envs}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    episodes = _Episodes(
        num_envs,
        out_dir,
        start_index,
        split,
        fmt=fmt,
        obs_layout=obs_layout,
        obs_dtype=obs_dtype,
        compress=compress,
    )
    started = time.time()
    if num_transitions is not None:
        if num_transitions < 1:
            raise ValueError(f"num_transitions must be >= 1, got {num_transitions}")
        _collect_transitions(
            policy,
            game,
            split,
            episodes,
            num_transitions,
            num_envs,
            seed,
            distribution_mode,
            progress,
            finish_running,
        )
    else:
        if episodes_per_level < 1:
            raise ValueError(f"episodes_per_level must be >= 1, got {episodes_per_level}")
        if split.any_level or split.num_levels > MAX_LEVELS_PER_LEVEL_MODE:
            raise ValueError(
                f"episodes_per_level plays every level of the split; {split} has {split.num_levels} levels. "
                "Give a bounded level range (e.g. levels {start: 0, stop: 1000})."
            )
        levels = np.arange(split.low, split.high)
        _collect_per_level(
            policy, game, levels, episodes, episodes_per_level, num_envs, seed, distribution_mode, progress
        )
    episodes.stats.seconds = time.time() - started
    return episodes.stats


def _collect_transitions(
    policy, game, split, episodes, num_transitions, num_envs, seed, mode, progress, finish_running
) -> None:
    from rich.progress import Progress

    stats = episodes.stats
    env = procgen.ProcgenVecEnv.from_split(game, split, num_envs, distribution_mode=mode, rand_seed=seed)
    obs, _ = env.reset()
    state = policy.initial_state(num_envs)
    episode_start = np.ones(num_envs, bool)
    last_reward = np.zeros(num_envs, np.float32)
    slots = np.arange(num_envs)
    recording = np.ones(num_envs, bool)  # lanes whose current episode will be kept
    with Progress(disable=not progress) as bar:
        task = bar.add_task(f"collect {game}", total=num_transitions)
        while recording.any():
            actions, state = policy.act(obs, state, episode_start, last_reward, slots=slots)
            next_obs, rewards, terminated, _, infos = env.step(np.asarray(actions))
            stats.env_steps += num_envs
            for lane in np.flatnonzero(recording):
                episodes.step(lane, obs[lane], actions[lane], rewards[lane])
            for lane in np.flatnonzero(terminated & recording):
                episodes.finish(lane, next_obs[lane], infos["prev_level_seed"][lane])
                if stats.transitions >= num_transitions:
                    # enough: start no new episodes; either let the running ones end (no bias towards
                    # short episodes) or drop them (the official collector)
                    recording[lane] = False
                    if not finish_running:
                        recording[:] = False
                        break
            bar.update(task, completed=min(stats.transitions, num_transitions))
            obs, episode_start, last_reward = next_obs, terminated, np.where(terminated, 0.0, rewards)
    env.close()


def _collect_per_level(policy, game, levels, episodes, per_level, num_envs, seed, mode, progress) -> None:
    """Lanes each hold a single-level env that plays `per_level` consecutive episodes of its level."""
    from rich.progress import Progress

    queue = list(levels[::-1])
    lanes: list[dict[str, Any] | None] = [None] * min(num_envs, len(queue))

    def open_lane() -> dict[str, Any] | None:
        if not queue:
            return None
        level = int(queue.pop())
        env = procgen.ProcgenVecEnv(
            game, 1, level, 1, distribution_mode=mode, rand_seed=seed + level, num_threads=0
        )
        obs, _ = env.reset()
        return {"env": env, "level": level, "obs": obs, "done": 0, "start": True, "reward": 0.0}

    lanes = [open_lane() for _ in lanes]
    state = policy.initial_state(len(lanes))
    with Progress(disable=not progress) as bar:
        task = bar.add_task(f"collect {game}", total=len(levels) * per_level)
        while any(lane is not None for lane in lanes):
            alive = [i for i, lane in enumerate(lanes) if lane is not None]
            obs = np.concatenate([lanes[i]["obs"] for i in alive])
            starts = np.array([lanes[i]["start"] for i in alive])
            last_rewards = np.array([lanes[i]["reward"] for i in alive], np.float32)
            actions, state = policy.act(obs, state, starts, last_rewards, slots=np.array(alive))
            for action, i in zip(np.asarray(actions), alive):
                lane = lanes[i]
                next_obs, reward, terminated, _, _ = lane["env"].step(np.array([action]))
                episodes.stats.env_steps += 1
                episodes.step(i, lane["obs"][0], action, reward[0])
                lane["obs"], lane["start"], lane["reward"] = next_obs, bool(terminated[0]), float(reward[0])
                if terminated[0]:
                    episodes.finish(i, next_obs[0], lane["level"])
                    lane["reward"] = 0.0
                    lane["done"] += 1
                    bar.advance(task)
                    if lane["done"] == per_level:
                        lane["env"].close()
                        lanes[i] = open_lane()
