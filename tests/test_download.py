"""gendgrl-download against a local HTTP server that serves archives in the release format."""

from __future__ import annotations

import io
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


class _Server:
    """Serves `files` (url path -> bytes) with HEAD, Range, and scripted faults for the first GETs."""

    def __init__(self, files: dict[str, bytes]):
        self.files = files
        self.cut_first: set[str] = set()  # first GET sends half the body, then closes
        self.corrupt_first: set[str] = set()  # first GET sends garbage of the right size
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
                if key in server.corrupt_first:
                    server.corrupt_first.discard(key)
                    data = bytes(len(data))  # zeros: right size, not an archive
                start = int(rng.split("=")[1].split("-")[0]) if rng else 0
                body = data[start:]
                self.send_response(206 if rng else 200)
                if rng:
                    self.send_header("Content-Range", f"bytes {start}-{len(data) - 1}/{len(data)}")
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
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
