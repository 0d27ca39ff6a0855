"""``hcnav eval``: every paper scenario over several seeds, plus the ablation without X_cfeas; or
with ``--worlds DIR`` every scenario file in a folder (``hcnav worlds``), see ``eval_worlds.py``.

    hcnav eval [--seeds 3] [--scenarios a,b,...] [--ablation sim_validation,height_constrained]
               [--workers 2] [--out out/eval] [--time-limit S] [--cluster ray://HOST:PORT|auto]
               [--robot biped|cassie]
    hcnav eval --worlds DIR [--workers 2] [--limit K] [--out out/eval-worlds-<DIR name>] [--cluster ...]
    hcnav eval [--worlds DIR] --report-only [--out DIR]

Each run is ``hcnav run SCENARIO --inproc --seed N`` in its own process (``--workers`` at a time,
here or on a Ray cluster: ``hcnav/run/batch.py``); seed 0 is the nominal start, others perturb it.
``--robot`` picks the simulated robot of every run (``robot_host.robots.ROBOTS``, biped by default).
A scenario is a paper scenario's name or a scenario file. Runs are latency-faithful (the planners
and the map cost their compute budgets of simulated time, docs/run.md); ``--no-compute-delay`` runs
plain lockstep. The summary table (Markdown and JSON) gives per
scenario and planner variant: runs, successes, falls, collisions, time to goal (mean), minimum
ground and ceiling clearance (over the runs), and local/reactive solve times (p50 of the runs'
p50, max of their p99). Beside it ``summary.png`` (success, time to goal and solve-time
distributions) and ``report.html`` (tables and figures in one self-contained file,
``hcnav/run/report.py``). A progress bar with an ETA goes to standard error. Finished runs are
reused (delete their folder to run again).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from hcnav.cli import fail
from hcnav.cluster import ClusterError, check_address
from hcnav.run.batch import Trial, run_trials
from robot_host.robots import ROBOTS

PAPER_SCENARIOS = ("sim_validation", "maze_2d", "height_constrained", "multiple_arches", "obstructed_door", "slopes")
REPO = Path(__file__).resolve().parents[2]


def trial_name(scenario: str, seed: int, feasible: bool, compute_delay: bool, robot: str = ROBOTS[0]) -> str:
    """The run's folder: ``height_constrained-s2``, ``-cassie`` with another robot than the default,
    ``-nofs`` without X_cfeas, ``-nodelay`` in plain lockstep."""
    stem = Path(scenario).stem if scenario.endswith(".toml") else scenario
    return (f"{stem}-s{seed}{'' if robot == ROBOTS[0] else '-' + robot}{'' if feasible else '-nofs'}"
            f"{'' if compute_delay else '-nodelay'}")


def paper_trials(scenarios: list[str], ablation: list[str], seeds: int, data_dir: str | None = None,
                 compute_delay: bool = True, time_limit_s: float | None = None,
                 robot: str = ROBOTS[0]) -> list[tuple[Trial, dict]]:
    """Every (scenario, seed) with X_cfeas, then the ablation's without: each trial and what it is."""
    out = []
    for feasible, names in ((True, scenarios), (False, ablation)):
        for scenario in names:
            for seed in range(seeds):
                args = ["--seed", str(seed)] + ([] if compute_delay else ["--no-compute-delay"])
                args += ([] if feasible else ["--no-feasible-set"]) + (["--data-dir", data_dir] if data_dir else [])
                args += ["--time-limit", f"{time_limit_s:g}"] if time_limit_s is not None else []
                args += ["--robot", robot] if robot != ROBOTS[0] else []
                out.append((Trial(trial_name(scenario, seed, feasible, compute_delay, robot), scenario, tuple(args)),
                            {"scenario": scenario, "seed": seed, "use_feasible_set": feasible}))
    return out


def did_not_run(what: dict) -> dict:
    """The result entry of a run that wrote no result."""
    return {**what, "success": False, "outcome": "did not run (see run.log)", "falls": 0, "collisions": []}


