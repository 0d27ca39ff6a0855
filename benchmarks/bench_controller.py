"""Benchmark of the 2 kHz loop: controller tick and controller + physics step times.

    python benchmarks/bench_controller.py [--seconds 10] [--json benchmarks/results/controller.json]

Walks the biped on flat ground at c = [0.5, 0, 0.9, 0] after a 2 s warm-up and times, per
physics step, (a) the controller tick alone (estimator + controller on one SensorReading),
(b) one full loop step: read sensors, controller tick, write torques, mj_step.  Also reports the
speed of ``ClosedLoopSim.step`` (which adds the fall/collision monitors) relative to real time.
Wall-clock percentiles include preemption by other processes on a shared machine, so the
thread CPU time of the step is reported too, with the load average.
Target (issue 3): p99 of (b) <= 250 us.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

from messages import WalkCommand
from robot_host.sim import ClosedLoopSim

DEFAULT_JSON = Path(__file__).resolve().parent / "results" / "controller.json"


def _percentiles_us(samples_ns: np.ndarray) -> dict[str, float]:
    us = samples_ns / 1000.0
    return {"p50_us": float(np.percentile(us, 50)), "p99_us": float(np.percentile(us, 99)),
            "mean_us": float(us.mean()), "max_us": float(us.max())}


def run(seconds: float) -> dict:
    sim = ClosedLoopSim()
    sim.set_command(WalkCommand(0.5, 0.0, 0.9, 0.0))
    sim.run(2.0)
    n = int(round(seconds / sim.model.opt.timestep))
    backend, controller = sim.backend, sim.controller
    tick_ns, step_ns, step_cpu_ns = np.empty(n), np.empty(n), np.empty(n)
    clock, cpu = time.perf_counter_ns, time.thread_time_ns
    for i in range(n):
        c0 = cpu()
        t0 = clock()
        reading = backend.read_sensors()
        t1 = clock()
        tau = controller.tick(reading)
        t2 = clock()
        backend.write_torques(tau)
        backend.step()
        t3 = clock()
        c3 = cpu()
        tick_ns[i] = t2 - t1
        step_ns[i] = t3 - t0
        step_cpu_ns[i] = c3 - c0
    wall0 = time.perf_counter()
    sim_t0 = sim.data.time
    sim.step(n)
    wall = time.perf_counter() - wall0
    return {
        "command": [0.5, 0.0, 0.9, 0.0],
        "ticks": n,
        "controller_tick": _percentiles_us(tick_ns),
        "controller_plus_physics_step": _percentiles_us(step_ns),
        "controller_plus_physics_step_thread_cpu": _percentiles_us(step_cpu_ns),
        "closed_loop_sim_realtime_factor": float((sim.data.time - sim_t0) / wall),
        "fell": sim.monitor.fallen,
        "target_p99_us": 250.0,
        "machine": {"python": platform.python_version(), "mujoco": mujoco.__version__,
                    "cpus": os.cpu_count(), "platform": platform.platform(),
                    "load_average_1min": os.getloadavg()[0]},
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seconds", type=float, default=10.0, help="simulated seconds to time")
    p.add_argument("--json", type=Path, default=DEFAULT_JSON)
    args = p.parse_args(argv)
    if not args.seconds > 0:
        print(f"--seconds must be > 0, got {args.seconds!r}", file=sys.stderr)
        return 2
    result = run(args.seconds)
    tick, step = result["controller_tick"], result["controller_plus_physics_step"]
    print(f"controller tick            p50 {tick['p50_us']:7.1f} us   p99 {tick['p99_us']:7.1f} us")
    print(f"controller + physics step  p50 {step['p50_us']:7.1f} us   p99 {step['p99_us']:7.1f} us"
          f"   (target p99 <= {result['target_p99_us']:.0f} us)")
    cpu = result["controller_plus_physics_step_thread_cpu"]
    print(f"  same, thread CPU time    p50 {cpu['p50_us']:7.1f} us   p99 {cpu['p99_us']:7.1f} us"
          "   (excludes time the OS gave to other processes)")
    print(f"closed-loop sim speed      {result['closed_loop_sim_realtime_factor']:.2f} x real time")
    print(f"load average (1 min)       {result['machine']['load_average_1min']:.2f} "
          f"on {result['machine']['cpus']} CPUs")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
