"""Fixed-pixel network inputs (``cloud_sampling=fixed_pixels``): which points they keep, and that along a smooth
motion of a ray-cast box they move smoothly where farthest-point subsets jump."""

from types import SimpleNamespace

import numpy as np
import pytest
import torch

from dom_experiments.loop.clouds import pixel_rankings, prepare_cloud, ranked_pixel_clouds
from dom_experiments.loop.features import FeatureReader
from dom_tasks.scene.camera import top_camera_config
from dom_tasks.scene.raycast_camera import PinholeCamera, RaycastCamera, RaycastOptions
from dom_tasks.softbody import voxel_sponge
from dom_tasks.tasks.options import SpongeTaskOptions
from perception import KeypointExtractor
from perception.common.metrics import roughness

BOX = (0.12, 0.08, 0.03)
CONFIG = top_camera_config((0.0, 0.0, 0.0), 0.3, 320, 240)


class CloudCentroid(KeypointExtractor):
    """One keypoint at the input's centroid and one at its bounding box's centre, in closed form."""

    num_keypoints = 2

    def extract_batch(self, cloud):
        box_centre = 0.5 * (cloud.min(dim=1).values + cloud.max(dim=1).values)
        return torch.stack([cloud.mean(dim=1), box_centre], dim=1)


def box_frames(steps: int = 14):
    """The ray-cast clouds of a box (turned 17 degrees about z, so that its edges cross the pixel grid at an angle)
    gliding and rising under the top camera, with their pixel indices (exact positions: the ManiSkill camera's
    whole millimetres would add their own steps)."""
    mesh = voxel_sponge(BOX, pitch=0.02)
    camera = RaycastCamera(mesh, PinholeCamera.from_config(CONFIG), options=RaycastOptions(whole_millimetres=False))
    turn = np.deg2rad(17.0)
    rotation = np.array([[np.cos(turn), -np.sin(turn), 0.0], [np.sin(turn), np.cos(turn), 0.0], [0.0, 0.0, 1.0]])
    frames = []
    for t in range(steps):
        shift = np.array([0.0004 * t, 0.0002 * t, 0.005 * np.sin(0.2 * t)])
        frame = camera.cast((mesh.vertices.astype(np.float64) @ rotation.T + shift)[None])
        frames.append((frame.cloud(0), np.flatnonzero(frame.hit[0].numpy())))
    return frames


def test_the_best_ranked_pixels_are_kept_in_rank_order():
    rng = np.random.default_rng(0)
    cloud = rng.uniform(-0.05, 0.05, (3000, 3)).astype(np.float32)
    cloud[:, 2] *= 0.02  # a dense sheet: no radius outliers
    pixels = rng.permutation(5000)[:3000]
    rankings = pixel_rankings(2, 5000, seed=3)
    subsets = ranked_pixel_clouds(cloud, pixels, 500, rankings)
    assert subsets.shape == (2, 500, 3) and not np.array_equal(subsets[0], subsets[1])
    for subset, ranking in zip(subsets, rankings, strict=True):
        np.testing.assert_array_equal(subset, cloud[np.argsort(ranking[pixels])[:500]])
    np.testing.assert_array_equal(pixel_rankings(1, 5000, seed=3)[0], rankings[0])  # fixed rankings
    lone = np.vstack([cloud, [[1.0, 1.0, 1.0]]])  # a radius outlier is never taken, however well ranked
    best = np.argsort(rankings[0])[0]
    seen_by = np.r_[np.where(pixels == best, 4999, pixels), best]  # the outlier seen by the best-ranked pixel
    assert not (ranked_pixel_clouds(lone, seen_by, 500, rankings) == 1.0).any()


def test_bad_input_is_refused():
    cloud, pixels, rankings = np.zeros((10, 3), np.float32), np.arange(10), pixel_rankings(1, 10)
    with pytest.raises(ValueError, match="one pixel index per point"):
        ranked_pixel_clouds(cloud, pixels[:5], 4, rankings)
    with pytest.raises(ValueError, match="every pixel index"):
        ranked_pixel_clouds(cloud, pixels + 5, 4, rankings)
    with pytest.raises(ValueError, match="fewer than 20"):
        ranked_pixel_clouds(cloud, pixels, 20, rankings)
    with pytest.raises(ValueError, match="count must be an integer >= 1, got 0"):
        pixel_rankings(0, 10)


def test_fixed_pixel_inputs_move_smoothly_where_farthest_points_jump():
    """A box's centroid moves smoothly (second differences ~0): read through fixed pixels it stays several times
    smoother than through the farthest-point subset of the paper's preparation."""
    frames = box_frames()
    rankings = pixel_rankings(1, CONFIG.width * CONFIG.height)
    extractor = CloudCentroid()
    fixed = np.stack([extractor(ranked_pixel_clouds(cloud, pixels, 2048, rankings)[0]) for cloud, pixels in frames])
    farthest = np.stack([extractor(prepare_cloud(cloud, 2048)) for cloud, _ in frames])
    smooth, rough = (np.array([roughness(k[:, i:i + 1]) for i in range(2)]) for k in (fixed, farthest))
    print(f"roughness (centroid, box centre): fixed pixels {1e3 * smooth} mm, farthest points {1e3 * rough} mm")
    assert smooth[0] < 0.3 * rough[0]


def test_the_feature_reader_reads_fixed_pixels_of_the_top_camera():
    frames = box_frames(2)
    options = SpongeTaskOptions(camera_width=CONFIG.width, camera_height=CONFIG.height)
    env = SimpleNamespace(unwrapped=SimpleNamespace(task_options=options))
    reader = FeatureReader(CloudCentroid(), env, num_points=1024, resamples=3, sampling="fixed_pixels")
    cloud, pixels = frames[1]
    expected = CloudCentroid()(ranked_pixel_clouds(cloud, pixels, 1024, pixel_rankings(3, 320 * 240))).mean(axis=0)
    np.testing.assert_allclose(reader.cloud_keypoints(cloud, pixels=pixels), expected, atol=1e-7)
    np.testing.assert_allclose(reader.cloud_keypoints(cloud[::-1], pixels=pixels[::-1]), expected, atol=1e-7)
    with pytest.raises(ValueError, match="need the pixels that saw the cloud"):
        reader.cloud_keypoints(cloud)  # never guessed from the points' positions
    with pytest.raises(ValueError, match="sampling must be one of"):
        FeatureReader(CloudCentroid(), env, sampling="voxels")
