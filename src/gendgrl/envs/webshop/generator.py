"""A deterministic, seeded catalogue generator writing WebShop's three file formats.

The real catalogue cannot be had here, so the framework ships this one. It has what makes WebShop hard: five
categories with Amazon-like breadcrumbs, several product types per category that share head nouns
('button down shirt', 'polo shirt'), attributes shared across types, options (colours, sizes, packs, flavours)
with values such as 'Black/White', prices as single values or ranges (some missing), descriptions and bullet
points that mention some attributes, many same-type products that differ in brand, attributes, options and
price (distractors), and crowd-worker-style instructions naming attributes and options.

    python -m gendgrl.envs.webshop.generator OUT_DIR --products 5000 --seed 0

Same (num_products, seed) -> byte-identical files.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import tempfile
from pathlib import Path

from gendgrl.envs.webshop.catalogue import ATTRIBUTES_FILE, HUMAN_INSTRUCTIONS_FILE, PRODUCTS_FILE

GENERATOR_VERSION = 1
FIXTURE_PRODUCTS = 200
DEFAULT_PRODUCTS = 5000

# Vocabulary as text tables (parsed below): one category per block.
#   attributes: comma-separated;  types: "query | breadcrumb below the root | option groups";
#   options: "group: value, value, ..." (a group's Amazon option name is in _OPTION_NAME when it differs).
_TABLES = {
    "beauty": """
root: Beauty & Personal Care
price: 4 80
attributes: long lasting, paraben free, cruelty free, natural ingredients, sulfate free, dry skin,
    sensitive skin, easy apply, travel size, hair growth, anti aging, fine lines, alcohol free, tea tree,
    essential oils, dead skin
type: shampoo | Hair Care › Shampoo & Conditioner › Shampoos | Scent, Size
type: conditioner | Hair Care › Shampoo & Conditioner › Conditioners | Scent, Size
type: face moisturizer | Skin Care › Face › Moisturizers | Size
type: body wash | Personal Care › Bath & Bathing Accessories › Body Washes | Scent, Size
type: lipstick | Makeup › Lips › Lipstick | Color
type: nail polish | Foot, Hand & Nail Care › Nail Art & Polish › Nail Polish | Color, Size
type: eyeshadow palette | Makeup › Eyes › Eyeshadow | Color
type: hair dryer | Hair Care › Styling Tools & Appliances › Hair Dryers | Color, Style
type: hair extensions | Hair Care › Hair Extensions, Wigs & Accessories › Extensions | Color, Size
type: toothbrush | Oral Care › Toothbrushes & Accessories › Manual Toothbrushes | Color, Size
Scent: Lavender, Coconut, Unscented, Rose, Eucalyptus Mint, Citrus, Vanilla/Almond
Size: 3.4 Fl Oz (Pack of 1), 6.8 Fl Oz (Pack of 2), 12 Fl Oz (Pack of 1), 16.9 Fl Oz (Pack of 3), 1 Count,
    2 Pack, 4 Pack
Color: 01 Nude, 02 Pink, Berry, Coral, Ruby Red, Mauve, Plum, Black, Ash Blonde, Dark Brown, Silver
Style: Standard, Travel, Professional, With Diffuser
""",
    "electronics": """
root: Electronics
price: 7 250
attributes: high definition, noise cancelling, easy install, fast charging, wireless bluetooth,
    water resistant, dual band, usb port, plug play, long battery life, heavy duty, optical zoom, high speed,
    aluminum alloy, hands free, easy carry
type: bluetooth speaker | Portable Audio & Video › Portable Speakers & Docks › Bluetooth Speakers | Color
type: wireless earbuds | Headphones, Earbuds & Accessories › Earbud Headphones | Color
type: over ear headphones | Headphones, Earbuds & Accessories › Over-Ear Headphones | Color
type: usb c cable | Computers & Accessories › Cables › USB Cables | Color, Size
type: phone case | Cell Phones & Accessories › Cases, Holsters & Sleeves › Basic Cases | Color, Size
type: screen protector | Cell Phones & Accessories › Screen Protectors | Size
type: security camera | Camera & Photo › Video Surveillance › Surveillance Cameras | Style
type: hdmi cable | Television & Video › Accessories › Cables › HDMI Cables | Size
type: wifi router | Computers & Accessories › Networking Products › Routers | Style
type: tv wall mount | Television & Video › Accessories › TV Mounts, Stands & Turntables | Size
Color: Black, White, Silver, Space Gray, Blue, Red, Rose Gold, Black/Red
Size: 3 Ft, 6 Ft, 10 Ft, 2 Pack, 3 Pack, iPhone 13, iPhone 13 Pro Max, Galaxy S22
Style: 1080p, 2K, 4K, AX1800, AX3000, Indoor, Outdoor, With Hub
""",
    "fashion": """
