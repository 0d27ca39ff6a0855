"""navigator.SwayFilter: the planners' start position without the gait's sideways sway."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planning_host.navigator import SwayFilter
from planning_host.params import ROBOT_BODIES, PlanningHostParams, for_robot


def _walk(t: float, sway_m: float = 0.05, period_s: float = 0.7) -> np.ndarray:
    """0.4 m/s ahead, 0.1 m/s to the left, a sideways sway of one period every two steps."""
    return np.array([0.4 * t, 0.1 * t + sway_m * math.sin(2 * math.pi * t / period_s)])


def _vel(t: float, sway_m: float = 0.05, period_s: float = 0.7) -> np.ndarray:
    w = 2 * math.pi / period_s
    return np.array([0.4, 0.1 + sway_m * w * math.cos(w * t)])


def test_the_sway_is_fitted_out_and_a_steady_walk_does_not_lag():
    f = SwayFilter(0.7)
    worst_raw, worst_fit = 0.0, 0.0
    for k in range(60):                      # the reactive cycle's 10 Hz
        t = 0.1 * k
        raw = _walk(t)
        f.add(t, raw, _vel(t))
        fit = f.xy(raw)
        if t >= 0.7:
            line = np.array([0.4 * t, 0.1 * t])
            worst_raw = max(worst_raw, float(np.abs(raw - line).max()))
            worst_fit = max(worst_fit, float(np.abs(fit - line).max()))
    assert worst_raw > 0.045
    assert worst_fit < 0.2 * worst_raw
    steady = SwayFilter(0.7)
    for k in range(20):
        steady.add(0.1 * k, _walk(0.1 * k, sway_m=0.0), _vel(0.1 * k, sway_m=0.0))
    assert np.allclose(steady.xy(_walk(1.9, sway_m=0.0)), _walk(1.9, sway_m=0.0), atol=1e-12)


def test_too_few_samples_a_jump_a_clock_going_back_or_no_window_give_the_raw_position():
    f = SwayFilter(0.7)
    for k in range(3):
        f.add(0.1 * k, _walk(0.1 * k), _vel(0.1 * k))
    assert np.array_equal(f.xy(_walk(0.2)), _walk(0.2))            # 3 samples
    for k in range(3, 10):
        f.add(0.1 * k, _walk(0.1 * k), _vel(0.1 * k))
    jumped = _walk(0.9) + np.array([0.0, 1.0])
    f.add(1.0, jumped, _vel(1.0))
    assert np.array_equal(f.xy(jumped), jumped)                    # relocalized: reset
    assert np.array_equal(f.xy(_walk(1.0)), _walk(1.0))            # and nothing left to fit
    for k in range(10):
        f.add(2.0 + 0.1 * k, _walk(2.0 + 0.1 * k), _vel(2.0 + 0.1 * k))
    f.add(0.5, _walk(0.5), _vel(0.5))                                         # the clock went back
    assert np.array_equal(f.xy(_walk(0.5)), _walk(0.5))
    off = SwayFilter(0.0)
    for k in range(10):
        off.add(0.1 * k, _walk(0.1 * k), _vel(0.1 * k))
    assert np.array_equal(off.xy(_walk(0.9)), _walk(0.9))
    f.add(math.nan, np.array([0.0, 0.0]), np.zeros(2))                          # ignored, no exception


def test_cassie_plans_from_the_filtered_position_and_the_biped_from_the_raw_one():
    assert PlanningHostParams().pose_sway_window_s == 0.0
    assert for_robot(PlanningHostParams(), "cassie").pose_sway_window_s == pytest.approx(0.7)
    assert "pose_sway_window_s" not in ROBOT_BODIES["biped"]
    with pytest.raises(ValueError, match="pose_sway_window_s"):
        PlanningHostParams(pose_sway_window_s=-0.1)
