"""UDP link benchmark: round-trip time between the 2 kHz robot simulator and the bridge on loopback.

    .venv/bin/python benchmarks/bench_udp.py [--seconds S] [--out benchmarks/results/udp.json]

``python -m robot_host.udp_sim --realtime`` runs in its own process and publishes sensor packets
at 2 kHz; this process runs ``UdpBridgeBackend`` and answers each one.  The round trip is measured
by the simulator: sensor packet sent -> the motor packet answering it received (p50/p99/max), in
two cases:

- ``link``: the answer goes out at once (fixed zero torques): packets, sockets and scheduling;
- ``controller``: the walking controller (stepping in place) computes each answer, as in service.

Also reported: the sensor-packet inter-arrival time at the bridge (2 kHz jitter), the counters of
both sides (lost, late, rejected, simulator deadline overruns), and the lockstep rate in physics
steps per second of wall clock.  The machine's load average is recorded with the figures: on a
shared machine other processes take the CPU from the 2 kHz loops.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from robot_host.closed_loop import run_controller
from robot_host.controller import WalkingController
from messages import WalkCommand
from robot_host.udp_bridge import UdpBridgeBackend, UdpBridgeConfig

LOOPBACK = UdpBridgeConfig(local_host="127.0.0.1")


def _start_sim(mode: str, stats: Path) -> tuple[subprocess.Popen, int]:
    proc = subprocess.Popen([sys.executable, "-m", "robot_host.udp_sim", "--port", "0", mode,
                             "--stats-json", str(stats)], stdout=subprocess.PIPE, text=True)
    line = proc.stdout.readline()
    if not line.startswith("udp_sim: serving"):
        proc.kill()
        raise RuntimeError(f"udp_sim did not start: {line!r}")
    return proc, int(line.split()[4].rsplit(":", 1)[1])


def _stop_sim(proc: subprocess.Popen, stats: Path) -> dict:
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=30)
    proc.stdout.close()
    return json.loads(stats.read_text())


def _percentiles_ms(samples_s: list[float]) -> dict:
    a = np.array(samples_s) * 1e3
    return {"p50_ms": float(np.percentile(a, 50)), "p99_ms": float(np.percentile(a, 99)),
            "max_ms": float(a.max()), "samples": int(a.size)}


def realtime_case(name: str, seconds: float, tmp: Path) -> dict:
    stats_file = tmp / f"{name}.json"
    proc, port = _start_sim("--realtime", stats_file)
    arrivals: list[float] = []
    with UdpBridgeBackend(("127.0.0.1", port), 0, LOOPBACK) as bridge:
        bridge.connect(timeout_s=10.0)
        if name == "controller":
            cmd = WalkCommand(0.0, 0.0, 1.0, 0.0)
            run_controller(bridge, WalkingController(), lambda t: cmd, seconds,
                           lambda tick, r, tau: arrivals.append(bridge.last_rx_s))
        else:
            zero = np.zeros(8)
            for _ in range(round(seconds * 2000)):
                bridge.write_torques(zero)
                bridge.step()
                arrivals.append(bridge.last_rx_s)
        counters = vars(bridge.counters).copy()
    sim = _stop_sim(proc, stats_file)
    return {"rtt": sim["rtt"], "sensor_interarrival": _percentiles_ms(list(np.diff(arrivals))),
            "bridge_counters": counters, "sim_counters": sim["counters"],
            "sim_time_s": sim["sim_time_s"]}


def lockstep_rate(seconds: float, tmp: Path) -> dict:
    stats_file = tmp / "lockstep.json"
    proc, port = _start_sim("--lockstep", stats_file)
    bridge_config = UdpBridgeConfig(local_host="127.0.0.1", link_timeout_s=1.0)
    with UdpBridgeBackend(("127.0.0.1", port), 0, bridge_config) as bridge:
        bridge.connect(timeout_s=10.0)
        cmd = WalkCommand(0.3, 0.0, 1.0, 0.0)
        result = run_controller(bridge, WalkingController(), lambda t: cmd, seconds)
    sim = _stop_sim(proc, stats_file)
    return {"simulated_s": result.robot_time_s, "wall_s": result.wall_time_s,
            "steps_per_s": result.ticks / result.wall_time_s, "rtt": sim["rtt"]}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seconds", type=float, default=10.0, help="per realtime case")
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/udp.json"))
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        load_before = os.getloadavg()[0]
        results = {"rate_hz": 2000.0, "seconds": args.seconds, "cpus": os.cpu_count(),
                   "loadavg_1min_before": load_before,
                   "link": realtime_case("link", args.seconds, tmp),
                   "controller": realtime_case("controller", args.seconds, tmp),
                   "lockstep": lockstep_rate(min(args.seconds, 5.0), tmp)}
    results["loadavg_1min_after"] = os.getloadavg()[0]
    print(f"machine    {results['cpus']} CPUs, load average {results['loadavg_1min_before']:.1f}"
          f" before, {results['loadavg_1min_after']:.1f} after (other processes compete)")
    for name in ("link", "controller"):
        r = results[name]
        rtt, gap = r["rtt"], r["sensor_interarrival"]
        c, s = r["bridge_counters"], r["sim_counters"]
        print(f"{name:10s} RTT p50 {rtt['p50_ms']:.3f} ms  p99 {rtt['p99_ms']:.3f} ms  "
              f"max {rtt['max_ms']:.3f} ms  ({rtt['samples']} round trips)")
        print(f"{'':10s} sensor inter-arrival p50 {gap['p50_ms']:.3f} ms  p99 {gap['p99_ms']:.3f} ms"
              f"  max {gap['max_ms']:.3f} ms")
        print(f"{'':10s} bridge lost {c['lost']} late {c['late']} rejected "
              f"{c['malformed'] + c['duplicate'] + c['out_of_order'] + c['foreign']} link losses "
              f"{c['link_losses']}; sim late {s['late']} overruns {s['overruns']} "
              f"motor timeouts {s['motor_timeouts']}")
    ls = results["lockstep"]
    print(f"lockstep   {ls['steps_per_s']:.0f} physics steps per wall second "
          f"(x{ls['steps_per_s'] / 2000:.2f} real time), RTT p50 {ls['rtt']['p50_ms']:.3f} ms")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
