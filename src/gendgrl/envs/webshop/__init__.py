"""WebShop (Yao et al., 2022) re-implemented: catalogue, goals, search, pages, reward, text environment.

    from gendgrl.envs.webshop import Shop, WebShopEnv
    shop = Shop.default()                       # generated 5,000-product catalogue, cached on first use
    env = WebShopEnv(shop, split=shop.goals.splits()["test"])
    obs, info = env.reset(0)
    obs, reward, terminated, truncated, info = env.step("search[long lasting lipstick]")

Real WebShop files load with `Shop.from_dir(path)`: items_shuffle.json, items_ins_v2.json and
items_human_ins.json.
"""

from gendgrl.envs.webshop.catalogue import Catalogue, CatalogueError, load_catalogue
from gendgrl.envs.webshop.env import Shop, WebShopEnv, parse_action
from gendgrl.envs.webshop.generator import default_catalogue_dir, write_catalogue
from gendgrl.envs.webshop.goals import GoalSet, GoalSplit, build_goals, default_splits
from gendgrl.envs.webshop.reward import get_reward
from gendgrl.envs.webshop.search import BM25Search, SearchEngine
from gendgrl.envs.webshop.tagger import Tagger, get_tagger

__all__ = [
    "BM25Search", "Catalogue", "CatalogueError", "GoalSet", "GoalSplit", "SearchEngine", "Shop", "Tagger",
    "WebShopEnv", "build_goals", "default_catalogue_dir", "default_splits", "get_reward", "get_tagger",
    "load_catalogue", "parse_action", "write_catalogue",
]  # fmt: skip
