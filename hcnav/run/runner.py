"""Run one scenario: in-process (lockstep, simulated clock) or as three processes over Zenoh.

Both modes build the same host nodes with the same parameters (``host_params``); over Zenoh each
host is its own process started from a per-run config file, the robot host owns the simulation
clock (``--rtf``) and the supervisor follows it.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from closed_loop_data import robot_data_dir
from planning_host.params import ROBOT_BODIES, ROBOT_SOLVERS
from runtime.config import default_config_path, load_host_config, loopback_endpoints
from hcnav.run.supervisor import Supervisor


@dataclass(frozen=True)
class RunOptions:
    scenario: str
    out: Path
    inproc: bool = False
    seed: int = 0
    use_feasible_set: bool = True
    rtf: float = 1.0
    port_base: int = 7547
    data_dir: str | None = None
    depth_rate_hz: float = 15.0
    solver: str | None = None  # None: the planning host's default (planning_host.params)
    wall_timeout_s: float = 3600.0
    record: bool = True
    faults: tuple[str, ...] = ()
    planning_overrides: tuple = ()  # (key, value) pairs for planning_host params (experiments)
    compute_delay: str = "budget"  # in-process: "budget" (COMPUTE_BUDGETS_S), "measured" or "off"
    compute_budgets: tuple[str, ...] = ()  # HOST/TASK=S or HOST/TOPIC=S over the table
    trace: bool = False  # write trace.json and waterfall.png (runtime.trace)
    robot: str = "biped"  # the simulated robot (robot_host.sim.ROBOTS)
    # Over Zenoh: "" simulates the robot in the robot host; "lockstep" or "realtime" runs the robot's
    # UDP simulator (robot_host.udp_sim / cassie_udp_sim) in its own process with the scenario's
    # world and its simulated cameras (robot_host.sim_cameras), the robot host bridging to it over
    # the robot's UDP packets as to the robot (docs/run.md, "Over the robot's UDP link")
    udp: str = ""


# Compute budgets of the latency-faithful in-process runs (runtime.inproc.ComputeDelay), seconds per
# run, from the measured compute times of this code on the 2-core development machine (docs/run.md
# gives the figures behind each): a periodic task (host, task) or a subscription's handlers
# (host, topic) keep their host busy this long, and what they publish goes out at the end.
COMPUTE_BUDGETS_S = {
    ("planning_host", "global"): 0.16,  # A* + local plan (N = 36)
    ("planning_host", "reactive"): 0.02,  # reactive plan (N = 6) and the command
    ("perception_host", "map"): 0.06,  # 2.5D grid from the voxel map
    ("perception_host", "voxels"): 0.01,  # map/voxels export for the viewers
    ("perception_host", "sensors/depth"): 0.012,  # one depth frame into the voxel map
}


def compute_delay(opts: RunOptions):
    """The ``ComputeDelay`` of an in-process run (None with ``compute_delay="off"``)."""
    from runtime.inproc import ComputeDelay

    if opts.compute_delay not in ("budget", "measured", "off"):
        raise ValueError(f"compute_delay must be budget, measured or off, got {opts.compute_delay!r}")
    if opts.compute_delay == "off":
        return None
    import messages as m

    table = ComputeDelay({k: v for k, v in COMPUTE_BUDGETS_S.items() if k[1] not in m.TOPICS},
                         {k: v for k, v in COMPUTE_BUDGETS_S.items() if k[1] in m.TOPICS})
    return ComputeDelay.from_specs(opts.compute_budgets, measured=opts.compute_delay == "measured", base=table)


def start_offset(seed: int) -> tuple[float, float, float]:
    """Seed 0: the scenario's start; others: +-0.1 m and +-5 deg perturbations (seeded)."""
    if seed == 0:
        return (0.0, 0.0, 0.0)
    rng = np.random.default_rng(seed)
    return (float(rng.uniform(-0.1, 0.1)), float(rng.uniform(-0.1, 0.1)), float(rng.uniform(-5.0, 5.0)))


