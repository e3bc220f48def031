"""Shared fixtures, built once per test session: one generated 200-product catalogue, its shop, and
scripted-expert episodes on it."""

import pytest

from gendgrl.envs.webshop import Shop, load_catalogue, write_catalogue


@pytest.fixture(scope="session")
def catalogue_dir(tmp_path_factory):
    return write_catalogue(tmp_path_factory.mktemp("webshop") / "catalogue", num_products=200, seed=0)


@pytest.fixture(scope="session")
def shop(catalogue_dir, tmp_path_factory):
    # The heuristic tagger is always available, so rewards do not depend on what else is installed.
    return Shop(
        load_catalogue(catalogue_dir), cache_dir=tmp_path_factory.mktemp("search"), tagger="heuristic"
    )


@pytest.fixture(scope="session")
def expert_episodes(shop):
    """30 episodes of the scripted expert with human-like noise on the first training goals (seed 0)."""
    from gendgrl.envs.webshop.expert import ExpertNoise, ScriptedExpert, recording_env

    env = recording_env(shop)
    expert = ScriptedExpert(ExpertNoise.human(), seed=0)
    goals = list(shop.goals.splits()["train"].indices())[:30]
    return [expert.run(env, g).episode for g in goals]
