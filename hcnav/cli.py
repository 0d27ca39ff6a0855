"""``hcnav``: the operator's command.

    hcnav demo [--port-base N] [--out DIR] [--rtf R] [--trace]  the main job: height_constrained over Zenoh
    hcnav up [--port-base N] [--robot sim]       start the three hosts on loopback (logs, state for ps/down;
                                                 --ros2: and the ROS 2 gateway; --robot biped|cassie|
                                                 udp:HOST:PORT|cassie-udp:HOST:PORT, robot_host/robots.py)
    hcnav ps [--port-base N] [--json]            what `up` started: pid, state, uptime, RSS, loop rates
    hcnav down [--port-base N]                   stop what `up` started, from any terminal
    hcnav logs HOST [-f] [-n N]                  a host's log as `up` wrote it
    hcnav topics [--duration S] [--json]         live topics: rate, size, latency p50/p99, hosts
    hcnav topics --hz TOPIC | --bw TOPIC         a topic's rate or bandwidth over a sliding window
    hcnav echo TOPIC [--count N] [--once] [--field a.b]  print decoded messages (or one field) of a topic
    hcnav goal X Y [--yaw RAD]                   send a navigation goal
    hcnav goal --cancel [--wait S]               cancel it: the robot stops in place
    hcnav param get|set|dump HOST [KEY [VALUE]]  a running host's parameters (set: live keys, validated)
    hcnav params dump HOST                       a parameter file: every key with its default, documented
    hcnav run SCENARIO [--inproc] [--seed N]     a scenario end to end: result.json, plots, messages.mcap
              [--robot biped|cassie]             (the simulated robot; docs/cassie.md)
    hcnav eval [--seeds 3]                       every paper scenario over seeds + the ablation, a table
    hcnav worlds --seed S --count N --out DIR    random scenario files, each solvable on the ground truth
    hcnav eval --worlds DIR [--limit K]          run every world of a folder, a table per world class
    hcnav walk ... [--robot cassie]              run the biped (or Cassie) closed loop at a fixed command
    hcnav map WORLD ...                          sweep the simulated sensors through a world, write the grid
    hcnav characterize [--quick] [--slopes ...]  measure the closed loop the planners plan for
    hcnav record [--out FILE.mcap]               record every topic to MCAP (Foxglove-readable)
    hcnav replay FILE.mcap [--rate R]            publish a recording back with its timing
    hcnav export-ros2 IN.mcap OUT.mcap           a recording as a rosbag2 MCAP (ROS 2 CDR; docs/ros2.md)
    hcnav view [--port 8765]                     live view server for Foxglove (or --snapshot ... --png)

Topic names are those of the topic table (``hcnav topics`` lists keys; names are e.g.
``control/cmd``, ``state/odom``, ``map/grid``).
"""

from __future__ import annotations

import argparse
import importlib
import sys

import messages as m


def fail(verb: str, message: object, code: int = 2) -> int:
    """Report a verb's error as ``hcnav VERB: MESSAGE`` on stderr and give its exit code (2: bad
    input, 1: the verb could not do its work), for ``return fail(...)``."""
    print(f"hcnav {verb}: {message}", file=sys.stderr)
    return code


def _bus_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot-id", default="cassie", help="robot id in the key expressions (default cassie)")
    p.add_argument("--port-base", type=int, default=None,
                   help="loopback layout starting at this port (default: deploy/loopback/operator.json5)")
    p.add_argument("--config", default=None, help="operator Zenoh config (JSON5)")


def _delegate(module: str, argv: list[str]) -> int:
    try:
        mod = importlib.import_module(module)
    except ImportError as exc:
        print(f"hcnav: this verb is not available in this build ({exc})", file=sys.stderr)
        return 2
    return mod.main(argv)


