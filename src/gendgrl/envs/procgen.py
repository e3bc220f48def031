"""Procgen for gendgrl: games, level splits, a vector env, exact-episode evaluation, normalization.

Everything here sits directly on procgen's gym3 env (`procgen.ProcgenGym3Env`, package procgen-mirror):
  - gym3 auto-resets. After `act(a)`, `observe()` returns the reward of that step, the next observation and
    `first`; `first[i]` is True when env i's episode ended at that step, and then the observation is already
    the first frame of its next episode. `get_info()[i]["prev_level_seed"]` names the level that just ended.
  - Procgen's internal time limits (e.g. 1000 steps) look exactly like termination in gym3; like the official
    gen_dgrl code we report them as `terminated`.
  - `distribution_mode` defaults to "hard" in procgen; everything here defaults to "easy" (the paper's mode).

`procgen` is imported lazily, so the analysis helpers (`LevelSplit`, `normalize`) work without it.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from gendgrl import quiet

GAMES = (
    "bigfish",
    "bossfight",
    "caveflyer",
    "chaser",
    "climber",
    "coinrun",
    "dodgeball",
    "fruitbot",
    "heist",
    "jumper",
    "leaper",
    "maze",
    "miner",
    "ninja",
    "plunder",
    "starpilot",
)
# procgen also has "exploration", which pins one fixed level per game and so cannot take level splits
DISTRIBUTION_MODES = ("easy", "hard", "extreme", "memory")
NUM_ACTIONS = 15  # procgen's fixed set of button combos, the same for every game
OBS_SHAPE = (64, 64, 3)  # uint8 RGB, HWC
MAX_LEVEL = 2**31 - 1  # procgen level seeds are int32; levels lie in [0, MAX_LEVEL)


def check_game(name: str) -> str:
    """Return `name` if it is a Procgen game, else raise a ValueError that lists the valid ones."""
    if name not in GAMES:
        raise ValueError(f"unknown Procgen game {name!r}; valid games: {', '.join(GAMES)}")
    return name


def _check_distribution_mode(mode: str) -> str:
    if mode not in DISTRIBUTION_MODES:
        raise ValueError(
            f"unknown distribution_mode {mode!r}; valid modes: {', '.join(DISTRIBUTION_MODES)} "
            "(the paper uses 'easy')"
        )
    return mode


def _make_gym3_env(game: str, num: int, start_level: int, num_levels: int, distribution_mode: str, **kw):
    with quiet.gym_notice_hidden():  # lazy: procgen imports old gym, which prints a notice on import
        from procgen import ProcgenGym3Env

    return ProcgenGym3Env(
        num=num,
        env_name=game,
        start_level=start_level,
        num_levels=num_levels,
        distribution_mode=distribution_mode,
        **kw,
    )


# ----------------------------------------------------------------------------------------------------
# Level splits
# ----------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LevelSplit:
    """A set of Procgen levels [start, stop); `stop=None` means up to 2**31-1 (all remaining level seeds).

    `any_level=True` is procgen's `num_levels=0` mode, which the official gen_dgrl code used for its test
    split: levels come from the whole distribution [0, 2**31-1) and `start`/`stop` are ignored (procgen
    ignores `start_level` there too), so train and val levels can appear, with negligible probability.
    """

    name: str
    start: int
    stop: int | None = None
    any_level: bool = False

    def __post_init__(self):
        stop = MAX_LEVEL if self.stop is None else self.stop
        if not 0 <= self.start < stop <= MAX_LEVEL:
            raise ValueError(
                f"level split {self.name!r}: need 0 <= start < stop <= 2**31-1, got start={self.start}, "
                f"stop={self.stop} (use stop=None for 'all levels from start on')"
            )

    @property
    def low(self) -> int:
        """First level that can be drawn."""
        return 0 if self.any_level else self.start

    @property
    def high(self) -> int:
        """One past the last level that can be drawn."""
        return MAX_LEVEL if self.any_level or self.stop is None else self.stop

    @property
    def num_levels(self) -> int:
        return self.high - self.low

    def contains(self, level: int | np.ndarray) -> bool | np.ndarray:
        level = np.asarray(level)
        inside = (level >= self.low) & (level < self.high)
        return bool(inside) if inside.ndim == 0 else inside

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """`n` level seeds drawn uniformly with replacement from the split (int64). For `any_level` they come
        from [0, 2**31-1), the same distribution as procgen's `num_levels=0`, but from our seeded rng, so an
        evaluation is reproducible (procgen itself would draw them from its own `rand_seed`)."""
        return rng.integers(self.low, self.high, size=n, dtype=np.int64)

    def procgen_levels(self) -> dict[str, int]:
        """`start_level`/`num_levels` for a procgen env that samples this split itself (training, data)."""
        if self.any_level:
            return {"start_level": self.start, "num_levels": 0}
        return {"start_level": self.low, "num_levels": self.num_levels}

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> LevelSplit:
        """Build from a plain mapping or an OmegaConf node, e.g. `{name: val, start: 200, stop: 250}`."""
        keys = {"name", "start", "stop", "any_level"}
        unknown = set(cfg) - keys
        if unknown or not {"name", "start"} <= set(cfg):
            raise ValueError(
                f"level split config {dict(cfg)!r}: keys must be name, start (required), stop, any_level; "
                f"unknown: {sorted(unknown)}"
            )
        stop = cfg.get("stop")
        return cls(
            name=str(cfg["name"]),
            start=int(cfg["start"]),
            stop=None if stop is None else int(stop),
            any_level=bool(cfg.get("any_level", False)),
        )

    def to_config(self) -> dict[str, Any]:
        return asdict(self)


def paper_splits(
    num_train_levels: int = 200, num_val_levels: int = 50, test_any_level: bool = False
) -> dict[str, LevelSplit]:
    """The paper's splits: train [0, 200), val [200, 250), test [250, 2**31-1).

    The official code ran its test split with procgen's `num_levels=0` (any level, start ignored); pass
    `test_any_level=True` to reproduce that instead of a test set disjoint from train and val.
    """
    val_start = num_train_levels
    test_start = num_train_levels + num_val_levels
    return {
        "train": LevelSplit("train", 0, num_train_levels),
        "val": LevelSplit("val", val_start, test_start),
        "test": LevelSplit("test", test_start, None, any_level=test_any_level),
    }


# ----------------------------------------------------------------------------------------------------
# Vector env (training and data collection: procgen samples the levels itself)
# ----------------------------------------------------------------------------------------------------


class ProcgenVecEnv:
    """A gymnasium-style batch of `num_envs` Procgen envs on one `ProcgenGym3Env` (its C++ batching).

    - `observation_space`/`action_space` describe ONE env (like baselines' VecEnv): Box(0, 255, (64, 64, 3),
      uint8) and Discrete(15); `single_observation_space`/`single_action_space` are the same objects, for code
      written against gymnasium's vector API.
    - `reset() -> (obs[N, 64, 64, 3] uint8, info)`; `step(actions[N]) -> (obs, rewards, terminated, truncated,
      infos)`.
    - Auto-reset: `terminated[i]` means env i's episode ended at this step (goal, death or procgen's own time
      limit, which gym3 cannot tell apart), and `obs[i]` is then already the first frame of its next episode.
      `truncated` is always False. There is no separate final observation (procgen does not expose it).
    - `infos` is a dict of arrays: `level_seed` (level now being played), `prev_level_seed` (level that just
      ended, where terminated), `prev_level_complete`, and `episode_return`/`episode_length` (valid where
      terminated, 0 elsewhere).
    - Levels: drawn by procgen from [start_level, start_level + num_levels) (num_levels=0: any level), in a
      sequence fixed by `rand_seed` (None: a random seed from the OS).
    """

    def __init__(
        self,
        game: str,
        num_envs: int,
        start_level: int = 0,
        num_levels: int = 0,
        distribution_mode: str = "easy",
        rand_seed: int | None = None,
        num_threads: int | None = None,
    ):
        check_game(game)
        _check_distribution_mode(distribution_mode)
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        if start_level < 0 or num_levels < 0 or start_level + num_levels > MAX_LEVEL:
            raise ValueError(
                f"need start_level >= 0, num_levels >= 0 and start_level + num_levels <= 2**31-1, "
                f"got start_level={start_level}, num_levels={num_levels}"
            )
        self.game = game
        self.num_envs = num_envs
        self.start_level = start_level
        self.num_levels = num_levels
        self.distribution_mode = distribution_mode
        self.rand_seed = rand_seed
        # procgen's stepping pool; its default of 4 oversubscribes small machines
        self.num_threads = min(4, os.cpu_count() or 1) if num_threads is None else num_threads
        self.single_observation_space = gym.spaces.Box(0, 255, OBS_SHAPE, np.uint8)
        self.single_action_space = gym.spaces.Discrete(NUM_ACTIONS)
        self.observation_space = self.single_observation_space
        self.action_space = self.single_action_space
        self._num_resets = 0
        self._env = None
        self._build(rand_seed)

    @classmethod
    def from_split(cls, game: str, split: LevelSplit, num_envs: int, **kwargs) -> ProcgenVecEnv:
        return cls(game, num_envs, **split.procgen_levels(), **kwargs)

    def _build(self, rand_seed: int | None) -> None:
        if self._env is not None:
            self._env.close()
        self._env = _make_gym3_env(
            self.game,
            self.num_envs,
            self.start_level,
            self.num_levels,
            self.distribution_mode,
            rand_seed=rand_seed,
            num_threads=self.num_threads,
        )
        self._episode_return = np.zeros(self.num_envs, np.float64)
        self._episode_length = np.zeros(self.num_envs, np.int64)
        self._stepped = False

    def _infos(self) -> dict[str, np.ndarray]:
        raw = self._env.get_info()
        return {
            "level_seed": np.array([d["level_seed"] for d in raw], np.int64),
            "prev_level_seed": np.array([d["prev_level_seed"] for d in raw], np.int64),
            "prev_level_complete": np.array([d["prev_level_complete"] for d in raw], bool),
        }

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """First frames of fresh episodes in all envs. gym3 cannot reset in place, so after any step (or when
        `seed` is given) the underlying env is rebuilt; its `rand_seed` is `seed`, or one derived from the
        constructor's `rand_seed` and the reset count (so a seeded run stays reproducible)."""
        if seed is not None:
            self._build(seed)
        elif self._stepped:
            self._num_resets += 1
            derived = None
            if self.rand_seed is not None:
                derived = int(np.random.default_rng([self.rand_seed, self._num_resets]).integers(MAX_LEVEL))
            self._build(derived)
        _, obs, _ = self._env.observe()
        return obs["rgb"], self._infos()

    def step(self, actions: np.ndarray):
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs,) or not np.issubdtype(actions.dtype, np.integer):
            raise ValueError(
                f"actions must be ints of shape ({self.num_envs},), got {actions.dtype} {actions.shape}"
            )
        if actions.min() < 0 or actions.max() >= NUM_ACTIONS:
            raise ValueError(
                f"actions must lie in [0, {NUM_ACTIONS}), got min {actions.min()} max {actions.max()}"
            )
        self._stepped = True
        self._env.act(actions.astype(np.int32))
        rewards, obs, first = self._env.observe()
        terminated = first.astype(bool)
        self._episode_return += rewards
        self._episode_length += 1
        infos = self._infos()
        infos["episode_return"] = np.where(terminated, self._episode_return, 0.0)
        infos["episode_length"] = np.where(terminated, self._episode_length, 0)
        self._episode_return[terminated] = 0.0
        self._episode_length[terminated] = 0
        truncated = np.zeros(self.num_envs, bool)
        return obs["rgb"], rewards.astype(np.float32), terminated, truncated, infos

    def close(self) -> None:
        if self._env is not None:
            self._env.close()
            self._env = None

    def __enter__(self) -> ProcgenVecEnv:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# ----------------------------------------------------------------------------------------------------
