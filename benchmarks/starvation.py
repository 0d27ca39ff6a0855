"""Starvation: a CPU hog on one of the machine's cores while the robot walks, over Zenoh at real time.

    .venv/bin/python benchmarks/starvation.py [--core 1] [--scenario scenarios/test/corridor.toml]
                                              [--hog-at 9] [--hog-s 20] [--no-baseline]

Runs ``hcnav run SCENARIO --rtf 1.0 --fault hog:CORE@T+D`` (three host processes on loopback; the
hog is one busy interpreter pinned to CORE with ``os.sched_setaffinity``, at the run's priority),
after a baseline run without the hog. For each run it records the outcome, falls, collisions, the
achieved real-time factor, the robot loop's deadline misses (over the run and, with the hog, over
the hog's window), command ages, and how the robot answered the hog (``fault_response``):
``kept_going``, ``stop_and_go`` or ``stopped`` and who stopped it (the robot's watchdog or the
planner), with the metres walked meanwhile.

Either answer is acceptable; a fall or a collision is not (exit 1). It is a benchmark, not a test:
which answer comes, and how many deadlines are missed, depends on what else the machine is doing,
so the figures are measurements to compare, not a pass mark.

Writes ``benchmarks/results/starvation.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results"


def _loadavg() -> list[float]:
    return [round(float(x), 2) for x in Path("/proc/loadavg").read_text().split()[:3]]


def run_once(scenario: str, port_base: int, faults: list[str], out: Path) -> dict:
    args = [sys.executable, "-m", "hcnav.run.main", scenario, "--rtf", "1.0", "--port-base", str(port_base),
            "--out", str(out), "--no-record"]
    for spec in faults:
        args += ["--fault", spec]
    load_before = _loadavg()
    started = time.monotonic()
    proc = subprocess.run(args, capture_output=True, text=True, timeout=900, cwd=REPO)
    path = out / "result.json"
    if not path.exists():
        raise RuntimeError(f"hcnav run wrote no result: {proc.stdout[-1500:]}{proc.stderr[-1500:]}")
    r = json.loads(path.read_text())
    return {"faults": faults, "outcome": r["outcome"], "success": r["success"], "falls": r["falls"],
            "collisions": r["collisions"], "time_to_goal_s": r["time_to_goal_s"],
            "min_ground_clearance_m": r["min_ground_clearance_m"], "real_time_factor": r["real_time_factor"],
            "robot_loop": r["robot_loop"], "command_age_s": r["command_age_s"],
            "message_rates_hz": {k: round(v, 2) for k, v in r["message_rates_hz"].items()
                                 if k in ("control/cmd", "state/odom", "map/grid", "sensors/depth")},
            "watchdog_events": sum(e["kind"] == "watchdog" for e in r["events"]),
            "fault_response": r["fault_response"], "wall_s": round(time.monotonic() - started, 1),
            "loadavg_before": load_before}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--core", type=int, default=1, help="CPU core the hog is pinned to (default 1)")
    parser.add_argument("--scenario", default=str(REPO / "scenarios" / "test" / "corridor.toml"))
    parser.add_argument("--hog-at", type=float, default=9.0, help="simulation time the hog starts (s)")
    parser.add_argument("--hog-s", type=float, default=20.0, help="how long the hog runs (s)")
    parser.add_argument("--no-baseline", action="store_true", help="skip the run without the hog")
    args = parser.parse_args(argv)
    cores = sorted(os.sched_getaffinity(0))
    if args.core not in cores:
        parser.error(f"--core {args.core}: this process may use cores {cores}")
    if not (args.hog_at >= 0 and args.hog_s > 0):
        parser.error("--hog-at must be >= 0 and --hog-s > 0")
    port_base = random.Random().randrange(20000, 30000)  # own loopback ports, below the ephemeral range
    runs = {}
    with tempfile.TemporaryDirectory(prefix="hcnav-starvation-") as tmp:
        plan = [] if args.no_baseline else [("baseline", [])]
        plan.append(("hog", [f"hog:{args.core}@{args.hog_at}+{args.hog_s}"]))
        for name, faults in plan:
            print(f"{name}: hcnav run {Path(args.scenario).name} --rtf 1.0 {' '.join(faults)}", flush=True)
            runs[name] = run_once(args.scenario, port_base, faults, Path(tmp) / name)
            port_base += 10
            r = runs[name]
            loop = r["robot_loop"]
            print(f"  {r['outcome']}, falls {r['falls']}, collisions {len(r['collisions'])}, rtf "
                  f"{r['real_time_factor']:.2f}, deadline misses {loop['deadline_misses']} of {loop['ticks']} ticks "
                  f"({100 * (loop['deadline_miss_share'] or 0):.2f} %), watchdog events {r['watchdog_events']}, "
                  f"{r['wall_s']} s wall", flush=True)
            for row in r["fault_response"]:
                if row["action"] == "hog":
                    share = row["deadline_miss_share"]
                    print(f"  during the hog ({row['window_s']:.1f} s on core {row['core']}): {row['answer']}, walked "
                          f"{row['walked_m']:.2f} m, deadline misses {row['deadline_misses']} "
                          f"({'n/a' if share is None else f'{100 * share:.2f} %'}), "
                          f"watchdog events {row['watchdog_events']}", flush=True)
    result = {"benchmark": "starvation", "scenario": Path(args.scenario).name, "core": args.core,
              "cores": cores, "hog_at_s": args.hog_at, "hog_s": args.hog_s,
              "machine_note": "2 cores shared with other work; loadavg_before gives the load each run met",
              "runs": runs}
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "starvation.json").write_text(json.dumps(result, indent=1))
    print(f"wrote {RESULTS / 'starvation.json'}")
    unsafe = any(r["falls"] or r["collisions"] for r in runs.values())
    return 1 if unsafe else 0


if __name__ == "__main__":
    raise SystemExit(main())
