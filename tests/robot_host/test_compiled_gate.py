"""The command gate's compiled per-tick step against its Python reference."""

from __future__ import annotations

import numpy as np

from robot_host.command_gate import CommandGate, GateConfig


def _drive(gate: CommandGate, rng: np.random.Generator, ticks: int) -> np.ndarray:
    """Commands at about 10 Hz with gaps that trip the watchdog; the gate's output every tick."""
    out = np.empty((ticks, 4))
    height = 0.95
    for i in range(ticks):
        t = i * 0.0005
        in_gap = 3000 <= i < 4500          # 0.75 s without commands: the watchdog trips
        if i % 200 == 0 and not in_gap:
            c = np.array([rng.uniform(-1.0, 1.6), rng.uniform(-0.7, 0.7), rng.uniform(0.6, 1.05),
                          rng.uniform(-0.5, 0.5)])
            if i == 1000:
                c[0] = np.nan                # refused
            gate.offer(c, t, ground_slope_deg=0.0)
        o, _ = gate.output(t, height)
        out[i] = o
    return out


def test_compiled_gate_output_equals_the_reference():
    rng_a, rng_b = np.random.default_rng(7), np.random.default_rng(7)
    ref = CommandGate(GateConfig(), 1.0, implementation="python")
    fast = CommandGate(GateConfig(), 1.0, implementation="compiled")
    a, b = _drive(ref, rng_a, 6000), _drive(fast, rng_b, 6000)
    assert np.max(np.abs(a - b)) <= 1e-12
    assert (ref.rejected, ref.clipped, ref.projected, ref.watchdog_trips) == \
           (fast.rejected, fast.clipped, fast.projected, fast.watchdog_trips)
    assert ref.watchdog_trips >= 1 and ref.rejected == 1
    # the output moved (rate limited: at most accel * dt per tick in vx)
    assert np.ptp(a[:, 0]) > 0.2
    assert np.max(np.abs(np.diff(a[:, 0]))) <= GateConfig().accel_max_mps2 * 0.0005 + 1e-12


def test_compiled_gate_box_only_equals_the_reference():
    cfg = GateConfig(feasible_set="none")
    ref = CommandGate(cfg, 1.0, implementation="python")
    fast = CommandGate(cfg, 1.0, implementation="compiled")
    a = _drive(ref, np.random.default_rng(3), 3000)
    b = _drive(fast, np.random.default_rng(3), 3000)
    assert np.max(np.abs(a - b)) <= 1e-12
