"""Side-by-side comparison of keypoint extractors on a held-out evaluation set (the paper's Fig. 6 and table).

* :func:`compare` — every extractor's consistency metrics (:func:`perception.common.metrics.evaluate`: drift,
  PCK, jitter, roughness, coverage, inclusivity) and its CPU inference latency, one row per extractor;
* :func:`report_table` — those rows as a Markdown table;
* :func:`keypoint_figure` — keypoints drawn on the clouds of one sequence at several frames (top view, x-y in
  centimetres), one column per extractor; each keypoint keeps its colour across frames, so a keypoint that
  stays on the same material shows as a colour that stays in the same place on the sponge.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from perception.common.dataset import CloudDataset  # noqa: E402
from perception.common.extractor import KeypointExtractor  # noqa: E402
from perception.common.metrics import evaluate, inference_latency_ms  # noqa: E402

COLUMNS = ("drift_mm", "pck@5mm", "pck@10mm", "pck@20mm", "jitter_mm", "roughness_mm", "material_roughness_mm",
           "cloud_roughness_mm", "distance_to_material_mm", "coverage", "inclusivity", "latency_ms")


def compare(extractors: Mapping[str, KeypointExtractor], dataset: CloudDataset,
            latency_repeats: int = 20) -> list[dict[str, float | str]]:
    """One row per extractor: its name, :func:`evaluate`'s metrics and ``latency_ms`` (median wall ms of one
    unbatched call on the dataset's first cloud, in this process's torch thread setting)."""
    rows = []
    for name, extractor in extractors.items():
        row: dict[str, float | str] = {"extractor": name, **evaluate(extractor, dataset)}
        row["latency_ms"] = inference_latency_ms(extractor, dataset.clouds[0], repeats=latency_repeats)
        rows.append(row)
    return rows


def report_table(rows: Sequence[Mapping[str, float | str]]) -> str:
    """Markdown table of :func:`compare`'s rows (lengths in mm, fractions in [0, 1], latency in ms)."""
    lines = ["| extractor | " + " | ".join(COLUMNS) + " |", "|---" * (len(COLUMNS) + 1) + "|"]
    for row in rows:
        lines.append(f"| {row['extractor']} | " + " | ".join(f"{float(row[c]):.3g}" for c in COLUMNS) + " |")
    return "\n".join(lines) + "\n"


def keypoint_figure(extractors: Mapping[str, KeypointExtractor], dataset: CloudDataset, path: str | Path,
                    sequence: int = 0, frames: int = 4) -> Path:
    """Write the figure to ``path``: ``frames`` evenly spaced frames of sequence ``sequence`` (rows) by
    extractor (columns)."""
    span = dataset.sequences()[sequence]
    picks = np.linspace(span.start, span.stop - 1, frames).round().astype(int)
    colours = plt.get_cmap("hsv")
    fig, axes = plt.subplots(frames, len(extractors), figsize=(3.2 * len(extractors), 2.4 * frames),
                             squeeze=False, sharex=True, sharey=True)
    for column, (name, extractor) in enumerate(extractors.items()):
        extractor.start_sequence(dataset.clouds[span.start])
        keypoints = np.asarray(extractor(dataset.clouds[picks]))  # (frames, K, 3)
        for row, frame in enumerate(picks):
            ax = axes[row, column]
            cloud = dataset.clouds[frame]
            ax.scatter(100 * cloud[:, 0], 100 * cloud[:, 1], s=0.3, c="0.75", rasterized=True)
            ax.scatter(100 * keypoints[row, :, 0], 100 * keypoints[row, :, 1], s=14, edgecolors="k", linewidths=0.3,
                       c=[colours(k / keypoints.shape[1]) for k in range(keypoints.shape[1])])
            ax.set_aspect("equal")
            if row == 0:
                ax.set_title(name)
            if column == 0:
                ax.set_ylabel(f"frame {frame - span.start}\ny (cm)")
            if row == frames - 1:
                ax.set_xlabel("x (cm)")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
