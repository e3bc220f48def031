"""Where a dataset comes from: a dataset config (conf/dataset/*.yaml) resolved to an episode store.

The DataModules (`gendgrl.data.modules`, `gendgrl.data.webshop_module`) only open stores. What makes a missing
store is decided here, above the data layer and the collectors, once for every kind of dataset:

* a release folder of episode files (`raw_dir`, from `gendgrl-download`), converted into the store;
* a Procgen collection recipe (`dataset.collect`): `collect.py` run from a behaviour policy, then converted;
* a synthetic dataset (`dataset.synthetic`), generated, and rebuilt when its recipe changes;
* a WebShop JSONL file (`raw_file`), written first by a recipe (`dataset.generate`) when it is missing.

`check_available` says what is missing before any work (train.py calls it at start-up); `prepare` makes the
store under its lock, since every job of a sweep may ask at once: one builds, the others wait and then open
what it published. conf/dataset's `_target_`s are `procgen_data` and `webshop_data`: each builds the source
and hands it to its DataModule.
"""

from __future__ import annotations

import json
import logging
import shutil
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gendgrl.data import store as store_lib
from gendgrl.data.convert import convert_episodes
from gendgrl.data.episodes import EPISODE_SUFFIXES
from gendgrl.data.locking import store_lock
from gendgrl.data.modules import DatasetNotFoundError, OfflineDataModule, missing_store
from gendgrl.data.synthetic import write_synthetic_episodes
from gendgrl.data.webshop import WebShopStoreError, convert_webshop, is_webshop_store
from gendgrl.data.webshop_episodes import WebShopEpisodeError
from gendgrl.data.webshop_module import WebShopDataModule
from gendgrl.online.webshop_collect import RecipeError, run_recipe
from gendgrl.utils import atomic_write_json

log = logging.getLogger(__name__)


def procgen_data(
    name: str,
    store_dir: str,
    raw_dir: str | None = None,
    fetch_hint: str = "",
    skip_bad: bool = False,
    synthetic: dict[str, Any] | None = None,
    collect: dict[str, Any] | None = None,
    **options: Any,
) -> OfflineDataModule:
    """A Procgen dataset config (conf/dataset/_procgen.yaml) as a DataModule over the store it resolves to."""
    source = ProcgenSource(
        name=name,
        store_dir=Path(store_dir),
        raw_dir=Path(raw_dir) if raw_dir else None,
        fetch_hint=fetch_hint,
        skip_bad=skip_bad,
        synthetic=dict(synthetic) if synthetic else None,  # generated on first use, for smoke runs and tests
        collect=dict(collect) if collect else None,  # collected on first use from a behaviour policy
    )
    return OfflineDataModule(name, store_dir, source=source, **options)


def webshop_data(
    name: str,
    store_dir: str,
    env: dict,
    raw_file: str | None = None,
    generate: dict | None = None,
    skip_bad: bool = False,
    fetch_hint: str = "",
    **options: Any,
) -> WebShopDataModule:
    """A WebShop dataset config (conf/dataset/_webshop.yaml) as a DataModule over the store it resolves to."""
    source = WebShopSource(
        name=name,
        store_dir=Path(store_dir),
        env_cfg=dict(env),
        raw_file=Path(raw_file) if raw_file else None,
        generate=dict(generate) if generate else None,
        skip_bad=skip_bad,
        fetch_hint=fetch_hint,
    )
    return WebShopDataModule(name, store_dir, env, source=source, **options)


def _first_use(store_dir: Path, build: Callable[[], None]) -> None:
    """`build` under the store's lock (it checks again there: another process may have built it meanwhile)."""
    try:
        store_dir.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:  # a file in the way, no permission
        raise store_lib.StoreError(
            f"cannot create the store {store_dir} ({exc}); set paths.data_dir (or dataset.store_dir) to a "
            "folder you can write"
        ) from None
    with store_lock(store_dir):
        build()


# ------------------------------------------------------------------------------------------------ Procgen


def _has_files(directory: Path | None) -> bool:
    return directory is not None and directory.is_dir() and any(directory.iterdir())


