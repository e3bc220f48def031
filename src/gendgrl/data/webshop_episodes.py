"""WebShop episodes as JSONL, one episode per line, in the original record shape (WebShop / gen_dgrl).

    {"states": [str], "available_actions": [[str]], "action_idxs": [int], "actions": [str],
     "rewards": [float], "images": [...]}

* The lists are aligned: step i shows ``states[i]``, offers ``available_actions[i]`` and takes ``actions[i]``;
  the page after the purchase is not stored.
* ``action_idxs[i]`` indexes ``available_actions[i]``; it is -1 for steps whose action is not in the list
  (search steps: the original logs ``[]`` or BART queries there).
* ``available_actions`` entries are actions (``click[x]``, ``search[x]``) or bare clickable names (``x``, as
  WebShop's human demonstrations list them); ``in_click_form()`` spells them all as the environment offers
  them (``click[x]``). The index must name the action taken, compared as the environment reads actions (the
  argument lower-cased): an index that names another clickable is refused.
* ``rewards`` are per step, as the baselines' wrapper returns them (0, then 10 x reward at the purchase).
  Files
  without rewards (the human demonstrations) get them by replay: ``gendgrl.data.webshop`` replays the actions.
* ``images`` (optional) are ResNet features or 0 per step; unknown keys are kept and written back unchanged.
* ``states[0]`` is the search page; it names the goal (``process_goal``). Older files start it with
  "Amazon Shopping Game\\nInstruction:".

API (small on purpose; the web app's recorder uses it too):

    WebShopEpisode(states, available_actions, action_idxs, actions, rewards=None, images=None, extra={})
    validate_record(record, where) -> None          # raises WebShopEpisodeError naming the field and the fix
    read_episodes(path) -> list[WebShopEpisode]     # iter_episodes(path) streams them
    iter_lines(path) -> (line number, text)         # the non-blank lines, bytes that are not UTF-8 named
    parse_line(line, where) -> WebShopEpisode       # one JSONL line (validated)
    write_episodes(path, episodes)                  # atomic: readers see the old file or the whole new one
    append_episode(path, episode)                   # one line under an exclusive lock (concurrent writers)
    process_goal(state) -> str                      # the instruction as human_goals.json spells it
    as_action(entry) -> str                         # 'back to search' -> 'click[back to search]'

Round trip: ``WebShopEpisode.from_record(r).to_record() == r`` for every valid record ``r``.
"""

from __future__ import annotations

import fcntl
import json
import math
import os
import re
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gendgrl.utils import atomic_write_bytes

FIELDS = ("states", "available_actions", "action_idxs", "actions", "rewards", "images")
REQUIRED = ("states", "available_actions", "action_idxs", "actions")
SEARCH_STEP = -1  # action_idxs value for a step whose action is not in available_actions
_RECORD_HINT = (
    'each line must be one JSON object {"states": [...], "available_actions": [[...]], "action_idxs": [...], '
    '"actions": [...], "rewards": [...]} (rewards and images optional)'
)


class WebShopEpisodeError(ValueError):
    """A bad episode record or file; the message names the file, the line and the field."""


def process_goal(state: str) -> str:
    """The original's process_goal: a search page's instruction, lower-cased, quotes and price removed."""
    state = state.lower().replace('"', "").replace("'", "")
    state = state.replace("amazon shopping game\ninstruction:", "").replace("webshop\ninstruction:", "")
    state = state.replace("\n[button] search [button_]", "").strip()
    if ", and price lower than" in state:
        state = state.split(", and price lower than")[0]
    return state


_ACTION = re.compile(r"(.+)\[(.+)\]")  # the environment's parse_action


def as_action(entry: str) -> str:
    """An offered action as the environment spells it: ``click[...]`` and ``search[...]`` entries (and the
    baselines' wrapper's ``finish``) as they are, a bare clickable name ``x`` as ``click[x]``."""
    if entry == "finish" or (entry.endswith("]") and entry.startswith(("click[", "search["))):
        return entry
    return f"click[{entry}]"


# The kinds of choice step a label can be, for per-kind statistics and accuracies (BC's training log).
STEP_KINDS = ("product", "next", "prev", "back", "option", "sub_page", "buy", "other")
_BUTTON_KINDS = {"next >": "next", "< prev": "prev", "back to search": "back", "buy now": "buy",
                 "description": "sub_page", "features": "sub_page", "reviews": "sub_page",
                 "attributes": "sub_page"}  # fmt: skip
_ASIN = re.compile(r"b0[0-9a-z]{8}")  # WebShop asins: B0 and 8 more


def step_kind(action: str) -> str:
    """What kind of choice `action` is: a product (`click[item - <title>]` or an asin), a page button,
    an option value (any other click: on item pages the only other clickables), or 'other' (`finish`)."""
    name, arg = _reads_as(action)
    if name != "click" or arg is None:
        return "other"
    if arg.startswith("item - ") or _ASIN.fullmatch(arg):
        return "product"
    return _BUTTON_KINDS.get(arg, "option")


