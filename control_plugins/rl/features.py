"""What an RL policy sees and commands: the controllers' features as one flat vector, and a unit action box.

Observation ``(2 * 3n + 12 + 2,)`` float32, in this order (n keypoints; Task A's ROI has n = 6, so 50):

    p (3n,) m | p* (3n,) m | q (12,) rad | stage (1,) | t (1,) s since the stage started

built from the same :class:`~control_plugins.common.controller.ControlObservation` every controller receives, so a
policy trained on the env wrapper (:mod:`dom_experiments.rl_training.env`) and run as the ``rl`` controller sees
identical numbers. Action: ``(12,)`` in ``[-1, 1]``, scaled to joint velocities by the per-joint speed limit
(rad/s)."""

from __future__ import annotations

import numpy as np

from control_plugins.common.controller import NUM_JOINTS, ControlObservation
from dom_tasks.common.checks import is_integer, is_positive, require


def observation_size(num_features: int) -> int:
    """Length of the policy observation for ``num_features = 3n`` feature coordinates."""
    require("num_features", num_features, is_integer(num_features) and num_features > 0 and num_features % 3 == 0,
            "3n with n >= 1")
    return 2 * num_features + NUM_JOINTS + 2


def policy_observation(obs: ControlObservation) -> np.ndarray:
    """The flat observation ``[p, p*, q, stage, t]`` ``(observation_size(3n),)`` float32."""
    return np.concatenate([obs.p, obs.p_star, obs.q, [float(obs.stage), obs.t]]).astype(np.float32)


def joint_velocities(action: np.ndarray, speed_limit: float) -> np.ndarray:
    """Joint velocities ``(12,)`` rad/s of a policy action ``(12,)``: clipped to ``[-1, 1]``, times ``speed_limit``."""
    action = np.asarray(action, dtype=np.float64)
    if action.shape != (NUM_JOINTS,):
        raise ValueError(f"action must have shape ({NUM_JOINTS},), got {action.shape}")
    if not np.isfinite(action).all():
        raise ValueError(f"action contains NaN or inf: {action}")
    require("speed_limit", speed_limit, is_positive(speed_limit), "a positive finite number of rad/s")
    return np.clip(action, -1.0, 1.0) * speed_limit
