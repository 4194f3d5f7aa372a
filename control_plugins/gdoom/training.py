"""Training and evaluation of :class:`control_plugins.gdoom.dynamics.KeypointGraphDynamics` on motion episodes.

The loss of a batch of windows of ``H`` steps, in units of the data's RMS displacement per step:

    one-step:   mean_t ||f(p_t, dp_{t-1}, q_t, q_dot_t) - (p_{t+1} - p_t)||^2       (true state every step)
    multi-step: mean_t ||p_hat_{t+1} - p_{t+1}||^2,  p_hat rolled out from the window's first state

(``dp_{-1} = 0`` at an episode's start), ``loss = one-step + multi_step_weight * multi-step``, Adam with a
cosine learning-rate decay. :func:`one_step_errors` compares the model with the constant-velocity guess
``dp_t = dp_{t-1}`` on the same transitions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from control_plugins.gdoom.dynamics import GraphDynamicsConfig, KeypointGraphDynamics
from control_plugins.gdoom.motion_data import MotionSequences
from dom_tasks.common.checks import is_finite, is_positive, require, require_integer


@dataclass(frozen=True)
class TrainingConfig:
    """Optimisation settings.

    Attributes:
        iterations: Adam steps.
        batch: windows per step.
        learning_rate: initial Adam rate (cosine decay to 0).
        rollout_horizon: ``H``, steps per window (1 = one-step loss only).
        multi_step_weight: weight of the multi-step loss.
        seed: seed of the weights and of the batches.
    """

    iterations: int = 1500
    batch: int = 64
    learning_rate: float = 3e-3
    rollout_horizon: int = 5
    multi_step_weight: float = 1.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("iterations", "batch", "rollout_horizon"):
            value = getattr(self, name)
            require_integer(name, value, 1)
        require("learning_rate", self.learning_rate, is_positive(self.learning_rate), "a positive finite number")
        require("multi_step_weight", self.multi_step_weight,
                is_finite(self.multi_step_weight) and self.multi_step_weight >= 0, "a finite number >= 0")


@dataclass(frozen=True)
class Transitions:
    """The data as float32 tensors: ``p (E, T+1, n, 3)``, ``last_dp (E, T+1, n, 3)``, ``q (E, T+1, 12)``,
    ``q_dot (E, T, 12)``."""

    p: torch.Tensor
    last_dp: torch.Tensor
    q: torch.Tensor
    q_dot: torch.Tensor

    @classmethod
    def of(cls, data: MotionSequences) -> Transitions:
        p = torch.as_tensor(data.p, dtype=torch.float32).reshape(*data.p.shape[:2], data.num_keypoints, 3)
        last_dp = torch.zeros_like(p)
        last_dp[:, 1:] = p[:, 1:] - p[:, :-1]
        return cls(p=p, last_dp=last_dp, q=torch.as_tensor(data.q, dtype=torch.float32),
                   q_dot=torch.as_tensor(data.q_dot, dtype=torch.float32))


def train_graph_dynamics(
    data: MotionSequences, hidden: int = 64, layers: int = 2, training: TrainingConfig | None = None
) -> tuple[KeypointGraphDynamics, list[float]]:
    """A model fitted to ``data`` (normalisation from ``data``) and its loss every 100 iterations."""
    training = training or TrainingConfig()
    steps = data.q_dot.shape[1]
    if training.rollout_horizon > steps:
        raise ValueError(f"rollout_horizon {training.rollout_horizon} is longer than the episodes ({steps} steps)")
    torch.manual_seed(training.seed)
    model = KeypointGraphDynamics(GraphDynamicsConfig(num_keypoints=data.num_keypoints, dt=data.dt, hidden=hidden,
                                                      layers=layers))
    set_normalisation(model, data)
    tensors = Transitions.of(data)
    optimiser = torch.optim.Adam(model.parameters(), lr=training.learning_rate)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimiser, T_max=training.iterations)
    generator = torch.Generator().manual_seed(training.seed)
    horizon, history, running = training.rollout_horizon, [], 0.0
    model.train()
    for iteration in range(training.iterations):
        episode = torch.randint(data.num_episodes, (training.batch,), generator=generator)
        start = torch.randint(steps - horizon + 1, (training.batch,), generator=generator)
        window = start[:, None] + torch.arange(horizon)  # (B, H)
        loss = window_loss(model, tensors, episode, window, training.multi_step_weight)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        schedule.step()
        running += loss.item()
        if (iteration + 1) % 100 == 0:
            history.append(running / 100)
            running = 0.0
    return model.eval(), history


def set_normalisation(model: KeypointGraphDynamics, data: MotionSequences) -> None:
    """Set ``model``'s input and output scales from the statistics of ``data``."""
    points = data.p.reshape(-1, 3)
    displacement = np.diff(data.p, axis=1)
    stats = {
        "position_mean": points.mean(axis=0),
        "position_scale": points.std(),
        "displacement_scale": np.sqrt(np.mean(displacement**2)),
        "q_mean": data.q.reshape(-1, data.q.shape[-1]).mean(axis=0),
        "q_scale": np.maximum(data.q.reshape(-1, data.q.shape[-1]).std(axis=0), 1e-3),
        "motion_scale": np.maximum(np.sqrt(np.mean((data.q_dot * data.dt) ** 2, axis=(0, 1))), 1e-6),
    }
    if not stats["displacement_scale"] > 0:
        raise ValueError("the motion data never moves a keypoint: nothing to learn")
    for name, value in stats.items():
        getattr(model, name).copy_(torch.as_tensor(value, dtype=torch.float32))


