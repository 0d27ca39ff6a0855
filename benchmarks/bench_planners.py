"""Benchmark of the planning host's solvers on a fixed set of saved planning problems.

    python benchmarks/bench_planners.py               # solve the saved problems, write results
    python benchmarks/bench_planners.py --generate    # (re)record the problems first

Problems (benchmarks/problems/*.json) are recorded from an idealised closed loop on three
crafted maps: A* at 1 Hz, local planner at 1 Hz, reactive planner at 10 Hz, and a robot that
follows each reactive plan exactly. Each file is one time-ordered sequence (a reactive problem
refers to the local plan and local map current at its time), so a warm start means re-solving
the sequence with each planner warm-started from its previous solution; cold means the paper's
linear-interpolation guess every time.

Measured: local and reactive solve times (p50, p99, max), iterations and success rates for IPOPT
(cold, warm) and fatrop on the full problem, and for both solvers on the ablation problem without
X_cfeas (where fatrop converges); A* on a 20 m and a 100 m map. Times depend on the machine's load,
which is recorded; iteration counts do not. Results: benchmarks/results/planners.json.
Closed-loop data: no measured file exists yet, so the labelled test fixture is used.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from planning_host.astar import plan_path
from closed_loop_data import load_closed_loop_data
from planning_host.grid import CellClass, grid_from_classes
from planning_host.local_goal import local_goal
from planning_host.local_map import LocalMap, extract_local_map
from planning_host.ocp import local_ocp_config, reactive_ocp_config
from planning_host.planners import (LocalPlanner, LocalPlannerConfig, Plan, ReactivePlanner, ReactivePlannerConfig,
                                    SolverFailed, fallback_plan, initial_condition)
from planning_host.trajopt import SolverOptions

ROOT = Path(__file__).resolve().parent
PROBLEMS = ROOT / "problems"
RESULTS = ROOT / "results" / "planners.json"
DATA = ROOT.parent / "tests" / "planning_host" / "fixtures" / "closed_loop_test_fixture.json"


# ---- problem recording -----------------------------------------------------------------------
def _maps() -> dict[str, tuple[object, np.ndarray, np.ndarray]]:
    """name -> (grid, start, goal). Gaps are >= 1.5 m: the planners keep 0.8 m from cell centres."""
    free, obs, hc = CellClass.FREE, CellClass.OBSTACLE, CellClass.HEIGHT_CONSTRAINED
    maps = {}
    cls = np.full((16, 30), free, dtype=np.uint8)
    h = np.full(cls.shape, np.inf, dtype=np.float32)
    cls[6:10, 6] = obs                    # a box ahead
    cls[:, 16:19] = obs                   # a wall with an arch
    cls[6:10, 16:19] = hc
    h[6:10, 16:19] = 0.8
    cls[3, 24] = obs                      # an obstacle beyond the arch
    h[cls == obs] = 0.0
    maps["arch"] = (grid_from_classes(cls, admissible_height_m=h, origin_xy_m=(-1.0, -4.0)),
                    np.array([0.0, 0.0]), np.array([13.0, 0.0]))
    cls = np.full((20, 24), free, dtype=np.uint8)
    cls[0:12, 7] = obs                    # maze: alternating walls
    cls[8:20, 15] = obs
    maps["maze"] = (grid_from_classes(cls, origin_xy_m=(-1.0, -5.0)), np.array([0.0, -3.0]), np.array([10.0, 3.0]))
    rng = np.random.default_rng(3)
    cls = np.full((20, 24), free, dtype=np.uint8)
    for r, c in rng.integers([2, 4], [18, 20], size=(6, 2)):
        cls[r, c] = obs
    cls[8:12, 0:3] = free
    maps["scattered"] = (grid_from_classes(cls, origin_xy_m=(-1.0, -5.0)), np.array([0.0, 0.0]), np.array([10.0, 0.5]))
    return maps


def _r(a: np.ndarray) -> list:
    return np.round(np.asarray(a, dtype=np.float64), 6).tolist()


def _map_json(lm: LocalMap) -> dict:
    return {"obstacles_xy_m": _r(lm.obstacles_xy_m), "r_obs_m": lm.r_obs_m, "h_min_m": lm.h_min_m,
            "height_constrained": lm.height_constrained, "box_corners_xy_m": _r(lm.box_corners_xy_m),
            "stamp_s": lm.stamp_s}


def _map_from(d: dict) -> LocalMap:
    return LocalMap(np.array(d["obstacles_xy_m"]).reshape(-1, 2), d["r_obs_m"], d["h_min_m"],
                    d["height_constrained"], np.array(d["box_corners_xy_m"]), d["stamp_s"])


def _plan_json(p: Plan) -> dict:
    return {"stamp_s": p.stamp_s, "t_s": _r(p.t_s), "states": _r(p.states), "inputs": _r(p.inputs),
            "footholds_xy_m": _r(p.footholds_xy_m), "target": _r(p.target), "h_min_m": p.h_min_m}


def _plan_from(d: dict) -> Plan:
    return Plan(d["stamp_s"], np.array(d["t_s"]), np.array(d["states"]), np.array(d["inputs"]),
                np.array(d["footholds_xy_m"]), np.array(d["target"]), d["h_min_m"], 0.0, 0, "recorded")


def generate(duration_s: float = 20.0) -> None:
    data = load_closed_loop_data(DATA)
    PROBLEMS.mkdir(parents=True, exist_ok=True)
    for name, (grid, start, goal) in _maps().items():
        lp, rp = LocalPlanner(data), ReactivePlanner(data)
        xy, yaw, t = start.copy(), 0.0, 0.0
        last_r: Plan | None = None
        local: Plan | None = None
        seq: list[dict] = []
        plans: list[dict] = []  # local plans the reactive problems refer to
        for it in range(int(duration_s * 10)):
            if it % 10 == 0:
                path = plan_path(grid, xy, goal)
                lg = local_goal(path.waypoints_xy_m, xy)
                lm = extract_local_map(grid, xy, lg, yaw)
                x0 = initial_condition(xy, yaw, last_r, t)
                local_index = len(seq)  # reactive problems reuse this entry's local map
                seq.append({"kind": "local", "stamp_s": t, "x_init": _r(x0), "local_goal_xy_m": _r(lg),
                            "local_map": _map_json(lm)})
                try:
                    local = lp.plan(x0, lg, lm, t)
                    plans.append(_plan_json(local))
                except SolverFailed:
                    pass
            x0 = initial_condition(xy, yaw, last_r, t)
            seq.append({"kind": "reactive", "stamp_s": t, "x_init": _r(x0), "local_plan": len(plans) - 1,
                        "local_map": local_index})
            try:
                r = rp.plan(x0, local, lm, t)
            except SolverFailed:
                r = fallback_plan(last_r if last_r is not None else local, t)
            last_r = r
            t = round(t + 0.1, 9)
            s = r.state_at(t)
            xy, yaw = s[:2], float(s[3])
            if np.hypot(*(xy - goal)) < 0.3:
                break
        out = PROBLEMS / f"{name}.json"
        out.write_text(json.dumps({"map": name, "closed_loop_data": DATA.name, "local_plans": plans,
                                   "problems": seq}) + "\n")
        print(f"recorded {len(seq)} problems on '{name}' ending at {np.round(xy, 2).tolist()} after {t:.1f} s")


# ---- measurement -----------------------------------------------------------------------------
def _stats(times: list[float], ok: int, total: int, iters: list[int]) -> dict:
    arr = np.array(times) * 1e3 if times else np.array([math.nan])
    return {"n": total, "success": ok, "p50_ms": float(np.percentile(arr, 50)), "p99_ms": float(np.percentile(arr, 99)),
            "max_ms": float(arr.max()), "mean_iterations": float(np.mean(iters)) if iters else math.nan}


# (label, solver, warm start, X_cfeas on). fatrop stalls on the full problem (X_cfeas on), so
# its warm run there is skipped; the ablation problem (X_cfeas off) compares the two solvers
# where both converge.
RUNS = (("ipopt_cold", "ipopt", False, True), ("ipopt_warm", "ipopt", True, True),
        ("fatrop_cold", "fatrop", False, True),
        ("ipopt_cold_no_cfeas", "ipopt", False, False), ("fatrop_cold_no_cfeas", "fatrop", False, False),
        ("fatrop_warm_no_cfeas", "fatrop", True, False))


def _planners(data, solver: str, use_cfeas: bool) -> tuple[LocalPlanner, ReactivePlanner]:
    options = SolverOptions(solver=solver, max_iter=100 if solver == "fatrop" else 300)
    local_cfg = LocalPlannerConfig(ocp=local_ocp_config(use_cfeas=use_cfeas))
    reactive_cfg = ReactivePlannerConfig(ocp=reactive_ocp_config(n_obs_max=6, use_cfeas=use_cfeas))
    return LocalPlanner(data, local_cfg, options), ReactivePlanner(data, reactive_cfg, options)


def run_solvers(solvers: list[str], stride: int = 1) -> dict:
    data = load_closed_loop_data(DATA)
    files = [json.loads(p.read_text()) for p in sorted(PROBLEMS.glob("*.json"))]
    if not files:
        raise SystemExit("no saved problems: run with --generate first")
    out: dict = {}
    for key, solver, warm, use_cfeas in RUNS:
        if solver not in solvers:
            continue
        times = {"local": [], "reactive": []}
        iters = {"local": [], "reactive": []}
        ok = {"local": 0, "reactive": 0}
        total = {"local": 0, "reactive": 0}
        lp, rp = _planners(data, solver, use_cfeas)
        for f in files:
            lp.reset()
            rp.reset()
            seq, plans = f["problems"], [_plan_from(p) for p in f["local_plans"]]
            n_reactive = 0
            for prob in seq:
                kind = prob["kind"]
                if kind == "reactive":
                    n_reactive += 1
                    if (n_reactive - 1) % stride:
                        continue
                total[kind] += 1
                map_json = prob["local_map"] if kind == "local" else seq[prob["local_map"]]["local_map"]
                x0, lm, stamp = np.array(prob["x_init"]), _map_from(map_json), prob["stamp_s"]
                t0 = time.perf_counter()
                try:
                    if kind == "local":
                        plan = lp.plan(x0, np.array(prob["local_goal_xy_m"]), lm, stamp, warm=warm)
                    else:
                        plan = rp.plan(x0, plans[prob["local_plan"]], lm, stamp, warm=warm)
                except SolverFailed:
                    (lp if kind == "local" else rp).reset()
                    times[kind].append(time.perf_counter() - t0)
                    continue
                ok[kind] += 1
                times[kind].append(plan.solve_time_s)
                iters[kind].append(plan.iterations)
        out[key] = {k: _stats(times[k], ok[k], total[k], iters[k]) for k in ("local", "reactive")}
        for k in ("local", "reactive"):
            st = out[key][k]
            print(f"{key:21s} {k:8s} ok {st['success']:3d}/{st['n']:3d}  p50 {st['p50_ms']:7.1f} ms  "
                  f"p99 {st['p99_ms']:7.1f} ms  max {st['max_ms']:7.1f} ms  iters {st['mean_iterations']:.1f}")
    return out


def run_astar() -> dict:
    out = {}
    for size_m in (20, 100):
        n = int(size_m / 0.5)
        rng = np.random.default_rng(11)
        cls = np.where(rng.random((n, n)) < 0.2, CellClass.OBSTACLE, CellClass.FREE).astype(np.uint8)
        cls[:2, :2] = CellClass.FREE
        cls[-2:, -2:] = CellClass.FREE
        grid = grid_from_classes(cls)
        times = []
        for _ in range(5):
            t0 = time.perf_counter()
            path = plan_path(grid, np.array([0.25, 0.25]), np.array([size_m - 0.25, size_m - 0.25]))
            times.append(time.perf_counter() - t0)
        out[f"{size_m}m"] = {"cells": n * n, "p50_ms": float(np.median(times) * 1e3), "max_ms": float(max(times) * 1e3),
                             "expanded": path.expanded, "length_m": path.length_m}
        print(f"A* {size_m:3d} m map ({n}x{n}, 20% obstacles): p50 {out[f'{size_m}m']['p50_ms']:.1f} ms, "
              f"max {out[f'{size_m}m']['max_ms']:.1f} ms, {path.expanded} cells expanded")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--generate", action="store_true", help="re-record the saved problems first")
    ap.add_argument("--solvers", default="ipopt,fatrop", help="comma-separated: ipopt, fatrop")
    ap.add_argument("--stride", type=int, default=1, help="solve every k-th reactive problem (k <= 4)")
    args = ap.parse_args(argv)
    if not 1 <= args.stride <= 4:
        raise SystemExit(f"--stride must be 1..4 (warm starts span at most 0.4 s), got {args.stride}")
    if args.generate:
        generate()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    results = {"machine": {"python": sys.version.split()[0], "platform": platform.platform(),
                           "cpu_count": os.cpu_count(), "load_avg_1min_at_start": load},
               "closed_loop_data": str(DATA.relative_to(ROOT.parent)) + " (TEST FIXTURE, not measured)",
               "targets_ms": {"reactive_p99": 20.0, "local_p99": 250.0},
               "reactive_stride": args.stride, "astar": run_astar(),
               "solvers": run_solvers(args.solvers.split(","), args.stride)}
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {RESULTS.relative_to(ROOT.parent)} (1-min load average at start {load:.2f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
