"""A deterministic, seeded catalogue generator writing WebShop's three file formats.

The real catalogue cannot be had here, so the framework ships this one, made as hard as the real shop
(`benchmarks/bench_webshop_baselines.py`: WebShop's rule baseline scores within a few points of its 45.6 on
the real shop, random clicking below it, the scripted expert near 100). What makes it hard is what makes real
search results hard:

* five categories with Amazon-like breadcrumbs, ten product types each, whose attributes and options
  (colours, sizes, packs, flavours; values such as 'Black/White') are shared within the category;
* product families: one brand's product listed 1-5 times with near-identical titles, differing in an
  attribute or two (swapped for a look-alike: 'sugar free' / 'low sugar'), in the option values offered and
  in price (multipacks, premium and budget editions), so a search for one ranks its siblings beside it;
* texts that mention more than the attributes file lists (what the reward reads), in sellers' spelling
  ('gluten-free', 'easy to clean'), with marketing boilerplate that reuses attribute and instruction words
  ('free returns', 'looking for a gift?'), so a product can match a query's words and miss its attributes;
* prices spread around each type's level, as single values or ranges (some missing);
* crowd-worker-style instructions naming one to three attributes and most options.

    python -m gendgrl.envs.webshop.generator OUT_DIR --products 5000 --seed 0

Same (num_products, seed) -> byte-identical files. The constants below set how strong each effect is.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import random
import shutil
import tempfile
from pathlib import Path

from gendgrl.envs.webshop.catalogue import ATTRIBUTES_FILE, HUMAN_INSTRUCTIONS_FILE, PRODUCTS_FILE

GENERATOR_VERSION = 2
FIXTURE_PRODUCTS = 200
DEFAULT_PRODUCTS = 5000
# How strong each source of difficulty is; calibrated with benchmarks/bench_webshop_baselines.py so that the
# baselines score on the 5,000-product shop about what they score on the real one.
FAMILY_SIZE_WEIGHTS = (30, 25, 20, 15, 10)  # listings per product family: P(1), P(2), ... (mean 2.5)
SWAP_P = 0.5  # P(a sibling's attribute differs from its family's)
PRICE_SPREAD = 0.7  # sd of a family's log price around its type's level
NO_OPTIONS_P = 0.25  # P(a listing has no options)
TITLE_ATTRIBUTES = 1  # attributes a title names
DESCRIBED_P = 0.3  # P(the description names a listed attribute)
CANONICAL_P = 0.5  # P(a text writes a listed attribute verbatim, not in sellers' spelling)
UNLISTED_PROPERTIES = (2, 5)  # properties description and bullets name beyond the listed ones (min, max)
MARKETING_SENTENCES = (1, 3)  # boilerplate sentences per description (min, max)
CROSS_SELL_P = 0.3  # P(a description advertises another type of its category)
HUMAN_INSTRUCTION_P = 0.45  # P(a listing has crowd-worker instructions, i.e. goals)
GOAL_ATTRIBUTE_WEIGHTS = (1, 2, 2)  # an instruction names 1, 2, 3 attributes with these weights
GOAL_OPTION_P = 0.85  # P(an instruction asks for a value of an option)

# Vocabulary as text tables (parsed below): one category per block.
#   attributes: comma-separated;  types: "query | breadcrumb below the root | option groups";
#   options: "group: value, value, ..." (a group's Amazon option name is in _OPTION_NAME when it differs).
_TABLES = {
    "beauty": """