# Policies and exact-episode evaluation
# ----------------------------------------------------------------------------------------------------


class Policy(Protocol):
    """What `evaluate` drives. The seam between agents (including sequence models) and environments.

    `evaluate` keeps N slots; each step it calls `act` once for the B slots that are still playing:
      - observations: uint8 (B, 64, 64, 3), HWC as procgen renders them;
      - state: whatever `initial_state(N)` returned (or the last `act` returned), covering all N slots;
      - episode_start: bool (B,), True on the first step of a slot's episode: forget that slot's history;
      - last_reward: float (B,), the reward of the slot's previous step, 0 at episode start (DT subtracts it
        from its return-to-go);
      - slots: int (B,), which of the N slots the rows are, so per-slot state can be indexed.
    It returns actions int (B,) in [0, 15) and the new state.
    """

    def initial_state(self, num_envs: int) -> Any: ...

    def act(
        self,
        observations: np.ndarray,
        state: Any,
        episode_start: np.ndarray,
        last_reward: np.ndarray,
        *,
        slots: np.ndarray,
    ) -> tuple[np.ndarray, Any]: ...


class RandomPolicy:
    """Uniform random actions from a seeded generator (its draws depend on the batch order, so results vary
    with `num_envs`)."""

    def __init__(self, seed: int = 0):
        self.rng = np.random.default_rng(seed)

    def initial_state(self, num_envs: int) -> None:
        return None

    def act(self, observations, state, episode_start, last_reward, *, slots):
        return self.rng.integers(0, NUM_ACTIONS, size=len(observations)), state


