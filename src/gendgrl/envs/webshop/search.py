"""Search: one interface, `search(query, k) -> [asin]`, and BM25 ranked exactly as the original's Lucene.

The original queries a pyserini 0.17 (Anserini 0.14.3, Lucene 8.11) index of one document per product,
``lower(Title + ' ' + Description + ' ' + BulletPoints[0] + ' ' + option_text)``, with BM25 k1=0.9, b=0.4.
`BM25Search` reproduces its results list, not just its ranking formula:

* the same analysis (`lucene.LuceneAnalyzer`: StandardTokenizer, possessives, stopwords, Lucene's Porter);
* Lucene's BM25 arithmetic in float32: idf = log(1 + (N - df + .5)/(df + .5)), weight = boost * idf with
  boost = how often the term is in the query, score = weight - weight / (1 + tf / (k1 (1 - b + b dl/avgdl))),
  where dl is the document length after the one-byte SmallFloat encoding (exact up to 40 terms, then 4
  significant bits: many documents share a length, so many scores tie); term scores summed in float64 and
  rounded to float32;
* only documents matching some term; ties broken as Anserini's searcher does, by the document id (the ASIN)
  in ascending order, not by index order.

On 5,000 generated products and WebShop's 2,197 human queries all 50 results of every query equal pyserini's
(`benchmarks/bench_webshop_ranking.py`); with ties in index order 10% would, with exact lengths 29%.

`PyseriniSearch` runs the original's engine itself (Anserini's jar from an installed pyserini, Java 11+), as
an optional backend and as the reference the tests and `benchmarks/bench_webshop_ranking.py` compare with.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import subprocess
import tempfile
from collections import Counter
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from gendgrl.envs.webshop.lucene import LUCENE_STOPWORDS, LuceneAnalyzer, byte4_to_int, int_to_byte4
from gendgrl.utils import atomic_write_bytes

__all__ = ["BM25Search", "LUCENE_STOPWORDS", "PyseriniSearch", "SEARCH_RETURN_N", "SearchEngine",
           "product_document"]  # fmt: skip

SEARCH_RETURN_N = 50
_INDEX_VERSION = 1  # bump when the saved arrays change meaning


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


def _documents_key(asins: list[str], documents: list[str], settings: dict) -> str:
    h = hashlib.sha256(json.dumps(settings, sort_keys=True).encode())
    for asin, doc in zip(asins, documents):
        h.update(asin.encode() + b"\0" + doc.encode() + b"\0")
    return h.hexdigest()[:20]


class BM25Search:
    """An in-memory inverted index scored as Lucene 8's BM25Similarity, ranked as Anserini's searcher."""

    def __init__(self, asins: list[str], terms: list[str], indptr, doc_ids, freqs, norms, *,
                 k1: float = 0.9, b: float = 0.4, key: str = ""):  # fmt: skip
        self.asins, self.key = asins, key
        self.analyzer = LuceneAnalyzer()
        self.vocab = {t: i for i, t in enumerate(terms)}
        self.indptr, self.doc_ids, self.freqs, self.norms = indptr, doc_ids, freqs, norms
        self.k1, self.b = np.float32(k1), np.float32(b)
        self._num_docs = len(asins)
        # Collection statistics count only documents with at least one term, as Lucene's.
        lengths = np.array([byte4_to_int(i) for i in range(256)], dtype=np.float32)
        self.doc_count = int(np.count_nonzero(self._lengths_exact > 0))
        avgdl = np.float32(self._sum_total_term_freq / self.doc_count) if self.doc_count else np.float32(1)
        one = np.float32(1)
        # BM25Similarity.scorer's cache, in Lucene's operation order: 1 / (k1 * ((1 - b) + b * len / avgdl)).
        self.norm_inverse = (one / (self.k1 * ((one - self.b) + self.b * lengths / avgdl))).astype(np.float32)
        # Ties break by ASIN (Anserini sorts by score, then by the 'id' field).
        self.tie_rank = np.empty(len(asins), dtype=np.int64)
        self.tie_rank[np.argsort(np.array(asins, dtype=object), kind="stable")] = np.arange(len(asins))

    # Exact lengths are needed only for the collection statistics (sumTotalTermFreq is not quantized).
    @property
    def _lengths_exact(self) -> np.ndarray:
        return np.bincount(self.doc_ids, weights=self.freqs, minlength=self._num_docs)

    @property
    def _sum_total_term_freq(self) -> int:
        return int(self.freqs.sum(dtype=np.int64))

    @classmethod
    def build(
        cls,
        products: list[dict],
        *,
        k1: float = 0.9,
        b: float = 0.4,
        cache_dir: str | Path | None = None,
    ) -> BM25Search:
        """Index `products`; with `cache_dir`, load the index saved for the same documents and settings."""
        if not products:
            raise ValueError("cannot build a search index over an empty catalogue")
        analyzer = LuceneAnalyzer()
        asins = [p["asin"] for p in products]
        documents = [product_document(p) for p in products]
        settings = {"k1": k1, "b": b, "version": _INDEX_VERSION, **analyzer.settings()}
        key = _documents_key(asins, documents, settings)
        path = Path(cache_dir) / f"lucene-bm25-{key}.npz" if cache_dir is not None else None
        if path is not None and path.is_file():
            with np.load(path, allow_pickle=False) as z:
                arrays = {name: z[name] for name in ("indptr", "doc_ids", "freqs", "norms")}
                terms = json.loads(bytes(z["terms"]).decode())
            return cls(asins, terms, **arrays, k1=k1, b=b, key=key)

        vocab: dict[str, int] = {}
        token_terms, token_docs = [], []
        norms = np.zeros(len(documents), dtype=np.uint8)
        for doc_id, doc in enumerate(documents):
            tokens = analyzer(doc)
            norms[doc_id] = int_to_byte4(len(tokens))
            token_terms.extend(vocab.setdefault(t, len(vocab)) for t in tokens)
            token_docs.append(np.full(len(tokens), doc_id, dtype=np.int64))
        # Postings sorted by term then document, with term frequencies: count (term, doc) pairs.
        pairs = np.array(token_terms, dtype=np.int64) * len(documents) + np.concatenate(token_docs)
        keys, counts = np.unique(pairs, return_counts=True)
        term_of, doc_ids = np.divmod(keys, len(documents))
        indptr = np.zeros(len(vocab) + 1, dtype=np.int64)
        indptr[1:] = np.cumsum(np.bincount(term_of, minlength=len(vocab)))
        doc_ids, freqs = doc_ids.astype(np.int32), counts.astype(np.int32)
        terms = list(vocab)
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            buffer = _npz_bytes(indptr=indptr, doc_ids=doc_ids, freqs=freqs, norms=norms,
                                terms=np.frombuffer(json.dumps(terms).encode(), dtype=np.uint8))  # fmt: skip
            atomic_write_bytes(path, buffer)
        return cls(asins, terms, indptr, doc_ids, freqs, norms, k1=k1, b=b, key=key)

    def idf(self, doc_freq: int) -> np.float32:
        """BM25Similarity.idf: computed in double, rounded to float."""
        return np.float32(math.log(1 + (self.doc_count - doc_freq + 0.5) / (doc_freq + 0.5)))

    def length_factor(self, docs: np.ndarray) -> np.ndarray:
        """1 / (k1 (1 - b + b dl / avgdl)) per document, dl decoded from its one-byte SmallFloat norm."""
        return self.norm_inverse[self.norms[docs]]

    def scores(self, query: str) -> tuple[np.ndarray, np.ndarray]:
        """(matching document indices, their float32 scores), as Lucene's BooleanQuery of TermQueries."""
        total = np.zeros(self._num_docs, dtype=np.float64)
        matched = np.zeros(self._num_docs, dtype=bool)
        for term, count in Counter(self.analyzer(query)).items():
            term_id = self.vocab.get(term)
            if term_id is None:
                continue
            lo, hi = self.indptr[term_id], self.indptr[term_id + 1]
            docs = self.doc_ids[lo:hi]
            weight = np.float32(count) * self.idf(hi - lo)  # BoostQuery(TermQuery, count)
            tf = self.freqs[lo:hi].astype(np.float32)
            term_scores = weight - weight / (np.float32(1) + tf * self.length_factor(docs))
            total[docs] += term_scores
            matched[docs] = True
        hits = np.flatnonzero(matched)
        return hits, total[hits].astype(np.float32)

    def search(self, query: str, k: int = SEARCH_RETURN_N) -> list[str]:
        if k <= 0:
            return []
        hits, scores = self.scores(query)
        order = np.lexsort((self.tie_rank[hits], -scores))[:k]  # best first, ties by ASIN
        return [self.asins[i] for i in hits[order]]


