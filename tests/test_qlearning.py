"""BCQ, CQL and IQL on a problem with a known answer; the target-network rules, checked exactly.

The chain: states 0..4 drawn as 64x64x3 images (one bright band per state), start at 0, goal 4 (terminal).
Actions: 0 = left, 1 = right, 2 = stay (never in the data). Reward -1 per step, so the optimal policy walks
right and scores -4. The behaviour policy goes left 60% of the time, so BC's greedy policy (always left)
never reaches the goal; offline RL must recover "right" from the same data.
"""

from __future__ import annotations

import lightning as L
import numpy as np
import pytest
import torch

from gendgrl.algos.bc import BC
from gendgrl.algos.bcq import BCQ
from gendgrl.algos.cql import CQL
from gendgrl.algos.iql import IQL
from gendgrl.algos.qlearning import DoubleDQN, SmallEncoder

NUM_STATES, GOAL, LEFT, RIGHT, STAY = 5, 4, 0, 1, 2
NUM_ACTIONS, HORIZON, P_LEFT = 3, 10, 0.6
OPTIMAL_RETURN = -float(GOAL)
STEPS, BATCH = 200, 32  # converges by ~120 steps for seeds 0-2; 200 leaves a margin
SMALL = {"num_actions": NUM_ACTIONS, "encoder": "small", "hidden": 64, "lr": 3e-3}
HARD = {"target_update": "hard", "target_update_freq": 10}


# ----- the chain -------------------------------------------------------------------------------------
def render(states: np.ndarray) -> np.ndarray:
    frames = np.zeros((len(states), 64, 64, 3), np.uint8)
    width = 64 // NUM_STATES
    for i, s in enumerate(states):
        frames[i, :, s * width : (s + 1) * width, :] = 255
    return frames


def step(state: int, action: int) -> int:
    return {LEFT: max(state - 1, 0), RIGHT: state + 1, STAY: state}[action]


def chain_dataset(n: int = 4000, seed: int = 0) -> dict[str, np.ndarray]:
    """Transitions from every non-goal state under the noisy behaviour policy."""
    rng = np.random.default_rng(seed)
    states = rng.integers(0, GOAL, n)
    actions = np.where(rng.random(n) < P_LEFT, LEFT, RIGHT)
    next_states = np.array([step(s, a) for s, a in zip(states, actions)])
    return {"states": states, "actions": actions, "next_states": next_states, "dones": next_states == GOAL}


class Batches:
    """`steps` random minibatches in the TransitionSampler's format (the next frame is zero at done)."""

    def __init__(self, data: dict[str, np.ndarray], steps: int, seed: int = 0):
        self.data, self.steps, self.seed = data, steps, seed
        self.frames = torch.as_tensor(render(np.arange(NUM_STATES)))
        self.frames[GOAL] = 0

    def __len__(self) -> int:
        return self.steps

    def __iter__(self):
        rng = np.random.default_rng(self.seed)
        for _ in range(self.steps):
            i = rng.integers(0, len(self.data["states"]), BATCH)
            yield {
                "observations": self.frames[self.data["states"][i]],
                "next_observations": self.frames[self.data["next_states"][i]],
                "actions": torch.as_tensor(self.data["actions"][i]),
                "rewards": torch.full((BATCH,), -1.0),
                "dones": torch.as_tensor(self.data["dones"][i], dtype=torch.float32),
            }


def fit(module: L.LightningModule, steps: int = STEPS, callbacks=()) -> L.LightningModule:
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # tiny networks: a second thread only adds contention on a shared machine
    try:
        trainer = L.Trainer(
            max_epochs=1,
            accelerator="cpu",
            logger=False,
            enable_checkpointing=False,
            enable_progress_bar=False,
            enable_model_summary=False,
            callbacks=list(callbacks),
        )
        trainer.fit(module, train_dataloaders=Batches(chain_dataset(), steps))
    finally:
        torch.set_num_threads(threads)
    return module


@torch.no_grad()
def scores(module) -> torch.Tensor:
    """action_scores on every non-goal state: (GOAL, NUM_ACTIONS)."""
    module.eval()
    return module.action_scores(module.preprocess(torch.as_tensor(render(np.arange(GOAL)))))


def greedy_return(module) -> float:
    """Exact return of the greedy policy from state 0 (deterministic chain, HORIZON steps)."""
    policy = scores(module).argmax(dim=1).tolist()
    state, ret = 0, 0.0
    for _ in range(HORIZON):
        state, ret = step(state, policy[state]), ret - 1.0
        if state == GOAL:
            break
    return ret


class SmallBC(BC):
    """BC with the same small encoder as the Q-learning agents here."""

    def __init__(self):
        super().__init__(num_actions=NUM_ACTIONS, lr=SMALL["lr"], hidden=64)
        self.encoder = SmallEncoder(hidden=64)


