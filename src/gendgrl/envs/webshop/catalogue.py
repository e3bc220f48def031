"""The product catalogue: streaming loaders for WebShop's three data files and the original's cleaning rules.

Files (the names the original expects; the generator writes the same ones):

* ``items_shuffle.json``  - a JSON list of raw products (5 GB for the full 1.18 M: streamed, not loaded)
* ``items_ins_v2.json``   - a JSON object asin -> {attributes, instruction, instruction_attributes}
* ``items_human_ins.json``- a JSON object asin -> [{instruction, instruction_attributes, instruction_options}]

Cleaning (`clean_product`, the original's `load_products`): skip asin 'nan' or longer than 10 characters and
duplicate asins; Title = name, Description = full_description, BulletPoints = small_description as a list,
query lower-cased and stripped, MainImage = images[0], Reviews = [], Rating = 'N.A.'; pricing "$a" / "$a - $b"
becomes floats (at most two) with the display tag "$a" / "$a to $b" ("$100.0" when missing); options become
{name.lower(): [value.strip().replace('/', ' | ').lower()]}, skipping null options; Attributes come from the
attributes file (['DUMMY_ATTR'] when absent).

Memory: each record is cleaned (and, with ``minimal=True``, cut to the fields the environment reads) as soon
as it is parsed, so the raw records are never all in memory; the two annotation files are streamed after
it, keeping only the entries of loaded products. Peak memory is the cleaned catalogue plus one read buffer
(`benchmarks/bench_webshop_loader.py` measures it on a generated 1 GB file against `json.load`).
"""

from __future__ import annotations

import hashlib
import json
import re
from collections import defaultdict
from collections.abc import Iterator
from dataclasses import dataclass, field
from decimal import Decimal, InvalidOperation
from pathlib import Path

PRODUCTS_FILE = "items_shuffle.json"
ATTRIBUTES_FILE = "items_ins_v2.json"
HUMAN_INSTRUCTIONS_FILE = "items_human_ins.json"

# Fields without which a product cannot be shown or scored; the others get the defaults below.
REQUIRED_FIELDS = ("asin", "name", "category", "query", "product_category")
# Keys the original drops at load (`clean_product_keys`).
DROPPED_KEYS = (
    "product_information", "brand", "brand_url", "list_price", "availability_quantity", "availability_status",
    "total_reviews", "total_answered_questions", "seller_id", "seller_name", "fulfilled_by_amazon",
    "fast_track_message", "aplus_present", "small_description_old",
)  # fmt: skip
# What the environment and the reward read; `minimal=True` keeps only these (the full catalogue fits in RAM).
MINIMAL_KEYS = (
    "asin", "name", "category", "query", "product_category", "Title", "Description", "BulletPoints",
    "pricing", "Price", "options", "option_to_image", "Attributes", "MainImage", "Reviews", "Rating",
    "instructions", "instruction_text", "instruction_attributes",
)  # fmt: skip


class CatalogueError(ValueError):
    """A catalogue file is malformed or a product lacks a required field."""


# ---------------------------------------------------------------------------------------------------------
# Streaming JSON: one value at a time from a top-level list or object, with the C decoder of `json`.


class _Stream:
    def __init__(self, path: Path, chunk_chars: int):
        self.path, self.chunk = path, chunk_chars
        self.file = open(path, encoding="utf-8")  # noqa: SIM115 (closed by iter_* below)
        self.buf, self.pos, self.eof, self.consumed = "", 0, False, 0
        self.decoder = json.JSONDecoder()

    def fill(self, need_more: bool = False) -> bool:
        if self.eof:
            return False
        # A value cut at the buffer's end: read as much again as is pending (at least a chunk), so one huge
        # value is parsed O(log n) times while the buffer of a list of records stays about a chunk.
        size = max(self.chunk, len(self.buf) - self.pos) if need_more else self.chunk
        more = self.file.read(size)
        if not more:
            self.eof = True
            return False
        self.consumed += self.pos
        self.buf, self.pos = self.buf[self.pos :] + more, 0
        return True

    def peek(self) -> str:
        """Next non-whitespace character ('' at end of file)."""
        while True:
            while self.pos < len(self.buf) and self.buf[self.pos] in " \t\r\n":
                self.pos += 1
            if self.pos < len(self.buf):
                return self.buf[self.pos]
            if not self.fill():
                return ""

    def expect(self, chars: str) -> str:
        c = self.peek()
        if c == "" or c not in chars:
            self.fail(f"expected one of {list(chars)}, found {c or 'end of file'!r}")
        self.pos += 1
        return c

    def value(self):
        if self.peek() == "":  # raw_decode does not skip leading whitespace
            self.fail("expected a value, found end of file")
        while True:
            try:
                obj, end = self.decoder.raw_decode(self.buf, self.pos)
                if end < len(self.buf) or self.eof:  # a value ending at the buffer's end may be cut short
                    self.pos = end
                    return obj
            except json.JSONDecodeError as e:
                if self.eof:
                    self.fail(f"invalid JSON ({e.msg})")
            self.fill(need_more=True)

    def fail(self, message: str):
        raise CatalogueError(f"{self.path}: {message} near character {self.consumed + self.pos}")


