"""Regression tests from an adversarial pass over the WebShop data files, the conversion and the web app:
malformed JSONL (nulls, non-UTF-8 bytes, deep nesting, a BOM, a torn last line), a conversion killed
half-way or run twice at once, a failed append, tampered requests ('²' as a number, control characters) and
a bad replay file among good ones."""

import errno
import json
import multiprocessing
import os
import re
import time

import pytest

from gendgrl.data import webshop as webshop_data
from gendgrl.data import webshop_episodes
from gendgrl.data.cli import main as dataset_cli
from gendgrl.data.webshop import WebShopStore, WebShopStoreError, convert_webshop
from gendgrl.data.webshop_episodes import (
    WebShopEpisode,
    WebShopEpisodeError,
    append_episode,
    iter_episodes,
    parse_line,
    read_episodes,
    write_episodes,
)
from gendgrl.webapp import create_app
from gendgrl.webapp import shopping as shopping_module
from gendgrl.webapp.cli import main as webshop_cli
from gendgrl.webapp.replay import ReplayError, find_goal


@pytest.fixture(scope="module")
def episodes(expert_episodes):
    return expert_episodes[:6]


@pytest.fixture
def jsonl(tmp_path, episodes):
    path = tmp_path / "demos.jsonl"
    write_episodes(path, episodes)
    return path


def record(episode) -> dict:
    return json.loads(episode.to_json())


# ------------------------------------------------------------------------------------------ the file format
@pytest.mark.parametrize("key", ["available_actions", "action_idxs", "actions"])
def test_a_null_or_string_where_a_list_belongs_is_a_clear_error(episodes, key):
    for value, kind in ((None, "null"), ("3", "string")):
        bad = {**record(episodes[0]), key: value}
        with pytest.raises(
            WebShopEpisodeError, match=f"f.jsonl:3: '{key}' must be a list .* got a JSON {kind}"
        ):
            parse_line(json.dumps(bad), "f.jsonl:3")


def test_bytes_that_are_not_utf8_name_their_line(tmp_path, episodes):
    path = tmp_path / "latin1.jsonl"
    lines = [
        episodes[0].to_json().encode(),
        episodes[1].to_json().replace("a", "\u00e4", 1).encode("latin-1"),
    ]
    path.write_bytes(b"\n".join(lines) + b"\n")
    with pytest.raises(WebShopEpisodeError, match=r"latin1.jsonl:2: byte 0xe4 at column \d+ is not UTF-8"):
        read_episodes(path)


def test_a_byte_order_mark_is_accepted_and_deep_nesting_refused(tmp_path, episodes):
    path = tmp_path / "bom.jsonl"
    path.write_text("\ufeff" + episodes[0].to_json() + "\n", encoding="utf-8")
    assert [e.actions for e in read_episodes(path)] == [episodes[0].actions]
    with pytest.raises(WebShopEpisodeError, match="nested too deeply"):
        parse_line("[" * 100_000 + "]" * 100_000, "deep.jsonl:1")


def test_a_torn_last_line_and_a_folder_say_what_to_do(tmp_path, jsonl):
    with jsonl.open("ab") as f:
        f.write(jsonl.read_bytes()[:200])  # what a writer killed mid-line leaves
    with pytest.raises(WebShopEpisodeError, match=r"demos.jsonl:7: .*last line is incomplete: delete it"):
        read_episodes(jsonl)
    (tmp_path / "store").mkdir()
    (tmp_path / "store" / "episodes.jsonl").write_text("")
    with pytest.raises(WebShopEpisodeError, match=r"is a folder.*use .*store/episodes.jsonl"):
        list(iter_episodes(tmp_path / "store"))


