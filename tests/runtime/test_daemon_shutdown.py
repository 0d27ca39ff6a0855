"""A daemon's shutdown is bounded (runtime/daemon.py): a process still there SHUTDOWN_GRACE_S after
its stop signal (a Zenoh session's close that hangs) logs a warning and exits 0."""

import subprocess
import sys
import time

CHILD = """
import logging, time
from runtime.daemon import _bounded_shutdown
logging.basicConfig(level=logging.INFO, format="%(levelname)s %(message)s")
_bounded_shutdown(logging.getLogger("test"), grace_s=0.3)
time.sleep(30)   # a close that never returns
print("not reached")
"""


def test_a_hanging_shutdown_ends_after_the_grace_period():
    started = time.monotonic()
    proc = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True, timeout=20)
    took = time.monotonic() - started
    assert proc.returncode == 0, proc.stderr
    assert "shutdown took more than 0.3 s" in proc.stderr and "not reached" not in proc.stdout
    assert took < 15.0, took   # ended by the timer, not by the 30 s sleep


def test_the_daemon_uses_a_few_seconds_of_grace():
    from runtime.daemon import SHUTDOWN_GRACE_S

    assert 1.0 <= SHUTDOWN_GRACE_S <= 10.0   # longer than a normal close, shorter than the tests' 10 s wait


def test_a_stop_signal_during_the_inbox_wait_ends_the_wait():
    """The node loop waits on its inbox on the main thread, where SIGTERM's handler runs. A handler
    that outlasts the wait's timeout (logging and starting the grace timer on a loaded machine) left
    the wait blocked until the next message; a host with no peers never stopped."""
    import signal
    import threading

    from runtime.clock import WallClock
    from runtime.zenoh_runtime import ZenohContext

    ctx = ZenohContext(None, "planning_host", "cassie", WallClock(), health_rate_hz=None)
    handled = threading.Event()

    def slow_handler(_signum, _frame):
        time.sleep(0.6)  # longer than the wait's 0.5 s
        handled.set()

    before = signal.signal(signal.SIGUSR1, slow_handler)
    main = threading.main_thread().ident
    sender = threading.Timer(0.1, lambda: signal.pthread_kill(main, signal.SIGUSR1))
    rescue = threading.Timer(8.0, lambda: ctx.call_soon(lambda: None))  # unblocks a wait that hangs
    sender.start()
    rescue.start()
    try:
        started = time.monotonic()
        ctx.process_inbox(0.5)
        took = time.monotonic() - started
    finally:
        rescue.cancel()
        signal.signal(signal.SIGUSR1, before)
    assert handled.is_set()
    assert took < 4.0, f"the inbox wait returned after {took:.1f} s, only when a message arrived"
