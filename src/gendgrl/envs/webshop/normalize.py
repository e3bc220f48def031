"""Colour normalization used by the option term of the reward (WebShop's `engine/normalize.py`)."""

from __future__ import annotations

# The original's list, in its (alphabetical) order. Order matters: the *first* word that is a substring wins,
# so 'navy blue' -> 'blue', 'light grey' -> 'grey'... and also 'standard' -> 'tan', 'washable' -> 'ash'.
COLOR_SET = (
    "alabaster", "apricot", "aqua", "ash", "asphalt", "azure",
    "banana", "beige", "black", "blue", "blush", "bordeaux", "bronze",
    "brown", "burgundy", "camel", "camo", "caramel", "champagne",
    "charcoal", "cheetah", "chestnut", "chocolate", "christmas", "coffee",
    "cognac", "copper", "coral", "cranberry", "cream", "crystal", "dark",
    "denim", "eggplant", "elephant", "espresso", "fuchsia", "gold", "granite",
    "grape", "graphite", "grass", "gray", "green", "grey", "heather", "indigo",
    "ivory", "ivy", "khaki", "lavender", "lemon", "leopard", "light", "lilac",
    "lime", "magenta", "maroon", "mauve", "merlot", "midnight", "mint", "mocha",
    "multicolor", "mushroom", "mustard", "natural", "navy", "nude", "olive",
    "orange", "peach", "pewter", "pink", "plum", "purple", "rainbow", "red",
    "rose", "royal", "rust", "sand", "sapphire", "seashell", "silver", "skull",
    "slate", "steel", "stone", "stonewash", "sunflower", "tan", "taupe", "teal",
    "tiger", "turquoise", "violet", "walnut", "wheat", "white", "wine", "yellow",
)  # fmt: skip


def normalize_color(color_string):
    """The first COLOR_SET word found in `color_string`, else `color_string` unchanged.

    `in` is a substring test for strings and a membership test for the (name, value) tuples that synthetic
    goals pass, exactly as in the original.
    """
    for norm_color in COLOR_SET:
        if norm_color in color_string:
            return norm_color
    return color_string
