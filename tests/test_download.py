"""gendgrl-download against a local HTTP server that serves archives in the release format."""

from __future__ import annotations

import io
import shutil
import socket
import tarfile
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import numpy as np
import pytest

from gendgrl import download as dl
from gendgrl.data.episodes import load_episode, parse_episode_name, save_episode
from gendgrl.data.store import EpisodeStore


def _episode_files(tmp: Path, game: str, n: int, level0: int = 0) -> list[Path]:
    rng = np.random.default_rng(len(game))
    paths = []
    for i in range(n):
        t = 5 + i
        paths.append(
            save_episode(
                tmp / game,
                observations=rng.integers(0, 255, (t + 1, 64, 64, 3), dtype=np.uint8),
                actions=rng.integers(0, 15, t),
                rewards=np.ones(t, np.float32),
                dones=np.eye(1, t, t - 1)[0],
                index=i,
                level=level0 + i,
                fmt="npy",  # the release's container: a pickled dict per episode
            )
        )
    return paths


def _tar(members: dict[str, bytes], mode: str = "w:xz") -> bytes:
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode=mode) as tar:
        for name, data in members.items():
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
    return buf.getvalue()


def _game_archive(tmp: Path, game: str, n: int = 3, prefix: str = "", mode: str = "w:xz") -> bytes:
    files = _episode_files(tmp / "src", game, n)
    return _tar({f"{prefix}{game}/{p.name}": p.read_bytes() for p in files}, mode)


_HTML = b"<!DOCTYPE html>\n<html><head><title>502 Bad Gateway</title></head><body>proxy error</body></html>\n"


