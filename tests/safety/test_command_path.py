"""The whole command path, gate and controller together: every target the controller applies lies in
X_cfeas ∩ box, tick by tick, through the robot host's 2 kHz path (``robot_io.CommandPath.tick`` feeding
the simulator's control loop)."""

from __future__ import annotations

import numpy as np
import pytest

import messages as m
from closed_loop_data import DATA_DIR, load_closed_loop_data
from robot_host.command_gate import CommandGate, GateConfig
from robot_host.robot_io import CommandPath, gated_command
from robot_host.sim import ClosedLoopSim

TOL = 1e-9
FLAT = DATA_DIR / "closed_loop_+00.json"
# two corners of the flat X_cfeas: fast and upright, slow and crouched
_P = load_closed_loop_data(FLAT).p_cfeas
FAST_UPRIGHT, SLOW_CROUCHED = tuple(_P[8]), tuple(_P[0])
HEAD = m.Header("hcnav.WalkCommand", 1, 0.0, 0, "planning_host")


class Drive:
    """A simulated robot whose controller takes every tick's command from a command gate."""

    def __init__(self, gate_config: GateConfig) -> None:
        self.sim = ClosedLoopSim()
        h0 = self.sim.controller.command.qz_m
        self.path = CommandPath(CommandGate(gate_config, h0), h0)
        self.polytope = self.path.gate.polytope()
        self.sim.set_command_source(
            lambda reading: gated_command(self.path, self.sim.controller, float(self.sim.data.time),
                                          float(self.sim.data.time)))
        self.targets: list[tuple[float, float, float, float]] = []
        self._command: m.WalkCommand | None = None

    def command(self, vx: float, vy: float, qz: float, yaw_rate: float = 0.0) -> None:
        """Send this command now and every 0.1 s while running, like the reactive planner."""
        self._command = m.WalkCommand(float(vx), float(vy), float(qz), float(yaw_rate))

    def silence(self) -> None:
        """Stop sending (the gate's watchdog trips after 0.3 s)."""
        self._command = None

    def run(self, duration_s: float) -> None:
        every = round(0.1 / self.sim.model.opt.timestep)
        for k in range(round(duration_s / self.sim.model.opt.timestep)):
            if self._command is not None and k % every == 0:
                self.path.offer(self._command, HEAD)
            self.sim.step(1)
            self.targets.append(self.sim.controller.targets)

    def outside(self) -> list[tuple[float, ...]]:
        """The applied targets [vx, vy, q_z] outside X_cfeas ∩ box."""
        return [t for t in self.targets if not self.polytope.contains(np.array(t[:3]), TOL)]


def _per_axis(start, goal, t_s, accel=0.5, height_rate=0.12):
    """What two limiters in series made of a command change: each axis on its own."""
    out = np.array(start, dtype=float)
    limits = np.array([accel, accel, height_rate]) * t_s
    return out + np.clip(np.subtract(goal, start), -limits, limits)


def test_per_axis_limiting_leaves_x_cfeas_when_slowing_and_crouching():
    """The case the single limiter exists for: from (1.38, 0, 0.85) to (0.26, 0, 0.65), two corners of
    the flat X_cfeas. Limited per axis, the height arrives after 1.67 s while vx is still 0.55 m/s."""
    gate = CommandGate(GateConfig(feasible_set=str(FLAT), vx_range_mps=(-1.3, 1.4)))
    polytope = gate.polytope()
    start, goal = FAST_UPRIGHT, SLOW_CROUCHED
    assert polytope.contains(np.array(start), TOL) and polytope.contains(np.array(goal), TOL)
    mid = _per_axis(start, goal, 0.2 / 0.12)
    assert mid[2] == pytest.approx(0.65) and mid[0] == pytest.approx(0.547, abs=1e-3)
    assert not polytope.contains(mid, 1e-3)


def test_slowing_and_crouching_keeps_every_applied_target_in_x_cfeas():
    drive = Drive(GateConfig(feasible_set=str(FLAT), vx_range_mps=(-1.3, 1.4)))
    drive.command(*FAST_UPRIGHT)
    drive.run(3.5)
    assert drive.targets[-1][:3] == pytest.approx(FAST_UPRIGHT, abs=1e-9)
    drive.command(*SLOW_CROUCHED)
    drive.run(2.6)
    assert drive.targets[-1][:3] == pytest.approx(SLOW_CROUCHED, abs=1e-9)
    assert drive.outside() == []
    assert not drive.sim.monitor.fallen, drive.sim.monitor.events
    # the crouch took as long as its slowest component: vx, 1.12 m/s at 0.5 m/s^2
    crouch = np.array(drive.targets[-round(2.6 / 0.0005):])
    arrived = int(np.argmax(np.all(np.abs(crouch[:, :3] - SLOW_CROUCHED) < 1e-9, axis=1)))
    dv = FAST_UPRIGHT[0] - SLOW_CROUCHED[0]
    assert arrived * 0.0005 == pytest.approx(dv / 0.5, abs=0.002)


