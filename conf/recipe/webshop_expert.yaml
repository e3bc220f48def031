# WebShop: the scripted expert (gendgrl.envs.webshop.expert) with noise calibrated to the paper's human
# demonstrations, one episode per training goal (as many as the paper's 398 human train episodes).
name: webshop_expert
kind: expert
episodes: 400
noise: human     # human | none | {bad_query: .., distractor: .., wrong_option: .., skip_option: .., ...}
split: train
seed: 0
