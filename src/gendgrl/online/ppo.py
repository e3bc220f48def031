"""PPO behaviour policies for Procgen (the paper's data-collecting agents), CleanRL-style.

    python -m gendgrl.online.ppo env.game=coinrun                    # the paper's setup, 25M steps
    python -m gendgrl.online.ppo env.game=coinrun ppo.total_env_steps=2e6 ppo.num_envs=32
    python -m gendgrl.online.ppo env.game=coinrun resume=true        # continue from last.pt

Setup (paper Table "hyperparameters used for PPO in Procgen", after Raileanu & Fergus 2021): IMPALA trunk
[16, 32, 32] -> 256, a linear actor (15 logits) and critic; gamma 0.999, GAE lambda 0.95, 64 envs x 256 steps,
8 minibatches, 3 epochs, clip 0.2, no value clipping (the official code clips; `ppo.clip_value=true`),
entropy 0.01, value 0.5, Adam lr 5e-4 eps 1e-5, grad-norm 0.5, advantages normalized per update, rewards
scaled by a running std of the discounted return (baselines' VecNormalize(ret=True)).

A run folder holds `checkpoints/update_XXXXX.pt` (every `checkpoint.every_updates` updates, each scored on
training levels and listed in `checkpoints/index.json`), `final.pt`, `last.pt` (resume state), `tensorboard/`
and `results.json` (the schema of offline runs, `gendgrl.train`). `gendgrl-collect` rolls the checkpoints out.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.distributions import Categorical

import gendgrl
from gendgrl import config_schema, hardware
from gendgrl.envs import procgen
from gendgrl.errors import ConfigError
from gendgrl.evaluation import evaluate_splits, generalization_gap, print_summary
from gendgrl.models.impala import (
    LEGACY_RESIDUAL_BLOCK,
    ImpalaEncoder,
    check_residual_block,
    frames_to_float,
    linear_head,
)
from gendgrl.runs import remove_unstarted_run_folder
from gendgrl.utils import atomic_write_bytes, atomic_write_json, seed_everything

log = logging.getLogger(__name__)
CONF_DIR = Path(__file__).resolve().parents[3] / "conf"
ARCH_NAME = "impala_actor_critic"
CHECKPOINT_FORMAT = "gendgrl-ppo"
PRECISIONS = config_schema.POLICY_PRECISIONS  # declared once, with the config values


_LEGACY_LOGGED: set[str] = set()  # checkpoints whose legacy block was already reported (once per path)


class CheckpointError(ValueError):
    """A checkpoint that cannot be used here (wrong game, architecture or file type)."""


# ----------------------------------------------------------------------------------------------------
# The network and the Policy seam
# ----------------------------------------------------------------------------------------------------


class ActorCritic(nn.Module):
    """IMPALA trunk -> actor logits (orthogonal init, gain 0.01) and a scalar value (gain 1)."""

    def __init__(
        self,
        num_actions: int = procgen.NUM_ACTIONS,
        channels=(16, 32, 32),
        hidden: int = 256,
        residual_block: str = "official",
    ):
        super().__init__()
        self.arch = {
            "name": ARCH_NAME,
            "num_actions": num_actions,
            "channels": list(channels),
            "hidden": hidden,
            "residual_block": check_residual_block(residual_block),
        }
        self.encoder = ImpalaEncoder(channels=tuple(channels), hidden=hidden, residual_block=residual_block)
        self.actor = linear_head(hidden, num_actions, gain=0.01)
        self.critic = linear_head(hidden, 1, gain=1.0)
        # NHWC weights to match the NHWC frames: oneDNN's fast bf16 kernels need both (perf report §2.1)
        self.to(memory_format=torch.channels_last)

    def forward(self, frames: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """uint8 frames (B, 64, 64, 3) -> logits (B, A) float32, values (B,) float32."""
        x = frames_to_float(frames).contiguous(
            memory_format=torch.channels_last
        )  # /255, like the official PPO
        h = self.encoder(x)
        return self.actor(h).float(), self.critic(h).squeeze(-1).float()


def resolve_precision(precision: str, device: str | torch.device = "cpu") -> str:
    """`auto` -> "bf16" where the device has native bf16 (a CPU with AMX / AVX512-BF16, a GPU of compute
    capability >= 8.0), else "fp32": emulated bf16 (AVX2-only CPUs, older GPUs) is slower than fp32."""
    if precision not in PRECISIONS:
        raise ValueError(f"unknown precision {precision!r}; valid: {', '.join(PRECISIONS)}")
    if precision == "auto":
        return "bf16" if hardware.bf16_is_fast(torch.device(device).type) else "fp32"
    return precision


def autocast(precision: str, device: str | torch.device = "cpu"):
    """bf16 autocast on CPU roughly halves the cost of the ResNet (see benchmarks/bench_ppo.py)."""
    device_type = torch.device(device).type
    enabled = resolve_precision(precision, device_type) == "bf16"
    return torch.autocast(device_type, dtype=torch.bfloat16, enabled=enabled)


class PPOPolicy:
    """An `ActorCritic` as a `gendgrl.envs.procgen.Policy`: sampled actions (what PPO and the official
    collector do) or greedy ones."""

    def __init__(
        self, model: ActorCritic, action_selection: str = "sample", precision: str = "auto", seed: int = 0
    ):
        if action_selection not in ("sample", "greedy"):
            raise ValueError(f"action_selection must be 'sample' or 'greedy', got {action_selection!r}")
        self.model = model
        self.action_selection = action_selection
        self.precision = precision
        self.generator = torch.Generator().manual_seed(seed)
        self.meta: dict[str, Any] = {}

    @property
    def device(self) -> torch.device:
        """Where the model is: the policy runs there; the environments stay on the CPU."""
        return next(self.model.parameters()).device

    def seed_actions(self, seed: int) -> None:
        self.generator.manual_seed(int(seed))

    def initial_state(self, num_envs: int) -> None:
        return None

    @torch.no_grad()
    def act(self, observations, state=None, episode_start=None, last_reward=None, *, slots=None):
        self.model.eval()
        device = self.device
        with autocast(self.precision, device):
            logits, _ = self.model(torch.as_tensor(observations, device=device))
        # one device-to-host copy per step: the actions, or the (B, 15) probabilities sampled on the CPU
        # with the seeded CPU generator (the same draws on either device)
        if self.action_selection == "greedy":
            actions = logits.argmax(-1).cpu()
        else:
            probs = torch.softmax(logits, -1).cpu()
            actions = torch.multinomial(probs, 1, generator=self.generator).squeeze(-1)
        return actions.numpy(), state


# ----------------------------------------------------------------------------------------------------
# Checkpoints: weights + what they were trained on, so collection can refuse a mismatch
# ----------------------------------------------------------------------------------------------------


def checkpoint_payload(model: ActorCritic, game: str, distribution_mode: str, **meta: Any) -> dict[str, Any]:
    return {
        "format": CHECKPOINT_FORMAT,
        "format_version": 1,
        "package_version": gendgrl.__version__,
        "game": game,
        "distribution_mode": distribution_mode,
        "arch": dict(model.arch),
        "model": {k: v.detach().cpu() for k, v in model.state_dict().items()},  # loads on any machine
        **meta,
    }


def save_checkpoint(path: str | Path, payload: dict[str, Any]) -> None:
    import io

    buffer = io.BytesIO()
    torch.save(payload, buffer)
    atomic_write_bytes(path, buffer.getvalue())


def load_checkpoint(path: str | Path, game: str | None = None, arch: dict[str, Any] | None = None) -> dict:
    """Read a PPO checkpoint; raise CheckpointError if it is not one, or was trained on another game, or has
    another architecture than `arch` (keys given there must match)."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist (train one: python -m gendgrl.online.ppo)")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:
        raise CheckpointError(f"cannot read checkpoint {path} ({type(exc).__name__}: {exc})") from exc
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        kind = (
            "a Lightning checkpoint" if isinstance(payload, dict) and "state_dict" in payload else "not one"
        )
        raise CheckpointError(
            f"{path} is not a gendgrl PPO checkpoint ({kind}); collection needs a behaviour policy written "
            "by "
            "`python -m gendgrl.online.ppo` (architecture impala_actor_critic)"
        )
    if "residual_block" not in payload["arch"]:
        # written before the block variant was recorded: the textbook block was the only one then
        payload["arch"]["residual_block"] = LEGACY_RESIDUAL_BLOCK
        log.log(
            logging.DEBUG if str(path) in _LEGACY_LOGGED else logging.INFO,
            "%s has no residual-block record (an older checkpoint): loading it with the textbook block "
            "x + F(relu(x)) it was trained with",
            path,
        )
        _LEGACY_LOGGED.add(str(path))
    if payload["arch"].get("name") != ARCH_NAME:
        raise CheckpointError(
            f"{path} has architecture {payload['arch'].get('name')!r}; this collector runs {ARCH_NAME!r}"
        )
    for key, want in (arch or {}).items():
        have = payload["arch"].get(key)
        if key in ("channels",):
            have, want = list(have or []), list(want)
        if have != want:
            raise CheckpointError(f"{path} has architecture {key}={have!r}, expected {want!r}")
    if game is not None and payload["game"] != game:
        raise CheckpointError(
            f"{path} is a policy for {payload['game']!r}, not {game!r}: pass a checkpoint trained on {game} "
            f"(python -m gendgrl.online.ppo env.game={game}) or set env.game={payload['game']}"
        )
    return payload


