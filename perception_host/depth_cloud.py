"""Depth image -> filtered point cloud in the world frame (Open3D), plus the rays with no return.

Pinhole back-projection of pixel (u, v) with depth d (optical z, metres), optical frame
x right, y down, z forward (docs/ARCHITECTURE.md):

    p_camera = [(u - c_x) d / f_x, (v - c_y) d / f_y, d],    p_world = T_world_camera [p_camera; 1]

| symbol | meaning | unit |
|---|---|---|
| d | depth along the optical axis; 0 means no return | m |
| f_x, f_y | focal lengths | px |
| c_x, c_y | principal point | px |
| T_world_camera | camera (optical frame) pose in the world | 4x4 |

Steps: with `outlier_method = "image"`, isolated pixels dropped (a return with fewer than
`outlier_pixel_neighbors` of its 8 neighbours at a similar depth); back-projection (Open3D
`PointCloud.create_from_depth_image`, depth truncated at `max_depth_m`), depths below
`min_depth_m` dropped, voxel down-sampling (Open3D), with "statistical" (the default; Open3D's
statistical outlier removal, computed by `outliers.statistical_inliers` with the same result in
about a third of the time) or "radius" (Open3D's) outlier removal on the cloud, transform to the
world. Pixels with no return (d = 0) or beyond
`max_depth_m` become unit ray directions in the world: the space along them up to `max_depth_m` was
seen empty, unless they may hide a surface closer than the minimum range (next to near returns, or
most of the image blank; see `_trusted_no_return`). Pixels closer than `min_depth_m` carry no
information and are ignored.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import open3d as o3d
from numpy.typing import NDArray
from scipy import ndimage

from perception_host.config import PerceptionConfig
from perception_host.outliers import statistical_inliers


SEARCH_CELL_PER_VOXEL = 0.7
"""Neighbour-search cubes of the statistical filter, in down-sampling voxels (speed only: 0.7
took 2.6 ms a frame against 3.6 ms at 1.0 and 3.6 ms at 0.5)."""
DEFAULT_SEARCH_VOXEL_M = 0.05
"""The voxel that sets the search cubes when down-sampling is off."""


@dataclasses.dataclass(frozen=True)
class DepthCloud:
    """One frame's evidence in the world frame."""

    origin_world_m: NDArray[np.float64]  # (3,) camera centre
    points_world_m: NDArray[np.float64]  # (N, 3) filtered surface points
    no_return_dirs_world: NDArray[np.float64]  # (M, 3) unit directions of rays with no return


def validate_frame(depth_m: NDArray, fx: float, fy: float, cx: float, cy: float,
                   T_world_camera: NDArray) -> tuple[NDArray[np.float32], NDArray[np.float64]]:
    """Check a frame's arrays and intrinsics; return float32 depth and float64 pose copies."""
    depth = np.asarray(depth_m)
    if depth.ndim != 2 or depth.shape[0] < 1 or depth.shape[1] < 1:
        raise ValueError(f"depth image must be H x W, got shape {depth.shape}")
    if not np.issubdtype(depth.dtype, np.floating):
        raise ValueError(f"depth image must be floating point metres, got dtype {depth.dtype}")
    depth = np.ascontiguousarray(depth, dtype=np.float32)
    if not np.all(np.isfinite(depth)) or np.any(depth < 0):
        raise ValueError("depth image must be finite and non-negative (0 = no return)")
    for name, value in (("fx", fx), ("fy", fy)):
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be positive, got {value!r}")
    for name, value in (("cx", cx), ("cy", cy)):
        if not np.isfinite(value):
            raise ValueError(f"{name} must be finite, got {value!r}")
    pose = np.array(T_world_camera, dtype=np.float64)
    if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
        raise ValueError(f"T_world_camera must be a finite 4x4 matrix, got shape {pose.shape}")
    if not np.allclose(pose[3], [0.0, 0.0, 0.0, 1.0]):
        raise ValueError(f"T_world_camera last row must be [0, 0, 0, 1], got {pose[3]}")
    rotation = pose[:3, :3]
    if not np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-5):
        raise ValueError("T_world_camera rotation is not orthonormal")
    return depth, pose