root: Beauty & Personal Care
price: 4 80
attributes: long lasting, paraben free, cruelty free, natural ingredients, sulfate free, dry skin,
    sensitive skin, easy apply, travel size, hair growth, anti aging, fine lines, alcohol free, tea tree,
    essential oils, dead skin, oil free, fragrance free, dry hair, damaged hair, hair loss, oily skin,
    dark spots, long wear, natural hair, easy use, non toxic, water resistant, vegan friendly, quick drying,
    high pigment, anti frizz, color safe, ph balanced, fast absorbing, matte finish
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
    aluminum alloy, hands free, easy carry, wireless charging, noise reduction, high resolution, long range,
    easy setup, usb charging, night vision, dust resistant, high power, battery powered, low latency,
    high fidelity, energy saving, shock resistant, quick release, anti glare, non slip, long lasting,
    easy connect, touch control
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
    short sleeve, regular fit, loose fit, hand wash, zipper closure, drawstring closure, lace up,
    arch support, memory foam, elastic closure, high rise, wrinkle free, stain resistant, breathable fabric,
    anti odor, low rise, water resistant, easy care, non iron, fleece lined, slip resistant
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
    low fat, grass fed, low sugar, fat free, soy free, nut free, high fiber, low sodium, caffeine free,
    whole grain, artificial flavors free, natural ingredients, low cholesterol, non dairy, egg free, msg free,
    shelf stable, slow roasted, cold pressed, wild caught, fair trade, high calcium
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
    bedroom, engineered wood, wood finish, metal frame, steel frame, faux leather, easy install, high gloss,
    storage shelves, modern design, room divider, water resistant, scratch resistant, rust resistant,
    light weight, anti tip, eco friendly, tool free, stain resistant, high back, non toxic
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
# Marketing sentences as in scraped descriptions. They reuse the words of the attributes and of shoppers'
# instructions in other senses ('free returns', 'keep away from water'), never an attribute itself (a test
# checks), so a search matches them the way it matches real listings' boilerplate.
_MARKETING = {
    "beauty": [
        "Gentle on skin and quick to rinse.",
        "Leaves hair soft, shiny and simple to comb.",
        "Our travel pouch keeps it safe in your bag.",
        "Made with natural extracts and no harsh chemicals.",
        "Results last all day, even in dry weather.",
        "Suitable for all skin types, from dry to oily.",
        "Apply to damp hair and rinse well.",
        "Dermatologist tested for sensitive users.",
        "A fine gift for friends and family.",
        "Try it for two weeks, risk free.",
    ],
    "electronics": [
        "Charging cable included.",
        "Works with any bluetooth device.",
        "Play your music anywhere.",
        "Keep it away from water and heat.",
        "Setup takes minutes with the app.",
        "Power adapter sold separately.",
        "Battery not included.",
        "Compatible with most USB devices.",
        "Built for heavy daily use.",
        "Night mode for late gaming sessions.",
    ],
    "fashion": [
        "Check the size chart for the right fit.",
        "Wash with like colors.",
        "Looks great for work, school or daily outings.",
        "Classic style that never goes out of fashion.",
        "Soft fabric with a relaxed look.",
        "Do not tumble dry high.",
        "Short delivery times from our warehouse.",
        "The model wears a size small.",
        "Hand picked fabrics from our mills.",
        "Slip it on and go.",
    ],
    "food": [
        "Made in a facility that also processes nuts, soy and dairy.",
        "Contains sugar and natural flavoring.",
        "Family owned and certified by our partners.",
        "Ready to ship in a gift box.",
        "Wrapped fresh for every order.",
        "Enjoy with whole milk or your favorite plant milk.",
        "A great snack for a high energy day.",
        "Low prices every day.",
        "Protein and fiber content may vary by flavor.",
        "Best before date printed on the package.",
    ],
    "furniture": [
        "Assembly tools included; see the manual for steps.",
        "Fits any room in your home.",
        "Wipe clean with a damp cloth.",
        "Wood grain look that matches any decor.",
        "Sturdy metal hardware included.",
        "Space for books, plants and decor.",
        "Modern look at a lower price.",
        "Designed in our studio and built to last.",
        "Mount it on the wall or stand it on the floor.",
        "Finish may vary slightly from the photos.",
    ],
}
_MARKETING_ANY = [
    "Looking for a gift? It comes ready to wrap.",
    "Great value for the price.",
    "Everything you need in one package.",
    "Order now and get free returns within 30 days.",
    "Would make a great gift for any occasion.",
    "Backed by our 1 year warranty.",
    "Want it sooner? Choose express shipping.",
    "Find the right one for you in our store.",
    "Perfect for everyday use.",
    "Satisfaction guaranteed.",
]
_CROSS_SELL = ["Pairs well with our {}.", "Use with our {} for best results.", "Also see our {}."]
_SYLLABLES = "lu mo ra ke vi na zo pe ta ri on el ix sa do fa be ny co qu ar em ol us".split()
_OPENERS = [
    "i need", "i am looking for", "im looking for", "i want", "i would like", "find me", "looking for",
    "get me", "can you find me", "help me find", "i want to buy", "i'm searching for",
]  # fmt: skip
_ASIN_CHARS = "0123456789ABCDEFGHIJKLMNOPQRSTUVWXYZ"


