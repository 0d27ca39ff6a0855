"""Helpers of the UDP tests: a simulator process on loopback, a daemon's ``state/robot`` watched
from another Zenoh node."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from contextlib import contextmanager

from runtime.config import loopback_config
from runtime.node import Node
from runtime.zenoh_runtime import run_node


@contextmanager
def sim_process(module: str, *args: str):
    """``python -m module --port 0 ARGS`` (``robot_host.udp_sim`` or ``robot_host.cassie_udp_sim``);
    yield (process, the port it serves on, read from its first line)."""
    name = module.rsplit(".", 1)[1]
    proc = subprocess.Popen([sys.executable, "-m", module, "--port", "0", *args], stdout=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        if not line.startswith(f"{name}: serving"):
            raise RuntimeError(f"{name} did not start: {line!r}")
        yield proc, int(line.split()[4].rsplit(":", 1)[1])
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGCONT)
            proc.terminate()
        proc.wait(timeout=20)
        proc.stdout.close()


def watch_topics(port_base: int, seconds: float, robot: subprocess.Popen, sim: subprocess.Popen,
                 topics: tuple[str, ...], until=None) -> tuple[dict[str, list], str]:
    """The messages of ``topics`` seen by a planning-host node, each as (header, message, wall time
    received), for ``seconds`` (or, with ``until``, until ``until(seen)`` is true, at most
    ``seconds``), then SIGTERM to the robot daemon and the simulator; returns ({topic: messages},
    the daemon's output)."""
    seen: dict[str, list] = {t: [] for t in topics}

    class Watcher(Node):
        host = "planning_host"

        def setup(self, ctx):
            for topic in topics:
                ctx.subscribe(topic, lambda msg, h, t=topic: seen[t].append((h, msg, time.time())))

    stop = threading.Event()
    thread = threading.Thread(target=run_node, args=(Watcher(), loopback_config("planning_host", port_base), stop))
    thread.start()
    deadline = time.monotonic() + seconds
    try:
        while time.monotonic() < deadline and not (until is not None and until(seen)):
            time.sleep(0.1)
    finally:
        stop.set()
        thread.join(5)
        robot.send_signal(signal.SIGTERM)
        robot_out = robot.communicate(timeout=30)[0]  # a loaded machine closes the Zenoh session slowly
        sim.send_signal(signal.SIGTERM)
        try:
            sim.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            sim.kill()
            sim.communicate()
    return seen, robot_out


def watch_states(port_base: int, seconds: float, robot: subprocess.Popen, sim: subprocess.Popen) -> tuple[list, str]:
    """``state/robot`` messages seen for ``seconds`` (``watch_topics``); returns (states, the
    daemon's output)."""
    seen, robot_out = watch_topics(port_base, seconds, robot, sim, ("state/robot",))
    return [msg for _, msg, _ in seen["state/robot"]], robot_out
