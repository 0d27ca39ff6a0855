"""Going to look: frontiers, the walls the robot has seen, stalls (issue: any building).

The global planner treats unexplored cells as traversable (costlier), so a path through unknown
space already walks the robot toward what it has not seen. Three things make that safe and
bounded:

- :class:`WallMemory` keeps, in world-fixed cells, every obstacle cell the map has shown; a later
  map that shows such a cell as unexplored again (the map window moved, evidence faded) gets it
  back as an obstacle, so a seen wall never becomes a shortcut. A cell seen free or
  height-constrained again is forgotten (new evidence wins). At most ``max_cells`` are kept (the
  farthest from the current map's centre go first).
- :func:`frontier_target`: when no path reaches the goal, the frontier (a known cell the robot
  can reach within 1 m of an unexplored one: a place to look from) nearest the goal, not yet visited.
- :class:`StallMonitor`: no progress of ``progress_m`` along the remaining path for ``window_s``.

All pure: arrays in, arrays out; the navigator owns the state between cycles.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from messages import CellClass
from messages.grid import GridMapData

__all__ = ["StallMonitor", "WallMemory", "disc_mask", "frontier_cells", "frontier_target", "wall_continuation"]

_EIGHT = np.ones((3, 3), dtype=bool)
PASSABLE_REPORTED_M = 0.69
"""An unexplored cell reporting at least this admissible height was seen passable up to it (the
perception host's obstacle threshold, 0.70 m less its 1 cm tolerance)."""


class WallMemory:
    """World-fixed memory of obstacle cells (see the module docstring). Cells are named by the
    world index of their centre, floor(centre / resolution); the map's origin moves by whole cells."""

    def __init__(self, max_cells: int = 200_000) -> None:
        if max_cells < 1:
            raise ValueError(f"max_cells must be >= 1, got {max_cells!r}")
        self.max_cells = max_cells
        self._ij = np.zeros((0, 2), dtype=np.int64)  # (ix, iy) of every remembered cell, no repeats
        self._resolution_m: float | None = None

    def __len__(self) -> int:
        return int(self._ij.shape[0])

    def update(self, grid: GridMapData) -> np.ndarray:
        """Fold ``grid`` in; return the H x W mask of remembered obstacle cells it shows unexplored."""
        if self._resolution_m != grid.resolution_m:
            self._ij, self._resolution_m = np.zeros((0, 2), dtype=np.int64), grid.resolution_m
        h, w = grid.shape
        i0 = np.floor(grid.cell_center(np.array([0, 0])) / grid.resolution_m).astype(np.int64)  # (ix, iy) of cell (0, 0)
        col, row = self._ij[:, 0] - i0[0], self._ij[:, 1] - i0[1]
        inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
        # in the window: only while unexplored with nothing passable seen there (a cell seen free
        # up to a walkable height, its head band not yet, is new evidence too)
        with np.errstate(invalid="ignore"):
            h = grid.admissible_height_m
            unknown = (grid.cell_class == CellClass.UNEXPLORED) & ~(np.isfinite(h) & (h >= PASSABLE_REPORTED_M))
        keep = ~inside
        keep[inside] = unknown[row[inside], col[inside]]
        mask = np.zeros(grid.shape, dtype=bool)
        mask[row[inside & keep], col[inside & keep]] = True
        obs_rc = np.argwhere(grid.cell_class == CellClass.OBSTACLE)
        ij = np.concatenate([self._ij[keep], obs_rc[:, ::-1] + i0])
        if ij.shape[0] > self.max_cells:
            centre = i0 + np.array([w, h]) // 2
            ij = ij[np.argsort(np.hypot(*(ij - centre).T), kind="stable")[: self.max_cells]]
        self._ij = ij
        return mask


def wall_continuation(grid: GridMapData, obstacle: np.ndarray, growth_m: float) -> np.ndarray:
    """Unexplored cells whose centre lies within ``growth_m`` of an ``obstacle`` cell's centre
    (a wall seen in part is taken to go on through the cells not seen yet). Unexplored cells that
    report a height (something overhead seen, its underside not yet: the inside of an arch or a
    doorway seen from afar) are not a wall's continuation: they are looked at from below."""
    with np.errstate(invalid="ignore"):
        seen_something = np.isfinite(grid.admissible_height_m)
    unexplored = (grid.cell_class == CellClass.UNEXPLORED) & ~seen_something
    if growth_m <= 0.0 or not obstacle.any() or not unexplored.any():
        return np.zeros(grid.shape, dtype=bool)
    d = ndimage.distance_transform_edt(~obstacle, sampling=grid.resolution_m)
    return unexplored & (d <= growth_m + 1e-9)


def disc_mask(grid: GridMapData, discs_xyr: list[tuple[float, float, float]]) -> np.ndarray:
    """H x W mask of cells whose centre lies inside any disc (x, y, radius) in world metres."""
    mask = np.zeros(grid.shape, dtype=bool)
    if not discs_xyr:
        return mask
    centres = grid.all_cell_centers()
    for x, y, r in discs_xyr:
        mask |= np.hypot(centres[..., 0] - x, centres[..., 1] - y) <= r
    return mask


def frontier_cells(grid: GridMapData, passable: np.ndarray, start_rc: tuple[int, int],
                   look_m: float = 1.0) -> np.ndarray:
    """(K x 2) row, col of the known cells the robot can reach from ``start_rc`` over ``passable``
    cells (8-connected) that lie within ``look_m`` of the unknown's edge (an unexplored cell beside a
    known open one): places to look from.
    (The cells right beside the unknown may be too near a wall for the robot's footprint.)"""
    labels, _ = ndimage.label(passable, structure=_EIGHT)
    mine = labels[start_rc]
    known = (grid.cell_class == CellClass.FREE) | (grid.cell_class == CellClass.HEIGHT_CONSTRAINED)
    # the unknown's edge: unexplored cells beside a known open one (not the inside of a walled room)
    edge = (grid.cell_class == CellClass.UNEXPLORED) & ndimage.binary_dilation(known, structure=_EIGHT)
    if mine == 0 or not edge.any():
        return np.zeros((0, 2), dtype=np.int64)
    near = ndimage.distance_transform_edt(~edge, sampling=grid.resolution_m) <= look_m + 1e-9
    return np.argwhere(known & near & (labels == mine))


def frontier_target(grid: GridMapData, passable: np.ndarray, start_rc: tuple[int, int], goal_xy_m: np.ndarray,
                    visited_xy_m: list[tuple[float, float]], visited_radius_m: float) -> np.ndarray | None:
    """The reachable frontier cell centre nearest the goal (ties: nearest the robot), skipping any
    within ``visited_radius_m`` of a visited point; None when there is none."""
    cells = frontier_cells(grid, passable, start_rc)
    if cells.shape[0] == 0:
        return None
    xy = grid.cell_center(cells)
    if visited_xy_m:
        v = np.asarray(visited_xy_m, dtype=np.float64).reshape(-1, 2)
        near = np.min(np.hypot(xy[:, None, 0] - v[None, :, 0], xy[:, None, 1] - v[None, :, 1]), axis=1)
        xy = xy[near > visited_radius_m]
        if xy.shape[0] == 0:
            return None
    goal = np.asarray(goal_xy_m, dtype=np.float64).reshape(2)
    robot = grid.cell_center(np.asarray(start_rc))
    to_goal = np.hypot(xy[:, 0] - goal[0], xy[:, 1] - goal[1])
    to_robot = np.hypot(xy[:, 0] - robot[0], xy[:, 1] - robot[1])
    return xy[int(np.lexsort((to_robot, np.round(to_goal, 6)))[0])]


class StallMonitor:
    """Stall = ``window_s`` without the remaining distance dropping ``progress_m`` below its
    reference. The reference is reset when progress is made, when the distance grows by more than
    ``new_way_m`` (1 m: the map showed a longer way, new information, not a stall) and by
    :meth:`reset`. Smaller growth does not reset it: a robot swaying in front of a doorway makes
    A* switch between neighbouring cells, and the remaining distance flickers by a few decimetres."""

    def __init__(self, window_s: float, progress_m: float, new_way_m: float = 1.0) -> None:
        self.window_s, self.progress_m, self.new_way_m = window_s, progress_m, new_way_m
        self.reset()

    def reset(self) -> None:
        self._ref_m = math.inf
        self._ref_s: float | None = None

    def update(self, now_s: float, remaining_m: float) -> bool:
        if self._ref_s is None or remaining_m <= self._ref_m - self.progress_m \
                or remaining_m > self._ref_m + self.new_way_m:
            self._ref_m, self._ref_s = remaining_m, now_s
            return False
        if now_s - self._ref_s >= self.window_s:
            self._ref_m, self._ref_s = remaining_m, now_s  # one stall per window
            return True
        return False
