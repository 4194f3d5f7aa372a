# @package _global_
# G-DOOM (Ma et al., the paper's second baseline) on the Key-Grid pipeline of keygrid_paper_ppc, with the task's
# trained graph-dynamics model (models/gdoom/<task>.pt).
defaults:
  - keygrid_paper_ppc
  - override /controller: gdoom
  - _self_
preset: keygrid_gdoom
