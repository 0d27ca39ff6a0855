"""Figures of a run, from the supervisor's log and the scenario's geometry.

Clearances use the pelvis point of the odometry trajectory and the scenario's solids
(``simworld.worlds.scenario_solids``):

- ground clearance: the smallest horizontal distance from the pelvis to the footprint of any
  ground obstacle (boxes, walls, posts, doors) minus ``robot_radius_m`` (0.2 m, Cassie's footprint
  radius, §VI-B); negative means the footprint overlapped an obstacle;
- ceiling clearance: over the samples whose pelvis lies under an overhang's footprint, the
  smallest (underside above the ground) - (walking height + 0.25 m sensor stack).
"""

from __future__ import annotations

import math

import numpy as np

ROBOT_RADIUS_M = 0.2
SENSOR_STACK_M = 0.25


def _polygon_distance(poly: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Distance of each point to a convex polygon (0 inside)."""
    d = np.full(len(pts), np.inf)
    inside = np.ones(len(pts), dtype=bool)
    n = len(poly)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        ab = b - a
        t = np.clip(((pts - a) @ ab) / max(ab @ ab, 1e-12), 0.0, 1.0)
        proj = a + t[:, None] * ab
        d = np.minimum(d, np.linalg.norm(pts - proj, axis=1))
        cross = ab[0] * (pts[:, 1] - a[1]) - ab[1] * (pts[:, 0] - a[0])
        inside &= cross >= 0.0
    d[inside] = 0.0
    return d


def clearances(scenario, odom: np.ndarray, heights: np.ndarray) -> dict:
    """Minimum ground and ceiling clearance along the trajectory (see module docstring)."""
    from simworld.worlds import scenario_solids

    if len(odom) == 0:
        return {"min_ground_clearance_m": None, "min_ceiling_clearance_m": None}
    pts = odom[:, 1:3]
    ground, ceiling = math.inf, math.inf
    under_any = False
    for solid in scenario_solids(scenario):
        poly = np.array(solid.footprint_xy_m)
        dist = _polygon_distance(poly, pts)
        if solid.role == "overhang":
            under = dist <= 0.0
            if under.any():
                under_any = True
                ceiling = min(ceiling, float(np.min(solid.clearance_m - (heights[under] + SENSOR_STACK_M))))
        else:
            ground = min(ground, float(dist.min()) - ROBOT_RADIUS_M)
    return {"min_ground_clearance_m": None if math.isinf(ground) else ground,
            "min_ceiling_clearance_m": ceiling if under_any else None}


def percentiles(values, scale: float = 1.0) -> dict:
    arr = np.asarray(values, dtype=float) * scale
    if arr.size == 0:
        return {"count": 0}
    return {"count": int(arr.size), "p50": float(np.percentile(arr, 50)), "p99": float(np.percentile(arr, 99)),
            "max": float(arr.max())}


SOLVE_SAMPLES_MAX = 5000


def solve_samples(values_s, keep: int = SOLVE_SAMPLES_MAX) -> list[float]:
    """Solve times in ms rounded to 0.01 ms, the newest ``keep`` (the distributions of the eval's
    summary figure; ``percentiles`` gives the run's own p50/p99/max over all of them)."""
    arr = np.asarray(values_s, dtype=float)[-keep:] * 1e3
    return [round(float(v), 2) for v in arr if np.isfinite(v)]


def path_length(odom: np.ndarray, every_s: float | None = None) -> float:
    """Length of the pelvis trajectory; with ``every_s``, of the trajectory sampled every ``every_s``
    seconds (one gait cycle cancels the step-to-step sway, which adds ~5-10 % to the raw length)."""
    if len(odom) < 2:
        return 0.0
    xy = odom[:, 1:3]
    if every_s is not None:
        t = np.append(np.arange(odom[0, 0], odom[-1, 0], every_s), odom[-1, 0])
        xy = np.column_stack([np.interp(t, odom[:, 0], odom[:, i]) for i in (1, 2)])
    return float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1)))


def share_inside(data, commands: np.ndarray) -> float | None:
    """Share of commands whose gait parameter [vx, vy, qz] lies in X_cfeas (yaw rate in range)."""
    if data is None or len(commands) == 0:
        return None
    p = commands[:, 1:4]
    inside = data.contains(p, tol=1e-6)
    lo, hi = data.yaw_rate_range_radps
    inside &= (commands[:, 4] >= lo - 1e-9) & (commands[:, 4] <= hi + 1e-9)
    return float(np.mean(inside))


