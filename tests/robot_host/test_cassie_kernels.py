"""Cassie's compiled leg kinematics (robot_host/compiled/cassie_kernels.py) against MuJoCo's.

Every output of ``CassieKinematics.update`` on random encoder poses, and the controller's torques
on the ticks of a walk: the compiled path must give what the MuJoCo reference gives."""

from __future__ import annotations

import numpy as np
import pytest

from robot_host.cassie_controller import CassieController
from robot_host.cassie_kinematics import CassieKinematics
from robot_host.compiled import recording

FIELDS = ("foot_m", "foot_vel_mps", "jac_motor", "jac_rot_motor", "sole_dir", "sole_turn",
          "gravity_motor_nm", "hip_axes", "com_m")


def _random_reading(rng):
    """Joint angles in Cassie's ranges (motors, then shin, tarsus, foot joint per leg) and rates."""
    q = rng.uniform(-0.35, 0.35, 16)
    for knee in (3, 8):
        q[knee] = rng.uniform(-2.0, -0.8)
    for tarsus in (11, 14):
        q[tarsus] = rng.uniform(0.9, 2.2)
    for foot in (4, 9, 12, 15):
        q[foot] = rng.uniform(-2.0, -0.8)
    return q, rng.normal(0.0, 3.0, 16)


def test_compiled_kinematics_equal_mujocos_on_random_poses():
    ref, fast = CassieKinematics("python"), CassieKinematics("compiled")
    assert ref.implementation == "python" and fast.implementation == "compiled"
    rng = np.random.default_rng(7)
    worst = dict.fromkeys(FIELDS, 0.0)
    for _ in range(100):
        q, dq = _random_reading(rng)
        g = rng.normal(size=3)
        for gravity in (9.81 * g / np.linalg.norm(g), None):
            a, b = ref.update(q, dq, gravity), fast.update(q, dq, gravity)
            for leg in (0, 1):
                for name in FIELDS:
                    x, y = np.asarray(getattr(a[leg], name)), np.asarray(getattr(b[leg], name))
                    assert x.shape == y.shape, name
                    worst[name] = max(worst[name], float(np.max(np.abs(x - y))))
            if gravity is None:
                assert not np.any(b[0].gravity_motor_nm) and not np.any(b[1].gravity_motor_nm)
    assert max(worst.values()) < 1e-12, worst
    # the poses moved the feet and loaded the joints: the comparison is not of zeros
    assert np.linalg.norm(a[0].foot_m) > 0.3 and np.abs(a[0].gravity_motor_nm).max() == 0.0
    q, dq = _random_reading(rng)
    assert np.abs(ref.update(q, dq, np.array((0.0, 0.0, -9.81)))[0].gravity_motor_nm).max() > 0.1


def test_each_tick_gives_fresh_arrays():
    """A LegState kept from one tick (the controller keeps last_state) is not overwritten by the next."""
    fast = CassieKinematics("compiled")
    rng = np.random.default_rng(3)
    q, dq = _random_reading(rng)
    first = fast.update(q, dq, None)
    kept = first[0].foot_m.copy()
    q2, dq2 = _random_reading(rng)
    fast.update(q2, dq2, None)
    assert np.array_equal(first[0].foot_m, kept)


@pytest.fixture(scope="module")
def walk_readings():
    """2 s of Cassie walking (0.4 m/s, then turning and crouching) with the MuJoCo reference in
    the loop: every tick's reading and command."""
    return recording.record_cassie_walk(2.0, ((0.0, (0.4, 0.0, 0.95, 0.0)), (1.0, (0.3, 0.1, 0.8, 0.3))))


def test_controller_torques_equal_on_a_walk(walk_readings):
    readings, commands = walk_readings
    assert len(readings) >= 4000
    ref, fast = CassieController(implementation="python"), CassieController(implementation="compiled")
    assert ref.estimator.kinematics.implementation == "python"
    worst = recording.replay_controllers(readings, commands, (ref, fast))
    assert ref.steps_taken >= 4 and ref.steps_taken == fast.steps_taken
    assert worst <= 1e-9, f"largest torque difference {worst:.3g} N m"


