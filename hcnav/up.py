"""``hcnav up``: start the three host daemons as separate processes (``--ros2``: and the ROS 2
gateway, docs/ros2.md); Ctrl-C (or ``hcnav down`` from another terminal) stops them all.

Each host writes to its own log file, ``<state dir>/up-<port base>/logs/<host>.log``; ``up`` shows
those logs on its terminal (each line behind its host's name) unless ``--quiet``, and records the
processes in ``state.json`` beside them for ``hcnav ps``, ``hcnav logs`` and ``hcnav down``
(``hcnav/ops.py``).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from hcnav.cli import fail
from runtime.config import LOOPBACK_PORTS, default_config_path, loopback_endpoints

HOST_ORDER = ("robot_host", "perception_host", "planning_host")
ROS2_PORT_OFFSET = 3  # the ROS 2 gateway's ROS 2 side (hcnav up --ros2)


def host_command(host: str, port_base: int, extra: list[str] | None = None) -> list[str]:
    listen, connect = loopback_endpoints(host, port_base)
    return [sys.executable, "-m", host, "--config", str(default_config_path(host)),
            "--listen", ",".join(listen), "--connect", ",".join(connect), *(extra or [])]


def ros2_gateway_args(port_base: int) -> list[str]:
    """The gateway's ROS 2 side listens on port_base + 3 (7450 by default), beside the three hosts."""
    return ["--ros2-listen", f"tcp/127.0.0.1:{port_base + ROS2_PORT_OFFSET}"]


def start_hosts(port_base: int, log_dir: Path | None = None,
                extra_args: dict[str, list[str]] | None = None,
                hosts: tuple[str, ...] = HOST_ORDER, env: dict | None = None) -> dict[str, subprocess.Popen]:
    procs = {}
    for host in hosts:
        out = None
        if log_dir is not None:
            log_dir.mkdir(parents=True, exist_ok=True)
            out = open(log_dir / f"{host}.log", "a")
        procs[host] = subprocess.Popen(host_command(host, port_base, (extra_args or {}).get(host)),
                                       stdout=out, stderr=subprocess.STDOUT if out else None, env=env)
    return procs


def stop_hosts(procs: dict[str, subprocess.Popen], timeout_s: float = 3.0) -> dict[str, int | None]:
    for proc in procs.values():
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + timeout_s
    codes = {}
    for host, proc in procs.items():
        try:
            codes[host] = proc.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            codes[host] = proc.wait()
    return codes


class _LogTail:
    """Prints what the hosts append to their log files, each line behind its host's name."""

    def __init__(self, logs: dict[str, Path]) -> None:
        self._files = {host: open(path, "rb") for host, path in logs.items()}
        for f in self._files.values():
            f.seek(0, os.SEEK_END)
        self._partial = {host: b"" for host in logs}

    def pump(self) -> None:
        for host, f in self._files.items():
            chunk = f.read()
            if not chunk:
                continue
            *lines, self._partial[host] = (self._partial[host] + chunk).split(b"\n")
            for line in lines:
                sys.stdout.write(f"[{host}] {line.decode(errors='replace')}\n")
            sys.stdout.flush()

    def close(self) -> None:
        self.pump()
        for f in self._files.values():
            f.close()