class FunctionPolicy:
    """Wraps a stateless `fn(observations uint8 (B, 64, 64, 3)) -> actions (B,)`."""

    def __init__(self, fn: Callable[[np.ndarray], np.ndarray]):
        self.fn = fn

    def initial_state(self, num_envs: int) -> None:
        return None

    def act(self, observations, state, episode_start, last_reward, *, slots):
        return self.fn(observations), state


@dataclass
class EvalResult:
    """Per-episode results, in the order of the evaluated level list (raw, unnormalized returns)."""

    returns: np.ndarray  # float64 (K,)
    lengths: np.ndarray  # int64 (K,)
    levels: np.ndarray  # int64 (K,)
    truncated: np.ndarray | None = None  # bool (K,): cut by max_episode_steps, not ended by the game
    game: str = ""
    split: str = ""
    # (K,) str: a digest of each episode's level and action sequence. A level plays deterministically, so
    # equal digests are the same trajectory: a deterministic policy on one level repeats one episode.
    trajectories: list[str] | None = None

    def __post_init__(self):
        if self.truncated is None:
            self.truncated = np.zeros(len(self.returns), bool)

    @property
    def distinct_trajectories(self) -> int | None:
        return None if self.trajectories is None else len(set(self.trajectories))

    @property
    def one_trajectory(self) -> bool:
        """Several episodes that were all one trajectory: their spread is zero by construction, not a
        sample, so no interval over them means anything."""
        return len(self) > 1 and self.distinct_trajectories == 1

    @property
    def mean(self) -> float:
        return float(np.mean(self.returns))

    def __len__(self) -> int:
        return len(self.returns)

    def to_dict(self) -> dict[str, Any]:
        return {
            "game": self.game,
            "split": self.split,
            "episodes": len(self),
            "return_mean": self.mean,
            "returns": [float(r) for r in self.returns],
            "lengths": [int(n) for n in self.lengths],
            "levels": [int(lv) for lv in self.levels],
            "truncated": [bool(t) for t in self.truncated],
            **(
                {}
                if self.trajectories is None
                else {
                    "trajectories": list(self.trajectories),
                    "distinct_trajectories": self.distinct_trajectories,
                    "one_trajectory": self.one_trajectory,
                }
            ),
        }


