"""Catalogue files: the generator writes WebShop's formats deterministically; the streaming loader reads them
with the original's cleaning rules and says clearly what is wrong with a bad file."""

import json
import tracemalloc
from collections import Counter
from pathlib import Path

import pytest

from gendgrl.envs.webshop import CatalogueError, load_catalogue, write_catalogue
from gendgrl.envs.webshop.catalogue import (
    ATTRIBUTES_FILE,
    HUMAN_INSTRUCTIONS_FILE,
    MINIMAL_KEYS,
    PRODUCTS_FILE,
    clean_product,
    iter_json_array,
    iter_json_object,
    parse_pricing,
)
from gendgrl.envs.webshop.generator import CATEGORIES, default_catalogue_dir


def test_generator_is_deterministic(tmp_path, catalogue_dir):
    again = write_catalogue(tmp_path / "again", num_products=200, seed=0)
    other = write_catalogue(tmp_path / "other", num_products=200, seed=1)
    for name in (PRODUCTS_FILE, ATTRIBUTES_FILE, HUMAN_INSTRUCTIONS_FILE):
        assert (again / name).read_bytes() == (catalogue_dir / name).read_bytes()
        assert (other / name).read_bytes() != (catalogue_dir / name).read_bytes()


def test_generated_files_are_in_webshops_raw_formats(catalogue_dir):
    products = json.loads((catalogue_dir / PRODUCTS_FILE).read_text())
    attributes = json.loads((catalogue_dir / ATTRIBUTES_FILE).read_text())
    human = json.loads((catalogue_dir / HUMAN_INSTRUCTIONS_FILE).read_text())
    assert isinstance(products, list) and isinstance(attributes, dict) and isinstance(human, dict)
    raw = products[0]
    for key in (
        "asin",
        "name",
        "full_description",
        "small_description",
        "pricing",
        "images",
        "product_category",
        "category",
        "query",
        "customization_options",
        "brand",
        "product_information",
    ):
        assert key in raw
    assert (
        {p["category"] for p in products}
        == set(CATEGORIES)
        == {"beauty", "electronics", "fashion", "food", "furniture"}
    )
    assert any(" - $" in p["pricing"] for p in products) and any(p["pricing"] == "" for p in products)
    assert any(
        "/" in o["value"] for p in products for os in (p["customization_options"] or {}).values() for o in os
    )
    entry = next(iter(human.values()))[0]
    assert {"instruction", "instruction_attributes", "instruction_options"} <= set(entry)
    assert set(attributes[raw["asin"]]) == {"attributes", "instruction", "instruction_attributes"}
    # Distractors: many products share a product type (query) and attributes.
    queries = Counter(p["query"].strip().lower() for p in products)
    assert max(queries.values()) >= 3


def test_loader_applies_the_original_cleaning_rules(catalogue_dir):
    catalogue = load_catalogue(catalogue_dir)
    stats = catalogue.stats
    assert stats["records"] == 203 and stats["products"] == 200 == len(catalogue)
    assert stats["skipped_duplicate_asin"] == 1 and stats["skipped_bad_asin"] == 2  # 'nan' and a long asin
    raw = {p["asin"]: p for p in json.loads((catalogue_dir / PRODUCTS_FILE).read_text())}
    for p in catalogue.products:
        r = raw[p["asin"]]
        assert p["Title"] == r["name"] and p["Description"] == r["full_description"]
        assert isinstance(p["BulletPoints"], list) and p["query"] == r["query"].lower().strip()
        assert p["Rating"] == "N.A." and p["Reviews"] == [] and p["MainImage"] == r["images"][0]
        for name, contents in (r["customization_options"] or {}).items():
            assert p["options"][name.lower()] == [
                c["value"].strip().replace("/", " | ").lower() for c in contents
            ]
        assert "brand" not in p and "product_information" not in p
    assert any(" | " in v for p in catalogue.products for vs in p["options"].values() for v in vs)


