# Exponential moving average of the features: y += weight (p - y) each control step.
# Noise std x sqrt(w / (2 - w)) (0.38 at 0.25), ramp lag (1 - w) / w periods (0.3 s at 0.25, 10 Hz).
defaults:
  - /schema/filter/ema@_here_
  - _self_
name: ema