def _npz_bytes(**arrays) -> bytes:
    import io

    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


# ---------------------------------------------------------------------------------------------------------
# The original engine, where pyserini (for its Anserini jar), pyjnius and Java are installed.


def anserini_jar() -> Path:
    """Anserini's fat jar from $ANSERINI_JAR or the installed pyserini package (not imported: it is slow)."""
    from importlib.util import find_spec

    if os.environ.get("ANSERINI_JAR"):
        return Path(os.environ["ANSERINI_JAR"])
    spec = find_spec("pyserini")
    if spec is None or spec.origin is None:
        raise ImportError(
            "PyseriniSearch needs pyserini's Anserini jar: `pip install --no-deps pyserini==0.17.0 "
            "pyjnius==1.9.0` and Java 11+ (or set ANSERINI_JAR)"
        )
    jars = sorted((Path(spec.origin).parent / "resources" / "jars").glob("anserini-*-fatjar.jar"))
    if not jars:
        raise ImportError(f"no anserini-*-fatjar.jar in {Path(spec.origin).parent / 'resources' / 'jars'}")
    return jars[-1]


def pyserini_available() -> str | None:
    """None when PyseriniSearch can run here, else why not."""
    from importlib.util import find_spec

    if shutil.which("java") is None:
        return "no `java` on PATH"
    try:
        anserini_jar()
    except ImportError as e:
        return str(e)
    if find_spec("jnius") is None:
        return "pyjnius is not installed (`pip install pyjnius==1.9.0`)"
    return None


