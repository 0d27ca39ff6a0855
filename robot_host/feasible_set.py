"""The robot host's copy of X_cfeas: reading it from the closed-loop data files and projecting onto it.

The convex feasible command set X_cfeas (docs/design.md §3, paper §III-C) is the convex hull of the vertices
``p_cfeas`` measured by the characterization tool, rows p = [vx, vy, q_z] of the gait parameter in
the heading frame. The command gate (``command_gate.py``) moves every accepted command's p onto

    P = X_cfeas ∩ B,    B = [vx_lo, vx_hi] x [vy_lo, vy_hi] x [q_z_lo, q_z_hi]   (the command box)

by the exact projection in a weighted Euclidean metric

    proj_P(p) = argmin_{x in P} ||W (x - p)||_2,    W = diag(1, 1, w),

with vx, vy in m/s and q_z in m. The weight w on the walking height (``height_weight``, default
30) is there for safety: in plain Euclidean distance (w = 1) a command too fast for a crouched
height is moved mostly *up* the slanted side of X_cfeas (on the measured flat set, [0.9, 0.3,
0.65] lands at q_z = 0.80 m, and commands inside the box rise by up to 0.24 m), and a higher
walking height can hit the ceiling the planner crouched for. With w = 30, 1 cm of height costs as
much as 0.3 m/s of speed: the same command lands at [0.27, 0.10, 0.654] and no command inside the
box rises by more than 8 mm on that set (a height outside the box still moves into it).

P is a 3-D polytope: its vertices come from intersecting the half-spaces of the hull of
``p_cfeas`` (``scipy.spatial.ConvexHull``) with those of B, and its boundary is triangulated once,
in the scaled coordinates W x where the weighted projection is a Euclidean one. A point inside P is its own projection; a point outside lands on
the nearest boundary triangle, and the nearest point of a triangle is either the point's foot on
the triangle's plane (when it falls inside the triangle) or the nearest point of one of its three
edges. Taking the nearest of those candidates over all triangles is exact (to rounding) and costs
well under a millisecond.

| symbol  | meaning                                           | unit        |
|---------|---------------------------------------------------|-------------|
| p       | gait parameter [vx, vy, q_z], heading frame       | m/s, m/s, m |
| p_cfeas | K x 3 vertices of X_cfeas                          | m/s, m/s, m |
| B       | the command gate's box for [vx, vy, q_z]          | m/s, m/s, m |
| w       | weight of q_z in the projection metric            | (m/s)/m     |

The sets come from the closed-loop data files the planners plan on
(``closed_loop_data/data/closed_loop_<slope>.json``, ``docs/closed_loop_data.md``), read and
validated by the shared package ``closed_loop_data`` (the same loader, file naming and slope
choice as the planning host), so both hosts hold the same X_cfeas.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

from closed_loop_data import (ClosedLoopDataError, choose_slope, closed_loop_data_path, load_closed_loop_data,
                              measured_slopes)

__all__ = ["FeasibleSetError", "FeasibleSets", "Polytope", "load_feasible_sets"]

INSIDE_TOL = 1e-9


class FeasibleSetError(ValueError):
    """A closed-loop data file cannot serve as X_cfeas; the message names the file and the field."""

    def __init__(self, path: str | Path, field: str, message: str) -> None:
        super().__init__(f"{path}: {field}: {message}")
        self.path = str(path)
        self.field = field


class Polytope:
    """A bounded, full-dimensional convex polytope in R^3 given by half-spaces ``A x + b <= 0``,
    with the projection in the metric ``||diag(weights) (x - p)||``."""

    def __init__(self, halfspaces: np.ndarray, weights: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> None:
        self.weights = np.array(weights, dtype=np.float64)
        if self.weights.shape != (3,) or not np.all(np.isfinite(self.weights)) or np.any(self.weights <= 0):
            raise ValueError(f"projection weights must be three positive numbers, got {weights!r}")
        hs = np.array(halfspaces, dtype=np.float64)
        norms = np.linalg.norm(hs[:, :3], axis=1)
        # Chebyshev centre: max r s.t. a_i x + r |a_i| <= -b_i; a strictly interior point for qhull
        res = linprog(np.array([0.0, 0.0, 0.0, -1.0]), A_ub=np.column_stack([hs[:, :3], norms]), b_ub=-hs[:, 3],
                      bounds=[(None, None)] * 3 + [(0.0, None)], method="highs")
        if res.status != 0 or res.x[3] < 1e-6:
            raise ValueError("the half-spaces enclose no full-dimensional polytope (empty or flat intersection)")
        vertices = HalfspaceIntersection(hs, res.x[:3]).intersections
        hull = ConvexHull(vertices)
        self.vertices = vertices[hull.vertices]
        self.equations = hull.equations  # unit outward normals n and offsets d: n x + d <= 0 inside
        # one row per face (qhull gives one per triangle, coplanar ones repeated)
        self.faces = np.unique(np.round(hull.equations, 12), axis=0)
        self.volume = float(hull.volume)
        # the boundary in scaled coordinates W x, where the weighted projection is Euclidean
        scaled = ConvexHull(vertices * self.weights)
        self._eq_w = scaled.equations
        self._triangles_w = scaled.points[scaled.simplices]  # (T, 3 corners, 3)

    def contains(self, p: np.ndarray, tol: float = INSIDE_TOL) -> bool:
        return bool(np.all(self.equations[:, :3] @ np.asarray(p, dtype=np.float64) + self.equations[:, 3] <= tol))

    def project(self, p: np.ndarray) -> np.ndarray:
        """The nearest point of the polytope to ``p`` in the weighted metric (a new array)."""
        x0 = np.array(p, dtype=np.float64)
        if self.contains(x0, 0.0):
            return x0
        x = x0 * self.weights
        tri, eq = self._triangles_w, self._eq_w
        a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
        # foot on each triangle's plane, kept when its barycentric coordinates are all >= 0
        foot = x - (eq[:, :3] @ x + eq[:, 3])[:, None] * eq[:, :3]
        v0, v1, v2 = b - a, c - a, foot - a
        d00, d01, d11 = (v0 * v0).sum(1), (v0 * v1).sum(1), (v1 * v1).sum(1)
        d20, d21 = (v2 * v0).sum(1), (v2 * v1).sum(1)
        den = d00 * d11 - d01 * d01
        u = (d11 * d20 - d01 * d21) / den
        v = (d00 * d21 - d01 * d20) / den
        in_face = (u >= 0.0) & (v >= 0.0) & (u + v <= 1.0)
        # nearest point of every edge (segment clamp covers the vertices)
        starts = np.concatenate([a, b, c])
        ends = np.concatenate([b, c, a])
        seg = ends - starts
        t = np.clip(((x - starts) * seg).sum(1) / (seg * seg).sum(1), 0.0, 1.0)
        candidates = np.concatenate([foot[in_face], starts + t[:, None] * seg])
        return candidates[np.argmin(((candidates - x) ** 2).sum(1))] / self.weights


def _box_halfspaces(lows: np.ndarray, highs: np.ndarray) -> np.ndarray:
    eye = np.eye(3)
    return np.vstack([np.column_stack([eye, -highs]), np.column_stack([-eye, lows])])


def _p_cfeas(path: Path, expected_slope_deg: float | None) -> tuple[float, np.ndarray]:
    """(slope_deg, p_cfeas) of one closed-loop data file, validated by the shared loader."""
    try:
        data = load_closed_loop_data(path, expected_slope_deg)
    except ClosedLoopDataError as exc:
        raise FeasibleSetError(path, exc.field, str(exc).removeprefix(f"{exc.field}: ")) from None
    return data.slope_deg, np.array(data.p_cfeas)


@dataclass(frozen=True)
class FeasibleSets:
    """X_cfeas ∩ B for each measured slope (deg, + uphill), and the files they came from."""

    slopes_deg: tuple[float, ...]
    polytopes: tuple[Polytope, ...]
    paths: tuple[str, ...]

    def choose(self, measured_slope_deg: float, current_slope_deg: float | None = None,
               hysteresis_deg: float = 0.0) -> float:
        """The slope whose set to use on ground of ``measured_slope_deg``: the planning host's rule
        (``closed_loop_data.choose_slope``: the steeper set past the estimate's error, with hysteresis)."""
        return choose_slope(self.slopes_deg, measured_slope_deg, current_slope_deg, hysteresis_deg)

    def polytope(self, slope_deg: float) -> Polytope:
        """The set measured on ``slope_deg`` (one of ``slopes_deg``)."""
        return self.polytopes[self.slopes_deg.index(slope_deg)]


def load_feasible_sets(source: str | Path, lows: np.ndarray, highs: np.ndarray,
                       height_weight: float = 1.0) -> FeasibleSets:
    """X_cfeas ∩ box from one file, or from every ``closed_loop_<+NN>.json`` in a folder.

    ``lows``/``highs`` bound [vx, vy, q_z]; ``height_weight`` is w of the projection metric.
    Raises :class:`FeasibleSetError` when the source is missing, holds no data file, a file is
    malformed (``closed_loop_data.load_closed_loop_data``), its name disagrees with its
    ``slope_deg``, or its X_cfeas does not overlap the box."""
    source = Path(source)
    if source.is_dir():
        slopes = measured_slopes(source)
        if not slopes:
            raise FeasibleSetError(source, "<folder>", "holds no closed_loop_<slope>.json file")
        files: list[tuple[Path, float | None]] = [(closed_loop_data_path(s, source), s) for s in slopes]
        for f, _ in files:
            if not f.exists():
                raise FeasibleSetError(f, "<file>", "a closed-loop data file must be named closed_loop_<+NN>.json "
                                       "(sign and two digits)")
    elif source.exists():
        files = [(source, None)]
    else:
        raise FeasibleSetError(source, "<file>", "no such file or folder")
    box = _box_halfspaces(np.asarray(lows, dtype=np.float64), np.asarray(highs, dtype=np.float64))
    slopes_read, polytopes = [], []
    for f, expected in files:
        slope, p = _p_cfeas(f, expected)
        try:
            polytopes.append(Polytope(np.vstack([ConvexHull(p).equations, box]), (1.0, 1.0, height_weight)))
        except (ValueError, QhullError) as exc:
            raise FeasibleSetError(f, "X_cfeas.p_cfeas", f"does not overlap the command box ({exc})") from None
        slopes_read.append(slope)
    return FeasibleSets(tuple(slopes_read), tuple(polytopes), tuple(str(f) for f, _ in files))
