# Constant-velocity Kalman filter per feature coordinate (dom_experiments/loop/filters/kalman.py). Its noise levels are
# measured per trial, not set here: the reading noise from readings of the static start scene, the process noise
# from the calibration's random motions at the joint speed limit (run for the filter if the controller does not
# calibrate).
defaults:
  - /schema/filter/kalman@_here_
  - _self_
name: kalman
