# Shared by the WebShop dataset configs (not selectable on its own): gendgrl.data.webshop.
_target_: gendgrl.datasets.webshop_data  # a WebShopDataModule over the store this resolves to
name: ???
store_dir: ${paths.data_dir}/stores/webshop/${oc.select:env.tag,generated}/${.name}
raw_file: ${paths.data_dir}/webshop/${oc.select:env.tag,generated}/${.name}.jsonl  # converted into store_dir on first use
generate: null              # a recipe (conf/recipe/webshop_*.yaml) that writes raw_file when it is missing
env: ${env}
encoder: ${oc.select:algo.webshop_module.encoder,minilm}  # the tokenizer of the algorithm's encoder
batch_size: ${algo.batch_size}
train_split: train          # train on episodes whose goal is in [1500, N) (scaled), as the original;
                            # null = every episode (the store's goal list need not be the env's)
next_action_set: current    # current = the original (s' scored on s's actions); next = s' on its own
steps_per_epoch: null
seed: ${seed}
skip_bad: false
fetch_hint: ""
