"""Run a node in its own process (``spawn`` start method: the Zenoh session opens in the child).

The child stops on SIGTERM/SIGINT like a daemon: undeclare, close, exit 0.
"""

from __future__ import annotations

import multiprocessing as mp
import signal
import threading

from runtime.config import HostConfig
from runtime.node import Node


def _child(node: Node, config: HostConfig) -> None:
    from runtime.zenoh_runtime import run_node

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    run_node(node, config, stop)


def spawn_node(node: Node, config: HostConfig) -> mp.Process:
    proc = mp.get_context("spawn").Process(target=_child, args=(node, config), name=node.host, daemon=False)
    proc.start()
    return proc


def stop_process(proc: mp.Process, timeout_s: float = 8.0) -> int | None:
    """SIGTERM, wait, then SIGKILL if it did not stop; returns the exit code."""
    if proc.is_alive():
        proc.terminate()
        proc.join(timeout_s)
    if proc.is_alive():
        proc.kill()
        proc.join(1.0)
    return proc.exitcode
