"""Lucene 8.11's text analysis and length norms, in Python, as the original's pyserini 0.17 index uses them.

The original indexes products with Anserini 0.14.3 (Lucene 8.11.0) and its DefaultEnglishAnalyzer:
StandardTokenizer (Unicode word boundaries, UAX #29) -> EnglishPossessiveFilter -> LowerCaseFilter ->
StopFilter (Lucene's 33 English stopwords) -> PorterStemFilter. Ranking equality needs each step exact:

* `tokenize`: the StandardTokenizer's rules (UAX #29 word boundaries) over Lucene's own per-code-point
  classes (`_lucene_wordbreak`, measured from Lucene). Checked against Lucene on the generated catalogue,
  WebShop's 12k human instructions and 2k queries, random ASCII and every code point between letters and
  digits, and emoji sequences (skin tones, ZWJ, flags, keycaps). Not reproduced: the Hebrew quote rules
  and odd mixes of marks, joiners and emoji (2% of random strings built from such characters differ).
* `porter_stem`: Lucene's PorterStemmer (Porter's reference code, with its 'bli'->'ble' and 'logi'->'log'
  departures from the paper, and words of 1-2 letters left alone). Snowball's 'porter' differs on
  ~0.2% of English words ('apology', 'credibly', 'as').
* `int_to_byte4` / `byte4_to_int`: SmallFloat, the one-byte document length BM25 scores with.
"""

from __future__ import annotations

import re
import unicodedata
from bisect import bisect_right

from gendgrl.envs.webshop._lucene_wordbreak import RANGES

LUCENE_STOPWORDS = frozenset(
    "a an and are as at be but by for if in into is it no not of on or such that the their then there these "
    "they this to was will with".split()
)
MAX_TOKEN_LENGTH = 255  # StandardTokenizer splits longer tokens

# ---------------------------------------------------------------------------------------------------------
# StandardTokenizer (UAX #29 word boundaries as Lucene's JFlex grammar implements them).

# ASCII fast path: letters/digits/underscore runs, joined across ':' '.' "'" between letters and across
# ',' ';' '.' "'" between digits (WB6/7, WB11/12); underscores join anything (WB13a/b).
_ASCII_TOKEN = re.compile(r"(?:[A-Za-z0-9_]|(?<=[A-Za-z])[:.'](?=[A-Za-z])|(?<=[0-9])[,;.'](?=[0-9]))+")
_HAS_ALNUM = re.compile(r"[A-Za-z0-9]")

# Word-break classes for the general path, per code point as Lucene's own tables have them.
(AL, NUM, KATA, IDEO, SEA, EXT_NUM_LET, MID_LETTER, MID_NUM, MID_NUM_LET, EXTEND, SEA_MARK,
 OTHER) = range(12)  # fmt: skip
_CLASS_OF_LETTER = {"A": AL, "N": NUM, "K": KATA, "I": IDEO, "S": SEA, "U": EXT_NUM_LET, "L": MID_LETTER,
                    "C": MID_NUM, "M": MID_NUM_LET, "E": EXTEND}  # fmt: skip


def _load_ranges() -> tuple[list[int], list[int], list[int]]:
    starts, ends, classes = [], [], []
    for item in "".join(RANGES).split():
        span, letter = item[:-1], item[-1]
        lo, _, hi = span.partition("-")
        starts.append(int(lo, 16))
        ends.append(int(hi or lo, 16))
        classes.append(_CLASS_OF_LETTER[letter])
    return starts, ends, classes


_STARTS, _ENDS, _RANGE_CLASSES = _load_ranges()


def _char_class(c: str) -> int:
    cp = ord(c)
    i = bisect_right(_STARTS, cp) - 1
    k = _RANGE_CLASSES[i] if i >= 0 and cp <= _ENDS[i] else OTHER
    # Thai, Lao, Myanmar, Khmer... vowel signs: part of the word before them, else a south-east Asian run.
    if k in (AL, SEA) and unicodedata.category(c) in ("Mn", "Mc"):
        return SEA_MARK
    return k


_CLASS_CACHE: dict[str, int] = {}


def _classes(text: str) -> list[int]:
    out = []
    for c in text:
        k = _CLASS_CACHE.get(c)
        if k is None:
            k = _CLASS_CACHE[c] = _char_class(c)
        out.append(k)
    return out


