"""A* global planner on the 2.5D grid (paper §VI-C-1, docs/design.md §6).

Cost of a node n, exactly as the paper writes it::

    chi(n) = g(n) + eta(n)
    eta(n) = w_d eta_d(n) + w_h eta_h(n)
    [w_d, w_h] = [1, 3]    on explored cells (free, height-constrained)
    [w_d, w_h] = [1.2, 0]  on unexplored cells

| symbol   | meaning                                                        | unit |
|----------|----------------------------------------------------------------|------|
| g(n)     | path length from the start to n (sum of cell-centre steps)     | m    |
| eta_d(n) | Euclidean distance from n's centre to the goal                  | m    |
| eta_h(n) | height cost: 0 on free cells; on height-constrained cells       | -    |
|          | clip((h_high - h(n)) / (h_high - h_low), 0, 1), h = admissible  |      |
|          | height, h_low = 0.7 m, h_high = 1.0 m (1 at 0.7 m, 0 at 1.0 m)  |      |

Like the paper, both preferences live in eta, not in the edge cost: g stays the true path length
and the search is a best-first search on chi. Because eta is then not a consistent heuristic,
closed nodes are re-opened when a shorter g reaches them. The effect is a bounded detour
allowance: the search walks around a height-constrained region when the detour is shorter than
the direct route plus about w_h eta_h (up to 3 m for a 0.7 m ceiling), and prefers explored cells
over unexplored ones by about 0.2 x (distance to goal).

Policy
------
- 8-connected; straight steps cost ``res``, diagonal steps ``res sqrt(2)``.
- Obstacle cells (class 3) are impassable; cells outside the grid are impassable.
- The robot's footprint (``r_robot_m``, 0 = off; the planning host uses 0.35 m, a planning
  diameter of 0.7 m): a cell is traversable only when no obstacle cell centre lies closer than
  ``r_robot_m`` to its centre (Euclidean distance transform, ``scipy.ndimage``). The robot's centre
  may sit anywhere in a cell and an obstacle cell may be only partly filled, so this rule is the
  real clearance to within one cell. On 0.1 m cells every opening at least 0.9 m wide passes
  wherever it lies (at least 8 whole free cells, one of them 0.4 m from both sides) and no opening
  narrower than 0.65 m does; on 0.5 m cells the rule inflates nothing (a neighbour of an obstacle
  cell is 0.5 m from its centre), as the paper plans on that grid.
- Near the start (within ``r_robot_m`` + one cell) cells are also traversable while they are no
  nearer an obstacle than the start itself, so a robot that stands a little inside the inflated
  zone (beside a wall) can walk out of it, never deeper in; the same holds near the goal.
- Clearance preference (``clearance_m`` > ``r_robot_m``, with weight ``w_clearance``): a step into
  a cell whose distance d to the nearest obstacle is below ``clearance_m`` costs
  ``step (1 + w_clearance (clearance_m - d) / (clearance_m - r_robot_m))``, so the path keeps to
  the middle of a doorway instead of hugging the inflated wall. This adds to g (the paper's
  cost has none); ``length_m`` is still the geometric length.
- No corner cutting: a diagonal move is allowed only if both orthogonal cells it passes are
  passable (so never between two obstacle cells, nor past an obstacle's corner).
- Unexplored cells are traversable (the robot explores an unknown place), just costlier (eta's
  weight, and with ``unexplored_step_cost`` a dearer step: the navigator uses 1, so a way round
  through unknown space, say behind a building's unseen wall, must be about half as long as a
  known way to win); they are
  inflated away from obstacles like any other cell, so a gap in a seen wall narrower than the
  planning diameter is no shortcut. ``blocked`` (an H x W mask) makes further cells impassable:
  the navigator passes the walls it has seen that the current map no longer shows, and the places
  it gave up after a stall.
- Waypoints are cell centres, except the first and last, which are the exact start and goal.

Errors: :class:`StartOccupied`, :class:`GoalOccupied`, :class:`NoPath` (all :class:`AStarError`);
start or goal outside the grid raise :class:`messages.grid.OutsideMap`.

Goals beyond the map: the perception map is a ~20 m window that follows the robot, so a goal can
lie outside it. :func:`goal_within_grid` then gives the passable border cell nearest the goal; the
robot walks toward it, the map re-centres as it goes, and the real goal enters the window.
"""

from __future__ import annotations

import dataclasses
import heapq
import math

import numba
import numpy as np
from scipy import ndimage

