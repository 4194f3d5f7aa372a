"""The ``rl`` controller: a policy trained by ``tools/train_rl.py``, acting through the Controller interface.

``python tools/run.py controller=rl controller.checkpoint=<run dir>/best`` evaluates it like any controller.
The policy sees :func:`control_plugins.rl.features.policy_observation` of the runner's observation,
normalised with the training run's VecNormalize statistics; its unit action is scaled by the speed limit it
was trained with, so ``|q_dot| <= speed_limit`` per joint.
"""

from __future__ import annotations

import numpy as np

from control_plugins.common.controller import Controller, ControlObservation
from control_plugins.registry import register
from control_plugins.rl.checkpoint import PolicyCheckpoint, load_checkpoint
from control_plugins.rl.features import joint_velocities, policy_observation


@register("rl")
class RLController(Controller):
    """Acts with a trained SB3 policy.

    Args:
        checkpoint: a checkpoint directory (``model.zip``, ``vecnormalize.pkl``, ``policy.json``); may be
            ``None`` to build the plugin, but :meth:`act` then raises.
        deterministic: the policy's mean action (True) or a sample from it.
        device: torch device of the policy.
    """

    def __init__(self, checkpoint: str | None = None, deterministic: bool = True, device: str = "cpu"):
        self.deterministic = deterministic
        self.policy: PolicyCheckpoint | None = None if checkpoint is None else load_checkpoint(checkpoint, device)

    def compute(self, obs: ControlObservation) -> np.ndarray:
        if self.policy is None:
            raise ValueError("the rl controller has no policy: pass controller.checkpoint=<checkpoint dir> "
                             "(e.g. <train_rl run dir>/best or /final)")
        action = self.policy.action(policy_observation(obs), self.deterministic)
        return joint_velocities(action, self.policy.metadata.speed_limit)
