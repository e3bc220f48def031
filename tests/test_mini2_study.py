"""The second mini-study (conf/experiment/mini2_*.yaml, docs/results/mini2/README.md): its parts train exactly
the cells its findings tool decides on, with the budgets and target-network rules the page fixes."""

from __future__ import annotations

import pytest
from test_mini_study import _compose, _jobs

from gendgrl.report.mini2 import PLANNED

PARTS = ("mini2_expert", "mini2_levels", "mini2_single_level")
UPDATES = {"bc": 2000, "bct": 500, "dt": 500, "bcq": 1500, "cql": 1500, "iql": 1000}


def _cells() -> list[tuple[str, str, int]]:
    cells = []
    for part in PARTS:
        for job in _jobs(part):
            cfg = _compose(f"experiment={part}", *job)
            cells.append((cfg.dataset.name, cfg.algo.name, cfg.seed))
    return cells


def test_the_parts_train_every_planned_cell_once_with_three_seeds():
    cells = _cells()
    assert len(cells) == len(set(cells)) == 39
    planned = {(d, a, s) for d, algos in PLANNED.items() for a in algos for s in (0, 1, 2)}
    assert set(cells) == planned


@pytest.mark.parametrize("algo", sorted(UPDATES))
def test_each_algorithm_gets_the_budget_studys_updates_and_the_official_target_rule(algo):
    cfg = _compose("experiment=mini2_expert", f"algo={algo}")
    assert cfg.algo.epochs * cfg.dataset.steps_per_epoch == UPDATES[algo]
    paper = _compose(f"algo={algo}").algo.module
    assert cfg.algo.module.get("target_update_freq") == paper.get("target_update_freq")
    assert cfg.final_eval.also_action_selection == "sample" and cfg.final_eval.train_levels == "data"


def test_single_level_iql_keeps_a_target_network_and_the_40k_condition_is_4x_on_the_same_levels():
    iql = _compose("experiment=mini2_single_level", "algo=iql").algo.module
    assert iql.target_update == "polyak" and 0 < iql.tau < 1
    few = _compose("experiment=mini2_levels")
    more = _compose("experiment=mini2_levels", "mini_condition=mini2_levels10_40k")
    assert more.dataset.selection.num_transitions == 4 * few.dataset.selection.num_transitions
    assert more.env.splits == few.env.splits and more.dataset.category != few.dataset.category
