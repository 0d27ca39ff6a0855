"""The command gate split between the node thread and the 2 kHz tick: the X_cfeas projection
happens when a command is received (``CommandGate.prepare``, every measured slope's set), the tick
only applies a ready command (``CommandGate.apply``) and still keeps every applied command inside
the X_cfeas ∩ box of the slope in use."""

from __future__ import annotations

import numpy as np
import pytest

import messages as m
from closed_loop_data import DATA_DIR
from robot_host.command_gate import CommandGate, GateConfig
from robot_host.feasible_set import Polytope
from robot_host.robot_io import CommandPath

HEAD = m.Header("hcnav.WalkCommand", 1, 0.0, 0, "planning_host")
TOL = 1e-9


class _Estimate:
    """What the command path reads from the controller: walking height and slope along the heading."""

    def __init__(self, height_m: float, slope_deg: float) -> None:
        self.height_m, self.slope_deg = height_m, slope_deg

    def estimated_height_m(self) -> float:
        return self.height_m

    def estimated_heading_slope_deg(self) -> float:
        return self.slope_deg


@pytest.fixture(scope="module")
def gate_sets():
    return CommandGate(GateConfig(feasible_set=str(DATA_DIR))).feasible_sets


def _commands(n: int, seed: int = 4) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-1.5, 2.0, n), rng.uniform(-1.0, 1.0, n), rng.uniform(0.4, 1.3, n),
                            rng.uniform(-2.0, 2.0, n)])


def test_prepared_commands_are_the_projections_onto_every_slopes_set(gate_sets):
    gate = CommandGate(GateConfig(feasible_set=str(DATA_DIR)))
    assert len(gate_sets.slopes_deg) == 3
    lows, highs = gate._lows, gate._highs
    for c in _commands(40):
        gated = gate.prepare(c)
        assert gated.clipped == (not np.array_equal(np.clip(c, lows, highs), c))
        for polytope, command, outside in zip(gate_sets.polytopes, gated.commands, gated.outside):
            p = np.array([command.vx_mps, command.vy_mps, command.qz_m])
            np.testing.assert_array_equal(p, polytope.project(c[:3]))
            assert polytope.contains(p, TOL)
            assert outside == (not polytope.contains(np.clip(c, lows, highs)[:3]))
            assert command.yaw_rate_radps == min(max(c[3], lows[3]), highs[3])


def test_the_tick_projects_nothing_and_applies_only_commands_inside_the_slopes_set(monkeypatch, gate_sets):
    path = CommandPath(CommandGate(GateConfig(feasible_set=str(DATA_DIR))), 0.9)
    est = _Estimate(0.9, 0.0)
    prepared = [m.WalkCommand(*map(float, c)) for c in _commands(30, seed=9)]
    calls = []
    real_project = Polytope.project
    monkeypatch.setattr(Polytope, "project", lambda self, p: calls.append(1) or real_project(self, p))
    t, slope = 0.0, path.gate.slope_deg
    for k, msg in enumerate(prepared):
        path.offer(msg, HEAD)                     # node thread: projects
        before = len(calls)
        est.slope_deg = (-10.0, 0.0, 7.0, 10.0)[k % 4]   # the tick picks the slope's set
        command = path.tick(t, t, est)
        assert len(calls) == before               # ... and the tick does not
        polytope = path.gate.polytope()
        slope = path.gate.feasible_sets.choose(est.slope_deg, slope, path.gate.config.slope_hysteresis_deg)
        assert path.gate.slope_deg == slope
        assert polytope.contains(np.array([command.vx_mps, command.vy_mps, command.qz_m]), TOL)
        # ticks without a new command hand back the same object and build nothing
        assert path.tick(t + 0.0005, t + 0.0005, est) is command
        np.testing.assert_array_equal(path.applied, [command.vx_mps, command.vy_mps, command.qz_m,
                                                     command.yaw_rate_radps])
        t += 0.1
    assert path.gate.rejected == 0 and path.gate.projected > 0


def test_a_refused_command_is_counted_on_receipt_and_drops_the_waiting_one():
    path = CommandPath(CommandGate(GateConfig(feasible_set="none")), 0.9)
    path.offer(m.WalkCommand(0.3, 0.0, 0.9, 0.0), HEAD)
    bad = m.WalkCommand(0.3, 0.0, 0.9, 0.0)
    object.__setattr__(bad, "vx_mps", float("nan"))   # from a source other than the codec
    path.offer(bad, HEAD)
    assert path.gate.rejected == 1
    command = path.tick(0.0, 0.0, None)
    assert path.gate.watchdog_active and command.vx_mps == 0.0   # nothing applied: still stepping in place


@pytest.mark.parametrize("slope", [0, 1, 2])
def test_the_watchdogs_stand_target_equals_its_projection(gate_sets, slope):
    """The watchdog's stand-in-place target: a height X_cfeas holds at zero speed is its own
    projection (the tick checks the half-spaces instead of projecting); any other is projected."""
    polytope = gate_sets.polytopes[slope]
    for z in np.linspace(0.6, 1.05, 19):
        gate = CommandGate(GateConfig(feasible_set=str(DATA_DIR)), initial_height_m=1.0)
        gate.apply(gate.prepare(np.array([0.0, 0.0, 1.0, 0.0])), 0.0, gate_sets.slopes_deg[slope])
        assert gate.poll(1.0, float(z))
        low, high = gate.config.q_z_range_m
        expected = polytope.project(np.array([0.0, 0.0, min(max(z, low), high, 1.0)]))
        np.testing.assert_array_equal(gate.target, [*expected, 0.0])
