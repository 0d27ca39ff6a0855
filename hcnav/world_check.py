"""Is a world solvable for this robot? The ground-truth check behind ``hcnav worlds``.

The true geometry (``simworld.worlds.scenario_solids``, the same oriented boxes MuJoCo simulates)
is sampled on a fine grid (``resolution_m``, 0.05 m by default) over the scenario's map extent. At
every cell centre p:

    c(p)  = distance from p to the nearest *blocking* footprint (exact point-to-polygon distance)
    fits(p, d) = c(p) >= d / 2

Blocking are every ground obstacle (boxes, walls, posts, door jambs and leaves) and every overhang
whose admissible height ``clearance_m - 0.25`` is below ``h_req``. So the robot fits at p when the
disc of diameter d centred there touches no ground obstacle and every overhang over the disc leaves
at least ``h_req`` of admissible height.

| symbol | value | from |
|---|---|---|
| d (planning diameter) | 0.70 m | 2 x ``PlanningHostParams.r_robot_m`` (planning_host) |
| h_req | 0.70 m | lowest walking height 0.65 m (``GateConfig.q_z_range_m``) + ceiling margin s_h 0.05 m (``PlanningHostParams.s_h_m``) |
| d_open (opening diameter) | 0.90 m | d + 0.2 m: every opening a generated world needs is at least this wide |

A world is *solvable* when the start and goal cells fit the disc d and are 8-connected through
cells that fit it. It is *open enough* when they are also connected through cells that fit
``d_open - 2 * resolution_m`` (the sampled grid sees a passage exactly d_open wide only within one
cell of its middle, so the raster check allows that much; the generator also measures each
opening it makes exactly, ``opening_width``). The ground-truth shortest path is Dijkstra's over the
8-connected cells that fit d, then shortened by line of sight on the same cells (any-angle); both
lengths are reported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hcnav.run.metrics import _polygon_distance
from planning_host.planning_node import PlanningHostParams
from robot_host.command_gate import GateConfig
from simworld.worlds import SENSOR_STACK_M, Scenario, scenario_solids

__all__ = ["PLANNING_DIAMETER_M", "MIN_ADMISSIBLE_M", "MIN_OPENING_M", "OPENING_MARGIN_M",
           "Unsolvable", "Solvability", "check_world", "opening_width", "polygon_distance"]

PLANNING_DIAMETER_M = 2.0 * PlanningHostParams.r_robot_m
CEILING_MARGIN_M = PlanningHostParams.s_h_m
LOWEST_WALKING_HEIGHT_M = GateConfig.q_z_range_m[0]
MIN_ADMISSIBLE_M = round(LOWEST_WALKING_HEIGHT_M + CEILING_MARGIN_M, 9)
OPENING_MARGIN_M = 0.2
MIN_OPENING_M = round(PLANNING_DIAMETER_M + OPENING_MARGIN_M, 9)


class Unsolvable(ValueError):
    """A world the robot cannot solve on the ground truth; the message says which check failed."""


@dataclass(frozen=True)
class Solvability:
    """Result of :func:`check_world` for a solvable world."""

    shortest_path_m: float          # any-angle (line-of-sight shortened) length, start to goal
    shortest_path_8conn_m: float    # 8-connected grid path length
    path_xy_m: tuple[tuple[float, float], ...]  # vertices of the any-angle path
    resolution_m: float
    diameter_m: float
    min_admissible_m: float
    start_clearance_m: float        # distance from the start to the nearest blocking footprint
    goal_clearance_m: float


def _blocking(scenario: Scenario, min_admissible_m: float):
    for s in scenario_solids(scenario):
        if s.role == "ground_obstacle" or s.clearance_m - SENSOR_STACK_M < min_admissible_m - 1e-9:
            yield s


def _clearance_field(scenario, x0, y0, res, shape, min_admissible_m, reach_m):
    """Distance from each cell centre to the nearest blocking footprint, capped at ``reach_m``."""
    ny, nx = shape
    field = np.full(shape, reach_m)
    for s in _blocking(scenario, min_admissible_m):
        poly = np.asarray(s.footprint_xy_m, dtype=float)
        lo, hi = poly.min(axis=0) - reach_m, poly.max(axis=0) + reach_m
        ix0, ix1 = max(int((lo[0] - x0) / res), 0), min(int(math.ceil((hi[0] - x0) / res)), nx)
        iy0, iy1 = max(int((lo[1] - y0) / res), 0), min(int(math.ceil((hi[1] - y0) / res)), ny)
        if ix0 >= ix1 or iy0 >= iy1:
            continue
        gx, gy = np.meshgrid(x0 + (np.arange(ix0, ix1) + 0.5) * res, y0 + (np.arange(iy0, iy1) + 0.5) * res)
        d = _polygon_distance(poly, np.column_stack([gx.ravel(), gy.ravel()])).reshape(gx.shape)
        field[iy0:iy1, ix0:ix1] = np.minimum(field[iy0:iy1, ix0:ix1], d)
    return field


def _nearest(scenario, xy, min_admissible_m) -> tuple[float, str]:
    best = (math.inf, "nothing")
    for s in _blocking(scenario, min_admissible_m):
        d = float(_polygon_distance(np.asarray(s.footprint_xy_m, dtype=float), np.asarray([xy], dtype=float))[0])
        best = min(best, (d, s.name))
    return best


def _components(mask: np.ndarray) -> np.ndarray:
    from scipy import ndimage

    labels, _ = ndimage.label(mask, structure=np.ones((3, 3), dtype=int))
    return labels


def _shortest(fits: np.ndarray, start: tuple[int, int], goal: tuple[int, int], res: float):
    """Dijkstra over 8-connected fitting cells: (length, [(iy, ix), ...])."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    ny, nx = fits.shape
    index = np.full(fits.shape, -1, dtype=np.int64)
    index[fits] = np.arange(int(fits.sum()))
    rows, cols, costs = [], [], []
    for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = index[0:ny - dy, max(0, -dx):nx - max(0, dx)]
        b = index[dy:ny, max(0, dx):nx - max(0, -dx)]
        ok = (a >= 0) & (b >= 0)
        rows.append(a[ok])
        cols.append(b[ok])
        costs.append(np.full(int(ok.sum()), res * math.hypot(dx, dy)))
    n = int(fits.sum())
    graph = coo_matrix((np.concatenate(costs), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)).tocsr()
    s, g = int(index[start]), int(index[goal])
    dist, pred = dijkstra(graph, directed=False, indices=s, return_predecessors=True)
    if not math.isfinite(dist[g]):
        return math.inf, []
    cells = np.argwhere(fits)
    path = [g]
    while path[-1] != s:
        path.append(int(pred[path[-1]]))
    return float(dist[g]), [tuple(int(v) for v in cells[k]) for k in reversed(path)]


