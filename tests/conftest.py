"""Shared test fixtures: free loopback ports and a loopback Zenoh config per test."""

import random
import socket

import pytest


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