def _delegate_fn(module: str, function: str, argv: list[str]) -> int:
    try:
        mod = importlib.import_module(module)
    except ImportError as exc:
        print(f"hcnav: this verb is not available in this build ({exc})", file=sys.stderr)
        return 2
    return getattr(mod, function)(argv)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "walk":
        return _delegate("robot_host.walk", argv[1:])
    if argv and argv[0] == "map":
        return _delegate("hcnav.map_tool", argv[1:])
    if argv and argv[0] == "run":
        return _delegate("hcnav.run.main", argv[1:])
    if argv and argv[0] == "eval":
        return _delegate("hcnav.run.eval", argv[1:])
    if argv and argv[0] == "worlds":
        return _delegate("hcnav.worlds_gen", argv[1:])
    if argv and argv[0] == "characterize":
        return _delegate("hcnav.characterize.main", argv[1:])
    if argv and argv[0] == "export-ros2":
        return _delegate_fn("hcnav.export_ros2", "export_main", argv[1:])
    for verb, module in (("record", "hcnav.record"), ("replay", "hcnav.replay"), ("view", "hcnav.live_view")):
        if argv and argv[0] == verb:
            return _delegate_fn(module, {"record": "record_main", "replay": "replay_main", "view": "live_main"}[verb],
                                argv[1:])
    parser = argparse.ArgumentParser(prog="hcnav", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="verb", required=True)
    p = sub.add_parser("demo", help="the main job: the height-constrained scenario over Zenoh, result and plots")
    p.add_argument("--port-base", type=int, default=7447, help="first of three loopback ports (default 7447)")
    p.add_argument("--out", default=None, help="output folder (default out/demo)")
    p.add_argument("--rtf", type=float, default=1.0,
                   help="requested real-time factor (default 1.0, real time; lower it to slow the run down "
                        "when the machine cannot keep up)")
    p.add_argument("--trace", action="store_true", help="also write trace.json and waterfall.png (docs/run.md)")
    p = sub.add_parser("up", help="start robot_host, perception_host and planning_host on loopback")
    p.add_argument("--port-base", type=int, default=7447, help="first of three loopback ports (default 7447)")
    p.add_argument("--robot", default="sim",
                   help="robot backend: sim (default), biped or cassie (that robot simulated), "
                        "udp:HOST:PORT or cassie-udp:HOST:PORT (robot_host/robots.py)")
    p.add_argument("--cameras", default=None, metavar="HOST:PORT",
                   help="with udp: or cassie-udp:, the UDP simulator's camera link (its --cameras port; docs/cassie.md)")
    p.add_argument("--link-timeout-ms", type=float, default=None, metavar="MS",
                   help="with udp: or cassie-udp:, the robot's silence after which the bridge damps the motors "
                        "(default 10 ms; more for a lockstep simulator)")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    p.add_argument("--quiet", action="store_true", help="do not show the hosts' logs on this terminal")
    p.add_argument("--ros2", action="store_true",
                   help="also start the ROS 2 gateway (its ROS 2 side on port base + 3; docs/ros2.md)")
    p.add_argument("--trace", nargs="?", const="out/up-trace", default=None, metavar="DIR",
                   help="trace every host's message hops; on stop write DIR/trace.json and DIR/waterfall.png "
                        "(default DIR out/up-trace)")
    p = sub.add_parser("ps", help="the processes `hcnav up` started: pid, state, uptime, RSS, rates")
    p.add_argument("--port-base", type=int, default=None, help="only this hcnav up (default: every one)")
    p.add_argument("--robot-id", default="cassie", help="robot id in the key expressions (default cassie)")
    p.add_argument("--listen", type=float, default=1.5,
                   help="seconds to listen for the hosts' health reports (0: do not ask the bus)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p = sub.add_parser("down", help="stop the processes `hcnav up` started")
    p.add_argument("--port-base", type=int, default=None, help="only this hcnav up (default: every one)")
    p.add_argument("--timeout", type=float, default=5.0, help="seconds to wait before SIGKILL (default 5)")
    p = sub.add_parser("logs", help="a host's log as `hcnav up` wrote it")
    p.add_argument("host", help="robot_host, perception_host or planning_host (or ros2_gateway after up --ros2)")
    p.add_argument("--port-base", type=int, default=None, help="which hcnav up, when several run")
    p.add_argument("-f", "--follow", action="store_true", help="keep printing what the host writes")
    p.add_argument("-n", "--lines", type=int, default=50, help="last N lines first (default 50)")
    p = sub.add_parser("topics", help="list live topics with rate, size and latency; or one topic's --hz/--bw")
    _bus_args(p)
    p.add_argument("--duration", type=float, default=None,
                   help="listening time in seconds (default 3 for the list; until Ctrl-C with --hz/--bw)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--hz", metavar="TOPIC", default=None, help="this topic's rate over a sliding window, every second")
    p.add_argument("--bw", metavar="TOPIC", default=None, help="this topic's bandwidth over a sliding window")
    p.add_argument("--window", type=float, default=10.0, help="sliding window for --hz/--bw in seconds (default 10)")
    p.add_argument("--host", default="*", help="for per-host topics (health): which host")
    p = sub.add_parser("echo", help="print decoded messages of a topic")
    _bus_args(p)
    p.add_argument("topic", help=f"topic name, one of: {', '.join(sorted(m.TOPICS))}")
    p.add_argument("--count", type=int, default=None, help="stop after N messages")
    p.add_argument("--timeout", type=float, default=None, help="give up after this many seconds")
    p.add_argument("--host", default="*", help="for per-host topics (health): which host")
    p.add_argument("--once", action="store_true", help="print one message and exit (as --count 1)")
    p.add_argument("--field", default=None, help="print only this field: a dotted path, e.g. position_m.0")
    p = sub.add_parser("goal", help="send a navigation goal (world frame, metres), or --cancel the current one")
    _bus_args(p)
    p.add_argument("x", type=float, nargs="?", default=None)
    p.add_argument("y", type=float, nargs="?", default=None)
    p.add_argument("--yaw", type=float, default=None, help="goal heading in radians (optional)")
    p.add_argument("--cancel", action="store_true",
                   help="cancel the current goal: the robot stops in place (a goal_cancelled event)")
    p.add_argument("--wait", type=float, default=None, metavar="S",
                   help="wait up to S seconds for the planning host's answer event (goal_cancelled, ...)")
    p = sub.add_parser("param", help="read or change a running host's parameters")
    _bus_args(p)
    p.add_argument("op", choices=["get", "set", "dump"])
    p.add_argument("host", help="robot_host, perception_host, planning_host or ros2_gateway")
    p.add_argument("key", nargs="?", default=None, help="parameter, dotted in a section: mapper.voxel_size_m")
    p.add_argument("value", nargs="?", default=None, help="new value as JSON: 0.8, true, '\"zero\"'")
    p.add_argument("--timeout", type=float, default=5.0, help="seconds to wait for the host's reply (default 5)")
    p = sub.add_parser("params", help="parameter files: params dump HOST > FILE.json5 (every default)")
    p.add_argument("op", choices=["dump"])
    p.add_argument("host", help="robot_host, perception_host, planning_host or ros2_gateway")
    sub.add_parser("walk", help="biped (or --robot cassie) closed loop at a fixed command (see hcnav walk --help)")
    sub.add_parser("map", help="map a world along a path (see hcnav map --help)")
    sub.add_parser("run", help="run a scenario end to end (see hcnav run --help)")
    sub.add_parser("eval", help="every paper scenario over seeds plus the ablation, or --worlds DIR (see hcnav eval --help)")
    sub.add_parser("worlds", help="generate random solvable scenario files (see hcnav worlds --help)")
    sub.add_parser("record", help="record topics to MCAP (see hcnav record --help)")
    sub.add_parser("replay", help="publish an MCAP recording back onto Zenoh (see hcnav replay --help)")
    sub.add_parser("view", help="live 3D view for Foxglove, or a PNG snapshot of a recording (see --help)")
    sub.add_parser("export-ros2", help="convert a recording to a rosbag2 MCAP for ROS 2 (see --help)")
    sub.add_parser("characterize", help="measure feasible commands, X_cfeas, heuristics, vSLIP (see --help)")
    args = parser.parse_args(argv)

    if args.verb == "demo":
        from hcnav.demo import demo_main
        return demo_main(args.port_base, args.out, args.rtf, args.trace)
    if args.verb == "up":
        from hcnav.up import up_main
        return up_main(args.port_base, args.robot, args.duration, args.quiet, ros2=args.ros2, trace_dir=args.trace,
                       cameras=args.cameras, link_timeout_ms=args.link_timeout_ms)
    if args.verb in ("ps", "down", "logs"):
        from hcnav import ops as procs
        try:
            if args.verb == "ps":
                return procs.ps_main(args.port_base, args.robot_id, args.listen, args.json)
            if args.verb == "down":
                return procs.down_main(args.port_base, args.timeout)
            return procs.logs_main(args.host, args.port_base, args.follow, args.lines)
        except procs.OpsError as exc:
            print(f"hcnav {args.verb}: {exc}", file=sys.stderr)
            return 1
    if args.verb in ("param", "params"):
        from hcnav import params_tool
        if args.verb == "params":
            return params_tool.params_dump_main(args.host)
        return params_tool.param_main(args.op, args.host, args.key, args.value, args.robot_id, args.port_base,
                                      args.config, args.timeout)
    from hcnav import operator_tools as ops
    if args.verb == "topics":
        if args.hz and args.bw:
            parser.error("choose one of --hz and --bw")
        if args.hz or args.bw:
            return ops.hz_main(args.robot_id, args.hz or args.bw, args.window, args.duration, bool(args.bw),
                               args.host, args.port_base, args.config, args.json)
        return ops.topics_main(args.robot_id, 3.0 if args.duration is None else args.duration, args.port_base,
                               args.config, args.json)
    if args.verb == "echo":
        return ops.echo_main(args.robot_id, args.topic, 1 if args.once else args.count, args.host, args.port_base,
                             args.config, args.timeout, args.field)
    if args.verb == "goal":
        if args.cancel and (args.x is not None or args.yaw is not None):
            parser.error("goal --cancel takes no X Y or --yaw")
        if not args.cancel and (args.x is None or args.y is None):
            parser.error("goal needs X Y (or --cancel)")
        return ops.goal_main(args.robot_id, args.x, args.y, args.yaw, args.port_base, args.config,
                             cancel=args.cancel, wait_s=args.wait)
    parser.error(f"unknown verb {args.verb}")
    return 2


if __name__ == "__main__":
    sys.exit(main())
