"""G-DOOM: learned keypoint graph dynamics + sampling MPC, the paper's second baseline.

After Ma, Hsu, Lee (ICRA 2022): :class:`control_plugins.gdoom.dynamics.KeypointGraphDynamics`, trained
offline on random-motion episodes (``tools/train_gdoom.py``), predicts the keypoints over a horizon for a
batch of joint-velocity sequences; :class:`control_plugins.gdoom.planner.MPPIPlanner` picks the command.

The trained model comes from ``checkpoint``: ``configs/controller/gdoom.yaml`` defaults it to the task's
``models/gdoom/<task>.pt`` (relative paths are taken from the working directory, the repository root for
``tools/run.py``); ``controller.checkpoint=PATH`` picks another. It is read by
:meth:`GDOOMController.prepare` (which the runner calls before any trial), or at the first
:meth:`GDOOMController.reset` if that was not called, not when the controller is built, so that configs compose
and build without one; no checkpoint (``ValueError``) or a missing file (``FileNotFoundError``) raises with the
command that trains one, a file that is not a graph-dynamics checkpoint (``ValueError``) names it.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from control_plugins.common.controller import Controller, ControlObservation
from control_plugins.gdoom.dynamics import KeypointGraphDynamics
from control_plugins.gdoom.planner import MPPIPlanner
from control_plugins.registry import register

TRAIN_COMMAND = ("make one with: .venv/bin/python tools/collect.py task=TASK && .venv/bin/python tools/train_gdoom.py "
                 "data/TASK/train_motions.npz --eval data/TASK/eval_motions.npz --out PATH")


@register("gdoom")
class GDOOMController(Controller):
    """MPPI through the learned graph dynamics.

    Args:
        checkpoint: path of a model saved by :meth:`KeypointGraphDynamics.save`, or ``None`` (then
            :meth:`reset` raises).
        **planner_options: ``horizon``, ``samples``, ``noise``, ``temperature``, ``control_cost``,
            ``speed_limit``, ``iterations``, ``seed`` of :class:`MPPIPlanner`.
    """

    forwarded_options = (MPPIPlanner,)
    """Where ``**planner_options`` go: their names and defaults are :class:`MPPIPlanner`'s (its config schema)."""

    def __init__(self, checkpoint: str | None = None, **planner_options):
        self.checkpoint = None if checkpoint is None else Path(checkpoint)
        self.planner = MPPIPlanner(**planner_options)
        self.model: KeypointGraphDynamics | None = None
        self._previous_p: np.ndarray | None = None

    def prepare(self) -> None:
        """Load and check the model (once); errors as the module says, naming the file."""
        if self.model is not None:
            return
        if self.checkpoint is None:
            raise ValueError(f"gdoom needs a trained model: set controller.checkpoint=PATH; {TRAIN_COMMAND}")
        if not self.checkpoint.is_file():
            raise FileNotFoundError(f"no gdoom model at {self.checkpoint.resolve()} (a relative path starts at the "
                                    f"working directory: run from the repository root); "
                                    f"{TRAIN_COMMAND.replace('PATH', str(self.checkpoint))}")
        self.model = KeypointGraphDynamics.load(self.checkpoint)

    def reset(self, info: Mapping[str, Any]) -> None:
        """Load the model (if :meth:`prepare` has not), clear the plan; stage 0 also forgets the last keypoint
        motion."""
        self.prepare()
        if int(info.get("stage", 0)) == 0:
            self._previous_p = None
        self.planner.reset()

    def compute(self, obs: ControlObservation) -> np.ndarray:
        p, last_dp, q = self._state(obs)
        self._previous_p = obs.p
        n = self.model.config.num_keypoints

        def predict(q_dots: torch.Tensor) -> torch.Tensor:
            batch = q_dots.shape[0]
            rolled = self.model.rollout(p.view(1, n, 3).expand(batch, n, 3), last_dp.view(1, n, 3).expand(batch, n, 3),
                                        q.expand(batch, q.shape[0]), q_dots)
            return rolled.reshape(batch, q_dots.shape[1], 3 * n)

        with torch.inference_mode():
            command = self.planner.plan(predict, torch.as_tensor(obs.p_star, dtype=torch.float32))
        return command.numpy().astype(np.float64)

    def jacobian_estimate(self, obs: ControlObservation) -> np.ndarray | None:
        """The model's ``d p / d q`` ``(3n, 12)`` m/rad at ``obs``: its next displacement differentiated in the
        command at rest, ``d f / d q_dot / dt`` (what one step of a small command does, by the model's own
        account); None before the model is loaded."""
        if self.model is None:
            return None
        p, last_dp, q = (v[None] for v in self._state(obs))
        n, dt = self.model.config.num_keypoints, self.model.config.dt

        def displacement(q_dot: torch.Tensor) -> torch.Tensor:
            return self.model(p.view(1, n, 3), last_dp.view(1, n, 3), q, q_dot[None]).reshape(3 * n)

        jacobian = torch.autograd.functional.jacobian(displacement, torch.zeros(q.shape[1]))
        return jacobian.numpy().astype(np.float64) / dt

    def _state(self, obs: ControlObservation) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``p``, the last displacement and ``q`` of ``obs`` as the model reads them (float32 tensors), after
        checking that the model fits the observation."""
        if self.model is None:
            raise RuntimeError("gdoom: call reset(info) before act() (it loads the checkpoint)")
        n = self.model.config.num_keypoints
        if obs.p.shape[0] != 3 * n:
            raise ValueError(f"gdoom's model {self.checkpoint} is for {n} keypoints, got p of length {obs.p.shape[0]}")
        if not np.isclose(obs.dt, self.model.config.dt):
            raise ValueError(f"gdoom's model steps by dt = {self.model.config.dt} s, the loop runs at {obs.dt} s")
        last_dp = np.zeros_like(obs.p) if self._previous_p is None else obs.p - self._previous_p
        return tuple(torch.as_tensor(v, dtype=torch.float32) for v in (obs.p, last_dp, obs.q))
