"""Record the planners' optimal-control problems from an in-process closed-loop run.

    python benchmarks/record_planner_problems.py height_constrained            # seed 0, whole run
    python benchmarks/record_planner_problems.py obstructed_door --seed 1 --max-sim-s 20
    python benchmarks/record_planner_problems.py height_constrained --robot cassie   # run_height_constrained_s0_cassie.json

Runs the scenario as ``hcnav run SCENARIO --inproc`` does (the same host nodes and parameters,
lockstep on the simulated clock, so the recording is reproducible: the same scenario, seed and
code give the same file) and writes every problem the local and reactive planners solve, in
solve order, to ``benchmarks/problems/run_<scenario>_s<seed>.json``. A problem is what the
trajectory optimizer receives (:class:`planning_host.ocp.OcpProblem`: x_init, the first foothold,
x_final, the obstacle rows and the ceiling) with its time, so replaying a file re-solves exactly
the run's problems and its warm-start chain; the planners' own configuration (``OcpConfig``) and
closed-loop data (X_cfeas after the view cut) are stored with it. The file format is described in
docs/planners.md ("Recorded problems").
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent
PROBLEMS = ROOT / "problems"
FORMAT = "hcnav.planner_problems/2"


def _r(a) -> list:
    return np.round(np.asarray(a, dtype=np.float64), 9).tolist()


def problem_json(problem) -> dict:
    return {"x_init": _r(problem.x_init), "foothold_init_xy": _r(problem.foothold_init_xy),
            "x_final": _r(problem.x_final), "obstacles_xy_m": _r(problem.obstacles_xy_m),
            "r_obs_m": _r(problem.r_obs_m), "ceiling_m": problem.ceiling_m,
            "r_growth_mps": _r(problem.r_growth_mps)}


def problem_from(d: dict):
    from planning_host.ocp import OcpProblem

    return OcpProblem(np.array(d["x_init"]), np.array(d["foothold_init_xy"]), np.array(d["x_final"]),
                      np.array(d["obstacles_xy_m"]).reshape(-1, 2), np.array(d["r_obs_m"]), d["ceiling_m"],
                      np.array(d["r_growth_mps"]) if "r_growth_mps" in d else None)  # older files: none


def config_json(config) -> dict:
    out = dataclasses.asdict(config)
    out["weights"] = dataclasses.asdict(config.weights)
    return out


def config_from(d: dict):
    from planning_host.ocp import OcpConfig, OcpWeights

    return OcpConfig(**{**d, "weights": OcpWeights(**d["weights"])})


def load(path: Path) -> dict:
    """A recorded file: ``configs``/``data`` parsed, ``problems`` as (kind, planner, stamp, OcpProblem)."""
    from closed_loop_data import parse_closed_loop_data

    doc = json.loads(Path(path).read_text())
    if doc.get("format") != FORMAT:
        raise ValueError(f"{path}: not a {FORMAT} file (format {doc.get('format')!r})")
    planners = [{"kind": p["kind"], "config": config_from(p["config"]), "data": parse_closed_loop_data(p["data"])}
                for p in doc["planners"]]
    problems = [(planners[q["planner"]]["kind"], q["planner"], float(q["stamp_s"]), problem_from(q["problem"]))
                for q in doc["problems"]]
    return {"scenario": doc["scenario"], "seed": doc["seed"], "planners": planners, "problems": problems}


def record(scenario_name: str, seed: int, max_sim_s: float | None, out: Path, robot: str = "biped") -> Path:
    from hcnav.run.runner import RunOptions, run_inproc
    from hcnav.run.supervisor import Supervisor
    from planning_host import planners as pl
    from robot_host.robot_node import resolve_scenario

    scenario = resolve_scenario(scenario_name)
    planner_ids: dict[int, int] = {}
    planners: list[dict] = []
    problems: list[dict] = []
    original = pl._Planner._solve

    def recording_solve(self, problem, stamp_s, target, h_min_m, warm):
        key = id(self)
        if key not in planner_ids:
            planner_ids[key] = len(planners)
            planners.append({"kind": "local" if isinstance(self, pl.LocalPlanner) else "reactive",
                             "config": config_json(self.ocp), "data": self.data.to_json_dict(),
                             "warm_start": self.warm_start})
        problems.append({"planner": planner_ids[key], "stamp_s": round(float(stamp_s), 9),
                         "problem": problem_json(problem)})
        return original(self, problem, stamp_s, target, h_min_m, warm)

    time_limit = scenario.time_limit_s if max_sim_s is None else min(max_sim_s, scenario.time_limit_s)
    sup = Supervisor(scenario.goal_xy_m, time_limit)
    pl._Planner._solve = recording_solve
    try:
        with tempfile.TemporaryDirectory() as tmp:
            opts = RunOptions(scenario=scenario_name, out=Path(tmp), inproc=True, seed=seed, record=False,
                              robot=robot)
            run_inproc(opts, scenario, sup)
    finally:
        pl._Planner._solve = original
    doc = {"format": FORMAT, "scenario": scenario.name, "seed": seed, "robot": robot, "outcome": sup.outcome,
           "planners": planners, "problems": problems}
    out.write_text(json.dumps(doc, separators=(",", ":")) + "\n")
    n_local = sum(1 for q in problems if planners[q["planner"]]["kind"] == "local")
    print(f"recorded {n_local} local and {len(problems) - n_local} reactive problems from {scenario.name} "
          f"seed {seed} ({sup.outcome}) -> {out}")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-sim-s", type=float, default=None, help="stop the run after S simulated seconds")
    ap.add_argument("--robot", default="biped", choices=("biped", "cassie"),
                    help="the simulated robot (its planning body and closed-loop data, as hcnav run --robot)")
    ap.add_argument("--out", default=None,
                    help="default benchmarks/problems/run_<scenario>_s<seed>[_<robot>].json (no suffix for the biped)")
    args = ap.parse_args(argv)
    if args.max_sim_s is not None and not args.max_sim_s > 0:
        print("--max-sim-s must be positive", file=sys.stderr)
        return 2
    suffix = "" if args.robot == "biped" else f"_{args.robot}"
    out = Path(args.out) if args.out else PROBLEMS / f"run_{args.scenario}_s{args.seed}{suffix}.json"
    record(args.scenario, args.seed, args.max_sim_s, out, args.robot)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