def up_main(port_base: int, robot_backend: str, duration_s: float | None, quiet: bool = False,
            ros2: bool = False, trace_dir: str | None = None, cameras: str | None = None,
            link_timeout_ms: float | None = None) -> int:
    """``trace_dir``: every host traces its message hops (``runtime.trace``, wall clock) and writes
    them there when it stops; then ``trace.json`` and ``waterfall.png`` are made from them.
    ``cameras``: with a UDP backend, the UDP simulator's camera link (``robot_host.sim_cameras``);
    ``link_timeout_ms``: with a UDP backend, the bridge's link timeout."""
    from hcnav.ops import OpsError, UpState, claim, describe, run_dir

    from robot_host.robots import check_backend, robot_of

    from robot_host.robots import UDP_PREFIXES, parse_address

    try:
        check_backend(robot_backend)
        if cameras is not None:
            parse_address(cameras)
            if not robot_backend.startswith(UDP_PREFIXES):
                raise ValueError("--cameras needs --robot udp:HOST:PORT or cassie-udp:HOST:PORT (a simulated robot has its own)")
        if link_timeout_ms is not None and not robot_backend.startswith(UDP_PREFIXES):
            raise ValueError("--link-timeout-ms needs --robot udp:HOST:PORT or cassie-udp:HOST:PORT")
    except ValueError as exc:
        return fail("up", exc, 2)
    try:
        claim(port_base)
    except OpsError as exc:
        return fail("up", exc, 1)
    log_dir = run_dir(port_base) / "logs"
    ports = {h: port_base + p - 7447 for h, p in LOOPBACK_PORTS.items()}
    hosts = HOST_ORDER + (("ros2_gateway",) if ros2 else ())
    print(f"starting {', '.join(hosts)} on loopback ports {ports}, robot backend {robot_backend} "
          f"(Ctrl-C or `hcnav down --port-base {port_base}` stops all; logs in {log_dir})", flush=True)
    if ros2:
        print(f"ROS 2 gateway: an rmw_zenoh router connects to tcp/127.0.0.1:{port_base + ROS2_PORT_OFFSET} "
              "(docs/ros2.md)", flush=True)
    extra = {"robot_host": ["--robot", robot_backend, *(["--cameras", cameras] if cameras else []),
                            *(["--link-timeout-ms", repr(link_timeout_ms)] if link_timeout_ms is not None else [])],
             "ros2_gateway": ros2_gateway_args(port_base)}
    robot = robot_of(robot_backend)
    if robot is not None:  # the planners keep the robot's own body clear (planning_host.params.ROBOT_BODIES)
        extra["planning_host"] = ["--robot", robot]
    env = None
    if trace_dir is not None:
        from hcnav.run.waterfall import trace_env

        env = {**os.environ, **trace_env(Path(trace_dir))}
    procs = start_hosts(port_base, log_dir, extra_args=extra, hosts=hosts, env=env)
    logs = {host: log_dir / f"{host}.log" for host in hosts}
    try:
        state = UpState(port_base, describe(os.getpid(), sys.argv),
                        {h: describe(p.pid, host_command(h, port_base, extra.get(h)), str(logs[h]))
                         for h, p in procs.items()}, time.time())
        state.write()
    except OpsError as exc:
        print(f"hcnav up: {exc}; stopping the others", file=sys.stderr)
        stop_hosts(procs)
        return 1
    tail = None if quiet else _LogTail(logs)
    stopping = [False]

    def on_signal(_signum: int, _frame: object) -> None:
        stopping[0] = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    started = time.monotonic()
    failed = None
    while not stopping[0]:
        for host, proc in procs.items():
            if proc.poll() is not None:
                failed = host
                stopping[0] = True
        if duration_s is not None and time.monotonic() - started >= duration_s:
            break
        if tail is not None:
            tail.pump()
        time.sleep(0.1)
    codes = stop_hosts(procs)
    if tail is not None:
        tail.close()
    (run_dir(port_base) / "state.json").unlink(missing_ok=True)
    if failed:
        print(f"hcnav up: {failed} exited with code {procs[failed].returncode}; stopped the others "
              f"(its log: {logs[failed]})", file=sys.stderr)
    print("stopped: " + ", ".join(f"{h} exit {c}" for h, c in codes.items()), flush=True)
    if trace_dir is not None:
        from hcnav.run.waterfall import write_trace_from_dir

        info = write_trace_from_dir(Path(trace_dir), Path(trace_dir))
        print(f"trace: {info.get('trace', info.get('error'))}; waterfall: {info.get('waterfall')} "
              f"({info.get('chains', 0)} command chains)", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(up_main(int(os.environ.get("HCNAV_PORT_BASE", "7447")), "sim", None))