def load_policy(
    path: str | Path,
    game: str | None = None,
    action_selection: str = "sample",
    precision: str = "auto",
    seed=0,
    device: str | torch.device = "cpu",
) -> PPOPolicy:
    """A checkpoint's policy on `device` (collection resolves it like training: `device: auto`)."""
    payload = load_checkpoint(path, game)
    arch = payload["arch"]
    model = ActorCritic(arch["num_actions"], arch["channels"], arch["hidden"], arch["residual_block"])
    try:
        model.load_state_dict(payload["model"])
    except RuntimeError as exc:
        raise CheckpointError(f"{path}: weights do not fit architecture {arch}: {exc}") from exc
    policy = PPOPolicy(model.to(device), action_selection, precision, seed)
    policy.meta = {k: v for k, v in payload.items() if k not in ("model", "optimizer", "return_normalizer")}
    policy.meta["path"] = str(path)
    return policy


def read_index(run_dir: str | Path) -> list[dict[str, Any]]:
    """The scored checkpoints of a PPO run, in training order (the last entry with final=True)."""
    index = Path(run_dir) / "checkpoints" / "index.json"
    if not index.is_file():
        raise CheckpointError(
            f"{run_dir} is not a PPO run folder (no checkpoints/index.json); train one with "
            "`python -m gendgrl.online.ppo` or pass a checkpoint file"
        )
    entries = json.loads(index.read_text())
    for e in entries:
        e["path"] = str(Path(run_dir) / e["file"])
    return entries