class _Server:
    """Serves `files` (url path -> bytes) with HEAD, Range, and scripted faults for the first GETs."""

    def __init__(self, files: dict[str, bytes]):
        self.files = files
        self.cut_first: set[str] = set()  # first GET sends half the body, then closes
        self.corrupt_first: set[str] = set()  # first GET sends garbage of the right size
        self.bad_range_first: set[str] = set()  # first Range GET answers 206 with the bytes from 0
        self.stall_after: int | None = None  # every GET sends this many bytes, then stalls
        self.html: set[str] = set()  # GETs answer 200 with a web page (content_type set below)
        self.html_type = "text/html"
        self.html_head_full = False  # HEAD reports the archive's size while GET sends the page
        self.ignore_range = False  # every GET answers 200 with the whole file
        self.drops: list[int | None] = []  # per GET: send this many bytes, then drop the connection
        self.stop = threading.Event()
        self.gets: list[tuple[str, str | None]] = []
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args):
                pass

            def _lookup(self):
                data = server.files.get(self.path.lstrip("/"))
                if data is None:
                    self.send_error(404)
                return data

            def do_HEAD(self):
                data = self._lookup()
                if self.path.lstrip("/") in server.html and not server.html_head_full:
                    data = _HTML
                if data is not None:
                    self.send_response(200)
                    self.send_header("Content-Length", str(len(data)))
                    self.end_headers()

            def do_GET(self):
                data = self._lookup()
                if data is None:
                    return
                key, rng = self.path.lstrip("/"), self.headers.get("Range")
                server.gets.append((key, rng))
                if key in server.html:
                    self.send_response(200)
                    self.send_header("Content-Type", server.html_type)
                    self.send_header("Content-Length", str(len(_HTML)))
                    self.end_headers()
                    self.wfile.write(_HTML)
                    return
                if key in server.corrupt_first:
                    server.corrupt_first.discard(key)
                    data = bytes(len(data))  # zeros: right size, not an archive
                if server.ignore_range:
                    rng = None
                start = int(rng.split("=")[1].split("-")[0]) if rng else 0
                body = data[start:]
                if rng and key in server.bad_range_first:  # a broken mirror: the right length, wrong bytes
                    server.bad_range_first.discard(key)
                    body = data[: len(data) - start]
                self.send_response(206 if rng else 200)
                if rng:
                    self.send_header("Content-Range", f"bytes {start}-{len(data) - 1}/{len(data)}")
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                if server.stall_after is not None and len(body) > server.stall_after:
                    self.wfile.write(body[: server.stall_after])
                    self.wfile.flush()
                    server.stop.wait(10)  # stalls past the client's timeout
                    return
                drop = server.drops.pop(0) if server.drops else None
                if drop is not None:
                    self.wfile.write(body[:drop])
                    self.wfile.flush()
                    self.close_connection = True
                    return
                if key in server.cut_first:
                    server.cut_first.discard(key)
                    self.wfile.write(body[: len(body) // 2])
                    self.wfile.flush()
                    self.close_connection = True
                    return
                self.wfile.write(body)

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/DGRL/"
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        self.httpd.shutdown()
        self.httpd.server_close()


def test_download_resumes_refetches_corrupt_and_extracts_release_layout(tmp_path):
    files = {f"DGRL/1M/expert/{g}.tar.xz": _game_archive(tmp_path, g) for g in ("bigfish", "coinrun", "maze")}
    root = tmp_path / "data" / "procgen"
    with _Server(files) as server:
        server.cut_first.add("DGRL/1M/expert/coinrun.tar.xz")  # interrupted transfer
        server.corrupt_first.add("DGRL/1M/expert/maze.tar.xz")  # corrupt archive
        folders = dl.download(
            "1M_E", ["bigfish", "coinrun", "maze"], root, base_url=server.url, build_stores=False
        )
        gets = list(server.gets)
    for game in ("bigfish", "coinrun", "maze"):
        assert folders[game] == root / "1M_E" / game
        names = sorted(p.name for p in folders[game].iterdir())
        assert len(names) == 3 and all(parse_episode_name(n).length >= 5 for n in names)
        episode = load_episode(folders[game] / names[0])
        assert episode["observations"].shape[1:] == (64, 64, 3)
    # the interrupted transfer was resumed with a Range request, not restarted
    coinrun = [r for k, r in gets if k.endswith("coinrun.tar.xz")]
    assert coinrun[0] is None and coinrun[1] is not None and coinrun[1].startswith("bytes=")
    # the corrupt archive was fetched again, from the start
    assert [r for k, r in gets if k.endswith("maze.tar.xz")] == [None, None]
    # archives and partial folders are cleaned up
    assert not any((root / "_archives").iterdir())
    assert not [p for p in (root / "1M_E").iterdir() if p.name.startswith(".")]


def test_second_run_skips_finished_games(tmp_path):
    files = {"DGRL/10M/heist.tar.xz": _game_archive(tmp_path, "heist", 2)}
    root = tmp_path / "procgen"
    with _Server(files) as server:
        dl.download("10M", ["heist"], root, base_url=server.url, build_stores=False)
        dl.download("10M", ["heist"], root, base_url=server.url, build_stores=False)
        assert len(server.gets) == 1


def test_single_level_tar_holds_all_games_and_is_converted_to_stores(tmp_path):
    members = {}
    for game in ("ninja", "miner"):
        for p in _episode_files(tmp_path / "src", game, 2):
            members[f"100k_procgen_dataset_40/{game}/{p.name}"] = p.read_bytes()
    members["100k_procgen_dataset_40/README.txt"] = b"not an episode"
    root = tmp_path / "data" / "procgen"
    with _Server({"DGRL/100k_procgen_dataset_40.tar": _tar(members, "w")}) as server:
        folders = dl.download("level_40_E", ["ninja"], root, base_url=server.url)
    assert sorted(folders) == ["ninja"] and len(list(folders["ninja"].iterdir())) == 2
    assert not (root / "level_40_E" / "miner").exists()  # only the requested games
    store = EpisodeStore.open(tmp_path / "data" / "stores" / "procgen" / "level_40_E" / "ninja")
    assert store.num_episodes == 2 and store.game == "ninja"


def test_unsafe_members_are_refused(tmp_path):
    evil = _tar({"bigfish/../../escaped.npy": b"x", "bigfish/ok.npy": b"y"})
    root = tmp_path / "procgen"
    with _Server({"DGRL/1M/expert/bigfish.tar.xz": evil}) as server:
        with pytest.raises(dl.DownloadError, match="unsafe member"):
            dl.download("1M_E", ["bigfish"], root, base_url=server.url, build_stores=False)
    assert not (tmp_path / "escaped.npy").exists() and not (root / "1M_E" / "bigfish").exists()


def test_unknown_category_lists_the_valid_ones(capsys):
    with pytest.raises(ValueError, match="valid categories") as err:
        dl.download("2M_E", None, "/nonexistent")
    for category in dl.CATEGORIES:
        assert category in str(err.value)
    assert dl.main(["--category", "expert", "--root", "/nonexistent"]) == 2
    assert "1M_E" in capsys.readouterr().err


def test_missing_archive_is_a_clear_error(tmp_path):
    with _Server({}) as server:
        with pytest.raises(dl.DownloadError, match="404"):
            dl.download("1M_S", ["miner"], tmp_path, base_url=server.url, build_stores=False, retries=0)


def test_torchrl_layout_urls():
    (archive,) = dl.archives_for("level_1_S", ("miner",), "http://host/DGRL", layout="torchrl")
    assert archive.url == "http://host/DGRL/Procgen/Datasets/Compressed/100k/level_1/suboptimal/miner.tar.xz"


# ----------------------------------------------------------------------------------------------------
# Issue 22: what a broken mirror, a stalled server or a bad archive did
# ----------------------------------------------------------------------------------------------------

COINRUN = "DGRL/1M/expert/coinrun.tar.xz"


def test_a_full_size_but_corrupt_archive_is_refetched_not_reused(tmp_path):
    """A mirror that answered the resume with the wrong bytes left a full-size .tar.xz that failed with
    "Corrupt input data" (an LZMAError, not caught) on every rerun, even with --force."""
    good = _game_archive(tmp_path, "coinrun")
    root = tmp_path / "procgen"
    with _Server({COINRUN: good}) as server:
        server.cut_first.add(COINRUN)  # half, then the resume...
        server.bad_range_first.add(COINRUN)  # ...gets the wrong bytes: full size, corrupt xz stream
        folders = dl.download("1M_E", ["coinrun"], root, base_url=server.url, build_stores=False, retries=1)
        assert len(list(folders["coinrun"].iterdir())) == 3
        # a damaged archive kept from before (--keep-archives) is discarded too, with or without --force
        kept = root / "_archives" / "1M_E_coinrun.tar.xz"
        for force in (False, True):
            if not force:
                shutil.rmtree(folders["coinrun"])
            kept.write_bytes(good[: len(good) // 2] + good[: len(good) - len(good) // 2])
            before = len(server.gets)
            dl.download("1M_E", ["coinrun"], root, base_url=server.url, build_stores=False, force=force,
                        keep_archives=True)  # fmt: skip
            assert len(server.gets) == before + 1 and kept.read_bytes() == good
            assert len(list(folders["coinrun"].iterdir())) == 3


def test_a_stalled_server_makes_progress_at_every_attempt(tmp_path):
    """A server that sends 20 kB and then stalls: each attempt used to keep 0 bytes (read(1 MiB) lost the
    partial block at the timeout), so it never finished. Bytes are kept as they come, and an attempt that
    brought some does not count as a failed one."""
    archive = _game_archive(tmp_path, "coinrun")
    assert len(archive) > 4 * 20_000
    with _Server({COINRUN: archive}) as server:
        server.stall_after = 20_000
        folders = dl.download(
            "1M_E", ["coinrun"], tmp_path / "p", base_url=server.url, build_stores=False, retries=0,
            timeout=0.3,
        )  # fmt: skip
        gets = [r for k, r in server.gets if k == COINRUN]
    assert len(list(folders["coinrun"].iterdir())) == 3
    assert len(gets) >= 4 and gets[0] is None and all(r.startswith("bytes=") for r in gets[1:])


@pytest.mark.parametrize("content_type", ["text/html", "application/octet-stream"])
def test_an_html_error_page_is_one_line(tmp_path, content_type, capsys):
    with _Server({COINRUN: b"unused"}) as server:
        server.html.add(COINRUN)
        server.html_type = content_type
        code = dl.main(["--category", "1M_E", "--games", "coinrun", "--root", str(tmp_path / "p"),
                        "--base-url", server.url, "--no-store"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2
    assert "web page" in err and "--base-url" in err and "run the same command again" not in err
    assert err.count("\n") == 1, err  # one line (was tarfile's list of every method it tried)
    assert not any((tmp_path / "p" / "_archives").iterdir())  # the page is not kept as the archive


def test_connection_refused_names_the_url(tmp_path, capsys):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # closed again: nothing listens there
    url = f"http://127.0.0.1:{port}/DGRL/"
    code = dl.main(["--category", "1M_E", "--games", "coinrun", "--root", str(tmp_path / "p"),
                    "--base-url", url, "--no-store", "--retries", "0"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and f"cannot reach {url}1M/expert/coinrun.tar.xz" in err and "--base-url" in err
    assert err.count("\n") == 1, err


def test_unsafe_archive_refusal_does_not_advise_running_again(tmp_path, capsys):
    evil = _tar({"bigfish/../../escaped.npy": b"x"})
    with _Server({"DGRL/1M/expert/bigfish.tar.xz": evil}) as server:
        code = dl.main(["--category", "1M_E", "--games", "bigfish", "--root", str(tmp_path / "p"),
                        "--base-url", server.url, "--no-store"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "unsafe member" in err and "nothing was extracted" in err
    assert "run the same command again" not in err


def test_duplicate_members_are_skipped_and_counted(tmp_path, caplog):
    """Two members with one file name: the second silently replaced the first and the log counted 4 files
    where 3 were on disk."""
    files = _episode_files(tmp_path / "src", "bigfish", 3)
    members = {f"a/bigfish/{p.name}": p.read_bytes() for p in files}
    members[f"b/bigfish/{files[0].name}"] = files[0].read_bytes()  # the same bytes again
    members[f"c/bigfish/{files[1].name}"] = files[2].read_bytes()  # other bytes, same name
    with _Server({"DGRL/1M/expert/bigfish.tar.xz": _tar(members)}) as server:
        with caplog.at_level("INFO", logger="gendgrl.download"):
            folders = dl.download(
                "1M_E", ["bigfish"], tmp_path / "p", base_url=server.url, build_stores=False
            )
    on_disk = sorted(p.name for p in folders["bigfish"].iterdir())
    assert on_disk == sorted(p.name for p in files)
    assert (folders["bigfish"] / files[1].name).read_bytes() == files[1].read_bytes()  # the first is kept
    assert "1M_E/bigfish: 3 episode files" in caplog.text
    assert "skipped 2 archive members with the file name of an earlier one (1 with different" in caplog.text


def test_a_full_disk_while_fetching_is_one_line_and_keeps_the_bytes(tmp_path, monkeypatch, capsys):
    import builtins
    import errno

    class FullDisk:
        def __init__(self, f):
            self.f = f

        def write(self, data):  # the disk fills at 30,000 bytes, whatever sizes the chunks arrive in
            room = 30_000 - self.f.tell()
            if len(data) > room:
                self.f.write(data[:room])
                raise OSError(errno.ENOSPC, "No space left on device")
            return self.f.write(data)

        def __getattr__(self, name):
            return getattr(self.f, name)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.f.close()

    def fake_open(path, *args, **kwargs):
        f = builtins.open(path, *args, **kwargs)
        return FullDisk(f) if str(path).endswith(".part") else f

    monkeypatch.setattr(dl, "open", fake_open, raising=False)
    archive = _game_archive(tmp_path, "coinrun")
    with _Server({COINRUN: archive}) as server:
        code = dl.main(["--category", "1M_E", "--games", "coinrun", "--root", str(tmp_path / "p"),
                        "--base-url", server.url, "--no-store"])  # fmt: skip
        gets = len(server.gets)
    err = capsys.readouterr().err
    part = tmp_path / "p" / "_archives" / "1M_E_coinrun.tar.xz.part"
    assert code == 2 and err.count("\n") == 1, err
    assert f"writing {part} failed: No space left on device; free some space" in err
    kept = part.read_bytes()
    assert gets == 1 and len(kept) == 30_000  # not retried; the bytes written stay for the rerun
    assert archive.startswith(kept)


# ------------------------------------------------------------------------- bounded attempts (issue 32)


def test_a_server_that_ignores_range_and_drops_gets_retries_then_one_line(tmp_path, capsys):
    """It sends the file from its start and drops at the same byte every time: the first attempt keeps
    bytes, every later one gets no further and counts, so --retries 2 means 1 + 3 GETs, then one line
    naming the URL (it used to loop for ever: "an attempt that brought bytes does not count")."""
    archive = _game_archive(tmp_path, "coinrun")
    with _Server({COINRUN: archive}) as server:
        server.ignore_range = True
        server.drops = [len(archive) // 3] * 50
        code = dl.main(["--category", "1M_E", "--games", "coinrun", "--root", str(tmp_path / "p"),
                        "--base-url", server.url, "--no-store", "--retries", "2"])  # fmt: skip
        gets = [r for k, r in server.gets if k == COINRUN]
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert f"{server.url}{COINRUN.removeprefix('DGRL/')}" in err and "ignores Range" in err
    assert len(gets) == 4
    assert "run the same command again" not in err  # it cannot resume: a rerun gets no further


def test_a_dropping_server_gives_up_with_one_consistent_line(tmp_path, capsys):
    # the attack: the last line ended "...TimeoutError); will resume; run the same command again to resume"
    archive = _game_archive(tmp_path, "coinrun")
    with _Server({COINRUN: archive}) as server:
        server.drops = [0] * 50  # every attempt ends before its first byte
        code = dl.main(["--category", "1M_E", "--games", "coinrun", "--root", str(tmp_path / "p"),
                        "--base-url", server.url, "--no-store", "--retries", "1"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert "giving up after 2 failed attempts" in err and "will resume" not in err
    assert err.rstrip().endswith("; run the same command again to resume")


def test_a_server_that_ignores_range_still_finishes_while_each_attempt_gets_further(tmp_path):
    archive = _game_archive(tmp_path, "coinrun")
    with _Server({COINRUN: archive}) as server:
        server.ignore_range = True
        server.drops = [len(archive) // 4, len(archive) // 2, 3 * len(archive) // 4]
        folders = dl.download("1M_E", ["coinrun"], tmp_path / "p", base_url=server.url, build_stores=False,
                              retries=0)  # fmt: skip
    assert len(list(folders["coinrun"].iterdir())) == 3  # read past the kept bytes, not written twice


def test_an_html_body_as_octet_stream_with_the_full_size_in_head_fails_at_once(tmp_path, capsys):
    """HEAD says the archive's size, GET sends a web page as application/octet-stream: each attempt used to
    keep the page's bytes and 'resume' without end. The page is recognised in the first bytes."""
    archive = _game_archive(tmp_path, "coinrun")
    with _Server({COINRUN: archive}) as server:
        server.html.add(COINRUN)
        server.html_type, server.html_head_full = "application/octet-stream", True
        code = dl.main(["--category", "1M_E", "--games", "coinrun", "--root", str(tmp_path / "p"),
                        "--base-url", server.url, "--no-store", "--retries", "3"])  # fmt: skip
        gets = [r for k, r in server.gets if k == COINRUN]
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "web page" in err, err
    assert len(gets) == 1 and not any((tmp_path / "p" / "_archives").iterdir())
