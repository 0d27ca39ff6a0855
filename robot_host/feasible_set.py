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

The files are the planners' ``closed_loop_data/data/closed_loop_<slope>.json``
(``docs/closed_loop_data.md``). The robot host does not import planning_host (another computer):
this module reads only the fields it needs (``schema``, ``version``, ``slope_deg``,
``X_cfeas.p_cfeas``) and checks them; the planner validates the rest of the file.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

__all__ = ["FeasibleSetError", "FeasibleSets", "Polytope", "load_feasible_sets", "read_p_cfeas"]

SCHEMA = "hcnav.closed_loop_data"
VERSION = 1
FILE_PATTERN = re.compile(r"^closed_loop_([+-]\d{2})\.json$")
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


def read_p_cfeas(path: str | Path) -> tuple[float, np.ndarray]:
    """(slope_deg, p_cfeas) of one closed-loop data file, checked; raises :class:`FeasibleSetError`."""
    try:
        doc: Any = json.loads(Path(path).read_text(encoding="utf-8"), parse_constant=lambda c: math.nan)
    except OSError as exc:
        raise FeasibleSetError(path, "<file>", f"cannot read it ({exc.strerror or exc})") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise FeasibleSetError(path, "<file>", f"not valid JSON ({exc})") from None
    if not isinstance(doc, dict):
        raise FeasibleSetError(path, "<root>", "must be a JSON object")
    if doc.get("schema") != SCHEMA:
        raise FeasibleSetError(path, "schema", f"expected {SCHEMA!r}, got {doc.get('schema')!r}")
    if isinstance(doc.get("version"), bool) or doc.get("version") != VERSION:
        raise FeasibleSetError(path, "version", f"expected {VERSION}, got {doc.get('version')!r}")
    slope = doc.get("slope_deg")
    if isinstance(slope, bool) or not isinstance(slope, (int, float)) or not math.isfinite(slope) or abs(slope) > 45:
        raise FeasibleSetError(path, "slope_deg", f"must be a finite angle within +-45 deg, got {slope!r}")
    section = doc.get("X_cfeas")
    if not isinstance(section, dict) or "p_cfeas" not in section:
        raise FeasibleSetError(path, "X_cfeas.p_cfeas", "missing")
    field = "X_cfeas.p_cfeas"
    try:
        p = np.array(section["p_cfeas"], dtype=np.float64)
    except (TypeError, ValueError):
        raise FeasibleSetError(path, field, "not a numeric K x 3 array") from None
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 4:
        raise FeasibleSetError(path, field, f"shape {p.shape}, expected K x 3 with K >= 4")
    if not np.all(np.isfinite(p)):
        raise FeasibleSetError(path, field, "holds non-finite values")
    if np.any(p[:, 2] <= 0.0) or np.any(p[:, 2] > 2.0):
        raise FeasibleSetError(path, field, "walking heights q_z must lie in (0, 2] m")
    try:
        hull = ConvexHull(p)
    except QhullError:
        raise FeasibleSetError(path, field, "vertices are degenerate (coplanar or repeated)") from None
    if hull.volume < 1e-6:
        raise FeasibleSetError(path, field, f"hull volume {hull.volume:.3g} is degenerate")
    qz_mid = 0.5 * (p[:, 2].min() + p[:, 2].max())
    if np.any(hull.equations[:, 2] * qz_mid + hull.equations[:, 3] > INSIDE_TOL):
        raise FeasibleSetError(path, field, f"does not contain standing in place [0, 0, {qz_mid:.3f}]")
    return float(slope), p


@dataclass(frozen=True)
class FeasibleSets:
    """X_cfeas ∩ B for each measured slope (deg, + uphill), and the files they came from."""

    slopes_deg: tuple[float, ...]
    polytopes: tuple[Polytope, ...]
    paths: tuple[str, ...]

    def nearest(self, slope_deg: float) -> Polytope:
        """The set measured on the slope nearest to ``slope_deg`` (ties: the flatter one)."""
        i = min(range(len(self.slopes_deg)),
                key=lambda k: (abs(self.slopes_deg[k] - slope_deg), abs(self.slopes_deg[k])))
        return self.polytopes[i]


def load_feasible_sets(source: str | Path, lows: np.ndarray, highs: np.ndarray,
                       height_weight: float = 1.0) -> FeasibleSets:
    """X_cfeas ∩ box from one file, or from every ``closed_loop_<+NN>.json`` in a folder.

    ``lows``/``highs`` bound [vx, vy, q_z]; ``height_weight`` is w of the projection metric.
    Raises :class:`FeasibleSetError` when the source is missing, holds no data file, a file is
    malformed, its name disagrees with its ``slope_deg``, or its X_cfeas does not overlap the box."""
    source = Path(source)
    if source.is_dir():
        files = sorted(f for f in source.iterdir() if FILE_PATTERN.match(f.name))
        if not files:
            raise FeasibleSetError(source, "<folder>", "holds no closed_loop_<slope>.json file")
    elif source.exists():
        files = [source]
    else:
        raise FeasibleSetError(source, "<file>", "no such file or folder")
    box = _box_halfspaces(np.asarray(lows, dtype=np.float64), np.asarray(highs, dtype=np.float64))
    slopes, polytopes = [], []
    for f in files:
        slope, p = read_p_cfeas(f)
        named = FILE_PATTERN.match(f.name)
        if named and source.is_dir() and abs(int(named.group(1)) - slope) > 0.5:
            raise FeasibleSetError(f, "slope_deg", f"{slope} deg disagrees with the file name")
        try:
            polytopes.append(Polytope(np.vstack([ConvexHull(p).equations, box]), (1.0, 1.0, height_weight)))
        except (ValueError, QhullError) as exc:
            raise FeasibleSetError(f, "X_cfeas.p_cfeas", f"does not overlap the command box ({exc})") from None
        slopes.append(slope)
    return FeasibleSets(tuple(slopes), tuple(polytopes), tuple(str(f) for f in files))