from messages import CellClass
from messages.grid import GridMapData

__all__ = ["AStarConfig", "AStarError", "AStarPath", "GoalOccupied", "NoPath", "StartOccupied",
           "goal_within_grid", "height_cost", "obstacle_distance", "path_blocked", "plan_path", "traversable"]


class AStarError(Exception):
    """Base of the global planner's typed errors."""


class StartOccupied(AStarError):
    """The start lies in an obstacle cell."""


class GoalOccupied(AStarError):
    """The goal lies in an obstacle cell."""


class NoPath(AStarError):
    """No traversable path joins the start and the goal."""


@dataclasses.dataclass(frozen=True)
class AStarConfig:
    """Weights of eta and the height thresholds (paper values)."""

    w_explored: tuple[float, float] = (1.0, 3.0)  # [w_d, w_h]
    w_unexplored: tuple[float, float] = (1.2, 0.0)
    h_low_m: float = 0.7  # lowest walking height: eta_h = 1
    h_high_m: float = 1.0  # full walking height: eta_h = 0
    r_robot_m: float = 0.0  # footprint radius obstacles are inflated by (0 = the paper's no inflation)
    clearance_m: float = 0.0  # preferred distance from obstacles (<= r_robot_m: no preference)
    w_clearance: float = 1.0
    # a step into an unexplored cell costs (1 + unexplored_step_cost) times its length (0 = the
    # paper's cost, where only eta prefers known cells): a way round through unknown space must
    # be clearly shorter than a known way to be taken
    unexplored_step_cost: float = 0.0

    def __post_init__(self) -> None:
        for name in ("r_robot_m", "clearance_m", "w_clearance", "unexplored_step_cost"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be a non-negative number, got {v!r}")
        for name in ("w_explored", "w_unexplored"):
            w = getattr(self, name)
            if len(w) != 2 or not all(math.isfinite(v) and v >= 0.0 for v in w):
                raise ValueError(f"{name} must be two non-negative numbers, got {w!r}")
        if not (0.0 < self.h_low_m < self.h_high_m):
            raise ValueError(f"need 0 < h_low_m < h_high_m, got {self.h_low_m!r}, {self.h_high_m!r}")


@dataclasses.dataclass(frozen=True)
class AStarPath:
    """A global path: waypoints (K x 2, world, m), their cells (K x 2 row, col), length, effort."""

    waypoints_xy_m: np.ndarray
    cells_rc: np.ndarray
    length_m: float
    expanded: int


def height_cost(grid: GridMapData, config: AStarConfig = AStarConfig()) -> np.ndarray:
    """eta_h for every cell (H x W): 0 unless height-constrained, then 1 at h_low, 0 at h_high."""
    h = grid.admissible_height_m.astype(np.float64)
    with np.errstate(invalid="ignore"):
        frac = np.clip((config.h_high_m - h) / (config.h_high_m - config.h_low_m), 0.0, 1.0)
    frac = np.where(np.isfinite(h), frac, 0.0)
    return np.where(grid.cell_class == CellClass.HEIGHT_CONSTRAINED, frac, 0.0)


def _eta(grid: GridMapData, goal_xy_m: np.ndarray, config: AStarConfig) -> np.ndarray:
    centers = grid.all_cell_centers()
    eta_d = np.hypot(centers[..., 0] - goal_xy_m[0], centers[..., 1] - goal_xy_m[1])
    unexplored = grid.cell_class == CellClass.UNEXPLORED
    w_d = np.where(unexplored, config.w_unexplored[0], config.w_explored[0])
    w_h = np.where(unexplored, config.w_unexplored[1], config.w_explored[1])
    return w_d * eta_d + w_h * height_cost(grid, config)


def obstacle_distance(grid: GridMapData, blocked: np.ndarray | None = None) -> np.ndarray:
    """Distance (m, H x W) from each cell centre to the nearest obstacle (or ``blocked``) cell
    centre; inf when there is none. Cells beyond the grid's edge are not obstacles."""
    obstacle = grid.cell_class == CellClass.OBSTACLE
    if blocked is not None:
        obstacle = obstacle | blocked
    if not obstacle.any():
        return np.full(grid.shape, np.inf)
    return ndimage.distance_transform_edt(~obstacle, sampling=grid.resolution_m)


def traversable(grid: GridMapData, config: AStarConfig = AStarConfig(), blocked: np.ndarray | None = None,
                distance_m: np.ndarray | None = None) -> np.ndarray:
    """Cells the robot's centre may occupy (H x W bool): not an obstacle, not ``blocked``, and at
    least ``r_robot_m`` from every obstacle cell centre."""
    d = obstacle_distance(grid, blocked) if distance_m is None else distance_m
    free = d > 0.0
    if config.r_robot_m > 0.0:
        free &= d >= config.r_robot_m - 1e-9
    return free


def _escape_zone(grid: GridMapData, d: np.ndarray, rc: tuple[int, int], reach_m: float) -> np.ndarray:
    """Cells within ``reach_m`` of cell ``rc`` that are no nearer an obstacle than ``rc`` itself."""
    h, w = grid.shape
    rows, cols = np.ogrid[:h, :w]
    near = np.hypot(rows - rc[0], cols - rc[1]) * grid.resolution_m <= reach_m
    return near & (d >= d[rc] - 1e-9) & (d > 0.0)


@numba.njit(cache=True)
def _search(passable: np.ndarray, eta: np.ndarray, factor: np.ndarray, wp: int, s_idx: int, g_idx: int,
            res: float) -> tuple[np.ndarray, np.ndarray, int]:
    """Best-first search on chi = g + eta over the padded, flattened grid (compiled: 200 x 200
    cells in about 20 ms where the same loop in Python took 0.1-0.6 s). Returns g, the parent of
    each cell (-1: none) and the number of expansions. A node popped with a stale key is expanded
    again with its smaller g (closed nodes are re-opened, as eta is not consistent)."""
    g_cost = np.full(passable.shape[0], np.inf)
    parent = np.full(passable.shape[0], -1, dtype=np.int64)
    g_cost[s_idx] = 0.0
    diag = res * math.sqrt(2.0)
    offsets = np.array([1, -1, wp, -wp, wp + 1, wp - 1, -wp + 1, -wp - 1], dtype=np.int64)
    side_a = np.array([0, 0, 0, 0, 1, -1, 1, -1], dtype=np.int64)  # the two orthogonal cells a
    side_b = np.array([0, 0, 0, 0, wp, wp, -wp, -wp], dtype=np.int64)  # diagonal step passes
    heap = [(eta[s_idx], s_idx)]
    expanded = 0
    while len(heap) > 0:
        _, n = heapq.heappop(heap)
        if n == g_idx:
            break
        gn = g_cost[n]
        expanded += 1
        for k in range(8):
            nb = n + offsets[k]
            if not passable[nb]:
                continue
            if k >= 4 and not (passable[n + side_a[k]] and passable[n + side_b[k]]):
                continue  # no corner cutting
            gm = gn + (diag if k >= 4 else res) * factor[nb]
            if gm < g_cost[nb] - 1e-12:
                g_cost[nb] = gm
                parent[nb] = n
                heapq.heappush(heap, (gm + eta[nb], nb))
    return g_cost, parent, expanded


def plan_path(grid: GridMapData, start_xy_m: np.ndarray, goal_xy_m: np.ndarray,
              config: AStarConfig = AStarConfig(), blocked: np.ndarray | None = None,
              step_factor: np.ndarray | None = None) -> AStarPath:
    """A* from ``start_xy_m`` to ``goal_xy_m`` (world, m) on ``grid``; see the module docstring.
    ``blocked`` (H x W bool, optional) marks further impassable cells; ``step_factor`` (H x W,
    positive, optional) multiplies the cost of a step into each cell."""
    start = np.asarray(start_xy_m, dtype=np.float64).reshape(2)
    goal = np.asarray(goal_xy_m, dtype=np.float64).reshape(2)
    if not (np.all(np.isfinite(start)) and np.all(np.isfinite(goal))):
        raise ValueError(f"start and goal must be finite, got {start.tolist()}, {goal.tolist()}")
    if blocked is not None and np.shape(blocked) != grid.shape:
        raise ValueError(f"blocked has shape {np.shape(blocked)}, the grid {grid.shape}")
    if step_factor is not None and (np.shape(step_factor) != grid.shape or not np.all(step_factor > 0.0)):
        raise ValueError(f"step_factor must be positive and of the grid's shape {grid.shape}")
    s_rc = grid.cell_of(start)
    g_rc = grid.cell_of(goal)
    if grid.cell_class[s_rc] == CellClass.OBSTACLE:
        raise StartOccupied(f"start {start.tolist()} is in obstacle cell {s_rc}")
    if grid.cell_class[g_rc] == CellClass.OBSTACLE:
        raise GoalOccupied(f"goal {goal.tolist()} is in obstacle cell {g_rc}")

    d = obstacle_distance(grid, blocked)
    ok = traversable(grid, config, blocked, d)
    if config.r_robot_m > 0.0:
        reach = config.r_robot_m + grid.resolution_m
        for rc in (s_rc, g_rc):
            if not ok[rc]:
                ok = ok | _escape_zone(grid, d, rc, reach)
    ok[s_rc] = ok[g_rc] = True  # the start may be a blocked cell; the goal was checked above

    h, w = grid.shape
    wp = w + 2  # padded width: a border of impassable cells removes bound checks
    passable_pad = np.zeros((h + 2, wp), dtype=bool)
    passable_pad[1:-1, 1:-1] = ok
    eta_pad = np.zeros((h + 2, wp))
    eta_pad[1:-1, 1:-1] = _eta(grid, goal, config)
    factor_pad = np.ones((h + 2, wp))
    if config.clearance_m > config.r_robot_m and config.w_clearance > 0.0:
        span = config.clearance_m - config.r_robot_m
        factor_pad[1:-1, 1:-1] = 1.0 + config.w_clearance * np.clip((config.clearance_m - d) / span, 0.0, 1.0)
    if config.unexplored_step_cost > 0.0:
        factor_pad[1:-1, 1:-1] += config.unexplored_step_cost * (grid.cell_class == CellClass.UNEXPLORED)
    if step_factor is not None:
        factor_pad[1:-1, 1:-1] *= step_factor
    s_idx = (s_rc[0] + 1) * wp + (s_rc[1] + 1)
    g_idx = (g_rc[0] + 1) * wp + (g_rc[1] + 1)
    g_cost, parent, expanded = _search(passable_pad.ravel(), eta_pad.ravel(), factor_pad.ravel(), wp, s_idx, g_idx,
                                       grid.resolution_m)
    if g_cost[g_idx] == math.inf:
        raise NoPath(f"no traversable path from {start.tolist()} to {goal.tolist()} "
                     f"({expanded} cells expanded)")

    chain = [g_idx]
    while chain[-1] != s_idx:
        chain.append(int(parent[chain[-1]]))
    chain.reverse()
    cells = np.array([(i // wp - 1, i % wp - 1) for i in chain], dtype=np.int64)
    waypoints = grid.cell_center(cells)
    waypoints[0] = start
    waypoints[-1] = goal
    length = float(np.sum(np.linalg.norm(np.diff(waypoints, axis=0), axis=1)))
    return AStarPath(waypoints, cells, length, expanded)


def goal_within_grid(grid: GridMapData, goal_xy_m: np.ndarray,
                     passable: np.ndarray | None = None) -> tuple[np.ndarray, bool]:
    """``(target, clamped)``: the goal itself when it lies on the grid, else the centre of the
    non-obstacle border cell nearest to it (``clamped`` True); with ``passable`` (H x W bool, e.g.
    :func:`traversable`) only such cells count. Raises :class:`NoPath` when every border cell is
    an obstacle (the robot is walled in as far as the map knows)."""
    goal = np.asarray(goal_xy_m, dtype=np.float64).reshape(2)
    if bool(grid.contains(grid.world_to_cell(goal))):
        return goal, False
    h, w = grid.shape
    ring = np.zeros((h, w), dtype=bool)
    ring[0, :] = ring[-1, :] = ring[:, 0] = ring[:, -1] = True
    ok = grid.cell_class != CellClass.OBSTACLE if passable is None else np.asarray(passable, dtype=bool)
    rows, cols = np.nonzero(ring & ok)
    if rows.size == 0:
        raise NoPath(f"goal {goal.tolist()} lies outside the map and every border cell is an obstacle")
    centres = grid.cell_center(np.stack([rows, cols], axis=-1))
    best = int(np.argmin(np.hypot(centres[:, 0] - goal[0], centres[:, 1] - goal[1])))
    return centres[best], True


def path_blocked(path: AStarPath, grid: GridMapData) -> bool:
    """Whether any waypoint of ``path`` now lies in an obstacle cell of ``grid`` (replan trigger)."""
    rc = grid.world_to_cell(path.waypoints_xy_m)
    inside = grid.contains(rc)
    if not np.all(inside):
        return True
    return bool(np.any(grid.cell_class[rc[:, 0], rc[:, 1]] == CellClass.OBSTACLE))
