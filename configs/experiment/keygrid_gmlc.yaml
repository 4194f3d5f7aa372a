# @package _global_
# GMLC (Yu et al., the paper's first baseline) on the Key-Grid pipeline of keygrid_paper_ppc, with its defaults.
defaults:
  - keygrid_paper_ppc
  - override /controller: gmlc
  - _self_
preset: keygrid_gmlc
