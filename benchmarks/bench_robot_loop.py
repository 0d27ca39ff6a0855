"""The robot host's 2 kHz loop in real time while the other two hosts run.

    .venv/bin/python benchmarks/bench_robot_loop.py [--seconds 60] [--out benchmarks/results/robot_loop.json]

Starts the three host daemons on loopback (robot on the wall clock, flat world, no goal: the
robot steps in place, perception maps, the planner idles), reads the robot host's health report
(loop period p50/p99/max over the last 4000 ticks, deadline misses) and prints it with the
deadline misses per minute.
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import threading
import time
from pathlib import Path

from runtime.config import loopback_config
from runtime.node import Node
from hcnav.up import start_hosts, stop_hosts
from runtime.zenoh_runtime import run_node


class HealthWatch(Node):
    host = "operator"

    def setup(self, ctx):
        self.latest = {}
        ctx.subscribe("health", lambda msg, h: self.latest.__setitem__(msg.host, (time.time(), msg)))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--out", default="benchmarks/results/robot_loop.json")
    args = parser.parse_args(argv)
    base = random.Random(1).randrange(30000, 50000)
    procs = start_hosts(base)
    watch, stop = HealthWatch(), threading.Event()
    thread = threading.Thread(target=run_node, args=(watch, loopback_config("operator", base), stop), daemon=True)
    thread.start()
    try:
        time.sleep(8.0)  # start-up
        first = watch.latest.get("robot_host")
        time.sleep(args.seconds)
        last = watch.latest.get("robot_host")
    finally:
        stop.set()
        thread.join(5)
        stop_hosts(procs)
    if first is None or last is None:
        print("no health report from robot_host", file=sys.stderr)
        return 1
    c0, c1 = first[1].counters, last[1].counters
    minutes = (last[0] - first[0]) / 60.0
    result = {
        "seconds": last[0] - first[0],
        "loop_period_us": {k: c1.get(f"loop_period_us_{k}") for k in ("p50", "p99", "max")},
        "deadline_misses_per_minute": (c1.get("deadline_misses", 0) - c0.get("deadline_misses", 0)) / minutes,
        "ticks_per_second": (c1.get("loop_ticks", 0) - c0.get("loop_ticks", 0)) / (last[0] - first[0])
        if c1.get("loop_ticks", 0) < 200_000 else None,
        "hosts": sorted(watch.latest), "date": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    print(json.dumps(result, indent=2))
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
