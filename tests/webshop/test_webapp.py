"""The web app through Flask's test client: a person's session is recorded exactly as an agent's rollout would
record the same actions, replays to the same reward, and every bad request is refused without touching the
dataset file."""

import json
import re
import threading

import pytest

from gendgrl.data.webshop_episodes import WebShopEpisode, read_episodes
from gendgrl.envs.webshop.rollout import run_episode
from gendgrl.webapp import create_app
from gendgrl.webapp.cli import main as cli_main
from gendgrl.webapp.replay import replay
from gendgrl.webapp.shopping import shopping_env


def find_plan(shop, with_options=True, skip=0):
    """A goal whose product is on the first results page of its query, and the clicks that buy it exactly."""
    env = shopping_env(shop)
    for goal_index in range(len(shop.goals)):
        env.reset(goal_index)
        goal = env.goal
        env.step(f"search[{goal['query']}]")
        values = {v for vs in shop.catalogue.by_asin[goal["asin"]]["options"].values() for v in vs}
        options = [o for o in goal["goal_options"] if o in values]
        if goal["asin"].lower() in env.page.clickables and (bool(options) == with_options):
            if skip:
                skip -= 1
                continue
            return goal_index, goal["query"], [goal["asin"].lower(), *options, "buy now"]
    raise AssertionError("no goal of the fixture shop is reachable from its query")


class Shopper:
    """A person at a browser, through the test client: reads the page's step, uses the page's controls."""

    def __init__(self, app, goal_index):
        self.client = app.test_client()
        response = self.client.get(f"/start?goal={goal_index}")
        assert response.status_code == 303, response.get_data(as_text=True)
        self.url = response.location

    def page(self) -> str:
        return self.client.get(self.url).get_data(as_text=True)

    def step(self) -> str:
        return re.search(r'name="step" value="(\d+)"', self.page()).group(1)

    def search(self, query, step=None):
        return self.client.post(self.url, data={"search_query": query, "step": step or self.step()})

    def click(self, text, step=None, post=False):
        fields = {"click": text, "step": step or self.step()}
        return (
            self.client.post(self.url, data=fields)
            if post
            else self.client.get(self.url, query_string=fields)
        )


def shop_through(app, goal_index, query, clicks):
    shopper = Shopper(app, goal_index)
    assert shopper.search(query).status_code == 303
    for i, text in enumerate(clicks):
        assert shopper.click(text, post=i % 2 == 1).status_code == 303  # links by GET, buttons by POST
    return shopper


def test_a_session_is_recorded_as_an_agent_rollout_and_replays(shop, tmp_path):
    goal_index, query, clicks = find_plan(shop)
    record = tmp_path / "demos.jsonl"
    app = create_app(shop, record_path=record)
    shopper = shop_through(app, goal_index, query, clicks)
    notice = re.search(r'id="app-notice"[^>]*>(.*?)</div>', shopper.page(), re.S).group(1)
    assert "Reward 1.000" in notice and "episode 1 of" in notice

    [episode] = read_episodes(record)
    assert episode.extra == {"goal_index": goal_index}
    # What the agents' recorder writes for the same actions (14's rollout), field for field.
    actions = iter(episode.actions)
    agent = run_episode(shopping_env(shop), goal_index, lambda env: next(actions), record=True).episode
    assert agent.to_record() == {k: v for k, v in episode.to_record().items() if k != "goal_index"}
    assert episode.rewards[-1] == 10.0 and episode.action_idxs[0] == -1 and min(episode.action_idxs[1:]) >= 0

    run = replay(shop, episode)
    assert run.purchased and run.reward == 1.0 and run.reward_matches and run.diverged_at is None
    assert [f.page.kind for f in run.frames] == ["search", "results", "item", *["item"] * (len(clicks) - 2),
                                                 "done"]  # fmt: skip
    client = app.test_client()
    last = client.get(f"/replay/0/0?step={len(run.frames) - 1}").get_data(as_text=True)
    assert 'id="reward-verdict">same as recorded<' in last and 'id="replay-reward">1<' in last
    first = client.get("/replay/0/0").get_data(as_text=True)
    assert 'class="form-control replay-next"' in first and f'value="{query}"' in first and "disabled" in first


