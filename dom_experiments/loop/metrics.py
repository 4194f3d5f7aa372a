"""Trial metrics: steady-state error, convergence time, success; and their summary over trials."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dom_experiments.storage.files import read_json, require_keys

STEADY_WINDOW_S = 2.0
"""s: the steady-state error is the mean error norm over the last this-many seconds of a trial."""


def trial_metrics(log: dict[str, np.ndarray], threshold: float) -> dict[str, float | bool | int]:
    """Metrics of one trial log (see :class:`~dom_experiments.loop.trial.TrialLog`).

    * ``steady_state_error_cm``: mean perceived-feature error norm over the last :data:`STEADY_WINDOW_S`.
    * ``true_steady_state_error_cm``: the same for the ground-truth ROI error (what the env scores).
    * ``convergence_time_s``: the first time after which the error norm stays below ``threshold`` m until
      the end, in the final stage (NaN if it never does).
    * ``success``: the task's success at the end of the trial; ``perceived_success``: the same by the paper's
      protocol (perceived features, see :class:`~dom_experiments.loop.trial.TrialLog`) on at least half the
      steps of the last :data:`STEADY_WINDOW_S` (a noisy perceived error crosses the threshold back and forth,
      so one step would be a coin toss); ``bound_violations``: total count.
    * ``controller_notices``: what the controller reported (the log's ``notices``, e.g. widened bounds).
    * with the feature filter's columns (logs since the filter stage; ``p_raw`` the perception's features, ``p``
      what the controller saw): ``raw_steady_state_error_cm``, the steady-state error of ``p_raw`` against the
      targets (with ``filter=none`` the same as ``steady_state_error_cm``), and ``filter_lag_s``, the log's
      record of the trial filter's lag on a ramp from rest (:func:`~dom_experiments.loop.filters.ramp_lag`; 0 without
      a filter).
    * ``fem_failures``: failed FEM solves (0 or 1: the env ends the episode on one); ``outcome``:
      ``"failed"`` if there was one (then neither success holds), else ``"success"`` or ``"no_success"``.
    * with Jacobian scores (the controller's estimate against the exact one, :mod:`dom_experiments.loop.jacobian_score`;
      logs whose controller held an estimate): ``jacobian_error_start`` (the first step's: the calibrated estimate,
      eq. 16), ``jacobian_error_median``, ``jacobian_angle_median_deg`` and ``jacobian_signs_median`` over the
      steps scored.
    """
    t, norm = log["t"], log["error_norm"]
    dt = t[1] - t[0] if len(t) > 1 else 0.1
    window = max(1, int(round(STEADY_WINDOW_S / dt)))
    final_stage = log["stage"] == log["stage"][-1]
    above = np.flatnonzero((norm >= threshold) | ~final_stage)
    converged_at = 0 if len(above) == 0 else above[-1] + 1
    fem_failures = int(np.sum(log["fem_failure"])) if "fem_failure" in log else 0  # older logs lack the column
    success = bool(log["success"][-1]) and not fem_failures
    filtered = {}
    if "p_raw" in log:
        raw_norm = np.linalg.norm(log["p_raw"] - log["p_star"], axis=1)
        filtered = {"raw_steady_state_error_cm": float(raw_norm[-window:].mean() * 100),
                    "filter_lag_s": float(log["filter_lag_s"]) if "filter_lag_s" in log else float("nan")}
    return {
        "outcome": "failed" if fem_failures else "success" if success else "no_success",
        "fem_failures": fem_failures,
        "steps": int(len(t)),
        "duration_s": float(t[-1] + dt),
        "steady_state_error_cm": float(norm[-window:].mean() * 100),
        "true_steady_state_error_cm": float(log["true_error_norm"][-window:].mean() * 100),
        **filtered,
        "convergence_time_s": float(t[converged_at]) if converged_at < len(t) else float("nan"),
        "success": success,
        "perceived_success": bool(np.mean(log["perceived_success"][-window:]) >= 0.5) and not fem_failures,
        "final_stage": int(log["stage"][-1]),
        "bound_violations": int(log["violations"].sum()),
        "controller_notices": [str(n) for n in log.get("notices", ())],
        **_jacobian_metrics(log),
    }


def _jacobian_metrics(log: dict[str, np.ndarray]) -> dict[str, float]:
    """The Jacobian scores' metrics (see :func:`trial_metrics`); none where no step was scored."""
    errors = np.asarray(log.get("jacobian_error", ()), dtype=np.float64)
    scored = np.flatnonzero(np.isfinite(errors))
    if len(scored) == 0:
        return {}
    return {"jacobian_error_start": float(errors[scored[0]]),
            "jacobian_error_median": float(np.median(errors[scored])),
            "jacobian_angle_median_deg": float(np.median(log["jacobian_angle_deg"][scored])),
            "jacobian_signs_median": float(np.median(log["jacobian_signs"][scored]))}