_JOINS_RIGHT = {  # which classes may follow directly inside one token (WB5, WB8-10, WB13, WB13a/b)
    AL: {AL, NUM, EXT_NUM_LET},
    NUM: {AL, NUM, EXT_NUM_LET},
    KATA: {KATA, EXT_NUM_LET},
    EXT_NUM_LET: {AL, NUM, KATA, EXT_NUM_LET},
    SEA: {SEA},
}
_MIDS = {AL: (MID_LETTER, MID_NUM_LET), NUM: (MID_NUM, MID_NUM_LET)}  # WB6/7, WB11/12
_WORD_CLASSES = frozenset((AL, NUM, KATA, SEA))


_ZWJ = "\u200d"


def _is_emoji(chars: str) -> bool:  # a symbol Lucene makes a token of (ideographs are letters)
    return _char_class(chars[0]) == IDEO and unicodedata.category(chars[0])[0] == "S"


def _is_skin_tone(chars: str) -> bool:
    return 0x1F3FB <= ord(chars[0]) <= 0x1F3FF


def _is_regional(chars: str) -> bool:
    return 0x1F1E6 <= ord(chars[0]) <= 0x1F1FF


def _tokenize_unicode(text: str) -> list[str]:
    classes = _classes(text)
    # WB4: marks and format characters belong to the character before them.
    chars, kinds = [], []
    for c, k in zip(text, classes):
        if k == SEA_MARK:
            if chars and kinds[-1] in _WORD_CLASSES | {EXT_NUM_LET, IDEO}:
                chars[-1] += c
                continue
            k = SEA
        if k == EXTEND and chars:
            chars[-1] += c
        elif k != EXTEND:
            chars.append(c)
            kinds.append(k)
    tokens, i, n = [], 0, len(kinds)
    while i < n:
        k = kinds[i]
        if k == IDEO:  # one ideograph, or one emoji sequence (skin tone, ZWJ joins)
            token, i = chars[i], i + 1
            if _is_emoji(token):
                while i < n and ((_is_skin_tone(chars[i]) and not _is_skin_tone(token[-1]))
                                 or (token.endswith(_ZWJ) and _is_emoji(chars[i]))):  # fmt: skip
                    token, i = token + chars[i], i + 1
            tokens.append(token)
            continue
        if k not in _JOINS_RIGHT:
            if _is_regional(chars[i]) and i + 1 < n and _is_regional(chars[i + 1]):  # a flag
                tokens.append(chars[i] + chars[i + 1])
                i += 2
            else:
                if chars[i][0] in "#*" and chars[i].endswith("\u20e3"):  # keycap #, *
                    tokens.append(chars[i])
                i += 1
            continue
        j = i + 1
        while j < n:
            prev, cur = kinds[j - 1], kinds[j]
            if cur in _JOINS_RIGHT.get(prev, ()):
                j += 1
            elif cur in _MIDS.get(prev, ()) and j + 1 < n and kinds[j + 1] == prev:
                j += 2
            else:
                break
        if any(kinds[m] in _WORD_CLASSES for m in range(i, j)):  # underscores alone are no token
            tokens.append("".join(chars[i:j]))
        i = j
    return tokens


def _tokenize_ascii(text: str) -> list[str]:
    tokens = _ASCII_TOKEN.findall(text)
    if "_" in text:  # underscores alone are no token
        tokens = [t for t in tokens if _HAS_ALNUM.search(t)]
    return tokens


def tokenize(text: str) -> list[str]:
    """Lucene 8.11 StandardTokenizer's tokens of `text` (case kept)."""
    if text.isascii():
        tokens = _tokenize_ascii(text)
    else:  # a space always breaks words: the ASCII pieces can still take the fast path
        tokens = []
        for piece in text.split(" "):
            tokens.extend(_tokenize_ascii(piece) if piece.isascii() else _tokenize_unicode(piece))
    if tokens and max(map(len, tokens)) > MAX_TOKEN_LENGTH:
        tokens = [t[i : i + MAX_TOKEN_LENGTH] for t in tokens for i in range(0, len(t), MAX_TOKEN_LENGTH)]
    return tokens


# ---------------------------------------------------------------------------------------------------------
# Lucene's PorterStemmer (org.apache.lucene.analysis.en.PorterStemmer), step for step.


