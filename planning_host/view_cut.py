"""X_cfeas cut to the walking directions the depth camera sees ("look where you walk").

Unexplored cells are free to A*; walking backward or sideways goes into space the map has not
seen (in obstructed_door the robot side-stepped into a wall it had never seen). The planners
therefore plan in X_cfeas ∩ {vx >= -max_backward} ∩ {|vy| <= tan(half angle) vx + allowance}:
a convex subset of a convex set that still holds standing in place.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.spatial import ConvexHull, HalfspaceIntersection

from closed_loop_data import ClosedLoopData

__all__ = ["limit_to_view"]


def limit_to_view(data: ClosedLoopData, max_backward_mps: float, view_half_angle_deg: float = 0.0,
                  view_lateral_allowance_mps: float = 0.0) -> ClosedLoopData:
    """X_cfeas intersected with vx >= -max_backward_mps and, when ``view_half_angle_deg`` > 0,
    with the walking directions the depth camera sees: |vy| <= tan(half angle) vx + allowance
    (two half-spaces). Returns ``data`` itself when the cut removes nothing."""
    p = data.p_cfeas
    cuts = [[-1.0, 0.0, 0.0, -max_backward_mps]]  # -vx - max_back <= 0
    if view_half_angle_deg > 0.0:
        k = math.tan(math.radians(view_half_angle_deg))
        cuts += [[-k, 1.0, 0.0, -view_lateral_allowance_mps],   # vy - k vx <= allowance
                 [-k, -1.0, 0.0, -view_lateral_allowance_mps]]  # -vy - k vx <= allowance
    cuts = np.array(cuts)
    if np.all(p @ cuts[:, :3].T + cuts[:, 3] <= 1e-12):
        return data
    hull = ConvexHull(p)
    qz_mid = 0.5 * (p[:, 2].min() + p[:, 2].max())
    inner = np.array([0.0, 0.0, qz_mid])  # standing in place: inside X_cfeas (loader check)
    pts = HalfspaceIntersection(np.vstack([hull.equations, cuts]), inner).intersections
    pts = pts[ConvexHull(pts).vertices]
    return dataclasses.replace(data, p_cfeas=np.round(pts, 9))
