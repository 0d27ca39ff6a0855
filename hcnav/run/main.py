"""``hcnav run SCENARIO_OR_FILE``: a scenario end to end, with a result, plots and a message log.

    hcnav run height_constrained [--inproc] [--seed N] [--no-feasible-set] [--rtf R] [--out DIR]
              [--fault SPEC ...] [--time-limit S] [--trace] [--robot biped|cassie]
              [--no-compute-delay | --measured-compute-delay] [--compute-budget HOST/NAME=S ...]

By default robot_host, perception_host and planning_host run as three processes over Zenoh on
loopback, on the simulation clock owned by the robot host (``--rtf``: real-time factor, 0 = as fast
as possible). ``--robot`` picks the simulated robot (the knee biped, the default, or Cassie;
docs/cassie.md). ``--inproc`` runs the same hosts in one process in lockstep, latency-faithful: the
planners and the map cost their compute budgets of simulated time (``runner.COMPUTE_BUDGETS_S``;
``--no-compute-delay`` for plain lockstep). ``--trace`` adds ``trace.json`` and ``waterfall.png``
(docs/run.md). The output folder gets
``result.json``, ``speeds_height.png`` (planned vs actual speeds and walking height with the
admissible height, paper Figs. 8-11), ``topdown.png`` (map, global path, local plans, trajectory,
Fig. 7) and ``messages.mcap`` (every message; open it in Foxglove or replay it with ``hcnav replay``).
Exit code 0 when the robot reached the goal without a fall or a collision, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from hcnav.cli import fail
from hcnav.run.metrics import (GAIT_CYCLE_S, clearances, fault_figures, path_length, percentiles, share_inside,
                               solve_samples)
from hcnav.run.plots import plot_speeds_height, plot_topdown
from hcnav.run.runner import RunOptions, run_inproc, run_zenoh, start_offset
from hcnav.run.supervisor import Supervisor
from robot_host.robots import ROBOTS

REPO = Path(__file__).resolve().parents[2]


def _true_height_fn(scenario):
    from simworld.world_truth import ground_truth

    x0, x1 = scenario.map_extent.x_range_m
    y0, y1 = scenario.map_extent.y_range_m
    res = 0.1
    shape = (int(math.ceil((y1 - y0) / res)), int(math.ceil((x1 - x0) / res)))
    truth = ground_truth(scenario, (x0, y0), res, shape)

    def fn(xy: np.ndarray) -> np.ndarray:
        col = np.floor((xy[:, 0] - x0) / res).astype(int)
        row = np.floor((xy[:, 1] - y0) / res).astype(int)
        ok = (row >= 0) & (row < shape[0]) & (col >= 0) & (col < shape[1])
        out = np.full(len(xy), np.nan)
        out[ok] = truth.admissible_height_m[row[ok], col[ok]]
        return out

    return fn


def build_result(opts: RunOptions, scenario, sup: Supervisor, run_info: dict) -> dict:
    from closed_loop_data import closed_loop_data_path, load_closed_loop_data, robot_data_dir

    log = sup.log
    odom = np.array(log.odom, dtype=float) if log.odom else np.zeros((0, 7))
    heights = np.interp(odom[:, 0], [r[0] for r in log.state], [r[1] for r in log.state]) if log.state and len(odom) else np.zeros(len(odom))
    cmds = np.array(log.commands, dtype=float) if log.commands else np.zeros((0, 6))
    try:
        data = load_closed_loop_data(closed_loop_data_path(
            0.0, Path(opts.data_dir) if opts.data_dir else robot_data_dir(opts.robot)))
    except ValueError:
        data = None
    falls = [e for _, e in log.events if e.kind.value == "fall"]
    collisions = [e for _, e in log.events if e.kind.value == "collision"]
    sent = sup.goal_sent_s
    latency = cmds[:, 0] - cmds[:, 5] if len(cmds) else np.zeros(0)
    latency = latency[np.isfinite(latency)]
    span = {k: max(log.last_stamp[k] - log.first_stamp[k], 1e-9) for k in log.counts}
    success = sup.outcome == "goal_reached" and not falls and not collisions
    state = np.array([[r[0], r[7], r[8]] for r in log.state], dtype=float) if log.state else np.zeros((0, 3))
    run_info = dict(run_info)
    response = fault_figures(odom, state, [(t, e.kind.value) for t, e in log.events],
                             run_info.pop("applied_faults", []), sup.end_s, sup.outcome == "goal_reached",
                             np.array(log.robot_loop, dtype=float).reshape(-1, 3))
    return {
        "scenario": scenario.name, "robot": opts.robot, "seed": opts.seed, "start_offset": list(start_offset(opts.seed)),
        "faults": list(opts.faults), "fault_response": response,
        "use_feasible_set": opts.use_feasible_set, "success": success, "outcome": sup.outcome,
        "time_to_goal_s": (sup.end_s - sent) if success and sent is not None else None,
        "falls": len(falls), "collisions": [{"t_s": e.event_time_s, "geoms": list(e.geoms), "detail": e.detail}
                                            for e in collisions],
        **clearances(scenario, odom, heights),
        "path_length_m": path_length(odom),
        "path_length_gait_m": path_length(odom, GAIT_CYCLE_S),
        "final_xy_m": [float(v) for v in odom[-1, 1:3]] if len(odom) else None,
        "final_distance_to_goal_m": (float(np.hypot(*(odom[-1, 1:3] - np.asarray(scenario.goal_xy_m))))
                                     if len(odom) else None),
        "share_commands_in_X_cfeas": share_inside(data, cmds),
        "planner_solve_time_ms": {"local": percentiles([p[3] for p in log.local_plans], 1e3),
                                  "reactive": percentiles(log.reactive_solve_s, 1e3),
                                  "reactive_fallbacks": sum(s == "fallback" for s in log.reactive_status)},
        "solve_times_ms": {"local": solve_samples([p[3] for p in log.local_plans]),
                           "reactive": solve_samples(log.reactive_solve_s)},
        "message_rates_hz": {k: (log.counts[k] - 1) / span[k] for k in sorted(log.counts) if log.counts[k] > 1},
        "pipeline_latency_depth_to_command_s": percentiles(latency),
        **robot_figures(run_info.get("host_counters", {}).get("robot_host") or log.health.get("robot_host", {}),
                        run_info.get("mode")),
        "events": [{"t_s": e.event_time_s, "kind": e.kind.value, "detail": e.detail, "geoms": list(e.geoms)}
                   for _, e in log.events],
        **run_info,
    }


def robot_figures(counters: dict, mode: str | None) -> dict:
    """``command_age_s`` and ``robot_loop`` from the robot host's health counters."""
    age = None
    if counters.get("cmd_age_count"):
        age = {"count": int(counters["cmd_age_count"]),
               **{k: counters[f"cmd_age_us_{k}"] * 1e-6 for k in ("p50", "p99", "max")}}
    ticks = counters.get("control_ticks")
    threaded = mode != "inproc"  # in-process the loop is lockstep: no deadlines to miss
    misses = counters.get("deadline_misses") if threaded else None
    loop = {"ticks": ticks, "deadline_misses": misses,
            "deadline_miss_share": misses / ticks if misses is not None and ticks else None,
            **{f"period_us_{k}": counters.get(f"loop_period_us_{k}") if threaded else None
               for k in ("p50", "p99", "max")}}
    return {"command_age_s": age, "robot_loop": loop}


