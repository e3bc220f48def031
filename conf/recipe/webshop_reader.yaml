# WebShop: the page-reading demonstrator (gendgrl.envs.webshop.reader), the default source of generated
# demonstrations: it sees what a policy sees (the instruction and the page), picks the visible result that best
# matches the instruction and pages on only when none matches; one episode per training goal (as many as the
# paper's 398 human train episodes).
name: webshop_reader
kind: reader
episodes: 400
noise: human     # human | none | {bad_query, misread, wrong_option, skip_option, browse, random_click, threshold, max_pages}
split: train
validation_episodes: 40  # then on validation goals: held out from training, BC's val/accuracy_<kind>
seed: 0
