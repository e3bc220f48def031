"""Search ranked as the original's pyserini (Lucene 8.11) index: analysis, one-byte length norms, float32
BM25, ties by ASIN. The expected values were produced by Lucene itself (Anserini 0.14.3's jar, Java 17);
`test_pyserini_backend_gives_the_same_results_pages` re-checks everything where pyserini and Java exist."""

import numpy as np
import pytest

from gendgrl.envs.webshop.catalogue import clean_product
from gendgrl.envs.webshop.lucene import LuceneAnalyzer, byte4_to_int, int_to_byte4, porter_stem, tokenize
from gendgrl.envs.webshop.search import BM25Search, PyseriniSearch, pyserini_available


def test_tokenizer_follows_lucenes_standard_tokenizer():
    text = (
        "Hello World's 6.76 oz l'eau D.O.N. a.1 v1.2 1,000 a:b foo-bar x_y __ _x 3-pack 1,000.50 no.1 "
        "ac/dc 5'9 it'S"
    )
    assert tokenize(text) == (
        "Hello|World's|6.76|oz|l'eau|D.O.N|a|1|v1.2|1,000|a:b|foo|bar|x_y|_x|3|pack|1,000.50|no|1|ac|dc|5'9|it'S"
    ).split("|")
    text = "Café naïve ™ ® ° ½ x² ★ 中文 カタカナ ひら a\u00adb a\u200bb world’s ＡＢＣ"
    assert tokenize(text) == "Café|naïve|™|®|x|★|中|文|カタカナ|ひ|ら|a\u00adb|a|b|world’s|ＡＢＣ".split("|")
    assert tokenize("x" * 300) == ["x" * 255, "x" * 45]  # long tokens are split
    text = "a 👍🏻 b 👨\u200d👩\u200d👧 c ❤\ufe0f d 1\ufe0f\u20e3 e 🇺🇸🇬🇧 f 🇺 g 🏻 h #\ufe0f\u20e3 i ❤👍"
    emoji = "a|👍🏻|b|👨\u200d👩\u200d👧|c|❤\ufe0f|d|1\ufe0f\u20e3|e|🇺🇸|🇬🇧|f|g|🏻|h|#\ufe0f\u20e3|i|❤|👍"
    assert tokenize(text) == emoji.split("|")  # emoji sequences stay one token
    # Thai vowel signs join the word before them or start their own; Hangul joins letters; U+202F joins.
    text = "ab\u0e31cd \u0e319 한국어a การบ้าน ab\u202fcd"
    assert tokenize(text) == ["ab\u0e31cd", "\u0e31", "9", "한국어a", "การบ้าน", "ab\u202fcd"]


def test_analyzer_is_anserinis_default_english_analyzer():
    analyze = LuceneAnalyzer()
    assert analyze("Hello World's 6.76 oz l'eau D.O.N. a.1 no.1 it'S The Running Ponies") == (
        "hello world 6.76 oz l'eau d.o.n 1 1 run poni".split()
    )
    assert analyze("world’s ＡＢＣ naïve") == ["world", "ａｂｃ", "naïv"]
    assert analyze("İSTANBUL ΣΑΣ Straße") == ["istanbul", "σασ", "straße"]  # code point by code point
    assert analyze("the and of such") == []


@pytest.mark.parametrize(
    "word, stem",
    [  # Lucene's PorterStemmer; Snowball's 'porter' gives analogi, apologi, a, credibli, incredibli
        ("analogy", "analog"), ("apologies", "apolog"), ("as", "as"), ("credibly", "credibl"),
        ("incredibly", "incred"), ("relational", "relat"), ("generalization", "gener"), ("ponies", "poni"),
        ("hopping", "hop"), ("filing", "file"), ("falling", "fall"), ("controll", "control"),
        ("rate", "rate"), ("agreed", "agre"), ("sensitiviti", "sensit"), ("adoption", "adopt"),
    ],
)  # fmt: skip
def test_porter_stemmer_is_lucenes(word, stem):
    assert porter_stem(word) == stem


