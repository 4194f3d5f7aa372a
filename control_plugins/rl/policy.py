"""The ``rl`` controller: a policy trained by ``tools/train_rl.py``, acting through the Controller interface.

``python tools/run.py controller=rl controller.checkpoint=<run dir>/best`` evaluates it like any controller.
The policy sees :func:`control_plugins.rl.features.policy_observation` of the runner's observation in the layout
its checkpoint names, normalised with the training run's VecNormalize statistics; its unit action is scaled by the
speed limit it was trained with, so ``|q_dot| <= speed_limit`` per joint. The checkpoint is read by
:meth:`RLController.prepare` (or, if that was not called, at the first :meth:`RLController.act`), not when the
controller is built.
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
        checkpoint: a checkpoint directory (:mod:`control_plugins.rl.checkpoint`: ``policy.json``, ``policy.pt``,
            ``normalization.npz``); may be ``None`` to build the plugin, but :meth:`prepare` and :meth:`act` then
            raise.
        deterministic: the policy's mean action (True) or a sample from it.
        device: torch device of the policy.
    """

    def __init__(self, checkpoint: str | None = None, deterministic: bool = True, device: str = "cpu"):
        self.checkpoint = checkpoint
        self.deterministic = deterministic
        self.device = device
        self.policy: PolicyCheckpoint | None = None

    def prepare(self) -> None:
        """Load and check the checkpoint (once): ``ValueError`` without one, ``FileNotFoundError`` /
        ``ValueError`` naming the file that is missing or not of the format (an old pickled checkpoint: with the
        command that converts it)."""
        if self.policy is not None:
            return
        if self.checkpoint is None:
            raise ValueError("the rl controller has no policy: pass controller.checkpoint=<checkpoint dir> "
                             "(e.g. <train_rl run dir>/best or /final)")
        self.policy = load_checkpoint(self.checkpoint, self.device)

    def compute(self, obs: ControlObservation) -> np.ndarray:
        self.prepare()
        action = self.policy.action(policy_observation(obs, self.policy.metadata.observation), self.deterministic)
        return joint_velocities(action, self.policy.metadata.speed_limit)
