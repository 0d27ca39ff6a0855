"""Soak: the robot walks between two goals over and over; memory and progress sampled as it goes.

    .venv/bin/python benchmarks/soak.py --minutes 30 [--scenario height_constrained] [--sample-s 30]

In-process (the three hosts in one process, lockstep on a simulated clock, as fast as the CPU
allows): a shuttle node sends the scenario's goal, and once the robot is within 0.5 m of it, the
start, and so on. Every ``--sample-s`` seconds of wall time it records the process's resident set
size (``VmRSS``), the simulated time, the laps walked, and how many items the nodes retain in
their containers (lists, dicts, deques: a statistic that grows without bound shows up here before
it shows in RSS). It stops early on a fall or a collision.

Writes ``benchmarks/results/soak_inproc.json`` (every sample and the summary) and
``soak_inproc.png`` (RSS and retained items against wall time). The summary's ``rss_growth_pct``
compares the last sample with the first sample taken after ``--warmup-min`` minutes (CasADi,
MuJoCo and Open3D allocate their working memory in the first laps).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

import messages as m
from runtime.node import Context, Node

RESULTS = Path(__file__).resolve().parent / "results"


def rss_mib(pid: str = "self") -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS in /proc status")


def retained_items(obj, depth: int = 2) -> int:
    """Items held in the containers an object keeps as attributes (two levels deep)."""
    seen: set[int] = set()

    def count(value, level: int) -> int:
        if id(value) in seen or level < 0:
            return 0
        seen.add(id(value))
        if isinstance(value, (list, tuple, dict, set)) or type(value).__name__ == "deque":
            n = len(value)
            inner = value.values() if isinstance(value, dict) else value
            if level > 0 and n < 100_000:
                n += sum(count(v, level - 1) for v in inner if isinstance(v, (list, dict, set, tuple)))
            return n
        if hasattr(value, "__dict__") and not isinstance(value, type):
            return sum(count(v, level - 1) for v in vars(value).values())
        return 0

    return count(obj, depth)


class Shuttle(Node):
    """Sends goal A, then B once the robot is within ``tolerance_m`` of A, then A again, ..."""

    host = "operator"

    def __init__(self, goals_xy_m: list[tuple[float, float]], tolerance_m: float = 0.5) -> None:
        self.goals = [np.asarray(g, dtype=float) for g in goals_xy_m]
        self.tolerance_m = tolerance_m
        self.index = 0
        self.laps = 0
        self.fell = False
        self.collisions: list[str] = []
        self._sent_s = -math.inf
        self._odom: np.ndarray | None = None
        self._planning_up = False

    def setup(self, ctx: Context) -> None:
        self.ctx = ctx
        self.pub_goal = ctx.publisher("nav/goal")
        ctx.subscribe("state/odom", self._on_odom)
        ctx.subscribe("state/robot", self._on_state)
        ctx.subscribe("events", self._on_event)
        ctx.on_hosts(lambda host, alive: setattr(self, "_planning_up", alive) if host == "planning_host" else None)
        ctx.periodic("shuttle", 2.0, self._tick)

    def _on_odom(self, msg: m.Odometry, head: m.Header) -> None:
        self._odom = np.asarray(msg.position_m[:2], dtype=float)

    def _on_state(self, msg: m.RobotState, head: m.Header) -> None:
        self.fell |= bool(msg.fallen)

    def _on_event(self, msg: m.Event, head: m.Header) -> None:
        if msg.kind is m.EventKind.COLLISION and len(self.collisions) < 100:
            self.collisions.append(msg.detail)

    def _tick(self, now_s: float) -> None:
        if self._odom is None or not self._planning_up:
            return
        goal = self.goals[self.index]
        if np.hypot(*(self._odom - goal)) <= self.tolerance_m:
            self.index = (self.index + 1) % len(self.goals)
            self.laps += 1
            goal = self.goals[self.index]
            self._sent_s = -math.inf
        if now_s - self._sent_s >= 1.0:  # again every second: the planner ignores a repeated goal
            self.pub_goal.put(m.Goal(x_m=float(goal[0]), y_m=float(goal[1])))
            self._sent_s = now_s


def soak_inproc(scenario_name: str, minutes: float, sample_s: float, warmup_min: float, seed: int) -> dict:
    from hcnav.run.runner import RunOptions, _node, host_params
    from robot_host.robot_node import resolve_scenario
    from runtime.inproc import InProcessRuntime

    scenario = resolve_scenario(scenario_name)
    opts = RunOptions(scenario=scenario_name, out=RESULTS, inproc=True, seed=seed, record=False)
    params = host_params(opts, scenario)
    hosts = [_node(h, params) for h in ("robot_host", "perception_host", "planning_host")]
    shuttle = Shuttle([tuple(scenario.goal_xy_m), (0.0, 0.0)])
    runtime = InProcessRuntime(hosts + [shuttle])
    samples = []
    started = time.monotonic()
    next_sample = 0.0
    end = minutes * 60.0
    try:
        while True:
            wall = time.monotonic() - started
            if wall >= next_sample or wall >= end:
                samples.append({"wall_s": round(wall, 1), "sim_s": round(runtime.clock.now(), 2),
                                "rss_mib": round(rss_mib(), 1), "laps": shuttle.laps,
                                "retained": {n.host: retained_items(n) for n in hosts}})
                print(f"  {wall / 60:5.1f} min wall, {runtime.clock.now() / 60:5.1f} min sim: "
                      f"RSS {samples[-1]['rss_mib']:.0f} MiB, {shuttle.laps} laps, "
                      f"retained {samples[-1]['retained']}", flush=True)
                next_sample += sample_s
            if wall >= end or shuttle.fell or shuttle.collisions:
                break
            runtime.run(runtime.clock.now() + 1.0)
    finally:
        runtime.close()
    after = [s for s in samples if s["wall_s"] >= warmup_min * 60.0] or samples
    base, last = after[0], samples[-1]
    retained_growth = {h: last["retained"][h] - base["retained"][h] for h in last["retained"]}
    return {"mode": "inproc", "scenario": scenario_name, "seed": seed, "minutes": minutes,
            "sim_minutes": round(runtime.clock.now() / 60.0, 2), "laps": shuttle.laps,
            "fell": shuttle.fell, "collisions": shuttle.collisions,
            "rss_mib_after_warmup": base["rss_mib"], "rss_mib_end": last["rss_mib"],
            "rss_growth_pct": round(100.0 * (last["rss_mib"] - base["rss_mib"]) / base["rss_mib"], 2),
            "retained_growth": retained_growth, "samples": samples}


def plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = result["samples"]
    t = [x["wall_s"] / 60.0 for x in s]
    fig, (a, b) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    a.plot(t, [x["rss_mib"] for x in s], "k.-")
    a.set_ylabel("RSS (MiB)")
    a.set_title(f"soak, {result['mode']}: {result['scenario']}, {result['laps']} laps in "
                f"{result['sim_minutes']} min simulated; RSS {result['rss_growth_pct']:+.1f} % after warm-up")
    for host in s[0]["retained"]:
        b.plot(t, [x["retained"][host] for x in s], ".-", label=host)
    b.set_ylabel("items retained")
    b.set_xlabel("wall time (min)")
    b.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=30.0, help="wall time to soak (default 30)")
    parser.add_argument("--scenario", default="height_constrained")
    parser.add_argument("--sample-s", type=float, default=30.0, help="wall seconds between samples")
    parser.add_argument("--warmup-min", type=float, default=3.0, help="minutes before the RSS baseline")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if not (args.minutes > 0 and args.sample_s > 0 and args.warmup_min >= 0):
        parser.error("--minutes and --sample-s must be > 0, --warmup-min >= 0")
    RESULTS.mkdir(parents=True, exist_ok=True)
    result = soak_inproc(args.scenario, args.minutes, args.sample_s, args.warmup_min, args.seed)
    (RESULTS / "soak_inproc.json").write_text(json.dumps(result, indent=1))
    plot(result, RESULTS / "soak_inproc.png")
    print(json.dumps({k: v for k, v in result.items() if k != "samples"}, indent=1))
    print(f"wrote {RESULTS / 'soak_inproc.json'} and soak_inproc.png")
    return 0 if not (result["fell"] or result["collisions"]) else 1


if __name__ == "__main__":
    raise SystemExit(main())
