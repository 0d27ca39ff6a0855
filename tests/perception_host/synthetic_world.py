"""A tiny ray caster for perception unit tests: axis-aligned boxes over a piecewise-linear ground.

Independent of robot_host so the pure core can be tested alone. Depth is optical z in metres,
0 = no return (beyond `max_depth_m`), like the simulated RealSense.
"""

from __future__ import annotations

import math

import numpy as np

FOV_H_RAD = math.radians(87.0)
FOV_V_RAD = math.radians(58.0)


def intrinsics(width: int = 106, height: int = 60) -> tuple[float, float, float, float]:
    fx = (width / 2) / math.tan(FOV_H_RAD / 2)
    fy = (height / 2) / math.tan(FOV_V_RAD / 2)
    return fx, fy, (width - 1) / 2, (height - 1) / 2


def camera_pose(position_m, yaw_rad: float, tilt_down_rad: float) -> np.ndarray:
    """T_world_camera of an optical frame looking along heading `yaw_rad`, pitched down."""
    c, s = math.cos(tilt_down_rad), math.sin(tilt_down_rad)
    z_axis = np.array([c, 0.0, -s])
    x_axis = np.array([0.0, -1.0, 0.0])
    y_axis = np.cross(z_axis, x_axis)
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    yaw = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    pose = np.eye(4)
    pose[:3, :3] = yaw @ np.stack([x_axis, y_axis, z_axis], axis=1)
    pose[:3, 3] = position_m
    return pose


def render_depth(T_world_camera: np.ndarray, boxes, profile=((0.0, 0.0),), width: int = 106,
                 height: int = 60, max_depth_m: float = 6.0, noise_std_m: float = 0.0,
                 rng: np.random.Generator | None = None) -> np.ndarray:
    """Depth image of `boxes` ([(min_xyz, max_xyz), ...]) and the ground profile.

    Noise: Gaussian depth error with standard deviation `noise_std_m` at 2 m, growing with the
    square of the depth (stereo-like)."""
    fx, fy, cx, cy = intrinsics(width, height)
    v, u = np.mgrid[0:height, 0:width]
    dirs_cam = np.stack([(u - cx) / fx, (v - cy) / fy, np.ones_like(u, dtype=float)], axis=-1)
    dirs = dirs_cam.reshape(-1, 3) @ T_world_camera[:3, :3].T  # scaled so optical z = 1
    origin = T_world_camera[:3, 3]
    t_best = np.full(len(dirs), np.inf)
    for lo, hi in boxes:
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (np.asarray(lo) - origin) / dirs
            t2 = (np.asarray(hi) - origin) / dirs
        t_near = np.nanmax(np.minimum(t1, t2), axis=1)
        t_far = np.nanmin(np.maximum(t1, t2), axis=1)
        hit = (t_near <= t_far) & (t_far > 0) & (t_near > 0)
        t_best = np.where(hit & (t_near < t_best), t_near, t_best)
    t_best = np.minimum(t_best, _ground_hit(origin, dirs, profile))
    if noise_std_m > 0:
        rng = np.random.default_rng(0) if rng is None else rng
        finite = t_best <= max_depth_m
        noise = rng.normal(0.0, noise_std_m, t_best.shape)
        t_best[finite] += noise[finite] * t_best[finite] ** 2 / 4.0
    depth = np.where((t_best <= max_depth_m) & (t_best > 0), t_best, 0.0)
    return depth.reshape(height, width).astype(np.float32)


def _ground_hit(origin, dirs, profile) -> np.ndarray:
    """Ray parameter of the first hit with the piecewise-linear ground (exact, per segment)."""
    pts = [(float(x), float(z)) for x, z in profile]
    pieces = [(-np.inf, pts[0][0], 0.0, pts[0][1])]  # (x_lo, x_hi, slope, intercept)
    for (xa, za), (xb, zb) in zip(pts, pts[1:]):
        slope = (zb - za) / (xb - xa)
        pieces.append((xa, xb, slope, za - slope * xa))
    pieces.append((pts[-1][0], np.inf, 0.0, pts[-1][1]))
    t_hit = np.full(len(dirs), np.inf)
    for x_lo, x_hi, slope, intercept in pieces:
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (intercept + slope * origin[0] - origin[2]) / (dirs[:, 2] - slope * dirs[:, 0])
        x = origin[0] + t * dirs[:, 0]
        ok = (t > 0) & (x >= x_lo) & (x <= x_hi)
        t_hit = np.where(ok & (t < t_hit), t, t_hit)
    return t_hit