def summarize(results: list[dict]) -> list[dict]:
    rows = []
    keys = sorted({(r["scenario"], r["use_feasible_set"]) for r in results}, key=lambda k: (PAPER_SCENARIOS.index(k[0]) if k[0] in PAPER_SCENARIOS else 99, not k[1]))
    for scenario, feasible in keys:
        rs = [r for r in results if r["scenario"] == scenario and r["use_feasible_set"] == feasible]
        times = [r["time_to_goal_s"] for r in rs if r.get("time_to_goal_s") is not None]
        ground = [r["min_ground_clearance_m"] for r in rs if r.get("min_ground_clearance_m") is not None]
        ceiling = [r["min_ceiling_clearance_m"] for r in rs if r.get("min_ceiling_clearance_m") is not None]
        local = [r["planner_solve_time_ms"]["local"] for r in rs if r.get("planner_solve_time_ms", {}).get("local", {}).get("count")]
        react = [r["planner_solve_time_ms"]["reactive"] for r in rs if r.get("planner_solve_time_ms", {}).get("reactive", {}).get("count")]
        rows.append({
            "scenario": scenario, "X_cfeas": feasible, "runs": len(rs), "successes": sum(bool(r["success"]) for r in rs),
            "falls": sum(r.get("falls", 0) for r in rs), "collisions": sum(len(r.get("collisions", [])) for r in rs),
            "outcomes": sorted({r["outcome"] for r in rs}),
            "time_to_goal_mean_s": float(np.mean(times)) if times else None,
            "min_ground_clearance_m": min(ground) if ground else None,
            "min_ceiling_clearance_m": min(ceiling) if ceiling else None,
            "local_solve_ms_p50": float(np.median([s["p50"] for s in local])) if local else None,
            "local_solve_ms_p99": max(s["p99"] for s in local) if local else None,
            "reactive_solve_ms_p50": float(np.median([s["p50"] for s in react])) if react else None,
            "reactive_solve_ms_p99": max(s["p99"] for s in react) if react else None,
            "share_in_X_cfeas_min": min((r["share_commands_in_X_cfeas"] for r in rs if r.get("share_commands_in_X_cfeas") is not None), default=None),
        })
    return rows


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.2f}"
    if isinstance(v, list):
        return ", ".join(v)
    return str(v).replace("|", "/")  # a table cell


# (key in a summary row, column heading) of the summary table, Markdown and HTML
SUMMARY_COLUMNS = [
    ("scenario", "scenario"), ("X_cfeas", "X_cfeas"), ("runs", "runs"), ("successes", "success"),
    ("falls", "falls"), ("collisions", "collisions"), ("time_to_goal_mean_s", "time to goal s"),
    ("min_ground_clearance_m", "min ground clearance m"), ("min_ceiling_clearance_m", "min ceiling clearance m"),
    ("local_solve_ms_p50", "local p50 ms"), ("local_solve_ms_p99", "local p99 ms"),
    ("reactive_solve_ms_p50", "reactive p50 ms"), ("reactive_solve_ms_p99", "reactive p99 ms"),
    ("outcomes", "outcomes")]


def markdown_table(columns: list[tuple[str, str]], rows: list[dict]) -> list[str]:
    lines = ["| " + " | ".join(h for _, h in columns) + " |", "|" + "---|" * len(columns)]
    return lines + ["| " + " | ".join(_fmt(r[k]) for k, _ in columns) + " |" for r in rows]


