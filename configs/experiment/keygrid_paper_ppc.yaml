# @package _global_
# Key-Grid perception as the best pipeline reads it, with the paper's PPC constants (Table I, eq. 18 and 21; the
# controller's defaults): the fast Key-Grid model keygrid_fast_fixed_pixels (models/perception/manifest.json) on
# fixed-pixel clouds (its training input), one network input per camera cloud, the Kalman feature filter, and
# calibration motions held 5 control periods (above the keypoint jitter). The other keygrid presets compose this
# one and change only the controller.
defaults:
  - override /perception: keygrid
  - override /perception_sizes@perception: fast
  - override /filter: kalman
preset: keygrid_paper_ppc
perception:  # the task's file of the manifest's keygrid_fast_fixed_pixels; perception.model=<name> another model's
  weights: ${dom_model_weights:${perception.model},${task.name},${dom_model_weights:keygrid_fast_fixed_pixels,${task.name},null}}
calibration:
  hold_steps: 5
cloud_sampling: fixed_pixels
cloud_resamples: 1