def test_compiled_controllers_state_and_touchdowns_equal_the_reference(walk_readings):
    """The compiled controller builds ``last_state`` only when asked (from the tick's arrays): the
    state, the watchdog's height and slope readouts and the touchdown records are the reference's,
    and a state kept from one tick is not changed by the next."""
    readings, commands = walk_readings
    ref, fast = CassieController(implementation="python"), CassieController(implementation="compiled")
    assert fast.last_state is None and fast.estimated_height_m() is None
    worst, kept = 0.0, None
    for i, (reading, command) in enumerate(zip(readings, commands)):
        for c in (ref, fast):
            if c.command != command:
                c.set_command(command)
            c.tick(reading)
        if i % 97 == 0:   # asked now and then, as the robot node's state publisher does
            a, b = ref.last_state, fast.last_state
            assert b is fast.last_state, "one tick's state is built once"
            for name in ("q_z_m", "yaw_rad", "vel_mps", "pelvis_rel_stance_m", "ground_slope", "rot"):
                worst = max(worst, float(np.max(np.abs(np.asarray(getattr(a, name), dtype=float)
                                                       - np.asarray(getattr(b, name), dtype=float)))))
            worst = max(worst, abs(ref.estimated_height_m() - fast.estimated_height_m()),
                        abs(ref.estimated_heading_slope_deg() - fast.estimated_heading_slope_deg()))
            if kept is None:
                kept = (b, b.q_z_m, b.vel_mps.copy())
    assert worst <= 1e-9, worst
    assert kept[0].q_z_m == kept[1] and np.array_equal(kept[0].vel_mps, kept[2])
    assert len(ref.touchdowns) >= 4 and len(ref.touchdowns) == len(fast.touchdowns)
    for a, b in zip(ref.touchdowns, fast.touchdowns):
        assert a.stamp_s == b.stamp_s and a.stance_leg == b.stance_leg
        assert abs(a.q_z_m - b.q_z_m) <= 1e-9 and abs(a.vx_mps - b.vx_mps) <= 1e-9
        assert np.allclose(a.foot_rel_pelvis_m, b.foot_rel_pelvis_m, atol=1e-9, rtol=0.0)
    fast.reset()
    assert fast.last_state is None and fast.estimated_heading_slope_deg() is None


def test_compiled_estimator_equals_the_reference_on_a_walk(walk_readings):
    from robot_host.cassie_estimator import BOTH, CassieEstimator

    readings, _ = walk_readings
    ref, fast = CassieEstimator(implementation="python"), CassieEstimator(implementation="compiled")
    worst, loaded = 0.0, 0
    for i, reading in enumerate(readings):
        stance = BOTH if i < 200 else (i // 700) % 2   # double support, then alternating legs
        a, b = ref.update(reading, stance), fast.update(reading, stance)
        for name in a._fields:
            x, y = getattr(a, name), getattr(b, name)
            if name == "legs":
                x = np.concatenate([np.ravel(getattr(leg, f)) for leg in x for f in FIELDS])
                y = np.concatenate([np.ravel(getattr(leg, f)) for leg in y for f in FIELDS])
            worst = max(worst, float(np.max(np.abs(np.asarray(x, dtype=float) - np.asarray(y, dtype=float)))))
        loaded += stance != BOTH and a.leg_load_n_m[stance] >= ref.config.slope_load_n_m
    assert loaded > 100, "the slope update never ran"
    assert worst <= 1e-9, worst
    ref.reset(), fast.reset()
    a, b = ref.update(readings[0], BOTH), fast.update(readings[0], BOTH)
    assert np.allclose(a.vel_mps, b.vel_mps, atol=1e-12)


def test_compiled_motor_drivers_equal_the_reference():
    """Cassie's simulated motor drivers (peak torque, the DC-motor line while motoring) on both paths."""
    from robot_host.cassie_backend import CassieBackend
    from robot_host.sim import ClosedLoopSim
    from simworld import worlds

    sim = ClosedLoopSim(worlds.flat_scenario("cassie_drivers"), robot="cassie")
    ref = CassieBackend(sim.model, sim.data, implementation="python")
    fast = CassieBackend(sim.model, sim.data, implementation="compiled")
    rng = np.random.default_rng(11)
    clipped = 0
    for _ in range(200):
        sim.data.qvel[ref.qvel_motor_idx] = rng.normal(0.0, 8.0, 10)   # up to the no-load speeds
        tau = rng.normal(0.0, 1.5, 10) * ref.peak_nm
        ref.write_torques(tau)
        a = sim.data.ctrl[:10].copy()
        fast.write_torques(tau)
        assert np.allclose(sim.data.ctrl[:10], a, rtol=0.0, atol=1e-12)
        clipped += int(np.sum(np.abs(a) < np.abs(tau) - 1e-9))
    assert clipped > 100   # the limits were exercised
    with pytest.raises(ValueError, match="finite"):
        fast.write_torques(np.full(10, np.nan))