def test_pricing_strings():
    assert parse_pricing("$24.99 - $39.99") == ([24.99, 39.99], "$24.99 to $39.99")
    assert parse_pricing("$59.00") == ([59.0], "$59.0")
    assert parse_pricing("$1,299.00") == ([1299.0], "$1299.0")
    assert parse_pricing("") == ([100.0], "$100.0") == parse_pricing(None)
    assert parse_pricing("$1 - $2 - $3") == ([1.0, 2.0], "$1.0 to $2.0")


def test_streaming_reader_matches_json_load_with_tiny_chunks(catalogue_dir):
    products = json.loads((catalogue_dir / PRODUCTS_FILE).read_text())
    assert list(iter_json_array(catalogue_dir / PRODUCTS_FILE, chunk_chars=7)) == products
    attributes = json.loads((catalogue_dir / ATTRIBUTES_FILE).read_text())
    assert dict(iter_json_object(catalogue_dir / ATTRIBUTES_FILE, chunk_chars=5)) == attributes


def _write_catalogue_files(directory, products, attributes=None, human=None):
    directory.mkdir(exist_ok=True)
    (directory / PRODUCTS_FILE).write_text(json.dumps(products))
    (directory / ATTRIBUTES_FILE).write_text(json.dumps(attributes or {}))
    (directory / HUMAN_INSTRUCTIONS_FILE).write_text(json.dumps(human or {}))
    return directory


def test_missing_fields_raise_clearly_or_are_skipped(tmp_path):
    good = {
        "asin": "B0GOOD0001",
        "name": "Good Mug",
        "category": "furniture",
        "query": "mug",
        "product_category": "Home › Mugs",
        "customization_options": None,
        "pricing": "$5.00",
    }
    bad = {"asin": "B0BAD00001", "category": "furniture", "query": "mug", "product_category": "Home › Mugs"}
    directory = _write_catalogue_files(tmp_path / "c", [good, bad])
    with pytest.raises(CatalogueError, match=r"B0BAD00001.*'name'.*strict=False"):
        load_catalogue(directory)
    catalogue = load_catalogue(directory, strict=False)
    assert [p["asin"] for p in catalogue.products] == ["B0GOOD0001"]
    assert catalogue.stats["skipped_missing_fields"] == 1
    # Optional fields get the original's defaults.
    p = catalogue.products[0]
    assert p["Attributes"] == ["DUMMY_ATTR"] and p["BulletPoints"] == [] and p["Description"] == ""


def test_malformed_and_missing_files(tmp_path):
    directory = _write_catalogue_files(tmp_path / "c", [])
    (directory / PRODUCTS_FILE).write_text('[{"asin": "B0X", "name": ')
    with pytest.raises(CatalogueError, match=r"items_shuffle\.json: invalid JSON"):
        load_catalogue(directory)
    (directory / PRODUCTS_FILE).write_text('{"asin": "B0X"}')
    with pytest.raises(CatalogueError, match=r"expected one of \['\['\]"):
        load_catalogue(directory)
    with pytest.raises(FileNotFoundError, match="gendgrl.envs.webshop.generator"):
        load_catalogue(tmp_path / "empty")


def test_num_products_takes_the_first_records(catalogue_dir):
    catalogue = load_catalogue(catalogue_dir, num_products=20)
    first = [p["asin"] for p in json.loads((catalogue_dir / PRODUCTS_FILE).read_text())[:20]]
    assert [p["asin"] for p in catalogue.products] == first


def test_default_catalogue_is_generated_once_into_the_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("GENDGRL_CACHE", str(tmp_path))
    path = default_catalogue_dir(num_products=60)
    assert path.is_relative_to(tmp_path / "webshop") and (path / PRODUCTS_FILE).is_file()
    mtime = (path / PRODUCTS_FILE).stat().st_mtime_ns
    assert default_catalogue_dir(num_products=60) == path
    assert (path / PRODUCTS_FILE).stat().st_mtime_ns == mtime