def evaluate(
    policy: Policy,
    game: str,
    split: LevelSplit,
    episodes: int = 100,
    num_envs: int = 16,
    seed: int = 0,
    distribution_mode: str = "easy",
    max_episode_steps: int | None = None,
    progress: bool = False,
    level_pool: Any = None,
) -> EvalResult:
    """Exactly `episodes` complete episodes on levels `split.sample(episodes, np.random.default_rng(seed))`,
    or, given a `level_pool` (the split's levels a run's data covers), drawn from the pool by the same rng.

    Unlike the official protocol (one env, procgen-chosen levels, no seed) the levels are reproducible, and
    `num_envs` slots run side by side with one batched policy call per step. Every episode is played on its
    own single-level env, so for a policy that acts deterministically per slot the per-level returns do not
    depend on `num_envs`. See `evaluate_levels` for the loop.

    An `any_level` split (procgen's `num_levels=0`) still draws its levels from our seeded rng, from
    [0, 2**31-1) like procgen would, so its results are reproducible too.
    """
    check_game(game)
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    rng = np.random.default_rng(seed)
    if level_pool is None:
        levels = split.sample(episodes, rng)
    else:
        pool = np.asarray(level_pool, np.int64).reshape(-1)
        if len(pool) == 0 or not split.contains(pool).all():
            raise ValueError(
                f"level_pool must be non-empty levels of split {split.name!r}, got {pool[:5]}..."
            )
        levels = rng.choice(pool, episodes)
    result = evaluate_levels(
        policy,
        game,
        levels,
        num_envs=num_envs,
        distribution_mode=distribution_mode,
        max_episode_steps=max_episode_steps,
        progress=progress,
        description=f"eval {game}/{split.name}",
    )
    result.split = split.name
    return result