def _override(text: str) -> tuple[str, object]:
    key, sep, value = text.partition("=")
    if not sep:
        raise SystemExit(f"hcnav run: --planner wants KEY=VALUE, got {text!r}")
    try:
        return key, json.loads(value)
    except ValueError:
        return key, value


def _factor(value) -> str:
    return "-" if value is None else f"{value:.2f}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hcnav run", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("scenario", help="a shipped scenario name (scenarios/*.toml) or a scenario file")
    parser.add_argument("--inproc", action="store_true", help="all hosts in one process on the simulated clock")
    parser.add_argument("--robot", choices=ROBOTS, default=ROBOTS[0], help="simulated robot (default biped)")
    parser.add_argument("--seed", type=int, default=0, help="0 = nominal start; others perturb the start pose")
    parser.add_argument("--no-feasible-set", action="store_true", help="plan without X_cfeas (the paper's ablation)")
    parser.add_argument("--rtf", type=float, default=1.0, help="real-time factor over Zenoh (0 = as fast as possible)")
    parser.add_argument("--out", default=None, help="output folder (default out/run-<scenario>-<seed>)")
    parser.add_argument("--port-base", type=int, default=7547, help="loopback ports for the three hosts")
    parser.add_argument("--data-dir", default=None, help="closed-loop data folder (default: the robot's own, closed_loop_data/data for the "
                        "biped, closed_loop_data/cassie for Cassie)")
    parser.add_argument("--no-record", action="store_true", help="do not write messages.mcap")
    parser.add_argument("--planner", action="append", default=[], metavar="KEY=VALUE",
                        help="override a planning_host parameter (e.g. r_robot_m=0.4, initial_velocity=measured)")
    parser.add_argument("--time-limit", type=float, default=None, metavar="S",
                        help="end the run S simulation seconds after the goal (default: the scenario's limit)")
    parser.add_argument("--no-compute-delay", action="store_true",
                        help="--inproc: computing costs no simulated time (plain lockstep; replays of older recordings)")
    parser.add_argument("--measured-compute-delay", action="store_true",
                        help="--inproc: delay by the measured compute time instead of the budgets (not deterministic)")
    parser.add_argument("--compute-budget", action="append", default=[], metavar="HOST/NAME=S",
                        help="--inproc: set one compute budget, e.g. planning_host/global=0.05 or "
                             "perception_host/sensors/depth=0.01 (see docs/run.md)")
    parser.add_argument("--over-udp", choices=("lockstep", "realtime"), default=None,
                        help="the robot in its UDP simulator (robot_host.udp_sim / cassie_udp_sim, with its simulated "
                             "cameras), the robot host bridging to it over the robot's UDP packets: lockstep (as fast "
                             "as the link answers; --rtf does not apply) or realtime (docs/run.md)")
    parser.add_argument("--trace", action="store_true",
                        help="write trace.json (Chrome/Perfetto) and waterfall.png: every message's hops")
    parser.add_argument("--fault", action="append", default=[], metavar="SPEC",
                        help="inject a fault (repeatable): kill:HOST@T, restart:HOST@T, pause:HOST@T+D, "
                             "partition:HOST@T+D, hog:CORE@T+D, drop:TOPIC=P, delay:TOPIC=S, drift:R "
                             "(see docs/faults.md)")
    args = parser.parse_args(argv)
    from robot_host.robot_node import resolve_scenario

    try:
        scenario = resolve_scenario(args.scenario)
    except ValueError as exc:
        return fail("run", exc, 2)
    if args.over_udp and args.inproc:
        return fail("run", "--over-udp runs the hosts over Zenoh: it contradicts --inproc", 2)
    tag = f"{scenario.name}-s{args.seed}" + ("" if args.robot == ROBOTS[0] else f"-{args.robot}") + ("-udp" if args.over_udp else "") + ("-nofs" if args.no_feasible_set else "") + ("-inproc" if args.inproc else "") + (
        "-nodelay" if args.inproc and args.no_compute_delay else "")
    out = Path(args.out) if args.out else REPO / "out" / f"run-{tag}"
    opts = RunOptions(scenario=args.scenario, out=out, inproc=args.inproc, seed=args.seed,
                      use_feasible_set=not args.no_feasible_set, rtf=args.rtf, port_base=args.port_base,
                      data_dir=args.data_dir, record=not args.no_record, faults=tuple(args.fault),
                      planning_overrides=tuple(_override(kv) for kv in args.planner),
                      compute_delay="off" if args.no_compute_delay else (
                          "measured" if args.measured_compute_delay else "budget"),
                      compute_budgets=tuple(args.compute_budget), trace=args.trace, robot=args.robot,
                      udp=args.over_udp or "")
    if args.no_compute_delay and (args.measured_compute_delay or args.compute_budget):
        return fail("run", "--no-compute-delay contradicts --measured-compute-delay / --compute-budget", 2)
    from hcnav.run.runner import compute_delay

    try:
        compute_delay(opts)
    except ValueError as exc:
        return fail("run", exc, 2)
    out.mkdir(parents=True, exist_ok=True)
    from runtime.faults import FaultError, parse_faults

    try:
        parse_faults(list(args.fault))
    except FaultError as exc:
        return fail("run", exc, 2)
    time_limit_s = scenario.time_limit_s if args.time_limit is None else args.time_limit
    if not (math.isfinite(time_limit_s) and time_limit_s > 0):
        return fail("run", f"--time-limit must be a positive number of seconds, got {args.time_limit!r}", 2)
    sup = Supervisor(scenario.goal_xy_m, time_limit_s)
    mode = "in one process" if args.inproc else "as three processes over Zenoh"
    if args.over_udp:
        mode += f", the robot behind its UDP link ({args.over_udp})"
    if args.inproc:
        mode += {"off": " (no compute delay)", "measured": " (measured compute delay)",
                 "budget": " (compute budgets)"}[opts.compute_delay]
    print(f"hcnav run: {scenario.name} on the {args.robot} (seed {args.seed}{', no X_cfeas' if args.no_feasible_set else ''}) {mode}; "
          f"goal {scenario.goal_xy_m}, limit {time_limit_s:.0f} s", flush=True)
    started = time.monotonic()
    try:
        info = run_inproc(opts, scenario, sup) if args.inproc else run_zenoh(opts, scenario, sup)
    except (RuntimeError, ValueError) as exc:
        return fail("run", f"failed: {exc}", 2)
    result = build_result(opts, scenario, sup, info)
    (out / "result.json").write_text(json.dumps(result, indent=2, default=float))
    title = f"{scenario.name}, seed {args.seed}{', no X_cfeas' if args.no_feasible_set else ''}: {sup.outcome}"
    plot_speeds_height(sup.log, _true_height_fn(scenario), out / "speeds_height.png", title)
    plot_topdown(sup.log, scenario, out / "topdown.png", title)
    print(f"{'SUCCESS' if result['success'] else 'FAILURE'}: {sup.outcome}; time to goal "
          f"{result['time_to_goal_s']}; falls {result['falls']}; collisions {len(result['collisions'])}; "
          f"min clearance ground {result['min_ground_clearance_m']}, ceiling {result['min_ceiling_clearance_m']}; "
          f"real-time factor {_factor(result.get('real_time_factor'))}; {time.monotonic() - started:.0f} s wall",
          flush=True)
    print(f"result: {out / 'result.json'}\nplots: {out / 'speeds_height.png'}, {out / 'topdown.png'}"
          + (f"\nmessages: {out / 'messages.mcap'}" if opts.record else "")
          + (f"\ntrace: {out / 'trace.json'} (chrome://tracing, ui.perfetto.dev), {out / 'waterfall.png'}"
             if opts.trace else ""))
    return 0 if result["success"] else 1


if __name__ == "__main__":
    sys.exit(main())
