"""Download the paper's public Procgen datasets, extract them safely and convert them to stores.

    gendgrl-download --category 1M_E --games starpilot coinrun --root data/procgen
    gendgrl-download --category level_40_S --root data/procgen          # one tar with all 16 games
    gendgrl-download --list                                             # categories and their archives

Archives come from `<base-url>/<path>` with the paths of the gen_dgrl README (`download.py`):
`1M/expert/<game>.tar.xz`, `1M/suboptimal/<game>.tar.xz`, `10M/<game>.tar.xz`, `25M/<game>.tar.xz` and, for
the single-level sets, one tar for all games: `100k_procgen_dataset_{1,40}[_suboptimal].tar`. `--layout
torchrl` uses TorchRL's tree instead (`Procgen/Datasets/Compressed/1M/level_200/expert/<game>.tar.xz`, ...).
Set the host with `--base-url` or $GENDGRL_DOWNLOAD_URL (a mirror, or a local folder served over HTTP).

Each archive is fetched into `<root>/_archives/` as `<name>.part`, resumed with an HTTP Range request after an
interruption, checked against the server's Content-Length and renamed when complete. Bytes are kept as they
arrive, so a slow or stalling server makes progress at every attempt. Every attempt counts against `--retries`
unless it left more bytes kept than there were before it; a server that ignores Range sends the whole file
again, read past the bytes kept, so it finishes while each attempt gets further, and otherwise fails after
`--retries` with one line naming the URL. Extraction reads it through (xz and tar checks, and a plain tar must
end with tar's end-of-archive blocks, so one cut at a member boundary is caught too); an archive that fails to
decompress (truncated, or full-size with wrong bytes from a mirror that mishandled the resume) is deleted and
fetched again, and `--force` always fetches again. A web page instead of an archive (a proxy's or login
portal's answer, recognised by its first bytes whatever its Content-Type) and unsafe archives are refused at
once, without retries.
Members are written one by one as `<root>/<category>/<game>/<file>`: only regular files whose names are plain
file names under a game folder are taken (no absolute paths, `..`, links or devices); a member with the file
name of an earlier one is skipped (the first is kept) and counted in the log. A game's folder appears
atomically (extracted into a hidden folder, then renamed), so an existing folder means a finished game.
Finally every game is converted to an EpisodeStore in `<store-root>/<category>/<game>` (default:
`stores/procgen` next to `<root>`, where `conf/dataset/*` looks).
"""

from __future__ import annotations

import argparse
import http.client
import logging
import lzma
import os
import shutil
import sys
import tarfile
import tempfile
import time
import urllib.error
import urllib.request
import zlib
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from gendgrl.data.episodes import EpisodeError
from gendgrl.envs.procgen import GAMES
from gendgrl.utils import current_umask

log = logging.getLogger("gendgrl.download")
DEFAULT_BASE_URL = "https://dl.fbaipublicfiles.com/DGRL/"
CHUNK = 1 << 20

# category -> archive path, relative to the base URL; "{game}" = one archive per game, else one for all games
LAYOUTS: dict[str, dict[str, str]] = {
    "readme": {
        "1M_E": "1M/expert/{game}.tar.xz",
        "1M_S": "1M/suboptimal/{game}.tar.xz",
        "10M": "10M/{game}.tar.xz",
        "25M": "25M/{game}.tar.xz",
        "level_1_E": "100k_procgen_dataset_1.tar",
        "level_1_S": "100k_procgen_dataset_1_suboptimal.tar",
        "level_40_E": "100k_procgen_dataset_40.tar",
        "level_40_S": "100k_procgen_dataset_40_suboptimal.tar",
    },
    "torchrl": {
        "1M_E": "Procgen/Datasets/Compressed/1M/level_200/expert/{game}.tar.xz",
        "1M_S": "Procgen/Datasets/Compressed/1M/level_200/suboptimal/{game}.tar.xz",
        "10M": "Procgen/Datasets/Compressed/10M/level_200/expert/{game}.tar.xz",
        "25M": "Procgen/Datasets/Compressed/25M/level_200/expert/{game}.tar.xz",
        "level_1_E": "Procgen/Datasets/Compressed/100k/level_1/expert/{game}.tar.xz",
        "level_1_S": "Procgen/Datasets/Compressed/100k/level_1/suboptimal/{game}.tar.xz",
        "level_40_E": "Procgen/Datasets/Compressed/100k/level_40/expert/{game}.tar.xz",
        "level_40_S": "Procgen/Datasets/Compressed/100k/level_40/suboptimal/{game}.tar.xz",
    },
}
CATEGORIES = tuple(LAYOUTS["readme"])
DESCRIPTIONS = {
    "1M_E": "1M transitions per game, final PPO checkpoint (expert), levels [0, 200)",
    "1M_S": "1M mixed expert-suboptimal (about 75% of the expert return)",
    "10M": "10M expert transitions",
    "25M": "25M transitions, the whole PPO training log (suboptimal)",
    "level_1_E": "100k expert transitions on level 1 (one tar, all games)",
    "level_1_S": "100k mixed transitions on level 1 (one tar, all games)",
    "level_40_E": "100k expert transitions on level 40 (one tar, all games)",
    "level_40_S": "100k mixed transitions on level 40 (one tar, all games)",
}