def height_under(grid, xy: np.ndarray) -> np.ndarray:
    """Admissible height of the grid cell under each xy (nan outside, inf = nothing overhead)."""
    if grid is None:
        return np.full(len(xy), np.nan)
    res = grid.resolution_m
    col = np.floor((xy[:, 0] - grid.origin_xy_m[0]) / res).astype(int)
    row = np.floor((xy[:, 1] - grid.origin_xy_m[1]) / res).astype(int)
    h, w = grid.admissible_height_m.shape
    ok = (row >= 0) & (row < h) & (col >= 0) & (col < w)
    out = np.full(len(xy), np.nan)
    out[ok] = grid.admissible_height_m[row[ok], col[ok]]
    return out


# One gait cycle: two steps of the walking controller (robot_host ControllerConfig.step_time_s = 0.4 s).
# The pelvis sways from one stance foot to the other every step (about +-0.3 m/s sideways while
# stepping in place), so the displacement over a single step is not zero even on the spot; over a
# whole cycle it is.
GAIT_CYCLE_S = 0.8
# Cycle-averaged pelvis speed below which the robot counts as stepping in place: stepping in place
# measures under 0.08 m/s once settled, walking in the scenarios 0.35-0.45 m/s.
STOPPED_SPEED_MPS = 0.15
ZERO_COMMAND_MPS = 0.01  # applied (gated) command speed counted as zero
HOG_WALKED_M = 0.5  # walked during a CPU hog: more than this is "stop and go", less "stopped"
RESUMED_COMMAND_MPS = 0.1  # applied command speed counted as walking again after a pause or partition


def cycle_averaged_speed(odom: np.ndarray, window_s: float = GAIT_CYCLE_S) -> np.ndarray:
    """[t, speed]: horizontal pelvis displacement over the trailing ``window_s`` divided by it.

    The trailing window makes the figure causal (what an onboard monitor could compute) and late
    by up to ``window_s``: a stop time read from it is an upper bound. Samples closer than
    ``window_s`` to the start of the log are left out."""
    if len(odom) < 2:
        return np.zeros((0, 2))
    t = odom[:, 0]
    keep = t >= t[0] + window_s
    past = np.column_stack([np.interp(t[keep] - window_s, t, odom[:, i]) for i in (1, 2)])
    speed = np.linalg.norm(odom[keep, 1:3] - past, axis=1) / window_s
    return np.column_stack([t[keep], speed])


def _settled_after(series: np.ndarray, t0: float, t1: float, below: float) -> float | None:
    """First time in [t0, t1] from which ``series[:, 1]`` stays below ``below`` up to t1, minus t0."""
    inside = series[(series[:, 0] >= t0) & (series[:, 0] <= t1)]
    if len(inside) == 0:
        return None
    above = np.nonzero(inside[:, 1] >= below)[0]
    if len(above) == 0:
        return 0.0
    if above[-1] == len(inside) - 1:
        return None
    return float(inside[above[-1] + 1, 0] - t0)


def _loop_in_window(robot_loop: np.ndarray, t0: float, t1: float) -> dict:
    """Control ticks and deadline misses between the robot health reports nearest t0 and t1."""
    if len(robot_loop) < 2:
        return {"control_ticks": None, "deadline_misses": None, "deadline_miss_share": None}
    i0 = int(np.argmin(np.abs(robot_loop[:, 0] - t0)))
    i1 = int(np.argmin(np.abs(robot_loop[:, 0] - t1)))
    ticks, misses = (int(robot_loop[i1, k] - robot_loop[i0, k]) for k in (1, 2))
    return {"control_ticks": ticks, "deadline_misses": misses,
            "deadline_miss_share": misses / ticks if ticks > 0 else None}


