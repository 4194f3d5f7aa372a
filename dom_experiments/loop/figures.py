"""Figures of a trial, like the paper's Figs. 7-9: error norm, keypoint trajectories, per-axis errors; and, with a
feature filter, raw against filtered features."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

AXES = "xyz"
FILTER_COORDINATES = 3
"""How many feature coordinates ``filter.png`` shows (those that move most)."""


def trial_figures(log: dict[str, np.ndarray], out_dir: Path, title: str) -> list[Path]:
    """Write ``error_norm.png``, ``trajectories.png`` and ``axis_errors.png`` into ``out_dir``, ``filter.png``
    (raw against filtered features) when the log's ``p_raw`` differs from its ``p`` (a feature filter ran), and
    ``jacobian.png`` (the controller's Jacobian estimate against the exact one) when steps were scored."""
    figures = [("error_norm", _error_norm), ("trajectories", _trajectories), ("axis_errors", _axis_errors)]
    if "p_raw" in log and not np.array_equal(log["p_raw"], log["p"]):
        figures.append(("filter", _filter))
    if np.isfinite(log.get("jacobian_error", np.array([np.nan]))).any():
        figures.append(("jacobian", _jacobian))
    paths = [draw(log, out_dir / f"{name}.png", title) for name, draw in figures]
    plt.close("all")
    return paths


def _error_norm(log, path: Path, title: str) -> Path:
    fig, ax = plt.subplots(figsize=(6, 3.2))
    ax.plot(log["t"], log["error_norm"] * 100, label="perceived features")
    ax.plot(log["t"], log["true_error_norm"] * 100, "--", label="ground-truth ROI")
    for switch in np.flatnonzero(np.diff(log["stage"])):
        ax.axvline(log["t"][switch + 1], color="grey", lw=0.8, ls=":")
    ax.set(xlabel="time (s)", ylabel="error norm (cm)", title=title)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    return path


def _trajectories(log, path: Path, title: str) -> Path:
    fig = plt.figure(figsize=(5, 4.5))
    ax = fig.add_subplot(projection="3d")
    p = log["p"].reshape(len(log["t"]), -1, 3) * 100
    targets = log["p_star"].reshape(len(log["t"]), -1, 3) * 100
    for k in range(p.shape[1]):
        line = ax.plot(p[:, k, 0], p[:, k, 1], p[:, k, 2], lw=1.2)[0]
        ax.scatter(*p[0, k], color=line.get_color(), marker="o", s=12)
        ax.scatter(*targets[-1, k], color=line.get_color(), marker="*", s=40)
    ax.set(xlabel="x (cm)", ylabel="y (cm)", zlabel="z (cm)", title=f"{title}: keypoints (o start, * target)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    return path


def _filter(log, path: Path, title: str) -> Path:
    """The :data:`FILTER_COORDINATES` feature coordinates that move most: raw (the perception's) and filtered (what
    the controller saw), with their targets."""
    raw, filtered, target = (log[key] * 100 for key in ("p_raw", "p", "p_star"))
    shown = np.argsort(-np.ptp(filtered, axis=0), kind="stable")[:FILTER_COORDINATES]
    fig, axes = plt.subplots(len(shown), 1, figsize=(6, 2.2 * len(shown) + 0.6), sharex=True, squeeze=False)
    for ax, i in zip(axes[:, 0], shown, strict=True):
        ax.plot(log["t"], raw[:, i], color="0.6", lw=0.8, label="raw (perception)")
        ax.plot(log["t"], filtered[:, i], color="C0", lw=1.4, label="filtered (controller)")
        ax.plot(log["t"], target[:, i], "k--", lw=0.8, label="target")
        ax.set_ylabel(f"p{i // 3}_{AXES[i % 3]} (cm)")
    axes[0, 0].set_title(f"{title}: raw vs filtered features", fontsize=9)
    axes[0, 0].legend(fontsize=7)
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    return path


def _axis_errors(log, path: Path, title: str) -> Path:
    fig, axes = plt.subplots(3, 1, figsize=(6, 6), sharex=True)
    e = log["e"].reshape(len(log["t"]), -1, 3) * 100
    bound = log["bound"].reshape(len(log["t"]), -1, 3) * 100
    for a, ax in enumerate(axes):
        ax.plot(log["t"], e[:, :, a], lw=1.0)
        if np.isfinite(bound).any():
            ax.plot(log["t"], bound[:, 0, a], "k--", lw=1.0, label="bound")
            ax.plot(log["t"], -bound[:, 0, a], "k--", lw=1.0)
        ax.set_ylabel(f"e_{AXES[a]} (cm)")
    axes[0].set_title(f"{title}: per-axis errors")
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    return path


def _jacobian(log, path: Path, title: str) -> Path:
    """The scores of the controller's Jacobian estimate against the exact one on the steps scored."""
    scored = np.isfinite(log["jacobian_error"])
    t = log["t"][scored]
    fig, axes = plt.subplots(3, 1, figsize=(6, 5.6), sharex=True)
    for ax, key, label in zip(axes, ("jacobian_error", "jacobian_angle_deg", "jacobian_signs"),
                              ("|J_hat - J|_F / |J|_F", "largest principal\nangle (deg)", "rows of the\nright sign"),
                              strict=True):
        ax.plot(t, log[key][scored], "o-", ms=2.5, lw=1.0)
        ax.set_ylabel(label)
        for switch in np.flatnonzero(np.diff(log["stage"])):
            ax.axvline(log["t"][switch + 1], color="grey", lw=0.8, ls=":")
    axes[2].set_ylim(-0.05, 1.05)
    axes[0].set_title(f"{title}: Jacobian estimate vs the FEM's exact one", fontsize=9)
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    return path
