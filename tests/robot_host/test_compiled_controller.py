"""The compiled 2 kHz path against the Python reference, on the ticks of a recorded walk.

The recording (``tests/robot_host/data/walk_ticks.npz``, ``robot_host.compiled.recording``) holds
the sensor readings, commands and torques of 2 s of the reference walking onto the 10 deg incline
of ``slopes``; both implementations replay it from a fresh controller.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from robot_host import compiled
from robot_host.compiled import recording
from robot_host.controller import WalkingController
from robot_host.estimator import StateEstimator

REPO = Path(__file__).resolve().parents[2]
RECORDING = Path(__file__).resolve().parent / "data" / "walk_ticks.npz"
TOL_NM = 1e-9


@pytest.fixture(scope="module")
def rec() -> recording.TickRecording:
    return recording.load(RECORDING)


@pytest.fixture(scope="module")
def replays(rec):
    ref = WalkingController(implementation="python")
    fast = WalkingController(implementation="compiled")
    return ref, recording.replay(rec, ref), fast, recording.replay(rec, fast)


def test_recording_is_a_real_walk_onto_the_slope(rec, replays):
    ref, _, _, _ = replays
    assert len(rec) == 4000
    assert ref.steps_taken >= 4
    # the estimator has seen the incline: ground rising along the heading (10 deg at full contact)
    assert math.degrees(math.atan(ref.last_state.ground_slope[0])) > 2.0
    # the commands changed twice (speed, heading rate and height), and the target followed on the
    # straight segment at the controller's rates
    assert ref.targets == pytest.approx(tuple(rec.command[-1]), abs=0.2)
    assert len(np.unique(rec.command, axis=0)) == 3


def test_reference_reproduces_the_recorded_torques(rec, replays):
    _, tau_ref, _, _ = replays
    err = np.max(np.abs(tau_ref - rec.tau_nm))
    assert err <= TOL_NM, (f"the Python reference no longer gives the recorded torques (max {err:.3g} N m): "
                           "after a deliberate controller change re-record with "
                           "python -m robot_host.compiled.recording --out tests/robot_host/data/walk_ticks.npz")


def test_compiled_torques_equal_the_reference(replays):
    _, tau_ref, _, tau_fast = replays
    assert np.all(np.isfinite(tau_fast))
    assert np.max(np.abs(tau_fast - tau_ref)) <= TOL_NM


def test_compiled_state_equals_the_reference(replays):
    ref, _, fast, _ = replays
    assert fast.implementation == "compiled" and ref.implementation == "python"
    assert (fast.stance_leg, fast.steps_taken) == (ref.stance_leg, ref.steps_taken)
    assert fast.phase == pytest.approx(ref.phase, abs=1e-12)
    assert fast.targets == pytest.approx(ref.targets, abs=1e-12)
    assert len(fast.touchdowns) == len(ref.touchdowns) >= 4
    for a, b in zip(fast.touchdowns, ref.touchdowns):
        assert a.stance_leg == b.stance_leg and a.command == b.command
        assert np.allclose([a.stamp_s, a.leg_length_m, a.leg_angle_rad, a.abduction_rad, *a.foot_rel_pelvis_m,
                            a.vx_mps, a.vy_mps, a.q_z_m],
                           [b.stamp_s, b.leg_length_m, b.leg_angle_rad, b.abduction_rad, *b.foot_rel_pelvis_m,
                            b.vx_mps, b.vy_mps, b.q_z_m], rtol=0, atol=1e-12)
    sa, sb = fast.last_state, ref.last_state
    assert type(sa) is type(sb)
    for name in sb._fields:
        va, vb = getattr(sa, name), getattr(sb, name)
        if name == "leg_jac":
            assert [v is None for v in va] == [v is None for v in vb]
            va, vb = [c for c in va if c is not None], [c for c in vb if c is not None]
        assert np.allclose(np.asarray(va, dtype=float), np.asarray(vb, dtype=float), rtol=0, atol=1e-12), name


def test_reset_replays_identically(rec, replays):
    _, _, fast, tau_fast = replays
    fast.reset()
    assert fast.steps_taken == 0 and fast.last_state is None and fast.phase == 0.0
    again = recording.replay(rec, fast)
    assert np.array_equal(again, tau_fast)


def test_compiled_estimator_equals_the_reference(rec, replays):
    ref_ctl = replays[0]
    stance_of_tick = np.zeros(len(rec), dtype=int)
    # the stance sequence of the controller's phase clock: switch at each touchdown stamp
    switches = [td.stamp_s for td in ref_ctl.touchdowns]
    leg = 0
    for i, t in enumerate(rec.stamp_s):
        while switches and t >= switches[0]:
            switches.pop(0)
            leg = 1 - leg
        stance_of_tick[i] = leg
    py, fast = StateEstimator(implementation="python"), StateEstimator(implementation="compiled")
    worst = 0.0
    for i in range(0, len(rec)):
        reading = rec.reading(i)
        a, b = py.update(reading, int(stance_of_tick[i])), fast.update(reading, int(stance_of_tick[i]))
        worst = max(worst, abs(a.q_z_m - b.q_z_m), max(abs(x - y) for x, y in zip(a.vel_mps, b.vel_mps)),
                    max(abs(x - y) for x, y in zip(a.ground_slope, b.ground_slope)))
    assert worst <= 1e-12
    assert a.ground_slope[0] > 0.03   # the slope was learnt by both


def test_default_is_compiled_and_environment_picks_the_reference(monkeypatch):
    monkeypatch.delenv(compiled.IMPLEMENTATION_ENV, raising=False)
    assert WalkingController().implementation == "compiled"
    monkeypatch.setenv(compiled.IMPLEMENTATION_ENV, "python")
    assert WalkingController().implementation == "python"
    assert WalkingController(implementation="compiled").implementation == "compiled"
    monkeypatch.setenv(compiled.IMPLEMENTATION_ENV, "fast")
    with pytest.raises(ValueError, match="HCNAV_2KHZ"):
        WalkingController()
    with pytest.raises(ValueError, match="implementation"):
        WalkingController(implementation="cython")


def test_missing_compiled_module_is_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "robot_host.compiled.kernels", None)   # import raises ImportError
    with pytest.raises(compiled.CompiledPathUnavailable, match="HCNAV_2KHZ=python"):
        WalkingController(implementation="compiled")
    assert WalkingController(implementation="python").implementation == "python"


def test_bad_recording_files_are_refused(tmp_path, rec):
    with pytest.raises(recording.RecordingError, match="no such recording"):
        recording.load(tmp_path / "none.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(recording.RecordingError, match="not a tick recording"):
        recording.load(tmp_path / "junk.npz")
    bad = recording.TickRecording(rec.stamp_s[:10], {k: v[:10] for k, v in rec.readings.items()},
                                  rec.command[:10], rec.tau_nm[:9], rec.start_xy_yaw)
    recording.save(bad, tmp_path / "short.npz")
    with pytest.raises(recording.RecordingError, match="tau_nm has shape"):
        recording.load(tmp_path / "short.npz")


@pytest.mark.slow
def test_parallel_processes_compiling_into_one_fresh_cache(tmp_path):
    """Two processes that find no cache compile at once into the same NUMBA_CACHE_DIR; both run,
    give the reference torques, and a third process loads the cache they wrote."""
    code = ("import numpy as np; from robot_host.compiled import recording; "
            "from robot_host.controller import WalkingController; "
            f"rec = recording.load({str(RECORDING)!r}); "
            "tau = recording.replay(rec, WalkingController(implementation='compiled')); "
            "print(float(np.max(np.abs(tau - rec.tau_nm))))")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"), PYTHONPATH=str(REPO))
    procs = [subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    for p, (out, err) in zip(procs, outs):
        assert p.returncode == 0, err
        assert float(out.strip()) <= TOL_NM
    assert any((tmp_path / "cache").rglob("*.nbi"))
    third = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert third.returncode == 0 and float(third.stdout.strip()) <= TOL_NM


def test_closed_loop_walks_are_identical():
    """The same closed-loop walk (1.5 s, turning) with either implementation: the same robot state."""
    from messages import WalkCommand
    from robot_host.sim import ClosedLoopSim

    qpos = {}
    for impl in ("python", "compiled"):
        with compiled.default_implementation(impl):
            sim = ClosedLoopSim()
        assert sim.controller.implementation == impl
        sim.set_command(WalkCommand(0.6, 0.05, 0.92, 0.3))
        summary = sim.run(1.5)
        assert not summary.fell and summary.steps >= 3
        qpos[impl] = sim.data.qpos.copy()
    assert np.max(np.abs(qpos["python"] - qpos["compiled"])) <= 1e-9


def test_last_state_read_from_another_thread_is_one_whole_tick(rec):
    """The node thread reads ``last_state`` while the control thread ticks: every state it gets is
    the estimate of one tick (its joint angles are that tick's reading)."""
    import threading

    ctl = WalkingController(implementation="compiled")
    by_stamp: dict[float, list[np.ndarray]] = {}   # the first two readings share t = 0
    for i, t in enumerate(rec.stamp_s):
        by_stamp.setdefault(float(t), []).append(rec.readings["joint_pos_rad"][i])
    seen, done = [], threading.Event()

    def reader():
        while not done.is_set():
            s = ctl.last_state
            if s is not None:
                seen.append(s)

    thread = threading.Thread(target=reader)
    thread.start()
    try:
        recording.replay(rec, ctl)
    finally:
        done.set()
        thread.join()
    assert len(seen) > 100
    for s in seen:
        q = np.array(s.leg_q[0] + s.leg_q[1])
        assert any(np.array_equal(q, r) for r in by_stamp[s.stamp_s])


def test_compiled_rate_limiter_equals_the_reference_inside_x_cfeas():
    """The target update alone, on seeded command jumps between points of the flat X_cfeas ∩ box
    (corner to corner, as the reactive planner may send them): the same targets as the reference,
    through both of its branches (each axis on its own, and the straight segment when that would
    leave the region)."""
    from types import SimpleNamespace

    import messages as m
    from robot_host.command_gate import CommandGate, GateConfig
    from robot_host.compiled import kernels as k

    gate = CommandGate(GateConfig(), 1.0)
    region = gate.region()
    ref = WalkingController(implementation="python")
    fast = WalkingController(implementation="compiled")
    for c in (ref, fast):
        c.feasible_region = region
    straight = {"n": 0}
    in_region = ref._in_region

    def counting(p):
        inside = in_region(p)
        straight["n"] += not inside
        return inside

    ref._in_region = counting
    rng = np.random.default_rng(5)
    lows, highs = np.array([-0.6, -0.5, 0.65]), np.array([1.2, 0.5, 1.0])
    cs, p = fast._kernel_state, fast._kernel_params
    e = np.zeros(k.E_SIZE)
    ref._yaw_target, cs[k.CS_YAW_TARGET] = 0.0, 0.0
    dt = 0.0005
    for jump in range(40):
        raw = np.append(rng.uniform(lows, highs), rng.uniform(-0.3, 0.3))
        assert gate.offer(raw, 0.0)
        cmd = m.WalkCommand(*(float(v) for v in gate.output(0.0, 1.0)[0]))
        ref.set_command(cmd)
        fast.set_command(cmd)
        for _ in range(int(rng.integers(200, 3000))):
            yaw = float(rng.uniform(-3.0, 3.0))
            e[k.E_YAW] = yaw
            ref._update_targets(dt, SimpleNamespace(yaw_rad=yaw))
            k._update_targets(cs, p, e, fast._kernel_region, dt)
            assert fast.targets == pytest.approx(ref.targets, abs=1e-12)
            assert (cs[k.CS_Z_RATE], cs[k.CS_YAW_TARGET]) == pytest.approx((ref._z_rate, ref._yaw_target), abs=1e-9)
    assert straight["n"] > 100   # the straight-segment branch ran
