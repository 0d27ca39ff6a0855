"""Benchmark of the planning host's solvers on saved planning problems.

    python benchmarks/bench_planners.py                       # default variants, every problem
    python benchmarks/bench_planners.py --stride 4 --variants ipopt,sqp_qrqp
    python benchmarks/bench_planners.py --generate            # re-record the crafted-map problems first
    python benchmarks/bench_planners.py --groups recorded --planners reactive --variants ipopt,sqp_qrqp

Two kinds of problem files in benchmarks/problems/ (format: docs/planners.md, "Recorded problems"):

- recorded runs (``run_<scenario>_s<seed>.json``, written by benchmarks/record_planner_problems.py
  from an in-process closed-loop run): the exact problems the planners solved, with the run's
  OcpConfig and X_cfeas (measured closed-loop data after the view cut);
- crafted maps (arch, maze, scattered; ``--generate``): an idealised loop (A* at 1 Hz, local planner
  at 1 Hz, reactive at 10 Hz, a robot that follows each reactive plan exactly) with the labelled
  test-fixture data; the planners rebuild each problem from the saved local map.

Each file is one time-ordered sequence solved in order, so warm starts chain as in the planning
node; the variants are interleaved (each problem solved by every variant in turn), so a shared
machine's load drifts over all of them alike and their times compare within one run. Per variant (``VARIANTS``), per group (crafted, recorded) and planner: solve-time p50 / p99 /
max, mean iterations, successes, which solver produced each plan (the SQP hands cold starts and
failures to IPOPT), the largest state difference to the first variant's plan of the same problem,
and the largest violation of each constraint family evaluated independently in numpy (collocation
defect, X_cfeas facets, obstacle l4 margin, ceiling). Also A* on a 20 m and a 100 m map. Times depend
on the machine's load (recorded); iteration counts do not. Results: benchmarks/results/planners.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from messages import CellClass
from messages.grid import grid_from_classes
from planning_host.astar import plan_path
from closed_loop_data import load_closed_loop_data
from planning_host.local_goal import local_goal
from planning_host.local_map import LocalMap, extract_local_map
from planning_host.ocp import OcpProblem, local_ocp_config, reactive_ocp_config
from planning_host.planners import (LocalPlanner, LocalPlannerConfig, Plan, ReactivePlanner, ReactivePlannerConfig,
                                    SolverFailed, fallback_plan, initial_condition)
from planning_host.trajopt import SolverOptions
from planning_host.vslip import VslipModel

sys.path.insert(0, str(Path(__file__).resolve().parent))
import record_planner_problems as rec  # noqa: E402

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


# label -> (local solver options, reactive solver options, warm start of the local planner, of
# the reactive planner, OcpConfig overrides). "ipopt" is the planners' default (local cold,
# reactive warm) and the reference every other variant's solutions are compared with. The SQP
# runs on the reactive planner only: on the local problem (N = 36) it ran for minutes per solve.
# fatrop stalls on the full problem (X_cfeas on); the ablation rows compare it with IPOPT where
# both converge.
_IPOPT = {"solver": "ipopt"}
_SQP = {"solver": "sqp", "qpsol": "qrqp", "qp_max_iter": 1000}
_FATROP = {"solver": "fatrop", "max_iter": 100}
_NO_CFEAS = {"use_cfeas": False}
_SQP_OSQP = {**_SQP, "qpsol": "osqp"}
_SQP_HPIPM = {**_SQP, "qpsol": "hpipm"}
_SQP_PIQP = {"solver": "sqp", "qpsol": "piqp", "hessian": "cost"}
_FATROP_LOOSE = {**_FATROP, "fatrop_options": (("tol", 1e-4),)}
VARIANTS = {
    "ipopt": (_IPOPT, _IPOPT, False, True, {}),
    # OSQP, HPIPM and qpOASES need convex QPs: the exact Lagrangian Hessian is indefinite (the
    # obstacles' quartic rows), so either CasADi's eigenvalue clipping or the cost's constant Hessian
    "sqp_osqp": (_IPOPT, _SQP_OSQP, False, True, {}),
    "sqp_osqp_eigen_clip": (_IPOPT, {**_SQP_OSQP, "convexify": "eigen-clip"}, False, True, {}),
    "sqp_osqp_cost_hessian": (_IPOPT, {**_SQP_OSQP, "hessian": "cost", "sqp_max_iter": 30}, False, True, {}),
    "sqp_qpoases_cost_hessian": (_IPOPT, {**_SQP, "qpsol": "qpoases", "hessian": "cost"}, False, True, {}),
    "sqp_qpoases_cost_hessian_facets": (_IPOPT, {**_SQP, "qpsol": "qpoases", "hessian": "cost"}, False, True,
                                        {"cfeas_form": "facets"}),
    "sqp_hpipm_cost_hessian": (_IPOPT, {**_SQP_HPIPM, "hessian": "cost", "layout": "stagewise"}, False, True, {}),
    "ipopt_adaptive_mu": (_IPOPT, {**_IPOPT, "ipopt_options": (("mu_strategy", "adaptive"),)}, False, True, {}),
    "ipopt_no_scaling": (_IPOPT, {**_IPOPT, "ipopt_options": (("nlp_scaling_method", "none"),)}, False, True, {}),
    "ipopt_local_warm": (_IPOPT, _IPOPT, True, True, {}),
    "ipopt_compiled": ({**_IPOPT, "compiled": True}, {**_IPOPT, "compiled": True}, False, True, {}),
    "ipopt_facets": (_IPOPT, _IPOPT, False, True, {"cfeas_form": "facets"}),
    "sqp_qrqp": (_IPOPT, _SQP, False, True, {}),
    "sqp_qrqp_qp100": (_IPOPT, {**_SQP, "qp_max_iter": 100}, False, True, {}),
    "sqp_qrqp_compiled": (_IPOPT, {**_SQP, "compiled": True}, False, True, {}),
    "sqp_qrqp_facets": (_IPOPT, _SQP, False, True, {"cfeas_form": "facets"}),
    # the SQP of planning_host/convex_sqp.py: the cost's Hessian, every QP convex, PIQP
    "sqp_piqp": (_IPOPT, _SQP_PIQP, False, True, {}),
    "sqp_piqp_facets": (_IPOPT, _SQP_PIQP, False, True, {"cfeas_form": "facets"}),
    # ... the local planner too, warm-started from its previous plan (its first solve by IPOPT)
    "sqp_piqp_local_warm": (_SQP_PIQP, _SQP_PIQP, True, True, {}),
    # the local planner warm-started by the SQP, its unsolvable QPs retried elastic (sqp_elastic_rho)
    "sqp_piqp_local_warm_elastic": ({**_SQP_PIQP, "sqp_elastic_rho": 1000.0},
                                    {**_SQP_PIQP, "sqp_elastic_rho": 1000.0}, True, True, {}),
    # the step tolerance before it became 1e-3 (SolverOptions.sqp_step_tol)
    "sqp_piqp_tol_1e-4": (_IPOPT, {**_SQP_PIQP, "sqp_step_tol": 1e-4}, False, True, {}),
    "fatrop": (_FATROP, _FATROP, False, False, {}),
    # fatrop's own tolerance at 1e-4: on the facet form it otherwise stalls at dual infeasibility
    # 1.5e-5 after converging (1 of 279 recorded reactive problems failed with it, 6 of 70 without)
    "fatrop_facets": (_FATROP_LOOSE, _FATROP_LOOSE, False, False, {"cfeas_form": "facets"}),
    "ipopt_no_cfeas": (_IPOPT, _IPOPT, False, False, _NO_CFEAS),
    "fatrop_no_cfeas": (_FATROP, _FATROP, False, False, _NO_CFEAS),
}
DEFAULT_VARIANTS = "ipopt,ipopt_local_warm,ipopt_facets,sqp_qrqp"


def _violations(plan: Plan, problem: OcpProblem, config, data, model: VslipModel) -> dict:
    """Largest violation of each constraint family, from an independent numpy evaluation."""
    dt = float(plan.t_s[1] - plan.t_s[0])
    xs, us, feet = plan.states, plan.inputs, plan.footholds_xy_m
    n = xs.shape[0] - 1
    defect = max(float(np.abs(xs[i + 1] - xs[i] - 0.5 * dt * (model.rhs(xs[i], us[i], feet[i])
                                                              + model.rhs(xs[i + 1], us[i + 1], feet[i]))).max())
                 for i in range(n))
    table = problem.obstacle_table(config)
    m = problem.obstacles_xy_m.shape[0]
    obs = 0.0
    t = plan.t_s[1:] - plan.t_s[0]
    for x_o, y_o, r0, g in table[:m]:
        r = r0 + g * t
        margin = ((xs[1:, 0] - x_o) / r) ** 4 + ((xs[1:, 1] - y_o) / r) ** 4
        obs = max(obs, float(1.0 - margin.min()))
    cfeas = 0.0
    if config.use_cfeas:
        p = model.gait_parameter(xs[1:])
        eq = data._hull_equations  # facets [normal, offset]: inside when normal . p + offset <= 0
        cfeas = max(0.0, float((p @ eq[:, :3].T + eq[:, 3]).max()))
    ceiling = 0.0
    if problem.ceiling_m is not None and config.height_constraint:
        ceiling = max(0.0, float(xs[n // 2:, 2].max() - problem.ceiling_m))
    return {"defect": defect, "obstacle": max(obs, 0.0), "cfeas": cfeas, "ceiling": ceiling,
            "slack_obs": plan.max_slack_obs, "slack_cfeas": plan.max_slack_cfeas}


def _problem_sets(stride: int) -> list[dict]:
    """Every saved problem file as a time-ordered list of (kind, planner key, stamp, solve)."""
    sets = []
    fixture = load_closed_loop_data(DATA)
    for path in sorted(PROBLEMS.glob("*.json")):
        doc = json.loads(path.read_text())
        if doc.get("format") == rec.FORMAT:
            loaded = rec.load(path)
            planners = [(p["kind"], p["config"], p["data"]) for p in loaded["planners"]]
            seq = [(kind, key, stamp, prob) for kind, key, stamp, prob in loaded["problems"]]
            sets.append({"name": path.stem, "source": "recorded run", "planners": planners, "problems": seq})
            continue
        # crafted maps (idealised loop, fixture data): the planners build each problem
        seq = []
        plans = [_plan_from(p) for p in doc["local_plans"]]
        problems = doc["problems"]
        for prob in problems:
            map_json = prob["local_map"] if prob["kind"] == "local" else problems[prob["local_map"]]["local_map"]
            seq.append((prob["kind"], 0 if prob["kind"] == "local" else 1, prob["stamp_s"],
                        (np.array(prob["x_init"]), _map_from(map_json),
                         np.array(prob["local_goal_xy_m"]) if prob["kind"] == "local" else plans[prob["local_plan"]])))
        sets.append({"name": path.stem, "source": "crafted map, fixture data",
                     "planners": [("local", None, fixture), ("reactive", None, fixture)], "problems": seq})
    for s in sets:  # every stride-th reactive problem (warm starts then span stride x 0.1 s)
        count = {"local": 0, "reactive": 0}
        kept = []
        for item in s["problems"]:
            count[item[0]] += 1
            if item[0] == "local" or (count["reactive"] - 1) % stride == 0:
                kept.append(item)
        s["problems"] = kept
    return sets


def _build(kind: str, config, data, options: SolverOptions, overrides: dict):
    if kind == "local":
        cfg = config if config is not None else local_ocp_config()
        return LocalPlanner(data, LocalPlannerConfig(ocp=dataclasses.replace(cfg, **overrides)), options)
    cfg = config if config is not None else reactive_ocp_config(n_obs_max=6)
    return ReactivePlanner(data, ReactivePlannerConfig(ocp=dataclasses.replace(cfg, **overrides)), options)


def _solve_one(planner, kind: str, stamp: float, payload, warm: bool):
    """One saved problem through ``planner``: (plan, problem); raises SolverFailed."""
    if isinstance(payload, OcpProblem):
        return planner._solve(payload, stamp, payload.x_final, 1.0, warm), payload
    x0, lm, third = payload
    return planner.plan(x0, third, lm, stamp, warm=warm), planner.last_problem


def run_variants(labels: list[str], stride: int = 1, groups: tuple[str, ...] = ("crafted", "recorded"),
                 kinds: tuple[str, ...] = ("local", "reactive")) -> dict:
    """Every variant on every saved problem, interleaved: each problem is solved by every variant
    in turn before the next problem, so a shared machine's load drifts over all variants alike
    (their timings compare within one run); each variant keeps its own warm-start chain."""
    sets = _problem_sets(stride)
    if not sets:
        raise SystemExit("no saved problems: run with --generate or benchmarks/record_planner_problems.py first")
    reference: dict = {}  # (set, index, use_cfeas) -> states of the first variant's plan that solved it
    out: dict = {}
    spec = {}
    for label in labels:
        opts_local, opts_reactive, warm_local, warm_reactive, overrides = VARIANTS[label]
        spec[label] = ({"local": SolverOptions(**opts_local), "reactive": SolverOptions(**opts_reactive)},
                       {"local": warm_local, "reactive": warm_reactive}, overrides)
        out[label] = {"local_options": opts_local, "reactive_options": opts_reactive, "warm_local": warm_local,
                      "warm_reactive": warm_reactive, "ocp_overrides": overrides}
    for group in groups:
        acc = {label: {k: {"times": [], "iters": [], "ok": 0, "n": 0, "diff": [], "viol": {}, "by_solver": {}}
                       for k in ("local", "reactive")} for label in labels}
        for s in sets:
            if (s["source"] == "recorded run") != (group == "recorded"):
                continue
            planners = {}
            for label in labels:
                options, _, overrides = spec[label]
                t_build = time.perf_counter()
                try:
                    planners[label] = [_build(kind, cfg, data, options[kind], overrides)
                                       for kind, cfg, data in s["planners"]]
                except RuntimeError as exc:  # CasADi refused the solver (e.g. HPIPM's structure detection)
                    out[label].setdefault("build_error", {})[s["name"]] = str(exc).strip().splitlines()[-1][:300]
                    print(f"{label:20s} {s['name']}: solver not built: {out[label]['build_error'][s['name']]}",
                          flush=True)
                    continue
                out[label].setdefault("build_s", {})[s["name"]] = time.perf_counter() - t_build
            for index, (kind, key, stamp, payload) in enumerate(s["problems"]):
                if kind not in kinds:
                    continue
                for label, built in planners.items():
                    _, warm, overrides = spec[label]
                    planner, a = built[key], acc[label][kind]
                    a["n"] += 1
                    t0 = time.perf_counter()
                    try:
                        plan, problem = _solve_one(planner, kind, stamp, payload, warm[kind])
                    except SolverFailed:
                        a["times"].append(time.perf_counter() - t0)
                        continue
                    a["ok"] += 1
                    a["times"].append(plan.solve_time_s)
                    a["iters"].append(plan.iterations)
                    a["by_solver"][plan.solver] = a["by_solver"].get(plan.solver, 0) + 1
                    ref_key = (s["name"], index, overrides.get("use_cfeas", True))
                    if ref_key not in reference:
                        reference[ref_key] = plan.states
                    else:
                        a["diff"].append(float(np.abs(plan.states - reference[ref_key]).max()))
                    for name, v in _violations(plan, problem, planner.ocp, planner.data, planner.model).items():
                        a["viol"][name] = max(a["viol"].get(name, 0.0), v)
        for label in labels:
            for kind, a in acc[label].items():
                if not a["n"]:
                    continue
                st = _stats(a["times"], a["ok"], a["n"], a["iters"])
                st["max_state_diff_to_reference"] = max(a["diff"]) if a["diff"] else None
                st["solutions_differing_by_1mm"] = int(np.sum(np.array(a["diff"]) > 1e-3)) if a["diff"] else 0
                st["max_violation"] = a["viol"]
                st["solved_by"] = a["by_solver"]
                out[label][f"{group}_{kind}"] = st
                diff = st["max_state_diff_to_reference"]
                print(f"{label:20s} {group:8s} {kind:8s} ok {st['success']:3d}/{st['n']:3d}  p50 {st['p50_ms']:7.1f}  "
                      f"p99 {st['p99_ms']:7.1f}  max {st['max_ms']:7.1f} ms  iters {st['mean_iterations']:5.1f}  "
                      f"diff {'-' if diff is None else f'{diff:.1e}'}  defect {a['viol'].get('defect', 0):.0e} "
                      f"cfeas {a['viol'].get('cfeas', 0):.0e} obs {a['viol'].get('obstacle', 0):.0e} "
                      f"ceil {a['viol'].get('ceiling', 0):.0e}  {a['by_solver']}", flush=True)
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


def _choice(text: str, allowed: tuple[str, ...]) -> tuple[str, ...]:
    picked = tuple(v for v in text.split(",") if v)
    if not picked or any(v not in allowed for v in picked):
        raise SystemExit(f"expected a comma-separated subset of {', '.join(allowed)}, got {text!r}")
    return picked


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--generate", action="store_true", help="re-record the saved problems first")
    ap.add_argument("--variants", default=DEFAULT_VARIANTS,
                    help=f"comma-separated, from: {', '.join(VARIANTS)} (first = reference)")
    ap.add_argument("--out", default=str(RESULTS), help="results JSON (default benchmarks/results/planners.json)")
    ap.add_argument("--groups", default="crafted,recorded", help="problem groups: crafted, recorded")
    ap.add_argument("--planners", default="local,reactive", help="which planners' problems: local, reactive")
    ap.add_argument("--stride", type=int, default=1, help="solve every k-th reactive problem (k <= 4)")
    args = ap.parse_args(argv)
    if not 1 <= args.stride <= 4:
        raise SystemExit(f"--stride must be 1..4 (warm starts span at most 0.4 s), got {args.stride}")
    labels = args.variants.split(",")
    unknown = [v for v in labels if v not in VARIANTS]
    if unknown:
        raise SystemExit(f"unknown variants {unknown}; known: {', '.join(VARIANTS)}")
    if args.generate:
        generate()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    results = {"machine": {"python": sys.version.split()[0], "platform": platform.platform(),
                           "cpu_count": os.cpu_count(), "load_avg_1min_at_start": load},
               "closed_loop_data": str(DATA.relative_to(ROOT.parent)) + " (TEST FIXTURE, not measured)",
               "targets_ms": {"reactive_p99": 5.0, "local_p99": 50.0},
               "reactive_stride": args.stride, "astar": run_astar(),
               "variants": run_variants(labels, args.stride, _choice(args.groups, ("crafted", "recorded")),
                                        _choice(args.planners, ("local", "reactive")))}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {out} (1-min load average at start {load:.2f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
