"""Small network configs and synthetic deformed-box clouds for the perception tests (CPU-sized)."""

import numpy as np
import pytest
import torch

ENCODER = {
    "num_keypoints": 6,
    "levels": [
        {"centroids": 32, "radii": [0.3, 0.6], "samples": [8, 16], "mlps": [[16], [16]]},
        {"centroids": 8, "radii": [0.6, 1.2], "samples": [8, 8], "mlps": [[32], [32]]},
    ],
    "propagation": [[32], [32]],
    "head": [32],
    "edge_mlp": [32],
}
SMALL_CONFIGS = {
    "keygrid": {**ENCODER, "decoder": [[32], [32]], "reconstruction_mlp": [32], "grid_shape": [8, 8, 4], "nu": 0.01},
    "pointnet2": {**{k: v for k, v in ENCODER.items() if k != "edge_mlp"}, "decoder": [[32], [32]],
                  "reconstruction_mlp": [32]},
    "skeleton_merger": {**ENCODER, "samples_per_edge": 6},
}


@pytest.fixture(autouse=True)
def single_thread():
    """Other people benchmark on the test machine: keep torch to one thread."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def deformed_boxes(count: int, points: int = 128, seed: int = 0) -> np.ndarray:
    """``(count, points, 3)`` float32 clouds in metres: surfaces of a 10 x 6 x 2 cm box, each randomly stretched,
    sheared and bent, then shifted."""
    rng = np.random.default_rng(seed)
    clouds = []
    for _ in range(count):
        unit = rng.uniform(-1.0, 1.0, size=(points, 3))
        face = rng.integers(0, 3, size=points)
        unit[np.arange(points), face] = rng.choice([-1.0, 1.0], size=points)
        xyz = unit * np.array([0.05, 0.03, 0.01]) * rng.uniform(0.8, 1.2, size=3)
        xyz[:, 0] += rng.uniform(-0.3, 0.3) * xyz[:, 1]  # shear
        xyz[:, 2] += rng.uniform(-4.0, 4.0) * xyz[:, 0] ** 2  # bend
        clouds.append(xyz + rng.uniform(-0.2, 0.2, size=3))
    return np.asarray(clouds, dtype=np.float32)


@pytest.fixture
def boxes():
    """:func:`deformed_boxes`."""
    return deformed_boxes


@pytest.fixture
def build_small():
    """``build_small(name, **overrides)``: the plugin with its small config, weights seeded with 0."""

    def build(name, **overrides):
        import perception

        torch.manual_seed(0)
        return perception.make({"name": name, **SMALL_CONFIGS[name]}, **overrides)

    return build