def test_streamed_products_equal_products_cleaned_in_one_go(catalogue_dir):
    raw = json.loads((catalogue_dir / PRODUCTS_FILE).read_text())
    attributes = json.loads((catalogue_dir / ATTRIBUTES_FILE).read_text())
    human = json.loads((catalogue_dir / HUMAN_INSTRUCTIONS_FILE).read_text())
    expected, seen = [], set()
    for r in raw:
        if r["asin"] != "nan" and len(r["asin"]) <= 10 and r["asin"] not in seen:
            seen.add(r["asin"])
            p = clean_product(r, attributes.get(r["asin"]), human.get(r["asin"]))
            expected.append({k: p[k] for k in MINIMAL_KEYS if k in p})
    products = load_catalogue(catalogue_dir).products
    assert products == expected
    assert [list(p) for p in products] == [list(p) for p in expected]  # key order too
    full = load_catalogue(catalogue_dir, minimal=False).products
    assert all("list_price" not in p and "average_rating" in p for p in full)  # dropped vs kept raw fields


def test_the_loader_never_holds_the_raw_records(tmp_path):
    """Records carrying 40 KB each of what the loader drops: 40 MB of raw JSON, a few MB at the peak."""
    bulky = "x" * 40_000
    products = [{"asin": f"B{i:09d}", "name": f"Mug {i}", "category": "furniture", "query": "mug",
                 "product_category": "Home › Mugs", "pricing": "$5.00",
                 "product_information": {"Notes": bulky}} for i in range(1000)]  # fmt: skip
    human = {"B000000007": [{"instruction": "a mug"}]}
    directory = _write_catalogue_files(tmp_path / "c", products, human=human)
    assert (directory / PRODUCTS_FILE).stat().st_size > 40e6
    tracemalloc.start()
    try:
        catalogue = load_catalogue(directory)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert len(catalogue) == 1000 and catalogue.by_asin["B000000007"]["instructions"] == human["B000000007"]
    assert peak < 12e6, f"peak {peak / 1e6:.1f} MB: raw records are being kept"


def test_the_default_shop_tag_names_the_generator_version():
    """Stores and datasets live under env.tag: a new generator version must not reuse an old shop's."""
    from omegaconf import OmegaConf

    from gendgrl.envs.webshop.generator import GENERATOR_VERSION

    env = OmegaConf.load(Path(__file__).resolve().parents[2] / "conf" / "env" / "webshop.yaml")
    assert OmegaConf.to_container(env, resolve=True)["tag"].startswith(f"generated-v{GENERATOR_VERSION}-")


def test_a_cached_default_catalogue_from_other_generator_code_is_written_again(tmp_path, monkeypatch):
    """An edit of the generator within one version must not leave an old catalogue in the cache read as
    today's (its goals and splits differ: the shop a run names is not the shop it ran on)."""
    import json

    from gendgrl.envs.webshop import generator

    monkeypatch.setenv("GENDGRL_CACHE", str(tmp_path))
    path = generator.default_catalogue_dir(300, seed=0)
    meta = json.loads((path / "generator.json").read_text())
    assert meta["source"] == generator.source_fingerprint()
    products = (path / "items_shuffle.json").read_text()
    (path / "items_shuffle.json").write_text("[]\n")  # what older code wrote, as far as a reader can tell
    meta["source"] = "0" * 16
    (path / "generator.json").write_text(json.dumps(meta))
    assert generator.default_catalogue_dir(300, seed=0) == path
    assert (path / "items_shuffle.json").read_text() == products  # written again by today's code
    (path / "items_shuffle.json").write_text("[]\n")
    generator.default_catalogue_dir(300, seed=0)  # current: read as it is
    assert (path / "items_shuffle.json").read_text() == "[]\n"