class _Slot:
    """One episode in progress: a single-level env and its bookkeeping."""

    def __init__(self, index: int, level: int, game: str, distribution_mode: str):
        self.index = index  # position in the level list
        self.level = int(level)
        # num_levels=1 pins the level; the in-episode dynamics depend only on the level seed, not rand_seed
        self.env = _make_gym3_env(game, 1, int(level), 1, distribution_mode, rand_seed=0, num_threads=0)
        _, obs, _ = self.env.observe()
        self.obs = obs["rgb"]
        self.ret = 0.0
        self.length = 0
        self.last_reward = 0.0
        self.actions: list[int] = []

    def trajectory_digest(self) -> str:
        digest = hashlib.blake2b(digest_size=6)
        digest.update(int(self.level).to_bytes(4, "little"))
        digest.update(np.asarray(self.actions, np.uint8).tobytes())
        return digest.hexdigest()


def evaluate_levels(
    policy: Policy,
    game: str,
    levels: np.ndarray,
    num_envs: int = 16,
    distribution_mode: str = "easy",
    max_episode_steps: int | None = None,
    progress: bool = False,
    description: str = "eval",
) -> EvalResult:
    """One complete episode on each entry of `levels` (repeats allowed), `num_envs` at a time.

    Each slot plays a fresh `ProcgenGym3Env(num=1, start_level=level, num_levels=1)`; when its episode ends
    the slot takes the next queued level, so only first episodes count and short levels are not
    over-represented. `max_episode_steps` cuts an episode (flagged in `truncated`).
    """
    check_game(game)
    _check_distribution_mode(distribution_mode)
    levels = np.asarray(levels, np.int64).reshape(-1)
    if len(levels) == 0:
        raise ValueError("levels is empty: nothing to evaluate")
    if levels.min() < 0 or levels.max() >= MAX_LEVEL:
        raise ValueError(f"levels must lie in [0, 2**31-1), got min {levels.min()} max {levels.max()}")
    if num_envs < 1:
        raise ValueError(f"num_envs must be >= 1, got {num_envs}")
    if max_episode_steps is not None and max_episode_steps < 1:
        raise ValueError(f"max_episode_steps must be None or >= 1, got {max_episode_steps}")
    if not (hasattr(policy, "act") and hasattr(policy, "initial_state")):
        raise TypeError(
            f"{type(policy).__name__} is not a Policy: it needs initial_state(num_envs) and "
            "act(observations, state, episode_start, last_reward, *, slots); wrap a plain function with "
            "FunctionPolicy(fn)"
        )
    from rich.progress import MofNCompleteColumn, Progress

    k = len(levels)
    num_slots = min(num_envs, k)
    returns = np.zeros(k, np.float64)
    lengths = np.zeros(k, np.int64)
    truncated = np.zeros(k, bool)
    trajectories = [""] * k
    next_index = 0

    def next_episode() -> _Slot | None:
        nonlocal next_index
        if next_index >= k:
            return None
        slot = _Slot(next_index, levels[next_index], game, distribution_mode)
        next_index += 1
        return slot

    slots = [next_episode() for _ in range(num_slots)]
    state = policy.initial_state(num_slots)
    with Progress(*Progress.get_default_columns(), MofNCompleteColumn(), disable=not progress) as bar:
        task = bar.add_task(description, total=k)
        while True:
            alive = [i for i, s in enumerate(slots) if s is not None]
            if not alive:
                break
            obs = np.concatenate([slots[i].obs for i in alive])
            episode_start = np.array([slots[i].length == 0 for i in alive])
            last_reward = np.array([slots[i].last_reward for i in alive], np.float32)
            actions, state = policy.act(obs, state, episode_start, last_reward, slots=np.array(alive))
            actions = np.asarray(actions).reshape(-1)
            if len(actions) != len(alive) or not np.issubdtype(actions.dtype, np.integer):
                raise ValueError(
                    f"policy returned {actions.dtype} actions of shape {actions.shape}; expected ints of "
                    f"shape ({len(alive)},), one per observation"
                )
            if actions.min() < 0 or actions.max() >= NUM_ACTIONS:
                raise ValueError(f"policy returned actions outside [0, {NUM_ACTIONS}): {actions}")
            for action, i in zip(actions, alive):
                slot = slots[i]
                slot.env.act(np.array([action], np.int32))
                rew, obs_i, first = slot.env.observe()
                slot.ret += float(rew[0])
                slot.length += 1
                slot.actions.append(int(action))
                cut = max_episode_steps is not None and slot.length >= max_episode_steps
                if first[0] or cut:
                    returns[slot.index] = slot.ret
                    lengths[slot.index] = slot.length
                    truncated[slot.index] = not first[0]
                    trajectories[slot.index] = slot.trajectory_digest()
                    slot.env.close()
                    slots[i] = next_episode()
                    bar.advance(task)
                else:
                    slot.obs = obs_i["rgb"]
                    slot.last_reward = float(rew[0])
    return EvalResult(returns, lengths, levels, truncated, game=game, trajectories=trajectories)


