"""An idealised closed loop around the real navigator core: the robot does exactly what it is
commanded (kinematics, no physics); the map is the true grid, optionally only within
``sight_m`` of the robot (unexplored beyond), so exploration can be exercised."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from messages import CellClass
from messages.grid import GridMapData
from planning_host.navigator import NavInputs, Navigator, Pose, RobotStatus


def seen_grid(truth: GridMapData, xy: np.ndarray, sight_m: float | None, seen: np.ndarray, stamp_s: float) -> GridMapData:
    """The true grid where ``seen`` (updated in place with the cells within ``sight_m``), unexplored elsewhere."""
    if sight_m is not None:
        c = truth.all_cell_centers()
        seen |= np.hypot(c[..., 0] - xy[0], c[..., 1] - xy[1]) <= sight_m
    else:
        seen[:] = True
    cls = np.where(seen, truth.cell_class, CellClass.UNEXPLORED).astype(np.uint8)
    h = np.where(seen, truth.admissible_height_m, np.inf).astype(np.float32)
    return truth.with_cells(cls, h, stamp_s)


@dataclass
class LoopResult:
    xy: np.ndarray
    t_s: float
    trail: list = field(default_factory=list)  # (t, x, y, q_z)
    events: list = field(default_factory=list)  # (t, NavEvent)
    commands: list = field(default_factory=list)  # (t, c, valid)


def drive(nav: Navigator, truth: GridMapData, start_xy, goal_xy, duration_s: float, sight_m: float | None = None,
          start_yaw: float = 0.0, stop_at_goal_m: float | None = 0.3, until=None, stuck=None) -> LoopResult:
    """Run the loop for ``duration_s``; ``stuck(xy) -> bool`` marks places the robot cannot enter
    (it stays where it is: mud the map does not show), ``until(nav, result)`` ends the run early."""
    xy, yaw, qz, t = np.asarray(start_xy, dtype=float), float(start_yaw), 0.95, 0.0
    seen = np.zeros(truth.shape, dtype=bool)
    res = LoopResult(xy.copy(), 0.0)
    res.events += [(0.0, e) for e in nav.set_goal(np.asarray(goal_xy, dtype=float))]
    grid = None
    for step in range(int(round(duration_s / 0.1))):
        if step % 10 == 0:
            grid = seen_grid(truth, xy, sight_m, seen, t)
        inp = NavInputs(t, Pose(xy.copy(), yaw), RobotStatus(qz, 0.0), grid)
        if step % 10 == 0:
            out = nav.global_cycle(inp)
            res.events += [(t, e) for e in out.events]
        out = nav.reactive_cycle(inp)
        res.events += [(t, e) for e in out.events]
        if out.command is not None:
            vx, vy, qz, wz = (float(v) for v in out.command)
            res.commands.append((t, out.command.copy(), out.command_valid))
            c, s = math.cos(yaw), math.sin(yaw)
            moved = xy + 0.1 * np.array([c * vx - s * vy, s * vx + c * vy])
            if stuck is None or not stuck(moved):
                xy = moved
            yaw += 0.1 * wz
        t = round(t + 0.1, 9)
        res.trail.append((t, xy[0], xy[1], qz))
        if stop_at_goal_m is not None and np.hypot(*(xy - np.asarray(goal_xy))) < stop_at_goal_m:
            break
        if until is not None and until(nav, res):
            break
    res.xy, res.t_s = xy, t
    return res
