"""Shared helpers for the biped tests: a closed loop run at one command on flat ground."""

from __future__ import annotations

import math

import pytest

from messages import WalkCommand
from robot_host.sim import ClosedLoopSim, WalkSummary


def walk(vx: float, vy: float, q_z: float, yaw_rate_degps: float = 0.0,
         duration_s: float = 30.0, scenario=None) -> WalkSummary:
    sim = ClosedLoopSim(scenario)
    sim.set_command(WalkCommand(vx, vy, q_z, math.radians(yaw_rate_degps)))
    return sim.run(duration_s)


@pytest.fixture
def walk_at():
    """``walk_at(vx, vy, q_z, yaw_rate_degps=0, duration_s=30)`` -> WalkSummary."""
    return walk
