"""The original agent interface checked by use: tests/webshop/original_agent.py, written for
princeton-nlp/WebShop with only its import line changed, runs against this project's text environment."""

from pathlib import Path

import pytest
from original_agent import make_server, run

from gendgrl.envs.webshop.text_env import SimBrowser, SimServer, WebAgentTextEnv, WebEnv, webenv_args


def test_the_agent_script_differs_from_an_original_one_only_in_its_import_line():
    source = Path(__file__).with_name("original_agent.py").read_text().splitlines()
    imports = [line for line in source if line.startswith(("import ", "from "))]
    assert imports == ["from gendgrl.envs.webshop.text_env import SimServer, WebAgentTextEnv"]
    assert source[source.index(imports[0]) - 1] == (
        "# the original: from web_agent_site.envs.web_agent_text_env import SimServer, WebAgentTextEnv"
    )


def test_an_agent_written_for_webshop_runs_against_this_env(catalogue_dir, shop):
    server = shop  # make_server(catalogue_dir) builds the same shop; the session's one is reused (fast)
    env, other, results = run(server)
    bought = [r for r in results if r["done"]]
    assert bought, "the agent bought nothing"
    for r in bought:
        record = r["record"]
        assert record["done"] and record["reward"] == r["reward"] and 0.0 <= r["reward"] <= 1.0
        assert record["asin"] == r["asin"].upper() and r["asin"].upper() in record["asins"]
        assert set(record["verbose_info"]) >= {"r_type", "r_att", "r_price"}
        assert record["goal"]["instruction_text"] == r["instruction"]
        assert "Thank you for shopping with us!" in r["observation"]
        for _url, observation, from_html in r["pages"]:
            assert from_html == observation  # convert_html_to_text(state['html']) is the text_rich view
    # every session stays on the server, as the original keeps them: finished ones as they ended
    sessions = server.user_sessions
    assert {"0", "1", "2"} <= set(sessions) and sessions["0"]["done"] == results[0]["done"]
    assert sessions[other.session]["keywords"] is None  # the other env's fresh session, read live
    assert isinstance(env.browser, SimBrowser) and env.browser.session_id == env.session
    assert server.all_products[0]["asin"] in server.product_item_dict

    env.reset(session=1)  # the browser acts on the page without the env's history
    assert env.browser.search(["red", "shoes"]) == {"reward": 0.0, "done": False}
    assert "/search_results/" in env.browser.current_url and env.browser.page_source.startswith("<")

    simple = WebAgentTextEnv(observation_mode="text", server=server)
    obs, _ = simple.reset(0)
    assert simple.convert_html_to_text(simple.state["html"], simple=True) == obs


def test_simserver_builds_a_shared_shop_and_refuses_what_the_env_applies(catalogue_dir, tmp_path):
    with pytest.raises(ValueError, match="pass filter_goals, limit_goals and show_attrs to WebAgentTextEnv"):
        SimServer("http://127.0.0.1:3000", catalogue_dir, limit_goals=5)
    server = make_server(catalogue_dir)
    assert len(server.all_products) == 200 and not server.goals.human_goals  # the original's default


def test_assigned_instruction_text_replaces_what_every_session_shows(shop):
    env = WebAgentTextEnv(observation_mode="text_rich", server=shop)
    shop.assigned_instruction_text = "i want a red lipstick, and price lower than 20.00 dollars"
    try:
        obs, _ = env.reset(session=4)
        assert "i want a red lipstick" in obs and env.get_instruction_text().startswith("i want a red")
        assert shop.goals[4]["instruction_text"] != env.get_instruction_text()  # the shop's goal unchanged
    finally:
        shop.assigned_instruction_text = None
    obs, _ = env.reset(session=4)
    assert shop.goals[4]["instruction_text"] in obs


def test_webenv_args_returns_parse_known_args_tuple(shop):
    args, unknown = webenv_args()
    assert unknown == [] and args.step_limit == 100 and webenv_args()[0].state_format == "text_rich"
    env = WebEnv(webenv_args()[0], split="test", server=shop)
    obs, info = env.reset(env.goal_idxs[0])
    assert info["valid"][0].startswith("search[")