def depth_to_cloud(depth_m: NDArray, fx: float, fy: float, cx: float, cy: float,
                   T_world_camera: NDArray, config: PerceptionConfig) -> DepthCloud:
    """Back-project, filter and register one depth frame (inputs are not modified)."""
    depth, pose = validate_frame(depth_m, fx, fy, cx, cy, T_world_camera)
    height, width = depth.shape
    intrinsic = o3d.camera.PinholeCameraIntrinsic(width, height, float(fx), float(fy),
                                                  float(cx), float(cy))
    returns = depth
    if config.outlier_method == "image":
        returns = np.where(_isolated_pixels(depth, config), np.float32(0.0), depth)
    cloud = o3d.geometry.PointCloud.create_from_depth_image(
        o3d.geometry.Image(returns), intrinsic, np.eye(4), depth_scale=1.0,
        depth_trunc=config.max_depth_m, stride=1, project_valid_depth_only=True)
    points_camera = np.asarray(cloud.points)
    keep = points_camera[:, 2] >= config.min_depth_m
    if not np.all(keep):
        cloud = cloud.select_by_index(np.flatnonzero(keep))
    if config.downsample_voxel_m > 0 and len(cloud.points) > 0:
        cloud = cloud.voxel_down_sample(config.downsample_voxel_m)
    cloud, keep = _remove_outliers(cloud, config)
    cloud.transform(pose)  # then select: cheaper than Open3D's select_by_index before it
    points_world = np.asarray(cloud.points, dtype=np.float64).reshape(-1, 3)
    points_world = points_world.copy() if keep is None else points_world[keep]

    if config.carve_no_return:
        v, u = np.nonzero(_trusted_no_return(depth, config))
        dirs_camera = np.stack([(u - cx) / fx, (v - cy) / fy, np.ones(u.shape)], axis=1)
        dirs_camera /= np.linalg.norm(dirs_camera, axis=1, keepdims=True)
        no_return = dirs_camera @ pose[:3, :3].T
    else:
        no_return = np.zeros((0, 3))
    return DepthCloud(origin_world_m=pose[:3, 3].copy(), points_world_m=points_world,
                      no_return_dirs_world=no_return)


def _trusted_no_return(depth: NDArray[np.float32], config: PerceptionConfig) -> NDArray[np.bool_]:
    """Pixels whose ray may be taken as empty up to the range limit.

    A stereo camera also returns nothing for surfaces closer than its minimum range, so a pixel
    without return is not trusted when it lies within `no_return_guard_px` pixels of a return
    nearer than `no_return_near_m`, and none is trusted when more than `no_return_max_fraction`
    of the image has no return (the camera is pressed against something)."""
    none = (depth == 0) | (depth > config.max_depth_m)
    if none.mean() > config.no_return_max_fraction:
        return np.zeros_like(none)
    near = (depth > 0) & (depth < config.no_return_near_m)
    if np.any(near):
        guard = config.no_return_guard_px
        # dilation by a (2 guard + 1) square, as two 1-D passes
        near = ndimage.maximum_filter1d(near.view(np.uint8), 2 * guard + 1, axis=0, mode="constant")
        near = ndimage.maximum_filter1d(near, 2 * guard + 1, axis=1, mode="constant").astype(bool)
        none &= ~near
    return none


def _isolated_pixels(depth: NDArray[np.float32], config: PerceptionConfig) -> NDArray[np.bool_]:
    """Returns with fewer than `outlier_pixel_neighbors` of their 8 neighbour pixels at a similar depth:
    |d_n - d| <= `outlier_depth_tol_m` + 3 k d^2 (k = `depth_noise_k_per_m`, the stereo noise).

    Flying pixels between a foreground edge and the background, and isolated speckles, agree with
    no neighbour; a surface, even a thin post or a floor seen at a grazing angle, has neighbours
    along at least one image direction. One pass over the image (a few hundred microseconds),
    against about 10 ms for Open3D's statistical filter on the cloud."""
    height, width = depth.shape
    padded = np.pad(depth, 1)
    tolerance = config.outlier_depth_tol_m + 3.0 * config.depth_noise_k_per_m * depth * depth
    agree = np.zeros(depth.shape, dtype=np.int8)
    for dv in (0, 1, 2):
        for du in (0, 1, 2):
            if dv == 1 and du == 1:
                continue
            neighbour = padded[dv:dv + height, du:du + width]
            agree += (neighbour > 0) & (np.abs(neighbour - depth) <= tolerance)
    return (depth > 0) & (agree < config.outlier_pixel_neighbors)


def _remove_outliers(cloud: o3d.geometry.PointCloud, config: PerceptionConfig
                     ) -> tuple[o3d.geometry.PointCloud, NDArray[np.int64] | None]:
    """The cloud and the indices of its points to keep (None: all)."""
    count = len(cloud.points)
    if config.outlier_method in ("none", "image") or count == 0:
        return cloud, None
    if config.outlier_method == "statistical":
        if count <= config.outlier_neighbors:
            return cloud, None
        # Open3D's remove_statistical_outlier, same indices (outliers.py)
        cell_m = SEARCH_CELL_PER_VOXEL * (config.downsample_voxel_m or DEFAULT_SEARCH_VOXEL_M)
        keep = statistical_inliers(np.asarray(cloud.points), config.outlier_neighbors,
                                   config.outlier_std_ratio, cell_m)
        return cloud, (None if keep.size == count else keep)
    filtered, _ = cloud.remove_radius_outlier(config.outlier_min_points, config.outlier_radius_m)
    return filtered, None