class _Porter:
    __slots__ = ("b", "k", "j")

    def cons(self, i: int) -> bool:
        c = self.b[i]
        if c in "aeiou":
            return False
        if c == "y":
            return i == 0 or not self.cons(i - 1)
        return True

    def m(self) -> int:
        """The number of consonant-vowel sequences in b[0..j]."""
        n, i, j = 0, 0, self.j
        while True:
            if i > j:
                return n
            if not self.cons(i):
                break
            i += 1
        i += 1
        while True:
            while True:
                if i > j:
                    return n
                if self.cons(i):
                    break
                i += 1
            i += 1
            n += 1
            while True:
                if i > j:
                    return n
                if not self.cons(i):
                    break
                i += 1
            i += 1

    def vowel_in_stem(self) -> bool:
        return any(not self.cons(i) for i in range(self.j + 1))

    def double_c(self, j: int) -> bool:
        return j >= 1 and self.b[j] == self.b[j - 1] and self.cons(j)

    def cvc(self, i: int) -> bool:
        if i < 2 or not self.cons(i) or self.cons(i - 1) or not self.cons(i - 2):
            return False
        return self.b[i] not in "wxy"

    def ends(self, s: str) -> bool:
        size = len(s)
        if size > self.k + 1 or "".join(self.b[self.k - size + 1 : self.k + 1]) != s:
            return False
        self.j = self.k - size
        return True

    def set_to(self, s: str) -> None:
        del self.b[self.j + 1 :]
        self.b.extend(s)
        self.k = self.j + len(s)

    def r(self, s: str) -> None:
        if self.m() > 0:
            self.set_to(s)

    def step1(self) -> None:  # plurals, -ed, -ing
        b = self.b
        if b[self.k] == "s":
            if self.ends("sses"):
                self.k -= 2
            elif self.ends("ies"):
                self.set_to("i")
            elif b[self.k - 1] != "s":
                self.k -= 1
            del b[self.k + 1 :]
        if self.ends("eed"):
            if self.m() > 0:
                self.k -= 1
        elif (self.ends("ed") or self.ends("ing")) and self.vowel_in_stem():
            self.k = self.j
            del b[self.k + 1 :]
            if self.ends("at"):
                self.set_to("ate")
            elif self.ends("bl"):
                self.set_to("ble")
            elif self.ends("iz"):
                self.set_to("ize")
            elif self.double_c(self.k):
                if b[self.k - 1] not in "lsz":
                    self.k -= 1
            elif self.m() == 1 and self.cvc(self.k):
                self.set_to("e")
        del b[self.k + 1 :]

    def step2(self) -> None:  # y -> i when there is another vowel
        if self.ends("y") and self.vowel_in_stem():
            self.b[self.k] = "i"

    def _replace_first(self, table) -> None:
        for suffix, replacement in table:
            if self.ends(suffix):
                self.r(replacement)
                return

    def step3(self) -> None:  # double suffixes
        if self.k == 0:
            return
        self._replace_first(_STEP3.get(self.b[self.k - 1], ()))

    def step4(self) -> None:  # -ic-, -full, -ness
        self._replace_first(_STEP4.get(self.b[self.k], ()))

    def step5(self) -> None:  # -ant, -ence, ... when m > 1
        if self.k == 0:
            return
        for suffix in _STEP5.get(self.b[self.k - 1], ()):
            if self.ends(suffix):
                if suffix == "ion" and not (self.j >= 0 and self.b[self.j] in "st"):
                    continue
                break
        else:
            return
        if self.m() > 1:
            self.k = self.j
            del self.b[self.k + 1 :]

    def step6(self) -> None:  # final -e, -ll
        self.j = self.k
        if self.b[self.k] == "e":
            a = self.m()
            if a > 1 or (a == 1 and not self.cvc(self.k - 1)):
                self.k -= 1  # b keeps the 'e': m() below still reads up to j, as Lucene's does
        if self.b[self.k] == "l" and self.double_c(self.k) and self.m() > 1:
            self.k -= 1

    def stem(self, word: str) -> str:
        if len(word) < 3:
            return word
        self.b, self.k, self.j = list(word), len(word) - 1, 0
        for step in (self.step1, self.step2, self.step3, self.step4, self.step5, self.step6):
            step()
            del self.b[self.k + 1 :]
        return "".join(self.b)