# ----------------------------------------------------------------------------------------------------
# Min-max normalization (R - R_min) / (R_max - R_min), easy mode
# ----------------------------------------------------------------------------------------------------

_COBBE2020_EASY = {
    "bigfish": (1.0, 40.0),
    "bossfight": (0.5, 13.0),
    "caveflyer": (3.5, 12.0),
    "chaser": (0.5, 13.0),
    "climber": (2.0, 12.6),
    "coinrun": (5.0, 10.0),
    "dodgeball": (1.5, 19.0),
    "fruitbot": (-1.5, 32.4),
    "heist": (3.5, 10.0),
    "jumper": (3.0, 10.0),
    "leaper": (3.0, 10.0),
    "maze": (5.0, 10.0),
    "miner": (1.5, 13.0),
    "ninja": (3.5, 10.0),
    "plunder": (4.5, 30.0),
    "starpilot": (2.5, 64.0),
}
NORMALIZATION: dict[str, dict[str, tuple[float, float]]] = {
    # Cobbe et al. 2020 (arXiv 1912.01588), Appendix C, easy mode: the correct constants
    "cobbe2020_easy": _COBBE2020_EASY,
    # the official gen_dgrl utils/plot.py: the same except jumper and leaper, which carry Cobbe's hard values;
    # use these to reproduce the paper's normalized numbers for those two games
    "gen_dgrl": {**_COBBE2020_EASY, "jumper": (1.0, 10.0), "leaper": (1.5, 10.0)},
}


def normalize(game: str, returns, constants: str = "cobbe2020_easy"):
    """Min-max normalized score(s) of raw return(s): a float for a scalar, else an array. Not clipped."""
    if constants not in NORMALIZATION:
        raise ValueError(f"unknown normalization constants {constants!r}; valid: {', '.join(NORMALIZATION)}")
    r_min, r_max = NORMALIZATION[constants][check_game(game)]
    scores = (np.asarray(returns, np.float64) - r_min) / (r_max - r_min)
    return float(scores) if scores.ndim == 0 else scores