class DownloadError(RuntimeError):
    #: whether running the same command again can help (it resumes); False: the message says what to do
    rerun_helps = True


class ServerCannotResume(DownloadError):
    """The server ignores Range and drops before the bytes kept: the same command again gets no further."""

    rerun_helps = False


class CorruptArchiveError(DownloadError):
    """Truncated or damaged: fetch it again."""


class UnsafeArchiveError(DownloadError):
    """Members that would escape the target folder, links or devices: refused, never retried."""

    rerun_helps = False


class NotAnArchiveError(DownloadError):
    """The server sent a web page (an error or login page) instead of the archive; retrying cannot help."""

    rerun_helps = False


class LocalWriteError(DownloadError):
    """Writing on this machine failed (a full disk, permissions): the archive is fine and kept."""

    rerun_helps = False


class NotFoundError(DownloadError):
    """404: the URL is wrong (base URL, layout or category); retrying cannot help."""

    rerun_helps = False


class TransferInterrupted(DownloadError):
    """The connection ended or stalled before the whole file came; `received` new bytes are kept;
    `resumed`: False when the server ignored the Range request (it sent the file from its start)."""

    def __init__(self, message: str, received: int, resumed: bool = True):
        self.received, self.resumed = received, resumed
        super().__init__(message)


@dataclass(frozen=True)
class Archive:
    """One file to fetch and the games it holds."""

    category: str
    url: str
    name: str
    games: tuple[str, ...]


def check_category(category: str) -> str:
    if category not in CATEGORIES:
        listing = "\n".join(f"  {c:<11} {DESCRIPTIONS[c]}" for c in CATEGORIES)
        raise ValueError(f"unknown category {category!r}; valid categories:\n{listing}")
    return category


def check_games(games: list[str] | None) -> tuple[str, ...]:
    if not games:
        return GAMES
    unknown = [g for g in games if g not in GAMES]
    if unknown:
        raise ValueError(f"unknown games {unknown}; valid games: {', '.join(GAMES)}")
    return tuple(dict.fromkeys(games))


def archives_for(
    category: str, games: tuple[str, ...], base_url: str, layout: str = "readme"
) -> list[Archive]:
    if layout not in LAYOUTS:
        raise ValueError(f"unknown layout {layout!r}; valid: {', '.join(LAYOUTS)}")
    check_category(category)
    pattern = LAYOUTS[layout][category]
    base = base_url if base_url.endswith("/") else base_url + "/"
    if "{game}" in pattern:
        return [
            Archive(category, base + pattern.format(game=g), f"{category}_{g}{_suffix(pattern)}", (g,))
            for g in games
        ]
    return [Archive(category, base + pattern, PurePosixPath(pattern).name, games)]


def _suffix(pattern: str) -> str:
    return ".tar.xz" if pattern.endswith(".tar.xz") else ".tar"


# ----------------------------------------------------------------------------------------------------
# Fetching: resumable, size-checked, atomic
# ----------------------------------------------------------------------------------------------------


