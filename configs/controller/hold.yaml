# Null baseline: zero joint velocity.
defaults:
  - /schema/controller/hold@_here_
  - _self_
