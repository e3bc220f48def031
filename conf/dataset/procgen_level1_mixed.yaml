defaults:
  - _procgen
  - _self_
name: procgen_level1_mixed
category: level_1_S