def _reads_as(action: str) -> tuple[str, str | None]:
    """What the environment does with `action`: its name and its argument, lower-cased as it reads it."""
    m = _ACTION.match(action)
    return (action, None) if m is None else (m.group(1), m.group(2).lower())


def _json_type(value: Any) -> str:
    names = {
        type(None): "null",
        bool: "boolean",
        str: "string",
        dict: "object",
        int: "number",
        float: "number",
    }
    return names.get(type(value), type(value).__name__)


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def validate_record(record: Any, where: str = "<episode>") -> None:
    """Raise WebShopEpisodeError if `record` is not a well-formed episode (checked field by field)."""
    if not isinstance(record, dict):
        raise WebShopEpisodeError(f"{where}: got a JSON {type(record).__name__}; {_RECORD_HINT}")
    missing = [k for k in REQUIRED if k not in record]
    if missing:
        raise WebShopEpisodeError(f"{where}: missing {', '.join(missing)}; {_RECORD_HINT}")
    states = record["states"]
    if not isinstance(states, list) or not states or not all(isinstance(s, str) for s in states):
        raise WebShopEpisodeError(f"{where}: 'states' must be a non-empty list of strings")
    n = len(states)
    for key in FIELDS[1:]:
        value = record.get(key)
        if value is None and key not in REQUIRED:
            continue  # rewards / images: null or absent = not recorded
        if not isinstance(value, list):  # e.g. null or a string where a list belongs
            raise WebShopEpisodeError(
                f"{where}: {key!r} must be a list with one entry per step, got a JSON "
                f"{_json_type(value)}; {_RECORD_HINT}"
            )
        if len(value) != n:
            raise WebShopEpisodeError(
                f"{where}: {key!r} has {len(value)} entries but 'states' has {n}; the lists must be aligned "
                "(one entry per step, the page after the purchase not stored)"
            )
    for i, (acts, idx, action) in enumerate(
        zip(record["available_actions"], record["action_idxs"], record["actions"])
    ):
        if not isinstance(acts, list) or not all(isinstance(a, str) for a in acts):
            raise WebShopEpisodeError(f"{where}: available_actions[{i}] must be a list of strings")
        if not isinstance(action, str):
            raise WebShopEpisodeError(f"{where}: actions[{i}] must be a string, got {action!r}")
        if isinstance(idx, bool) or not isinstance(idx, int) or not -1 <= idx < len(acts):
            raise WebShopEpisodeError(
                f"{where}: action_idxs[{i}]={idx!r} must be -1 (a search step) or an index into "
                f"available_actions[{i}], which has {len(acts)} actions"
            )
        if idx >= 0 and _reads_as(as_action(acts[idx])) != _reads_as(action):
            raise WebShopEpisodeError(
                f"{where}: step {i}: actions[{i}]={action!r} but available_actions[{i}][{idx}]="
                f"{acts[idx]!r}; action_idxs must point at the action taken"
            )
    rewards = record.get("rewards")
    if rewards is not None:
        bad = next((i for i, r in enumerate(rewards) if not _is_number(r)), None)
        if bad is not None:
            raise WebShopEpisodeError(f"{where}: rewards[{bad}]={rewards[bad]!r} is not a finite number")


@dataclass
class WebShopEpisode:
    states: list[str]
    available_actions: list[list[str]]
    action_idxs: list[int]
    actions: list[str]
    rewards: list[float] | None = None  # None: the file had none (replay to get them)
    images: list | None = None
    extra: dict[str, Any] = field(default_factory=dict)  # keys this format does not know, kept as they were

    def __post_init__(self):
        validate_record(self.to_record())

    def __len__(self) -> int:
        return len(self.states)

    @classmethod
    def from_record(cls, record: dict, where: str = "<episode>") -> WebShopEpisode:
        validate_record(record, where)
        known = {k: record.get(k) for k in FIELDS}
        extra = {k: v for k, v in record.items() if k not in FIELDS}
        episode = cls.__new__(cls)  # already validated
        for k, v in known.items():
            setattr(episode, k, v)
        episode.extra = extra
        episode._absent = [k for k in ("rewards", "images") if k not in record]  # null vs missing, kept
        return episode

    def to_record(self) -> dict:
        record = {k: getattr(self, k) for k in REQUIRED}
        absent = getattr(self, "_absent", [k for k in ("rewards", "images") if getattr(self, k) is None])
        for k in ("rewards", "images"):
            if k not in absent:
                record[k] = getattr(self, k)
        record.update(self.extra)
        return record

    def to_json(self) -> str:
        return json.dumps(self.to_record(), ensure_ascii=False, allow_nan=False)

    @property
    def instruction(self) -> str:
        """The goal as human_goals.json spells it (the key that maps an episode to its goal index)."""
        return process_goal(self.states[0])

    @property
    def total_reward(self) -> float | None:
        return None if self.rewards is None else float(sum(self.rewards))

    def choice_steps(self) -> list[int]:
        """Steps whose action is in the offered list (action_idxs >= 0): what the choice models train on."""
        return [i for i, idx in enumerate(self.action_idxs) if idx >= 0]

    def in_click_form(self) -> WebShopEpisode:
        """This episode with every offered action spelled as the environment offers it (`as_action`): bare
        clickable names become ``click[...]``, so training and rollouts score the same strings."""
        offered = [[as_action(a) for a in acts] for acts in self.available_actions]
        if offered == self.available_actions:
            return self
        return WebShopEpisode.from_record({**self.to_record(), "available_actions": offered})

    def with_rewards(self, rewards: list[float]) -> WebShopEpisode:
        record = {**self.to_record(), "rewards": [float(r) for r in rewards]}
        return WebShopEpisode.from_record(record)


