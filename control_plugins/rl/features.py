"""What an RL policy sees and commands: the controllers' features as one flat vector, and a unit action box.

Two observation layouts (n keypoints; Task A's ROI has n = 6), built from the same
:class:`~control_plugins.common.controller.ControlObservation` every controller receives, so a policy trained on the
env wrappers (:mod:`dom_experiments.rl_training`) and run as the ``rl`` controller sees identical numbers:

- ``"error"`` ``(3n + 12 + 1,)``, goal-conditioned: ``e = p - p* (3n,) m | q (12,) rad | stage (1,)``. It has no
  clock, so a policy trained on short episodes acts the same in a longer trial (the episode's time limit is a
  truncation, which SB3 bootstraps through).
- ``"features"`` ``(2 * 3n + 12 + 2,)``: ``p (3n,) m | p* (3n,) m | q (12,) rad | stage (1,) | t (1,) s`` since
  the stage started (the first layout; checkpoints that do not name one were trained on it).

Action: ``(12,)`` in ``[-1, 1]``, scaled to joint velocities by the per-joint speed limit (rad/s)."""

from __future__ import annotations

import numpy as np

from control_plugins.common.controller import NUM_JOINTS, ControlObservation
from dom_tasks.common.checks import is_integer, is_positive, require

OBSERVATION_LAYOUTS = ("error", "features")
"""The observation layouts (see the module); a checkpoint's metadata names the one its policy reads."""


def observation_size(num_features: int, layout: str) -> int:
    """Length of the policy observation of ``layout`` for ``num_features = 3n`` feature coordinates."""
    require("num_features", num_features, is_integer(num_features) and num_features > 0 and num_features % 3 == 0,
            "3n with n >= 1")
    _check_layout(layout)
    if layout == "error":
        return num_features + NUM_JOINTS + 1
    return 2 * num_features + NUM_JOINTS + 2


def policy_observation(obs: ControlObservation, layout: str) -> np.ndarray:
    """The flat observation of ``layout`` ``(observation_size(3n, layout),)`` float32."""
    _check_layout(layout)
    if layout == "error":
        return np.concatenate([obs.error, obs.q, [float(obs.stage)]]).astype(np.float32)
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


def _check_layout(layout: str) -> None:
    require("layout", layout, layout in OBSERVATION_LAYOUTS, f"one of {OBSERVATION_LAYOUTS}")
