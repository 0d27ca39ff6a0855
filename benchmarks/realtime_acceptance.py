"""Real time: the three hosts over Zenoh at --rtf 1.0, scenario by scenario and seed by seed,
against the real-time bars.

    .venv/bin/python benchmarks/realtime_acceptance.py [--scenarios height_constrained,multiple_arches,obstructed_door]
                                                       [--seeds 5] [--rtf 1.0] [--out out/realtime]
    .venv/bin/python benchmarks/realtime_acceptance.py --report-only [--out out/realtime]

Each run is ``hcnav run S --rtf R --seed N --out OUT/S_N --no-record`` (three processes on
loopback), one after the other (a run needs the whole machine: quote runs made with nothing else
running); a run whose ``result.json`` exists is reused (delete its folder to run it again). From
the runs' ``result.json`` it writes ``benchmarks/results/realtime_acceptance.json`` (every run's
figures and the bars) and ``.md`` (the table), and prints which bars hold:

- the goal reached, no fall, no collision, minimum ground clearance >= 0.08 m;
- real-time factor >= 0.98 (``real_time_factor``: the pace the simulation kept while it ran);
- 2 kHz deadline misses <= 0.1 % of ticks (``robot_loop.deadline_miss_share``);
- reactive commands at 10 Hz (``message_rates_hz["control/cmd"]`` >= 9.9);
- depth-to-command latency p50 <= 0.3 s.

Exit 0 when every run holds every bar, 1 otherwise, 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
RESULTS = REPO / "benchmarks" / "results"
SCENARIOS = ("height_constrained", "multiple_arches", "obstructed_door")

# (name, what it reads from result.json, the bar it must hold)
BARS = (
    ("goal reached", lambda r: r["success"], lambda v: bool(v)),
    ("no fall", lambda r: r["falls"], lambda v: v == 0),
    ("no collision", lambda r: len(r["collisions"]), lambda v: v == 0),
    ("ground clearance >= 0.08 m", lambda r: r["min_ground_clearance_m"], lambda v: v is not None and v >= 0.08),
    ("real-time factor >= 0.98", lambda r: r["real_time_factor"], lambda v: v is not None and v >= 0.98),
    ("2 kHz misses <= 0.1 %", lambda r: r["robot_loop"]["deadline_miss_share"], lambda v: v is not None and v <= 0.001),
    ("commands at 10 Hz", lambda r: r["message_rates_hz"].get("control/cmd", 0.0), lambda v: v >= 9.9),
    ("depth-to-command p50 <= 0.3 s", lambda r: r["pipeline_latency_depth_to_command_s"]["p50"],
     lambda v: v is not None and v <= 0.3),
)


def run_one(scenario: str, seed: int, rtf: float, out: Path) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out.with_suffix(".log"), "w") as log:
        # this interpreter and this checkout's code (cwd), whether or not a venv or hcnav is on PATH
        subprocess.run([sys.executable, "-m", "hcnav.cli", "run", scenario, "--rtf", str(rtf), "--seed", str(seed),
                        "--out", str(out), "--no-record"], stdout=log, stderr=subprocess.STDOUT, cwd=REPO,
                        timeout=1800, check=False)


def figures(result: dict) -> dict:
    rl, ps = result.get("robot_loop") or {}, result.get("planner_solve_time_ms") or {}
    return {
        "outcome": result["outcome"], "time_to_goal_s": result["time_to_goal_s"],
        "falls": result["falls"], "collisions": len(result["collisions"]),
        "min_ground_clearance_m": result["min_ground_clearance_m"],
        "real_time_factor": result.get("real_time_factor"),
        "real_time_factor_with_startup": result.get("real_time_factor_with_startup"),
        "deadline_miss_share": rl.get("deadline_miss_share"), "control_ticks": rl.get("ticks"),
        "commands_hz": result["message_rates_hz"].get("control/cmd"),
        "depth_to_command_p50_s": result["pipeline_latency_depth_to_command_s"]["p50"],
        "command_age_p50_s": (result.get("command_age_s") or {}).get("p50"),
        "local_solve_ms": {k: ps.get("local", {}).get(k) for k in ("p50", "p99", "max")},
        "reactive_solve_ms": {k: ps.get("reactive", {}).get(k) for k in ("p50", "p99", "max")},
    }


def _f(v, fmt: str) -> str:
    return "-" if v is None else format(v, fmt)


def markdown(runs: dict[str, dict]) -> str:
    lines = ["| run | outcome | time to goal s | falls | collisions | min ground clearance m | real-time factor "
             "(with start-up) | 2 kHz misses % | commands Hz | depth-to-command p50 s | local p50 / p99 ms | "
             "reactive p50 / p99 ms |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, f in runs.items():
        miss = None if f["deadline_miss_share"] is None else 100 * f["deadline_miss_share"]
        lines.append(
            f"| {name} | {f['outcome']} | {_f(f['time_to_goal_s'], '.1f')} | {f['falls']} | {f['collisions']} | "
            f"{_f(f['min_ground_clearance_m'], '.3f')} | {_f(f['real_time_factor'], '.3f')} "
            f"({_f(f['real_time_factor_with_startup'], '.3f')}) | {_f(miss, '.3f')} | {_f(f['commands_hz'], '.2f')} | "
            f"{_f(f['depth_to_command_p50_s'], '.3f')} | {_f(f['local_solve_ms']['p50'], '.0f')} / "
            f"{_f(f['local_solve_ms']['p99'], '.0f')} | {_f(f['reactive_solve_ms']['p50'], '.1f')} / "
            f"{_f(f['reactive_solve_ms']['p99'], '.1f')} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenarios", default=",".join(SCENARIOS))
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--rtf", type=float, default=1.0)
    parser.add_argument("--out", type=Path, default=REPO / "out" / "realtime")
    parser.add_argument("--report-only", action="store_true", help="tabulate the runs in --out, run nothing")
    parser.add_argument("--note", default="", help="a line stored with the results (commit, machine)")
    parser.add_argument("--results", type=Path, default=RESULTS, help="where the .json and .md go")
    args = parser.parse_args(argv)
    scenarios = [s for s in args.scenarios.split(",") if s]
    if not scenarios or not 1 <= args.seeds <= 50 or not 0 < args.rtf <= 10:
        print("need at least one scenario, --seeds in [1, 50] and --rtf in (0, 10]", file=sys.stderr)
        return 2
    plan = [(s, n) for s in scenarios for n in range(args.seeds)]
    started = time.monotonic()
    for i, (scenario, seed) in enumerate(plan, 1):
        out = args.out / f"{Path(scenario).stem}_{seed}"
        if not (out / "result.json").exists() and not args.report_only:
            run_one(scenario, seed, args.rtf, out)
        elapsed = time.monotonic() - started
        print(f"[{i}/{len(plan)}] {scenario} seed {seed}: "
              f"{'done' if (out / 'result.json').exists() else 'no result.json (see ' + str(out) + '.log)'}; "
              f"{elapsed / 60:.1f} min elapsed", flush=True)
    runs, failures = {}, []
    for scenario, seed in plan:
        name = f"{Path(scenario).stem}_{seed}"
        path = args.out / name / "result.json"
        if not path.exists():
            failures.append(f"{name}: no result")
            continue
        result = json.loads(path.read_text())
        runs[name] = figures(result)
        for bar, read, holds in BARS:
            try:
                value = read(result)
            except (KeyError, TypeError):
                value = None
            if not holds(value):
                failures.append(f"{name}: {bar} ({value!r})")
    text = markdown(runs)
    print(text)
    for line in failures:
        print("FAILED", line)
    print(f"{len(runs)} runs; {'every bar holds' if not failures else f'{len(failures)} bars failed'}; "
          f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    args.results.mkdir(parents=True, exist_ok=True)
    (args.results / "realtime_acceptance.json").write_text(json.dumps(
        {"note": args.note, "rtf": args.rtf, "scenarios": scenarios, "seeds": args.seeds, "bars": [b[0] for b in BARS],
         "failed": failures, "runs": runs, "tabulated": time.strftime("%Y-%m-%d %H:%M:%S")}, indent=1) + "\n")
    (args.results / "realtime_acceptance.md").write_text(text)
    return 0 if not failures and runs else 1


if __name__ == "__main__":
    sys.exit(main())
