"""A policy that never buys is said to in results.json (per split) and in the WebShop report's table."""

import json

from test_report_webshop import write_webshop_run

from gendgrl.envs.webshop.factory import evaluate_splits
from gendgrl.report import build_report


class NeverBuys:
    """Pages on forever: `next >` on results pages, `< prev` elsewhere, never 'buy now'."""

    def choose(self, state, actions):
        for wanted in ("click[next >]", "click[< prev]", "click[back to search]"):
            if wanted in actions:
                return actions.index(wanted)
        return 0


def test_results_say_per_split_that_a_policy_never_buys(catalogue_dir, tmp_path):
    env = {"catalogue": str(catalogue_dir), "cache_dir": str(tmp_path / "search"), "tagger": "heuristic",
           "splits": {"test": {"name": "test"}}, "eval_goals": 2, "step_limit": 6}  # fmt: skip
    split = evaluate_splits(NeverBuys(), env, ["test"])["test"]
    assert split["purchase_rate"] == 0.0 and split["never_buys"] is True
    assert split["score"] == 0.0 and len(split["returns"]) == 2


def test_the_report_flags_a_policy_that_never_buys(tmp_path):
    for algo, bought in (("bc", 100.0), ("cql", 0.0)):
        for seed in (0, 1):
            folder = write_webshop_run(
                tmp_path / "runs", algo, seed, {"train": [0.5, 0.0], "test": [0.0, 0.0]}
            )
            results = json.loads((folder / "results.json").read_text())
            for split in results["splits"].values():
                split["purchase_rate"] = bought
            (folder / "results.json").write_text(json.dumps(results))
    report = build_report([tmp_path / "runs"], tmp_path / "out", reps=20, figures=False)
    flags = {(r["algo"], r["split"]): r["never_buys"] for r in report["webshop"]}
    assert flags == {
        ("bc", "train"): False,
        ("bc", "test"): False,
        ("cql", "train"): True,
        ("cql", "test"): True,
    }
    table = next((tmp_path / "out" / "tables").glob("*webshop*.md")).read_text()
    cql = next(line for line in table.splitlines() if line.startswith("| cql") or line.startswith("| CQL"))
    bc = next(line for line in table.splitlines() if line.lower().startswith("| bc "))
    assert "(never buys)" in cql and "(never buys)" not in bc
    assert "no episode of any seed ended in a purchase" in table
