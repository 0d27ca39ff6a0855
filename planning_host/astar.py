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
- No corner cutting: a diagonal move is allowed only if both orthogonal cells it passes are
  passable (so never between two obstacle cells, nor past an obstacle's corner).
- No inflation: a 0.5 m cell already spans Cassie's ~0.2 m footprint radius (paper §VI-B); the
  trajectory planners keep the 0.5 m robot radius clearance.
- Unexplored cells are traversable (the robot explores an unknown place), just costlier.
- Waypoints are cell centres, except the first and last, which are the exact start and goal.

Errors: :class:`StartOccupied`, :class:`GoalOccupied`, :class:`NoPath` (all :class:`AStarError`);
start or goal outside the grid raise :class:`planning_host.grid.OutsideMap`.

Goals beyond the map: the perception map is a ~20 m window that follows the robot, so a goal can
lie outside it. :func:`goal_within_grid` then gives the passable border cell nearest the goal; the
robot walks toward it, the map re-centres as it goes, and the real goal enters the window.
"""

from __future__ import annotations

import dataclasses
import heapq
import math

import numpy as np

from planning_host.grid import CellClass, GridMapData

__all__ = ["AStarConfig", "AStarError", "AStarPath", "GoalOccupied", "NoPath", "StartOccupied",
           "height_cost", "path_blocked", "plan_path"]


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

    def __post_init__(self) -> None:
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


def plan_path(grid: GridMapData, start_xy_m: np.ndarray, goal_xy_m: np.ndarray,
              config: AStarConfig = AStarConfig()) -> AStarPath:
    """A* from ``start_xy_m`` to ``goal_xy_m`` (world, m) on ``grid``; see the module docstring."""
    start = np.asarray(start_xy_m, dtype=np.float64).reshape(2)
    goal = np.asarray(goal_xy_m, dtype=np.float64).reshape(2)
    if not (np.all(np.isfinite(start)) and np.all(np.isfinite(goal))):
        raise ValueError(f"start and goal must be finite, got {start.tolist()}, {goal.tolist()}")
    s_rc = grid.cell_of(start)
    g_rc = grid.cell_of(goal)
    if grid.cell_class[s_rc] == CellClass.OBSTACLE:
        raise StartOccupied(f"start {start.tolist()} is in obstacle cell {s_rc}")
    if grid.cell_class[g_rc] == CellClass.OBSTACLE:
        raise GoalOccupied(f"goal {goal.tolist()} is in obstacle cell {g_rc}")

    h, w = grid.shape
    wp = w + 2  # padded width: a border of impassable cells removes bound checks
    passable_pad = np.zeros((h + 2, wp), dtype=bool)
    passable_pad[1:-1, 1:-1] = grid.cell_class != CellClass.OBSTACLE
    eta_pad = np.zeros((h + 2, wp))
    eta_pad[1:-1, 1:-1] = _eta(grid, goal, config)
    passable = passable_pad.ravel().tolist()
    eta = eta_pad.ravel().tolist()

    res = grid.resolution_m
    diag = res * math.sqrt(2.0)
    straight = ((1, res), (-1, res), (wp, res), (-wp, res))
    diagonal = ((wp + 1, diag, 1, wp), (wp - 1, diag, -1, wp),
                (-wp + 1, diag, 1, -wp), (-wp - 1, diag, -1, -wp))

    s_idx = (s_rc[0] + 1) * wp + (s_rc[1] + 1)
    g_idx = (g_rc[0] + 1) * wp + (g_rc[1] + 1)
    g_cost = [math.inf] * len(passable)
    parent = [-1] * len(passable)
    g_cost[s_idx] = 0.0
    heap = [(eta[s_idx], s_idx)]
    expanded = 0
    while heap:
        _, n = heapq.heappop(heap)
        gn = g_cost[n]
        if n == g_idx:
            break
        if gn == math.inf:
            continue
        expanded += 1
        for off, step in straight:
            m = n + off
            if passable[m]:
                gm = gn + step
                if gm < g_cost[m] - 1e-12:
                    g_cost[m] = gm
                    parent[m] = n
                    heapq.heappush(heap, (gm + eta[m], m))
        for off, step, side_a, side_b in diagonal:
            m = n + off
            if passable[m] and passable[n + side_a] and passable[n + side_b]:
                gm = gn + step
                if gm < g_cost[m] - 1e-12:
                    g_cost[m] = gm
                    parent[m] = n
                    heapq.heappush(heap, (gm + eta[m], m))
        # a node popped with a stale (larger) key is harmless: its g is already the smaller one
    if g_cost[g_idx] == math.inf:
        raise NoPath(f"no traversable path from {start.tolist()} to {goal.tolist()} "
                     f"({expanded} cells expanded)")

    chain = [g_idx]
    while chain[-1] != s_idx:
        chain.append(parent[chain[-1]])
    chain.reverse()
    cells = np.array([(i // wp - 1, i % wp - 1) for i in chain], dtype=np.int64)
    waypoints = grid.cell_center(cells)
    waypoints[0] = start
    waypoints[-1] = goal
    length = float(np.sum(np.linalg.norm(np.diff(waypoints, axis=0), axis=1)))
    return AStarPath(waypoints, cells, length, expanded)


def goal_within_grid(grid: GridMapData, goal_xy_m: np.ndarray) -> tuple[np.ndarray, bool]:
    """``(target, clamped)``: the goal itself when it lies on the grid, else the centre of the
    non-obstacle border cell nearest to it (``clamped`` True). Raises :class:`NoPath` when every
    border cell is an obstacle (the robot is walled in as far as the map knows)."""
    goal = np.asarray(goal_xy_m, dtype=np.float64).reshape(2)
    if bool(grid.contains(grid.world_to_cell(goal))):
        return goal, False
    h, w = grid.shape
    ring = np.zeros((h, w), dtype=bool)
    ring[0, :] = ring[-1, :] = ring[:, 0] = ring[:, -1] = True
    rows, cols = np.nonzero(ring & (grid.cell_class != CellClass.OBSTACLE))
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
