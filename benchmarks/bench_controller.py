"""Benchmark of one 2 kHz tick of the robot host, Python reference against the compiled path.

    python benchmarks/bench_controller.py [--seconds 10] [--json benchmarks/results/controller.json]
    python benchmarks/bench_controller.py --robot cassie     # benchmarks/results/controller_cassie.json

Two simulated robots walk on flat ground at c = [0.5, 0, 0.9, 0] (after a 1 s warm-up), one with
the Python reference (``implementation="python"``), one with the compiled path (the default), in
alternating blocks of 0.5 s so both see the same load on a shared machine.  Each tick is the
robot node's control step (``ControlLoop.tick``): read sensors, the command path with its gate (a
new wire command every 100 ms, as the reactive planner sends them; its receipt, where the gate
projects it onto X_cfeas, is the node thread's work and is timed apart, outside the tick), estimator + controller,
write torques (simulated motor drivers, compiled on the compiled path too), ``mj_step``; the fall monitor (the simulator's judge, every
4th tick) is timed apart.  Per stage and for the whole tick: p50/p99/mean/max of wall time, and the
thread CPU time of the whole tick (it excludes time the OS gave to other processes).  On the
Python path the estimator is timed inside the controller tick; on the compiled path estimator and
controller are one call.  A third pass replays the recorded walk (``tests/robot_host/data``)
through both controllers and reports the largest torque difference.

With ``--robot cassie`` the robots are Cassie (``CassieController`` behind a gate on Cassie's own
X_cfeas): there "compiled" is ``robot_host/compiled/cassie_kernels.py`` (leg kinematics, estimator,
walking torques) and the biped's motor-driver kernel; estimator and controller are separate calls
on both paths, so the estimator is timed on both; the replay pass walks 2 s with the reference and
replays those readings through both controllers.

Target (issue 14): estimator + gate + controller + physics step, p99 <= 60 us on one core.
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

import messages as m
from closed_loop_data import robot_data_dir
from robot_host.command_gate import CommandGate, GateConfig
from robot_host.compiled import default_implementation, recording
from robot_host.controller import WalkingController
from robot_host.robot_io import CommandPath, gated_command
from robot_host.sim import ClosedLoopSim

REPO = Path(__file__).resolve().parents[1]
DEFAULT_JSON = REPO / "benchmarks" / "results" / "controller.json"
RECORDING = REPO / "tests" / "robot_host" / "data" / "walk_ticks.npz"
STAGES = ("read_sensors", "gate", "estimator", "controller", "write_torques", "mj_step", "monitor")
TARGET_P99_US = 60.0
BLOCK_TICKS = 1000
COMMAND = (0.5, 0.0, 0.9, 0.0)


def _stats_us(samples_ns) -> dict[str, float]:
    us = np.asarray(samples_ns, dtype=float) / 1000.0
    return {"p50_us": float(np.percentile(us, 50)), "p99_us": float(np.percentile(us, 99)),
            "mean_us": float(us.mean()), "max_us": float(us.max())}


class TimedRobot:
    """One simulated robot with its command path, timed stage by stage."""

    def __init__(self, implementation: str, robot: str = "biped") -> None:
        self.implementation = implementation
        self.robot = robot
        with default_implementation(implementation):   # controller and motor drivers
            self.sim = ClosedLoopSim(robot=robot)
        h0 = self.sim.controller.command.qz_m
        gate = GateConfig() if robot == "biped" else GateConfig(feasible_set=str(robot_data_dir(robot)))
        self.path = CommandPath(CommandGate(gate, h0), h0)
        self.samples = {k: [] for k in STAGES + ("tick", "tick_cpu", "arrival", "receive")}
        self._est_ns = 0
        # time the estimator inside the controller tick (Cassie's is Python on both paths)
        self._estimator_apart = implementation == "python" or robot != "biped"
        if self._estimator_apart:
            est = self.sim.controller.estimator
            # Cassie's compiled controller calls the estimator's kernel step (``run_kernel``), the
            # Python one its ``update``
            name = "run_kernel" if robot != "biped" and implementation == "compiled" else "update"
            update, clock = getattr(est, name), time.perf_counter_ns

            def timed_update(*args):
                t0 = clock()
                out = update(*args)
                self._est_ns += clock() - t0
                return out

            setattr(est, name, timed_update)
        self._msg = m.WalkCommand(*COMMAND)
        self.ticks = 0
        self._seq = 0

    def offer(self, record: bool) -> None:
        """A wire command arrives (the node thread's work: check and project, ``CommandPath.offer``)."""
        self._seq += 1
        head = m.Header("hcnav.WalkCommand", 1, 0.0, self._seq, "planning_host")
        t0 = time.perf_counter_ns()
        self.path.offer(self._msg, head)
        if record:
            self.samples["receive"].append(time.perf_counter_ns() - t0)

    def run(self, n: int, record: bool) -> None:
        sim, path, ctl, backend = self.sim, self.path, self.sim.controller, self.sim.backend
        clock, cpu = time.perf_counter_ns, time.thread_time_ns
        s = self.samples
        python = self._estimator_apart
        for _ in range(n):
            arrival = self.ticks % 200 == 0
            if arrival:
                self.offer(record)
            self.ticks += 1
            self._est_ns = 0
            c0 = cpu()
            t0 = clock()
            reading = backend.read_sensors()
            t1 = clock()
            t_s = float(sim.data.time)
            cmd = gated_command(path, ctl, t_s, t_s)   # the robot node's command source
            if cmd is not ctl.command:
                ctl.set_command(cmd)
            t2 = clock()
            tau = ctl.tick(reading)
            t3 = clock()
            backend.write_torques(tau)
            t4 = clock()
            backend.step()
            t5 = clock()
            c5 = cpu()
            if self.ticks % 4 == 0:
                sim.monitor.check(sim.data)
                s["monitor"].append(clock() - t5)
            if not record:
                continue
            s["read_sensors"].append(t1 - t0)
            s["gate"].append(t2 - t1)
            if python:
                s["estimator"].append(self._est_ns)
                s["controller"].append(t3 - t2 - self._est_ns)
            else:
                s["controller"].append(t3 - t2)   # estimator + controller, one compiled call
            s["write_torques"].append(t4 - t3)
            s["mj_step"].append(t5 - t4)
            s["tick"].append(t5 - t0)
            s["tick_cpu"].append(c5 - c0)
            s["arrival"].append(arrival)

    def result(self) -> dict:
        s = self.samples
        stages = {k: _stats_us(v) for k, v in s.items() if k not in ("tick", "tick_cpu", "arrival", "receive") and v}
        if not self._estimator_apart:
            stages["estimator+controller"] = stages.pop("controller")
        arrival = np.asarray(s["arrival"])
        tick, cpu = np.asarray(s["tick"]), np.asarray(s["tick_cpu"])
        return {"ticks": len(tick), "stages": stages, "tick": _stats_us(tick),
                "tick_thread_cpu": _stats_us(cpu),
                # the gate projects a new command onto X_cfeas on the tick it arrives (10 Hz here)
                "tick_without_command_arrival": _stats_us(tick[~arrival]),
                "tick_with_command_arrival": _stats_us(tick[arrival]),
                # not part of the tick: the node thread's work when a command arrives (check, projection)
                "command_receive_node_thread": _stats_us(s["receive"]),
                "share_of_ticks_over_target_wall": float(np.mean(tick / 1000.0 > TARGET_P99_US)),
                "share_of_ticks_over_target_thread_cpu": float(np.mean(cpu / 1000.0 > TARGET_P99_US)),
                "fell": self.sim.monitor.fallen}


def cassie_replay_difference(seconds: float = 2.0) -> dict:
    """Cassie walks ``seconds`` with the MuJoCo kinematics; both controllers answer its readings."""
    from robot_host.cassie_controller import CassieController

    readings, commands = recording.record_cassie_walk(seconds, ((0.0, COMMAND),))
    worst = recording.replay_controllers(readings, commands, (CassieController(implementation="python"),
                                                              CassieController(implementation="compiled")))
    return {"ticks": len(readings), "max_abs_torque_difference_nm": worst}


def replay_difference() -> dict:
    rec = recording.load(RECORDING)
    ref = recording.replay(rec, WalkingController(implementation="python"))
    fast = recording.replay(rec, WalkingController(implementation="compiled"))
    return {"ticks": len(rec), "max_abs_torque_difference_nm": float(np.max(np.abs(ref - fast)))}


def run(seconds: float, robot: str = "biped") -> dict:
    t0 = time.perf_counter()
    robots = {impl: TimedRobot(impl, robot) for impl in ("python", "compiled")}
    startup_s = time.perf_counter() - t0
    for r in robots.values():
        r.sim.set_command(m.WalkCommand(*COMMAND))
        r.run(2000, record=False)      # 1 s warm-up (and the compiled path's first call)
    n = int(round(seconds / robots["python"].sim.model.opt.timestep))
    done = 0
    while done < n:
        block = min(BLOCK_TICKS, n - done)
        for r in robots.values():
            r.run(block, record=True)
        done += block
    res = {impl: r.result() for impl, r in robots.items()}
    speedup = {k: res["python"]["tick"][k] / res["compiled"]["tick"][k] for k in ("p50_us", "p99_us")}
    return {
        "robot": robot, "compiled_part": "estimator, controller and motor drivers" if robot == "biped" else
        "leg kinematics, estimator and walking torques (robot_host/compiled/cassie_kernels.py), motor drivers",
        "command": list(COMMAND), "seconds_per_implementation": seconds, "block_ticks": BLOCK_TICKS,
        "python": res["python"], "compiled": res["compiled"], "tick_speedup": speedup,
        "target_p99_us": TARGET_P99_US,
        "target_met_wall": res["compiled"]["tick"]["p99_us"] <= TARGET_P99_US,
        "target_met_thread_cpu": res["compiled"]["tick_thread_cpu"]["p99_us"] <= TARGET_P99_US,
        "startup_both_robots_s": startup_s,
        "replay": replay_difference() if robot == "biped" else cassie_replay_difference(),
        "machine": {"python": platform.python_version(), "mujoco": mujoco.__version__,
                    "numba": _numba_version(), "cpus": os.cpu_count(), "platform": platform.platform(),
                    "load_average_1min": os.getloadavg()[0]},
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
    }


def _numba_version() -> str | None:
    try:
        import numba
    except ImportError:
        return None
    return numba.__version__


def _print(result: dict) -> None:
    py, fast = result["python"], result["compiled"]
    print(f"{'stage (wall, us)':24s} {'python p50':>10s} {'p99':>8s}   {'compiled p50':>12s} {'p99':>8s}")
    for name in STAGES:
        a = py["stages"].get(name)
        merged = "estimator+controller" in fast["stages"]   # the biped's compiled path: one call
        b = fast["stages"].get("estimator+controller" if merged and name == "controller" else name)
        label = "controller (compiled: +estimator)" if merged and name == "controller" else name
        fa = f"{a['p50_us']:10.1f} {a['p99_us']:8.1f}" if a else f"{'-':>10s} {'-':>8s}"
        fb = f"{b['p50_us']:12.1f} {b['p99_us']:8.1f}" if b else f"{'(in controller)':>12s} {'':>8s}"
        print(f"{label:24s} {fa}   {fb}")
    for key, label in (("tick", "whole tick (wall)"), ("tick_thread_cpu", "whole tick (thread CPU)"),
                       ("tick_without_command_arrival", "  ticks without a command"),
                       ("tick_with_command_arrival", "  ticks with a command")):
        a, b = py[key], fast[key]
        print(f"{label:24s} {a['p50_us']:10.1f} {a['p99_us']:8.1f}   {b['p50_us']:12.1f} {b['p99_us']:8.1f}")
    a, b = py["command_receive_node_thread"], fast["command_receive_node_thread"]
    print(f"{'command receive (node thread, not in the tick)':24s}\n{'':24s} {a['p50_us']:10.1f} {a['p99_us']:8.1f}   "
          f"{b['p50_us']:12.1f} {b['p99_us']:8.1f}")
    print(f"share of ticks over {result['target_p99_us']:.0f} us (wall / thread CPU): python "
          f"{100 * py['share_of_ticks_over_target_wall']:.1f} / {100 * py['share_of_ticks_over_target_thread_cpu']:.1f} %, "
          f"compiled {100 * fast['share_of_ticks_over_target_wall']:.1f} / "
          f"{100 * fast['share_of_ticks_over_target_thread_cpu']:.1f} %")
    sp = result["tick_speedup"]
    print(f"speed-up of the whole tick: p50 x{sp['p50_us']:.1f}, p99 x{sp['p99_us']:.1f}; "
          f"target p99 <= {result['target_p99_us']:.0f} us: wall "
          f"{'met' if result['target_met_wall'] else 'NOT met'}, thread CPU "
          f"{'met' if result['target_met_thread_cpu'] else 'NOT met'}")
    rp = result["replay"]
    print(f"recorded walk ({rp['ticks']} ticks): max |tau_compiled - tau_python| = "
          f"{rp['max_abs_torque_difference_nm']:.3g} N m")
    print(f"load average (1 min) {result['machine']['load_average_1min']:.2f} on "
          f"{result['machine']['cpus']} CPUs (shared machine: quote medians)")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seconds", type=float, default=10.0, help="simulated seconds timed per implementation")
    p.add_argument("--robot", choices=("biped", "cassie"), default="biped",
                   help="the simulated robot (default biped)")
    p.add_argument("--json", type=Path, default=None,
                   help=f"output (default {DEFAULT_JSON.relative_to(REPO)}, controller_cassie.json for Cassie)")
    args = p.parse_args(argv)
    if not 0 < args.seconds <= 600:
        print(f"--seconds must be in (0, 600], got {args.seconds!r}", file=sys.stderr)
        return 2
    result = run(args.seconds, args.robot)
    _print(result)
    out = args.json or (DEFAULT_JSON if args.robot == "biped" else DEFAULT_JSON.with_name("controller_cassie.json"))
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