def parse_line(line: str, where: str = "<line>") -> WebShopEpisode:
    """One JSONL line -> an episode; `where` ("file:line") prefixes the error message."""
    try:
        record = json.loads(line)
    except json.JSONDecodeError as exc:
        # A last line without its newline is what a writer killed mid-line leaves.
        torn = "" if line.endswith("\n") else " (the file's last line is incomplete: delete it)"
        raise WebShopEpisodeError(
            f"{where}: not valid JSON ({exc.msg} at column {exc.colno}){torn}; {_RECORD_HINT}"
        ) from None
    except RecursionError:  # json's decoder recurses once per nesting level
        raise WebShopEpisodeError(
            f"{where}: JSON nested too deeply to be an episode; {_RECORD_HINT}"
        ) from None
    return WebShopEpisode.from_record(record, where)


def decode_line(raw: bytes, where: str) -> str:
    """One line's bytes as UTF-8; a byte that is not (a binary file, a Latin-1 export) is named, not a
    traceback."""
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise WebShopEpisodeError(
            f"{where}: byte {raw[exc.start]:#04x} at column {exc.start + 1} is not UTF-8 (a binary file, or "
            "text saved in another encoding: re-save it as UTF-8)"
        ) from None


def iter_lines(path: str | os.PathLike) -> Iterator[tuple[int, str]]:
    """(line number, text) of a JSONL file's non-blank lines, decoded line by line (`decode_line`); a UTF-8
    byte-order mark at the start (Windows editors write one) is dropped."""
    path = Path(path)
    if path.is_dir():
        raise WebShopEpisodeError(
            f"{path} is a folder; a WebShop dataset is one .jsonl file, one episode a line"
            + (
                f" (this looks like a converted store: use {path / 'episodes.jsonl'})"
                if (path / "episodes.jsonl").is_file()
                else ""
            )  # fmt: skip
        )
    if not path.is_file():
        raise WebShopEpisodeError(
            f"{path}: no such file (a WebShop dataset is a .jsonl file, one episode a line)"
        )
    with path.open("rb") as f:
        for number, raw in enumerate(f, start=1):
            line = decode_line(raw, f"{path}:{number}")
            if number == 1:
                line = line.removeprefix("\ufeff")
            if line.strip():
                yield number, line


def iter_episodes(path: str | os.PathLike) -> Iterator[WebShopEpisode]:
    """Stream a JSONL file's episodes; blank lines are skipped; a bad line raises, naming path:line."""
    for number, line in iter_lines(path):
        yield parse_line(line, f"{path}:{number}")


def read_episodes(path: str | os.PathLike) -> list[WebShopEpisode]:
    return list(iter_episodes(path))


def write_episodes(path: str | os.PathLike, episodes: Iterable[WebShopEpisode]) -> int:
    """Write all `episodes` to `path` atomically; returns how many."""
    lines = [e.to_json() for e in episodes]
    atomic_write_bytes(path, "".join(line + "\n" for line in lines).encode("utf-8"))
    return len(lines)


def append_episode(path: str | os.PathLike, episode: WebShopEpisode) -> None:
    """Append one episode as one line, under an exclusive flock on the file.

    Concurrent appenders (processes or threads with their own open) never interleave: each takes the lock,
    writes its whole line and fsyncs before releasing. A write that fails part-way (a full disk) is cut back
    off, so the file is as it was. A torn last line left by a writer killed mid-line is closed with a newline
    first, so it stays one (reported) bad line instead of corrupting this record.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = (episode.to_json() + "\n").encode("utf-8")
    fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_APPEND, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        try:
            size = os.fstat(fd).st_size
            if size and os.pread(fd, 1, size - 1) != b"\n":
                data = b"\n" + data
            try:
                view = memoryview(data)
                while view:
                    view = view[os.write(fd, view) :]
                os.fsync(fd)
            except BaseException:  # a full disk or a signal mid-line: leave the file as it was
                os.ftruncate(fd, size)
                raise
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)