ALGOS = {
    "bcq": (BCQ, {"threshold": 0.3}),
    "cql": (CQL, {"alpha": 0.5}),
    "dqn": (DoubleDQN, {}),
    "iql": (IQL, {"beta": 3.0, "expectile": 0.8}),
}


def make(name: str, **overrides):
    torch.manual_seed(0)
    if name == "bc":
        return SmallBC()
    cls, own = ALGOS[name]
    return cls(**{**SMALL, **HARD, **own, **overrides})


@pytest.fixture(scope="module")
def trained():
    return {name: fit(make(name)) for name in ("bc", "bcq", "cql", "iql", "dqn")}


# ----- what the algorithms learn ---------------------------------------------------------------------
def test_bc_copies_the_behaviour_policy_and_never_reaches_the_goal(trained):
    assert (scores(trained["bc"]).argmax(dim=1) == LEFT).all()
    assert greedy_return(trained["bc"]) == -HORIZON


@pytest.mark.parametrize("algo", ["bcq", "cql", "iql"])
def test_offline_rl_recovers_the_optimal_policy_from_suboptimal_data(trained, algo):
    ret = greedy_return(trained[algo])
    assert ret > greedy_return(trained["bc"])
    assert ret == OPTIMAL_RETURN, scores(trained[algo])


def optimal_q(gamma: float = 0.99) -> torch.Tensor:
    """Q*(s, left), Q*(s, right) for the non-goal states: V*(s) = -(1 - γ^(GOAL - s)) / (1 - γ)."""
    v = [-(1 - gamma ** (GOAL - s)) / (1 - gamma) for s in range(NUM_STATES)]
    return torch.tensor([[-1 + gamma * v[max(s - 1, 0)], -1 + gamma * v[s + 1]] for s in range(GOAL)])


@torch.no_grad()
def test_bcq_learns_the_optimal_q_values_of_the_supported_actions(trained):
    bcq = trained["bcq"]
    q, _ = bcq.network(bcq.preprocess(torch.as_tensor(render(np.arange(GOAL)))))
    torch.testing.assert_close(q[:, [LEFT, RIGHT]], optimal_q(), rtol=0, atol=0.5)


@torch.no_grad()
def test_iql_critics_agree_and_rank_right_above_left(trained):
    iql = trained["iql"]
    obs = iql.preprocess(torch.as_tensor(render(np.arange(GOAL))))
    q1, q2 = iql.q1(obs)[:, [LEFT, RIGHT]], iql.q2(obs)[:, [LEFT, RIGHT]]
    assert (q1[:, 1] > q1[:, 0]).all() and (q2[:, 1] > q2[:, 0]).all(), (q1, q2)
    torch.testing.assert_close(q1, q2, rtol=0, atol=1.0)


def test_cql_pushes_unseen_actions_below_the_data_actions(trained):
    q = scores(trained["cql"])
    assert (q[:, STAY] < q[:, [LEFT, RIGHT]].min(dim=1).values).all(), q


def test_double_dqn_without_the_conservative_term_prefers_the_unseen_action(trained):
    # the failure CQL fixes: nothing pulls Q(s, stay) down, and the TD target bootstraps from it
    q = scores(trained["dqn"])
    assert (q.argmax(dim=1) == STAY).any(), q
    assert greedy_return(trained["dqn"]) < OPTIMAL_RETURN


def test_bcq_acts_only_with_actions_the_data_supports(trained):
    bcq = trained["bcq"]
    bcq.action_selection = "sample"
    try:
        actions, _ = bcq.act(render(np.repeat(np.arange(GOAL), 50)))
    finally:
        bcq.action_selection = "greedy"
    assert set(actions.tolist()) <= {LEFT, RIGHT}


# ----- target networks -------------------------------------------------------------------------------
def _perturb(module: torch.nn.Module, amount: float) -> None:
    with torch.no_grad():
        for p in module.parameters():
            p.add_(amount)


def _same(a: torch.nn.Module, b: torch.nn.Module) -> bool:
    return all(torch.equal(x, y) for x, y in zip(a.parameters(), b.parameters(), strict=True))


def test_hard_copy_happens_at_update_zero_and_every_n_updates():
    dqn = make("dqn", target_update="hard", target_update_freq=3)
    copied = []
    for _ in range(7):
        _perturb(dqn.q, 1.0)  # a stand-in for one update's gradient step
        before = [p.clone() for p in dqn.target_q.parameters()]
        dqn.update_targets()
        copied.append(_same(dqn.q, dqn.target_q))
        if not copied[-1]:
            assert all(torch.equal(b, p) for b, p in zip(before, dqn.target_q.parameters()))
    assert copied == [True, False, False, True, False, False, True]
    assert int(dqn.num_updates) == 7


