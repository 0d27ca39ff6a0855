"""The ground-truth solvability check on hand-made worlds."""

import math

import pytest

from hcnav.world_check import MIN_OPENING_M, Unsolvable, check_world, opening_width
from simworld.worlds import parse_scenario


def _corridor(gap_m=None, slab_admissible_m=None, start_y=0.0, goal=(6.0, 0.0), gap_center_m=0.123):
    """A 3 m wide corridor; optionally a wall across it at x = 3 leaving ``gap_m`` around ``gap_center_m``,
    or a full-width slab over x = 2..4."""
    walls = [{"name": n, "start_m": list(a), "end_m": list(b)} for n, a, b in (
        ("right", (-1, -1.5), (7, -1.5)), ("left", (-1, 1.5), (7, 1.5)),
        ("back", (-1, -1.5), (-1, 1.5)), ("front", (7, -1.5), (7, 1.5)))]
    doc = {"name": "hand", "route_m": [[0.0, start_y]], "start": {"y_m": start_y},
           "goal": {"x_m": goal[0], "y_m": goal[1]}, "map": {"x_range_m": [-1.5, 7.5], "y_range_m": [-2.0, 2.0]},
           "walls": walls}
    if gap_m is not None:
        c = gap_center_m
        doc["boxes"] = [{"name": "low", "center_m": [3.0, (-1.5 + c - gap_m / 2) / 2], "size_m": [0.2, c - gap_m / 2 + 1.5, 1.0]},
                        {"name": "high", "center_m": [3.0, (1.5 + c + gap_m / 2) / 2], "size_m": [0.2, 1.5 - c - gap_m / 2, 1.0]}]
    if slab_admissible_m is not None:
        doc["overhangs"] = [{"name": "slab", "center_m": [3.0, 0.0], "size_m": [2.0, 3.0],
                             "clearance_m": slab_admissible_m + 0.25}]
    return parse_scenario(doc, "hand.toml")


def test_an_empty_corridor_has_the_straight_line_as_shortest_path():
    r = check_world(_corridor())
    assert r.shortest_path_m == pytest.approx(6.0, abs=1e-6)
    assert r.path_xy_m[0] == (0.0, 0.0) and r.path_xy_m[-1] == (6.0, 0.0)


def test_a_wide_enough_gap_is_solvable_and_its_width_is_measured_exactly():
    s = _corridor(gap_m=0.95, gap_center_m=0.4)
    r = check_world(s)
    assert opening_width(s, ["world/box/low"], ["world/box/high"]) == pytest.approx(0.95)
    # the gap spans y = -0.075..0.875: the disc passes with its centre at y >= 0.275, so the path
    # bends (two legs of 3 m rising 0.275 m at least: 6.025 m) but not by much
    assert 6.02 < r.shortest_path_m < 6.1


def test_a_gap_narrower_than_the_planning_disc_is_rejected_with_a_clear_message():
    with pytest.raises(Unsolvable, match=r"goal not reachable: no route from the start for the 0.70 m disc"):
        check_world(_corridor(gap_m=0.6))


def test_a_gap_the_disc_fits_but_narrower_than_diameter_plus_0_2_m_is_too_narrow():
    assert MIN_OPENING_M == pytest.approx(0.9)
    with pytest.raises(Unsolvable, match=r"too narrow: every route .* narrower than 0.90 m"):
        check_world(_corridor(gap_m=0.76))
    check_world(_corridor(gap_m=0.76), opening_diameter_m=None)  # only the planning disc: solvable


def test_a_ceiling_below_the_admissible_height_the_robot_needs_blocks_the_world():
    check_world(_corridor(slab_admissible_m=0.70))
    with pytest.raises(Unsolvable, match=r"admissible height >= 0.70 m"):
        check_world(_corridor(slab_admissible_m=0.66))


def test_a_start_against_a_wall_is_named():
    with pytest.raises(Unsolvable, match=r"start \(0, 1.2\): the 0.70 m disc touches world/wall/left"):
        check_world(_corridor(start_y=1.2))


def test_the_goal_outside_the_map_is_refused():
    with pytest.raises(Unsolvable, match="goal"):
        check_world(_corridor(goal=(9.0, 0.0)))


def test_bad_resolution_is_an_error():
    with pytest.raises(ValueError, match="resolution_m"):
        check_world(_corridor(), resolution_m=math.nan)