def window_loss(model: KeypointGraphDynamics, data: Transitions, episode: torch.Tensor, window: torch.Tensor,
                multi_step_weight: float) -> torch.Tensor:
    """The loss of the module docstring for windows ``window (B, H)`` of time indices in episodes ``episode (B,)``."""
    rows = episode[:, None]
    p, last_dp, q = data.p[rows, window], data.last_dp[rows, window], data.q[rows, window]
    q_dot = data.q_dot[rows, window]
    target = data.p[rows, window + 1]  # (B, H, n, 3)
    batch, horizon = window.shape
    one_step = model(p.flatten(0, 1), last_dp.flatten(0, 1), q.flatten(0, 1), q_dot.flatten(0, 1))
    scale = model.displacement_scale**2
    loss = torch.mean(((one_step.reshape(target.shape) - (target - p)) ** 2).sum(-1)) / scale
    if multi_step_weight > 0 and horizon > 1:
        rolled = model.rollout(p[:, 0], last_dp[:, 0], q[:, 0], q_dot)
        loss = loss + multi_step_weight * torch.mean(((rolled - target) ** 2).sum(-1)) / scale
    return loss


def one_step_errors(model: KeypointGraphDynamics, data: MotionSequences) -> dict[str, float]:
    """RMS per-keypoint error (m) of the next displacement, over every transition after an episode's first step:
    ``{"model": ..., "constant_velocity": ...}`` (the constant-velocity guess repeats the last displacement)."""
    tensors = Transitions.of(data)
    p, last_dp, q = tensors.p[:, 1:-1], tensors.last_dp[:, 1:-1], tensors.q[:, 1:-1]
    target = tensors.p[:, 2:] - p
    with torch.no_grad():
        predicted = model(p.flatten(0, 1), last_dp.flatten(0, 1), q.flatten(0, 1), tensors.q_dot[:, 1:].flatten(0, 1))

    def rms(guess: torch.Tensor) -> float:
        return float(torch.sqrt(torch.mean(((guess.reshape(target.shape) - target) ** 2).sum(-1))))

    return {"model": rms(predicted), "constant_velocity": rms(last_dp)}
