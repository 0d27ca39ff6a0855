"""vSLIP model (paper §IV): CasADi and numpy agree, foot placement follows eq. 5-6."""

import math
from pathlib import Path

import numpy as np
import pytest

from closed_loop_data import load_closed_loop_data
from planning_host.vslip import VslipModel, casadi_functions, rk4_rollout

FIXTURE = Path(__file__).parent / "fixtures" / "closed_loop_test_fixture.json"


def test_casadi_and_numpy_dynamics_agree():
    model = VslipModel.from_data(load_closed_loop_data(FIXTURE))
    fn = casadi_functions(model)
    rng = np.random.default_rng(5)
    for _ in range(20):
        x = np.concatenate([rng.uniform(-1, 1, 2), rng.uniform(0.7, 1.0, 1), rng.uniform(-3, 3, 1),
                            rng.uniform(-1, 1, 4)])
        u = rng.uniform(-5, 5, 4)
        f = x[:2] + rng.uniform(-0.3, 0.3, 2)
        np.testing.assert_allclose(np.array(fn["rhs"](x, u, f)).ravel(), model.rhs(x, u, f), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(np.array(fn["foothold"](x)).ravel(), model.next_foothold(x), atol=1e-12)
        np.testing.assert_allclose(float(fn["leg_sq"](x, f)), model.leg_length(x, f) ** 2, rtol=1e-12)


def test_foot_placement_is_rotated_by_the_heading():
    model = VslipModel.from_data(load_closed_loop_data(FIXTURE))
    ahead = model.next_foothold(np.array([1.0, 2.0, 0.9, 0.0, 0.8, 0.0, 0.0, 0.0]))
    turned = model.next_foothold(np.array([1.0, 2.0, 0.9, math.pi / 2, 0.0, 0.8, 0.0, 0.0]))
    assert ahead[0] > 1.0 and abs(ahead[1] - 2.0) < 1e-12  # walking forward: foot placed ahead
    np.testing.assert_allclose(turned - [1.0, 2.0], [-(ahead[1] - 2.0), ahead[0] - 1.0], atol=1e-12)
    q_ll, q_la, q_1 = model.A @ np.array([0.8, 0.0, 0.9]) + model.b
    assert ahead[0] - 1.0 == pytest.approx(q_ll * math.cos(q_la) * math.cos(q_1), rel=1e-12)


def test_the_spring_holds_the_weight_near_its_fitted_height():
    model = VslipModel.from_data(load_closed_loop_data(FIXTURE))
    x = np.array([0.0, 0.0, 0.85, 0.0, 0.0, 0.0, 0.0, 0.0])
    acc_z = model.rhs(x, np.zeros(4), np.zeros(2))[6]
    assert abs(acc_z) < 0.5  # the fixture fits K(l) (l0/l - 1) l = m g on [0.6, 1.0] m
    xs, feet = rk4_rollout(model, x, np.zeros((13, 4)), 1.0 / 12.0, 6, np.zeros(2))
    assert np.all(np.isfinite(xs)) and np.abs(xs[:, 2] - 0.85).max() < 0.2  # a bounded bounce
    np.testing.assert_allclose(feet[6], model.next_foothold(xs[6]))
