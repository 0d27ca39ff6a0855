"""Latency compensation: the state predicted for when a command will act."""

import math

import numpy as np
import pytest

from planning_host.latency import predict_state
from planning_host.planners import Plan


def _plan(stamp_s=10.0, vx=0.4, wz=0.2, qz0=0.95, dqz=-0.1, n=6, horizon_s=0.5):
    """A straight plan at vx along x from x = 1 (yaw rate wz, height falling at dqz m/s)."""
    t = stamp_s + np.linspace(0.0, horizon_s, n + 1)
    dt = t - stamp_s
    states = np.zeros((n + 1, 8))
    states[:, 0] = 1.0 + vx * dt
    states[:, 2] = qz0 + dqz * dt
    states[:, 3] = 0.3 + wz * dt
    states[:, 4], states[:, 6], states[:, 7] = vx, dqz, wz
    return Plan(stamp_s=stamp_s, t_s=t, states=states, inputs=np.zeros((n + 1, 4)),
                footholds_xy_m=np.zeros((n + 1, 2)), target=states[-1], h_min_m=math.inf,
                solve_time_s=0.01, iterations=5, solver="test")


X0 = np.array([1.05, 0.2, 0.94, 0.31, 0.0, 0.0, 0.0, 0.0])


def test_moves_position_yaw_and_height_along_the_last_plan_and_keeps_velocities():
    plan = _plan()
    x = predict_state(X0, plan, from_s=10.08, act_s=10.08 + 0.15)
    assert x[0] == pytest.approx(X0[0] + 0.4 * 0.15)
    assert x[1] == pytest.approx(X0[1])
    assert x[2] == pytest.approx(X0[2] - 0.1 * 0.15)
    assert x[3] == pytest.approx(X0[3] + 0.2 * 0.15)
    assert np.array_equal(x[4:], X0[4:])  # the caller's initial-velocity policy stands
    assert np.array_equal(X0, [1.05, 0.2, 0.94, 0.31, 0, 0, 0, 0])  # input untouched


def test_the_last_plans_own_lead_shifts_where_it_is_read():
    # the plan's node 0 stood for 10.0 + 0.1: real time 10.2 is plan time 10.1
    plan = _plan(vx=0.0)
    states = plan.states.copy()
    states[:, 0] = 1.0 + 2.0 * (plan.t_s - 10.0) ** 2  # accelerating: where it is read matters
    plan = Plan(**{**plan.__dict__, "states": states})
    shifted = predict_state(X0, plan, 10.2, 10.3, plan_lead_s=0.1)
    assert shifted[0] - X0[0] == pytest.approx(2.0 * (0.2 ** 2 - 0.1 ** 2), abs=2e-3)
    plain = predict_state(X0, plan, 10.2, 10.3)
    assert plain[0] - X0[0] == pytest.approx(2.0 * (0.3 ** 2 - 0.2 ** 2), abs=2e-3)


def test_no_plan_or_no_lead_leaves_the_state_and_a_finished_plan_holds_still():
    assert np.array_equal(predict_state(X0, None, 1.0, 1.2), X0)
    assert np.array_equal(predict_state(X0, _plan(), 10.1, 10.1), X0)
    assert np.allclose(predict_state(X0, _plan(), 11.0, 11.3), X0)  # past the plan's end: it stopped there
    part = predict_state(X0, _plan(), 10.4, 10.7)  # only 0.1 s of the interval is still planned
    assert part[0] - X0[0] == pytest.approx(0.4 * 0.1)


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="x0"):
        predict_state(np.full(8, np.nan), None, 0.0, 0.1)
    with pytest.raises(ValueError, match="x0"):
        predict_state(np.zeros(7), None, 0.0, 0.1)
    with pytest.raises(ValueError, match="before"):
        predict_state(X0, None, 1.0, 0.9)
    with pytest.raises(ValueError, match="act_s"):
        predict_state(X0, None, 1.0, math.inf)