# ----------------------------------------------------------------------------------------------------
# Return normalization: rewards / running std of the discounted return (baselines VecNormalize, ret=True)
# ----------------------------------------------------------------------------------------------------


class ReturnNormalizer:
    def __init__(self, num_envs: int, gamma: float, clip: float = 10.0, epsilon: float = 1e-8):
        self.gamma, self.clip, self.epsilon = gamma, clip, epsilon
        self.returns = np.zeros(num_envs, np.float64)
        self.mean, self.var, self.count = 0.0, 1.0, 1e-4

    def __call__(self, rewards: np.ndarray, terminated: np.ndarray) -> np.ndarray:
        self.returns = self.returns * self.gamma + rewards
        self._update(self.returns)
        self.returns[terminated] = 0.0
        return np.clip(rewards / np.sqrt(self.var + self.epsilon), -self.clip, self.clip).astype(np.float32)

    def _update(self, x: np.ndarray) -> None:  # parallel-variance merge (Chan et al.)
        batch_mean, batch_var, n = float(x.mean()), float(x.var()), len(x)
        delta, total = batch_mean - self.mean, self.count + n
        m2 = self.var * self.count + batch_var * n + delta**2 * self.count * n / total
        self.mean, self.var, self.count = self.mean + delta * n / total, m2 / total, total

    def state_dict(self) -> dict[str, Any]:
        return {"returns": self.returns, "mean": self.mean, "var": self.var, "count": self.count}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.returns, self.mean, self.var, self.count = (
            state["returns"],
            state["mean"],
            state["var"],
            state["count"],
        )


# ----------------------------------------------------------------------------------------------------
# The algorithm
# ----------------------------------------------------------------------------------------------------