def host_params(opts: RunOptions, scenario) -> dict[str, dict]:
    from simworld.worlds import terrain_profile

    from runtime.faults import parse_faults

    plan = parse_faults(list(opts.faults), opts.seed)
    # each robot plans on its own measured sets (closed_loop_data.robot_data_dir) unless told
    data_dir = str(opts.data_dir) if opts.data_dir else str(robot_data_dir(opts.robot))
    solver = opts.solver or ROBOT_SOLVERS.get(opts.robot)  # the run's, else the robot's own, else the default
    planning = {"use_feasible_set": opts.use_feasible_set, **({"solver": solver} if solver else {})}
    planning.update(ROBOT_BODIES[opts.robot])  # the robot's body (knee point), then the run's overrides
    planning["data_dir"] = data_dir
    planning.update(dict(opts.planning_overrides))
    # The robot's command gate projects onto the same X_cfeas as the planner; the ablation
    # (--no-feasible-set) turns both off, or the gate would quietly repair the planner's commands.
    if not opts.use_feasible_set:
        gate = {"feasible_set": "none"}
    else:
        gate = {"feasible_set": data_dir}
    return {
        "robot_host": {"scenario": opts.scenario, "robot": opts.robot, "depth_rate_hz": opts.depth_rate_hz, "gate": gate,
                       "start_offset": list(start_offset(opts.seed)),
                       "tracking_camera": {"seed": opts.seed, "pos_drift_m_per_sqrt_s": plan.odom_drift,
                                           "yaw_drift_rad_per_sqrt_s": plan.odom_drift},
                       "depth_camera": {"seed": opts.seed},
                       "real_time_factor": opts.rtf,
                       # over Zenoh the simulation starts once the other hosts and the operator are
                       # up (RobotHostParams.start_after_hosts); in one process it is lockstep anyway
                       "start_after_hosts": ["perception_host", "planning_host", "operator"]},
        "perception_host": {"mapper": {"terrain_profile": terrain_profile(scenario)}},
        "planning_host": planning,
    }


def _node(host: str, params: dict):
    """A fresh node for ``host`` built from the run's parameters (start and restart)."""
    if host == "robot_host":
        from robot_host.robot_node import RobotHostParams, RobotSimNode

        raw = params["robot_host"]
        return RobotSimNode(RobotHostParams.from_dict({**raw, "start_offset": tuple(raw["start_offset"])}))
    if host == "perception_host":
        from perception_host.perception_node import PerceptionHostParams, PerceptionNode

        return PerceptionNode(PerceptionHostParams.from_dict(params["perception_host"]))
    from planning_host.planning_node import PlanningHostParams, PlanningNode

    return PlanningNode(PlanningHostParams.from_dict(params["planning_host"]))


def run_inproc(opts: RunOptions, scenario, supervisor: Supervisor) -> dict:
    """Lockstep run. ``kill`` removes a host: its tasks stop at once and every peer sees its
    liveliness go, as the Zenoh runtime reports a killed process's token disappearing; ``restart``
    adds a fresh node for the host, which starts with no state, like a restarted process."""
    from runtime.inproc import InProcessRuntime

    from runtime.faults import ReceiverFaults, parse_faults

    params = host_params(opts, scenario)
    delay = compute_delay(opts)
    runtime = InProcessRuntime([_node(h, params) for h in ("robot_host", "perception_host", "planning_host")]
                               + [supervisor], compute_delay=delay, trace=opts.trace, keep_log=False)
    plan = parse_faults(list(opts.faults), opts.seed)

    def install_faults(ctx) -> None:
        if plan.drop or plan.delay:
            ctx.install_faults(ReceiverFaults(plan.drop, plan.delay, opts.seed))

    for ctx in runtime.contexts.values():
        install_faults(ctx)
    pending = list(plan.host_faults)
    applied: list[dict] = []
    if any(f.action in ("pause", "partition", "hog") for f in pending):
        raise ValueError("pause, partition and hog faults need separate processes: run without --inproc")
    recorder = None
    if opts.record:
        from hcnav.record import McapRecorder

        recorder = McapRecorder(str(opts.out / "messages.mcap"))
        recorder.attach(runtime)  # with the tick of each message: exact in-process replay
        recorder.add_metadata("hcnav.compute_delay", {"json": json.dumps(None if delay is None else delay.describe())})
    started = time.monotonic()
    limit = supervisor.send_goal_at_s + supervisor.time_limit_s + 5.0
    next_report = 5.0
    try:
        while not supervisor.done and runtime.clock.now() < limit:
            until = runtime.clock.now() + 0.5
            if pending:
                until = min(until, pending[0].at_s)
            runtime.run(until, stop_when=lambda: supervisor.done)
            while pending and runtime.clock.now() >= pending[0].at_s - 1e-9:
                fault = pending.pop(0)
                print(f"  fault: {fault.action} {fault.host} at {runtime.clock.now():.2f} s", flush=True)
                applied.append({"action": fault.action, "host": fault.host, "t_s": runtime.clock.now()})
                if fault.action == "kill":
                    runtime.kill(fault.host)
                else:
                    runtime.add(_node(fault.host, params))
                    install_faults(runtime.contexts[fault.host])
            if runtime.clock.now() >= next_report:
                next_report += 5.0
                _progress(supervisor, runtime.clock.now(), time.monotonic() - started)
            if time.monotonic() - started > opts.wall_timeout_s:
                supervisor._end("timeout", runtime.clock.now())
    finally:
        if recorder is not None:
            recorder.close()
        runtime.close()
    wall = time.monotonic() - started
    info = {"mode": "inproc", "sim_time_s": runtime.clock.now(), "wall_time_s": wall,
            "real_time_factor": runtime.clock.now() / wall if wall > 0 else None,
            "compute_delay": None if delay is None else delay.describe(),
            "host_counters": {h: dict(c.stats.counters) for h, c in runtime.contexts.items()},
            "applied_faults": applied}
    if opts.trace:
        from hcnav.run.waterfall import write_trace

        info["trace"] = write_trace(opts.out, {h: list(t.events) for h, t in runtime.tracers.items()}, "sim")
    return info