root: Clothing, Shoes & Jewelry
price: 9 120
attributes: machine washable, slim fit, long sleeve, button closure, elastic waist, high waist, quick drying,
    moisture wicking, non slip, rubber sole, relaxed fit, daily wear, wash cold, tummy control, classic fit,
    short sleeve
type: button down shirt | Men › Clothing › Shirts › Casual Button-Down Shirts | Color, Size
type: polo shirt | Men › Clothing › Shirts › Polos | Color, Size
type: t-shirt | Women › Clothing › Tops, Tees & Blouses › T-Shirts | Color, Size
type: sweatpants | Women › Clothing › Active › Active Pants › Sweatpants | Color, Size
type: jeans | Men › Clothing › Jeans | Color, Waist
type: running shoes | Women › Shoes › Athletic › Running | Color, Shoe
type: basketball shoes | Men › Shoes › Athletic › Basketball | Color, Shoe
type: hoodie | Men › Clothing › Fashion Hoodies & Sweatshirts | Color, Size
type: leggings | Women › Clothing › Leggings | Color, Size
type: cardigan sweater | Women › Clothing › Sweaters › Cardigans | Color, Size
Color: Black, White, Navy Blue, Heather Grey, Burgundy, Olive Green, Khaki, Light Blue, Rose Red, Charcoal,
    Black/White, Dark Brown
Size: X-Small, Small, Medium, Large, X-Large, XX-Large, 3X-Large
Shoe: 6, 6.5, 7, 7.5, 8, 8.5, 9, 9.5, 10, 10.5, 11, 12
Waist: 28W x 30L, 30W x 30L, 32W x 32L, 34W x 32L, 36W x 34L, 38W x 34L
""",
    "food": """
root: Grocery & Gourmet Food
price: 3 60
attributes: gluten free, non gmo, sugar free, low calorie, keto friendly, high protein, ready eat,
    individually wrapped, natural flavors, plant based, dairy free, low carb, kosher certified, usda organic,
    low fat, grass fed
type: protein bars | Snack Foods › Bars › Protein Bars | Flavor Name, Size
type: granola | Breakfast Foods › Cereals › Granola | Flavor Name, Size
type: beef jerky | Meat & Seafood › Jerky | Flavor Name, Size
type: green tea | Beverages › Coffee, Tea & Cocoa › Tea › Green Tea | Flavor Name, Size
type: coffee beans | Beverages › Coffee, Tea & Cocoa › Coffee › Whole Coffee Beans | Flavor Name, Size
type: potato chips | Snack Foods › Chips & Crisps › Potato Chips | Flavor Name, Size
type: peanut butter | Pantry Staples › Jams, Jellies & Sweet Spreads › Peanut Butter | Size
type: olive oil | Pantry Staples › Cooking & Baking › Oils › Olive Oil | Size
type: dark chocolate | Snacks & Sweets › Chocolate › Chocolate Bars | Flavor Name, Size
type: trail mix | Snack Foods › Nuts & Seeds › Trail Mix | Flavor Name, Size
Flavor Name: Chocolate, Peanut Butter, Vanilla, Strawberry, Original, Sea Salt, Spicy Jalapeno,
    Honey Roasted, Matcha, Mixed Berry, Caramel
Size: 12 Ounce (Pack of 6), 1.5 Pound (Pack of 1), 24 Count, 8 Ounce, 2.1 Ounce (Pack of 12),
    16 Ounce (Pack of 2), 100 Count
""",
    "furniture": """
root: Home & Kitchen
price: 15 400
attributes: easy assemble, easy clean, wall mounted, solid wood, living room, storage space, space saving,
    mid century, high density, metal legs, non slip, heavy duty, pu leather, contemporary design, dining room,
    bedroom
