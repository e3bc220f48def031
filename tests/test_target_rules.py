"""Every target-network setting the project ships keeps a target network: the official rule, or an
alternative documented in its config file and listed here with the reason. A critic whose target is the
online network one update behind diverged in the first mini-study (IQL, conf/algo_dataset/)."""

from __future__ import annotations

import pytest
from hydra import compose, initialize_config_dir
from tiny_runs import CONF_DIR

PROCGEN_DATASETS = [
    "procgen_expert_1m",
    "procgen_expert_10m",
    "procgen_mixed_1m",
    "procgen_suboptimal_25m",
    "procgen_level1_expert",
    "procgen_level1_mixed",
    "procgen_level40_expert",
    "procgen_level40_mixed",
    "procgen_mini_levels200",
    "procgen_mini_levels10",
    "procgen_mini_level40_mixed",
]
# The first mini-study's IQL, kept as it ran (its config says it diverged): the only shipped setting without
# a target network.
NO_TARGET_AS_RAN = {("iql", "procgen_mini_levels200"), ("iql", "procgen_mini_levels10")}
# Documented alternatives to the official hard copy (each config file says why).
ALTERNATIVES = {
    # the paper's hyperparameter table for mixed data: Polyak averaging
    ("bcq", "procgen_mixed_1m"): ("polyak", 0.5),
    ("cql", "procgen_mixed_1m"): ("polyak", 0.99),
    ("iql", "procgen_mixed_1m"): ("polyak", 0.005),
    # the paper: single-level runs "except for IQL, which uses Polyak averaging" (no tau given: 0.005)
    ("iql", "procgen_level1_expert"): ("polyak", 0.005),
    ("iql", "procgen_level1_mixed"): ("polyak", 0.005),
    ("iql", "procgen_level40_expert"): ("polyak", 0.005),
    ("iql", "procgen_level40_mixed"): ("polyak", 0.005),
    ("iql", "procgen_mini_level40_mixed"): ("polyak", 0.0489),  # as far per epoch as 0.005 at 10x the updates
    # the first mini-study: copied as often per epoch as in the paper's 1M runs
    ("bcq", "procgen_mini_levels200"): ("hard", 10),
    ("bcq", "procgen_mini_levels10"): ("hard", 10),
    ("cql", "procgen_mini_levels200"): ("hard", 10),
    ("cql", "procgen_mini_levels10"): ("hard", 10),
    ("bcq", "procgen_mini_level40_mixed"): ("hard", 100),
    ("cql", "procgen_mini_level40_mixed"): ("hard", 100),
    # the paper's table for 25M suboptimal data
    ("iql", "procgen_suboptimal_25m"): ("hard", 1000),
}
OFFICIAL = {"bcq": ("hard", 1000), "cql": ("hard", 1000), "iql": ("hard", 100)}


def _rule(algo: str, dataset: str, protocol: str) -> tuple[str, float]:
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose("train", [f"algo={algo}", f"dataset={dataset}", f"protocol={protocol}"])
    module = cfg.algo.module
    if module.target_update == "polyak":
        return "polyak", float(module.tau)
    return "hard", int(module.target_update_freq)


@pytest.mark.parametrize("protocol", ["default", "paper"])
@pytest.mark.parametrize("algo", ["bcq", "cql", "iql"])
def test_every_shipped_target_rule_is_the_official_one_or_a_documented_alternative(algo, protocol):
    for dataset in PROCGEN_DATASETS:
        rule = _rule(algo, dataset, protocol)
        if (algo, dataset) in NO_TARGET_AS_RAN:
            assert rule == ("hard", 1), (algo, dataset, rule)
            continue
        expected = ALTERNATIVES.get((algo, dataset), OFFICIAL[algo])
        assert rule == expected, f"{algo} on {dataset} ({protocol}): {rule}, expected {expected}"
        kind, value = rule
        assert (kind == "hard" and value >= 10) or (kind == "polyak" and value < 1), (algo, dataset, rule)


def test_iql_keeps_a_target_network_on_every_dataset_but_the_first_mini_studys():
    for dataset in PROCGEN_DATASETS:
        if ("iql", dataset) in NO_TARGET_AS_RAN:
            continue
        kind, value = _rule("iql", dataset, "default")
        assert (kind == "hard" and value >= 100) or (kind == "polyak" and value <= 0.05), (
            dataset,
            kind,
            value,
        )