def _progress(supervisor: Supervisor, sim_s: float, wall_s: float) -> None:
    pos = supervisor.log.odom[-1][1:3] if supervisor.log.odom else [math.nan, math.nan]
    d = math.hypot(pos[0] - supervisor.goal[0], pos[1] - supervisor.goal[1])
    print(f"  t = {sim_s:6.1f} s sim ({wall_s:6.1f} s wall): robot at ({pos[0]:.2f}, {pos[1]:.2f}), "
          f"{d:.2f} m to the goal", flush=True)


def _write_config(host: str, out: Path, params: dict, port_base: int, private_port: int | None = None) -> Path:
    """The run's config file for ``host``. With ``private_port`` the host listens there and connects to
    nobody: its links all come in through the relay on its public port (``partition.LinkRelay``)."""
    cfg = load_host_config(default_config_path(host))
    listen, connect = loopback_endpoints(host, port_base)
    if private_port is not None:
        listen, connect = [f"tcp/127.0.0.1:{private_port}"], []
    zenoh = cfg.with_endpoints(listen, connect).zenoh
    path = out / "config" / f"{host}.json5"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"hcnav": {"host": host, "robot": cfg.robot, "clock": "sim"},
                                "zenoh": zenoh, "params": params}, indent=2))
    return path


# A CPU hog: one busy interpreter pinned to one core, at the run's own priority (it inherits the
# niceness), as another program on the robot's computer would be.
_HOG = "import os, sys\nos.sched_setaffinity(0, {int(sys.argv[1])})\nwhile True:\n    pass\n"


def start_hog(core: int) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", _HOG, str(core)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, preexec_fn=_die_with_parent)


def _die_with_parent() -> None:
    """In the child before exec: SIGTERM when the process that started it dies (Linux
    ``PR_SET_PDEATHSIG``), so a run killed outright (SIGKILL, a test's timeout) leaves no host
    running on its own, loading the machine and holding its ports for whatever runs next."""
    import ctypes
    import signal

    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM))  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass  # not Linux: the run's own clean-up still stops its hosts


def launch_host(host: str, out: Path, params: dict, port_base: int, env: dict | None = None,
                private_port: int | None = None, extra_args: tuple[str, ...] = ()) -> subprocess.Popen:
    """Start ``host`` as its own process from a config file under ``out/config`` (and
    ``extra_args`` on its command line), its output appended to ``out/logs/<host>.log``; it is
    stopped when this process dies."""
    cfg = _write_config(host, out, params, port_base, private_port)
    (out / "logs").mkdir(parents=True, exist_ok=True)
    return subprocess.Popen([sys.executable, "-m", host, "--config", str(cfg), *extra_args], env=env,
                            stdout=open(out / "logs" / f"{host}.log", "a"), stderr=subprocess.STDOUT,
                            preexec_fn=_die_with_parent)