def _connection_error(url: str, exc: BaseException) -> DownloadError:
    reason = getattr(exc, "reason", exc)
    return DownloadError(
        f"cannot reach {url} ({reason}); check --base-url (or $GENDGRL_DOWNLOAD_URL) and the network"
    )


def _remote_size(url: str, timeout: float) -> int | None:
    request = urllib.request.Request(url, method="HEAD")
    try:
        with urllib.request.urlopen(request, timeout=timeout) as response:
            length = response.headers.get("Content-Length")
            return int(length) if length is not None else None
    except urllib.error.HTTPError as exc:
        if exc.code == 404:
            raise NotFoundError(f"{url} not found (404); check --base-url/--layout or the category") from None
        return None  # some servers refuse HEAD; the GET tells the size too
    except (urllib.error.URLError, OSError, http.client.HTTPException) as exc:  # refused, DNS, timeout
        raise _connection_error(url, exc) from None


def fetch(url: str, dest: Path, timeout: float = 60.0) -> Path:
    """Download `url` to `dest` atomically, resuming `<dest>.part` with a Range request.

    Bytes are written as they arrive, so a transfer that stalls or breaks keeps what came (a slow server
    makes progress at every attempt); it raises :class:`TransferInterrupted` with the bytes received, and
    DownloadError for a server that answers with an error or an HTML page instead of the archive.
    """
    part = dest.with_name(dest.name + ".part")
    expected = _remote_size(url, timeout)
    received, resumed = 0, True
    if dest.exists():
        if expected is None or dest.stat().st_size == expected:
            return dest
        log.warning(
            "%s: %d bytes on disk, server has %d: fetching again", dest.name, dest.stat().st_size, expected
        )
        dest.unlink()
    offset = part.stat().st_size if part.exists() else 0
    if expected is not None and offset > expected:
        part.unlink()
        offset = 0
    if expected is None or offset < expected:
        request = urllib.request.Request(url, headers={"Range": f"bytes={offset}-"} if offset else {})
        try:
            response = urllib.request.urlopen(request, timeout=timeout)
        except urllib.error.HTTPError as exc:
            if exc.code == 404:
                raise NotFoundError(
                    f"{url} not found (404); check --base-url/--layout or the category"
                ) from None
            raise DownloadError(f"{url}: HTTP {exc.code} {exc.reason}") from None
        except (urllib.error.URLError, OSError, http.client.HTTPException) as exc:
            raise _connection_error(url, exc) from None
        with response:
            if response.headers.get_content_type() == "text/html":  # a portal's or proxy's error page
                raise NotAnArchiveError(
                    f"{url} sent a web page (text/html), not an archive: a proxy, login portal or wrong "
                    "--base-url; open the URL in a browser to see what it says"
                )
            resumed = not offset or response.status == 206
            # the server ignored the Range and sends the file from its start: the bytes kept are read
            # past, not written again, so an attempt that gets further than the last one still counts
            skip = 0 if resumed else offset
            if skip:
                log.info("%s: server does not resume; reading past the %d bytes kept", dest.name, skip)
            elif offset:
                log.info("%s: resuming at byte %d", dest.name, offset)
            total = _total_size(response, 0 if skip else offset)
            if expected is None:
                expected = total
            with open(part, "ab" if offset else "wb", buffering=0) as f:  # unbuffered: a write error is
                try:  # raised by the write that failed, not by a later flush
                    # read1: whatever has arrived, up to CHUNK; read(CHUNK) would wait for a full MiB and
                    # lose it all when the server stalls first
                    while chunk := response.read1(CHUNK):
                        if skip:
                            chunk, skip = chunk[skip:], max(0, skip - len(chunk))
                            if not chunk:
                                continue
                        if f.tell() == 0 and _is_html(chunk):  # a page sent as octet-stream
                            raise NotAnArchiveError(
                                f"{url} sent a web page (HTML, as {response.headers.get_content_type()}), "
                                "not an archive: a proxy, login portal or wrong --base-url; open the URL in "
                                "a browser to see what it says"
                            )
                        _write_all(f, chunk, part)
                        received += len(chunk)
                except (OSError, ValueError, http.client.HTTPException) as exc:  # IncompleteRead, resets
                    raise TransferInterrupted(
                        f"{url}: transfer interrupted after {received} new bytes ({type(exc).__name__})",
                        received,
                        resumed,
                    ) from None
            if skip:  # it ended before even the bytes kept
                raise TransferInterrupted(f"{url}: the server sent less than the bytes kept", 0, False)
    size = part.stat().st_size
    if expected is not None and size != expected:
        raise TransferInterrupted(f"{url}: got {size} of {expected} bytes", received, resumed)
    os.replace(part, dest)
    return dest


