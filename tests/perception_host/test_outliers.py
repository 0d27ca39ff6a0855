"""The compiled statistical outlier filter keeps exactly the points Open3D's keeps."""

from pathlib import Path

import numpy as np
import open3d as o3d
import pytest

from perception_host.config import PerceptionConfig
from perception_host.depth_cloud import depth_to_cloud
from perception_host.outliers import statistical_inliers


def open3d_inliers(points: np.ndarray, neighbors: int, std_ratio: float) -> np.ndarray:
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    _, kept = cloud.remove_statistical_outlier(neighbors, std_ratio)
    return np.asarray(kept, dtype=np.int64)


def recorded_clouds():
    """The down-sampled camera-frame clouds of the recorded 071_slope frames (depth noise on)."""
    data = np.load(Path(__file__).parent / "fixtures" / "arch_on_slope_frames.npz")
    fx, fy, cx, cy = (float(v) for v in data["K"])
    height, width = data["depth"].shape[1:]
    intrinsic = o3d.camera.PinholeCameraIntrinsic(width, height, fx, fy, cx, cy)
    for depth in data["depth"][::3]:
        cloud = o3d.geometry.PointCloud.create_from_depth_image(
            o3d.geometry.Image(depth.astype(np.float32)), intrinsic, np.eye(4), depth_scale=1.0,
            depth_trunc=6.0)
        yield np.asarray(cloud.voxel_down_sample(0.05).points).copy()


def test_recorded_frames_keep_the_same_points_as_open3d():
    removed = 0
    for points in recorded_clouds():
        expected = open3d_inliers(points, 6, 2.5)
        assert len(points) > 1000
        for cell_m in (0.035, 0.05, 0.2):  # the search cube sets the speed, not the result
            assert np.array_equal(statistical_inliers(points, 6, 2.5, cell_m), expected)
        removed += len(points) - len(expected)
    assert removed > 0  # the frames have outliers to remove


@pytest.mark.parametrize("seed", range(12))
def test_random_clouds_keep_the_same_points_as_open3d(seed):
    rng = np.random.default_rng(seed)
    count = int(rng.integers(8, 2500))
    points = rng.normal(size=(count, 3)) * rng.uniform(0.01, 3.0, size=3)
    points[: count // 50] *= 40.0  # a few far outliers: the search grows to all points
    if seed % 3 == 0:  # points on a 5 cm lattice (ties of distance), as down-sampling leaves
        points = np.round(points / 0.05) * 0.05 + rng.normal(scale=1e-3, size=points.shape)
    neighbors = int(rng.integers(1, min(count - 1, 16) + 1))
    std_ratio = float(rng.uniform(0.3, 3.0))
    cell_m = float(rng.uniform(0.002, 0.5))
    expected = open3d_inliers(points, neighbors, std_ratio)
    assert 0 < len(expected) < count
    assert np.array_equal(statistical_inliers(points, neighbors, std_ratio, cell_m), expected)


def test_an_isolated_point_is_removed_and_a_cluster_kept():
    grid = np.stack(np.meshgrid(*(np.arange(6) * 0.05,) * 2, indexing="ij"), -1).reshape(-1, 2)
    points = np.column_stack([grid, np.zeros(len(grid))])
    points = np.vstack([points, [[2.0, 2.0, 2.0]]])
    kept = statistical_inliers(points, 6, 2.5, 0.035)
    assert np.array_equal(kept, np.arange(len(grid)))


def test_depth_cloud_with_the_statistical_filter_matches_open3d_end_to_end():
    data = np.load(Path(__file__).parent / "fixtures" / "arch_on_slope_frames.npz")
    fx, fy, cx, cy = (float(v) for v in data["K"])
    config = PerceptionConfig()
    depth, pose = data["depth"][9].astype(np.float32), data["T"][9]
    ours = depth_to_cloud(depth, fx, fy, cx, cy, pose, config).points_world_m
    height, width = depth.shape
    cloud = o3d.geometry.PointCloud.create_from_depth_image(
        o3d.geometry.Image(depth), o3d.camera.PinholeCameraIntrinsic(width, height, fx, fy, cx, cy),
        np.eye(4), depth_scale=1.0, depth_trunc=config.max_depth_m)
    cloud = cloud.select_by_index(np.flatnonzero(np.asarray(cloud.points)[:, 2] >= config.min_depth_m))
    cloud = cloud.voxel_down_sample(config.downsample_voxel_m)
    cloud, _ = cloud.remove_statistical_outlier(config.outlier_neighbors, config.outlier_std_ratio)
    cloud.transform(pose)
    assert np.array_equal(ours, np.asarray(cloud.points))


def test_too_few_points_is_an_error():
    with pytest.raises(ValueError):
        statistical_inliers(np.zeros((6, 3)), 6, 2.5, 0.05)
    with pytest.raises(ValueError):
        statistical_inliers(np.random.default_rng(0).normal(size=(20, 3)), 6, 2.5, 0.0)