def test_length_norms_are_lucenes_smallfloat_bytes():
    # (length, byte, decoded length) from org.apache.lucene.util.SmallFloat
    for length, byte, decoded in [(0, 0, 0), (23, 23, 23), (40, 40, 40), (41, 40, 40), (47, 43, 46),
                                  (48, 44, 48), (100, 57, 96), (1000, 87, 984), (123456, 143, 122904),
                                  (2**31 - 1, 255, 2013265944)]:  # fmt: skip
        assert int_to_byte4(length) == byte and byte4_to_int(byte) == decoded
    assert all(byte4_to_int(int_to_byte4(n)) <= n for n in range(5000))


def _product(asin, name, description=""):
    raw = {"asin": asin, "name": name, "category": "food", "query": "tea", "product_category": "Food › Tea",
           "full_description": description, "small_description": [], "pricing": "$1.00"}  # fmt: skip
    return clean_product(raw)


PRODUCTS = [
    _product("B0Z", "green tea"),
    _product("B0B", "black coffee"),
    _product("B0A", "green tea"),
    _product("B0D", "green green tea"),
    _product("B0E", "herbal tea " + " ".join(f"x{i}" for i in range(38))),  # 40 terms
    _product("B0F", "herbal tea " + " ".join(f"y{i}" for i in range(39))),  # 41 terms: the same norm byte
    _product("B0G", "Teas of the world's apologies, credibly", " ".join(f"w{i}" for i in range(60))),
    _product("B0H", ""),
]
# Lucene's float32 scores (IndexSearcher + BM25Similarity(0.9, 0.4)) and Anserini's order.
LUCENE = {
    "green tea": [("B0D", 0.7692514657974243), ("B0A", 0.6576588153839111), ("B0Z", 0.6576588153839111),
                  ("B0E", 0.0946161076426506), ("B0F", 0.0946161076426506), ("B0G", 0.08025415241718292)],
    "herbal tea": [("B0E", 0.6246351003646851), ("B0F", 0.6246351003646851), ("B0A", 0.13202503323554993),
                   ("B0Z", 0.13202503323554993), ("B0D", 0.13066551089286804), ("B0G", 0.08025415241718292)],
    "green green": [("B0D", 1.2771719694137573), ("B0A", 1.0512676239013672), ("B0Z", 1.0512676239013672)],
    "apology credible teas": [("B0G", 1.3742626905441284), ("B0A", 0.13202503323554993),
                              ("B0Z", 0.13202503323554993), ("B0D", 0.13066551089286804),
                              ("B0E", 0.0946161076426506), ("B0F", 0.0946161076426506)],
    "the of": [],
}  # fmt: skip


@pytest.mark.parametrize("query", list(LUCENE))
def test_scores_are_lucenes_to_the_bit_and_ties_go_by_asin(query):
    engine = BM25Search.build(PRODUCTS)
    hits, scores = engine.scores(query)
    got = {engine.asins[h]: s for h, s in zip(hits, scores)}
    assert {asin: np.float32(s) for asin, s in LUCENE[query]} == got  # equal float32 values
    assert engine.search(query) == [asin for asin, _ in LUCENE[query]]
    assert engine.search(query, k=1) == [asin for asin, _ in LUCENE[query]][:1]


def test_the_index_is_cached_and_reloaded(tmp_path):
    engine = BM25Search.build(PRODUCTS, cache_dir=tmp_path)
    again = BM25Search.build(PRODUCTS, cache_dir=tmp_path)
    assert again.key == engine.key and len(list(tmp_path.glob("lucene-bm25-*.npz"))) == 1
    for query in LUCENE:
        assert again.search(query) == engine.search(query)
        assert np.array_equal(again.scores(query)[1], engine.scores(query)[1])


@pytest.mark.skipif(pyserini_available() is not None, reason=f"pyserini backend: {pyserini_available()}")
def test_pyserini_backend_gives_the_same_results_pages(shop, tmp_path):
    products = shop.catalogue.products
    reference = PyseriniSearch.build(products, cache_dir=tmp_path)
    ours = BM25Search.build(products)
    goals = [shop.goals[i] for i in range(min(len(shop.goals), 150))]
    queries = [g["instruction_text"] for g in goals] + [g["query"] for g in goals] + list(LUCENE)
    for query in queries:
        assert ours.search(query, 50) == reference.search(query, 50), query
