"""One trial: reset with a seed, calibrate if the controller needs it, run the closed loop, log every step; trial
callbacks (:mod:`dom_experiments.loop.callbacks`) hear of its steps and phases."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from control_plugins import Controller, ControllerDiagnostics, ControlObservation
from dom_experiments.loop.calibration import calibrate
from dom_experiments.loop.callbacks import CallbackList, TrialCallback
from dom_experiments.loop.failures import FemFailure, fem_failure
from dom_experiments.loop.features import FeatureReader
from dom_experiments.loop.filters import FilterConfig, ramp_lag, trial_filter
from dom_experiments.loop.jacobian_score import JacobianScore, score_jacobian
from dom_tasks.common.checks import is_finite, is_integer, require
from dom_tasks.tasks.options import STAGE_SWITCHES, StageSwitch

SETTLED_M = 1e-3
"""m: a trial may end early only once its error norm varies by less than this over ``hold_s``."""

LOG_KEYS = ("t", "q", "q_dot", "p", "p_raw", "p_star", "e", "error_norm", "true_error_norm", "bound", "stage",
            "violations", "success", "perceived_success", "fem_failure", "jacobian_error", "jacobian_angle_deg",
            "jacobian_signs")


@dataclass
class TrialLog:
    """Per-step arrays of a trial (``T`` control steps).

    ``t (T,)`` s since the episode start; ``q, q_dot (T, 12)`` rad, rad/s; ``p, p_raw, p_star, e (T, 3n)`` m:
    ``p`` the features the controller saw (after the feature filter, :mod:`dom_experiments.loop.filters`), ``p_raw``
    the perception's features before it (``p_raw == p`` with ``filter=none``), ``e = p - p_star``;
    ``error_norm (T,)`` m (``|e|``: the perceived features, as the controller saw them); ``true_error_norm (T,)`` m
    (ground-truth ROI, from the env); ``bound (T, 3n)`` m (the controller's bound, NaN if it has none) and
    ``violations (T,)`` (bound components violated), both from the controller's
    :meth:`~control_plugins.common.controller.Controller.diagnostics`; ``stage (T,)``; ``success (T,)`` the env's
    task success (ground-truth ROI error below the task's threshold, plus the task's own check: Task A's marker seen);
    ``perceived_success (T,)`` the paper's protocol, which has no ground truth: the *perceived* feature error
    (``error_norm``) below the threshold in the last stage, plus the same task check; ``fem_failure (T,)`` the FEM
    solve of the step commanded on this row failed (then it is the last row: the env refused the step and ended
    the episode); ``jacobian_error``, ``jacobian_angle_deg``, ``jacobian_signs (T,)``: the controller's Jacobian
    estimate against the exact one on the steps scored (every ``jacobian_every``-th, from the first: the first is the
    calibrated estimate), NaN on the others (:mod:`dom_experiments.loop.jacobian_score`). Besides the columns,
    ``notices (M,)``: what the controller reported on the way
    (its diagnostics' ``notice``, e.g. PPC widening its bounds for a stage that starts outside them), each prefixed
    with its time; ``filter_lag_s ()``: the feature filter's lag, s, on a ramp from rest
    (:func:`~dom_experiments.loop.filters.ramp_lag`; 0 for ``filter=none``).
    """

    columns: dict[str, list] = field(default_factory=lambda: {key: [] for key in LOG_KEYS})
    notices: list[str] = field(default_factory=list)
    filter_lag_s: float = 0.0

    def append(self, **row) -> None:
        for key in LOG_KEYS:
            self.columns[key].append(row[key])

    def mark_last(self, key: str, value) -> None:
        """Set ``key`` of the last row (what is known only after the row's step)."""
        self.columns[key][-1] = value

    def arrays(self) -> dict[str, np.ndarray]:
        return {**{key: np.asarray(values) for key, values in self.columns.items()},
                "notices": np.asarray(self.notices, dtype=str), "filter_lag_s": np.asarray(self.filter_lag_s)}


@dataclass(frozen=True)
class TrialConfig:
    """What one trial runs: the experiment config's trial keys, validated once.

    Attributes:
        seed: the episode's seed (a non-negative int): it fixes the target and the calibration motions.
        duration_s: longest trial, s (> 0).
        hold_s: the trial ends once the task has succeeded, with the error settled, this long, s (>= 0).
        calibration_samples: random calibration motions, for controllers that need a Jacobian (>= 1).
        calibration_hold_steps: control periods each calibration velocity is held (>= 1).
        stage_switch: one of :data:`~dom_tasks.tasks.options.STAGE_SWITCHES`, the env's own vocabulary (the
            env must be made with the same ``stage_switch``): ``"perceived"`` ends a stage once the perceived
            feature error is below the task's threshold (the paper's protocol: the trial calls the env's
            ``advance_stage()``), ``"ground_truth"`` leaves it to the env's ground-truth ROI error (the env's
            default).
        filter: the feature filter between perception and controller
            (:class:`~dom_experiments.loop.filters.FilterConfig`; the default passes the features through
            unchanged).
        jacobian_every: steps between scorings of the controller's Jacobian estimate against the exact one (the
            env's ``feature_jacobian``, 20-40 ms a call on the CPU); 0: never. Nothing is scored where the
            controller holds no estimate or the env has no exact Jacobian (a real robot).
    """

    seed: int
    duration_s: float
    hold_s: float
    calibration_samples: int = 100
    calibration_hold_steps: int = 1
    stage_switch: StageSwitch = "perceived"
    filter: FilterConfig = field(default_factory=FilterConfig)
    jacobian_every: int = 10

    def __post_init__(self):
        for name, minimum in (("seed", 0), ("calibration_samples", 1), ("calibration_hold_steps", 1),
                              ("jacobian_every", 0)):
            value = getattr(self, name)
            require(name, value, is_integer(value), "an integer")
            require(name, value, value >= minimum, f">= {minimum}")
        for name in ("duration_s", "hold_s"):
            require(name, getattr(self, name), is_finite(getattr(self, name)), "a finite number of seconds")
        require("duration_s", self.duration_s, self.duration_s > 0, "> 0 s")
        require("hold_s", self.hold_s, self.hold_s >= 0, ">= 0")
        require("stage_switch", self.stage_switch, self.stage_switch in STAGE_SWITCHES, f"one of {STAGE_SWITCHES}")
        if not isinstance(self.filter, FilterConfig):
            raise ValueError(f"filter must be a FilterConfig, got {self.filter!r}")

    @classmethod
    def from_experiment(cls, cfg: Mapping, index: int) -> TrialConfig:
        """Trial ``index`` (seed ``cfg["seed"] + index``) of a resolved experiment config (``seed``,
        ``duration_s``, ``hold_s``, ``calibration.samples``, ``calibration.hold_steps``, ``stage_switch``,
        and ``filter`` and ``jacobian_every``: absent (a run recorded before them) means none, as its trials had)."""
        seed = cfg["seed"]
        seed = seed + index if is_integer(seed) else seed  # else refused below
        return cls(seed=seed, duration_s=cfg["duration_s"], hold_s=cfg["hold_s"],
                   calibration_samples=cfg["calibration"]["samples"],
                   calibration_hold_steps=cfg["calibration"]["hold_steps"], stage_switch=cfg["stage_switch"],
                   filter=FilterConfig.from_mapping(cfg.get("filter")),
                   jacobian_every=cfg.get("jacobian_every", 0))


def run_trial(env, reader: FeatureReader, controller: Controller, config: TrialConfig, progress: bool = True,
              callbacks: Sequence[TrialCallback] = ()) -> dict[str, np.ndarray]:
    """Run one closed-loop episode of ``config``; returns the :class:`TrialLog` arrays.

    Calibrates first (:func:`calibrate`) if the controller needs it, or the feature filter (``filter=kalman`` sizes
    its process noise from the calibration motions; the controller then gets no calibration it does not ask for).
    The perception is reseeded with the trial's seed first (:meth:`~perception.KeypointExtractor.reseed`: the
    oracle's reading noise). The feature filter (``config.filter``) is built on the start scene after the last reset,
    starts at the first reading and hears of every stage switch. A failed FEM solve (in the calibration
    or the loop) raises :class:`~dom_experiments.loop.failures.FemFailure` with the log up to it. The episode ends after
    ``config.duration_s``, or once the task has succeeded for ``config.hold_s`` in a row with the feature
    error settled (its norm varying by less than :data:`SETTLED_M` over that time). ``callbacks`` are called at
    the points :mod:`dom_experiments.loop.callbacks` lists, with the phases of :mod:`dom_experiments.loop.phases`;
    they change nothing of the trial.
    """
    seed, stage_switch = config.seed, config.stage_switch
    task = env.unwrapped
    if task.task_options.stage_switch != stage_switch:
        raise ValueError(f"stage_switch={stage_switch!r} needs the env made with stage_switch={stage_switch!r}, "
                         f"not {task.task_options.stage_switch!r}")
    exact_jacobian = getattr(task, "feature_jacobian", None)  # the FEM's: sim envs only
    if controller.needs_exact_jacobian and exact_jacobian is None:
        raise ValueError(f"{type(controller).__name__} acts through the exact Jacobian (jacobian=exact), which "
                         f"{type(task).__name__} does not have (the FEM's d p / d q: a sim env only)")
    hooks = CallbackList(callbacks)
    hooks.on_trial_start(env, config)
    reader.extractor.reseed(seed)
    obs, info = env.reset(seed=seed)
    reader.select_roi(obs, info)
    calibration = None
    if controller.needs_calibration or config.filter.needs_motions:
        with hooks.phase("calibration"):
            calibration = calibrate(env, reader, config.calibration_samples, config.calibration_hold_steps, seed=seed)
        if controller.needs_calibration:
            controller.calibrate(calibration)
        obs, info = env.reset(seed=seed)
        reader.select_roi(obs, info)
    targets = [reader.target_features(info, stage) for stage in range(len(task.targets))]
    dt = task.control_timestep
    feature_filter = trial_filter(config.filter, reader, obs, info, calibration, dt, config.calibration_hold_steps,
                                  seed=seed)
    threshold, last_stage = task.task_spec.success_threshold, len(task.targets) - 1
    stage, stage_start, held = 0, 0, 0  # stage_start: the step index the current stage began at
    controller.reset({"stage": stage})
    log = TrialLog(filter_lag_s=ramp_lag(feature_filter, len(targets[0]), dt))
    steps = max(1, int(round(config.duration_s / dt)))
    for step in tqdm(range(steps), desc=f"seed {seed}", leave=False, disable=not progress):
        hooks.on_step_start(step)
        t = step * dt
        with hooks.phase("features"):
            p_raw = reader.features(obs, info, phase=hooks.phase)
        with hooks.phase("filter"):
            p = feature_filter.reset(p_raw) if step == 0 else feature_filter.update(p_raw)
        scored = exact_jacobian is not None and config.jacobian_every > 0 and step % config.jacobian_every == 0
        with hooks.phase("jacobian"):
            exact = _exact_jacobian(exact_jacobian, controller, log, t) if scored or controller.needs_exact_jacobian \
                else None
        scored = scored and exact is not None
        control = ControlObservation(t=(step - stage_start) * dt, dt=dt, q=info["q"][0].numpy(), p=p,
                                     p_star=targets[stage], stage=stage,
                                     jacobian=exact if controller.needs_exact_jacobian else None)
        score = _score(controller, control, exact, log) if scored else None
        with hooks.phase("controller"):
            q_dot = controller.act(control)
        report = controller.diagnostics()
        if report.notice is not None:
            log.notices.append(f"t = {t:.1f} s: {report.notice}")
            tqdm.write(f"seed {seed}, {log.notices[-1]}")
        error_norm = float(np.linalg.norm(control.error))
        log.append(t=t, q=control.q, q_dot=q_dot, p=p, p_raw=p_raw, p_star=control.p_star, e=control.error,
                   error_norm=error_norm, true_error_norm=float(info["error_norm"][0]),
                   bound=_logged_bound(report, p), stage=stage, violations=report.bound_violations,
                   success=bool(info["success"][0]),
                   perceived_success=stage == last_stage and error_norm < threshold and _task_check(task, info),
                   fem_failure=False, **_score_columns(score))
        if stage_switch == "perceived" and stage < last_stage and error_norm < threshold:
            task.advance_stage()
        with hooks.phase("env_step"):
            obs, _, _, _, info = env.step(q_dot)
        failure = fem_failure(info)
        if failure is not None:
            log.mark_last("fem_failure", True)
            raise FemFailure(f"FEM failure at t = {t:.1f} s: {failure}", log.arrays(), t)
        if int(info["stage"][0]) != stage:
            stage, stage_start = int(info["stage"][0]), step + 1
            controller.reset({"stage": stage})
            feature_filter.stage_switched()
        held = held + 1 if bool(info["success"][0]) else 0
        recent = log.columns["error_norm"][-max(1, int(round(config.hold_s / dt))):]
        settled = held * dt >= config.hold_s and max(recent) - min(recent) < SETTLED_M
        hooks.on_step_end(step)
        if settled:
            break
    arrays = log.arrays()
    hooks.on_trial_end(arrays)
    return arrays


def _exact_jacobian(exact_jacobian, controller: Controller, log: TrialLog, t: float) -> np.ndarray | None:
    """The env's exact Jacobian. Where it is only scored (the controller acts through its own estimate), a
    Jacobian the env cannot give (a free block not positive definite, an unstable equilibrium) leaves the step
    unscored and says so in the log's notices, rather than ending the trial; a controller that acts through it
    gets the error."""
    if controller.needs_exact_jacobian:
        return exact_jacobian()
    try:
        return exact_jacobian()
    except (RuntimeError, ValueError) as error:
        log.notices.append(f"t = {t:.1f} s: Jacobian not scored: {error}")
        return None


def _score(controller: Controller, control: ControlObservation, exact: np.ndarray,
           log: TrialLog) -> JacobianScore | None:
    """The controller's estimate at ``control`` (before it acts) against ``exact``; None where it holds no estimate,
    or where the features are not the rows of the exact Jacobian (said once in the log's notices)."""
    estimate = controller.jacobian_estimate(control)
    if estimate is None:
        return None
    if estimate.shape != exact.shape:
        notice = (f"Jacobian not scored: the controller's estimate is {estimate.shape}, the exact Jacobian of the "
                  f"ROI material {exact.shape}")
        if notice not in log.notices:
            log.notices.append(notice)
        return None
    return score_jacobian(estimate, exact)


def _score_columns(score: JacobianScore | None) -> dict[str, float]:
    """The log's Jacobian columns of a step: ``score``'s, NaN where it was not scored."""
    values = (np.nan,) * 3 if score is None else score
    return dict(zip(("jacobian_error", "jacobian_angle_deg", "jacobian_signs"), values, strict=True))


def _logged_bound(report: ControllerDiagnostics, p: np.ndarray) -> np.ndarray:
    """The ``bound`` row ``(3n,)`` m of a step: the controller's, or NaN where it has none."""
    if report.bound is None:
        return np.full(p.shape, np.nan)
    if report.bound.shape != p.shape:
        raise RuntimeError(f"the controller reported a bound of shape {report.bound.shape} for features {p.shape}")
    return report.bound


def _task_check(task, info) -> bool:
    """The task's own success check (Task A: the marker seen) on the current state. The env already ran it
    when the ground-truth error was below the threshold: reuse that instead of rendering the camera again."""
    if bool(info["stage_success"][0]):
        return bool(info["success"][0])
    return task.task_success(True)