def test_bad_requests_are_refused_and_change_nothing(shop, tmp_path):
    goal_index, query, clicks = find_plan(shop)
    record = tmp_path / "demos.jsonl"
    app = create_app(shop, record_path=record)
    client = app.test_client()
    for goal, message in (("99999", "unknown goal index '99999'"), ("-1", "unknown goal index '-1'"),
                          ("abc", "unknown goal index 'abc'")):  # fmt: skip
        response = client.get(f"/start?goal={goal}")
        assert response.status_code == 400 and message in response.get_data(as_text=True)
    assert "unknown or empty split 'nope'" in client.get("/start?split=nope").get_data(as_text=True)
    assert client.get("/shop/not-a-session").status_code == 404

    shopper = Shopper(app, goal_index)
    assert shopper.click("buy now").status_code == 400  # no such control on the search page
    response = shopper.search("   ")
    assert response.status_code == 400 and "search box is empty" in response.get_data(as_text=True)
    assert "cannot contain '['" in shopper.search("a]b").get_data(as_text=True)
    shopper.search(query)
    before = shopper.page()
    cases = [
        (shopper.click("b0nothere0"), 400, "'b0nothere0' is not a control of this page"),
        (shopper.click("search"), 400, "'search' is not a control of this page"),
        (shopper.search("shoes"), 400, "no search box"),
        (
            shopper.click(clicks[0], step="0"),
            409,
            "out of date: it was shown at step 0, the session is at step 1",
        ),
        (shopper.client.post(shopper.url, data={"click": clicks[0]}), 400, "no valid 'step' field"),
        (shopper.client.post(shopper.url, data={"step": "1"}), 400, "names no action"),
    ]
    for response, status, message in cases:
        text = response.get_data(as_text=True)
        assert response.status_code == status and message in text, text
        assert 'id="continue"' in text  # a way back to the current page
    assert shopper.page() == before and not record.exists()


def test_unfinished_and_evicted_sessions_write_nothing(shop, tmp_path):
    goal_index, query, clicks = find_plan(shop)
    record = tmp_path / "demos.jsonl"
    app = create_app(shop, record_path=record, max_sessions=1, step_limit=3)
    first = Shopper(app, goal_index)
    first.search(query)
    first.click(clicks[0])
    second = Shopper(app, goal_index)  # the store holds one session: the first is dropped, unsaved
    assert first.client.get(first.url).status_code == 404
    second.search(query)
    second.click(clicks[0])
    second.click("< prev")  # the third step reaches the step limit without a purchase
    assert "nothing was recorded" in second.page()
    assert second.click(clicks[0]).status_code == 409
    assert not record.exists()


def test_concurrent_sessions_append_whole_records(shop, tmp_path):
    plans = [find_plan(shop, skip=k) for k in range(3)]
    record = tmp_path / "demos.jsonl"
    app = create_app(shop, record_path=record)
    errors = []

    def run(plan):
        try:
            for _ in range(2):
                shop_through(app, *plan)
        except Exception as exc:  # surfaced below
            errors.append(exc)

    threads = [threading.Thread(target=run, args=(plan,)) for plan in plans]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    lines = record.read_text().splitlines()
    assert len(lines) == 6 and all(json.loads(line)["rewards"][-1] == 10.0 for line in lines)
    assert sorted(json.loads(line)["goal_index"] for line in lines) == sorted([p[0] for p in plans] * 2)


def test_a_double_submit_takes_the_action_once(shop, tmp_path):
    goal_index, query, clicks = find_plan(shop)
    app = create_app(shop, record_path=tmp_path / "demos.jsonl")
    shopper = Shopper(app, goal_index)
    shopper.search(query)
    statuses = []
    barrier = threading.Barrier(2)

    def submit():
        client = app.test_client()
        barrier.wait()
        statuses.append(client.get(shopper.url, query_string={"click": clicks[0], "step": "1"}).status_code)

    threads = [threading.Thread(target=submit) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(statuses) == [303, 409]
    assert app.sessions.get(shopper.url.rsplit("/", 1)[1]).step == 2


def test_replay_flags_a_file_that_does_not_fit_this_shop(shop, tmp_path):
    goal_index, query, clicks = find_plan(shop)
    record = tmp_path / "demos.jsonl"
    app = create_app(shop, record_path=record)
    shop_through(app, goal_index, query, clicks)
    [episode] = read_episodes(record)
    tampered = episode.to_record()
    tampered["states"][1] = tampered["states"][1].replace("Page 1", "Page 7")
    tampered["rewards"][-1] = 5.0
    del tampered["goal_index"]  # found through its first state, as in WebShop's own files
    other = tmp_path / "other.jsonl"
    other.write_text(json.dumps(tampered) + "\n")
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"states": ["x"], "actions": []}\n')
    foreign = tmp_path / "foreign.jsonl"
    foreign.write_text(
        WebShopEpisode(["WebShop\nInstruction: \nbuy a unicorn\n"], [[]], [-1], ["search[x]"]).to_json()
        + "\n"
    )
    app = create_app(shop, replay_paths=[other, bad, foreign])
    client = app.test_client()
    page = client.get("/replay/0/0?step=1").get_data(as_text=True)
    assert 'id="replay-diverged"' in page
    last = client.get(f"/replay/0/0?step={len(episode)}").get_data(as_text=True)
    assert "DIFFERS from the recorded reward" in last
    response = client.get("/replay/1/0")
    assert response.status_code == 422 and "missing available_actions, action_idxs" in response.get_data(
        as_text=True
    )
    response = client.get("/replay/2/0")
    assert response.status_code == 422 and "none of this shop's" in response.get_data(as_text=True)
    assert client.get("/replay/0/0?step=99").status_code == 400
    assert client.get("/replay/0/5").status_code == 404


