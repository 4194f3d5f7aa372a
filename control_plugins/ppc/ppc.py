"""The paper's controller: prescribed-performance control with an adaptive RBFNN Jacobian (sec. III-B, III-C).

Each step, with ``e = p - p*`` and the bounds of the current stage time ``t``:

    xi, z, eta   from eq. 12-13, 17, 19 (``e`` clipped to ``|xi| <= 1 - eps`` first, and counted)
    q_dot = sat(-J_hat^+ [(K1 + eta) e + Kz z])                                      (eq. 18)
    W    += dt (Gamma theta(x) z' q_dot^T - gamma W)     (eq. 21; z' = z until an error is clipped)

``J_hat^+`` is damped (singular ``J_hat`` stays finite) and ``sat`` scales ``q_dot`` so that no joint
exceeds the speed limit. ``prediction_step > 0`` adds a composite prediction-error step on the weights (see
:meth:`control_plugins.common.rbf_jacobian.RBFJacobian.prediction_update`; the paper has none: 0, the default).

For learned features, two of the constants above are options worth changing (the presets
``configs/experiment/keygrid*.yaml`` name the combination the best Key-Grid pipeline runs, docs/study.md):

* ``damping`` 0.05 m/rad (default 0.001): the fixed-pixel Key-Grid features' Jacobian has singular values from
  ~0.86 down to ~0.012 m/rad on Task A; a damping below the smallest lets the direction the features barely see
  (where the ROI material slides along the surface unseen) dominate every command.
* ``kz`` 1e-4 m^2/s (default 1, the paper's "Kz = I" read in metres): ``z = e / (phi^2 - e^2)`` is ~1e4 ``e``
  inside a 1 cm bound, so with ``kz = 1`` the barrier term saturates the command at the joint speed limit for any
  error (every step of every PPC trial measured); ``kz = mu_inf^2`` x 1/s (Task A's 1 cm bound) makes it comparable
  with ``K1 e`` inside the bounds, and it still grows without limit toward them. On the analytic plant the paper's
  constants chatter at the speed limit at the target for ever and feature noise walks them away; these settle
  (``tests/test_ppc_plant.py``).

Two choices the paper leaves open (its analysis assumes ``|e_i(0)| < mu_i0`` and never clips):

* **A stage that starts outside its bounds** (``|xi_i| > 1 - eps`` at the stage's first step) gets, by default
  (``start_outside="widen"``), ``mu_i0`` of those components raised for that stage so that ``xi_i = 1 -
  widen_margin`` there: the paper's own rule (choose ``mu0`` above the initial error) applied per stage and
  per component; ``mu_inf`` and ``alpha`` stay the paper's, the other components keep their bounds, and the
  next stage starts from the configured ``mu0`` again. :meth:`PPCController.diagnostics` says so on every
  step (``widened``, ``mu0``; ``notice`` on the stage's first step) and :attr:`PPCController.notices` keeps
  the messages of the episode. ``start_outside="refuse"`` raises ``ValueError`` at the stage start instead,
  naming the components and their bounds.
* **Eq. 21 once an error is clipped**: ``z'`` is ``z`` until a component's ``|xi|`` first exceeds ``1 - eps``
  in the stage, and 0 from that step to the stage's end (``W`` only leaks; ``diagnostics().adapting``,
  ``stats["frozen_steps"]``); the next stage, or episode, learns again. The command itself still uses the
  clipped ``z``. Eq. 21 moves ``J_hat`` along ``z q_dot^T`` whatever the features did, which is harmless
  while ``z`` is moderate; once an error has reached its bound ``z`` sits near the barrier, large and of
  one sign, for as long as the (speed-limited) plant cannot catch the shrinking bound, and learning from
  it drove ``W`` until the command chattered without reducing the error. On the analytic plant, stages
  started 1.05-2x outside Task A's bounds (10 seeds x 3 sizes, 120 s): the paper's law converged in 0/30
  (|e| stalled near its start), freezing only the clipped components' rows in 0/30, freezing for the rest
  of the stage in 27/30 (no adaptation at all: 25/30; ``pinv_p``: 28/30; the three left are targets
  ~1 rad away, where the calibrated Jacobian is wrong). Where nothing is clipped the law is the paper's,
  bit for bit.

What the last step did is :meth:`PPCController.diagnostics` (a :class:`~control_plugins.ppc.diagnostics.PPCDiagnostics`:
the bound, violations and notice the runner logs, and PPC's own state), totals since the episode start are
:attr:`PPCController.stats`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from control_plugins.common.command import damped_pinv, saturate_speed
from control_plugins.common.controller import ControlObservation
from control_plugins.common.diagnostics import ControllerDiagnostics
from control_plugins.common.estimator_controller import EstimatorController
from control_plugins.ppc.diagnostics import PPCDiagnostics
from control_plugins.ppc.performance import AxisBounds, ComponentBounds
from control_plugins.ppc.transformed_error import clip_into_bounds, eta_gain, transformed_error, transient_variable
from control_plugins.registry import register
from dom_tasks.common.checks import is_finite, is_positive, is_real, require

STAT_KEYS = ("steps", "bound_violations", "violation_steps", "clipped", "saturated_steps", "widened_stages",
             "widened_components", "frozen_steps")
START_OUTSIDE = ("widen", "refuse")


@register("ppc")
class PPCController(EstimatorController):
    """Prescribed-performance control, eq. 18, with the adaptive RBFNN Jacobian of eq. 10 and 21.

    Args:
        bounds: a Table I preset (``"task_a"``, ``"task_b"``, ``"task_c"``) or per-axis
            ``{"x": (mu0, mu_inf, alpha), "y": ..., "z": ...}`` (m, m, 1/s).
        delta: the paper's bound scale ``delta_i`` (scalar or per axis).
        k1: ``K1``, 1/s (scalar: ``K1 = k1 I``; the paper: 2).
        kz: ``Kz``, m^2/s (scalar; the paper: 1).
        k_eta: ``K_eta`` of eq. 19, 1/s^2 (the paper: 0.5).
        clip_eps: ``|xi|`` is limited to ``1 - clip_eps``.
        adapt_gain: ``Gamma`` scaling the learning term of eq. 21. The paper writes no gain (``Gamma = 1``);
            on the analytic test plant at 10 Hz ``Gamma = 1`` makes the weights drift until the bounds break
            (the z-term saturates the command and chatters, and ``z q_dot^T`` keeps one sign), hence 1e-3.
        leak: sigma-modification ``gamma`` of eq. 21, 1/s (the paper gives no value).
        start_outside: what a stage that starts with ``|xi_i| > 1 - clip_eps`` does: ``"widen"`` its ``mu_i0``
            for the stage, or ``"refuse"`` (``ValueError``); see the module docstring.
        widen_margin: a widened component starts at ``xi_i = 1 - widen_margin`` (in ``(clip_eps, 1)``).
        prediction_step: step of the composite prediction-error term per control step (0 = off).
        min_motion: joint motion, rad, below which the prediction-error step fades out.
        **estimator_options: see :class:`EstimatorController`.
    """

    plugin_name = "ppc"

    def __init__(
        self,
        bounds: str | Mapping[str, Sequence[float]] = "task_a",
        delta: float | Sequence[float] = 1.0,
        k1: float = 2.0,
        kz: float = 1.0,
        k_eta: float = 0.5,
        clip_eps: float = 0.02,
        adapt_gain: float = 1e-3,
        leak: float = 1e-3,
        start_outside: str = "widen",
        widen_margin: float = 0.1,
        prediction_step: float = 0.0,
        min_motion: float = 1e-4,
        **estimator_options,
    ):
        super().__init__(**estimator_options)
        for name, value in (("k1", k1), ("kz", kz), ("k_eta", k_eta), ("min_motion", min_motion)):
            require(name, value, is_positive(value), "a positive finite number")
        for name, value in (("adapt_gain", adapt_gain), ("leak", leak)):
            require(name, value, is_finite(value) and value >= 0, "a finite number >= 0")
        require("clip_eps", clip_eps, is_real(clip_eps) and 0 < clip_eps < 1, "in (0, 1)")
        require("prediction_step", prediction_step, is_real(prediction_step) and 0 <= prediction_step < 2, "in [0, 2)")
        require("start_outside", start_outside, start_outside in START_OUTSIDE, f"one of {START_OUTSIDE}")
        if not clip_eps < widen_margin < 1:
            raise ValueError(f"widen_margin must be in (clip_eps = {clip_eps}, 1), got {widen_margin}")
        self.bounds = AxisBounds.from_spec(bounds, delta)
        self.start_outside, self.widen_margin = start_outside, float(widen_margin)
        self.k1, self.kz, self.k_eta = float(k1), float(kz), float(k_eta)
        self.clip_eps = float(clip_eps)
        self.adapt_gain, self.leak = float(adapt_gain), float(leak)
        self.prediction_step, self.min_motion = float(prediction_step), float(min_motion)
        self._diagnostics: ControllerDiagnostics = ControllerDiagnostics()
        self.stats: dict[str, int] = dict.fromkeys(STAT_KEYS, 0)
        self.notices: list[str] = []
        """What the controller did about bounds this episode (one message per widened stage)."""
        self._previous: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._stage_bounds: ComponentBounds | None = None  # set at the stage's first step
        self._widened = np.zeros(0, dtype=bool)
        self._learning = True  # eq. 21 learns until a component is clipped in the stage

    def start_episode(self) -> None:
        self.stats = dict.fromkeys(STAT_KEYS, 0)
        self.notices = []
        self._diagnostics = ControllerDiagnostics()
        self.start_stage()

    def start_stage(self) -> None:
        self._previous = None
        self._stage_bounds = None
        self._learning = True

    def compute(self, obs: ControlObservation) -> np.ndarray:
        theta = (step := self.step_jacobian(obs)).theta  # None with the exact Jacobian: nothing to learn
        if theta is not None and self.prediction_step > 0 and self._previous is not None:
            prev_theta, prev_q, prev_p = self._previous
            self.estimator.prediction_update(prev_theta, obs.q - prev_q, obs.p - prev_p, self.prediction_step,
                                             self.min_motion)
        notice = None
        if self._stage_bounds is None:
            notice = self._begin_stage(obs)
        bounds = self._stage_bounds.at(obs.t)
        clipped = clip_into_bounds(obs.error, bounds, self.clip_eps)
        z = transient_variable(clipped.error, bounds)
        eta = eta_gain(bounds, self.k_eta)
        feature_velocity = (self.k1 + eta) * obs.error + self.kz * z
        q_dot, saturated = saturate_speed(-damped_pinv(step.jacobian, self.damping) @ feature_velocity,
                                          self.speed_limit)
        self._learning = self._learning and not clipped.clipped.any()  # off for the rest of the stage once clipped
        if theta is not None:
            self.estimator.adapt(theta, q_dot, z if self._learning else np.zeros_like(z), obs.dt, self.adapt_gain,
                                 self.leak)
            if not np.isfinite(self.estimator.weights).all():
                raise RuntimeError("RBFNN weights became non-finite; lower adapt_gain or prediction_step")
        self._previous = (theta, obs.q, obs.p)
        self._record(clipped.violated, clipped.clipped, saturated, z, bounds.upper, notice)
        return q_dot

    def diagnostics(self) -> ControllerDiagnostics:
        """The last step's :class:`~control_plugins.ppc.diagnostics.PPCDiagnostics`; nothing to report (the plain
        :class:`ControllerDiagnostics`) before the first step of an episode."""
        return self._diagnostics

    def _begin_stage(self, obs: ControlObservation) -> str | None:
        """Fix this stage's bounds at its first step: the configured ones, or ``mu0`` widened (or a refusal)
        where the error starts beyond ``|xi| = 1 - clip_eps``. Returns the notice of a widening."""
        configured = self.bounds.components(obs.p.shape[0])
        start = configured.at(obs.t)
        outside = transformed_error(obs.error, start) > 1.0 - self.clip_eps
        self._stage_bounds, self._widened = configured, outside
        if not outside.any():
            return None
        where = "; ".join(
            f"component {i} (keypoint {i // 3}, {'xyz'[i % 3]}): |e| = {abs(obs.error[i]):.4f} m, bound "
            f"{start.upper[i]:.4f} m (mu0 = {configured.mu0[i]:.4f} m)" for i in np.flatnonzero(outside))
        head = f"{self.plugin_name}: stage {obs.stage} starts outside its bounds at t = {obs.t:.2f} s: {where}"
        if self.start_outside == "refuse":
            raise ValueError(f"{head}. The paper's bounds need |e(0)| < delta mu0: configure wider bounds, or "
                             "pass start_outside='widen' to widen mu0 of those components for the stage")
        self._stage_bounds = configured.covering(obs.t, np.abs(obs.error) / (1.0 - self.widen_margin), outside)
        widened = ", ".join(f"{self._stage_bounds.mu0[i]:.4f}" for i in np.flatnonzero(outside))
        notice = f"{head}; mu0 of those components widened for this stage to {widened} m"
        self.notices.append(notice)
        self.stats["widened_stages"] += 1
        self.stats["widened_components"] += int(outside.sum())
        return notice

    def _record(self, violated, clipped, saturated, z, upper, notice) -> None:
        violations = int(violated.sum())
        self.stats["steps"] += 1
        self.stats["bound_violations"] += violations
        self.stats["violation_steps"] += int(violations > 0)
        self.stats["clipped"] += int(clipped.sum())
        self.stats["saturated_steps"] += int(saturated)
        self.stats["frozen_steps"] += int(not self._learning)
        self._diagnostics = PPCDiagnostics(
            bound=upper, bound_violations=violations, notice=notice, clipped=int(clipped.sum()),
            saturated=bool(saturated), z=z, widened=int(self._widened.sum()),
            adapting=self._learning and not self.needs_exact_jacobian,
            mu0=self._stage_bounds.mu0.copy())