def iter_json_array(path: str | Path, chunk_chars: int = 1 << 20) -> Iterator:
    """Yield the elements of a file holding one JSON list, reading `chunk_chars` characters at a time."""
    stream = _Stream(Path(path), chunk_chars)
    try:
        stream.expect("[")
        if stream.peek() == "]":
            return
        while True:
            yield stream.value()
            if stream.expect(",]") == "]":
                return
    finally:
        stream.file.close()


def iter_json_object(path: str | Path, chunk_chars: int = 1 << 20) -> Iterator[tuple[str, object]]:
    """Yield (key, value) pairs of a file holding one JSON object."""
    stream = _Stream(Path(path), chunk_chars)
    try:
        stream.expect("{")
        if stream.peek() == "}":
            return
        while True:
            key = stream.value()
            if not isinstance(key, str):
                stream.fail("expected a string key")
            stream.expect(":")
            yield key, stream.value()
            if stream.expect(",}") == "}":
                return
    finally:
        stream.file.close()


# ---------------------------------------------------------------------------------------------------------
# Cleaning one product.


def parse_pricing(pricing) -> tuple[list[float], str]:
    """'$24.99 - $39.99' -> ([24.99, 39.99], '$24.99 to $39.99'); missing -> ([100.0], '$100.0')."""
    prices = []
    if isinstance(pricing, str):
        for piece in pricing.split("$")[1:]:
            try:  # the original crashes on a piece without digits ('$' alone); we skip it
                prices.append(float(Decimal(re.sub(r"[^\d.]", "", piece))))
            except InvalidOperation:
                continue
    if not prices:
        return [100.0], "$100.0"
    if len(prices) == 1:
        return prices, f"${prices[0]}"
    return prices[:2], f"${prices[0]} to ${prices[1]}"


def clean_options(customization_options) -> tuple[dict[str, list[str]], dict[str, str | None]]:
    options, option_to_image = {}, {}
    for option_name, option_contents in (customization_options or {}).items():
        if option_contents is None:
            continue
        values = []
        for content in option_contents:
            value = str(content["value"]).strip().replace("/", " | ").lower()
            values.append(value)
            option_to_image[value] = content.get("image")
        options[option_name.lower()] = values
    return options, option_to_image


def clean_product(raw: dict, attributes: dict | None = None, human_instructions: list | None = None) -> dict:
    """One raw product record -> the original's cleaned product dict; CatalogueError on missing fields."""
    missing = [k for k in REQUIRED_FIELDS if raw.get(k) is None]
    if missing:
        raise CatalogueError(f"product {raw.get('asin')!r} lacks required field(s) {missing}")
    p = {k: v for k, v in raw.items() if k not in DROPPED_KEYS}
    p["Title"] = p["name"]
    p["Description"] = p.get("full_description") or ""
    small = p.get("small_description")
    p["BulletPoints"] = small if isinstance(small, list) else ([small] if small else [])
    p["pricing"], p["Price"] = parse_pricing(p.get("pricing"))
    p["options"], p["option_to_image"] = clean_options(p.get("customization_options"))
    p["Attributes"] = ["DUMMY_ATTR"]
    annotate_product(p, attributes, human_instructions)
    images = p.get("images") or [""]
    p["MainImage"] = images[0]
    p["Reviews"] = []  # the original never loads reviews: the Reviews page is always empty
    p["Rating"] = "N.A."
    p["query"] = str(p["query"]).lower().strip()
    return p


def annotate_product(p: dict, attributes: dict | None = None, human_instructions: list | None = None) -> dict:
    """Add what the attributes file (Attributes, synthetic instruction) and the human file give a product."""
    attrs = (attributes or {}).get("attributes")
    if attrs is not None:
        p["Attributes"] = attrs
    if human_instructions is not None:
        p["instructions"] = human_instructions
    if attributes is not None and attributes.get("instruction") is not None:
        p["instruction_text"] = attributes["instruction"]
        p["instruction_attributes"] = attributes.get("instruction_attributes")
    return p


def is_valid_asin(asin) -> bool:
    return isinstance(asin, str) and asin != "nan" and len(asin) <= 10


# ---------------------------------------------------------------------------------------------------------
# The catalogue.


