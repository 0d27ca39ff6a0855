"""``hcnav up``: start the three host daemons as separate processes; Ctrl-C stops them all."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from runtime.config import LOOPBACK_PORTS, default_config_path, loopback_endpoints

HOST_ORDER = ("robot_host", "perception_host", "planning_host")


def host_command(host: str, port_base: int, extra: list[str] | None = None) -> list[str]:
    listen, connect = loopback_endpoints(host, port_base)
    return [sys.executable, "-m", host, "--config", str(default_config_path(host)),
            "--listen", ",".join(listen), "--connect", ",".join(connect), *(extra or [])]


def start_hosts(port_base: int, log_dir: Path | None = None,
                extra_args: dict[str, list[str]] | None = None) -> dict[str, subprocess.Popen]:
    procs = {}
    for host in HOST_ORDER:
        out = None
        if log_dir is not None:
            log_dir.mkdir(parents=True, exist_ok=True)
            out = open(log_dir / f"{host}.log", "w")
        procs[host] = subprocess.Popen(host_command(host, port_base, (extra_args or {}).get(host)),
                                       stdout=out, stderr=subprocess.STDOUT if out else None)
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


def up_main(port_base: int, robot_backend: str, duration_s: float | None) -> int:
    if robot_backend != "sim" and not robot_backend.startswith("udp:"):
        print(f"hcnav up: robot backend {robot_backend!r}: use sim or udp:HOST:PORT", file=sys.stderr)
        return 2
    ports = {h: port_base + p - 7447 for h, p in LOOPBACK_PORTS.items()}
    print(f"starting {', '.join(HOST_ORDER)} on loopback ports {ports}, robot backend {robot_backend} "
          "(Ctrl-C stops all)", flush=True)
    procs = start_hosts(port_base, extra_args={"robot_host": ["--robot", robot_backend]})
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
        time.sleep(0.1)
    codes = stop_hosts(procs)
    if failed:
        print(f"hcnav up: {failed} exited with code {procs[failed].returncode}; stopped the others",
              file=sys.stderr)
    print("stopped: " + ", ".join(f"{h} exit {c}" for h, c in codes.items()), flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(up_main(int(os.environ.get("HCNAV_PORT_BASE", "7447")), "sim", None))
