"""A known smooth plant ``p = f(q)`` for testing and benchmarking controllers without a simulator.

Used by the tests, ``tools/bench_controller.py`` and ``tools/train_gdoom.py --analytic-plant``. Two
UR3 arms (the agent's standard DH table, :data:`dom_tasks.agents.ur3_model.UR3_DH`) face each other across the table
and hold a virtual strip by its two ends. Six points are tracked (18 features from 12 joints): two fixed in each
gripper frame, and two between the grippers that blend the two grippers' points and bulge upward when the grippers
come together (a smooth stand-in for an elastic object). Because the plant is a function of ``q``, its motion under
a joint velocity is exact: ``p_dot = J(q) q_dot`` with ``J = df/dq``."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from control_plugins.common.controller import NUM_JOINTS, Controller, ControlObservation
from dom_tasks.agents.ur3_model import UR3_DH

UR3_D = np.array([joint.d for joint in UR3_DH])
UR3_A = np.array([joint.a for joint in UR3_DH])
UR3_ALPHA = np.array([joint.alpha for joint in UR3_DH])

# A non-singular start per arm: shoulder raised, elbow bent, tool pointing down.
ARM_START = np.array([np.pi, -1.9, 1.9, -1.57, -1.57, 0.0])


def ur3_tool_pose(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tool rotation ``(3, 3)`` and position ``(3,)`` m in the arm's base frame for joints ``q (6,)`` rad."""
    rotation, position = np.eye(3), np.zeros(3)
    for theta, d, a, alpha in zip(q, UR3_D, UR3_A, UR3_ALPHA, strict=True):
        ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
        link = np.array([[ct, -st * ca, st * sa], [st, ct * ca, -ct * sa], [0.0, sa, ca]])
        position = position + rotation @ np.array([a * ct, a * st, d])
        rotation = rotation @ link
    return rotation, position


@dataclass(frozen=True)
class DualArmStripPlant:
    """``f(q)``: 6 tracked points ``(18,)`` m of a strip held by two UR3s ``q (12,)`` rad (left arm first).

    Attributes:
        separation: distance between the two arm bases along x, m (the right base is turned by pi).
        grip_offsets: ``(2, 3)`` points held in each gripper, tool frame, m.
        blend_offset: ``(3,)`` tool-frame point whose blend gives the middle points, m.
        bulge: upward bulge of the middle points per metre the grippers come closer than at the start.
    """

    separation: float = 0.75
    grip_offsets: tuple = ((0.08, 0.0, 0.0), (0.0, 0.08, 0.05))
    blend_offset: tuple = (0.0, -0.06, 0.1)
    bulge: float = 0.5

    @property
    def start(self) -> np.ndarray:
        """The start configuration ``(12,)`` rad."""
        return np.concatenate([ARM_START, ARM_START])

    def features(self, q: np.ndarray) -> np.ndarray:
        """``p = f(q)`` ``(18,)``: left grip points, the two middle points, right grip points, metres."""
        q = np.asarray(q, dtype=np.float64)
        if q.shape != (NUM_JOINTS,):
            raise ValueError(f"q must have shape ({NUM_JOINTS},), got {q.shape}")
        frames = [self._world_pose(q[:6], 0.0), self._world_pose(q[6:], self.separation)]
        grips = [[r @ np.asarray(c) + x for c in self.grip_offsets] for r, x in frames]
        left_blend, right_blend = (r @ np.asarray(self.blend_offset) + x for r, x in frames)
        start_gap = np.linalg.norm(self._start_pose(0)[1] - self._start_pose(1)[1])
        rise = self.bulge * (start_gap - np.linalg.norm(frames[0][1] - frames[1][1])) * np.array([0.0, 0.0, 1.0])
        middle = [(2 * left_blend + right_blend) / 3 + rise, (left_blend + 2 * right_blend) / 3 + rise]
        return np.concatenate([*grips[0], *middle, *grips[1]])

    def jacobian(self, q: np.ndarray, step: float = 1e-6) -> np.ndarray:
        """``J = df/dq`` ``(18, 12)`` m/rad by central differences (error ~ step^2)."""
        q = np.asarray(q, dtype=np.float64)
        columns = [(self.features(q + step * e) - self.features(q - step * e)) / (2 * step) for e in np.eye(12)]
        return np.stack(columns, axis=1)

    def _world_pose(self, q_arm: np.ndarray, base_x: float) -> tuple[np.ndarray, np.ndarray]:
        rotation, position = ur3_tool_pose(q_arm)
        if base_x == 0.0:
            return rotation, position
        turn = np.diag([-1.0, -1.0, 1.0])  # the right arm faces the left one
        return turn @ rotation, turn @ position + np.array([base_x, 0.0, 0.0])

    def _start_pose(self, arm: int) -> tuple[np.ndarray, np.ndarray]:
        return self._world_pose(ARM_START, arm * self.separation)


@dataclass(frozen=True)
class Rollout:
    """A closed-loop run, ``K`` control steps.

    Attributes:
        t: observation times ``(K + 1,)``, s.
        q: joints ``(K + 1, 12)``, rad.
        error: feature errors ``p - p*`` ``(K + 1, 3n)``, m.
        q_dot: commands ``(K, 12)``, rad/s.
        weight_norm: Frobenius norm of the controller's RBF weights after each step ``(K,)`` (NaN if none).
    """

    t: np.ndarray
    q: np.ndarray
    error: np.ndarray
    q_dot: np.ndarray
    weight_norm: np.ndarray


def rollout(
    controller: Controller, plant: DualArmStripPlant, q0: np.ndarray, p_star: np.ndarray, steps: int, dt: float,
    feature_noise: np.ndarray | None = None,
) -> Rollout:
    """Run ``controller`` on ``plant`` from ``q0`` toward ``p_star`` for ``steps`` periods of ``dt`` s (stage 0;
    the caller has calibrated it). Joints integrate exactly: ``q += dt q_dot``; features are ``f(q)``, read by
    the controller with ``feature_noise[k]`` (``(steps, 3n)`` m) added when given (``error`` stays the true one);
    a controller that acts through the exact Jacobian gets the plant's (:meth:`DualArmStripPlant.jacobian`)."""
    controller.reset({"stage": 0})
    q = np.asarray(q0, dtype=np.float64)
    qs, errors, commands, norms = [q], [plant.features(q) - p_star], [], []
    for k in range(steps):
        noise = 0.0 if feature_noise is None else feature_noise[k]
        obs = ControlObservation(t=k * dt, dt=dt, q=q, p=plant.features(q) + noise, p_star=p_star,
                                 jacobian=plant.jacobian(q) if controller.needs_exact_jacobian else None)
        q_dot = controller.act(obs)
        estimator = getattr(controller, "estimator", None)
        norms.append(np.linalg.norm(estimator.weights) if estimator is not None else np.nan)
        q = q + dt * q_dot
        qs.append(q)
        errors.append(plant.features(q) - p_star)
        commands.append(q_dot)
    return Rollout(t=dt * np.arange(steps + 1), q=np.array(qs), error=np.array(errors), q_dot=np.array(commands),
                   weight_norm=np.array(norms))
