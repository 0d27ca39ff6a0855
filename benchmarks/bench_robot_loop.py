"""The robot host's 2 kHz loop in real time while the other two hosts run, Python reference against
the compiled path.

    python benchmarks/bench_robot_loop.py [--seconds 30] [--out benchmarks/results/robot_loop.json]
                                          [--implementations python compiled]
                                          [--switch-intervals 0.005 0.0002] [--priorities 0 50]
                                          [--rounds 1]

For each implementation in turn (``HCNAV_2KHZ`` in the hosts' environment), starts the three host
daemons on loopback (robot on the wall clock, flat world, no goal: the robot steps in place,
perception maps, the planner idles), waits for the robot host's first loop report and 3 s more,
then listens to the robot host's health
reports for ``--seconds``: the loop period percentiles (each report covers the last 4000 ticks;
the figures are the median over the reports of the window, and the largest max), the deadline
misses (a tick that starts more than one period late) per minute and as a share of the ticks run
in the window, and the ticks per second.  The implementations run one after the other in one
invocation, so compare them within one run; the machine is shared, quote medians.

``--switch-intervals S ...`` measures each implementation with each robot host
``gil_switch_interval_s`` (0 = Python's default, 5 ms), ``--priorities P ...`` with each
``control_priority`` (the 2 kHz thread's SCHED_FIFO priority, 0 = normal scheduling), and
``--rounds N`` repeats the whole set N times interleaved (variant A, B, A, B, ...), each variant's
figures then the median over rounds. Each result records the priority the thread was granted.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

from hcnav.up import start_hosts, stop_hosts
from robot_host.compiled import IMPLEMENTATION_ENV, IMPLEMENTATIONS
from runtime.config import loopback_config
from runtime.node import Node
from runtime.zenoh_runtime import run_node

STARTUP_TIMEOUT_S = 120.0   # for the first health report carrying loop figures
WARMUP_S = 3.0


class HealthWatch(Node):
    host = "operator"

    def __init__(self) -> None:
        self.reports = []   # (wall time, counters) of robot_host
        self.hosts = set()

    def setup(self, ctx):
        ctx.subscribe("health", self._on_health)

    def _on_health(self, msg, head):
        self.hosts.add(msg.host)
        if msg.host == "robot_host":
            self.reports.append((time.time(), dict(msg.counters)))


def measure(implementation: str, seconds: float, port_base: int, switch_interval_s: float | None = None,
            priority: int | None = None) -> dict:
    env_before = os.environ.get(IMPLEMENTATION_ENV)
    os.environ[IMPLEMENTATION_ENV] = implementation   # inherited by the host processes
    extra = None
    overrides = {k: v for k, v in (("gil_switch_interval_s", switch_interval_s), ("control_priority", priority))
                 if v is not None}
    if overrides:
        params = Path(tempfile.mkdtemp(prefix="hcnav-bench-")) / "robot_host.json"
        params.write_text(json.dumps(overrides))
        extra = {"robot_host": ["--params", str(params)]}
    try:
        procs = start_hosts(port_base, extra_args=extra)
    finally:
        if env_before is None:
            os.environ.pop(IMPLEMENTATION_ENV, None)
        else:
            os.environ[IMPLEMENTATION_ENV] = env_before
    watch, stop = HealthWatch(), threading.Event()
    thread = threading.Thread(target=run_node, args=(watch, loopback_config("operator", port_base), stop),
                              daemon=True)
    thread.start()
    try:
        deadline = time.time() + STARTUP_TIMEOUT_S
        while time.time() < deadline and not any("loop_ticks" in c for _, c in watch.reports):
            time.sleep(0.2)
        time.sleep(WARMUP_S)
        start = len(watch.reports)
        time.sleep(seconds)
        window = watch.reports[max(start - 1, 0):]
    finally:
        stop.set()
        thread.join(5)
        codes = stop_hosts(procs)
    with_loop = [c for _, c in window if "loop_ticks" in c]
    if len(window) < 2 or len(with_loop) < 2:
        return {"error": f"too few health reports from robot_host ({len(window)})", "exit_codes": codes}
    (t0, c0), (t1, c1) = window[0], window[-1]
    ticks = with_loop[-1]["loop_ticks"] - with_loop[0]["loop_ticks"]
    misses = c1.get("deadline_misses", 0) - c0.get("deadline_misses", 0)
    return {
        "implementation": implementation,
        "gil_switch_interval_s": switch_interval_s,
        "control_priority_asked": priority,
        "control_priority_granted": with_loop[-1].get("control_priority"),
        "seconds": t1 - t0,
        "health_reports": len(window),
        "loop_period_us": {
            "p50": statistics.median(c["loop_period_us_p50"] for c in with_loop),
            "p99": statistics.median(c["loop_period_us_p99"] for c in with_loop),
            "max": max(c["loop_period_us_max"] for c in with_loop),
        },
        "deadline_misses_per_minute": misses / ((t1 - t0) / 60.0),
        "deadline_miss_share": misses / ticks if ticks > 0 else None,
        "ticks_per_second": ticks / (t1 - t0),
        "hosts": sorted(watch.hosts),
        "exit_codes": codes,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=30.0, help="measured window per implementation")
    parser.add_argument("--out", default="benchmarks/results/robot_loop.json")
    parser.add_argument("--implementations", nargs="+", default=list(IMPLEMENTATIONS)[::-1],
                        choices=IMPLEMENTATIONS)
    parser.add_argument("--switch-intervals", nargs="+", type=float, default=None, metavar="S",
                        help="robot host gil_switch_interval_s values to compare (default: its own)")
    parser.add_argument("--priorities", nargs="+", type=int, default=None, metavar="P",
                        help="robot host control_priority values to compare (default: its own)")
    parser.add_argument("--rounds", type=int, default=1, help="interleaved repetitions of the set")
    args = parser.parse_args(argv)
    if not 2 <= args.seconds <= 3600:
        print(f"--seconds must be in [2, 3600], got {args.seconds!r}", file=sys.stderr)
        return 2
    if not 1 <= args.rounds <= 20:
        print(f"--rounds must be in [1, 20], got {args.rounds!r}", file=sys.stderr)
        return 2
    base = random.Random(1).randrange(30000, 50000)
    if any(not 0 <= p <= 99 for p in args.priorities or []):
        print(f"--priorities must be in [0, 99], got {args.priorities!r}", file=sys.stderr)
        return 2
    variants = [(impl, si, pr) for impl in args.implementations for si in (args.switch_intervals or [None])
                for pr in (args.priorities or [None])]
    runs: dict[str, list[dict]] = {}
    k = 0
    for rnd in range(args.rounds):
        for impl, si, pr in variants:
            name = impl + ("" if si is None else f" switch {si:g} s") + ("" if pr is None else f" prio {pr}")
            print(f"round {rnd + 1}/{args.rounds}: {name}", flush=True)
            runs.setdefault(name, []).append(measure(impl, args.seconds, base + 10 * k, si, pr))
            k += 1
    results = {}
    for name, rs in runs.items():
        good = [r for r in rs if "error" not in r]
        if not good:
            results[name] = rs[0]
            continue
        med = dict(good[len(good) // 2])
        for key in ("deadline_misses_per_minute", "deadline_miss_share", "ticks_per_second"):
            med[key] = statistics.median(r[key] for r in good)
        med["loop_period_us"] = {q: statistics.median(r["loop_period_us"][q] for r in good)
                                 for q in ("p50", "p99", "max")}
        med["rounds"] = good
        results[name] = med
    print(f"{'variant':36s} {'period p50':>10s} {'p99':>8s} {'max':>8s} (us)  {'misses/min':>10s} "
          f"{'miss share':>10s} {'ticks/s':>8s}")
    failed = False
    for name, r in results.items():
        if "error" in r:
            print(f"{name:36s} {r['error']}")
            failed = True
            continue
        p = r["loop_period_us"]
        print(f"{name:36s} {p['p50']:10.0f} {p['p99']:8.0f} {p['max']:8.0f}       "
              f"{r['deadline_misses_per_minute']:10.0f} {100 * r['deadline_miss_share']:9.2f}% "
              f"{r['ticks_per_second']:8.0f}")
    load = os.getloadavg()[0]
    print(f"load average (1 min) {load:.2f} on {os.cpu_count()} CPUs (shared machine: quote medians)")
    out = {"results": results, "seconds_per_implementation": args.seconds, "rounds": args.rounds,
           "load_average_1min": load, "cpus": os.cpu_count(), "date": time.strftime("%Y-%m-%d %H:%M:%S")}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=2) + "\n")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
