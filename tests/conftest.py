"""Shared test set-up: seeded property tests, free loopback ports per test."""

import os
import random
import socket

import pytest
from hypothesis import settings

# Property tests are seeded: the same examples on every run and machine (the "hcnav" profile);
# HCNAV_HYPOTHESIS=explore draws fresh examples (random seed, printed on a failure) to hunt for
# new ones. Per-test @settings (example counts) add to the profile.
settings.register_profile("hcnav", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False, print_blob=True)
settings.load_profile("explore" if os.environ.get("HCNAV_HYPOTHESIS") == "explore" else "hcnav")


def _free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


@pytest.fixture
def port_base() -> int:
    """A base port with three free consecutive loopback ports above it (own ports per test)."""
    rng = random.Random()
    for _ in range(200):
        base = rng.randrange(20000, 60000)
        if all(_free(base + i) for i in range(4)):
            return base
    raise RuntimeError("no free loopback ports")