type: ottoman bench | Furniture › Living Room Furniture › Ottomans | Color, Size
type: bookshelf | Furniture › Home Office Furniture › Bookcases | Color
type: coffee table | Furniture › Living Room Furniture › Tables › Coffee Tables | Color
type: dining chair | Furniture › Kitchen & Dining Room Furniture › Chairs | Color, Size
type: area rug | Home Décor Products › Area Rugs, Runners & Pads › Area Rugs | Color, Size
type: floating shelves | Home Décor Products › Shelves | Color, Size
type: bed frame | Furniture › Bedroom Furniture › Beds, Frames & Bases › Bed Frames | Color, Bed
type: shower curtain | Bath › Shower Curtains, Hooks & Liners › Shower Curtains | Color, Size
type: throw pillow covers | Bedding › Decorative Pillows, Inserts & Covers › Throw Pillow Covers | Color, Size
type: storage bins | Storage & Organization › Baskets, Bins & Containers › Storage Bins | Color, Size
Color: Espresso, Walnut, White, Grey, Black, Natural Oak, Rustic Brown, Navy, Beige, Teal, Gold/White
Size: 18 x 18 Inch, 24 x 36 Inch, 4 x 6 Ft, 5 x 7 Ft, 72 x 72 Inch, 2 Pack, 4 Pack, Small, Large
Bed: Twin, Full, Queen, King
""",
}
# Option groups that share an Amazon option name.
_OPTION_NAME = {"Shoe": "Size", "Waist": "Size", "Bed": "Size"}


def _parse_table(text: str) -> dict:
    lines = []
    for line in text.strip().splitlines():  # join continuation lines (indented)
        if line.startswith("    ") and lines:
            lines[-1] += " " + line.strip()
        else:
            lines.append(line)
    spec = {"types": [], "options": {}}
    for line in lines:
        key, value = (s.strip() for s in line.split(":", 1))
        if key == "root":
            spec["root"] = value
        elif key == "price":
            spec["price"] = tuple(float(x) for x in value.split())
        elif key == "attributes":
            spec["attributes"] = [a.strip() for a in value.split(",")]
        elif key == "type":
            query, crumbs, groups = (s.strip() for s in value.split("|"))
            spec["types"].append((query, crumbs, [g.strip() for g in groups.split(",")]))
        else:
            spec["options"][key] = [v.strip() for v in value.split(",")]
    return spec


CATEGORIES = {category: _parse_table(table) for category, table in _TABLES.items()}
_AUDIENCES = {
    "beauty": ["for Women", "for Men", "for All Hair Types", "for Dry Skin", ""],
    "electronics": ["for iPhone", "for Home Office", "for Travel", ""],
    "fashion": ["for Women", "for Men", "for Boys", "for Girls", ""],
    "food": ["Snack", "Gift Box", "Family Size", ""],
    "furniture": ["for Living Room", "for Bedroom", "for Small Spaces", ""],
}
_SYLLABLES = "lu mo ra ke vi na zo pe ta ri on el ix sa do fa be ny co qu ar em ol us".split()
_OPENERS = [
    "i need", "i am looking for", "im looking for", "i want", "i would like", "find me", "looking for",
    "get me", "can you find me", "help me find", "i want to buy", "i'm searching for",
]  # fmt: skip
_ASIN_CHARS = "0123456789ABCDEFGHIJKLMNOPQRSTUVWXYZ"


def _title(words: str) -> str:
    return " ".join(w[:1].upper() + w[1:] for w in words.split())


def _article(phrase: str) -> str:
    return "an" if phrase[:1] in "aeiou" else "a"


def _brand(rng: random.Random) -> str:
    return "".join(rng.choice(_SYLLABLES) for _ in range(rng.randint(2, 3))).capitalize()


def _asin(rng: random.Random, used: set[str]) -> str:
    while True:
        asin = "B0" + "".join(rng.choice(_ASIN_CHARS) for _ in range(8))
        if asin not in used:
            used.add(asin)
            return asin


def _price(rng: random.Random, lo: float, hi: float) -> str:
    """A pricing string like the scraped ones: '$23.99' (most), '$23.99 - $35.99' (ranges) or '' (missing)."""
    low = round(rng.uniform(lo, hi), 0) - 0.01
    r = rng.random()
    if r < 0.04:
        return ""  # the original then uses $100.0
    if r < 0.32:
        high = round(low * rng.uniform(1.2, 1.8), 0) - 0.01
        return f"${low:.2f} - ${high:.2f}"
    return f"${low:.2f}"


def _option_phrase(rng: random.Random, name: str, value: str) -> str:
    v = value.lower()
    if name == "Color":
        return rng.choice([f"in {v}", f"in {v} color", f"{v} color", f"and it should be {v}"])
    if name in ("Size", "Shoe", "Waist", "Bed"):
        return rng.choice([f"in size {v}", f"size {v}", f"in {v}", f"and it should be {v} size"])
    return rng.choice([f"in {v}", f"with {v} {name.lower().replace(' name', '')}", f"{v} flavor"])


def _instruction(rng: random.Random, query: str, attrs: list[str], options: list[tuple[str, str]]) -> str:
    """Crowd-worker-style: an opener, attributes before or after the noun, options at the end."""
    if attrs and rng.random() < 0.5:
        head = f"{attrs[0]} {query}"
        rest = attrs[1:]
    else:
        head, rest = query, attrs
    text = (
        f"{rng.choice(_OPENERS)} {_article(head)} {head}"
        if rng.random() < 0.7
        else f"{rng.choice(_OPENERS)} {head}"
    )
    if rest:
        joiner = rng.choice([" that is ", " with ", " that has ", ", "])
        text += joiner + " and ".join(rest)
    for name, value in options:
        text += rng.choice([" ", ", "]) + _option_phrase(rng, name, value)
    if rng.random() < 0.3:
        text = text[0].upper() + text[1:]
    if rng.random() < 0.3:
        text += "."
    return text


def generate_records(num_products: int, seed: int = 0) -> tuple[list[dict], dict, dict]:
    """(products list, attributes dict, human instructions dict) in WebShop's raw formats."""
    if num_products < 1:
        raise ValueError(f"num_products must be >= 1, got {num_products}")
    rng = random.Random(f"webshop-catalogue-{GENERATOR_VERSION}-{seed}")
    types = [(cat, spec, t) for cat, spec in CATEGORIES.items() for t in spec["types"]]
    brands = [_brand(rng) for _ in range(max(10, num_products // 8))]
    used_asins: set[str] = set()
    products, attributes, human = [], {}, {}
    for i in range(num_products):
        cat, spec, (query, crumbs, groups) = types[i % len(types)] if i < len(types) else rng.choice(types)
        asin = _asin(rng, used_asins)
        attrs = rng.sample(spec["attributes"], rng.randint(2, 5))
        brand = rng.choice(brands)
        # Names mention one or two attributes and an audience; same-type products share the noun.
        shown = attrs[: rng.randint(1, 2)]
        audience = rng.choice(_AUDIENCES[cat])
        name = " ".join(x for x in [brand, _title(" ".join(shown)), _title(query), audience] if x)
        options = {}
        for group in groups:
            values = spec["options"][group]
            many = rng.random() < 0.1  # a few products list every value (long action lists)
            k = len(values) if many else rng.randint(2, min(6, len(values)))
            options[_OPTION_NAME.get(group, group)] = rng.sample(values, k)
        if rng.random() < 0.1:  # some products have no options at all
            options = {}
        pricing = _price(rng, *spec["price"])
        described = [a for a in attrs if rng.random() < 0.6]
        description = (
            f"This {query} from {brand} is "
            + (" and ".join(described) if described else "made to last")
            + ". "
            f"{rng.choice(['Perfect for everyday use.', 'A great gift idea.', 'Satisfaction guaranteed.'])}"
        )
        bullets = [
            f"{_title(a)} design for {query} lovers" if rng.random() < 0.5 else f"{a} {query}" for a in attrs
        ]
        bullets += [f"Package includes {rng.randint(1, 4)} {query}", f"Brand: {brand}"]
        products.append(
            {
                "asin": asin,
                "name": name,
                "full_description": description,
                "small_description": bullets if rng.random() < 0.9 else bullets[0],
                "pricing": pricing,
                "list_price": pricing,
                "images": [f"https://images.example.com/{asin}.jpg"],
                "product_category": f"{spec['root']} › {crumbs}",
                "category": cat,
                "query": query if rng.random() < 0.9 else f" {_title(query)} ",  # cleaned to lower/strip
                "customization_options": {
                    k: [
                        {"value": v, "image": f"https://images.example.com/{asin}-{j}.jpg"}
                        for j, v in enumerate(vs)
                    ]
                    for k, vs in options.items()
                }
                or None,
                "brand": brand,
                "product_information": {"Manufacturer": brand},
                "average_rating": round(rng.uniform(3.0, 5.0), 1),
                "total_reviews": rng.randint(0, 5000),
                "seller_name": f"{brand} Store",
            }
        )
        synthetic = f"{rng.choice(_OPENERS)} {_article(attrs[0])} {attrs[0]} {query}"
        attributes[asin] = {
            "attributes": attrs,
            "instruction": synthetic,
            "instruction_attributes": attrs[:1],
        }
        if rng.random() < 0.45:
            entries = []
            for _ in range(1 if rng.random() < 0.85 else 2):
                goal_attrs = (
                    rng.sample(attrs, rng.randint(1, min(3, len(attrs)))) if rng.random() > 0.03 else []
                )
                chosen = [(k, rng.choice(vs)) for k, vs in options.items() if rng.random() < 0.75]
                entries.append(
                    {
                        "asin": asin,
                        "instruction": _instruction(rng, query, goal_attrs, chosen),
                        "instruction_attributes": goal_attrs,
                        "instruction_options": [v.strip().replace("/", " | ").lower() for _, v in chosen],
                        "attributes": attrs,
                        "options": {k.lower(): v.lower() for k, v in chosen},
                        "assignment_id": f"3A{rng.getrandbits(40):010X}",
                        "worker_id": f"A{rng.getrandbits(32):08X}",
                    }
                )
            human[asin] = entries
    # A few records the loader must skip, as in the real file: a duplicate, a 'nan' and a too-long asin.
    if products:
        products.insert(len(products) // 2, dict(products[0]))
        products.append(dict(products[-1], asin="nan"))
        products.append(dict(products[-2], asin="B0TOOLONG0123"))
    return products, attributes, human


def write_catalogue(out_dir: str | Path, num_products: int = FIXTURE_PRODUCTS, seed: int = 0) -> Path:
    """Write the three files into `out_dir` (atomically, as a whole folder) and return it."""
    out_dir = Path(out_dir)
    products, attributes, human = generate_records(num_products, seed)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=out_dir.parent, prefix=f".{out_dir.name}."))
    try:
        with open(tmp / PRODUCTS_FILE, "w", encoding="utf-8") as f:
            f.write("[\n")  # one product per line, like a streamed dump
            for i, p in enumerate(products):
                f.write(("," if i else "") + json.dumps(p, ensure_ascii=False) + "\n")
            f.write("]\n")
        (tmp / ATTRIBUTES_FILE).write_text(json.dumps(attributes, ensure_ascii=False), encoding="utf-8")
        (tmp / HUMAN_INSTRUCTIONS_FILE).write_text(json.dumps(human, ensure_ascii=False), encoding="utf-8")
        meta = {"generator_version": GENERATOR_VERSION, "num_products": num_products, "seed": seed}
        (tmp / "generator.json").write_text(json.dumps(meta, indent=2))
        if out_dir.exists():
            shutil.rmtree(out_dir)
        os.replace(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out_dir


def cache_root() -> Path:
    """$GENDGRL_CACHE/webshop, else ~/.cache/gendgrl/webshop."""
    base = os.environ.get("GENDGRL_CACHE")
    return (Path(base) if base else Path.home() / ".cache" / "gendgrl") / "webshop"


def default_catalogue_dir(num_products: int = DEFAULT_PRODUCTS, seed: int = 0) -> Path:
    """The demo catalogue, generated into the cache on first use."""
    path = cache_root() / f"generated-v{GENERATOR_VERSION}-n{num_products}-s{seed}"
    if not (path / "generator.json").is_file():
        write_catalogue(path, num_products, seed)
    return path


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out_dir", type=Path)
    parser.add_argument("--products", type=int, default=DEFAULT_PRODUCTS)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    path = write_catalogue(args.out_dir, args.products, args.seed)
    print(f"wrote {args.products} products to {path}")


if __name__ == "__main__":
    main()
