"""Search: one interface, `search(query, k) -> [asin]`, and a BM25 backend with Lucene-like settings.

The original queries a pyserini (Lucene) index of one document per product:
``lower(Title + ' ' + Description + ' ' + BulletPoints[0] + ' ' + option_text)``, analysed by Anserini's
English analyzer (standard tokenizer, possessive filter, lower case, Lucene's 33 stopwords, Porter stemmer),
scored by BM25 with k1=0.9, b=0.4, returning only documents that match a query term, best first (ties in
index order). `BM25Search` does the same with bm25s ('lucene' scoring) and PyStemmer's Porter stemmer; the
index is cached on disk under a hash of the documents and the settings.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import tempfile
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

SEARCH_RETURN_N = 50
LUCENE_STOPWORDS = frozenset(
    "a an and are as at be but by for if in into is it no not of on or such that the their then there these "
    "they this to was will with".split()
)
# Unicode word runs, joined across inner apostrophes and dots ("l'eau", "6.76"): close to Lucene's
# StandardTokenizer on product text (which also splits on hyphens and slashes).
_TOKEN = re.compile(r"\w+(?:['’.]\w+)*")


@runtime_checkable
class SearchEngine(Protocol):
    def search(self, query: str, k: int = SEARCH_RETURN_N) -> list[str]:
        """ASINs of the best `k` matching products, best first."""
        ...


def product_document(product: dict) -> str:
    """The text the original indexes for a product (`convert_product_file_format.py`)."""
    option_text = ", and ".join(f"{name}: {', '.join(values)}" for name, values in product["options"].items())
    bullets = product["BulletPoints"]
    return " ".join(
        [product["Title"], product["Description"], bullets[0] if bullets else "", option_text]
    ).lower()


class LuceneLikeAnalyzer:
    """Tokenize, drop possessive 's, lower-case, remove Lucene's stopwords, Porter-stem (memoized)."""

    def __init__(self, stemmer: str | None = "porter", stopwords=LUCENE_STOPWORDS):
        self.stopwords = frozenset(stopwords)
        self.stemmer_name = stemmer
        self._stem_cache: dict[str, str] = {}
        if stemmer is None:
            self._stemmer = None
        else:
            try:
                import Stemmer  # PyStemmer
            except ImportError as e:
                raise ImportError("BM25Search's Porter stemming needs `pip install PyStemmer==3.1.0`") from e
            self._stemmer = Stemmer.Stemmer(stemmer)

    def __call__(self, text: str) -> list[str]:
        tokens = []
        for token in _TOKEN.findall(text.lower()):
            if token.endswith(("'s", "’s")):
                token = token[:-2]
            if not token or token in self.stopwords:
                continue
            stem = self._stem_cache.get(token)
            if stem is None:
                stem = self._stemmer.stemWord(token) if self._stemmer else token
                self._stem_cache[token] = stem
            tokens.append(stem)
        return tokens

    def settings(self) -> dict:
        return {"stemmer": self.stemmer_name, "stopwords": sorted(self.stopwords), "token": _TOKEN.pattern}


class BM25Search:
    """bm25s with Lucene's BM25 (k1=0.9, b=0.4 as pyserini's defaults)."""

    def __init__(self, asins: list[str], retriever, analyzer: LuceneLikeAnalyzer, key: str = ""):
        self.asins, self.retriever, self.analyzer, self.key = asins, retriever, analyzer, key
        self._num_docs = len(asins)

    @classmethod
    def build(
        cls,
        products: list[dict],
        *,
        k1: float = 0.9,
        b: float = 0.4,
        stemmer: str | None = "porter",
        cache_dir: str | Path | None = None,
    ) -> BM25Search:
        """Index `products`; with `cache_dir`, load the index saved for the same documents and settings."""
        import bm25s

        if not products:
            raise ValueError("cannot build a search index over an empty catalogue")
        analyzer = LuceneLikeAnalyzer(stemmer)
        asins = [p["asin"] for p in products]
        documents = [product_document(p) for p in products]
        h = hashlib.sha256(json.dumps({"k1": k1, "b": b, "bm25s": bm25s.__version__, **analyzer.settings()},
                                      sort_keys=True).encode())  # fmt: skip
        for asin, doc in zip(asins, documents):
            h.update(asin.encode() + b"\0" + doc.encode() + b"\0")
        key = h.hexdigest()[:20]
        index_dir = Path(cache_dir) / f"bm25s-{key}" if cache_dir is not None else None
        if index_dir is not None and (index_dir / "asins.json").is_file():
            retriever = bm25s.BM25.load(str(index_dir), load_corpus=False, mmap=False)
            return cls(json.loads((index_dir / "asins.json").read_text()), retriever, analyzer, key)

        retriever = bm25s.BM25(k1=k1, b=b, method="lucene")
        tokens = [analyzer(doc) for doc in documents]
        retriever.index(tokens, show_progress=False)
        if index_dir is not None:
            index_dir.parent.mkdir(parents=True, exist_ok=True)
            tmp = Path(tempfile.mkdtemp(dir=index_dir.parent, prefix=f".{index_dir.name}."))
            try:
                retriever.save(str(tmp), show_progress=False)
                (tmp / "asins.json").write_text(json.dumps(asins))
                if index_dir.exists():
                    shutil.rmtree(index_dir)
                os.replace(tmp, index_dir)
            except BaseException:
                shutil.rmtree(tmp, ignore_errors=True)
                raise
        return cls(asins, retriever, analyzer, key)

    def search(self, query: str, k: int = SEARCH_RETURN_N) -> list[str]:
        vocab = self.retriever.vocab_dict
        ids = [
            vocab[t] for t in self.analyzer(query) if t in vocab
        ]  # repeated terms count twice, as in Lucene
        if not ids or k <= 0:
            return []
        scores = self.retriever.get_scores_from_ids(ids)
        hits = np.flatnonzero(scores > 0)  # Lucene returns only documents matching some term
        if len(hits) > k:
            kth = np.partition(scores[hits], len(hits) - k)[len(hits) - k]
            hits = hits[scores[hits] >= kth]  # keep every document tied with the k-th
        order = np.lexsort((hits, -scores[hits]))[:k]  # best first, ties in index order
        return [self.asins[i] for i in hits[order]]
