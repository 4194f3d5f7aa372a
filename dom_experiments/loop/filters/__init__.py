"""Feature filters: a stage between perception and controller, the same for every perception and controller.

Data flow: env -> observation -> perception (:class:`~dom_experiments.loop.features.FeatureReader`) -> raw features
``p_raw`` -> filter -> features ``p`` -> controller. Chosen by the config group ``filter`` (``configs/filter/``):

=========  ==============================================  ====================================================
option     filter                                          noise levels
=========  ==============================================  ====================================================
``none``   :class:`PassThrough` (the default)              none: ``p = p_raw``, value for value
``ema``    :class:`EmaFilter`, exponential moving average  none: a weight per step (``filter.weight``, 0.25)
``kalman`` :class:`ConstantVelocityKalman` per coordinate  measured per trial (:mod:`.noise_levels`)
=========  ==============================================  ====================================================

A filter restarts at every episode start (:meth:`FeatureFilter.reset`) and hears of each stage switch
(:meth:`FeatureFilter.stage_switched`), where the targets jump but the features do not. The calibration motions
are read without the filter (its lag would bias their finite differences). :func:`ramp_lag` says how
far behind a filter falls when the features start to move (``filter_lag_s`` in a trial's metrics).
"""

from dom_experiments.loop.filters.base import FeatureFilter
from dom_experiments.loop.filters.config import FILTERS, FilterConfig, trial_filter
from dom_experiments.loop.filters.ema import EmaFilter
from dom_experiments.loop.filters.kalman import ConstantVelocityKalman
from dom_experiments.loop.filters.lag import ramp_lag
from dom_experiments.loop.filters.noise_levels import ArmMotion, arm_motion, static_jitter
from dom_experiments.loop.filters.passthrough import PassThrough

__all__ = ["FILTERS", "ArmMotion", "ConstantVelocityKalman", "EmaFilter", "FeatureFilter", "FilterConfig",
           "PassThrough", "arm_motion", "ramp_lag", "static_jitter", "trial_filter"]
