"""``hcnav eval``: every paper scenario over several seeds, plus the ablation without X_cfeas; or
with ``--worlds DIR`` every scenario file in a folder (``hcnav worlds``), see ``eval_worlds.py``.

    hcnav eval [--seeds 3] [--scenarios a,b,...] [--ablation sim_validation,height_constrained]
               [--workers 2] [--out out/eval]
    hcnav eval --worlds DIR [--workers 2] [--limit K] [--out out/eval-worlds-<DIR name>]

Each run is ``hcnav run SCENARIO --inproc --seed N`` in its own process (``--workers`` at a time);
seed 0 is the nominal start, others perturb it. Runs are latency-faithful (the planners and the map
cost their compute budgets of simulated time, docs/run.md); ``--no-compute-delay`` runs plain
lockstep. The summary table (Markdown and JSON) gives per
scenario and planner variant: runs, successes, falls, collisions, time to goal (mean), minimum
ground and ceiling clearance (over the runs), and local/reactive solve times (p50 of the runs'
p50, max of their p99). Finished runs are reused (delete their folder to run again).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

PAPER_SCENARIOS = ("sim_validation", "maze_2d", "height_constrained", "multiple_arches", "obstructed_door", "slopes")
REPO = Path(__file__).resolve().parents[2]


def run_once(scenario: str, folder: Path, extra: list[str]) -> dict | None:
    """``hcnav run SCENARIO --inproc`` in its own process, writing to ``folder``; its result, or
    None when it wrote none (``folder/run.log`` says why). A folder with a result is reused."""
    result_path = folder / "result.json"
    if not result_path.exists():
        cmd = [sys.executable, "-m", "hcnav.run.main", scenario, "--inproc", "--out", str(folder), "--no-record",
               *extra]
        folder.mkdir(parents=True, exist_ok=True)
        with open(folder / "run.log", "w") as log:
            subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, check=False)
    return json.loads(result_path.read_text()) if result_path.exists() else None


def _run(scenario: str, seed: int, feasible: bool, out: Path, data_dir: str | None,
         compute_delay: bool = True) -> dict:
    folder = out / f"{scenario}-s{seed}{'' if feasible else '-nofs'}{'' if compute_delay else '-nodelay'}"
    extra = ["--seed", str(seed)] + ([] if compute_delay else ["--no-compute-delay"])
    extra += ([] if feasible else ["--no-feasible-set"]) + (["--data-dir", data_dir] if data_dir else [])
    result = run_once(scenario, folder, extra)
    if result is None:
        return {"scenario": scenario, "seed": seed, "use_feasible_set": feasible, "success": False,
                "outcome": "did not run (see run.log)", "falls": 0, "collisions": []}
    return result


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


def markdown(rows: list[dict]) -> str:
    cols = [("scenario", "scenario"), ("X_cfeas", "X_cfeas"), ("runs", "runs"), ("successes", "success"),
            ("falls", "falls"), ("collisions", "collisions"), ("time_to_goal_mean_s", "time to goal s"),
            ("min_ground_clearance_m", "min ground clearance m"), ("min_ceiling_clearance_m", "min ceiling clearance m"),
            ("local_solve_ms_p50", "local p50 ms"), ("local_solve_ms_p99", "local p99 ms"),
            ("reactive_solve_ms_p50", "reactive p50 ms"), ("reactive_solve_ms_p99", "reactive p99 ms"),
            ("outcomes", "outcomes")]
    lines = ["| " + " | ".join(h for _, h in cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(r[k]) for k, _ in cols) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hcnav eval", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=3, help="seeds per scenario (0..N-1)")
    parser.add_argument("--scenarios", default=",".join(PAPER_SCENARIOS))
    parser.add_argument("--ablation", default="sim_validation,height_constrained",
                        help="scenarios also run without X_cfeas ('' for none)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default=str(REPO / "out" / "eval"))
    parser.add_argument("--data-dir", default=None)
    parser.add_argument("--no-compute-delay", action="store_true",
                        help="plain lockstep: computing costs no simulated time (default: the compute budgets)")
    parser.add_argument("--worlds", default=None, metavar="DIR",
                        help="instead: every scenario file in DIR (e.g. from hcnav worlds), a table per world class")
    parser.add_argument("--limit", type=int, default=None, metavar="K", help="with --worlds: only the first K files")
    parser.add_argument("--seed", type=int, default=0, help="with --worlds: the run seed (0 = nominal start)")
    args = parser.parse_args(argv)
    if args.worlds is not None:
        from hcnav.run.eval_worlds import eval_worlds_main

        out = Path(args.out) if args.out != parser.get_default("out") else REPO / "out" / f"eval-worlds-{Path(args.worlds).name}"
        return eval_worlds_main(Path(args.worlds), out, args.workers, args.limit, args.seed, args.data_dir,
                                not args.no_compute_delay)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(s, seed, True) for s in args.scenarios.split(",") if s for seed in range(args.seeds)]
    jobs += [(s, seed, False) for s in args.ablation.split(",") if s for seed in range(args.seeds)]
    started = time.monotonic()
    results = []
    with ThreadPoolExecutor(max_workers=max(1, args.workers)) as pool:
        futures = [pool.submit(_run, s, seed, fs, out, args.data_dir, not args.no_compute_delay)
                   for s, seed, fs in jobs]
        for i, fut in enumerate(futures, 1):
            r = fut.result()
            results.append(r)
            print(f"[{i}/{len(jobs)}] {r['scenario']} seed {r['seed']}{'' if r['use_feasible_set'] else ' (no X_cfeas)'}: "
                  f"{r['outcome']} ({time.monotonic() - started:.0f} s)", flush=True)
    rows = summarize(results)
    (out / "summary.json").write_text(json.dumps({"rows": rows, "runs": results}, indent=1, default=float))
    (out / "summary.md").write_text(markdown(rows))
    print(markdown(rows))
    print(f"wrote {out / 'summary.md'} and {out / 'summary.json'}")
    return 0 if all(r["successes"] == r["runs"] for r in rows if r["X_cfeas"]) else 1


if __name__ == "__main__":
    sys.exit(main())