def test_polyak_moves_the_target_by_tau_after_every_update():
    tau = 0.25
    dqn = make("dqn", target_update="polyak", tau=tau)
    for amount in (1.0, -3.0):
        _perturb(dqn.q, amount)
        expected = [tau * p + (1 - tau) * t for p, t in zip(dqn.q.parameters(), dqn.target_q.parameters())]
        dqn.update_targets()
        for e, t in zip(expected, dqn.target_q.parameters(), strict=True):
            torch.testing.assert_close(t, e, rtol=0, atol=1e-6)
        assert not _same(dqn.q, dqn.target_q)


class RecordFirstUpdate(L.Callback):
    """Online weights after the first gradient step (callbacks run before the module's own batch-end hook)."""

    def on_train_batch_end(self, trainer, module, outputs, batch, batch_idx):
        if batch_idx == 0:
            self.first = {k: v.clone() for k, v in module.state_dict().items() if not k.startswith("target_")}


@pytest.mark.parametrize("algo", ["bcq", "cql", "iql"])
def test_training_applies_the_target_rule_once_per_batch(algo):
    record = RecordFirstUpdate()
    module = fit(make(algo, target_update_freq=1000), steps=3, callbacks=[record])
    assert int(module.num_updates) == 3  # also for IQL, whose four optimizers step per batch
    state = module.state_dict()
    for name in module._target_of:  # copied after update 0 only: the online weights of that moment
        for key in getattr(module, name).state_dict():
            assert torch.equal(state[f"target_{name}.{key}"], record.first[f"{name}.{key}"])
            assert not torch.equal(state[f"target_{name}.{key}"], state[f"{name}.{key}"])


@pytest.mark.parametrize("algo", ["bcq", "cql", "iql"])
def test_targets_are_left_out_of_the_optimizers_and_saved_in_checkpoints(algo):
    module = make(algo)
    optimizers = module.configure_optimizers()
    optimizers = optimizers if isinstance(optimizers, list) else [optimizers]
    optimized = {id(p) for opt in optimizers for group in opt.param_groups for p in group["params"]}
    targets = {id(p) for name in module._target_of.values() for p in getattr(module, name).parameters()}
    assert targets and not optimized & targets
    assert optimized == {id(p) for p in module.online_parameters()}
    _perturb(getattr(module, next(iter(module._target_of.values()))), 0.5)
    restored = make(algo)
    restored.load_state_dict(module.state_dict())
    saved, loaded = module.state_dict(), restored.state_dict()
    assert saved.keys() == loaded.keys() and all(torch.equal(saved[k], loaded[k]) for k in saved)


# ----- pieces of the updates, exactly ----------------------------------------------------------------
def test_double_dqn_target_uses_the_online_argmax_scored_by_the_target_and_stops_at_done():
    dqn = make("dqn")
    _perturb(dqn.target_q, 0.3)
    batch = next(iter(Batches(chain_dataset(), 1)))
    with torch.no_grad():
        next_obs = dqn.preprocess(batch["next_observations"])
        a_star = dqn.q(next_obs).argmax(dim=1)
        bootstrap = dqn.target_q(next_obs)[torch.arange(BATCH), a_star]
    expected = batch["rewards"] + 0.99 * (1 - batch["dones"]) * bootstrap
    torch.testing.assert_close(dqn.double_dqn_target(batch), expected)
    done = batch["dones"].bool()
    assert done.any() and torch.equal(dqn.double_dqn_target(batch)[done], batch["rewards"][done])


def test_bcq_restricts_to_actions_above_the_relative_probability_threshold():
    bcq = make("bcq", threshold=0.3)
    q = torch.tensor([[5.0, 1.0, 9.0], [0.0, 2.0, 1.0]])
    probs = torch.tensor([[0.6, 0.3, 0.1], [0.2, 0.2, 0.6]])  # ratios to the max: [1, .5, .17], [.33, .33, 1]
    masked = bcq.restrict(q, probs.log())
    assert masked.argmax(dim=1).tolist() == [0, 1]
    assert (masked[0, 2] < -1e7) and torch.equal(masked[1], q[1])


def test_default_networks_are_the_papers():
    # parameter counts of the official pporesnetbase (+15-way head) and bcqresnetbase at hidden 256
    with torch.device("meta"):  # shapes only: no memory, no initialization cost
        cql, bcq, iql = CQL(), BCQ(), IQL()
    assert sum(p.numel() for p in cql.q.parameters()) == 625_999
    assert sum(p.numel() for p in bcq.network.parameters()) == 1_154_398
    assert [sum(p.numel() for p in m.parameters()) for m in (iql.actor, iql.value, iql.q1)] == [
        625_999,
        622_401,
        625_999,
    ]


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"target_update": "soft"}, "hard"),
        ({"target_update_freq": 0}, "target_update_freq"),
        ({"target_update": "polyak", "tau": 0.0}, "tau"),
        ({"encoder": "resnet"}, "impala"),
        ({"action_selection": "argmax"}, "greedy"),
    ],
)
def test_bad_settings_fail_early_and_name_the_choices(kwargs, message):
    with pytest.raises(ValueError, match=message):
        DoubleDQN(**{**SMALL, **kwargs})