def test_cli_refuses_bad_arguments_before_loading_the_shop(tmp_path, capsys):
    bad = tmp_path / "bad.jsonl"
    bad.write_text("not json\n")
    cases = [
        (
            ["serve", "--replay", str(bad)],
            f"--replay {bad} is not a WebShop episode file: {bad}:1: not valid JSON",
        ),
        (["serve", "--replay", str(tmp_path / "none.jsonl")], "no such file"),
        (["serve", "--record", str(bad)], "record into a new file"),
        (["serve", "--record", str(tmp_path / "no" / "dir.jsonl")], "does not exist; create it first"),
        (["serve", "--catalogue", str(tmp_path / "nope")], "is not a folder"),
        (["serve", "--step-limit", "-1"], "--step-limit must be >= 0"),
    ]
    for argv, message in cases:
        with pytest.raises(SystemExit) as exc:
            cli_main(argv)
        assert message in str(exc.value), exc.value
    with pytest.raises(SystemExit):
        cli_main(["serve", "--port", "http"])
    assert "port must be 0..65535" in capsys.readouterr().err


def test_app_options_are_checked(shop):
    with pytest.raises(ValueError, match="goal 99999 is not a goal of this shop"):
        create_app(shop, goal=99999)
    with pytest.raises(ValueError, match="unknown split 'dev'"):
        create_app(shop, split="dev")
    with pytest.raises(ValueError, match="images must be"):
        create_app(shop, images="none")
    client = create_app(shop).test_client()
    assert client.get("/image/B0NOTHERE0.svg").status_code == 404
    asin = shop.catalogue.products[0]["asin"]
    assert client.get(f"/image/{asin}.svg").mimetype == "image/svg+xml"


def test_an_agent_episode_from_the_baseline_env_replays_to_its_reward(shop, tmp_path):
    """Episodes that agents record (the baseline wrapper: cut action lists, no goal_index) replay too."""
    from gendgrl.data.webshop_episodes import write_episodes
    from gendgrl.envs.webshop import WebShopEnv

    goal_index, query, clicks = find_plan(shop, with_options=False)
    env = WebShopEnv.baseline(shop)
    actions = iter([f"search[{query}]"])

    def decide(env):  # search, then the first product on the page, then buy whatever it is
        if env.page_kind == "results":
            return next(a for a in env.valid_actions() if a.startswith("click[item - "))
        return next(actions, "click[buy now]")

    episodes = []
    for goal in (goal_index, (goal_index + 1) % len(shop.goals)):
        result = run_episode(env, goal, decide, record=True)
        assert result.purchased
        episodes.append((result, result.episode))
        actions = iter([f"search[{shop.goals[(goal_index + 1) % len(shop.goals)]['query']}]"])
    path = tmp_path / "eval_episodes.jsonl"
    write_episodes(path, [e for _, e in episodes])
    for (result, _), episode in zip(episodes, read_episodes(path)):
        assert "goal_index" not in episode.extra
        run = replay(shop, episode)
        assert (run.goal_index, run.reward, run.reward_matches) == (result.goal_index, result.reward, True)
        assert run.diverged_at is None
    page = create_app(shop, replay_paths=[path]).test_client().get("/replay").get_data(as_text=True)
    assert page.count('class="episode"') == 2
