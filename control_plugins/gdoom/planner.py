"""Model-predictive control by sampling: MPPI over joint-velocity sequences, batched in torch.

Each control step, from the mean sequence ``U (H, 12)`` rad/s (the last plan shifted by one step):

    U_s  = clip(U + eps_s, -limit, limit),   eps_s ~ N(0, noise^2 I)   s = 1..S  (U itself and 0 included)
    c_s  = sum_k ||p_k(U_s) - p*||^2 + control_cost ||U_s,k||^2          p_k: the model's prediction
    U    = sum_s w_s U_s,   w = softmax(-(c - min c) / (temperature (mean c - min c)))

repeated ``iterations`` times; the first row of ``U`` is the command (receding horizon). Every candidate
is clipped into the speed box and ``U`` is a convex combination of them, so the command respects the
limit by construction. Scaling the temperature by the spread of the costs makes it unit-free: it sets
what fraction of the samples carry the weight, whatever the task's cost scale.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from dom_tasks.common.checks import is_finite, is_positive, require, require_integer
from dom_tasks.common.joints import NUM_JOINTS

Predictor = Callable[[torch.Tensor], torch.Tensor]


class MPPIPlanner:
    """The planner of the module docstring.

    Args:
        num_joints: size of a command.
        horizon: ``H``, control steps planned ahead.
        samples: ``S``, candidate sequences per iteration (>= 3).
        noise: standard deviation of the perturbations, rad/s.
        temperature: softmax temperature relative to the cost spread (> 0; small = greedy).
        control_cost: weight of ``||q_dot||^2``, m^2 per (rad/s)^2.
        speed_limit: joint speed limit, rad/s.
        iterations: MPPI updates per control step.
        seed: seed of the perturbations.
    """

    def __init__(
        self,
        num_joints: int = NUM_JOINTS,
        horizon: int = 8,
        samples: int = 256,
        noise: float = 0.015,
        temperature: float = 0.1,
        control_cost: float = 1e-4,
        speed_limit: float = 0.03,
        iterations: int = 2,
        seed: int = 0,
    ):
        for name, value, minimum in (("num_joints", num_joints, 1), ("horizon", horizon, 1), ("samples", samples, 3),
                                     ("iterations", iterations, 1)):
            require_integer(name, value, minimum)
        for name, value in (("noise", noise), ("temperature", temperature), ("speed_limit", speed_limit)):
            require(name, value, is_positive(value), "a positive finite number")
        require("control_cost", control_cost, is_finite(control_cost) and control_cost >= 0, "a finite number >= 0")
        self.num_joints, self.horizon, self.samples = num_joints, horizon, samples
        self.noise, self.temperature, self.control_cost = float(noise), float(temperature), float(control_cost)
        self.speed_limit, self.iterations = float(speed_limit), iterations
        self.generator = torch.Generator().manual_seed(seed)
        self.mean = torch.zeros(horizon, num_joints)
        self.last_cost = float("nan")

    def reset(self) -> None:
        """Forget the previous plan (an episode or stage starts). A new tensor: the last plan may be an inference
        tensor (planned under ``torch.inference_mode``), which cannot be changed in place outside it."""
        self.mean = torch.zeros(self.horizon, self.num_joints)

    def plan(self, predict: Predictor, p_star: torch.Tensor) -> torch.Tensor:
        """The command ``(num_joints,)`` rad/s for this step.

        Args:
            predict: maps candidate sequences ``(S, H, num_joints)`` rad/s to predicted features
                ``(S, H, 3n)`` m after each step.
            p_star: target features ``(3n,)`` m.
        """
        for _ in range(self.iterations):
            candidates = self.mean + self.noise * torch.randn(self.samples, self.horizon, self.num_joints,
                                                              generator=self.generator)
            candidates[0], candidates[1] = self.mean, 0.0
            candidates = candidates.clamp(-self.speed_limit, self.speed_limit)
            costs = self.cost(predict(candidates), candidates, p_star)
            spread = torch.clamp(costs.mean() - costs.min(), min=torch.finfo(costs.dtype).tiny)
            weights = torch.softmax(-(costs - costs.min()) / (self.temperature * spread), dim=0)
            self.mean = torch.einsum("s,shj->hj", weights, candidates)
            self.last_cost = float(costs.min())
        command = self.mean[0].clamp(-self.speed_limit, self.speed_limit)  # rounding of the weighted sum
        self.mean = torch.cat([self.mean[1:], self.mean[-1:]])
        return command

    def cost(self, features: torch.Tensor, commands: torch.Tensor, p_star: torch.Tensor) -> torch.Tensor:
        """``(S,)``: ``sum_k ||p_k - p*||^2 + control_cost ||q_dot_k||^2`` for ``features (S, H, 3n)`` m and
        ``commands (S, H, num_joints)`` rad/s."""
        return ((features - p_star) ** 2).sum(dim=(1, 2)) + self.control_cost * (commands**2).sum(dim=(1, 2))