def _synthetic_args(spec: dict[str, Any]) -> dict[str, Any]:
    args = dict(spec)
    levels = args.get("levels")
    if isinstance(levels, dict):
        args["levels"] = list(range(int(levels["start"]), int(levels["stop"])))
    return args


def synthetic_recipe(spec: dict[str, Any]) -> dict[str, Any]:
    """`dataset.synthetic` as a store records it (JSON types, sorted keys), to compare with the config."""
    return json.loads(json.dumps(dict(spec), sort_keys=True, default=list))


def _synthetic_marker(raw_dir: Path) -> Path:
    return raw_dir.with_name(f"{raw_dir.name}.synthetic.json")


def _check_generated_only(raw_dir: Path) -> None:
    """Regenerating replaces `raw_dir`: only a folder of episode files (what this builds) may go."""
    if not raw_dir.exists():
        return
    others = [p.name for p in raw_dir.iterdir() if not p.name.lower().endswith(EPISODE_SUFFIXES)]
    if not raw_dir.is_dir() or others:
        raise store_lib.StoreError(
            f"the synthetic dataset's raw_dir {raw_dir} holds files that are not generated episodes "
            f"({', '.join(others[:3]) or 'it is a file'}); regenerating it would delete them: point "
            "dataset.raw_dir at another folder, or move them"
        )


def collect_command(spec: dict[str, Any], raw_dir: Path, store_dir: Path, log_dir: Path) -> list[str]:
    """The `collect.py` run that makes a dataset on first use (`dataset.collect`): its recipe, game and
    checkpoint, writing the episodes into `raw_dir` and its log into `log_dir`, plus `overrides`. The caller
    converts them into `store_dir` under the store's lock, which it holds while this runs (so it builds no
    store itself)."""
    missing = [key for key in ("recipe", "game", "checkpoint") if not spec.get(key)]
    if missing:
        raise ValueError(f"dataset.collect needs {', '.join(missing)} (it has {sorted(spec)})")
    sources = []
    if spec.get("sources"):  # the recipe's sources replaced: "final" (the checkpoint) or checkpoint files
        items = [f"{{checkpoint:{_quoted(s['checkpoint'])},fraction:{float(s['fraction'])}}}"
                 for s in spec["sources"]]  # fmt: skip
        sources = [f"recipe.sources=[{','.join(items)}]"]
    return [
        sys.executable, "-m", "gendgrl.collect", f"recipe={spec['recipe']}", f"env.game={spec['game']}",
        f"checkpoint={_quoted(spec['checkpoint'])}", f"out_dir={_quoted(raw_dir)}",
        f"store_dir={_quoted(store_dir)}", "build_store=false", f"seed={spec.get('seed', 0)}",
        "progress=false", f"hydra.run.dir={_quoted(log_dir)}", *sources,
        *[str(o) for o in spec.get("overrides") or []],
    ]  # fmt: skip


def _quoted(value: Any, fix: str = "move it, or set paths.data_dir to a plainer folder") -> str:
    """A path as a quoted Hydra override value; one Hydra would misread is refused, naming it."""
    text = str(value)
    if "'" in text or "${" in text or text.endswith("\\"):
        raise store_lib.StoreError(
            f"the path {text!r} cannot be passed to collect.py (it holds a ' or ${{, or ends with a "
            f"backslash): {fix}"
        )
    return f"'{text}'"


# collect.py overrides that change how it runs, not what it collects
_NOT_DATA_OVERRIDES = ("threads", "progress")


def _data_overrides(overrides: Any) -> list[str]:
    kept = [
        str(o) for o in overrides or [] if str(o).split("=", 1)[0].lstrip("+~") not in _NOT_DATA_OVERRIDES
    ]
    return sorted(kept)


def _run_dying_with_parent(command: list[str]) -> int:
    """Run `command`; on Linux it is killed if this process dies first (a killed training job must not leave
    a collector writing into a folder the next run removes)."""
    import subprocess

    def die_with_parent() -> None:  # prctl(PR_SET_PDEATHSIG, SIGKILL)
        import ctypes
        import signal

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)

    linux = sys.platform.startswith("linux")
    return subprocess.run(command, preexec_fn=die_with_parent if linux else None).returncode


