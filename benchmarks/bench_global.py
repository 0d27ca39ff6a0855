"""Benchmark of the planning host's global planning on fine grids: A* with the robot's footprint
and the navigator's whole global step before the OCP (wall memory, inflation, A*, local map).

    python benchmarks/bench_global.py [--repeats 5]

Maps (seeded): 20 m x 20 m at 0.1 m cells (200 x 200, the perception window) and at 0.5 m cells
(40 x 40): rooms in a row (walls every 5 m with a 1.0 m doorway at a random place), 0.2 point obstacles
per square metre away from the walls, start and goal at opposite corners; and the same map with everything unexplored
beyond 6 m of the start. Prints the median and max of each and writes
benchmarks/results/global.json. Times depend on the machine's load (recorded); cells expanded do not.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from messages import CellClass
from messages.grid import grid_from_classes
from planning_host.astar import AStarConfig, plan_path
from planning_host.exploration import WallMemory
from planning_host.local_map import LocalMapConfig, extract_local_map

RESULTS = Path(__file__).resolve().parent / "results" / "global.json"
FOOT = AStarConfig(r_robot_m=0.35, clearance_m=0.6)


def rooms(res: float, seed: int = 7, sight_m: float | None = None):
    rng = np.random.default_rng(seed)
    n = int(round(20.0 / res))
    c = (np.arange(n) + 0.5) * res
    X, Y = np.meshgrid(c, c)
    cls = np.full((n, n), CellClass.FREE, dtype=np.uint8)
    scatter = rng.random((n, n)) < 0.2 * res * res  # 0.2 point obstacles per square metre ...
    scatter &= np.min([np.abs(X - w) for w in (5.0, 10.0, 15.0)], axis=0) > 1.0  # ... away from the walls
    cls[scatter] = CellClass.OBSTACLE
    for wall_x in (5.0, 10.0, 15.0):
        lo = rng.uniform(1.0, 18.0)
        wall = np.abs(X - wall_x) < 0.05 + res / 2
        cls[wall & ~((Y - res / 2 >= lo) & (Y + res / 2 <= lo + 1.0))] = CellClass.OBSTACLE
    cls[(X < 0.8) & (Y < 0.8)] = CellClass.FREE
    cls[(X > 19.2) & (Y > 19.2)] = CellClass.FREE
    if sight_m is not None:
        cls[np.hypot(X - 0.5, Y - 0.5) > sight_m] = CellClass.UNEXPLORED
    return grid_from_classes(cls, resolution_m=res)


def timed(fn, repeats: int) -> tuple[list[float], object]:
    out, times = None, []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return times, out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    start, goal = np.array([0.5, 0.5]), np.array([19.5, 19.5])
    rows = []
    t0 = time.perf_counter()
    plan_path(rooms(0.5), start, goal, FOOT)  # the compiled search is loaded (or compiled) on first use
    first_call_s = time.perf_counter() - t0
    print(f"first call (loads or compiles the search): {first_call_s:.2f} s")
    for res in (0.1, 0.5):
        for label, sight in (("known", None), ("unexplored beyond 6 m", 6.0)):
            grid = rooms(res, sight_m=sight)
            t_astar, path = timed(lambda: plan_path(grid, start, goal, FOOT), args.repeats)
            memory = WallMemory()
            t_mem, _ = timed(lambda: memory.update(grid), args.repeats)
            t_lmap, lmap = timed(lambda: extract_local_map(grid, start, start + [1.0, 0.0], 0.0,
                                                           LocalMapConfig(length_m=3.25, rear_m=0.5)), args.repeats)
            row = {"resolution_m": res, "map": label, "cells": int(grid.cell_class.size),
                   "astar_ms_p50": 1e3 * float(np.median(t_astar)), "astar_ms_max": 1e3 * max(t_astar),
                   "expanded": path.expanded, "path_m": path.length_m,
                   "wall_memory_ms_p50": 1e3 * float(np.median(t_mem)),
                   "local_map_ms_p50": 1e3 * float(np.median(t_lmap)), "local_obstacles": int(lmap.obstacles_xy_m.shape[0])}
            rows.append(row)
            print(f"{res:.1f} m cells, {label:22s}: A* p50 {row['astar_ms_p50']:7.1f} ms (max {row['astar_ms_max']:7.1f}),"
                  f" {path.expanded:6d} expanded, path {path.length_m:5.1f} m; wall memory {row['wall_memory_ms_p50']:5.1f} ms;"
                  f" local map {row['local_map_ms_p50']:5.1f} ms")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps({"machine": platform.platform(), "load_1min": os.getloadavg()[0],
                                   "repeats": args.repeats, "first_call_s": first_call_s, "rows": rows}, indent=2) + "\n")
    print(f"load average {os.getloadavg()[0]:.1f}; written {RESULTS}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