def test_a_failed_append_leaves_the_file_as_it_was(jsonl, episodes, monkeypatch):
    before = jsonl.read_bytes()
    real_write = os.write

    def disk_full(fd, data):  # half the line goes out, then the disk is full
        real_write(fd, bytes(data[: len(data) // 2]))
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(webshop_episodes.os, "write", disk_full)
    with pytest.raises(OSError, match="No space left"):
        append_episode(jsonl, episodes[0])
    monkeypatch.undo()
    assert jsonl.read_bytes() == before
    append_episode(jsonl, episodes[1])
    assert len(read_episodes(jsonl)) == len(episodes) + 1


# --------------------------------------------------------------------------------------------- conversion
def test_convert_reports_non_utf8_and_skips_it_with_skip_bad(tmp_path, jsonl, shop, capsys, monkeypatch):
    with jsonl.open("ab") as f:
        f.write(b'{"states": ["caf\xe9"]}\n')
    monkeypatch.setattr("gendgrl.envs.webshop.factory.make_shop", lambda cfg: shop)
    args = ["convert", "--format", "webshop", str(jsonl), str(tmp_path / "store")]
    assert dataset_cli(args) == 2
    assert "demos.jsonl:7: byte 0xe9 at column 17 is not UTF-8" in capsys.readouterr().err
    assert dataset_cli([*args, "--skip-bad"]) == 0
    assert WebShopStore(tmp_path / "store").meta["skipped"][0]["line"] == 7


def test_a_conversion_killed_before_its_meta_leaves_the_old_store(
    tmp_path, jsonl, shop, episodes, monkeypatch
):
    store = tmp_path / "store"
    convert_webshop(jsonl, store, shop=shop)
    old = {name: (store / name).read_bytes() for name in ("episodes.jsonl", "meta.json")}
    write_episodes(jsonl, episodes[::-1][:4])  # a changed source, converted again with --overwrite

    def killed(path, obj):
        raise KeyboardInterrupt

    monkeypatch.setattr(webshop_data, "atomic_write_json", killed)
    with pytest.raises(KeyboardInterrupt):
        convert_webshop(jsonl, store, shop=shop, overwrite=True)
    assert {name: (store / name).read_bytes() for name in old} == old  # not new episodes + old goals
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demos.jsonl", "store"]  # no leftovers


def _convert_in_child(src, dst, shop, queue):
    try:
        convert_webshop(src, dst, shop=shop)
        queue.put("ok")
    except WebShopStoreError as exc:
        queue.put(str(exc))


def test_two_conversions_of_one_destination_do_not_mix(tmp_path, shop, episodes, monkeypatch):
    """Both start before either finishes (a slowed goal lookup widens the window); one builds, the other
    waits for it and is told the store now exists; the store is one source's, whole."""
    a, b = tmp_path / "a.jsonl", tmp_path / "b.jsonl"
    write_episodes(a, episodes)
    write_episodes(b, episodes[::-1][:4])
    real_lookup = webshop_data.goal_lookup
    monkeypatch.setattr(webshop_data, "goal_lookup", lambda ins: (time.sleep(0.5), real_lookup(ins))[1])
    context = multiprocessing.get_context("fork")
    queue = context.Queue()
    children = [context.Process(target=_convert_in_child, args=(src, tmp_path / "store", shop, queue))
                for src in (a, b)]  # fmt: skip
    for child in children:
        child.start()
    for child in children:
        child.join(60)
    outcomes = sorted(queue.get(timeout=5) for _ in children)
    assert outcomes[1] == "ok" and "written meanwhile by another conversion" in outcomes[0], outcomes
    store = WebShopStore(tmp_path / "store")
    source = read_episodes(store.meta["source"])
    assert [e.states for e in store.episodes] == [e.states for e in source]
    instructions = [g["instruction_text"] for g in shop.goals.goals]
    lookup = real_lookup(instructions)
    assert store.goal_indices == [lookup[e.instruction] for e in store.episodes]


@pytest.mark.parametrize(
    ("meta", "message"),
    [
        ("{bad", "is not valid JSON"),
        ("[]", "holds a JSON list, not an object"),
        ({"num_goals": None}, "num_goals None is not a goal count"),
        ({"goal_indices": ["x"]}, r"goal_indices must be a list of goal indices in \[0, "),
    ],
)
def test_a_damaged_store_meta_is_a_clear_error(tmp_path, jsonl, shop, meta, message):
    store = tmp_path / "store"
    convert_webshop(jsonl, store, shop=shop)
    if isinstance(meta, dict):
        meta = json.dumps({**json.loads((store / "meta.json").read_text()), **meta})
    (store / "meta.json").write_text(meta)
    with pytest.raises(WebShopStoreError, match=message):
        WebShopStore(store)


# ---------------------------------------------------------------------------------------------- web app
def test_unicode_digits_are_refused_not_a_server_error(shop, jsonl):
    client = create_app(shop, replay_paths=[jsonl]).test_client()
    response = client.get("/start", query_string={"goal": "²"})
    assert response.status_code == 400 and "unknown goal index" in response.get_data(as_text=True)
    url = client.get("/start?goal=0").location
    response = client.post(url, data={"step": "²", "search_query": "shoes"})
    assert response.status_code == 400 and "no valid 'step' field" in response.get_data(as_text=True)
    assert client.get("/replay/0/0", query_string={"step": "²"}).status_code == 400
    with pytest.raises(SystemExit):
        webshop_cli(["serve", "--goal", "²"])  # argparse refuses it


def test_control_characters_in_a_search_are_refused(shop, tmp_path):
    record = tmp_path / "demos.jsonl"
    client = create_app(shop, record_path=record).test_client()
    url = client.get("/start?goal=0").location
    response = client.post(url, data={"step": "0", "search_query": "shoes\x00\x1b"})
    assert response.status_code == 400 and "control characters" in response.get_data(as_text=True)
    assert client.post(url, data={"step": "0", "search_query": "shoes"}).status_code == 303  # still at 0


def _buy_first_result(client, goal_index=0) -> str:
    url = client.get(f"/start?goal={goal_index}").location
    assert client.post(url, data={"step": "0", "search_query": "pack"}).status_code == 303
    page = client.get(url).get_data(as_text=True)
    asin = page.split('class="product-link" href="')[1].split("click=")[1].split("&")[0]
    assert client.get(url, query_string={"step": "1", "click": asin}).status_code == 303
    assert client.post(url, data={"step": "2", "click": "buy now"}).status_code == 303
    return client.get(url).get_data(as_text=True)


def test_a_failed_recording_is_reported_on_the_page(shop, tmp_path, monkeypatch):
    def disk_full(path, episode):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(shopping_module, "append_episode", disk_full)
    page = _buy_first_result(create_app(shop, record_path=tmp_path / "demos.jsonl").test_client())
    assert "Not saved" in page and "No space left on device" in page


def test_a_bad_replay_file_does_not_hide_the_good_ones(shop, tmp_path, jsonl):
    bad = tmp_path / "photo.jsonl"
    bad.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\xff")
    client = create_app(shop, replay_paths=[bad, jsonl]).test_client()
    response = client.get("/replay")
    text = response.get_data(as_text=True)
    assert response.status_code == 200 and "is not UTF-8" in text and text.count('class="episode"') == 6
    assert client.get("/replay/0/0").status_code == 422
    assert client.get("/replay/1/0").status_code == 200
    with pytest.raises(SystemExit, match="is not a WebShop episode file: .*is not UTF-8"):
        webshop_cli(["serve", "--replay", str(bad)])  # refused before the shop loads


def test_a_boolean_goal_index_is_not_goal_one(shop, episodes):
    episode = WebShopEpisode.from_record({**record(episodes[0]), "goal_index": True})
    with pytest.raises(ReplayError, match="goal_index True is not a goal of this shop"):
        find_goal(shop, episode)


# ------------------------------------------------------------------------------------ training data, queries
def test_an_il_dataset_without_its_checkpoint_stops_at_start_up(tmp_path):
    from gendgrl.data.modules import DatasetNotFoundError
    from gendgrl.datasets import webshop_data
    from gendgrl.runs import USER_ERRORS

    data = webshop_data("webshop_il_100", str(tmp_path / "store"), env={},
                        generate={"kind": "il", "checkpoint": str(tmp_path / "nope.ckpt")})  # fmt: skip
    with pytest.raises(DatasetNotFoundError, match=r"nope.ckpt' is not a file: train one with `python train"):
        data.check_available()
    assert issubclass(WebShopStoreError, USER_ERRORS)  # train.py prints store errors in one line


@pytest.mark.parametrize(
    ("content", "message"),
    [("{bad", "is not valid JSON"), ('{"a b": [null, "q"]}', "the queries of 'a b' are not all strings")],
)
def test_a_bad_query_table_is_a_clear_error(tmp_path, content, message):
    from gendgrl.envs.webshop.queries import make_query_fn

    (tmp_path / "map.json").write_text(content)
    with pytest.raises(ValueError, match=message):
        make_query_fn("lookup", tmp_path / "map.json")


def test_convert_checks_its_arguments_before_loading_the_shop(tmp_path, jsonl, shop, capsys, monkeypatch):
    def no_shop(cfg):
        raise AssertionError("the shop was loaded before the arguments were checked")

    monkeypatch.setattr("gendgrl.envs.webshop.factory.make_shop", no_shop)
    (tmp_path / "goals.json").write_text("{bad")
    convert = ["convert", "--format", "webshop", str(jsonl)]
    cases = {
        "--goals .*goals.json is not valid JSON": [
            str(tmp_path / "s1"),
            "--goals",
            str(tmp_path / "goals.json"),
        ],
        "--num-products must be >= 1": [str(tmp_path / "s2"), "--num-products", "0"],
    }
    for message, args in cases.items():
        assert dataset_cli(convert + args) == 2
        assert re.search(message, capsys.readouterr().err)
    monkeypatch.undo()
    convert_webshop(jsonl, tmp_path / "s3", shop=shop)
    monkeypatch.setattr("gendgrl.envs.webshop.factory.make_shop", no_shop)
    assert dataset_cli([*convert, str(tmp_path / "s3")]) == 2
    assert "already holds a WebShop store; pass --overwrite" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        dataset_cli([*convert, str(tmp_path / "s4"), "--tagger", "bogus"])


def test_info_on_an_episode_file_says_to_convert_it_first(jsonl, capsys):
    assert dataset_cli(["info", str(jsonl)]) == 2
    captured = capsys.readouterr()
    err = captured.out + captured.err
    assert "WebShop episode file, not a store" in err and "convert --format webshop" in err