def markdown(rows: list[dict]) -> str:
    return "\n".join(markdown_table(SUMMARY_COLUMNS, rows)) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hcnav eval", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=3, help="seeds per scenario (0..N-1)")
    parser.add_argument("--scenarios", default=",".join(PAPER_SCENARIOS),
                        help="comma-separated scenario names or files (default: the paper's)")
    parser.add_argument("--ablation", default="sim_validation,height_constrained",
                        help="scenarios also run without X_cfeas ('' for none)")
    parser.add_argument("--workers", type=int, default=2, help="runs at a time (on a cluster: its actors)")
    parser.add_argument("--out", default=str(REPO / "out" / "eval"))
    parser.add_argument("--data-dir", default=None,
                        help="closed-loop data folder of every run (default: the robot's own, as hcnav run)")
    parser.add_argument("--no-compute-delay", action="store_true",
                        help="plain lockstep: computing costs no simulated time (default: the compute budgets)")
    parser.add_argument("--time-limit", type=float, default=None, metavar="S",
                        help="every run's time limit in simulated seconds (default: each scenario's own)")
    parser.add_argument("--cluster", default=None, metavar="ADDRESS",
                        help="run on a Ray cluster: ray://HOST:PORT (a running cluster's client address) or auto "
                             "(a local Ray started by this command); default: local processes")
    parser.add_argument("--report-only", action="store_true",
                        help="run nothing: rebuild summary.png and report.html from --out's summary.json")
    parser.add_argument("--worlds", default=None, metavar="DIR",
                        help="instead: every scenario file in DIR (e.g. from hcnav worlds), a table per world class")
    parser.add_argument("--limit", type=int, default=None, metavar="K", help="with --worlds: only the first K files")
    parser.add_argument("--seed", type=int, default=0, help="with --worlds: the run seed (0 = nominal start)")
    parser.add_argument("--robot", choices=ROBOTS, default=ROBOTS[0], help="the simulated robot of every run (default biped)")
    args = parser.parse_args(argv)
    if args.workers < 1:
        parser.error("--workers must be >= 1")
    if args.time_limit is not None and not (math.isfinite(args.time_limit) and args.time_limit > 0):
        parser.error(f"--time-limit must be a positive number of seconds, got {args.time_limit!r}")
    try:
        check_address(args.cluster)
    except ClusterError as exc:
        parser.error(str(exc))
    if args.worlds is not None:
        from hcnav.run.eval_worlds import eval_worlds_main

        # a world's run folder is its name: another robot gets its own default folder
        suffix = "" if args.robot == ROBOTS[0] else f"-{args.robot}"
        out = (Path(args.out) if args.out != parser.get_default("out")
               else REPO / "out" / f"eval-worlds-{Path(args.worlds).name}{suffix}")
        if args.report_only:
            return report_only(out)
        return eval_worlds_main(Path(args.worlds), out, args.workers, args.limit, args.seed, args.data_dir,
                                not args.no_compute_delay, cluster=args.cluster, robot=args.robot)
    out = Path(args.out)
    if args.report_only:
        return report_only(out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = paper_trials([s for s in args.scenarios.split(",") if s], [s for s in args.ablation.split(",") if s],
                        args.seeds, args.data_dir, not args.no_compute_delay, args.time_limit, args.robot)
    if not jobs:
        parser.error("nothing to run: no scenarios")
    what = {t.name: w for t, w in jobs}

    def describe(trial: Trial, result: dict | None) -> str:
        w = what[trial.name]
        return (f"{w['scenario']} seed {w['seed']}{'' if w['use_feasible_set'] else ' (no X_cfeas)'}: "
                f"{result['outcome'] if result else 'did not run (see run.log)'}")

    print(f"hcnav eval: {len(jobs)} runs, {args.workers} at a time"
          f"{' on the Ray cluster ' + args.cluster if args.cluster else ''}, results in {out}", flush=True)
    try:
        done = run_trials([t for t, _ in jobs], out, args.workers, args.cluster, describe)
    except ClusterError as exc:
        return fail("eval", exc, 2)
    results = [{**(done[t.name] or did_not_run(w)), "run_dir": t.name} for t, w in jobs]
    rows = summarize(results)
    summary = {"rows": rows, "runs": results}
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
    (out / "summary.md").write_text(markdown(rows))
    from hcnav.run.report import write_report

    write_report(out, summary)
    print(markdown(rows))
    print(f"wrote {out / 'summary.md'}, {out / 'summary.json'}, {out / 'summary.png'} and {out / 'report.html'}")
    return 0 if all(r["successes"] == r["runs"] for r in rows if r["X_cfeas"]) else 1


def report_only(out: Path) -> int:
    """``--report-only``: summary.png and report.html again from ``out/summary.json``."""
    path = out / "summary.json"
    try:
        summary = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        return fail("eval", f"cannot read {path}: {exc}", 2)
    from hcnav.run.report import write_report

    try:
        write_report(out, summary)
    except ValueError as exc:
        return fail("eval", f"{path}: {exc}", 2)
    print(f"wrote {out / 'summary.png'} and {out / 'report.html'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
