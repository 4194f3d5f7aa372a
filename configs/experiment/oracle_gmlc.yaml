# @package _global_
# GMLC (Yu et al., the paper's first baseline) on the oracle's features, with its defaults.
defaults:
  - oracle
  - override /controller: gmlc
  - _self_
preset: oracle_gmlc
