"""Shared fixtures: one generated 200-product catalogue and its shop, built once per test session."""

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
