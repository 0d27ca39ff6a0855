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
MuJoCo and Open3D allocate their working memory in the first laps). The run passes (exit 0) when
the RSS grew by at most ``RSS_GROWTH_MAX_PCT`` (5 %) after the warm-up, at least one lap was
walked and nothing fell or collided; a criterion that fails is named in ``failed`` and printed.
The runtime keeps no message log (``keep_log=False``: a test facility, not the hosts' memory).

Over Zenoh (``--zenoh``): the three hosts run as their own processes on loopback (own ports,
``--port-base``) at ``--rtf`` (default 1.0, real time) and the shuttle is an operator node of this
process. Every ``--sample-s`` it records each host's RSS (``/proc/<pid>/status``), its loop rates
and the robot host's counters from the hosts' ``health`` reports (the 2 kHz loop's ticks and
deadline misses, applied-command ages p50/p99), the rates of ``control/cmd``, ``state/odom`` and
``map/grid`` the shuttle received over the last interval, laps, falls and collisions, and prints a
line. Writes ``soak_zenoh.json`` and ``soak_zenoh.png`` (RSS per host, rates, command ages and
deadline-miss share against wall time). The run passes (exit 0) when, after ``--warmup-min``:
every host's RSS grew by at most 5 %, the deadline-miss share of the second half is at most
``MISS_RISE_FACTOR`` times that of the first half plus ``MISS_RISE_SLACK`` (not rising), at
least one lap was walked, and there was no fall and no collision. A criterion that fails is
named in ``failed`` and printed; nothing is loosened when the machine is loaded (the load average
is recorded with every sample).

    .venv/bin/python benchmarks/soak.py --zenoh --minutes 60 --sample-s 30 --warmup-min 5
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
    runtime = InProcessRuntime(hosts + [shuttle], keep_log=False)   # the test log is not the hosts' memory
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
    growth = round(100.0 * (last["rss_mib"] - base["rss_mib"]) / base["rss_mib"], 2)
    failed = []
    if base is last:
        failed.append(f"no sample after the {warmup_min} min warm-up to compare RSS with")
    elif growth > RSS_GROWTH_MAX_PCT:
        failed.append(f"RSS grew {growth:+.1f} % after the warm-up (max {RSS_GROWTH_MAX_PCT} %)")
    if shuttle.fell or shuttle.collisions:
        failed.append(f"fall {shuttle.fell}, collisions {shuttle.collisions[:3]} at "
                      f"{runtime.clock.now():.1f} s simulated")
    if shuttle.laps < 1:
        failed.append("no lap walked")
    return {"mode": "inproc", "scenario": scenario_name, "seed": seed, "minutes": minutes,
            "warmup_min": warmup_min, "sim_minutes": round(runtime.clock.now() / 60.0, 2), "laps": shuttle.laps,
            "fell": shuttle.fell, "collisions": shuttle.collisions,
            "rss_mib_after_warmup": base["rss_mib"], "rss_mib_end": last["rss_mib"],
            "rss_growth_pct": growth, "retained_growth": retained_growth,
            "passed": not failed, "failed": failed, "samples": samples}


RSS_GROWTH_MAX_PCT = 5.0
MISS_RISE_FACTOR = 1.5  # second half's deadline-miss share <= this x the first half's ...
MISS_RISE_SLACK = 0.005  # ... + this (half a percent of the ticks: noise on a shared machine)
HOSTS = ("robot_host", "perception_host", "planning_host")
RATE_TOPICS = ("control/cmd", "state/odom", "map/grid")


class ZenohShuttle(Shuttle):
    """The shuttle, plus what a soak over Zenoh samples: health reports and message counts."""

    def __init__(self, goals_xy_m, tolerance_m: float = 0.5) -> None:
        super().__init__(goals_xy_m, tolerance_m)
        self.health: dict[str, m.Health] = {}
        self.received = {t: 0 for t in RATE_TOPICS}

    def setup(self, ctx: Context) -> None:
        super().setup(ctx)
        ctx.subscribe("health", lambda msg, head: self.health.__setitem__(msg.host, msg))
        for topic in RATE_TOPICS:
            if topic != "state/odom":
                ctx.subscribe(topic, lambda msg, head, t=topic: self._count(t))

    def _on_odom(self, msg: m.Odometry, head: m.Header) -> None:
        super()._on_odom(msg, head)
        self._count("state/odom")

    def _count(self, topic: str) -> None:
        self.received[topic] += 1


def _loadavg() -> float:
    return float(Path("/proc/loadavg").read_text().split()[0])


def soak_zenoh(scenario_name: str, minutes: float, sample_s: float, warmup_min: float, seed: int,
               rtf: float, port_base: int, out: Path) -> dict:
    import threading

    from hcnav.run.runner import RunOptions, host_params, launch_host, operator_config
    from hcnav.up import stop_hosts
    from robot_host.robot_node import resolve_scenario
    from runtime.zenoh_runtime import run_node

    scenario = resolve_scenario(scenario_name)
    opts = RunOptions(scenario=str(Path(scenario_name).resolve()) if Path(scenario_name).exists() else scenario_name,
                      out=out, seed=seed, rtf=rtf, port_base=port_base, record=False)
    params = host_params(opts, scenario)
    procs = {h: launch_host(h, out, params[h], port_base) for h in HOSTS}
    shuttle = ZenohShuttle([tuple(scenario.goal_xy_m), (0.0, 0.0)])
    stop = threading.Event()
    thread = threading.Thread(target=run_node, args=(shuttle, operator_config(port_base), stop), daemon=True)
    thread.start()
    samples: list[dict] = []
    started = time.monotonic()
    next_sample = 0.0
    end = minutes * 60.0
    last_counts, last_wall = dict(shuttle.received), 0.0
    exited = None
    try:
        while True:
            time.sleep(0.2)
            wall = time.monotonic() - started
            exited = next((f"{h} exited with code {p.returncode} (see {out / 'logs' / (h + '.log')})"
                           for h, p in procs.items() if p.poll() is not None), None)
            if wall >= next_sample or wall >= end or exited:
                counts, span = dict(shuttle.received), max(wall - last_wall, 1e-9)
                robot = shuttle.health.get("robot_host")
                rc = dict(robot.counters) if robot else {}
                sample = {
                    "wall_s": round(wall, 1), "loadavg": _loadavg(),
                    "sim_s": round(shuttle.ctx.clock.now(), 2) if hasattr(shuttle, "ctx") else 0.0,
                    "laps": shuttle.laps,
                    "rss_mib": {h: round(rss_mib(str(p.pid)), 1) for h, p in procs.items() if p.poll() is None},
                    "rates_hz": {t: round((counts[t] - last_counts[t]) / span, 2) for t in RATE_TOPICS},
                    "host_rates_hz": {h: {k: round(v, 2) for k, v in hm.rates_hz.items()}
                                      for h, hm in shuttle.health.items() if h in HOSTS},
                    "control_ticks": rc.get("control_ticks"), "deadline_misses": rc.get("deadline_misses"),
                    "cmd_age_ms": {k: rc[f"cmd_age_us_{k}"] / 1e3 for k in ("p50", "p99")
                                   if f"cmd_age_us_{k}" in rc},
                }
                samples.append(sample)
                last_counts, last_wall = counts, wall
                print(f"  {wall / 60:5.1f} min wall, {sample['sim_s'] / 60:5.1f} min sim, load {sample['loadavg']:.1f}: "
                      f"{shuttle.laps} laps; RSS {sample['rss_mib']} MiB; cmd {sample['rates_hz']['control/cmd']} Hz; "
                      f"cmd age {sample['cmd_age_ms']} ms; deadline misses {sample['deadline_misses']} of "
                      f"{sample['control_ticks']} ticks", flush=True)
                next_sample += sample_s
            if wall >= end or shuttle.fell or shuttle.collisions or exited:
                break
    finally:
        sim_end = shuttle.ctx.clock.now() if hasattr(shuttle, "ctx") else 0.0
        stop.set()
        thread.join(5.0)
        stop_hosts(procs, timeout_s=5.0)
    return summarize_zenoh({"mode": "zenoh", "scenario": scenario.name, "seed": seed, "rtf": rtf,
                            "minutes": minutes, "sample_s": sample_s, "warmup_min": warmup_min,
                            "sim_minutes": round(sim_end / 60.0, 2), "laps": shuttle.laps,
                            "fell": shuttle.fell, "collisions": shuttle.collisions, "host_exited": exited,
                            "samples": samples})


def _miss_share(a: dict, b: dict) -> float | None:
    if None in (a["control_ticks"], b["control_ticks"], a["deadline_misses"], b["deadline_misses"]):
        return None
    ticks = b["control_ticks"] - a["control_ticks"]
    return (b["deadline_misses"] - a["deadline_misses"]) / ticks if ticks > 0 else None


def summarize_zenoh(result: dict) -> dict:
    """RSS growth per host, deadline-miss shares of the two halves after warm-up, pass/fail."""
    samples = result["samples"]
    after = [s for s in samples if s["wall_s"] >= result["warmup_min"] * 60.0] or samples[-1:]
    base, last = after[0], samples[-1]
    growth = {h: round(100.0 * (last["rss_mib"][h] - base["rss_mib"][h]) / base["rss_mib"][h], 2)
              for h in HOSTS if h in base["rss_mib"] and h in last["rss_mib"]}
    mid = after[len(after) // 2]
    first, second = (_miss_share(base, mid), _miss_share(mid, last)) if len(after) >= 3 else (None, None)
    failed = []
    if set(growth) != set(HOSTS):
        failed.append("not every host's RSS was sampled to the end")
    failed += [f"{h} RSS grew {g:+.1f} % (max {RSS_GROWTH_MAX_PCT} %)" for h, g in growth.items()
               if g > RSS_GROWTH_MAX_PCT]
    if first is None or second is None:
        failed.append("too few samples after warm-up to compare deadline misses")
    elif second > MISS_RISE_FACTOR * first + MISS_RISE_SLACK:
        failed.append(f"deadline misses rising: {100 * first:.2f} % of ticks in the first half, "
                      f"{100 * second:.2f} % in the second")
    if result["fell"] or result["collisions"]:
        failed.append(f"fall {result['fell']}, collisions {result['collisions'][:3]}")
    if result["host_exited"]:
        failed.append(result["host_exited"])
    if result["laps"] < 1:
        failed.append("no lap walked")
    loads = [s["loadavg"] for s in samples]
    return {**result, "rss_mib_after_warmup": base["rss_mib"], "rss_mib_end": last["rss_mib"],
            "rss_growth_pct": growth, "deadline_miss_share_halves": [first, second],
            "loadavg_median": float(np.median(loads)) if loads else None,
            "passed": not failed, "failed": failed}


def plot_zenoh(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = result["samples"]
    t = [x["wall_s"] / 60.0 for x in s]
    fig, axes = plt.subplots(4, 1, figsize=(9, 10), sharex=True)
    a, b, c, d = axes
    for h in HOSTS:
        a.plot(t, [x["rss_mib"].get(h, np.nan) for x in s], ".-", label=h)
    a.set_ylabel("RSS (MiB)")
    a.legend(fontsize=8)
    growth = ", ".join(f"{h.split('_')[0]} {g:+.1f} %" for h, g in result["rss_growth_pct"].items())
    a.set_title(f"soak over Zenoh at rtf {result['rtf']}: {result['scenario']}, {result['laps']} laps in "
                f"{result['sim_minutes']} min simulated\nRSS after warm-up: {growth}; "
                f"{'passed' if result['passed'] else 'FAILED'}", fontsize=9)
    for topic in RATE_TOPICS:
        b.plot(t, [x["rates_hz"][topic] for x in s], ".-", label=topic)
    b.set_ylabel("rate (Hz)")
    b.legend(fontsize=8)
    for k in ("p50", "p99"):
        c.plot(t, [x["cmd_age_ms"].get(k, np.nan) for x in s], ".-", label=f"applied command age {k}")
    c.set_ylabel("latency (ms)")
    c.legend(fontsize=8)
    share = [np.nan] + [100 * (_miss_share(p, q) if _miss_share(p, q) is not None else np.nan)
                        for p, q in zip(s, s[1:])]
    d.plot(t, share, "k.-", label="2 kHz deadline misses (% of ticks, per interval)")
    d.plot(t, [x["loadavg"] for x in s], ":", color="grey", label="load average")
    d.set_ylabel("% of ticks / load")
    d.set_xlabel("wall time (min)")
    d.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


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
                f"{result['sim_minutes']} min simulated; RSS {result['rss_growth_pct']:+.1f} % after warm-up; "
                f"{'passed' if result['passed'] else 'FAILED'}", fontsize=9)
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
    parser.add_argument("--zenoh", action="store_true", help="the three hosts as processes over Zenoh")
    parser.add_argument("--rtf", type=float, default=1.0, help="--zenoh: real-time factor (default 1.0)")
    parser.add_argument("--port-base", type=int, default=None,
                        help="--zenoh: loopback ports (default: a random base in 20000-30000)")
    parser.add_argument("--out", default=None, help="--zenoh: folder for the hosts' configs and logs "
                                                    "(default out/soak-zenoh)")
    args = parser.parse_args(argv)
    if not (args.minutes > 0 and args.sample_s > 0 and args.warmup_min >= 0):
        parser.error("--minutes and --sample-s must be > 0, --warmup-min >= 0")
    RESULTS.mkdir(parents=True, exist_ok=True)
    if args.zenoh:
        if not args.rtf > 0:
            parser.error("--rtf must be > 0")
        import random

        port_base = args.port_base if args.port_base is not None else random.Random().randrange(20000, 30000)
        out = Path(args.out) if args.out else RESULTS.parents[1] / "out" / "soak-zenoh"
        out.mkdir(parents=True, exist_ok=True)
        print(f"soak over Zenoh: {args.scenario} at rtf {args.rtf}, {args.minutes} min, ports {port_base}.., "
              f"logs in {out / 'logs'}", flush=True)
        result = soak_zenoh(args.scenario, args.minutes, args.sample_s, args.warmup_min, args.seed, args.rtf,
                            port_base, out)
        (RESULTS / "soak_zenoh.json").write_text(json.dumps(result, indent=1))
        plot_zenoh(result, RESULTS / "soak_zenoh.png")
        print(json.dumps({k: v for k, v in result.items() if k != "samples"}, indent=1))
        print(f"wrote {RESULTS / 'soak_zenoh.json'} and soak_zenoh.png")
        return 0 if result["passed"] else 1
    result = soak_inproc(args.scenario, args.minutes, args.sample_s, args.warmup_min, args.seed)
    (RESULTS / "soak_inproc.json").write_text(json.dumps(result, indent=1))
    plot(result, RESULTS / "soak_inproc.png")
    print(json.dumps({k: v for k, v in result.items() if k != "samples"}, indent=1))
    print(f"wrote {RESULTS / 'soak_inproc.json'} and soak_inproc.png")
    return 0 if result["passed"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