def _write_all(f, data: bytes, part: Path) -> None:
    view = memoryview(data)
    try:
        while view:
            view = view[f.write(view) :]
    except OSError as exc:  # a full disk or quota: not the server's fault, and no retry helps
        raise LocalWriteError(
            f"writing {part} failed: {exc.strerror}; free some space (or choose another --root), then run "
            "the same command again: it resumes from the bytes already there"
        ) from None


def _total_size(response, offset: int) -> int | None:
    content_range = response.headers.get("Content-Range")  # "bytes 100-199/200"
    if content_range and "/" in content_range:
        total = content_range.rsplit("/", 1)[1]
        if total.isdigit():
            return int(total)
    length = response.headers.get("Content-Length")
    return int(length) + (offset if response.status == 206 else 0) if length is not None else None


# ----------------------------------------------------------------------------------------------------
# Extraction: member by member into hidden folders, renamed into place per game
# ----------------------------------------------------------------------------------------------------


def _member_game(member: tarfile.TarInfo, games: tuple[str, ...]) -> tuple[str, str] | None:
    """(game, file name) for an episode file in a game folder (`[...]/<game>/<file>`, or `<file>` at the top
    of a one-game archive); None for anything else (folders, READMEs, other games). Refuses unsafe members."""
    name = member.name
    parts = PurePosixPath(name).parts
    if name.startswith(("/", "\\")) or ".." in parts or any("\\" in p or ":" in p for p in parts):
        raise UnsafeArchiveError(
            f"unsafe member name {name!r} (absolute or leaving the folder): refused, nothing was extracted; "
            "this is not a release archive: check --base-url (or $GENDGRL_DOWNLOAD_URL)"
        )
    if member.issym() or member.islnk() or member.isdev() or member.isfifo():
        raise UnsafeArchiveError(
            f"member {name!r} is a link or device, not a file: refused, nothing was extracted; this is not "
            "a release archive: check --base-url (or $GENDGRL_DOWNLOAD_URL)"
        )
    if not member.isfile() or parts[-1].startswith("."):
        return None
    if len(parts) >= 2 and parts[-2] in games:
        return parts[-2], parts[-1]
    if len(parts) == 1 and len(games) == 1:
        return games[0], parts[0]
    return None


def _check_complete(archive: Path, tar: tarfile.TarFile) -> None:
    """A plain tar ends with zero blocks after its last member; tarfile stops quietly at a bare EOF, so a
    tar cut at a member boundary would otherwise read as a smaller, valid archive. (xz checks its own end.)"""
    if archive.name.endswith(".tar.xz") or not archive.name.endswith(".tar"):
        return
    with open(archive, "rb") as f:
        f.seek(tar.offset)
        end = f.read(tarfile.BLOCKSIZE)
    if len(end) < tarfile.BLOCKSIZE or end.count(0) != tarfile.BLOCKSIZE:
        raise CorruptArchiveError(
            f"{archive.name} ends after {tar.offset} bytes without tar's end-of-archive marker: truncated"
        )


def _one_line(exc: BaseException) -> str:
    """tarfile's "could not be opened" lists one line per method it tried: keep the first."""
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0].rstrip(':') if text else ''}"


def _same_bytes(stream, path: Path) -> bool:
    with open(path, "rb") as f:
        while block := stream.read(CHUNK):
            if f.read(len(block)) != block:
                return False
        return not f.read(1)


def _is_html(head: bytes) -> bool:
    return head[:512].lstrip().lower().startswith((b"<!doctype html", b"<html", b"<?xml", b"<head", b"<body"))