@dataclass
class Catalogue:
    products: list[dict]  # cleaned, in file order (goal order depends on it)
    stats: dict = field(default_factory=dict)  # records read / skipped, source paths
    by_asin: dict[str, dict] = field(init=False)
    attribute_to_asins: dict[str, set[str]] = field(init=False)
    by_lower_asin: dict[str, str] = field(init=False)  # clicks arrive lower-cased

    def __post_init__(self):
        self.by_asin = {p["asin"]: p for p in self.products}
        self.by_lower_asin = {a.lower(): a for a in self.by_asin}
        self.attribute_to_asins = defaultdict(set)
        for p in self.products:
            for a in p["Attributes"]:
                self.attribute_to_asins[a].add(p["asin"])

    def __len__(self) -> int:
        return len(self.products)

    def fingerprint(self) -> str:
        """A hash of everything that pages, search and goals read, for cache keys."""
        h = hashlib.sha256()
        for p in self.products:
            h.update(json.dumps([p["asin"], p["Title"], p["Description"], p["BulletPoints"], p["options"],
                                 p["pricing"], p["Attributes"], p["query"], p["product_category"]],
                                sort_keys=True).encode())  # fmt: skip
        return h.hexdigest()[:16]


def find_catalogue_files(directory: str | Path) -> dict[str, Path]:
    """The three files in `directory` (also accepts the original's '_1000' small variants)."""
    directory = Path(directory)
    found = {}
    for key, name in (("products", PRODUCTS_FILE), ("attributes", ATTRIBUTES_FILE)):
        for candidate in (name, name.replace(".json", "_1000.json")):
            if (directory / candidate).is_file():
                found[key] = directory / candidate
                break
    if (directory / HUMAN_INSTRUCTIONS_FILE).is_file():
        found["human"] = directory / HUMAN_INSTRUCTIONS_FILE
    missing = [k for k in ("products", "attributes") if k not in found]
    if missing:
        raise FileNotFoundError(
            f"{directory} lacks the WebShop file(s) for {missing}: expected {PRODUCTS_FILE} and "
            f"{ATTRIBUTES_FILE} "
            f"(and {HUMAN_INSTRUCTIONS_FILE} for human goals). Write a generated catalogue with "
            "`python -m gendgrl.envs.webshop.generator DIR`."
        )
    return found


def load_catalogue(
    directory: str | Path | None = None,
    *,
    products_path: str | Path | None = None,
    attributes_path: str | Path | None = None,
    human_path: str | Path | None = None,
    num_products: int | None = None,
    human_goals: bool = True,
    strict: bool = True,
    minimal: bool = True,
) -> Catalogue:
    """Load WebShop's files (real or generated) with the original's rules, streaming the product list.

    `num_products` takes the first N records of the file, as the original does (before skipping bad asins).
    `strict=False` skips products that lack a required field instead of raising (counted in `stats`).
    `minimal=True` keeps only the fields the environment reads (MINIMAL_KEYS).
    """
    if directory is not None:
        files = find_catalogue_files(directory)
        products_path = products_path or files["products"]
        attributes_path = attributes_path or files["attributes"]
        human_path = human_path or files.get("human")
    if products_path is None or attributes_path is None:
        raise ValueError("give a catalogue directory, or both products_path and attributes_path")
    if human_goals and human_path is None:
        raise FileNotFoundError(
            f"human goals need {HUMAN_INSTRUCTIONS_FILE}; pass human_path or human_goals=False"
        )

    products, by_asin = [], {}
    stats = defaultdict(int, products_path=str(products_path), attributes_path=str(attributes_path),
                        human_path=str(human_path) if human_path else None)  # fmt: skip
    for i, raw in enumerate(iter_json_array(products_path)):
        if num_products is not None and i >= num_products:
            break
        stats["records"] += 1
        if not isinstance(raw, dict):
            raise CatalogueError(f"{products_path}: record {i} is a {type(raw).__name__}, not an object")
        asin = raw.get("asin")
        if asin is None:
            if strict:
                raise CatalogueError(f"{products_path}: record {i} has no 'asin'")
            stats["skipped_missing_fields"] += 1
            continue
        if not is_valid_asin(asin):
            stats["skipped_bad_asin"] += 1
            continue
        if asin in by_asin:
            stats["skipped_duplicate_asin"] += 1
            continue
        try:  # cleaned now, so that the raw record can go (the full file's records are ~4 KB each)
            p = clean_product(raw)
        except CatalogueError as e:
            if strict:
                raise CatalogueError(
                    f"{products_path}: {e}; fix the file or load with strict=False"
                ) from None
            stats["skipped_missing_fields"] += 1
            by_asin[asin] = None  # a later record with this asin is still a duplicate, as in the original
            continue
        if minimal:
            p = {k: p[k] for k in MINIMAL_KEYS if k in p}
        by_asin[asin] = p
        products.append(p)

    # Second and third files: only the entries of loaded products (the attributes file is 178 MB).
    for asin, entry in iter_json_object(attributes_path):
        if by_asin.get(asin) is not None:
            annotate_product(by_asin[asin], attributes=entry)
    if human_goals:
        for asin, entry in iter_json_object(human_path):
            if by_asin.get(asin) is not None:
                annotate_product(by_asin[asin], human_instructions=entry)
    del by_asin
    if minimal:  # the same key order as a product cleaned in one go; one dict at a time
        for i, p in enumerate(products):
            products[i] = {k: p[k] for k in MINIMAL_KEYS if k in p}
    stats["products"] = len(products)
    return Catalogue(products, dict(stats))