def collect_checkpoints(spec: dict[str, Any]) -> list[tuple[Path, str]]:
    """The checkpoint files a `dataset.collect` spec reads, each with where it is named: its behaviour
    policy (`checkpoint`) and any source file (`sources[i]`)."""
    named = {str(spec.get("checkpoint")): "checkpoint"}
    for i, source in enumerate(spec.get("sources") or []):
        if str(source.get("checkpoint")) != "final":  # "final" is the behaviour policy
            named.setdefault(str(source.get("checkpoint")), f"sources[{i}]")
    return [(Path(path), role) for path, role in named.items() if path not in ("", "None")]


def collect_fingerprint(spec: dict[str, Any]) -> dict[str, Any]:
    """What a dataset collected on first use was made from: the spec's recipe, game, seed, sources and
    overrides, and the checksum of every checkpoint it read (paths differ between machines)."""
    return {
        "recipe": str(spec["recipe"]),
        "game": str(spec["game"]),
        "seed": int(spec.get("seed", 0)),
        "sources": [
            {
                "checkpoint": "final" if str(s["checkpoint"]) == "final" else f"sources[{i}]",
                "fraction": float(s["fraction"]),
            }
            for i, s in enumerate(spec.get("sources") or [])
        ],  # fmt: skip
        "overrides": _data_overrides(spec.get("overrides")),
        "checkpoints": {
            role: store_lib.file_checksum(path) if path.is_file() else None
            for path, role in collect_checkpoints(spec)
        },
    }


def _fingerprint_path(raw_dir: Path) -> Path:
    return raw_dir.with_name(f"{raw_dir.name}.collect_spec.json")


def _shipped_note(checkpoint: Path) -> str:
    from gendgrl import ASSETS_DIR

    assets = Path(ASSETS_DIR).resolve()
    if checkpoint.resolve().parent != assets:
        return ""
    shipped = ", ".join(sorted(p.name for p in assets.glob("ppo_*.pt"))) or "none"
    return f" (not shipped: the shipped policy files are {shipped})"


