"""Search queries for the search page: what the paper's agents type before the choice task starts.

The paper (after WebShop) generates the query with a BART model fine-tuned on human queries and keeps the
first
of 5 beams; the choice models never learn it. Here a query comes from one of:

    instruction   the instruction itself, lower-cased (what test.py does with --bart 0)
    rule          a rule-based rewrite: lead phrases, the price clause and stopwords dropped, at most 10 words
    lookup        a table instruction -> [queries] in goal_query_map.json's format (first query used; falls
                  back to the rule for instructions it lacks)
    seq2seq       a local seq2seq checkpoint (e.g. the WebShop BART `checkpoint-800`), beam search, first beam

    make_query_fn("rule")(instruction) -> "easy carry bluetooth speaker"

`process_goal` (gendgrl.data.webshop_episodes) is applied first, as in the original, so quotes, case and the
price clause never reach the query.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from pathlib import Path

from gendgrl.data.webshop_episodes import process_goal

QUERY_SOURCES = ("instruction", "rule", "lookup", "seq2seq")
MAX_QUERY_WORDS = 10
_LEADS = re.compile(
    r"^(?:(?:hi|hello|hey|please|ok|so)[,!. ]+)*"
    r"(?:i\s*(?:am|m)\s+(?:looking|searching|shopping)\s+for|im\s+(?:looking|searching)\s+for|"
    r"i\s+(?:would|d)\s+like(?:\s+to\s+(?:buy|get|have|find|purchase))?|id\s+like(?:\s+to\s+(?:buy|get|find))?|"
    r"i\s+(?:want|need|wish)(?:\s+to\s+(?:buy|get|find|purchase|have))?|"
    r"(?:can|could)\s+you\s+(?:please\s+)?(?:find|get|help\s+me\s+find)(?:\s+me)?|"
    r"(?:please\s+)?(?:find|get|buy|show)\s+me|help\s+me\s+find|looking\s+for|searching\s+for|"
    r"i\s+am\s+in\s+need\s+of|in\s+need\s+of)\s+"
)
_STOPWORDS = frozenset(
    "a an the some that is are it its which who with and in of for to be should has have having this one "
    "me my i am also very really please would like want need can could you find get buy looking".split()
)


def rule_query(instruction: str) -> str:
    """Drop the opener, the price clause, punctuation and stopwords; keep at most 10 words, in order."""
    text = process_goal(instruction)
    text = _LEADS.sub("", text)
    words = [w for w in re.findall(r"[a-z0-9][a-z0-9.\-/&]*", text) if w not in _STOPWORDS]
    return " ".join(words[:MAX_QUERY_WORDS]) or process_goal(instruction)


def load_query_map(path: str | Path) -> dict[str, list[str]]:
    """goal_query_map.json: {instruction: [query, ...]}; keys are normalized with process_goal."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(
            f"query table {path} not found; give env.query.table a goal_query_map.json path"
        )
    shape = "a JSON object instruction -> list of query strings (goal_query_map.json)"
    try:
        table = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path} is not valid JSON ({exc}); expected {shape}") from None
    if not isinstance(table, dict) or not all(isinstance(v, list) for v in table.values()):
        raise ValueError(f"{path}: expected {shape}")
    bad = next((k for k, v in table.items() if not all(isinstance(q, str) for q in v)), None)
    if bad is not None:  # str(None) would become the query "None"
        raise ValueError(f"{path}: the queries of {bad[:80]!r} are not all strings; expected {shape}")
    return {process_goal(k): [q for q in v if q.strip()] for k, v in table.items()}


class Seq2SeqQueries:
    """A local seq2seq checkpoint (BART, T5) with its tokenizer; never downloads (local_files_only)."""

    def __init__(self, path: str | Path, tokenizer: str | Path | None = None, num_beams: int = 5):
        from transformers import AutoModelForSeq2SeqLM, AutoTokenizer

        path = Path(path)
        if not path.is_dir():
            raise FileNotFoundError(f"seq2seq checkpoint {path} is not a folder (config.json + weights)")
        self.tokenizer = AutoTokenizer.from_pretrained(str(tokenizer or path), local_files_only=True)
        self.model = AutoModelForSeq2SeqLM.from_pretrained(str(path), local_files_only=True).eval()
        self.num_beams = num_beams

    def __call__(self, instruction: str) -> str:
        import torch

        inputs = self.tokenizer([process_goal(instruction)], return_tensors="pt", truncation=True)
        with torch.no_grad():
            out = self.model.generate(**inputs, num_beams=self.num_beams, num_return_sequences=self.num_beams,
                                      max_length=512, early_stopping=True)  # fmt: skip
        return self.tokenizer.decode(out[0], skip_special_tokens=True).strip()


def make_query_fn(
    source: str = "rule",
    table: str | Path | dict | None = None,
    checkpoint: str | Path | None = None,
    tokenizer: str | Path | None = None,
) -> Callable[[str], str]:
    """instruction -> query, by `source` (one of QUERY_SOURCES)."""
    if source == "instruction":
        return lambda instruction: instruction.lower()
    if source == "rule":
        return rule_query
    if source == "lookup":
        if table is None:
            raise ValueError(
                "query source 'lookup' needs a table: set env.query.table to a goal_query_map.json"
            )
        queries = table if isinstance(table, dict) else load_query_map(table)

        def lookup(instruction: str) -> str:
            found = queries.get(process_goal(instruction))
            return found[0] if found else rule_query(instruction)

        return lookup
    if source == "seq2seq":
        if checkpoint is None:
            raise ValueError("query source 'seq2seq' needs env.query.checkpoint (a local BART/T5 folder)")
        return Seq2SeqQueries(checkpoint, tokenizer)
    raise ValueError(f"unknown query source {source!r}; choose one of {', '.join(QUERY_SOURCES)}")


def generated_query_map(goals: list[dict]) -> dict[str, list[str]]:
    """A goal_query_map-style table for a catalogue without human queries: each goal's product query, with
    and without its first attribute (the queries WebShop's wrapper offers when it has no query file)."""
    table: dict[str, list[str]] = {}
    for goal in goals:
        key = process_goal(goal["instruction_text"])
        attrs = goal.get("attributes") or []
        table.setdefault(key, [f"{attrs[0]} {goal['query']}" if attrs else goal["query"], goal["query"]])
    return table
