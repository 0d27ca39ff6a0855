"""Local goal on the global path (paper §VI-C-2, docs/design.md §6).

The local goal is the point ``lookahead_m`` (1 m) ahead of the robot along the global path:

    s_r   = arc length of the robot's projection onto the path polyline
    goal  = path point at arc length  s_r + lookahead_m,
            linearly interpolated between the two waypoints around that arc length

If less than ``lookahead_m`` of path remains, the goal is the path's last waypoint (the global
goal itself). The projection is the closest point of the whole polyline, so the local goal is a
continuous function of the robot position wherever that closest point is unique (everywhere
except on the medial axis of a sharply bent path), and it never moves backwards along the path
while the robot advances.

| symbol      | meaning                                   | unit |
|-------------|-------------------------------------------|------|
| path_xy_m   | global path waypoints, K x 2, world frame | m    |
| robot_xy_m  | robot position, world frame               | m    |
| lookahead_m | distance ahead along the path (1.0)       | m    |
"""

from __future__ import annotations

import numpy as np

__all__ = ["local_goal", "project_onto_path"]


def _arc_lengths(path: np.ndarray) -> np.ndarray:
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


def _validated(path_xy_m: np.ndarray, robot_xy_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    path = np.asarray(path_xy_m, dtype=np.float64)
    robot = np.asarray(robot_xy_m, dtype=np.float64).reshape(-1)
    if path.ndim != 2 or path.shape[1] != 2 or path.shape[0] < 1:
        raise ValueError(f"path_xy_m must be K x 2 with K >= 1, got shape {path.shape}")
    if robot.shape != (2,):
        raise ValueError(f"robot_xy_m must be 2 numbers, got shape {robot.shape}")
    if not (np.all(np.isfinite(path)) and np.all(np.isfinite(robot))):
        raise ValueError("path and robot position must be finite")
    return path, robot


def project_onto_path(path_xy_m: np.ndarray, robot_xy_m: np.ndarray) -> float:
    """Arc length (m) of the closest point of the path polyline to the robot."""
    path, robot = _validated(path_xy_m, robot_xy_m)
    if path.shape[0] == 1:
        return 0.0
    a, b = path[:-1], path[1:]
    ab = b - a
    len2 = np.einsum("ij,ij->i", ab, ab)
    t = np.where(len2 > 0.0, np.einsum("ij,ij->i", robot - a, ab) / np.where(len2 > 0, len2, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    closest = a + t[:, None] * ab
    d2 = np.einsum("ij,ij->i", closest - robot, closest - robot)
    k = int(np.argmin(d2))
    s = _arc_lengths(path)
    return float(s[k] + t[k] * np.sqrt(len2[k]))


def local_goal(path_xy_m: np.ndarray, robot_xy_m: np.ndarray, lookahead_m: float = 1.0) -> np.ndarray:
    """The local goal (world xy, m): ``lookahead_m`` ahead of the robot along the path."""
    if not (np.isfinite(lookahead_m) and lookahead_m >= 0.0):
        raise ValueError(f"lookahead_m must be non-negative, got {lookahead_m!r}")
    path, robot = _validated(path_xy_m, robot_xy_m)
    if path.shape[0] == 1:
        return path[0].copy()
    s = _arc_lengths(path)
    target = project_onto_path(path, robot) + lookahead_m
    if target >= s[-1]:
        return path[-1].copy()
    k = int(np.searchsorted(s, target, side="right")) - 1
    k = min(max(k, 0), path.shape[0] - 2)
    seg = s[k + 1] - s[k]
    t = 0.0 if seg <= 0.0 else (target - s[k]) / seg
    return path[k] + t * (path[k + 1] - path[k])