def _title(words: str) -> str:
    return " ".join("-".join(p[:1].upper() + p[1:] for p in w.split("-")) for w in words.split())


def _and_list(items: list[str]) -> str:
    return ", ".join(items[:-1]) + " and " + items[-1] if len(items) > 1 else "".join(items)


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


def _price(rng: random.Random, price: float, cap: float) -> str:
    """A pricing string like the scraped ones: '$23.99' (most), '$23.99 - $35.99' (ranges) or '' (missing).

    Prices stay at most `cap` (twice the category's top price, under $980: the original gives a goal for a
    product above $980 no price limit)."""
    low = max(1.0, round(min(price, cap), 0)) - 0.01
    r = rng.random()
    if r < 0.04:
        return ""  # the original then uses $100.0
    if r < 0.32:
        high = min(round(low * rng.uniform(1.2, 1.8), 0), round(cap, 0)) - 0.01
        if high > low:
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


def _neighbours(pool: list[str]) -> dict[str, list[str]]:
    """Each attribute's look-alikes: the others sharing a word ('sugar free': 'gluten free', 'low sugar')."""
    words = {a: set(a.split()) for a in pool}
    return {a: [b for b in pool if b != a and words[a] & words[b]] for a in pool}


def _variant_attributes(rng: random.Random, base: list[str], pool: list[str], near: dict) -> list[str]:
    """A sibling listing's attributes: the family's, each swapped with P(SWAP_P) for a look-alike (one that
    shares a word) when there is one, else for another of the category's; at least one is swapped."""
    attrs = list(base)
    swapped = [i for i in range(len(attrs)) if rng.random() < SWAP_P] or [rng.randrange(len(attrs))]
    for i in swapped:
        alike = [a for a in near[attrs[i]] if a not in attrs]
        others = [a for a in pool if a not in attrs]
        if alike and rng.random() < 0.8:
            attrs[i] = rng.choice(alike)
        elif others:
            attrs[i] = rng.choice(others)
    return attrs


def _family_size(rng: random.Random) -> int:
    return rng.choices(range(1, len(FAMILY_SIZE_WEIGHTS) + 1), weights=FAMILY_SIZE_WEIGHTS)[0]


def _sibling_price(rng: random.Random, base: float) -> tuple[float, str]:
    """(price, title marker) of a sibling listing: a multipack, a premium edition or a budget one."""
    r = rng.random()
    if r < 0.4:
        count = rng.choice([2, 3, 4, 6])
        return base * count * rng.uniform(0.7, 0.95), rng.choice([f"{count} Pack", f"Pack of {count}"])
    if r < 0.7:
        return base * rng.uniform(1.25, 1.8), rng.choice(["Premium", "Pro", "Upgraded", "Deluxe"])
    return base * rng.uniform(0.5, 0.8), rng.choice(["Basic", "Lite", "Value", "Essentials"])


def _options(rng: random.Random, spec: dict, groups: list[str]) -> dict[str, list[str]]:
    if rng.random() < NO_OPTIONS_P:  # many listings have no options at all
        return {}
    options = {}
    for group in groups:
        values = spec["options"][group]
        many = rng.random() < 0.1  # a few products list every value (long action lists)
        k = len(values) if many else rng.randint(2, min(6, len(values)))
        options[_OPTION_NAME.get(group, group)] = rng.sample(values, k)
    return options


# How sellers write some properties that the attributes file has as stopword-free phrases ('ready eat').
_SELLER_SPELLING = {"ready eat": "ready to eat", "plug play": "plug and play", "easy use": "easy to use",
                    "easy setup": "easy to set up", "wash cold": "cold water wash", "lace up": "lace-up",
                    "long battery life": "long-lasting battery", "easy care": "easy-care",
                    "light weight": "lightweight",
                    "artificial flavors free": "free of artificial flavors"}  # fmt: skip
# Compound modifiers sellers hyphenate ('gluten-free', 'anti-aging'); noun phrases ('tea tree') they do not.
_HYPHEN_FIRST = {
    "anti",
    "non",
    "high",
    "low",
    "long",
    "mid",
    "fast",
    "quick",
    "dual",
    "heavy",
    "short",
    "slow",
    "cold",
    "wild",
    "eco",
}
_HYPHEN_LAST = {"free", "based", "fed", "lasting", "drying", "wicking", "resistant", "saving", "mounted",
                "friendly", "cancelling", "wrapped", "certified", "powered", "washable", "fit", "safe",
                "balanced", "absorbing", "lined", "stable", "roasted", "pressed", "caught"}  # fmt: skip