class PyseriniSearch:
    """The original's search engine: an Anserini/Lucene index and its SimpleSearcher (what pyserini's
    LuceneSearcher wraps), BM25 k1=0.9, b=0.4."""

    def __init__(self, index_dir: Path, k1: float = 0.9, b: float = 0.4, key: str = ""):
        jar = anserini_jar()
        import jnius_config

        if not jnius_config.vm_running:
            jnius_config.add_classpath(str(jar))
        from jnius import autoclass

        self.index_dir, self.key, self.jar_name = index_dir, key, jar.name
        self._searcher = autoclass("io.anserini.search.SimpleSearcher")(str(index_dir))
        self._searcher.setBM25(float(k1), float(b))

    @classmethod
    def build(cls, products: list[dict], *, cache_dir: str | Path, k1: float = 0.9, b: float = 0.4,
              threads: int = 1) -> PyseriniSearch:  # fmt: skip
        """Index `products` as the original's run_indexing.sh does (JsonCollection, raw documents)."""
        reason = pyserini_available()
        if reason is not None:
            raise ImportError(f"PyseriniSearch cannot run here: {reason}")
        asins = [p["asin"] for p in products]
        documents = [product_document(p) for p in products]
        key = _documents_key(asins, documents, {"engine": "anserini", "jar": anserini_jar().name})
        index_dir = Path(cache_dir) / f"anserini-{key}"
        if not index_dir.is_dir():  # moved into place whole, once built
            index_dir.parent.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(dir=index_dir.parent, prefix=".anserini-") as tmp:
                source = Path(tmp) / "docs"
                source.mkdir()
                with open(source / "documents.jsonl", "w", encoding="utf-8") as f:
                    for asin, doc in zip(asins, documents):
                        f.write(json.dumps({"id": asin, "contents": doc}) + "\n")
                built = Path(tmp) / "index"
                command = ["java", "-cp", str(anserini_jar()), "io.anserini.index.IndexCollection",
                           "-collection", "JsonCollection", "-generator", "DefaultLuceneDocumentGenerator",
                           "-threads", str(threads), "-input", str(source), "-index", str(built),
                           "-storePositions", "-storeDocvectors", "-storeRaw"]  # fmt: skip
                done = subprocess.run(command, capture_output=True, text=True)
                if done.returncode != 0:
                    raise RuntimeError(f"Anserini indexing failed ({done.returncode}): {done.stderr[-2000:]}")
                os.replace(built, index_dir)
        return cls(index_dir, k1, b, key)

    def search(self, query: str, k: int = SEARCH_RETURN_N) -> list[str]:
        if k <= 0:
            return []
        return [hit.docid for hit in self._searcher.search(query, k)]