UDP_MODES = ("lockstep", "realtime")


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that was free a moment ago (the kernel's choice)."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _sim_addresses(log: Path, proc: subprocess.Popen, timeout_s: float = 60.0) -> tuple[str, str]:
    """The UDP and camera link addresses a starting UDP simulator prints ("serving ... on H:P",
    "cameras on tcp H:P") into ``log``; RuntimeError if it exits or says nothing in time."""
    deadline = time.monotonic() + timeout_s
    udp = cameras = None
    while time.monotonic() < deadline:
        text = log.read_text() if log.exists() else ""
        for line in text.splitlines():
            if ": serving " in line and " on " in line:
                udp = line.rsplit(" on ", 1)[1].split()[0]
            elif ": cameras on tcp " in line:
                cameras = line.rsplit(" ", 1)[1]
        if udp and cameras:
            return udp, cameras
        if proc.poll() is not None:
            raise RuntimeError(f"the UDP simulator exited with code {proc.returncode}: {text.strip()[-500:]}")
        time.sleep(0.05)
    raise RuntimeError(f"the UDP simulator did not report its ports within {timeout_s:.0f} s (see {log})")


def launch_udp_sim(opts: RunOptions, params: dict) -> tuple[subprocess.Popen, tuple[str, ...]]:
    """Start the robot's UDP simulator for the run (``opts.udp``: its mode) with the scenario's world,
    the run's start offset and the robot host's camera settings, its output in
    ``out/logs/udp_sim.log`` and its counters in ``out/udp_sim.json``; returns it and the robot host's
    arguments that bridge to it. The simulator binds its own ports (any free ones) and says which;
    the bridge's UDP port, which Cassie's simulator sends to unasked, is chosen here."""
    if opts.udp not in UDP_MODES:
        raise ValueError(f"udp mode must be one of {UDP_MODES}, got {opts.udp!r}")
    robot = params["robot_host"]
    bridge_port = free_udp_port()
    module, prefix = ("robot_host.cassie_udp_sim", "cassie-udp") if opts.robot == "cassie" else ("robot_host.udp_sim", "udp")
    cameras = {"depth_rate_hz": robot["depth_rate_hz"], "odom_rate_hz": robot.get("odom_rate_hz", 30.0),
               "depth_camera": robot["depth_camera"], "tracking_camera": robot["tracking_camera"]}
    stats = opts.out / "udp_sim.json"
    stats.unlink(missing_ok=True)   # a file of an earlier run in this folder is not this run's
    cmd = [sys.executable, "-m", module, f"--{opts.udp}", "--port", "0",
           "--peer", f"127.0.0.1:{bridge_port}", "--world", str(opts.scenario),
           "--start-offset", ",".join(repr(float(v)) for v in robot["start_offset"]),
           "--cameras", "0", "--camera-params", json.dumps(cameras),
           "--seed", str(opts.seed), "--stats-json", str(stats)]
    log = opts.out / "logs" / "udp_sim.log"
    log.parent.mkdir(parents=True, exist_ok=True)
    log.unlink(missing_ok=True)
    proc = subprocess.Popen(cmd, stdout=open(log, "w"), stderr=subprocess.STDOUT, preexec_fn=_die_with_parent)
    try:
        udp, camera_link = _sim_addresses(log, proc)
    except RuntimeError:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        raise
    # lockstep: the simulator waits for each answer, and a round trip on a loaded machine may take
    # longer than the bridge's 10 ms link timeout without the robot having moved at all
    timeout = ("--link-timeout-ms", "1000") if opts.udp == "lockstep" else ()
    return proc, ("--robot", f"{prefix}:{udp}", "--udp-port", str(bridge_port), "--cameras", camera_link, *timeout)


def operator_config(port_base: int):
    """The config of an in-process operator node (supervisor, shuttle) on the simulation clock."""
    from runtime.config import HostConfig

    op = load_host_config(default_config_path("operator"))
    listen, connect = loopback_endpoints("operator", port_base)
    return HostConfig("operator", op.robot, "sim", op.with_endpoints(listen, connect).zenoh, {}, "run")


def _end_fault(applied: dict, procs: dict, relays: dict, hog: subprocess.Popen | None, sim_now: float) -> None:
    """SIGCONT a paused host, restore a partitioned one's links or stop a hog; the simulation time
    goes into ``applied`` as ``end_t_s``."""
    import signal

    host = applied["host"]
    print(f"  fault ends: {applied['action']} {host or applied.get('core')} at {sim_now:.2f} s", flush=True)
    applied["end_t_s"] = sim_now
    if hog is not None:
        hog.kill()
        hog.wait()
    elif applied["action"] == "pause":
        if procs[host].poll() is None:
            procs[host].send_signal(signal.SIGCONT)
    else:
        relays[host].restore()


class ClockPace:
    """The real-time factor the simulation kept while it ran: simulated time advanced over the wall
    time between the first and the last advance seen (the hosts' start-up, before the robot host's
    clock moves, and their shutdown are not running time; ``real_time_factor_with_startup`` in
    ``result.json`` counts them)."""

    def __init__(self) -> None:
        self.first: tuple[float, float] | None = None  # (wall s, sim s) of the first advance seen
        self.last: tuple[float, float] | None = None

    def sample(self, wall_s: float, sim_s: float) -> None:
        if not math.isfinite(sim_s) or sim_s <= 0.0:
            return
        if self.first is None:
            self.first = self.last = (wall_s, sim_s)
        elif sim_s != self.last[1]:
            self.last = (wall_s, sim_s)

    def factor(self) -> float | None:
        if self.first is None or self.last is None or self.last[0] <= self.first[0]:
            return None
        return (self.last[1] - self.first[1]) / (self.last[0] - self.first[0])


def run_zenoh(opts: RunOptions, scenario, supervisor: Supervisor) -> dict:
    from hcnav.up import HOST_ORDER, stop_hosts
    from runtime.zenoh_runtime import run_node

    params = host_params(opts, scenario)
    logs = opts.out / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    import os
    import signal

    from runtime.faults import ENV, parse_faults

    plan = parse_faults(list(opts.faults), opts.seed)
    env = {**os.environ, ENV: plan.to_env()} if (plan.drop or plan.delay) else None
    trace_dir = opts.out / "trace"
    if opts.trace:
        from hcnav.run.waterfall import trace_env

        env = {**(env or os.environ), **trace_env(trace_dir)}
    procs = {}
    from hcnav.run.partition import LinkRelay, free_loopback_port

    relays: dict[str, LinkRelay] = {}
    hogs: dict[int, subprocess.Popen] = {}  # index into applied -> the busy process
    private: dict[str, int] = {}
    for host in sorted({f.host for f in plan.host_faults if f.action == "partition"}):
        public = int(loopback_endpoints(host, opts.port_base)[0][0].rsplit(":", 1)[1])
        private[host] = free_loopback_port()
        try:
            relays[host] = LinkRelay(public, private[host])
        except OSError as exc:
            raise RuntimeError(f"partition:{host}: cannot relay its port {public}: {exc}") from None

    bridge_args: tuple[str, ...] = ()
    if opts.udp:
        procs["udp_sim"], bridge_args = launch_udp_sim(opts, params)

    def launch(host: str) -> subprocess.Popen:
        return launch_host(host, opts.out, params[host], opts.port_base, env, private.get(host),
                           bridge_args if host == "robot_host" else ())

    for host in HOST_ORDER:
        procs[host] = launch(host)
    pending = list(plan.host_faults)
    applied: list[dict] = []
    # (wall time, index into applied): a pause or partition ends on the wall clock, since pausing the
    # robot host stops the simulation clock itself; at --rtf R a fault of D s lasts D / R s of wall time
    ends_at: list[tuple[float, int]] = []
    wall_per_sim = 1.0 / opts.rtf if opts.rtf > 0 else 1.0
    if opts.record:
        procs["recorder"] = subprocess.Popen(
            [sys.executable, "-m", "hcnav.record", "--out", str(opts.out / "messages.mcap"),
             "--port-base", str(opts.port_base)], stdout=open(logs / "recorder.log", "w"), stderr=subprocess.STDOUT,
            preexec_fn=_die_with_parent)
    stop = threading.Event()
    thread = threading.Thread(target=run_node, args=(supervisor, operator_config(opts.port_base), stop),
                              kwargs={"trace_dir": str(trace_dir) if opts.trace else None}, daemon=True)
    started = time.monotonic()
    thread.start()
    next_report = time.monotonic() + 10.0
    failed = None
    killed: set[str] = set()
    pace = ClockPace()
    try:
        while not supervisor.done:
            time.sleep(0.05)
            sim_now = supervisor.ctx.clock.now() if hasattr(supervisor, "ctx") else 0.0
            pace.sample(time.monotonic(), sim_now)
            while pending and sim_now >= pending[0].at_s:
                fault = pending.pop(0)
                print(f"  fault: {fault.action} {fault.host or f'core {fault.core}'} at {sim_now:.2f} s", flush=True)
                applied.append({"action": fault.action, "host": fault.host, "t_s": sim_now})
                if fault.action in ("pause", "partition", "hog"):
                    applied[-1]["duration_s"] = fault.duration_s
                if fault.action == "hog":
                    applied[-1]["core"] = fault.core
                if fault.action == "kill":
                    procs[fault.host].kill()
                    procs[fault.host].wait()
                    killed.add(fault.host)
                elif fault.action == "restart":
                    procs[fault.host] = launch(fault.host)
                    killed.discard(fault.host)
                elif fault.action == "hog":
                    hogs[len(applied) - 1] = start_hog(fault.core)
                    ends_at.append((time.monotonic() + fault.duration_s * wall_per_sim, len(applied) - 1))
                elif fault.action == "pause":
                    procs[fault.host].send_signal(signal.SIGSTOP)
                    ends_at.append((time.monotonic() + fault.duration_s * wall_per_sim, len(applied) - 1))
                else:
                    relays[fault.host].cut()
                    ends_at.append((time.monotonic() + fault.duration_s * wall_per_sim, len(applied) - 1))
            for end in list(ends_at):
                if time.monotonic() >= end[0]:
                    _end_fault(applied[end[1]], procs, relays, hogs.get(end[1]), sim_now)
                    ends_at.remove(end)
            for host, proc in procs.items():
                if host not in killed and proc.poll() is not None:
                    failed = f"{host} exited with code {proc.returncode} (see {logs / (host + '.log')})"
            if failed:
                break
            if time.monotonic() > next_report:
                next_report += 10.0
                sim_now = supervisor.ctx.clock.now() if hasattr(supervisor, "ctx") else 0.0
                _progress(supervisor, sim_now, time.monotonic() - started)
            if time.monotonic() - started > opts.wall_timeout_s:
                supervisor._end("timeout", supervisor.ctx.clock.now())
    finally:
        sim_end = supervisor.ctx.clock.now() if hasattr(supervisor, "ctx") else 0.0
        stop.set()
        thread.join(5.0)
        for _, index in ends_at:
            _end_fault(applied[index], procs, relays, hogs.get(index), sim_end)
        codes = stop_hosts({h: p for h, p in procs.items() if h not in killed}, timeout_s=5.0)
        for relay in relays.values():
            relay.close()
    wall = time.monotonic() - started
    if failed:
        raise RuntimeError(failed)
    info = {"mode": "zenoh" if not opts.udp else f"zenoh+udp-{opts.udp}", "sim_time_s": sim_end, "wall_time_s": wall,
            "real_time_factor": pace.factor(), "exit_codes": codes,
            "real_time_factor_with_startup": sim_end / wall if wall > 0 else None,
            # each host's counters from its newest health report (1 Hz: up to a second old)
            "host_counters": {h: dict(c) for h, c in supervisor.log.health.items()},
            "applied_faults": applied}
    if opts.udp and (opts.out / "udp_sim.json").exists():
        try:
            info["udp_sim"] = json.loads((opts.out / "udp_sim.json").read_text())
        except ValueError:
            info["udp_sim"] = None   # cut off while writing it (killed)
    if opts.trace:
        from hcnav.run.waterfall import write_trace_from_dir

        info["trace"] = write_trace_from_dir(opts.out, trace_dir)
    return info
