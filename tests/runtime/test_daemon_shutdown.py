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
