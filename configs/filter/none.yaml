# No feature filter: the controller sees the perception's features as they are (the default).
defaults:
  - /schema/filter/none@_here_
  - _self_
name: none