def seller_spelling(phrase: str) -> str | None:
    """How a listing may write an attribute other than verbatim ('gluten-free', 'easy to clean'), or None."""
    if phrase in _SELLER_SPELLING:
        return _SELLER_SPELLING[phrase]
    words = phrase.split()
    if len(words) == 2 and words[0] == "easy":
        return f"easy to {words[1]}"
    if len(words) == 2 and (words[0] in _HYPHEN_FIRST or words[1] in _HYPHEN_LAST):
        return "-".join(words)
    return None


def _spelling(rng: random.Random, phrase: str) -> str:
    """A listed attribute as the listing writes it: verbatim, or (with P(1 - CANONICAL_P)) as sellers do."""
    variant = seller_spelling(phrase)
    return variant if variant is not None and rng.random() >= CANONICAL_P else phrase


def _unique_title(rng: random.Random, title: str, used: set[str]) -> str:
    """Item clicks name products by title, so titles are unique: a model number tells look-alikes apart."""
    while title.lower() in used:
        title = f"{title.rsplit(' Model ', 1)[0]} Model {rng.choice('ABCDEFGHKMNPRSTX')}{rng.randint(1, 99)}"
    used.add(title.lower())
    return title


def _listing_text(rng: random.Random, cat: str, query: str, brand: str, attrs: list[str],
                  spellable: list[str]) -> tuple[str, list[str]]:  # fmt: skip
    """(description, feature bullets) of a listing.

    The attributes file lists a few phrases per listing (what the reward reads); description and bullets
    also name other properties, in sellers' spelling ('gluten-free', 'easy to clean'), which the reward's
    verbatim test does not take for the attribute, and marketing boilerplate.
    """
    unlisted = [a for a in spellable if a not in attrs]
    extras = [
        seller_spelling(a)
        for a in rng.sample(unlisted, min(len(unlisted), rng.randint(*UNLISTED_PROPERTIES)))
    ]
    described = [_spelling(rng, a) for a in attrs if rng.random() < DESCRIBED_P] + extras
    rng.shuffle(described)
    sentences = [f"This {query} from {brand} is {_and_list(described) or 'made to last'}."]
    sentences += rng.sample(_MARKETING[cat] + _MARKETING_ANY, rng.randint(*MARKETING_SENTENCES))
    if rng.random() < CROSS_SELL_P:  # listings advertise the shop's other products
        other = rng.choice([t[0] for t in CATEGORIES[cat]["types"] if t[0] != query])
        sentences.append(rng.choice(_CROSS_SELL).format(other))
    features = [_spelling(rng, a) for a in attrs] + extras
    bullets = [
        f"{_title(f)} design for {query} lovers" if rng.random() < 0.5 else f"{f} {query}"
        for f in rng.sample(features, len(features))
    ]
    bullets += [f"Package includes {rng.randint(1, 4)} {query}", f"Brand: {brand}"]
    return " ".join(sentences), bullets


