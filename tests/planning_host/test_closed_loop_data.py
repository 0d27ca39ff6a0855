"""Closed-loop data loader: accepts the labelled test fixture, rejects malformed or mismatched files."""

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from closed_loop_data import (ClosedLoopDataError, closed_loop_data_path, load_closed_loop_data,
                              parse_closed_loop_data, save_closed_loop_data)

FIXTURE = Path(__file__).parent / "fixtures" / "closed_loop_test_fixture.json"


@pytest.fixture(scope="module")
def doc():
    return json.loads(FIXTURE.read_text())


def test_fixture_loads_and_is_labelled_as_a_fixture():
    data = load_closed_loop_data(FIXTURE, expected_slope_deg=0.0)
    assert data.p_cfeas.shape == (12, 3)
    assert "TEST FIXTURE" in data.provenance.note
    assert data.contains(np.array([[0.0, 0.0, 0.85], [0.9, 0.0, 0.85]])).tolist() == [True, True]
    assert data.contains(np.array([[0.9, 0.0, 0.7], [0.0, 0.0, 1.05]])).tolist() == [False, False]
    assert np.all(data.stiffness(np.linspace(0.6, 1.0, 5)) > 0.0)


def test_round_trip_through_save(tmp_path):
    data = load_closed_loop_data(FIXTURE)
    out = tmp_path / "closed_loop_+00.json"
    save_closed_loop_data(data, out)
    again = load_closed_loop_data(out)
    np.testing.assert_array_equal(again.p_cfeas, data.p_cfeas)
    np.testing.assert_array_equal(again.A, data.A)
    assert again.provenance == data.provenance


def _set(d, path, value):
    keys = path.split(".")
    for k in keys[:-1]:
        d = d[k]
    d[keys[-1]] = value


def _drop(d, path):
    keys = path.split(".")
    for k in keys[:-1]:
        d = d[k]
    del d[keys[-1]]


BAD = [
    ("schema", "schema", "hcnav.something_else"),
    ("version", "version", 2),
    ("nonfinite", "X_cfeas.p_cfeas", [[float("nan"), 0, 0.8]] + [[0.5, 0, 0.7]] * 3),
    ("shape", "X_cfeas.p_cfeas", [[0.5, 0.7], [0.1, 0.8], [0.2, 0.9], [0.3, 1.0]]),
    ("too_few", "X_cfeas.p_cfeas", [[0.5, 0, 0.7], [-0.3, 0, 0.7], [0, 0.2, 0.8]]),
    ("degenerate", "X_cfeas.p_cfeas", [[0.5, 0, 0.8], [-0.3, 0, 0.8], [0, 0.2, 0.8], [0, -0.2, 0.8], [0.1, 0.1, 0.8]]),
    ("yaw", "yaw_rate_range_radps", [0.1, 0.3]),
    ("A_shape", "foot_placement.A", [[1.0, 0.0], [0.0, 1.0]]),
    ("b_shape", "foot_placement.b", [0.0, 1.0]),
    ("mass", "vslip.m_kg", -31.0),
    ("l0", "vslip.l0_m", 0.9),
    ("stiffness", "vslip.K_coeffs", [-1000.0, 0.0, 0.0, 0.0]),
    ("K_shape", "vslip.K_coeffs", [1.0, 2.0, 3.0]),
    ("seed", "provenance.seed", "zero"),
    ("trials", "provenance.trials", {"commands_tested": 3, "commands_feasible": 5}),
]


@pytest.mark.parametrize("name,field,value", BAD, ids=[b[0] for b in BAD])
def test_rejects_malformed_fields_naming_the_field(doc, name, field, value):
    bad = copy.deepcopy(doc)
    _set(bad, field, value)
    with pytest.raises(ClosedLoopDataError) as info:
        parse_closed_loop_data(bad)
    assert info.value.field.startswith(field.split(".")[0])


def test_rejects_a_violated_sparsity_pattern(doc):
    bad = copy.deepcopy(doc)
    bad["foot_placement"]["A"][2][0] = 0.1  # q_1 must not depend on vx
    with pytest.raises(ClosedLoopDataError, match=r"foot_placement.A.*\(3,1\)"):
        parse_closed_loop_data(bad)


def test_rejects_a_vertex_set_not_in_convex_position(doc):
    bad = copy.deepcopy(doc)
    bad["X_cfeas"]["p_cfeas"].append([0.0, 0.0, 0.85])  # interior point
    with pytest.raises(ClosedLoopDataError, match="convex position"):
        parse_closed_loop_data(bad)