def _looks_like_html(archive: Path) -> bool:
    with open(archive, "rb") as f:
        return _is_html(f.read(512))


def extract(
    archive: Path, category_dir: Path, games: tuple[str, ...], overwrite: bool = False
) -> dict[str, int]:
    """Extract the episode files of `games` from `archive` into `<category_dir>/<game>/`; returns files per
    game. Each game folder is built hidden and renamed into place only after the whole archive was read.
    A member with the file name of an earlier one in the same game folder is skipped (the first is kept)
    and the skips are logged with a count, so the counts are the files on disk."""
    category_dir.mkdir(parents=True, exist_ok=True)
    staging: dict[str, Path] = {}
    counts: dict[str, int] = {}
    duplicates: dict[str, list[str]] = {}  # game -> member names skipped, "(different contents)" marked
    try:
        with tarfile.open(archive, "r:*") as tar:
            for member in tar:
                found = _member_game(member, games)
                if found is None:
                    continue
                game, filename = found
                if game not in staging:
                    staging[game] = Path(tempfile.mkdtemp(dir=category_dir, prefix=f".{game}.partial-"))
                    os.chmod(staging[game], 0o777 & ~current_umask())  # mkdtemp makes it 0700
                    counts[game] = 0
                path = staging[game] / filename
                with tar.extractfile(member) as src:
                    if path.exists():  # a second member of that name: compared, not written
                        same = _same_bytes(src, path)
                        duplicates.setdefault(game, []).append(
                            member.name + ("" if same else " (different contents)")
                        )
                        continue
                    with open(path, "wb") as dst:
                        shutil.copyfileobj(src, dst, CHUNK)
                counts[game] += 1
            _check_complete(archive, tar)
        missing = [g for g in games if g not in staging]
        if missing:
            raise CorruptArchiveError(f"{archive.name} has no episode folder for {missing}")
        for game, tmp in staging.items():
            target = category_dir / game
            if target.exists():
                if not overwrite:
                    raise DownloadError(f"{target} appeared while extracting; remove it or pass --force")
                shutil.rmtree(target)
            os.replace(tmp, target)
    except OSError as exc:
        if exc.errno is None:  # gzip's BadGzipFile and the like: the archive's bytes
            raise CorruptArchiveError(f"{archive.name} is corrupt or truncated ({_one_line(exc)})") from None
        raise LocalWriteError(
            f"extracting {archive.name} into {category_dir} failed: {exc.strerror} ({exc.filename or exc}); "
            "free some space or fix the folder's permissions, then run the same command again (the "
            "downloaded archive is kept)"
        ) from None
    except (tarfile.TarError, EOFError, ValueError, lzma.LZMAError, zlib.error) as exc:
        if archive.exists() and _looks_like_html(archive):
            raise NotAnArchiveError(
                f"{archive.name} is a web page (HTML), not an archive: the server answered with an error or "
                "login page; check --base-url, or open the URL in a browser"
            ) from None
        raise CorruptArchiveError(f"{archive.name} is corrupt or truncated ({_one_line(exc)})") from None
    finally:
        for tmp in staging.values():
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
    for game, names in duplicates.items():
        different = sum(name.endswith("(different contents)") for name in names)
        shown = ", ".join(names[:5]) + (" ..." if len(names) > 5 else "")
        log.warning(
            "%s/%s: skipped %d archive members with the file name of an earlier one (%d with different "
            "contents; the first is kept): %s",
            category_dir.name, game, len(names), different, shown,
        )  # fmt: skip
    return counts


# ----------------------------------------------------------------------------------------------------
# One archive end to end, and the command
# ----------------------------------------------------------------------------------------------------


def _done(category_dir: Path, game: str) -> bool:
    target = category_dir / game
    return target.is_dir() and any(target.iterdir())