@pytest.mark.parametrize("slope", ["+00", "+10", "-10"])
def test_random_command_sequences_keep_every_applied_target_in_x_cfeas(slope):
    """Seeded random commands (inside and far outside the box and X_cfeas, at random intervals, with
    silences that trip the watchdog) through the gate holding the flat, uphill or downhill set."""
    rng = np.random.default_rng({"+00": 11, "+10": 12, "-10": 13}[slope])
    drive = Drive(GateConfig(feasible_set=str(DATA_DIR / f"closed_loop_{slope}.json")))
    for k in range(12):
        vx, vy = rng.uniform(-1.5, 1.8), rng.uniform(-0.8, 0.8)
        qz, yaw_rate = rng.uniform(0.55, 1.1), rng.uniform(-0.5, 0.5)
        drive.command(vx, vy, qz, yaw_rate)
        drive.run(float(rng.choice([0.1, 0.3, 0.6, 1.0])))
        if k in (5, 9):
            drive.silence()
            drive.run(0.5)
    assert drive.path.gate.projected >= 6 and drive.path.gate.watchdog_trips == 2
    moved = np.ptp(np.array(drive.targets)[:, :3], axis=0)
    assert moved[0] > 0.2 and moved[2] > 0.05  # the targets really travelled through the set
    assert drive.outside() == []


def test_inside_the_set_each_axis_keeps_its_own_rate():
    """Where limiting each axis on its own stays in X_cfeas, the limiter does so: vy reaches 0.2 m/s
    after 0.4 s while vx is still ramping to 0.5 m/s (the straight line would give vy 0.08)."""
    drive = Drive(GateConfig(feasible_set=str(FLAT)))
    drive.command(0.5, 0.2, 1.0)
    drive.run(1.2)
    at_0_4 = drive.targets[round(0.4 / 0.0005)]
    assert at_0_4[1] == pytest.approx(0.2, abs=1e-3) and at_0_4[0] == pytest.approx(0.2, abs=1e-3)
    assert drive.targets[-1][:3] == pytest.approx((0.5, 0.2, 1.0), abs=1e-9)
    assert drive.outside() == []


@pytest.mark.parametrize("implementation", ["compiled", "python"])
def test_a_watchdog_stop_brakes_to_zero_within_0_7_s_and_walking_resumes_at_the_normal_ramp(
        implementation, monkeypatch):
    """The planner goes silent while the robot walks diagonally at 0.45 + 0.3 m/s: the gate's
    watchdog trips 0.3 s after the last command and the controller brakes at
    ``brake_accel_limit_mps2`` (1.5 m/s^2), so the applied command is zero within 0.7 s of the
    last command, the robot stays up; when commands return it accelerates at the normal 0.5 m/s^2."""
    monkeypatch.setenv("HCNAV_2KHZ", implementation)
    drive = Drive(GateConfig(feasible_set=str(FLAT)))
    assert drive.sim.controller.implementation == implementation
    dt = drive.sim.model.opt.timestep
    drive.command(0.45, 0.3, 0.85)
    drive.run(3.0)
    assert drive.targets[-1][:2] == pytest.approx((0.45, 0.3), abs=1e-9)
    last_command_at = len(drive.targets) - round(0.1 / dt)  # sent every 0.1 s: the last one up to 0.1 s ago
    drive.silence()
    drive.run(2.0)
    after = np.array(drive.targets[last_command_at:])
    zero = int(np.argmax(np.all(np.abs(after[:, :2]) < 1e-9, axis=1)))
    assert 0.3 + 0.45 / 1.5 - 0.02 <= zero * dt <= 0.7, zero * dt
    assert np.all(np.abs(after[zero:, :2]) < 1e-9)
    assert not drive.sim.monitor.fallen, drive.sim.monitor.events
    assert drive.sim.controller.braking
    drive.command(0.45, 0.0, 0.85)
    drive.run(0.5)
    assert not drive.sim.controller.braking
    assert drive.targets[-1][0] == pytest.approx(0.5 * 0.5, abs=0.01)  # 0.5 m/s^2 for 0.5 s
    drive.run(2.0)
    assert not drive.sim.monitor.fallen, drive.sim.monitor.events


def test_a_stop_command_brakes_too():
    """The planner's own stop (stale input, no path): [0, 0, h, 0] ramps at the braking rate."""
    drive = Drive(GateConfig(feasible_set=str(FLAT)))
    dt = drive.sim.model.opt.timestep
    drive.command(0.45, 0.0, 0.85)
    drive.run(2.5)
    start = len(drive.targets)
    drive.command(0.0, 0.0, 0.85)
    drive.run(1.0)
    after = np.array(drive.targets[start:])
    zero = int(np.argmax(np.abs(after[:, 0]) < 1e-9))
    assert zero * dt == pytest.approx(0.45 / 1.5, abs=0.01)
    assert not drive.sim.monitor.fallen, drive.sim.monitor.events
