# Shared by the Procgen dataset configs (not selectable on its own).
_target_: gendgrl.datasets.procgen_data  # an OfflineDataModule over the store this resolves to
name: ???
category: ???
raw_dir: ${paths.data_dir}/procgen/${.category}/${env.game}
store_dir: ${paths.data_dir}/stores/procgen/${.category}/${env.game}
batch_size: ${algo.batch_size}
batch_kind: null  # train.py sets it from the algorithm class (another value is refused)
context_len: ${oc.select:algo.module.context_len,null}
in_memory: false
steps_per_epoch: null  # null = one pass over the data per epoch; N = evaluate every N steps
seed: ${seed}
skip_bad: false
selection:
  levels: null            # null = all; a list, or {start: a, stop: b}
  num_transitions: null   # null = all
  how: random             # random (whole episodes under the seed) | top_return (the official BC loader)
  episodes_per_level: null
  whole_episodes: false   # true keeps the last episode whole (>= num_transitions), as the official DT loader
collect: null            # {recipe, game, checkpoint, seed, overrides[, sources]}: collect.py makes it on first use
fetch_hint: "gendgrl-download --category ${.category} --games ${env.game} --root ${paths.data_dir}/procgen"
