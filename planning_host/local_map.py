"""Local map: the planners' view of the grid around the robot (paper §VI-B-2, docs/design.md §6).

A box ``width_m`` (1.2 m) wide and ``length_m`` (2.75 m) long, oriented from the robot toward the
local goal. Its rear edge passes ``rear_m`` behind the robot (0 by default: the robot sits at the
middle of the rear edge). From the grid cells that overlap the box it extracts

- the local obstacles: centres of the obstacle cells (class 3), sorted by distance to the segment
  robot -> local goal (nearest first), each a square of half side ``r_obs_m = resolution / 2``
  (the l4 norm in the planners' constraint models the square);
- the minimum admissible height ``h_min_m`` over the height-constrained cells (class 2), capped
  at ``h_cap_m`` (1.0 m, the full walking height) when the box holds none.

A cell counts as inside when its square overlaps the box (separating-axis test), not only when
its centre does: an obstacle whose corner reaches into the box is kept. Obstacle cells whose square
lies within ``near_m`` (0.85 m) of the robot are kept too, on every side of it: the box points at
the local goal, and a crouched robot turning toward a goal behind its shoulder swings its knees
(0.47 m ahead) over cells outside the box (071_slope: a thigh met an arch's post 0.1 m outside the
box's side). Walls are obstacle cells like any other.

Fine grids (0.1 m) give hundreds of obstacle cells in the box; the planners take a handful. The
set is reduced without uncovering any obstacle cell:

1. only boundary cells are kept (an obstacle cell with a non-obstacle 4-neighbour): the robot,
   standing in the box outside the obstacles, meets a boundary cell before any interior one (the
   box is convex), so the interior is covered by the boundary's inflated squares;
2. along the boundary, one cell per ``obstacle_spacing_m`` (0.2 m, in the l-infinity norm), ends
   and corners first (a door jamb is never cut short), then the nearest to the robot's segment: each dropped cell lies within 0.2 m of a kept one, and
   with the planners' inflated radius r = r_obs + r_robot + s_obs = 0.45 m the union of the kept
   squares dips at most r - sqrt(r^2 - 0.1^2) = 1.1 cm between two kept cells (of s_obs = 5 cm);
3. at most ``max_obstacles`` (48), nearest first.

On 0.5 m cells step 2 keeps every boundary cell (they are 0.5 m apart).

| symbol   | meaning                                         | unit |
|----------|-------------------------------------------------|------|
| h_min    | minimum admissible height in the box (paper h)  | m    |
| r_obs    | half side of an obstacle cell                    | m    |
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from messages import CellClass
from messages.grid import GridMapData

__all__ = ["LocalMap", "LocalMapConfig", "extract_local_map", "l4_distance", "way_room"]


@dataclasses.dataclass(frozen=True)
class LocalMapConfig:
    width_m: float = 1.2
    length_m: float = 2.75
    rear_m: float = 0.0
    h_cap_m: float = 1.0
    obstacle_spacing_m: float = 0.2
    max_obstacles: int = 48
    # unexplored cells reporting a height count toward h_min only this close to the way ahead
    # (robot radius + 0.1 m): a stray unseen cell beside the way would crouch the whole plan
    suspected_half_width_m: float = 0.45
    # obstacle cells whose square lies within this of the robot are local obstacles too, wherever
    # they lie around it (0 = the box only): the crouched biped's knees reach 0.47 m ahead, and a
    # robot turning toward a local goal behind its shoulder swings them outside the box
    near_m: float = 0.85

    def __post_init__(self) -> None:
        for name in ("width_m", "length_m", "h_cap_m", "suspected_half_width_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be positive, got {v!r}")
        if not (math.isfinite(self.near_m) and self.near_m >= 0.0):
            raise ValueError(f"near_m must be >= 0, got {self.near_m!r}")
        if not (math.isfinite(self.obstacle_spacing_m) and self.obstacle_spacing_m >= 0.0):
            raise ValueError(f"obstacle_spacing_m must be >= 0, got {self.obstacle_spacing_m!r}")
        if isinstance(self.max_obstacles, bool) or not isinstance(self.max_obstacles, int) or self.max_obstacles < 1:
            raise ValueError(f"max_obstacles must be an integer >= 1, got {self.max_obstacles!r}")
        if not (math.isfinite(self.rear_m) and 0.0 <= self.rear_m < self.length_m):
            raise ValueError(f"rear_m must be in [0, length_m), got {self.rear_m!r}")


@dataclasses.dataclass(frozen=True)
class LocalMap:
    """Obstacles (M x 2 world xy, nearest first), their half side, h_min, the box corners (4 x 2)."""

    obstacles_xy_m: np.ndarray
    r_obs_m: float
    h_min_m: float
    height_constrained: bool  # True when some height-constrained cell lies in the box
    box_corners_xy_m: np.ndarray
    stamp_s: float
    # (M,) the room the global path leaves beside each obstacle (``way_room``; None: no path
    # given); the planners never inflate an obstacle over it (_Planner._obstacles)
    way_room_m: np.ndarray | None = None


def _box_frame(robot_xy: np.ndarray, goal_xy: np.ndarray, robot_yaw_rad: float) -> np.ndarray:
    d = goal_xy - robot_xy
    n = float(np.hypot(d[0], d[1]))
    if n < 1e-6:  # goal on the robot: orient along the heading
        return np.array([math.cos(robot_yaw_rad), math.sin(robot_yaw_rad)])
    return d / n


def extract_local_map(grid: GridMapData, robot_xy_m: np.ndarray, local_goal_xy_m: np.ndarray,
                      robot_yaw_rad: float = 0.0, config: LocalMapConfig = LocalMapConfig(),
                      more_obstacles: np.ndarray | None = None, suspected_floor_m: float | None = None,
                      way_xy_m: np.ndarray | None = None, nominal_radius_m: float | None = None) -> LocalMap:
    """Obstacles and h_min of the box from ``robot_xy_m`` toward ``local_goal_xy_m``;
    ``more_obstacles`` (H x W bool) marks further cells to treat as obstacles (the navigator's
    remembered walls and the unexplored cells that continue a seen wall). With
    ``suspected_floor_m``, unexplored cells that report an admissible height below ``h_cap_m``
    (something overhead whose underside was not seen yet) count toward h_min too, at no less than
    ``suspected_floor_m``, where they lie on the way ahead (within ``suspected_half_width_m`` of
    the segment from the robot to the local goal, the robot's own footprint included): the robot
    crouches before it walks up to a ceiling it has not seen from below, and not for an unseen
    cell beside its way (a crouched camera sees less of the space above, so a crouch for nothing
    would feed itself). With ``way_xy_m`` (the global path, K x 2) and ``nominal_radius_m`` (the
    planners' r_obs + r_robot + s_obs) each kept obstacle also carries the room the path leaves
    beside it (``way_room``)."""
    robot = np.asarray(robot_xy_m, dtype=np.float64).reshape(2)
    goal = np.asarray(local_goal_xy_m, dtype=np.float64).reshape(2)
    if not (np.all(np.isfinite(robot)) and np.all(np.isfinite(goal)) and math.isfinite(robot_yaw_rad)):
        raise ValueError(f"robot {robot.tolist()}, goal {goal.tolist()}, yaw {robot_yaw_rad!r} must be finite")
    u = _box_frame(robot, goal, robot_yaw_rad)
    nrm = np.array([-u[1], u[0]])
    a_lo, a_hi = -config.rear_m, config.length_m - config.rear_m
    half_w = 0.5 * config.width_m
    corners = np.array([robot + a * u + b * nrm
                        for a, b in ((a_lo, -half_w), (a_hi, -half_w), (a_hi, half_w), (a_lo, half_w))])

    res = grid.resolution_m
    half = 0.5 * res
    lo_rc = grid.world_to_cell(corners.min(axis=0) - half)
    hi_rc = grid.world_to_cell(corners.max(axis=0) + half)
    h, w = grid.shape
    r0, r1 = max(int(lo_rc[0]), 0), min(int(hi_rc[0]), h - 1)
    c0, c1 = max(int(lo_rc[1]), 0), min(int(hi_rc[1]), w - 1)
    if config.near_m > 0.0:  # the cells around the robot (see near_m) join the window
        near_lo = grid.world_to_cell(robot - config.near_m - half)
        near_hi = grid.world_to_cell(robot + config.near_m + half)
        r0, r1 = max(min(r0, int(near_lo[0])), 0), min(max(r1, int(near_hi[0])), h - 1)
        c0, c1 = max(min(c0, int(near_lo[1])), 0), min(max(c1, int(near_hi[1])), w - 1)
    empty = np.zeros((0, 2))
    if r0 > r1 or c0 > c1:
        return LocalMap(empty, half, config.h_cap_m, False, corners, grid.stamp_s)

    rows, cols = np.meshgrid(np.arange(r0, r1 + 1), np.arange(c0, c1 + 1), indexing="ij")
    rc = np.stack([rows.ravel(), cols.ravel()], axis=1)
    centers = grid.cell_center(rc)
    rel = centers - robot
    a_c = rel @ u
    b_c = rel @ nrm
    extent = half * (abs(u[0]) + abs(u[1]))  # the cell square projected on either box axis
    on_box_axes = ((a_c >= a_lo - extent) & (a_c <= a_hi + extent)
                   & (b_c >= -half_w - extent) & (b_c <= half_w + extent))
    box_lo, box_hi = corners.min(axis=0), corners.max(axis=0)
    on_world_axes = np.all((centers + half >= box_lo) & (centers - half <= box_hi), axis=1)
    inside = on_box_axes & on_world_axes

    # Euclidean distance from the robot to each cell's square
    near = np.hypot(np.maximum(np.abs(rel[:, 0]) - half, 0.0), np.maximum(np.abs(rel[:, 1]) - half, 0.0)) \
        <= config.near_m if config.near_m > 0.0 else np.zeros(len(rc), dtype=bool)
    cls = grid.cell_class[rc[:, 0], rc[:, 1]]
    solid = grid.cell_class == CellClass.OBSTACLE
    if more_obstacles is not None:
        if np.shape(more_obstacles) != grid.shape:
            raise ValueError(f"more_obstacles has shape {np.shape(more_obstacles)}, the grid {grid.shape}")
        solid = solid | np.asarray(more_obstacles, dtype=bool)
    exposure = _exposure(solid)[rc[:, 0], rc[:, 1]]
    obstacle = (inside | near) & (exposure > 0)
    obs_xy = centers[obstacle]
    if obs_xy.shape[0]:
        seg_len = float(np.hypot(*(goal - robot)))
        along = np.clip((obs_xy - robot) @ u, 0.0, seg_len)
        dist = np.linalg.norm(obs_xy - (robot + along[:, None] * u), axis=1)
        # ends and corners first (most open sides), so thinning never cuts a door jamb short
        order = np.lexsort((obs_xy[:, 1], obs_xy[:, 0], dist, -exposure[obstacle]))
        keep = _thin(obs_xy[order], config.obstacle_spacing_m)
        obs_xy, dist = obs_xy[order][keep], dist[order][keep]
        obs_xy = obs_xy[np.lexsort((obs_xy[:, 1], obs_xy[:, 0], dist))][: config.max_obstacles]

    constrained = inside & (cls == CellClass.HEIGHT_CONSTRAINED)
    heights = grid.admissible_height_m[rc[constrained, 0], rc[constrained, 1]].astype(np.float64)
    if suspected_floor_m is not None:
        seg = float(np.hypot(*(goal - robot)))
        if seg >= 1e-6:  # the box's axes are the way's (_box_frame): a_c along it, b_c across
            on_way = (np.abs(a_c - 0.5 * seg) <= 0.5 * seg + config.suspected_half_width_m) \
                & (np.abs(b_c) <= config.suspected_half_width_m + half)
        else:
            on_way = np.hypot(rel[:, 0], rel[:, 1]) <= config.suspected_half_width_m + half
        unseen = inside & on_way & (cls == CellClass.UNEXPLORED)
        suspected = grid.admissible_height_m[rc[unseen, 0], rc[unseen, 1]].astype(np.float64)
        suspected = suspected[suspected < config.h_cap_m]
        heights = np.concatenate([heights, np.maximum(suspected, suspected_floor_m)])
    h_min = min(config.h_cap_m, float(heights.min())) if heights.size else config.h_cap_m
    room = None if way_xy_m is None or nominal_radius_m is None else \
        way_room(obs_xy, way_xy_m, robot, config.length_m + config.width_m, nominal_radius_m)
    return LocalMap(obs_xy, half, h_min, bool(heights.size) and h_min < config.h_cap_m, corners, grid.stamp_s,
                    room)


def way_room(obstacles_xy_m: np.ndarray, way_xy_m: np.ndarray, robot_xy_m: np.ndarray, reach_m: float,
             nominal_m: float, side_m: float = 0.2, step_m: float = 0.1) -> np.ndarray:
    """(M,) for each obstacle, the room the way leaves beside it; +inf where the way is roomy.

    A* keeps its path ``r_robot`` (Euclidean) from every obstacle cell centre, the planners want
    ``nominal_m`` = r_obs + r_robot + s_obs (l4), 0.1 m more: between two walls whose cells leave
    the way less than that, the planners' constraints had no feasible point, their solves leaned
    on the slacks and the robot swerved. The room at a point p of the way (sampled every
    ``step_m`` within ``reach_m`` of the robot) is the largest l4 clearance from the obstacles
    found within ``side_m`` of p: what the planners could reach by leaving the way a little.
    An obstacle within ``nominal_m + side_m`` of a point whose room is under ``nominal_m`` gets
    that room (the least over such points); where the way only hugs a wall, the room beside it is
    ample and nothing changes."""
    obs = np.asarray(obstacles_xy_m, dtype=np.float64).reshape(-1, 2)
    out = np.full(obs.shape[0], np.inf)
    way = np.asarray(way_xy_m, dtype=np.float64).reshape(-1, 2)
    if obs.shape[0] == 0 or way.shape[0] == 0:
        return out
    if way.shape[0] > 1:
        seg = np.diff(way, axis=0)
        n = np.maximum(1, np.ceil(np.hypot(seg[:, 0], seg[:, 1]) / step_m).astype(int))
        pieces = [way[i] + np.linspace(0.0, 1.0, k, endpoint=False)[:, None] * seg[i] for i, k in enumerate(n)]
        way = np.vstack(pieces + [way[-1:]])
    way = way[np.hypot(*(way - np.asarray(robot_xy_m, dtype=np.float64).reshape(1, 2)).T) <= reach_m]
    if way.shape[0] == 0:
        return out
    ticks = np.arange(-side_m, side_m + 1e-9, 0.05)
    offsets = np.array([(dx, dy) for dx in ticks for dy in ticks if dx * dx + dy * dy <= side_m * side_m + 1e-12])
    near = l4_distance(way[:, None, :], obs[None, :, :])                       # (P, M)
    pinched = near.min(axis=1) < nominal_m + side_m                    # only these can lack room
    if not np.any(pinched):
        return out
    q = way[pinched][:, None, :] + offsets[None, :, :]                  # (P', Q, 2)
    room = l4_distance(q[:, :, None, :], obs[None, None, :, :]).min(axis=2).max(axis=1)   # (P',)
    tight = room < nominal_m
    if not np.any(tight):
        return out
    beside = near[pinched][tight] <= nominal_m + side_m                 # (T, M)
    rooms = np.where(beside, room[tight][:, None], np.inf)
    return rooms.min(axis=0)


def l4_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The l4 norm of a - b over the last axis (the planners' obstacle metric, broadcasting)."""
    return np.sum(np.abs(a - b) ** 4, axis=-1) ** 0.25


def _exposure(solid: np.ndarray) -> np.ndarray:
    """For each obstacle cell of ``solid`` (H x W bool), how many of its 4 neighbours are not
    obstacles (beyond the grid's edge counts as not); 0 for interior and non-obstacle cells."""
    obs = np.pad(solid, 1, constant_values=False)
    open_sides = sum((~n).astype(np.int8) for n in (obs[:-2, 1:-1], obs[2:, 1:-1], obs[1:-1, :-2], obs[1:-1, 2:]))
    return np.where(obs[1:-1, 1:-1], open_sides, 0)


def _thin(xy: np.ndarray, spacing_m: float) -> np.ndarray:
    """Mask of the points kept, greedy in order: a point is dropped when a kept one lies within
    ``spacing_m`` (l-infinity)."""
    keep = np.zeros(xy.shape[0], dtype=bool)
    if spacing_m <= 0.0:
        keep[:] = True
        return keep
    kept: list[np.ndarray] = []
    for i, p in enumerate(xy):
        if not kept or np.min(np.max(np.abs(np.asarray(kept) - p), axis=1)) >= spacing_m - 1e-9:
            keep[i] = True
            kept.append(p)
    return keep
