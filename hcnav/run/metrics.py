"""Figures of a run, from the supervisor's log and the scenario's geometry.

Clearances use the pelvis point of the odometry trajectory and the scenario's solids
(``robot_host.worlds.scenario_solids``):

- ground clearance: the smallest horizontal distance from the pelvis to the footprint of any
  ground obstacle (boxes, walls, posts, doors) minus ``robot_radius_m`` (0.2 m, Cassie's footprint
  radius, §VI-B); negative means the footprint overlapped an obstacle;
- ceiling clearance: over the samples whose pelvis lies under an overhang's footprint, the
  smallest (underside above the ground) - (walking height + 0.25 m sensor stack).
"""

from __future__ import annotations

import math

import numpy as np

ROBOT_RADIUS_M = 0.2
SENSOR_STACK_M = 0.25


def _polygon_distance(poly: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Distance of each point to a convex polygon (0 inside)."""
    d = np.full(len(pts), np.inf)
    inside = np.ones(len(pts), dtype=bool)
    n = len(poly)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        ab = b - a
        t = np.clip(((pts - a) @ ab) / max(ab @ ab, 1e-12), 0.0, 1.0)
        proj = a + t[:, None] * ab
        d = np.minimum(d, np.linalg.norm(pts - proj, axis=1))
        cross = ab[0] * (pts[:, 1] - a[1]) - ab[1] * (pts[:, 0] - a[0])
        inside &= cross >= 0.0
    d[inside] = 0.0
    return d


def clearances(scenario, odom: np.ndarray, heights: np.ndarray) -> dict:
    """Minimum ground and ceiling clearance along the trajectory (see module docstring)."""
    from robot_host.worlds import scenario_solids

    if len(odom) == 0:
        return {"min_ground_clearance_m": None, "min_ceiling_clearance_m": None}
    pts = odom[:, 1:3]
    ground, ceiling = math.inf, math.inf
    under_any = False
    for solid in scenario_solids(scenario):
        poly = np.array(solid.footprint_xy_m)
        dist = _polygon_distance(poly, pts)
        if solid.role == "overhang":
            under = dist <= 0.0
            if under.any():
                under_any = True
                ceiling = min(ceiling, float(np.min(solid.clearance_m - (heights[under] + SENSOR_STACK_M))))
        else:
            ground = min(ground, float(dist.min()) - ROBOT_RADIUS_M)
    return {"min_ground_clearance_m": None if math.isinf(ground) else ground,
            "min_ceiling_clearance_m": ceiling if under_any else None}


def percentiles(values, scale: float = 1.0) -> dict:
    arr = np.asarray(values, dtype=float) * scale
    if arr.size == 0:
        return {"count": 0}
    return {"count": int(arr.size), "p50": float(np.percentile(arr, 50)), "p99": float(np.percentile(arr, 99)),
            "max": float(arr.max())}


def path_length(odom: np.ndarray) -> float:
    if len(odom) < 2:
        return 0.0
    return float(np.sum(np.linalg.norm(np.diff(odom[:, 1:3], axis=0), axis=1)))


def share_inside(data, commands: np.ndarray) -> float | None:
    """Share of commands whose gait parameter [vx, vy, qz] lies in X_cfeas (yaw rate in range)."""
    if data is None or len(commands) == 0:
        return None
    p = commands[:, 1:4]
    inside = data.contains(p, tol=1e-6)
    lo, hi = data.yaw_rate_range_radps
    inside &= (commands[:, 4] >= lo - 1e-9) & (commands[:, 4] <= hi + 1e-9)
    return float(np.mean(inside))


def height_under(grid, xy: np.ndarray) -> np.ndarray:
    """Admissible height of the grid cell under each xy (nan outside, inf = nothing overhead)."""
    if grid is None:
        return np.full(len(xy), np.nan)
    res = grid.resolution_m
    col = np.floor((xy[:, 0] - grid.origin_xy_m[0]) / res).astype(int)
    row = np.floor((xy[:, 1] - grid.origin_xy_m[1]) / res).astype(int)
    h, w = grid.admissible_height_m.shape
    ok = (row >= 0) & (row < h) & (col >= 0) & (col < w)
    out = np.full(len(xy), np.nan)
    out[ok] = grid.admissible_height_m[row[ok], col[ok]]
    return out
