"""The extractor comparison on a synthetic evaluation set: the oracle-like extractor that returns fixed material
points scores zero drift and full PCK, a frozen one drifts; the table and figure are written."""

import numpy as np

from perception.common.comparison import COLUMNS, compare, keypoint_figure, report_table
from perception.common.dataset import CloudDataset
from perception.common.extractor import KeypointExtractor


class FixedPoints(KeypointExtractor):
    """Keypoints = cloud points at fixed indices (the cloud is the material itself here)."""

    num_keypoints = 4

    def extract_batch(self, cloud):
        return cloud[:, :4]


class Frozen(KeypointExtractor):
    """Keypoints = the first frame's points, whatever the cloud does (no tracking)."""

    num_keypoints = 4

    def __init__(self, first):
        self.first = first

    def extract_batch(self, cloud):
        import torch
        return torch.as_tensor(self.first).expand(cloud.shape[0], -1, -1)


def moving_dataset(frames=6, points=50):
    rng = np.random.default_rng(0)
    rest = rng.uniform(-0.05, 0.05, size=(points, 3)).astype(np.float32)
    material = np.stack([rest + [0.004 * t, 0.0, 0.0] for t in range(frames)]).astype(np.float32)
    return CloudDataset(clouds=material, material_points=material, sequence=np.zeros(frames, dtype=np.int64),
                        rest_material_points=rest)


def test_compare_tells_a_tracking_extractor_from_a_frozen_one(tmp_path):
    dataset = moving_dataset()
    extractors = {"fixed": FixedPoints(), "frozen": Frozen(dataset.clouds[0, :4])}
    rows = {row["extractor"]: row for row in compare(extractors, dataset, latency_repeats=2)}
    assert rows["fixed"]["drift_mm"] == 0.0 and rows["fixed"]["pck@5mm"] == 1.0 and rows["fixed"]["jitter_mm"] < 1e-4
    assert rows["frozen"]["drift_mm"] > 1.0 and rows["frozen"]["pck@5mm"] < 1.0
    table = report_table(list(rows.values()))
    assert table.count("\n") == 4 and all(column in table for column in COLUMNS)
    figure = keypoint_figure(extractors, dataset, tmp_path / "kp.png", frames=3)
    assert figure.stat().st_size > 1000