def process(
    archive: Archive,
    root: Path,
    retries: int = 3,
    force: bool = False,
    keep_archives: bool = False,
    timeout: float = 60.0,
) -> dict[str, int]:
    """Fetch, verify and extract one archive, retrying interrupted transfers and re-fetching corrupt files."""
    category_dir = root / archive.category
    games = archive.games if force else tuple(g for g in archive.games if not _done(category_dir, g))
    if not games:
        log.info("%s: already extracted", archive.name)
        return {}
    archive_dir = root / "_archives"
    archive_dir.mkdir(parents=True, exist_ok=True)
    dest = archive_dir / archive.name
    if force:  # --force fetches again: a kept archive may be the damaged one
        dest.unlink(missing_ok=True)
        dest.with_name(dest.name + ".part").unlink(missing_ok=True)
    part = dest.with_name(dest.name + ".part")
    failed, attempt, ignored_range = 0, 0, False
    while True:
        attempt += 1
        kept = part.stat().st_size if part.exists() else 0
        try:
            fetch(archive.url, dest, timeout)
            counts = extract(dest, category_dir, games, overwrite=force)
            break
        except CorruptArchiveError as exc:
            log.warning("%s (attempt %d): deleting it and fetching again", exc, attempt)
            dest.unlink(missing_ok=True)
            error = exc
        except (UnsafeArchiveError, NotAnArchiveError):
            dest.unlink(missing_ok=True)
            part.unlink(missing_ok=True)  # a page is not the start of the archive
            raise
        except TransferInterrupted as exc:
            log.warning("%s; retrying from the bytes kept (attempt %d)", exc, attempt)
            error, ignored_range = exc, ignored_range or not exc.resumed
            now = part.stat().st_size if part.exists() else 0
            if exc.received and now > kept:  # a slow or stalling server: not a failed attempt while the
                time.sleep(0.1)  # kept bytes grow (they cannot grow for ever: the file has an end)
                continue
        except DownloadError as exc:
            log.warning("%s (attempt %d)", exc, attempt)
            error = exc
            if not exc.rerun_helps:
                raise
        failed += 1
        if failed > retries:
            if ignored_range:
                raise ServerCannotResume(
                    f"giving up on {archive.url} after {failed} attempts without progress: the server "
                    "ignores Range requests (it cannot resume) and the connection ended before getting past "
                    "the bytes already kept; try another mirror (--base-url) or more --retries"
                )
            raise DownloadError(f"giving up after {failed} failed attempts: {error}")
        time.sleep(min(2.0 ** (failed - 1), 10.0) * 0.1)
    if not keep_archives:
        dest.unlink(missing_ok=True)
    for game, n in counts.items():
        log.info("%s/%s: %d episode files", archive.category, game, n)
    return counts


def default_store_root(root: Path) -> Path:
    """`<data_dir>/stores/procgen` for `<data_dir>/procgen` (the layout of conf/dataset/_procgen.yaml)."""
    return root.parent / "stores" / root.name


def download(
    category: str,
    games: list[str] | None,
    root: str | Path,
    base_url: str | None = None,
    layout: str = "readme",
    workers: int = 4,
    retries: int = 3,
    force: bool = False,
    keep_archives: bool = False,
    store_root: str | Path | None = None,
    build_stores: bool = True,
    timeout: float = 60.0,
    skip_bad: bool = False,
) -> dict[str, Path]:
    """Download `category` for `games` (default: all 16) under `root`; returns game -> episode folder."""
    check_category(category)
    games = check_games(games)
    check_options(root, workers, retries, timeout, store_root)
    base_url = base_url or os.environ.get("GENDGRL_DOWNLOAD_URL", DEFAULT_BASE_URL)
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    archives = archives_for(category, games, base_url, layout)
    failures: list[tuple[str, BaseException]] = []
    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        futures = {pool.submit(process, a, root, retries, force, keep_archives, timeout): a for a in archives}
        for future in as_completed(futures):
            try:
                future.result()
            except Exception as exc:  # report every failed archive, not just the first
                failures.append((futures[future].name, exc))
    if failures:
        raise _failed(failures)
    folders = {g: root / category / g for g in games}
    if build_stores:
        from gendgrl.data import store as store_lib
        from gendgrl.data.convert import convert_episodes

        stores = Path(store_root) if store_root else default_store_root(root)
        for game, folder in folders.items():
            target = stores / category / game
            if store_lib.is_store(target) and not force:
                continue
            log.info("converting %s -> %s", folder, target)
            try:
                convert_episodes(folder, target, overwrite=force, skip_bad=skip_bad, exist_ok=not force)
            except EpisodeError as exc:  # the archive was complete: the bad file came with it
                raise DownloadError(
                    f"{exc}\nThe archive was read completely, so the release itself holds this file. Build "
                    f"the store without it: rerun with --skip-bad (or `gendgrl-dataset convert {folder} "
                    f"{target} --skip-bad`); fetching it again needs --force"
                ) from None
    return folders