def test_rejects_a_set_without_standing_in_place(doc):
    bad = copy.deepcopy(doc)
    bad["X_cfeas"]["p_cfeas"] = [[v[0] + 2.0, v[1], v[2]] for v in doc["X_cfeas"]["p_cfeas"]]
    with pytest.raises(ClosedLoopDataError, match="standing"):
        parse_closed_loop_data(bad)


def test_rejects_unknown_and_missing_keys(doc):
    extra = copy.deepcopy(doc)
    extra["vslip"]["damping"] = 1.0
    with pytest.raises(ClosedLoopDataError, match="vslip.*unknown"):
        parse_closed_loop_data(extra)
    missing = copy.deepcopy(doc)
    _drop(missing, "foot_placement")
    with pytest.raises(ClosedLoopDataError) as info:
        parse_closed_loop_data(missing)
    assert info.value.field == "foot_placement"


def test_rejects_slope_mismatch_and_unreadable_files(tmp_path):
    with pytest.raises(ClosedLoopDataError) as info:
        load_closed_loop_data(FIXTURE, expected_slope_deg=10.0)
    assert info.value.field == "slope_deg"
    broken = tmp_path / "broken.json"
    broken.write_text("{ not json")
    with pytest.raises(ClosedLoopDataError, match="JSON"):
        load_closed_loop_data(broken)
    with pytest.raises(ClosedLoopDataError):
        load_closed_loop_data(tmp_path / "absent.json")


def test_conventional_file_names():
    assert closed_loop_data_path(0.0).name == "closed_loop_+00.json"
    assert closed_loop_data_path(10.0).name == "closed_loop_+10.json"
    assert closed_loop_data_path(-10.0).name == "closed_loop_-10.json"


def test_choose_slope_picks_the_steeper_data_past_the_estimates_error_with_hysteresis():
    from closed_loop_data import SLOPE_ESTIMATE_ERROR_DEG, choose_slope

    slopes = [-10.0, 0.0, 10.0]
    assert SLOPE_ESTIMATE_ERROR_DEG == 3.0
    # within 3 deg of flat: the flat data; beyond: the 10 deg data on the estimate's side (an 8.3 deg
    # slope read as 6.6 deg walks on the 10 deg data, not the flat data it is nearer)
    assert [choose_slope(slopes, m) for m in (0.0, 2.0, 3.0, 3.5, 6.6, 12.0, 15.0)] == [0, 0, 0, 10, 10, 10, 10]
    assert [choose_slope(slopes, m) for m in (-2.0, -3.5, -8.0, -15.0)] == [0, -10, -10, -10]
    assert choose_slope([0.0], 7.0) == 0.0 and choose_slope([0.0, 10.0], -7.0) == 0.0  # only what there is
    assert choose_slope([10.0], 0.0) == 10.0
    current, chosen = 0.0, []
    for measured in (0.0, 2.5, 4.5, 5.5, 7.0, 4.0, 2.0, 0.5, -4.0, -5.5):
        current = choose_slope(slopes, measured, current, hysteresis_deg=2.0)
        chosen.append(current)
    # switched only 2 deg past the 3 deg boundary either way: up at 5.5, down at 0.5, to -10 at -5.5
    assert chosen == [0.0, 0.0, 0.0, 10.0, 10.0, 10.0, 10.0, 0.0, 0.0, -10.0]
    assert choose_slope(slopes, float("nan"), 10.0, 2.0) == 10.0  # no measurement: keep the set
    # a set narrower than the hysteresis band (5 deg: estimates 3 .. 8 deg) is not skipped: an
    # estimate jumping from 0 to 7.4 deg leaves the flat set (5.4 and 9.4 deg pick 5 and 10, neither 0)
    five = [-10.0, -5.0, 0.0, 5.0, 10.0]
    assert choose_slope(five, 7.4, 0.0, hysteresis_deg=2.0) == 5.0
    assert choose_slope(five, 9.0, 5.0, hysteresis_deg=2.0) == 5.0    # 7.0 still picks the set in use
    assert choose_slope(five, 10.5, 5.0, hysteresis_deg=2.0) == 10.0
    for bad in (([], 0.0), ([0.0], float("nan")), ([float("inf")], 0.0)):
        with pytest.raises(ValueError):
            choose_slope(*bad)
