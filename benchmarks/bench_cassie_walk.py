"""Cassie walking under its own 2 kHz controller: tracking, estimator error and tick cost.

    python benchmarks/bench_cassie_walk.py [--schedule benchmarks/cassie_sequence.json]
        [--seconds 20] [--acceptance 30] [--flips 8] [--json benchmarks/results/cassie_walk.json]

Runs the scripted command sequence (default: 2 s stepping in place at 1.0 m, 0.5 m/s forward,
0.2 m/s lateral, 0.3 rad/s turning, 0.3 m/s while crouching to 0.65 m, then rising to 0.9 m)
in ``ClosedLoopSim(robot="cassie")`` and reports:

- time without falling;
- per schedule segment, from 1.5 s after its start (the rate limits' transient) to its end: mean
  ground-truth velocity in the heading frame, yaw rate and pelvis height, and their errors
  against the command (height: the pelvis origin above the flat ground), and the mean |error|
  against the controller's rate-limited targets (a crouch of 0.35 m at 0.12 m/s takes 2.9 s);
- the estimator against MuJoCo's truth over the whole run: mean, p95 and max of |error| of the
  walking height and the heading-frame velocity;
- the cost of one tick: wall time of ``controller.tick`` (estimator + controller) and of the whole
  ``ControlLoop.tick`` (sensors, controller, motor drivers, ``mj_step``), p50/p99, and the
  controller tick's thread CPU time (without the time the OS gave other processes).

``--acceptance S`` also walks each of issue 16's fixed commands for S seconds from standing
(mean velocity and height over the last half) and reports falls and errors.

``--flips N`` also walks 20 s of sideways commands that change sign every 0.4 to 0.6 s
(``robot_host.cassie_schedules``, seeds 1 to N, |vy| up to 0.3 m/s, the height from 1.0 to
0.65 m and back), standing in place and at 0.3 m/s forward, and reports falls, the lateral
sway and drift against the commands, the largest lateral velocity and feet separation.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

from messages import WalkCommand
from robot_host.cassie_controller import CassieControllerConfig
from robot_host.cassie_schedules import walk_flipping_sideways
from robot_host.sim import ClosedLoopSim, CommandSchedule

REPO = Path(__file__).resolve().parents[1]
DEFAULT_SCHEDULE = REPO / "benchmarks" / "cassie_sequence.json"
DEFAULT_JSON = REPO / "benchmarks" / "results" / "cassie_walk.json"
SETTLE_S = 1.5
ACCEPTANCE = ((0.5, 0.0, 1.0, 0.0), (1.0, 0.0, 0.95, 0.0), (-0.4, 0.0, 0.85, 0.0),
              (0.0, 0.3, 0.85, 0.0), (0.3, 0.0, 0.7, 0.0), (0.0, 0.0, 1.0, math.radians(20.0)))


def _stats(x) -> dict[str, float]:
    a = np.abs(np.asarray(x, dtype=float))
    return {"mean": float(a.mean()), "p95": float(np.percentile(a, 95)), "max": float(a.max())}


def _us(ns) -> dict[str, float]:
    us = np.asarray(ns, dtype=float) / 1000.0
    return {"p50_us": float(np.percentile(us, 50)), "p99_us": float(np.percentile(us, 99)),
            "mean_us": float(us.mean())}


def run_sequence(schedule: CommandSchedule, seconds: float) -> dict:
    first = schedule.entries[0][1]
    sim = ClosedLoopSim(robot="cassie", cassie_config=CassieControllerConfig(initial_height_m=first.qz_m))
    sim.set_schedule(schedule)
    ctl, d, pelvis = sim.controller, sim.data, sim._pelvis_id
    tick_ns: list[int] = []
    tick_cpu_ns: list[int] = []
    inner = ctl.tick

    def timed(reading):
        t0, c0 = time.perf_counter_ns(), time.thread_time_ns()
        tau = inner(reading)
        tick_cpu_ns.append(time.thread_time_ns() - c0)
        tick_ns.append(time.perf_counter_ns() - t0)
        return tau

    ctl.tick = timed
    loop_ns, rows = [], []
    n = round(seconds / sim.model.opt.timestep)
    for _ in range(n):
        t0 = time.perf_counter_ns()
        sim.loop.tick()
        loop_ns.append(time.perf_counter_ns() - t0)
        sim.steps_run += 1
        if sim.steps_run % 4:
            continue
        sim.monitor.check(d)
        if sim.monitor.fallen:
            break
        xmat = d.xmat[pelvis]
        yaw = math.atan2(xmat[3], xmat[0])
        c, s = math.cos(yaw), math.sin(yaw)
        v = (c * d.qvel[0] + s * d.qvel[1], -s * d.qvel[0] + c * d.qvel[1])
        est = ctl.last_state
        tgt = ctl.targets
        rows.append((d.time, v[0], v[1], float(xmat[6:9] @ d.qvel[3:6]), float(d.xpos[pelvis][2]),
                     est.vel_mps[0], est.vel_mps[1], est.q_z_m, tgt[0], tgt[1], tgt[3], tgt[2]))
    a = np.array(rows)
    segments = []
    bounds = [t for t, _ in schedule.entries] + [seconds]
    for (start, cmd), end in zip(schedule.entries, bounds[1:]):
        w = a[(a[:, 0] > start + SETTLE_S) & (a[:, 0] <= end)]
        if len(w) == 0:
            continue
        mean = w[:, 1:5].mean(axis=0)
        vs_target = np.abs(w[:, 1:5] - w[:, 8:12]).mean(axis=0)
        segments.append({
            "from_s": start + SETTLE_S, "to_s": end,
            "command": [cmd.vx_mps, cmd.vy_mps, cmd.yaw_rate_radps, cmd.qz_m],
            "mean_vx_mps": mean[0], "mean_vy_mps": mean[1], "mean_yaw_rate_radps": mean[2],
            "mean_height_m": mean[3],
            "error_vx_mps": mean[0] - cmd.vx_mps, "error_vy_mps": mean[1] - cmd.vy_mps,
            "error_yaw_rate_radps": mean[2] - cmd.yaw_rate_radps, "error_height_m": mean[3] - cmd.qz_m,
            "mean_abs_error_vs_target": dict(zip(("vx_mps", "vy_mps", "yaw_rate_radps", "height_m"),
                                                 vs_target.tolist()))})
    return {
        "seconds": seconds, "fell": sim.monitor.fallen, "fall_time_s": sim.monitor.fall_time_s,
        "time_without_fall_s": float(sim.monitor.fall_time_s if sim.monitor.fallen else d.time),
        "fall_events": [e.reason + " " + "/".join(e.geoms) for e in sim.monitor.events if e.kind == "fall"],
        "steps": ctl.steps_taken, "segments": segments,
        "estimator_error": {"height_m": _stats(a[:, 7] - a[:, 4]), "vx_mps": _stats(a[:, 5] - a[:, 1]),
                            "vy_mps": _stats(a[:, 6] - a[:, 2])},
        "controller_tick": _us(tick_ns), "controller_tick_cpu": _us(tick_cpu_ns), "loop_tick": _us(loop_ns),
    }


def run_acceptance(seconds: float) -> list[dict]:
    out = []
    for vx, vy, qz, wz in ACCEPTANCE:
        sim = ClosedLoopSim(robot="cassie", cassie_config=CassieControllerConfig(initial_height_m=1.0))
        sim.set_command(WalkCommand(vx, vy, qz, wz))
        s = sim.run(seconds, average_from_s=seconds / 2)
        out.append({"command": [vx, vy, qz, wz], "fell": s.fell, "fall_time_s": s.fall_time_s,
                    "mean_vx_mps": s.mean_vx_mps, "mean_vy_mps": s.mean_vy_mps,
                    "mean_yaw_rate_radps": s.mean_yaw_rate_radps, "mean_height_m": s.mean_height_m})
        r = out[-1]
        print(f"  c = ({vx:+.2f}, {vy:+.2f}, {qz:.2f}, {math.degrees(wz):+.0f} deg/s): "
              f"{'FELL at %.2f s' % s.fall_time_s if s.fell else 'no fall'}  vx {r['mean_vx_mps']:+.3f} "
              f"vy {r['mean_vy_mps']:+.3f} yaw rate {math.degrees(r['mean_yaw_rate_radps']):+.1f} deg/s "
              f"height {r['mean_height_m']:.3f}")
    return out


def run_flips(n_seeds: int, vx_values=(0.0, 0.3)) -> list[dict]:
    out = []
    for vx in vx_values:
        for seed in range(1, n_seeds + 1):
            w = walk_flipping_sideways(seed, vx_mps=vx)
            out.append({"seed": seed, "vx_mps": vx, "fell": w.fell, "fall_time_s": w.fall_time_s,
                        "sway_m": w.sway_m, "max_abs_drift_m": w.max_abs_drift_m,
                        "max_abs_vy_mps": w.max_abs_vy_mps, "max_separation_m": w.max_separation_m,
                        "touchdowns": w.touchdowns})
            print(f"  seed {seed}, vx {vx:+.1f}: {'FELL at %.2f s' % w.fall_time_s if w.fell else 'no fall'}"
                  f"  sway {w.sway_m:.3f} m  drift {w.max_abs_drift_m:.3f} m  |vy| max {w.max_abs_vy_mps:.3f} m/s"
                  f"  feet separation max {w.max_separation_m:.3f} m")
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--schedule", type=Path, default=DEFAULT_SCHEDULE)
    p.add_argument("--seconds", type=float, default=20.0)
    p.add_argument("--acceptance", type=float, default=0.0, help="seconds per fixed command (0: skip)")
    p.add_argument("--flips", type=int, default=0, help="seeds of the changing sideways commands (0: skip)")
    p.add_argument("--json", type=Path, default=DEFAULT_JSON)
    args = p.parse_args(argv)
    result = run_sequence(CommandSchedule.from_json(args.schedule), args.seconds)
    print(f"sequence {args.schedule.name}: {'FELL at %.2f s' % result['fall_time_s'] if result['fell'] else 'no fall'}"
          f" in {args.seconds:.0f} s, {result['steps']} steps")
    for s in result["segments"]:
        print(f"  [{s['from_s']:4.1f}, {s['to_s']:4.1f}] s  vx {s['mean_vx_mps']:+.3f} ({s['error_vx_mps']:+.3f})  "
              f"vy {s['mean_vy_mps']:+.3f} ({s['error_vy_mps']:+.3f})  yaw rate {s['mean_yaw_rate_radps']:+.3f} "
              f"({s['error_yaw_rate_radps']:+.3f})  height {s['mean_height_m']:.3f} ({s['error_height_m']:+.3f})")
    e = result["estimator_error"]
    print(f"  estimator |error| mean/p95/max: height {e['height_m']['mean']*1000:.1f}/{e['height_m']['p95']*1000:.1f}/"
          f"{e['height_m']['max']*1000:.1f} mm, vx {e['vx_mps']['mean']:.3f}/{e['vx_mps']['p95']:.3f}/{e['vx_mps']['max']:.3f}"
          f" m/s, vy {e['vy_mps']['mean']:.3f}/{e['vy_mps']['p95']:.3f}/{e['vy_mps']['max']:.3f} m/s")
    print(f"  controller tick p50 {result['controller_tick']['p50_us']:.0f} us p99 {result['controller_tick']['p99_us']:.0f} us"
          f" (thread CPU p50 {result['controller_tick_cpu']['p50_us']:.0f} us p99 {result['controller_tick_cpu']['p99_us']:.0f} us);"
          f" whole loop tick p50 {result['loop_tick']['p50_us']:.0f} us p99 {result['loop_tick']['p99_us']:.0f} us")
    if args.acceptance > 0:
        print(f"fixed commands, {args.acceptance:.0f} s each from standing at 1.0 m:")
        result["acceptance"] = run_acceptance(args.acceptance)
    if args.flips > 0:
        print(f"sideways commands changing sign every 0.4 to 0.6 s, 20 s, seeds 1 to {args.flips}:")
        result["flips"] = run_flips(args.flips)
    result["machine"] = {"platform": platform.platform(), "cpus": os.cpu_count(),
                         "load_average": os.getloadavg()[0]}
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=2) + "\n")
    return 1 if result["fell"] else 0


if __name__ == "__main__":
    sys.exit(main())
