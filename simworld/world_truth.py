"""Ground-truth 2.5D admissible-height grid, computed from the scenario geometry (not a mapper).

Rules (docs/design.md §6, paper §VI-B), per grid cell of side ``resolution_m`` (0.5 m in the paper):

    h_adm(cell) = min over overhangs touching the cell of (clearance above the ground) - 0.25 m
                = -0.25 m if a ground obstacle touches the cell (its surface starts at the ground)
                = +inf    if nothing is overhead

    class = OBSTACLE            if a ground obstacle touches the cell or h_adm < 0.7 m
            HEIGHT_CONSTRAINED  if 0.7 m <= h_adm < 1.0 m
            FREE                otherwise (h_adm >= 1.0 m or nothing overhead)

| symbol | meaning | unit |
|---|---|---|
| h_adm | admissible height: the highest walking height q_z that clears the ceiling | m |
| 0.25 | sensor stack on top of the pelvis (``SENSOR_STACK_M``) | m |
| 0.7, 1.0 | lowest and highest walking heights (``Q_Z_MIN_M``, ``Q_Z_MAX_M``) | m |

"Touches" means the obstacle's horizontal footprint overlaps the cell with positive area (sharing
only an edge does not count); overlap is computed exactly by clipping the footprint polygon to the
cell. A *boundary* cell is one that a footprint outline passes through or comes within
``boundary_margin_m`` of (default one 0.1 m voxel): it is touched by the footprint grown by the
margin but not covered entirely by the footprint shrunk by it. Whether a mapper puts such a cell
on one side or the other of a face depends on voxel quantisation (a face exactly on a cell edge
falls either way), so accuracy tests report boundary cells separately. Cell classes are
``messages.CellClass``; ground truth never returns UNEXPLORED.

Grid layout follows ``messages.MapGrid``: arrays are indexed ``[row = y, column = x]``, and
``origin_xy_m`` is the world xy of the lower-left corner of cell (0, 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from messages.types import CellClass
from simworld.worlds import SENSOR_STACK_M, Scenario, scenario_solids

__all__ = ["GroundTruthGrid", "ground_truth", "ground_truth_grid", "Q_Z_MIN_M", "Q_Z_MAX_M",
           "classify"]

Q_Z_MIN_M = 0.7
"""Lowest walking height: cells with a lower admissible height are obstacles (§VI-B)."""
Q_Z_MAX_M = 1.0
"""Highest walking height: cells at or above it are free (§VI-B)."""
_TOUCH_FRACTION = 1e-6


@dataclass(frozen=True)
class GroundTruthGrid:
    """``admissible_height_m`` float64 (ny, nx), +inf where nothing is overhead; ``cell_class``
    uint8 (ny, nx); ``boundary`` bool (ny, nx), cells some footprint covers only partly."""

    origin_xy_m: tuple[float, float]
    resolution_m: float
    admissible_height_m: np.ndarray
    cell_class: np.ndarray
    boundary: np.ndarray


def classify(admissible_height_m: np.ndarray) -> np.ndarray:
    """Cell classes from admissible heights (no UNEXPLORED); returns a new uint8 array."""
    h = np.asarray(admissible_height_m, dtype=float)
    out = np.full(h.shape, CellClass.FREE, dtype=np.uint8)
    out[h < Q_Z_MAX_M] = CellClass.HEIGHT_CONSTRAINED
    out[h < Q_Z_MIN_M] = CellClass.OBSTACLE
    return out


def _clip(poly: list[tuple[float, float]], axis: int, bound: float, keep_above: bool):
    """Sutherland-Hodgman clip of a polygon against the half plane x_axis >= / <= bound."""
    out = []
    n = len(poly)
    for i in range(n):
        p, q = poly[i], poly[(i + 1) % n]
        p_in = p[axis] >= bound if keep_above else p[axis] <= bound
        q_in = q[axis] >= bound if keep_above else q[axis] <= bound
        if p_in:
            out.append(p)
        if p_in != q_in:
            t = (bound - p[axis]) / (q[axis] - p[axis])
            out.append((p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])))
    return out


def _area(poly) -> float:
    if len(poly) < 3:
        return 0.0
    xs = np.array([p[0] for p in poly])
    ys = np.array([p[1] for p in poly])
    return 0.5 * abs(float(np.dot(xs, np.roll(ys, -1)) - np.dot(ys, np.roll(xs, -1))))


def _offset(poly, margin_m: float) -> list[tuple[float, float]]:
    """Convex counter-clockwise polygon with every edge moved outward by ``margin_m`` (inward if
    negative); [] if shrinking makes it vanish."""
    pts = np.asarray(poly, dtype=float)
    edges = np.roll(pts, -1, axis=0) - pts
    normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1) / np.linalg.norm(edges, axis=1)[:, None]
    offsets = np.einsum("ij,ij->i", normals, pts) + margin_m
    out = []
    n = len(pts)
    for i in range(n):  # vertex i joins edge i-1 and edge i
        a = np.array([normals[i - 1], normals[i]])
        out.append(tuple(np.linalg.solve(a, [offsets[i - 1], offsets[i]])))
    area2 = sum(out[i][0] * out[(i + 1) % n][1] - out[(i + 1) % n][0] * out[i][1]
                for i in range(n))
    if margin_m < 0 and (area2 <= 0 or any(
            np.dot(np.subtract(out[(i + 1) % n], out[i]), edges[i]) <= 0 for i in range(n))):
        return []
    return out


def _coverage(footprint, origin, res: float, shape) -> dict[tuple[int, int], float]:
    """Fraction of each cell (iy, ix) covered by a convex footprint, for touched cells."""
    ny, nx = shape
    fp = [tuple(map(float, p)) for p in footprint]
    if not fp:
        return {}
    xs = [p[0] for p in fp]
    ys = [p[1] for p in fp]
    ix0 = max(int(np.floor((min(xs) - origin[0]) / res)), 0)
    ix1 = min(int(np.floor((max(xs) - origin[0]) / res)), nx - 1)
    iy0 = max(int(np.floor((min(ys) - origin[1]) / res)), 0)
    iy1 = min(int(np.floor((max(ys) - origin[1]) / res)), ny - 1)
    out = {}
    for iy in range(iy0, iy1 + 1):
        y_lo = origin[1] + iy * res
        for ix in range(ix0, ix1 + 1):
            x_lo = origin[0] + ix * res
            poly = _clip(fp, 0, x_lo, True)
            poly = _clip(poly, 0, x_lo + res, False)
            poly = _clip(poly, 1, y_lo, True)
            poly = _clip(poly, 1, y_lo + res, False)
            frac = _area(poly) / (res * res)
            if frac > _TOUCH_FRACTION:
                out[(iy, ix)] = min(frac, 1.0)
    return out


def ground_truth(scenario: Scenario, origin_xy_m, resolution_m: float, shape,
                 boundary_margin_m: float = 0.1) -> GroundTruthGrid:
    """True admissible heights, classes and boundary cells for a grid of ``shape = (ny, nx)``."""
    origin = (float(origin_xy_m[0]), float(origin_xy_m[1]))
    if not np.all(np.isfinite(origin)):
        raise ValueError(f"origin_xy_m must be finite, got {origin_xy_m!r}")
    if not (np.isfinite(resolution_m) and resolution_m > 0):
        raise ValueError(f"resolution_m must be > 0, got {resolution_m!r}")
    ny, nx = (int(v) for v in shape)
    if ny <= 0 or nx <= 0 or (ny, nx) != tuple(shape):
        raise ValueError(f"shape must be two positive integers (ny, nx), got {shape!r}")
    if not (np.isfinite(boundary_margin_m) and boundary_margin_m >= 0):
        raise ValueError(f"boundary_margin_m must be >= 0, got {boundary_margin_m!r}")
    height = np.full((ny, nx), np.inf)
    ground_obstacle = np.zeros((ny, nx), dtype=bool)
    boundary = np.zeros((ny, nx), dtype=bool)
    for solid in scenario_solids(scenario):
        grown = _coverage(_offset(solid.footprint_xy_m, boundary_margin_m), origin, resolution_m,
                          (ny, nx))
        inner = _coverage(_offset(solid.footprint_xy_m, -boundary_margin_m), origin,
                          resolution_m, (ny, nx))
        for cell in grown:
            if inner.get(cell, 0.0) < 1.0 - _TOUCH_FRACTION:
                boundary[cell] = True
        for iy, ix in _coverage(solid.footprint_xy_m, origin, resolution_m, (ny, nx)):
            if solid.role == "ground_obstacle":
                ground_obstacle[iy, ix] = True
            else:
                height[iy, ix] = min(height[iy, ix], solid.clearance_m - SENSOR_STACK_M)
    height[ground_obstacle] = -SENSOR_STACK_M
    cell_class = classify(height)
    cell_class[ground_obstacle] = CellClass.OBSTACLE
    return GroundTruthGrid(origin, float(resolution_m), height, cell_class, boundary)


def ground_truth_grid(scenario: Scenario, origin_xy, resolution_m: float, shape):
    """``(admissible_height_m, cell_class)`` arrays of shape (ny, nx); see :func:`ground_truth`
    for the boundary mask."""
    truth = ground_truth(scenario, origin_xy, resolution_m, shape)
    return truth.admissible_height_m, truth.cell_class
