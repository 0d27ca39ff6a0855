"""X_cfeas cut to the directions the camera sees (limit_to_view); commands under the ceiling bound (cap_height)."""

import math

import numpy as np
import pytest
from scipy.spatial import ConvexHull, Delaunay

from closed_loop_data import DATA_DIR, load_closed_loop_data
from planning_host.view_cut import limit_to_view


def _inside(points: np.ndarray, hull_pts: np.ndarray) -> np.ndarray:
    return Delaunay(hull_pts).find_simplex(points) >= 0


def test_view_cut_keeps_only_seen_directions_inside_the_measured_set():
    data = load_closed_loop_data(DATA_DIR / "closed_loop_+00.json", expected_slope_deg=0.0)
    cut = limit_to_view(data, 0.2, 40.0, 0.15)
    k = math.tan(math.radians(40.0))
    v = cut.p_cfeas
    assert np.all(np.abs(v[:, 1]) <= k * v[:, 0] + 0.15 + 1e-7)
    assert np.all(v[:, 0] >= -0.2 - 1e-7)
    eq = ConvexHull(data.p_cfeas).equations
    assert np.all(eq[:, :3] @ v.T + eq[:, 3:] <= 1e-7)  # every vertex inside or on the measured hull
    qz = 0.5 * (data.p_cfeas[:, 2].min() + data.p_cfeas[:, 2].max())
    assert _inside(np.array([[0.0, 0.0, qz]]), v)[0]  # standing in place
    rng = np.random.default_rng(0)
    lo, hi = data.p_cfeas.min(axis=0), data.p_cfeas.max(axis=0)
    samples = rng.uniform(lo, hi, size=(4000, 3))
    expected = _inside(samples, data.p_cfeas) & (np.abs(samples[:, 1]) <= k * samples[:, 0] + 0.15) \
        & (samples[:, 0] >= -0.2)
    np.testing.assert_array_equal(_inside(samples, v), expected)
    # sideways walking at standstill is limited to the allowance; forward walking keeps its width
    assert not _inside(np.array([[0.0, 0.3, qz]]), v)[0]
    assert _inside(np.array([[0.6, 0.3, 0.95]]), v)[0]


def test_no_view_cut_when_turned_off():
    data = load_closed_loop_data(DATA_DIR / "closed_loop_+00.json", expected_slope_deg=0.0)
    assert limit_to_view(data, 5.0, 0.0, 0.0) is data


def test_commands_never_ask_for_more_height_than_the_ceiling_bound():
    from planning_host.local_map import LocalMap
    from planning_host.navigator import cap_height

    def lmap(h_min: float, constrained: bool) -> LocalMap:
        return LocalMap(np.zeros((0, 2)), 0.25, h_min, constrained, np.zeros((4, 2)), 0.0)

    c = np.array([0.35, 0.0, 0.79, 0.0])
    assert cap_height(c, lmap(0.82, True), 0.05) and c[2] == pytest.approx(0.77)
    c = np.array([0.35, 0.0, 0.76, 0.0])
    assert not cap_height(c, lmap(0.82, True), 0.05) and c[2] == 0.76
    c = np.array([0.35, 0.0, 0.95, 0.0])
    assert not cap_height(c, lmap(1.0, False), 0.05) and c[2] == 0.95
    # a ceiling within the map's tolerance below the lowest walking height: capped at that height
    c = np.array([0.35, 0.0, 0.95, 0.0])
    assert cap_height(c, lmap(0.692, True), 0.05, lowest_qz_m=0.65) and c[2] == pytest.approx(0.65)


def test_a_capped_command_is_slowed_into_x_cfeas():
    from planning_host.navigator import slow_into

    data = load_closed_loop_data(DATA_DIR / "closed_loop_+00.json", expected_slope_deg=0.0)
    lowest = float(data.p_cfeas[:, 2].min())
    fast = float(data.p_cfeas[:, 0].max())
    c = np.array([fast, 0.0, lowest + 0.01, 0.1])  # as fast as the set allows anywhere, crouched
    assert not data.contains(c[None, :3])[0]
    assert slow_into(c, data)
    assert data.contains(c[None, :3])[0] and 0.0 < c[0] < fast and c[3] == 0.1
    c2 = c.copy()
    assert not slow_into(c2, data) and np.array_equal(c2, c)  # already inside: unchanged