@dataclass
class ProcgenSource:
    """Where a Procgen store comes from when it is missing: a synthetic recipe, a collection recipe, or the
    episode files in `raw_dir` (a release download), converted into `store_dir`."""

    name: str
    store_dir: Path
    raw_dir: Path | None = None
    fetch_hint: str = ""
    skip_bad: bool = False
    synthetic: dict[str, Any] | None = None
    collect: dict[str, Any] | None = None
    _said: set[str] = field(default_factory=set, init=False, repr=False)  # rebuild reasons logged already

    def check_available(self) -> None:
        """Cheap, before anything is loaded: the store is there or can be made, else one line saying why."""
        if self.collect and (store_lib.is_store(self.store_dir) or _has_files(self.raw_dir)):
            self._check_collected_as_specified()
        if store_lib.is_store(self.store_dir) or self.synthetic:
            return
        if _has_files(self.raw_dir):
            return
        if self.collect:
            for checkpoint, role in collect_checkpoints(self.collect):
                _quoted(checkpoint, f"move it, or name it by a plainer path in dataset.collect ({role})")
                if checkpoint.is_file():
                    continue
                fix = (
                    "and pass dataset.collect.checkpoint=<its final.pt>"
                    if role == "checkpoint"
                    else "and name its checkpoints in dataset.collect.sources (e.g. one with about half the "
                    "final's score: benchmarks/score_policy.py scores them)"
                )
                raise DatasetNotFoundError(
                    f"dataset {self.name!r} is collected on first use from the behaviour policy "
                    f"{checkpoint} ({role}), which does not exist{_shipped_note(checkpoint)}; train one "
                    f"(`python -m gendgrl.online.ppo env.game={self.collect.get('game')}`) {fix}"
                )
            return
        looked = [str(self.store_dir)] + ([f"no episode files in {self.raw_dir}"] if self.raw_dir else [])
        raise missing_store(self.name, looked, "store", self.fetch_hint)

    def _check_collected_as_specified(self) -> None:
        """A dataset collected on first use is reused only if `dataset.collect` still says the same."""
        path = _fingerprint_path(self.raw_dir)
        if not path.is_file():  # collected before fingerprints were recorded, or put there by hand
            return
        recorded, wanted = json.loads(path.read_text()), collect_fingerprint(self.collect)
        recorded["overrides"] = _data_overrides(recorded.get("overrides"))  # as recorded by older versions
        differ = sorted(k for k in set(recorded) | set(wanted) if recorded.get(k) != wanted.get(k))
        if differ:
            shown = "; ".join(f"{k}: {recorded.get(k)} then, {wanted.get(k)} now" for k in differ)
            raise store_lib.StoreError(
                f"dataset {self.name!r} in {self.raw_dir} (store {self.store_dir}) was collected with other "
                f"dataset.collect settings (they differ in: {', '.join(differ)}; {shown}); delete both "
                "folders to collect it again, or set paths.data_dir to another folder"
            )

    def prepare(self) -> None:
        """The store, made if missing (after `check_available`)."""
        if store_lib.is_store(self.store_dir) and (not self.synthetic or self._synthetic_store_current()):
            return
        _first_use(self.store_dir, self._build)

    def _build(self) -> None:
        if self.collect and not store_lib.is_store(self.store_dir) and not _has_files(self.raw_dir):
            self._collect()
        if self.synthetic:
            self._build_synthetic()  # (or find it built meanwhile by another process)
            return
        convert_episodes(self.raw_dir, self.store_dir, skip_bad=self.skip_bad, exist_ok=True)

    def _collect(self) -> None:
        """collect.py into a side folder, renamed when complete: a failed or killed collection leaves no
        episodes that a later run would take for the whole dataset."""
        from gendgrl.collect import (
            manifest_path,  # (collect.py imports the envs and PPO, ~5 s: only to collect)
        )

        partial = self.raw_dir.with_name(f".{self.raw_dir.name}.partial")
        shutil.rmtree(partial, ignore_errors=True)
        manifest_path(partial).unlink(missing_ok=True)
        log_dir = self.raw_dir.with_name(f"{self.raw_dir.name}.collect")
        command = collect_command(self.collect, partial, self.store_dir, log_dir)
        if _run_dying_with_parent(command) != 0:
            shutil.rmtree(partial, ignore_errors=True)
            manifest_path(partial).unlink(missing_ok=True)
            raise store_lib.StoreError(
                f"collecting dataset {self.name!r} failed (its log is above); the command was: "
                + " ".join(command[2:])
            )
        self.raw_dir.parent.mkdir(parents=True, exist_ok=True)
        # the manifest first: killed in between, the side folder is collected again and its manifest
        # written again
        if manifest_path(partial).is_file():
            manifest_path(partial).replace(manifest_path(self.raw_dir))
        atomic_write_json(_fingerprint_path(self.raw_dir), collect_fingerprint(self.collect))
        partial.rename(self.raw_dir)

    # A synthetic dataset is rebuilt when `dataset.synthetic` changes (rather than refused): it is generated
    # data, so a new recipe is what asking for it means, and nothing of value is replaced.
    def _synthetic_store_current(self) -> bool:
        """The store was built from `dataset.synthetic` as it is now; else log what differs."""
        try:
            recorded = json.loads((self.store_dir / "meta.json").read_text()).get("recipe")
        except (OSError, ValueError):
            return False  # a damaged meta.json: rebuilt (generated data, nothing to keep)
        wanted = {"synthetic": synthetic_recipe(self.synthetic)}
        if recorded == wanted:
            return True
        then = (recorded or {}).get("synthetic") if isinstance(recorded, dict) else None
        if not isinstance(then, dict):
            why = "it records no synthetic recipe (built by an older version, perhaps from a killed build)"
        else:
            now = wanted["synthetic"]
            why = "dataset.synthetic differs: " + "; ".join(
                f"{key}: {then.get(key)} then, {now.get(key)} now"
                for key in sorted(set(then) | set(now))
                if then.get(key) != now.get(key)
            )
        if why not in self._said:  # checked again under the build lock: said once
            self._said.add(why)
            log.warning("rebuilding the synthetic store %s: %s", self.store_dir, why)
        return False

    def _build_synthetic(self) -> None:
        """Episodes generated into a side folder, renamed into place, then a marker recording the recipe; a
        build killed at any point leaves no marker, so the next run generates them again (never reuses a
        part). The store records the recipe too and is published by convert's own rename."""
        if store_lib.is_store(self.store_dir) and self._synthetic_store_current():
            return
        recipe = synthetic_recipe(self.synthetic)
        marker = _synthetic_marker(self.raw_dir)
        try:
            complete = json.loads(marker.read_text()) == recipe and self.raw_dir.is_dir()
        except (OSError, ValueError):
            complete = False
        if not complete:
            _check_generated_only(self.raw_dir)
            partial = self.raw_dir.with_name(f".{self.raw_dir.name}.partial")
            shutil.rmtree(partial, ignore_errors=True)
            write_synthetic_episodes(partial, **_synthetic_args(self.synthetic))
            marker.unlink(missing_ok=True)
            shutil.rmtree(self.raw_dir, ignore_errors=True)
            partial.rename(self.raw_dir)
            atomic_write_json(marker, recipe)
        convert_episodes(self.raw_dir, self.store_dir, overwrite=True, recipe={"synthetic": recipe})