_STEP3 = {
    "a": (("ational", "ate"), ("tional", "tion")),
    "c": (("enci", "ence"), ("anci", "ance")),
    "e": (("izer", "ize"),),
    "l": (("bli", "ble"), ("alli", "al"), ("entli", "ent"), ("eli", "e"), ("ousli", "ous")),
    "o": (("ization", "ize"), ("ation", "ate"), ("ator", "ate")),
    "s": (("alism", "al"), ("iveness", "ive"), ("fulness", "ful"), ("ousness", "ous")),
    "t": (("aliti", "al"), ("iviti", "ive"), ("biliti", "ble")),
    "g": (("logi", "log"),),
}
_STEP4 = {
    "e": (("icate", "ic"), ("ative", ""), ("alize", "al")),
    "i": (("iciti", "ic"),),
    "l": (("ical", "ic"), ("ful", "")),
    "s": (("ness", ""),),
}
_STEP5 = {
    "a": ("al",), "c": ("ance", "ence"), "e": ("er",), "i": ("ic",), "l": ("able", "ible"),
    "n": ("ant", "ement", "ment", "ent"), "o": ("ion", "ou"), "s": ("ism",), "t": ("ate", "iti"),
    "u": ("ous",), "v": ("ive",), "z": ("ize",),
}  # fmt: skip
_PORTER = _Porter()


def porter_stem(word: str) -> str:
    """Lucene's PorterStemmer on one (lower-cased) token."""
    return _PORTER.stem(word)


# ---------------------------------------------------------------------------------------------------------
# The analyzer.


class LuceneAnalyzer:
    """Anserini's DefaultEnglishAnalyzer: tokenize, drop a trailing 's, lower-case, stopwords, Porter."""

    max_cache = 1_000_000

    def __init__(self, stopwords=LUCENE_STOPWORDS, stem: bool = True):
        self.stopwords, self.stem = frozenset(stopwords), stem
        self._terms: dict[str, str] = {}  # token -> its term ('' for a stopword); product text repeats a lot

    def term(self, token: str) -> str:
        """The indexed term of one token, '' if the stop filter drops it."""
        if len(token) >= 2 and token[-2] in "'\u2019\uff07" and token[-1] in "sS":  # possessive filter
            token = token[:-2]
        # LowerCaseFilter maps code point by code point (no final sigma, 'İ' -> 'i'), unlike str.lower.
        token = token.lower() if token.isascii() else "".join(c.lower()[0] for c in token)
        if token in self.stopwords:
            return ""
        return porter_stem(token) if self.stem else token

    def __call__(self, text: str) -> list[str]:
        cache, terms = self._terms, []
        for token in tokenize(text):
            term = cache.get(token)
            if term is None:
                if len(cache) >= self.max_cache:
                    cache.clear()
                term = cache[token] = self.term(token)
            if term:
                terms.append(term)
        return terms

    def settings(self) -> dict:
        return {"analyzer": "lucene-8.11-english-v1", "stopwords": sorted(self.stopwords), "stem": self.stem}


# ---------------------------------------------------------------------------------------------------------
# SmallFloat: document lengths in one byte (exact up to 40 terms, then 4 significant bits).

_MAX_INT4 = 231  # SmallFloat.longToInt4(Integer.MAX_VALUE)
_NUM_FREE_VALUES = 255 - _MAX_INT4


def _long_to_int4(i: int) -> int:
    num_bits = i.bit_length()
    if num_bits < 4:
        return i
    shift = num_bits - 4
    return ((i >> shift) & 0x07) | ((shift + 1) << 3)


def _int4_to_long(i: int) -> int:
    bits, shift = i & 0x07, (i >> 3) - 1
    return bits if shift == -1 else (bits | 0x08) << shift


def int_to_byte4(length: int) -> int:
    """SmallFloat.intToByte4, as an unsigned byte."""
    if length < _NUM_FREE_VALUES:
        return length
    return _NUM_FREE_VALUES + _long_to_int4(length - _NUM_FREE_VALUES)


def byte4_to_int(byte: int) -> int:
    """SmallFloat.byte4ToInt of an unsigned byte: the length BM25 sees."""
    if byte < _NUM_FREE_VALUES:
        return byte
    return _NUM_FREE_VALUES + _int4_to_long(byte - _NUM_FREE_VALUES)
