"""H-LIP step-to-step map: orbits are fixed points and the deadbeat gain converges in two steps."""

from __future__ import annotations

import math

import pytest

from messages import WalkCommand
from robot_host.controller import check_command
from robot_host.controller_config import ControllerConfig
from robot_host.hlip import (HlipStepper, deadbeat_gain, hlip_step, lip_lambda, lip_predict,
                             nominal_steps, orbit_pre_impact)

T = 0.4
LAM = lip_lambda(0.9)


def _flow_one_step(x, v, u):
    return lip_predict(x - u, v, LAM, T)


def test_period_one_orbit_is_a_fixed_point_with_mean_speed():
    v_d = 0.6
    u = v_d * T
    x, v = orbit_pre_impact(u, u, LAM, T)
    assert x == pytest.approx(u / 2)            # symmetric about the foot
    assert _flow_one_step(x, v, u) == pytest.approx((x, v))


def test_period_two_orbit_alternates():
    ua, ub = nominal_steps(0.2, T, 0.2, 1.0)
    assert ua + ub == pytest.approx(2 * 0.2 * T)
    xa, va = orbit_pre_impact(ua, ub, LAM, T)
    xb, vb = orbit_pre_impact(ub, ua, LAM, T)
    assert _flow_one_step(xa, va, ua) == pytest.approx((xb, vb))
    assert _flow_one_step(xb, vb, ub) == pytest.approx((xa, va))


def test_deadbeat_controller_reaches_the_orbit_in_two_steps():
    v_d = 0.5
    x, v = 0.05, -0.3                      # far from the orbit
    for _ in range(2):
        u = hlip_step(x, v, v_d * T, v_d * T, LAM, T)
        x, v = _flow_one_step(x, v, u)
    assert (x, v) == pytest.approx(orbit_pre_impact(v_d * T, v_d * T, LAM, T), abs=1e-9)
    assert deadbeat_gain(LAM, T)[1] == pytest.approx(1 / (math.tanh(LAM * T) * LAM))


def test_bad_inputs_are_rejected():
    with pytest.raises(ValueError, match="-1"):
        lip_lambda(-1.0)
    with pytest.raises(ValueError, match="qz_m"):
        check_command(WalkCommand(0.0, 0.0, 2.0, 0.0))
    with pytest.raises(ValueError, match="vx_mps"):
        check_command(WalkCommand(float("nan"), 0.0, 1.0, 0.0))
    with pytest.raises(ValueError, match="whole number"):
        ControllerConfig(step_time_s=0.40025)


def test_cached_stepper_matches_the_closed_form():
    stepper = HlipStepper(T)
    stepper.set_height(0.9)
    for x, v, t_left, ua, ub in [(0.02, 0.4, 0.3, 0.2, 0.2), (-0.1, 0.2, 0.1, 0.28, -0.12)]:
        xp, vp = lip_predict(x, v, LAM, t_left)
        expected = hlip_step(xp, vp, ua, ub, LAM, T)
        assert stepper.step(x, v, t_left, ua, ub) == pytest.approx(expected)
    with pytest.raises(ValueError, match="set_height"):
        HlipStepper(T).step(0.0, 0.0, 0.1, 0.0, 0.0)
