"""The shell every host daemon shares: arguments, config, signals, one node on one session.

``python -m <host> --config FILE [--listen EP,...] [--connect EP,...]``. SIGINT and SIGTERM stop the
node loop; the node is closed, everything undeclared, the session closed, and the process exits 0
without the interpreter's teardown (``exit_now``). The shutdown is bounded twice: the session's
close, which now and then waits for more than 10 s on a link whose peer is gone, is waited for at
most ``runtime.zenoh_runtime.SESSION_CLOSE_S`` (everything is undeclared by then, so only the
transport's teardown is cut short); and a process still there ``SHUTDOWN_GRACE_S`` after the signal
(a node whose close hangs) logs a warning and exits with code 0.
"""

from __future__ import annotations

import argparse
import dataclasses
import faulthandler
import logging
import os
import signal
import sys
import threading
from typing import Callable

from runtime.config import ConfigError, HostConfig, default_config_path, load_host_config
from runtime.node import Node
from runtime.params import with_params_file
from runtime.secure import with_certificates
from runtime.zenoh_runtime import run_node

SHUTDOWN_GRACE_S = 5.0  # from the stop signal to a forced exit


def exit_now(code: int) -> None:
    """End the process at once (no interpreter teardown), the logs and streams flushed.

    The daemons' ``__main__`` ends with it: by the time ``daemon_main`` returns the node is closed,
    everything undeclared and the session closed, and what the interpreter's teardown would add
    (finalizing the Zenoh, MuJoCo and numba runtimes, whose threads may still be retrying a
    connect to an absent peer) takes from under a second to several on a loaded machine."""
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def _bounded_shutdown(log: logging.Logger, grace_s: float = SHUTDOWN_GRACE_S) -> None:
    """A daemon thread that ends the process ``grace_s`` after it starts unless the process has
    ended by then."""
    def expire() -> None:
        log.warning("shutdown took more than %.1f s: exiting; the threads were at:", grace_s)
        faulthandler.dump_traceback(all_threads=True)
        exit_now(0)

    timer = threading.Timer(grace_s, expire)
    timer.daemon = True
    timer.start()


def _build(make: Callable[[], Node], stop: threading.Event, log: logging.Logger) -> Node:
    """``make()`` on a worker thread while the main thread waits, so a signal is handled at once
    even when the build sits for seconds in one C call (a CasADi solver). On a signal before the
    node exists the process ends with exit code 0 straight away: nothing is open yet."""
    result: dict = {}

    def work() -> None:
        try:
            result["node"] = make()
        except BaseException as exc:  # handed to the main thread
            result["error"] = exc

    worker = threading.Thread(target=work, name="node-build", daemon=True)
    worker.start()
    while worker.is_alive():
        worker.join(0.05)
        if stop.is_set():
            log.info("stopped before start")
            exit_now(0)
    if "error" in result:
        raise result["error"]
    return result["node"]


def _endpoints(text: str | None) -> list[str] | None:
    if text is None:
        return None
    return [ep.strip() for ep in text.split(",") if ep.strip()]


def daemon_main(host: str, make_node: Callable[[HostConfig, argparse.Namespace], Node],
                argv: list[str] | None = None,
                add_arguments: Callable[[argparse.ArgumentParser], None] | None = None) -> int:
    """Parse the common options (plus ``add_arguments``), build the node, run it until a signal."""
    parser = argparse.ArgumentParser(prog=f"python -m {host}", description=f"hcnav {host} daemon")
    parser.add_argument("--config", default=str(default_config_path(host)),
                        help="host config (JSON5); default: deploy/loopback/%(default)s")
    parser.add_argument("--listen", help="comma-separated Zenoh endpoints to listen on (overrides file)")
    parser.add_argument("--connect", help="comma-separated Zenoh endpoints to connect to (overrides file)")
    parser.add_argument("--clock", choices=["wall", "sim"], default=None,
                        help="override the config's clock: wall (real time) or sim (follow the clock topic)")
    parser.add_argument("--params", default=None, metavar="FILE",
                        help="parameter file (JSON5, `hcnav params dump HOST`), merged over the config's params")
    parser.add_argument("--log-level", default="INFO", choices=["DEBUG", "INFO", "WARNING", "ERROR"])
    if add_arguments is not None:
        add_arguments(parser)
    args = parser.parse_args(argv)
    logging.basicConfig(level=args.log_level, format=f"%(asctime)s {host} %(levelname)s %(message)s")
    log = logging.getLogger(f"hcnav.{host}")
    stop = threading.Event()

    def on_signal(signum: int, _frame: object) -> None:
        log.info("signal %d: shutting down", signum)
        if not stop.is_set():
            _bounded_shutdown(log)
        stop.set()

    # Installed before the node is built (a planner takes seconds to build its problems, one pair
    # per slope), so a signal during start-up still ends in a clean exit, at once: see _build.
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        config = load_host_config(args.config).with_endpoints(_endpoints(args.listen), _endpoints(args.connect))
        if config.host != host:
            raise ConfigError(f"{config.source}: hcnav.host is {config.host!r}, this daemon is {host!r}")
        if args.clock is not None:
            config = dataclasses.replace(config, clock=args.clock)
        if args.params is not None:
            config = with_params_file(config, args.params)
        config = with_certificates(config)  # ${HCNAV_CERT_DIR} in TLS configs; plain configs unchanged
        node = _build(lambda: make_node(config, args), stop, log)
    except (ConfigError, ValueError, TypeError) as exc:  # TypeError: a section's unknown key
        print(f"{host}: configuration error: {exc}", file=sys.stderr)
        return 2
    if stop.is_set():
        log.info("stopped before start")
        return 0
    log.info("starting (config %s, listen %s, connect %s)", config.source,
             config.zenoh.get("listen", {}).get("endpoints"), config.zenoh.get("connect", {}).get("endpoints"))
    try:
        run_node(node, config, stop)
    except Exception as exc:
        log.exception("stopped by an error: %s", exc)
        return 1
    log.info("stopped")
    return 0
