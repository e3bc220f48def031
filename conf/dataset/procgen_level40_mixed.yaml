defaults:
  - _procgen
  - _self_
name: procgen_level40_mixed
category: level_40_S