# ------------------------------------------------------------------------------------------------ WebShop


@dataclass
class WebShopSource:
    """Where a WebShop store comes from when it is missing: the JSONL file `raw_file`, converted on `env`'s
    shop, written first by the recipe `generate` (gendgrl.online.webshop_collect) when it is missing too."""

    name: str
    store_dir: Path
    env_cfg: dict
    raw_file: Path | None = None
    generate: dict | None = None
    skip_bad: bool = False
    fetch_hint: str = ""

    def check_available(self) -> None:
        """Cheap, before the shop or the encoder is loaded: the store is there or can be made."""
        if is_webshop_store(self.store_dir):
            return
        if self.raw_file and self.raw_file.is_file():
            return
        if self.generate:
            checkpoint = self.generate.get("checkpoint")
            if self.generate.get("kind") == "il" and not (checkpoint and Path(checkpoint).is_file()):
                raise DatasetNotFoundError(  # at start-up, not after the shop and the encoder are loaded
                    f"dataset {self.name!r} is rolled out by a BC policy, but dataset.generate.checkpoint="
                    f"{checkpoint!r} is not a file: train one with `python train.py env=webshop "
                    "dataset=webshop_expert algo=bc`, then pass dataset.generate.checkpoint="
                    "<run>/checkpoints/<best>.ckpt"
                )
            return
        looked = [str(self.store_dir)] + ([f"no file {self.raw_file}"] if self.raw_file else [])
        raise missing_store(self.name, looked, "WebShop store", self.fetch_hint)

    def remake_note(self) -> str:
        """For a store that no longer fits the env: how it is made again, when it is made on first use."""
        if not self.generate:
            return ""
        return (
            f"; it is generated on first use, so removing {self.store_dir} and {self.raw_file} makes it "
            "again on this catalogue"
        )

    def prepare(self) -> None:
        """The store, made if missing (after `check_available`): a sweep's jobs: one generates and converts,
        the others wait."""
        if is_webshop_store(self.store_dir):
            return
        _first_use(self.store_dir, self._build_once)

    def _build_once(self) -> None:
        if is_webshop_store(self.store_dir):
            return
        try:
            self._build()
        except (RecipeError, WebShopEpisodeError) as exc:  # a one-line error in train.py
            raise WebShopStoreError(f"dataset {self.name!r}: {exc}") from None

    def _build(self) -> None:
        from gendgrl.envs.webshop.factory import make_shop

        if self.generate and not (self.raw_file and self.raw_file.is_file()):
            raw = self.raw_file or self.store_dir.with_name(self.store_dir.name + ".jsonl")
            run_recipe(self.generate, self.env_cfg, raw)
            self.raw_file = raw
        # a recipe's rollouts repeat goals, and a deterministic policy its episodes: those are its data
        convert_webshop(self.raw_file, self.store_dir, shop=make_shop(self.env_cfg), skip_bad=self.skip_bad,
                        allow_repeats=bool(self.generate))  # fmt: skip