def _visible(fits, a, b, x0, y0, res) -> bool:
    n = max(2, int(math.ceil(math.dist(a, b) / (res / 4))) + 1)
    t = np.linspace(0.0, 1.0, n)
    xs, ys = a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])
    ix = np.floor((xs - x0) / res).astype(int)
    iy = np.floor((ys - y0) / res).astype(int)
    ny, nx = fits.shape
    if (ix < 0).any() or (iy < 0).any() or (ix >= nx).any() or (iy >= ny).any():
        return False
    return bool(fits[iy, ix].all())


def _any_angle(fits, points, x0, y0, res):
    """Greedy line-of-sight shortening of a grid path (every segment stays on fitting cells)."""
    out = [points[0]]
    i = 0
    while i < len(points) - 1:
        j = len(points) - 1
        while j > i + 1 and not _visible(fits, points[i], points[j], x0, y0, res):
            j -= 1
        out.append(points[j])
        i = j
    return out


def check_world(scenario: Scenario, resolution_m: float = 0.05, diameter_m: float = PLANNING_DIAMETER_M,
                min_admissible_m: float = MIN_ADMISSIBLE_M,
                opening_diameter_m: float | None = MIN_OPENING_M) -> Solvability:
    """The ground-truth check of the module docstring; raises :class:`Unsolvable` naming the failed
    check. ``opening_diameter_m=None`` skips the open-enough check."""
    if not (math.isfinite(resolution_m) and resolution_m > 0):
        raise ValueError(f"resolution_m must be > 0, got {resolution_m!r}")
    res = float(resolution_m)
    (x0, x1), (y0, y1) = scenario.map_extent.x_range_m, scenario.map_extent.y_range_m
    shape = (int(math.ceil((y1 - y0) / res)), int(math.ceil((x1 - x0) / res)))
    reach = max(diameter_m, opening_diameter_m or 0.0)
    field = _clearance_field(scenario, x0, y0, res, shape, min_admissible_m, reach)
    r = diameter_m / 2
    start_xy = (scenario.start.x_m, scenario.start.y_m)
    ends = {}
    for label, xy in (("start", start_xy), ("goal", scenario.goal_xy_m)):
        d, name = _nearest(scenario, xy, min_admissible_m)
        if d < r:
            raise Unsolvable(f"{label} ({xy[0]:g}, {xy[1]:g}): the {diameter_m:.2f} m disc touches {name} "
                             f"({d:.2f} m from its centre; admissible height >= {min_admissible_m:.2f} m required)")
        cell = (int((xy[1] - y0) / res), int((xy[0] - x0) / res))
        if not (0 <= cell[0] < shape[0] and 0 <= cell[1] < shape[1]):
            raise Unsolvable(f"{label} ({xy[0]:g}, {xy[1]:g}) lies outside the map extent")
        ends[label] = (cell, d)
    fits = field >= r
    fits[ends["start"][0]] = fits[ends["goal"][0]] = True  # exact check above; the cell centre is sampled
    labels = _components(fits)
    s_cell, g_cell = ends["start"][0], ends["goal"][0]
    if labels[s_cell] != labels[g_cell]:
        area = float((labels == labels[s_cell]).sum()) * res * res
        raise Unsolvable(f"goal not reachable: no route from the start for the {diameter_m:.2f} m disc through "
                         f"admissible height >= {min_admissible_m:.2f} m (the start's free region is "
                         f"{area:.1f} m2 and does not contain the goal)")
    if opening_diameter_m is not None:
        wide = field >= opening_diameter_m / 2 - res
        grown = _components(wide | _near(fits, (s_cell, g_cell), opening_diameter_m / 2, res))
        if grown[s_cell] != grown[g_cell]:
            raise Unsolvable(f"too narrow: every route from the start to the goal passes an opening narrower than "
                             f"{opening_diameter_m:.2f} m (planning diameter {diameter_m:.2f} m + "
                             f"{opening_diameter_m - diameter_m:.2f} m), sampled at {res:g} m")
    length_8, cells = _shortest(fits, s_cell, g_cell, res)
    pts = [start_xy] + [(x0 + (ix + 0.5) * res, y0 + (iy + 0.5) * res) for iy, ix in cells[1:-1]] + [tuple(scenario.goal_xy_m)]
    smooth = _any_angle(fits, pts, x0, y0, res)
    length = float(sum(math.dist(a, b) for a, b in zip(smooth[:-1], smooth[1:])))
    return Solvability(length, length_8, tuple((round(x, 3), round(y, 3)) for x, y in smooth), res,
                       diameter_m, min_admissible_m, ends["start"][1], ends["goal"][1])


