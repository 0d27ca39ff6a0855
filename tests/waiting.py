"""Polling for a condition in tests that watch threads, processes or the network."""

import time


def wait_for(predicate, timeout_s: float = 10.0, poll_s: float = 0.05) -> bool:
    """Poll ``predicate()`` every ``poll_s`` until it holds or ``timeout_s`` passes; its last value."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(poll_s)
    return bool(predicate())