def _failed(failures: list[tuple[str, BaseException]]) -> DownloadError:
    """One line per failed archive; "run the same command again" only where a rerun can help."""
    rerun = any(getattr(exc, "rerun_helps", True) for _, exc in failures)
    tail = "; run the same command again to resume" if rerun else ""
    if len(failures) == 1:
        name, exc = failures[0]
        return DownloadError(f"{name}: {exc}{tail}")
    lines = "\n  ".join(f"{name}: {exc}" for name, exc in failures)
    return DownloadError(f"{len(failures)} archives failed{tail}:\n  {lines}")


def check_options(root, workers: int, retries: int, timeout: float, store_root=None) -> None:
    """Values that would otherwise fail late or obscurely; a clear error before anything is fetched."""
    if workers < 1:
        raise ValueError(f"--workers {workers}: must be >= 1")
    if retries < 0:
        raise ValueError(f"--retries {retries}: must be >= 0 (extra attempts per archive; 0 = one attempt)")
    if not timeout > 0:
        raise ValueError(f"--timeout {timeout}: must be > 0 seconds (the wait for data before a retry)")
    for flag, folder in (("--root", root), ("--store-root", store_root)):
        if folder is None:
            continue
        for path in (Path(folder), *Path(folder).absolute().parents):
            if path.exists():
                if not path.is_dir():
                    raise ValueError(f"{flag} {folder}: {path} is a file, not a folder; pass a folder")
                break


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="gendgrl-download",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--category", help=f"one of: {', '.join(CATEGORIES)}")
    parser.add_argument("--games", nargs="+", help="games to fetch (default: all 16)")
    parser.add_argument("--root", default="data/procgen", help="episodes go to <root>/<category>/<game>/")
    parser.add_argument(
        "--base-url", default=None, help=f"host (default $GENDGRL_DOWNLOAD_URL or {DEFAULT_BASE_URL})"
    )
    parser.add_argument(
        "--layout", default="readme", choices=sorted(LAYOUTS), help="URL tree (default: readme)"
    )
    parser.add_argument("--workers", type=int, default=4, help="archives fetched in parallel")
    parser.add_argument("--retries", type=int, default=3, help="extra attempts per archive")
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds without data before a retry")
    parser.add_argument("--force", action="store_true", help="fetch and extract games that already exist")
    parser.add_argument("--keep-archives", action="store_true", help="keep <root>/_archives after extracting")
    parser.add_argument("--store-root", default=None, help="stores go to <store-root>/<category>/<game>")
    parser.add_argument("--no-store", action="store_true", help="do not convert to EpisodeStores")
    parser.add_argument("--skip-bad", action="store_true", help="convert without unreadable episode files")
    parser.add_argument("--list", action="store_true", help="list the categories and exit")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    if args.list:
        for c in CATEGORIES:
            print(f"{c:<11} {DESCRIPTIONS[c]}\n            {LAYOUTS[args.layout][c]}")
        return 0
    if not args.category:
        parser.error(f"--category is required; valid categories: {', '.join(CATEGORIES)}")
    try:
        folders = download(
            args.category,
            args.games,
            args.root,
            args.base_url,
            args.layout,
            args.workers,
            args.retries,
            args.force,
            args.keep_archives,
            args.store_root,
            not args.no_store,
            args.timeout,
            args.skip_bad,
        )
    except (ValueError, DownloadError) as exc:
        print(f"gendgrl-download: {exc}", file=sys.stderr)
        return 2
    for game, folder in folders.items():
        print(f"{game}: {folder}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