def _near(fits, cells, radius_m, res):
    """Cells that fit the planning disc within ``radius_m`` of the given cells: the start or goal may
    stand close to a wall, where the wide disc does not fit, so the wide check starts from there."""
    ny, nx = fits.shape
    iy, ix = np.ogrid[0:ny, 0:nx]
    near = np.zeros(fits.shape, dtype=bool)
    for cy, cx in cells:
        near |= (iy - cy) ** 2 + (ix - cx) ** 2 <= (radius_m / res) ** 2
    return fits & near


def polygon_distance(a, b) -> float:
    """Distance between two convex polygons (0 when they overlap)."""
    pa, pb = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if _overlap(pa, pb):
        return 0.0
    return float(min(_polygon_distance(pa, pb).min(), _polygon_distance(pb, pa).min()))


def _overlap(pa: np.ndarray, pb: np.ndarray) -> bool:
    """Separating-axis test for two convex polygons (touching counts as overlap)."""
    for poly in (pa, pb):
        edges = np.roll(poly, -1, axis=0) - poly
        for ex, ey in edges:
            axis = np.array([ey, -ex])
            a, b = pa @ axis, pb @ axis
            if a.max() < b.min() or b.max() < a.min():
                return False
    return True


def opening_width(scenario: Scenario, side_a: list[str], side_b: list[str]) -> float:
    """Exact clear width of an opening: the smallest distance between any solid named in ``side_a``
    and any in ``side_b`` (their horizontal footprints)."""
    solids = {s.name: s for s in scenario_solids(scenario)}
    missing = [n for n in (*side_a, *side_b) if n not in solids]
    if missing:
        raise ValueError(f"opening names unknown solids: {', '.join(missing)}")
    return min(polygon_distance(solids[a].footprint_xy_m, solids[b].footprint_xy_m)
               for a in side_a for b in side_b)
