# @package _global_
# BCQ on WebShop: gen_dgrl's train_choice_bcq.py, the paper's WebShop table for human demonstrations
# (IL datasets: threshold 0.9, target_update_freq 1000, in conf/algo_dataset/bcq_webshop_il_*.yaml).
algo:
  batch_size: 1
  epochs: 15
  precision: auto
  bf16_validated: false   # the text scorer is not validated in bf16: auto resolves to 32-true
  webshop_module:
    _target_: gendgrl.algos.webshop.WebShopBCQ
    encoder: minilm
    encoder_layers: null       # keep only the first N transformer layers (null = all; webshop_mini: 2)
    lr: 5.0e-5
    gamma: 0.99
    threshold: 0.5             # bcq_alpha
    target_update: webshop     # every target_update_freq updates: copy BERT, Polyak the heads with tau
    target_update_freq: 100
    tau: 0.005
    lr_schedule: linear
    step_schedule: lightning   # an update after every 32 micro-batches (trainer.accumulate_grad_batches) and
                               # at the epoch's end; original: at micro-batches 0, 32, ... and the last
    rollout_action_tokens: 128 # actions are cut to this many tokens when acting (the original's test.py: 512)
