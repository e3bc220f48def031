"""An agent written the way a user of princeton-nlp/WebShop drives its text environment. Only the import line
differs from what it would be there; tests/webshop/test_original_agent.py runs it against this project's env.

It shares one server between two environments, searches the instruction, opens the first product whose
title it can read on the page, selects the options the instruction names, buys, and reads the session's
record off the server (what WebShop's baselines and analysis scripts do).
"""

# the original: from web_agent_site.envs.web_agent_text_env import SimServer, WebAgentTextEnv
from gendgrl.envs.webshop.text_env import SimServer, WebAgentTextEnv

STOPWORDS = {"i", "a", "an", "the", "and", "with", "for", "me", "am", "looking", "want", "need", "that", "is"}


def make_server(file_path=None, num_products=None):
    return SimServer("http://127.0.0.1:3000", file_path, num_products=num_products, human_goals=0)


def query_for(instruction):
    words = instruction.lower().split(", and price lower than")[0].replace(",", " ").split()
    return " ".join(w for w in words if w not in STOPWORDS)[:80]


def shop_once(env, session):
    """One episode; returns what the agent saw and got."""
    observation, info = env.reset(session=session)
    assert info is None
    seen = {"instruction": env.instruction_text, "pages": []}
    assert env.get_available_actions()["has_search_bar"]
    observation, reward, done, info = env.step(f"search[{query_for(env.instruction_text)}]")
    seen["pages"].append((env.state["url"], observation, env.convert_html_to_text(env.state["html"])))

    available = env.get_available_actions()
    assert not available["has_search_bar"]
    products = [c for c in available["clickables"] if c.upper() in env.server.product_item_dict]
    if not products:
        return seen | {"reward": 0.0, "done": False}
    session_record = env.server.user_sessions[env.session]
    assert session_record["keywords"] == query_for(env.instruction_text).split(" ")
    asin = products[0]
    title = env.server.product_item_dict[asin.upper()]["Title"]
    assert title in observation  # the page shows the product's title under its asin
    observation, reward, done, info = env.step(f"click[{asin}]")
    seen["pages"].append(
        (env.browser.current_url, observation, env.convert_html_to_text(env.browser.page_source))
    )

    instruction = env.instruction_text.lower()
    for text in env.text_to_clickable:
        if text not in {"buy now", "back to search", "< prev", "description", "features", "reviews"}:
            if f" {text} " in f" {instruction} ":
                observation, reward, done, info = env.step(f"click[{text}]")
    observation, reward, done, info = env.step("click[buy now]")
    record = env.server.user_sessions[env.session]
    return seen | {"reward": reward, "done": done, "record": record, "asin": asin, "observation": observation}


def run(server, sessions=(0, 1, 2)):
    env = WebAgentTextEnv(observation_mode="text_rich", server=server, num_products=None)
    other = WebAgentTextEnv(observation_mode="text", server=server)
    results = [shop_once(env, s) for s in sessions]
    other.reset(session=5)  # the second env's session sits beside the first's on the server
    return env, other, results
