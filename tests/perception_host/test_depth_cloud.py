"""Depth image -> world cloud: intrinsics, pose, range limits, no-return rays, input checks."""

import math

import numpy as np
import pytest

from perception_host.config import PerceptionConfig
from perception_host.depth_cloud import depth_to_cloud
from synthetic_world import camera_pose, intrinsics, render_depth

CFG = PerceptionConfig(outlier_method="none", downsample_voxel_m=0.0)


def test_flat_floor_back_projects_onto_z_zero_in_the_world():
    pose = camera_pose((1.0, 2.0, 1.2), math.radians(30.0), math.radians(30.0))
    depth = render_depth(pose, [])
    cloud = depth_to_cloud(depth, *intrinsics(), pose, CFG)
    assert len(cloud.points_world_m) == np.count_nonzero((depth >= 0.3) & (depth <= 6.0))
    assert np.allclose(cloud.points_world_m[:, 2], 0.0, atol=1e-4)
    assert np.allclose(cloud.origin_world_m, [1.0, 2.0, 1.2])
    heading = cloud.points_world_m[:, :2] - [1.0, 2.0]
    along = heading @ [math.cos(math.radians(30.0)), math.sin(math.radians(30.0))]
    assert np.all(along > 0)


def test_range_limits_and_no_return_rays():
    fx, fy, cx, cy = intrinsics(8, 4)
    depth = np.full((4, 8), 2.0, dtype=np.float32)
    depth[0, 5:] = 0.0  # no return
    depth[3, 0] = 0.1  # too close: no information
    depth[2, 7] = 7.0  # beyond range: counts as no return
    pose = np.eye(4)
    before = depth.copy()
    cloud = depth_to_cloud(depth, fx, fy, cx, cy, pose, CFG)
    assert np.array_equal(depth, before)
    assert len(cloud.points_world_m) == 32 - 5
    assert cloud.no_return_dirs_world.shape == (4, 3)
    assert np.allclose(np.linalg.norm(cloud.no_return_dirs_world, axis=1), 1.0)
    u, v = 5, 0
    expected = np.array([(u - cx) / fx, (v - cy) / fy, 1.0])
    assert np.allclose(cloud.no_return_dirs_world[0], expected / np.linalg.norm(expected))


def test_blank_pixels_that_may_hide_a_close_surface_are_not_free():
    fx, fy, cx, cy = intrinsics(8, 4)
    depth = np.full((4, 8), 2.0, dtype=np.float32)
    depth[0, 1] = 0.0  # blank next to a near return: maybe a surface closer than 0.3 m
    depth[0, 7] = 0.0  # blank far from it: trusted
    depth[1, 0] = 0.4  # near return
    cloud = depth_to_cloud(depth, fx, fy, cx, cy, np.eye(4), CFG)
    assert cloud.no_return_dirs_world.shape == (1, 3)
    mostly_blank = np.zeros((4, 8), dtype=np.float32)
    mostly_blank[3, :3] = 2.0  # 3 of 32 pixels return: the camera faces something too close
    cloud = depth_to_cloud(mostly_blank, fx, fy, cx, cy, np.eye(4), CFG)
    assert cloud.no_return_dirs_world.shape == (0, 3)


def test_statistical_outlier_removal_drops_isolated_points():
    fx, fy, cx, cy = intrinsics(40, 30)
    depth = np.full((30, 40), 2.0, dtype=np.float32)
    depth[15, 20] = 4.0  # a flying pixel far behind the wall
    cfg = PerceptionConfig(outlier_method="statistical", downsample_voxel_m=0.0)
    cloud = depth_to_cloud(depth, fx, fy, cx, cy, np.eye(4), cfg)
    assert len(cloud.points_world_m) >= 0.85 * 40 * 30  # the wall stays (its rim may thin)
    assert np.all(np.abs(cloud.points_world_m[:, 2] - 2.0) < 1e-5)
    cfg = PerceptionConfig(outlier_method="radius", downsample_voxel_m=0.0, outlier_radius_m=0.25)
    cloud = depth_to_cloud(depth, fx, fy, cx, cy, np.eye(4), cfg)
    assert len(cloud.points_world_m) == 40 * 30 - 1
    assert np.all(np.abs(cloud.points_world_m[:, 2] - 2.0) < 1e-5)


def test_image_filter_drops_flying_pixels_and_keeps_edges_and_thin_posts():
    fx, fy, cx, cy = intrinsics(40, 30)
    depth = np.full((30, 40), 2.0, dtype=np.float32)
    depth[:, 30:] = 4.0  # a background beyond the wall's right edge
    depth[10, 29] = 3.0  # a flying pixel on the edge, between wall and background
    depth[15, 10] = 3.5  # a speckle in the wall
    depth[:, 5] = 1.0  # a one-pixel-wide post in front of the wall
    cfg = PerceptionConfig(outlier_method="image", downsample_voxel_m=0.0)
    z = depth_to_cloud(depth, fx, fy, cx, cy, np.eye(4), cfg).points_world_m[:, 2]
    assert not np.any(np.isclose(z, 3.0)) and not np.any(np.isclose(z, 3.5))
    # the post loses only its two end pixels at the image border (one neighbour each)
    assert np.sum(np.isclose(z, 1.0)) == 28 and np.sum(np.isclose(z, 4.0)) == 300
    assert np.sum(np.isclose(z, 2.0)) == 40 * 30 - 300 - 30 - 2
    assert PerceptionConfig().outlier_method == "statistical"  # the default (see docs)


def test_voxel_downsampling_thins_the_cloud():
    pose = camera_pose((0.0, 0.0, 1.2), 0.0, math.radians(30.0))
    depth = render_depth(pose, [], width=212, height=120)
    full = depth_to_cloud(depth, *intrinsics(212, 120), pose, CFG)
    thin = depth_to_cloud(depth, *intrinsics(212, 120), pose,
                          PerceptionConfig(outlier_method="none", downsample_voxel_m=0.1))
    assert len(thin.points_world_m) < len(full.points_world_m) / 3


@pytest.mark.parametrize("change, fragment", [
    ({"depth_m": np.full((4, 4), np.nan, dtype=np.float32)}, "finite"),
    ({"depth_m": -np.ones((4, 4), dtype=np.float32)}, "non-negative"),
    ({"depth_m": np.ones(4, dtype=np.float32)}, "H x W"),
    ({"depth_m": np.ones((4, 4), dtype=np.int32)}, "floating"),
    ({"fx": 0.0}, "fx"),
    ({"cy": float("nan")}, "cy"),
    ({"T_world_camera": np.eye(3)}, "4x4"),
    ({"T_world_camera": np.diag([2.0, 1.0, 1.0, 1.0])}, "orthonormal"),
])
def test_bad_frames_raise(change, fragment):
    args = {"depth_m": np.ones((4, 4), dtype=np.float32), "fx": 10.0, "fy": 10.0, "cx": 2.0,
            "cy": 2.0, "T_world_camera": np.eye(4), **change}
    with pytest.raises(ValueError, match=fragment):
        depth_to_cloud(config=CFG, **args)