def generate_records(num_products: int, seed: int = 0) -> tuple[list[dict], dict, dict]:
    """(products list, attributes dict, human instructions dict) in WebShop's raw formats.

    Products come in families, as Amazon listings do: one brand's product of one type sold as 1-5 listings
    whose titles look alike and whose attributes, options and price differ (a swapped look-alike attribute,
    other option values, multipacks, premium and budget editions). A search for one listing ranks its
    siblings next to it, so picking the right result takes reading attributes, options and price.
    """
    if num_products < 1:
        raise ValueError(f"num_products must be >= 1, got {num_products}")
    rng = random.Random(f"webshop-catalogue-{GENERATOR_VERSION}-{seed}")
    types = [(cat, spec, t) for cat, spec in CATEGORIES.items() for t in spec["types"]]
    # Each type has its own price level inside its category's range (log-uniform), products spread around it.
    type_price = {t[0]: math.exp(rng.uniform(*(math.log(x) for x in spec["price"]))) for _, spec, t in types}
    near = {cat: _neighbours(spec["attributes"]) for cat, spec in CATEGORIES.items()}
    spellable = {c: [a for a in spec["attributes"] if seller_spelling(a)] for c, spec in CATEGORIES.items()}
    brands = [_brand(rng) for _ in range(max(10, num_products // 8))]
    used_asins: set[str] = set()
    used_titles: set[str] = set()
    products, attributes, human = [], {}, {}
    family = 0
    while len(products) < num_products:
        cat, spec, (query, crumbs, groups) = types[family] if family < len(types) else rng.choice(types)
        family += 1
        brand = rng.choice(brands)
        audience = rng.choice(_AUDIENCES[cat])
        base_attrs = rng.sample(spec["attributes"], rng.randint(2, 5))
        lo, hi = spec["price"]
        base_price = min(hi, max(lo, type_price[query] * math.exp(rng.gauss(0.0, PRICE_SPREAD))))
        for j in range(min(_family_size(rng), num_products - len(products))):
            if j == 0:
                attrs, price, marker = base_attrs, base_price, ""
            else:
                attrs = _variant_attributes(rng, base_attrs, spec["attributes"], near[cat])
                price, marker = _sibling_price(rng, base_price)
            asin = _asin(rng, used_asins)
            # Names mention an attribute and an audience; same-type products share the noun.
            shown = attrs[:TITLE_ATTRIBUTES]
            title_words = " ".join(_spelling(rng, a) for a in shown)
            name = " ".join(x for x in [brand, _title(title_words), _title(query), audience] if x)
            name = _unique_title(rng, f"{name}, {marker}" if marker else name, used_titles)
            options = _options(rng, spec, groups)
            pricing = _price(rng, price, cap=2 * hi)
            description, bullets = _listing_text(rng, cat, query, brand, attrs, spellable[cat])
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
                            {"value": v, "image": f"https://images.example.com/{asin}-{i}.jpg"}
                            for i, v in enumerate(vs)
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
            if rng.random() < HUMAN_INSTRUCTION_P:
                human[asin] = [_human_entry(rng, asin, query, attrs, options)
                               for _ in range(1 if rng.random() < 0.85 else 2)]  # fmt: skip
    # A few records the loader must skip, as in the real file: a duplicate, a 'nan' and a too-long asin.
    if products:
        products.insert(len(products) // 2, dict(products[0]))
        products.append(dict(products[-1], asin="nan"))
        products.append(dict(products[-2], asin="B0TOOLONG0123"))
    return products, attributes, human


def _human_entry(rng: random.Random, asin: str, query: str, attrs: list[str], options: dict) -> dict:
    """A crowd worker's instruction for one listing: some of its attributes, a value of some options."""
    count = rng.choices(range(1, len(GOAL_ATTRIBUTE_WEIGHTS) + 1), weights=GOAL_ATTRIBUTE_WEIGHTS)[0]
    goal_attrs = rng.sample(attrs, min(count, len(attrs))) if rng.random() > 0.03 else []
    chosen = [(k, rng.choice(vs)) for k, vs in options.items() if rng.random() < GOAL_OPTION_P]
    return {
        "asin": asin,
        "instruction": _instruction(rng, query, goal_attrs, chosen),
        "instruction_attributes": goal_attrs,
        "instruction_options": [v.strip().replace("/", " | ").lower() for _, v in chosen],
        "attributes": attrs,
        "options": {k.lower(): v.lower() for k, v in chosen},
        "assignment_id": f"3A{rng.getrandbits(40):010X}",
        "worker_id": f"A{rng.getrandbits(32):08X}",
    }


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
        meta = {"generator_version": GENERATOR_VERSION, "source": source_fingerprint(),
                "num_products": num_products, "seed": seed}  # fmt: skip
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


@functools.cache
def source_fingerprint() -> str:
    """Of this file, which alone decides the catalogue: a cached catalogue written by other code (an edit
    within one GENERATOR_VERSION) is written again instead of being read as today's."""
    import hashlib

    return hashlib.sha256(Path(__file__).read_bytes()).hexdigest()[:16]


def _is_current(path: Path) -> bool:
    try:
        meta = json.loads((path / "generator.json").read_text())
    except (OSError, ValueError):
        return False
    return meta.get("source") == source_fingerprint()


def default_catalogue_dir(num_products: int = DEFAULT_PRODUCTS, seed: int = 0) -> Path:
    """The demo catalogue, generated into the cache on first use, and again when this file has changed."""
    from gendgrl.data.locking import store_lock

    path = cache_root() / f"generated-v{GENERATOR_VERSION}-n{num_products}-s{seed}"
    if _is_current(path):
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    with store_lock(path):  # parallel first use: one process writes, the others wait and read it
        if not _is_current(path):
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
