"""The feasible command set and its convex subset X_cfeas (paper §III-C, Fig. 4).

A command p = [vx, vy, q_z] is feasible when the closed loop walks 30 s at it without falling.
The border is found by bisection along rays from the origin of the (vx, vy) plane at each tested
height: ray k has direction d_k = [vx_box cos(theta_k), vy_box sin(theta_k)] (theta uniform, so
rays spread over the test box [-vx_box, vx_box] x [-vy_box, vy_box]) and the border fraction r_k in
[0, 1] is bisected to ``tol``. The feasible region at a height is the star-shaped polygon of the
border points; the set's volume integrates those areas over height.

X_cfeas is the convex hull of the border points of chosen heights shrunk by a common factor s:
the largest s (in steps) for which every tested command inside the hull was feasible. A height at
which stepping in place falls has no region; the hull runs from the lowest to the highest height
that has one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, Delaunay

from messages import limits


@dataclass(frozen=True)
class SweepPlan:
    heights_m: tuple[float, ...]
    n_rays: int
    vx_box_mps: float = 1.5
    vy_box_mps: float = 0.6
    tol: float = 1.0 / 16.0

    def __post_init__(self) -> None:
        if self.n_rays < 4:
            raise ValueError(f"n_rays must be >= 4, got {self.n_rays}")
        if not self.heights_m or not all(limits.CONTROLLER_Q_Z_M.contains(h) for h in self.heights_m):
            raise ValueError(f"heights must lie in the controller's {list(limits.CONTROLLER_Q_Z_M.as_tuple())} m, "
                             f"got {self.heights_m}")
        if not 0 < self.tol <= 0.5:
            raise ValueError(f"tol must be in (0, 0.5], got {self.tol}")

    def direction(self, k: int) -> tuple[float, float]:
        theta = 2.0 * math.pi * k / self.n_rays
        return self.vx_box_mps * math.cos(theta), self.vy_box_mps * math.sin(theta)

    def command(self, k: int, r: float, height_m: float) -> tuple[float, float, float]:
        dx, dy = self.direction(k)
        return round(r * dx, 6), round(r * dy, 6), float(height_m)


def bisect_ray(feasible, plan: SweepPlan, k: int, height_m: float) -> float:
    """Border fraction r of ray k at ``height_m``; ``feasible(vx, vy, qz) -> bool`` runs trials.

    r = 0 (stepping in place) is tested first; an infeasible height returns -1.
    """
    if not feasible(*plan.command(k, 0.0, height_m)):
        return -1.0
    if feasible(*plan.command(k, 1.0, height_m)):
        return 1.0
    lo, hi = 0.0, 1.0
    while hi - lo > plan.tol + 1e-12:
        mid = 0.5 * (lo + hi)
        if feasible(*plan.command(k, mid, height_m)):
            lo = mid
        else:
            hi = mid
    return lo


def border_points(plan: SweepPlan, borders: dict) -> dict:
    """height -> (n_rays x 2) border points [vx, vy]; ``borders[(k, h)] = r`` (r < 0: none)."""
    out = {}
    for h in plan.heights_m:
        rows = []
        for k in range(plan.n_rays):
            r = max(0.0, borders[(k, h)])
            dx, dy = plan.direction(k)
            rows.append((r * dx, r * dy))
        out[h] = np.array(rows)
    return out


def polygon_area(points: np.ndarray) -> float:
    x, y = points[:, 0], points[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def feasible_volume(plan: SweepPlan, borders: dict) -> float:
    """Volume of the feasible set: per-height border polygon areas integrated over height."""
    pts = border_points(plan, borders)
    hs = sorted(plan.heights_m)
    areas = [polygon_area(pts[h]) for h in hs]  # an infeasible height has all-zero border points
    return float(np.trapezoid(areas, hs)) if len(hs) > 1 else 0.0


def inside_hull(vertices: np.ndarray, points: np.ndarray, eps: float = 1e-9) -> np.ndarray:
    if len(points) == 0:
        return np.zeros(0, dtype=bool)
    return Delaunay(vertices).find_simplex(points, tol=eps) >= 0


@dataclass(frozen=True)
class ConvexSubset:
    vertices: np.ndarray  # K x 3, rows [vx, vy, q_z]
    shrink: float
    volume: float
    feasible_volume: float
    heights_used: tuple[float, ...]

    @property
    def volume_fraction(self) -> float:
        return self.volume / self.feasible_volume if self.feasible_volume > 0 else 0.0


def convex_subset(plan: SweepPlan, borders: dict, tested: list[tuple[float, float, float, bool]],
                  vertex_heights: tuple[float, ...] | None = None, shrink_step: float = 0.02) -> ConvexSubset:
    """The largest common shrink of the border hull that holds only feasible tested commands."""
    pts = border_points(plan, borders)
    usable = [h for h in plan.heights_m if borders[(0, h)] >= 0 and polygon_area(pts[h]) > 1e-6]
    if len(usable) < 2:
        raise ValueError("fewer than two heights with a feasible region: no convex subset")
    # The hull spans every height that has a region: the requested vertex heights that have one,
    # and the lowest and highest that do (on an incline the crouched heights may have none, and
    # the hull then starts at the lowest height the robot steps in place at).
    heights = tuple(sorted({h for h in (vertex_heights or usable) if h in usable}
                           | {min(usable), max(usable)}))
    base = np.vstack([np.column_stack([pts[h], np.full(len(pts[h]), h)]) for h in heights])
    cmds = np.array([t[:3] for t in tested]) if tested else np.zeros((0, 3))
    bad = cmds[[not t[3] for t in tested]] if tested else cmds
    s = 1.0
    while s > 0.05:
        cand = base.copy()
        cand[:, :2] *= s
        hull = ConvexHull(cand)
        verts = cand[hull.vertices]
        if not inside_hull(verts, bad).any():
            vol_feasible = feasible_volume(plan, borders)
            return ConvexSubset(vertices=verts, shrink=s, volume=float(hull.volume),
                                feasible_volume=vol_feasible, heights_used=heights)
        s = round(s - shrink_step, 6)
    raise ValueError("no shrink of the border hull excludes every infeasible tested command")


def sample_inside(vertices: np.ndarray, n: int, seed: int) -> np.ndarray:
    """``n`` commands drawn uniformly inside the hull of ``vertices`` (rejection sampling)."""
    rng = np.random.default_rng(seed)
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    out = []
    while len(out) < n:
        cand = rng.uniform(lo, hi, size=(max(64, 4 * n), 3))
        out.extend(cand[inside_hull(vertices, cand)][: n - len(out)])
    return np.array(out)