def fault_figures(odom: np.ndarray, state: np.ndarray, events: list, applied: list, end_s: float | None,
                  goal_reached: bool, robot_loop: np.ndarray | None = None) -> list[dict]:
    """How the robot answered each host fault of the run.

    ``odom`` rows [t, x, y, ...], ``state`` rows [t, applied vx, applied vy], ``events`` (t, kind)
    pairs, ``applied`` the faults as executed ({action, host, t_s}). For a kill, the window it
    judges runs to the host's restart or the run's end:

    - ``command_zero_after_s``: until the robot's applied command speed stays below
      ``ZERO_COMMAND_MPS``;
    - ``stopped_after_s``: until the cycle-averaged speed stays below ``STOPPED_SPEED_MPS``;
    - ``watchdog_after_s`` / ``stale_input_after_s``: the first such event after the kill.

    A pause or a partition (``duration_s``, ``end_t_s``: when the host was continued or its links
    restored) is judged the same way over the window from its start to its end, and adds
    ``resumed_after_s``: from the end until the applied command speed first exceeds
    ``RESUMED_COMMAND_MPS`` (the robot walks again), within the run.

    A CPU hog (``hog``, ``core``) is judged over the time it ran: ``walked_m`` (odometry
    displacement), the ``watchdog`` and ``stale_input`` events in it, the robot loop's
    ``control_ticks``, ``deadline_misses`` and their share (from the robot's health reports,
    ``robot_loop`` rows [t, ticks, misses]), and ``answer``: ``kept_going`` (no stop of either
    kind), ``stop_and_go`` (stopped and walked on, at least ``HOG_WALKED_M`` in the window) or
    ``stopped``; ``stopped_by`` says who stopped it: ``watchdog`` (the robot's gate, at least once)
    or ``planner`` (its stale-input stop only).

    For a restart, ``goal_after_restart_s`` is the time from the restart to reaching the goal.
    Every figure is None when it did not happen in its window.
    """
    speed = cycle_averaged_speed(odom)
    cmd = (np.column_stack([state[:, 0], np.hypot(state[:, 1], state[:, 2])]) if len(state)
           else np.zeros((0, 2)))
    end = end_s if end_s is not None else (odom[-1, 0] if len(odom) else 0.0)
    out = []
    for i, fault in enumerate(applied):
        t0 = fault["t_s"]
        row = dict(fault)
        if fault["action"] in ("kill", "pause", "partition"):
            if fault["action"] == "kill":
                back = [f["t_s"] for f in applied[i + 1:] if f["host"] == fault["host"] and f["action"] == "restart"]
                t1 = back[0] if back else end
            else:
                t1 = min(fault.get("end_t_s", t0 + fault["duration_s"]), end)
                later = cmd[(cmd[:, 0] >= t1) & (cmd[:, 1] > RESUMED_COMMAND_MPS)]
                row["resumed_after_s"] = float(later[0, 0] - t1) if len(later) else None
            before = speed[speed[:, 0] <= t0]
            row["speed_at_fault_mps"] = float(before[-1, 1]) if len(before) else None
            row["window_s"] = t1 - t0
            row["command_zero_after_s"] = _settled_after(cmd, t0, t1, ZERO_COMMAND_MPS)
            row["stopped_after_s"] = _settled_after(speed, t0, t1, STOPPED_SPEED_MPS)
            for kind in ("watchdog", "stale_input"):
                after = [t for t, k in events if k == kind and t0 <= t <= t1]
                row[f"{kind}_after_s"] = (min(after) - t0) if after else None
        elif fault["action"] == "hog":
            t1 = min(fault.get("end_t_s", t0 + fault["duration_s"]), end)
            row["window_s"] = t1 - t0
            inside = odom[(odom[:, 0] >= t0) & (odom[:, 0] <= t1)] if len(odom) else odom
            row["walked_m"] = float(np.hypot(*(inside[-1, 1:3] - inside[0, 1:3]))) if len(inside) > 1 else 0.0
            counts = {kind: sum(1 for t, k in events if k == kind and t0 <= t <= t1)
                      for kind in ("watchdog", "stale_input")}
            row["watchdog_events"], row["stale_input_events"] = counts["watchdog"], counts["stale_input"]
            stops = counts["watchdog"] + counts["stale_input"]
            row["answer"] = ("kept_going" if not stops else
                             "stop_and_go" if row["walked_m"] >= HOG_WALKED_M else "stopped")
            row["stopped_by"] = (None if not stops else "watchdog" if counts["watchdog"] else "planner")
            row.update(_loop_in_window(np.zeros((0, 3)) if robot_loop is None else robot_loop, t0, t1))
        elif fault["action"] == "restart":
            row["goal_after_restart_s"] = (end - t0) if goal_reached and end_s is not None else None
        out.append(row)
    return out