def failed_metrics(message: str) -> dict[str, float | bool | int | str]:
    """The metrics of a trial whose FEM failed before its closed loop began (no log)."""
    return {"outcome": "failed", "fem_failures": 1, "failure": message, "success": False,
            "perceived_success": False}


LOG_COLUMNS = ("t", "error_norm", "true_error_norm", "stage", "success", "violations")
"""The trial-log columns :func:`trial_metrics` reads (beside ``perceived_success``, which older logs lack)."""
RECORDED_KEYS = ("seed", "outcome", "fem_failures", "success", "perceived_success")
"""Keys of every trial's ``metrics.json`` (:func:`trial_metrics` or :func:`failed_metrics`, plus the seed)."""
LOOP_KEYS = ("steps", "steady_state_error_cm", "true_steady_state_error_cm", "convergence_time_s", "bound_violations")
"""Keys, beside :data:`RECORDED_KEYS`, of a trial that ran its closed loop (not one that failed before it)."""


JACOBIAN_KEYS = ("jacobian_error_start", "jacobian_error_median", "jacobian_angle_median_deg", "jacobian_signs_median")
"""The Jacobian scores' metrics of a trial whose controller held an estimate (:func:`trial_metrics`)."""


def read_metrics(path: Path) -> dict:
    """A trial's ``metrics.json``; ``ValueError`` naming the file if it does not parse or lacks a key that
    :func:`summarize` and the tables read (:data:`RECORDED_KEYS`, and :data:`LOOP_KEYS` unless the trial failed
    before its loop)."""
    metrics = read_json(path, required=("outcome",))
    ran_loop = metrics["outcome"] != "failed" or "steps" in metrics
    require_keys(path, metrics, RECORDED_KEYS + (LOOP_KEYS if ran_loop else ()))
    return metrics


def summarize(metrics: list[dict]) -> dict[str, dict[str, float]]:
    """Over the trials that ran (not the crashed ones): the mean and std of each numeric metric over those
    that did not fail (NaNs ignored), the success rates over all of them (a failed trial counts as no
    success), and ``fem_failed``, how many failed; {} if none. The feature filter's metrics
    (``raw_steady_state_error_cm``, ``filter_lag_s``) and the Jacobian scores' (:data:`JACOBIAN_KEYS`) are
    summarised over the trials that have them."""
    if not metrics:
        return {}
    finished = [m for m in metrics if m.get("outcome") != "failed"]
    summary: dict[str, dict[str, float]] = {"fem_failed": {"count": len(metrics) - len(finished),
                                                           "n": len(metrics)}}
    for key in ("steady_state_error_cm", "true_steady_state_error_cm", "convergence_time_s", "bound_violations"):
        values = np.array([m[key] for m in finished], dtype=float)
        finite = values[np.isfinite(values)]
        summary[key] = {"mean": float(finite.mean()) if len(finite) else float("nan"),
                        "std": float(finite.std()) if len(finite) else float("nan"), "n": int(len(finite))}
    for key in ("raw_steady_state_error_cm", "filter_lag_s", *JACOBIAN_KEYS):  # the trials that have them
        values = np.array([m[key] for m in finished if key in m], dtype=float)
        finite = values[np.isfinite(values)]
        if len(finite):
            summary[key] = {"mean": float(finite.mean()), "std": float(finite.std()), "n": int(len(finite))}
    for key in ("success", "perceived_success"):
        summary[f"{key}_rate"] = {"mean": float(np.mean([m.get(key, False) for m in metrics])), "n": len(metrics)}
    return summary