@dataclass
class PPOHyperparameters:
    total_env_steps: int = 25_000_000
    num_envs: int = 64  # parallel envs
    num_steps: int = 256  # rollout length per env
    num_minibatches: int = 8
    update_epochs: int = 3
    gamma: float = 0.999
    gae_lambda: float = 0.95
    clip_coef: float = 0.2
    clip_value: bool = False  # the paper: no value clipping; the official code clipped
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    lr: float = 5e-4
    adam_eps: float = 1e-5
    max_grad_norm: float = 0.5
    normalize_returns: bool = True

    @property
    def batch_size(self) -> int:
        return self.num_envs * self.num_steps

    @property
    def num_updates(self) -> int:
        return max(1, int(self.total_env_steps) // self.batch_size)


def compute_gae(rewards, values, terminated, next_value, gamma: float, lam: float):
    """Advantages and returns (T, N). `terminated[t]` means the episode ended with the step at t."""
    advantages = torch.zeros_like(rewards)
    last = torch.zeros_like(next_value)
    for t in reversed(range(len(rewards))):
        next_values = next_value if t == len(rewards) - 1 else values[t + 1]
        nonterminal = 1.0 - terminated[t]
        delta = rewards[t] + gamma * next_values * nonterminal - values[t]
        advantages[t] = last = delta + gamma * lam * nonterminal * last
    return advantages, advantages + values


def ppo_loss(
    model: ActorCritic, mb: dict[str, torch.Tensor], hp: PPOHyperparameters
) -> dict[str, torch.Tensor]:
    """The clipped PPO objective on one minibatch (advantages already normalized per update)."""
    logits, values = model(mb["obs"])
    dist = Categorical(logits=logits)
    logratio = dist.log_prob(mb["actions"]) - mb["logprobs"]
    ratio = logratio.exp()
    adv = mb["advantages"]
    pg_loss = torch.max(-adv * ratio, -adv * ratio.clamp(1 - hp.clip_coef, 1 + hp.clip_coef)).mean()
    if hp.clip_value:
        clipped = mb["values"] + (values - mb["values"]).clamp(-hp.clip_coef, hp.clip_coef)
        v_loss = 0.5 * torch.max((values - mb["returns"]) ** 2, (clipped - mb["returns"]) ** 2).mean()
    else:
        v_loss = 0.5 * ((values - mb["returns"]) ** 2).mean()
    entropy = dist.entropy().mean()
    loss = pg_loss - hp.ent_coef * entropy + hp.vf_coef * v_loss
    with torch.no_grad():
        approx_kl = ((ratio - 1) - logratio).mean()
        clipfrac = ((ratio - 1).abs() > hp.clip_coef).float().mean()
    return {
        "loss": loss,
        "pg_loss": pg_loss,
        "v_loss": v_loss,
        "entropy": entropy,
        "approx_kl": approx_kl,
        "clipfrac": clipfrac,
    }


def ppo_update(model, optimizer, batch: dict[str, torch.Tensor], hp: PPOHyperparameters, precision: str, rng):
    """`update_epochs` passes over the rollout in `num_minibatches` shuffled minibatches."""
    model.train()
    batch = dict(batch)
    device = batch["actions"].device  # the rollout's device: the whole batch is already there
    adv = batch["advantages"]
    batch["advantages"] = (adv - adv.mean()) / (adv.std() + 1e-8)
    n = len(batch["actions"])
    mb_size = n // hp.num_minibatches
    stats: dict[str, list[torch.Tensor]] = {}
    for _ in range(hp.update_epochs):
        order = torch.from_numpy(rng.permutation(n)).to(device)
        for start in range(0, mb_size * hp.num_minibatches, mb_size):
            idx = order[start : start + mb_size]
            with autocast(precision, device):
                losses = ppo_loss(model, {k: v[idx] for k, v in batch.items()}, hp)
            optimizer.zero_grad(set_to_none=True)
            losses["loss"].backward()
            nn.utils.clip_grad_norm_(model.parameters(), hp.max_grad_norm)
            optimizer.step()
            for k, v in losses.items():  # kept on the device: one copy to the host per update, not per step
                stats.setdefault(k, []).append(v.detach().float())
    means = torch.stack([torch.stack(v).mean() for v in stats.values()]).tolist()  # one copy to the host
    return dict(zip(stats, means))


class Rollout:
    """Steps `env` with the current policy for `num_steps`, keeping what the update needs."""

    def __init__(
        self,
        env: procgen.ProcgenVecEnv,
        hp: PPOHyperparameters,
        precision: str,
        device: str | torch.device = "cpu",
    ):
        self.env, self.hp, self.precision, self.device = env, hp, precision, torch.device(device)
        t, n = hp.num_steps, env.num_envs
        # what the policy computes stays on its device (the update reads it there); rewards and terminations
        # come from the CPU envs and travel once per rollout, for the GAE
        on_device = {"device": self.device}
        self.obs = torch.zeros((t, n, *procgen.OBS_SHAPE), dtype=torch.uint8, **on_device)
        self.actions = torch.zeros((t, n), dtype=torch.long, **on_device)
        self.logprobs = torch.zeros((t, n), **on_device)
        self.values = torch.zeros((t, n), **on_device)
        self.rewards = torch.zeros((t, n))
        self.terminated = torch.zeros((t, n))
        self.normalizer = ReturnNormalizer(n, hp.gamma) if hp.normalize_returns else None
        self.next_obs, _ = env.reset()
        self.finished: list[tuple[float, int]] = []  # (return, length) of episodes finished since last read

    @torch.no_grad()
    def collect(self, model: ActorCritic) -> dict[str, torch.Tensor]:
        model.eval()
        for t in range(self.hp.num_steps):
            obs = torch.from_numpy(self.next_obs).to(self.device)
            with autocast(self.precision, self.device):
                logits, value = model(obs)
            dist = Categorical(logits=logits)
            action = dist.sample()
            self.obs[t], self.actions[t], self.logprobs[t], self.values[t] = (
                obs,
                action,
                dist.log_prob(action),
                value,
            )
            # the one device-to-host copy of the step: the actions the envs need
            self.next_obs, reward, terminated, _, infos = self.env.step(action.cpu().numpy())
            for i in np.flatnonzero(terminated):
                self.finished.append((float(infos["episode_return"][i]), int(infos["episode_length"][i])))
            if self.normalizer is not None:
                reward = self.normalizer(reward, terminated)
            self.rewards[t] = torch.from_numpy(reward)
            self.terminated[t] = torch.from_numpy(terminated.astype(np.float32))
        with autocast(self.precision, self.device):
            _, next_value = model(torch.from_numpy(self.next_obs).to(self.device))
        rewards, terminated = self.rewards.to(self.device), self.terminated.to(self.device)
        advantages, returns = compute_gae(
            rewards, self.values, terminated, next_value, self.hp.gamma, self.hp.gae_lambda
        )
        return {
            "obs": self.obs.flatten(0, 1),
            "actions": self.actions.flatten(),
            "logprobs": self.logprobs.flatten(),
            "values": self.values.flatten(),
            "advantages": advantages.flatten(),
            "returns": returns.flatten(),
        }

    def pop_finished(self) -> list[tuple[float, int]]:
        finished, self.finished = self.finished, []
        return finished


# ----------------------------------------------------------------------------------------------------
# Training entry point
# ----------------------------------------------------------------------------------------------------


def hyperparameters(cfg) -> PPOHyperparameters:
    values = {k: cfg.ppo[k] for k in PPOHyperparameters.__dataclass_fields__ if k in cfg.ppo}
    unknown = set(cfg.ppo) - set(PPOHyperparameters.__dataclass_fields__)
    if unknown:
        raise ConfigError(
            f"unknown ppo settings {sorted(unknown)}; "
            f"valid: {sorted(PPOHyperparameters.__dataclass_fields__)}"
        )
    hp = PPOHyperparameters(**values)
    hp.total_env_steps = int(float(hp.total_env_steps))
    if hp.batch_size % hp.num_minibatches:
        raise ConfigError(
            f"num_envs x num_steps = {hp.batch_size} is not divisible by num_minibatches={hp.num_minibatches}"
        )
    return hp


def score_policy(model, cfg, split: procgen.LevelSplit, episodes: int, seed: int) -> float:
    """Mean return of `episodes` stochastic episodes on `split` (the official checkpoint score)."""
    policy = PPOPolicy(model, "sample", cfg.precision, seed)  # on the model's device
    result = procgen.evaluate(
        policy,
        cfg.env.game,
        split,
        episodes=episodes,
        num_envs=min(episodes, cfg.checkpoint.score_num_envs),
        seed=seed,
        distribution_mode=cfg.env.distribution_mode,
        max_episode_steps=cfg.env.max_episode_steps,
    )
    return result.mean


def resolve_device(cfg) -> hardware.AcceleratorChoice:
    """`device` (auto = a GPU where torch sees one, else the CPU), resolved once like train.py's
    `trainer.accelerator`: a job given GPUs that sees none stops here (hardware.NoGpuError)."""
    choice = hardware.resolve_accelerator(str(cfg.get("device", "auto")), setting="device")
    log.info("device %s (requested %s: %s)", choice.device, choice.requested, choice.reason)
    return choice


def train_ppo(cfg) -> dict[str, Any]:
    """Train a behaviour policy; returns the results dict also written to `<output_dir>/results.json`."""
    from omegaconf import OmegaConf
    from torch.utils.tensorboard import SummaryWriter

    config_schema.check_values(cfg)  # every value's type and range, the level splits: before any file
    hp = hyperparameters(cfg)
    out = Path(cfg.paths.output_dir)
    train_split = procgen.LevelSplit.from_config(dict(cfg.env.splits.train))
    if train_split.any_level:
        raise ConfigError("env.splits.train must be a level range, not any_level")
    if (out / "results.json").exists() and not cfg.overwrite:
        raise ConfigError(
            f"{out} already holds a finished PPO run; pass overwrite=true or another output folder"
        )
    if (out / "last.pt").exists() and not (cfg.resume or cfg.overwrite):
        raise ConfigError(
            f"{out} holds an unfinished PPO run: pass resume=true to continue or overwrite=true"
        )
    accelerator = resolve_device(cfg)  # before any env or network is built
    device = accelerator.device
    precision = resolve_precision(cfg.precision, device)
    if cfg.get("threads"):
        torch.set_num_threads(int(cfg.threads))
    seed_everything(cfg.seed)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out / "config_resolved.yaml", OmegaConf.to_yaml(cfg, resolve=True).encode())

    model = ActorCritic(
        procgen.NUM_ACTIONS, cfg.model.channels, cfg.model.hidden, cfg.model.get("residual_block", "official")
    ).to(device)
    optimizer = torch.optim.Adam(model.parameters(), lr=hp.lr, eps=hp.adam_eps)
    env = procgen.ProcgenVecEnv.from_split(
        cfg.env.game,
        train_split,
        hp.num_envs,
        distribution_mode=cfg.env.distribution_mode,
        rand_seed=cfg.seed,
        num_threads=cfg.get("env_threads"),
    )
    rollout = Rollout(env, hp, precision, device)
    rng = np.random.default_rng(cfg.seed)
    index: list[dict[str, Any]] = []
    start_update, env_steps = 0, 0
    if cfg.resume and (out / "last.pt").exists():
        state = torch.load(out / "last.pt", map_location="cpu", weights_only=False)
        trained_with = state.get("arch", {}).get("residual_block", LEGACY_RESIDUAL_BLOCK)
        if trained_with != model.arch["residual_block"]:
            raise ValueError(
                f"{out / 'last.pt'} was trained with the {trained_with} residual block, the config asks for "
                f"{model.arch['residual_block']}: resume with model.residual_block={trained_with}"
            )
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        if rollout.normalizer is not None:
            rollout.normalizer.load_state_dict(state["return_normalizer"])
        rng.bit_generator.state = state["numpy_rng"]
        torch.set_rng_state(state["torch_rng"])
        if device.type == "cuda" and state.get("cuda_rng") is not None:  # the rollout samples on the GPU
            torch.cuda.set_rng_state(state["cuda_rng"], device)
        start_update, env_steps = state["update"], state["env_steps"]
        index = [
            e for e in json.loads((out / "checkpoints" / "index.json").read_text()) if not e.get("final")
        ]
        log.info("resumed from %s at update %d (%d env steps)", out / "last.pt", start_update, env_steps)
    writer = SummaryWriter(str(out / "tensorboard"))
    meta = {"train_levels": train_split.to_config(), "seed": cfg.seed, "hyperparameters": vars(hp)}

    def save_scored(update: int, final: bool = False) -> dict[str, Any]:
        score = score_policy(model, cfg, train_split, cfg.checkpoint.score_episodes, cfg.seed * 1000 + update)
        name = "final.pt" if final else f"checkpoints/update_{update:05d}.pt"
        payload = checkpoint_payload(
            model,
            cfg.env.game,
            cfg.env.distribution_mode,
            update=update,
            env_steps=env_steps,
            score=score,
            **meta,
        )
        save_checkpoint(out / name, payload)
        entry = {"file": name, "update": update, "env_steps": env_steps, "score": score, "final": final}
        index.append(entry)
        atomic_write_json(out / "checkpoints" / "index.json", index)
        writer.add_scalar("checkpoint/train_score", score, env_steps)
        log.info("checkpoint %s: train-level score %.2f", name, score)
        return entry

    episode_returns: list[float] = []
    started = time.time()
    for update in range(start_update + 1, hp.num_updates + 1):
        t0 = time.time()
        batch = rollout.collect(model)
        t_rollout = time.time() - t0
        env_steps += hp.batch_size
        stats = ppo_update(model, optimizer, batch, hp, precision, rng)
        finished = rollout.pop_finished()
        episode_returns = ([r for r, _ in finished] + episode_returns)[:100]
        sps = hp.batch_size / (time.time() - t0)
        for k, v in stats.items():
            writer.add_scalar(f"losses/{k}", v, env_steps)
        writer.add_scalar("charts/sps", sps, env_steps)
        if finished:
            writer.add_scalar("charts/episode_return", np.mean([r for r, _ in finished]), env_steps)
            writer.add_scalar("charts/episode_length", np.mean([n for _, n in finished]), env_steps)
        if update % cfg.log_every_updates == 0:
            recent = f"{np.mean(episode_returns):.2f}" if episode_returns else "n/a"
            log.info(
                "update %d/%d  steps %d  return(last 100) %s  entropy %.3f  kl %.4f  sps %.0f "
                "(rollout %.0f%%)",
                update,
                hp.num_updates,
                env_steps,
                recent,
                stats["entropy"],
                stats["approx_kl"],
                sps,
                100 * t_rollout / (time.time() - t0),
            )
        if update % cfg.checkpoint.every_updates == 0 and update != hp.num_updates:
            save_scored(update)
            resume_state = {
                "arch": dict(model.arch),
                "model": model.state_dict(),
                "optimizer": optimizer.state_dict(),
                "return_normalizer": rollout.normalizer.state_dict() if rollout.normalizer else None,
                "numpy_rng": rng.bit_generator.state,
                "torch_rng": torch.get_rng_state(),
                "cuda_rng": torch.cuda.get_rng_state(device) if device.type == "cuda" else None,
                "update": update,
                "env_steps": env_steps,
            }
            save_checkpoint(out / "last.pt", resume_state)
    env.close()
    final = save_scored(hp.num_updates, final=True)
    log.info("trained %d env steps in %.0f s", env_steps, time.time() - started)

    policy = PPOPolicy(model, cfg.final_eval.action_selection, precision, cfg.seed)  # on the device
    splits = evaluate_splits(policy, cfg, list(cfg.final_eval.splits), cfg.final_eval.episodes)
    results = {
        "schema_version": 1,
        "package_version": gendgrl.__version__,
        "algo": "ppo",
        "env": {"name": cfg.env.name, "game": cfg.env.game, "distribution_mode": cfg.env.distribution_mode},
        "dataset": None,  # online: trained on environment interaction, not a dataset
        "seed": cfg.seed,
        "normalization": cfg.env.normalization,
        "accelerator": accelerator.to_dict(),
        "precision": {"requested": cfg.precision, "resolved": precision},
        "checkpoint": {
            "path": final["file"],
            "selected_by": "last",
            "env_steps": env_steps,
            "train_score": final["score"],
        },
        "online": {
            "env_steps": env_steps,
            "updates": hp.num_updates,
            "train_levels": train_split.to_config(),
            "hyperparameters": vars(hp),
            "action_selection": cfg.final_eval.action_selection,
        },
        "splits": splits,
        "generalization_gap": generalization_gap(splits),
    }
    atomic_write_json(out / "results.json", results)
    for name, s in splits.items():
        writer.add_scalar(f"final/{name}/return", s["mean"], env_steps)
    writer.close()
    (out / "last.pt").unlink(missing_ok=True)
    print_summary({**results, "dataset": {"name": "online"}})
    return results


def main() -> None:
    import hydra

    @hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="ppo")
    def _main(cfg) -> float:
        try:
            results = train_ppo(cfg)
        except (hardware.NoGpuError, ConfigError, CheckpointError) as exc:  # one line, no traceback
            log.error("%s: %s", type(exc).__name__, exc)
            remove_unstarted_run_folder(cfg)  # a refused command leaves no run folder behind
            raise SystemExit(2) from None
        return results["splits"]["test"]["normalized_mean"] if "test" in results["splits"] else 0.0

    _main()


if __name__ == "__main__":
    main()
