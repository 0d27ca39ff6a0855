"""Ground-truth grid from scenario geometry: classes, admissible heights, partial overlap."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from messages.types import CellClass
from simworld.world_truth import classify, ground_truth, ground_truth_grid
from simworld.worlds import load_scenario, parse_scenario

REPO = Path(__file__).resolve().parents[2]
FREE, HC, OBS = CellClass.FREE, CellClass.HEIGHT_CONSTRAINED, CellClass.OBSTACLE
RES = 0.5


def scenario_with(**lists):
    table = {"name": "t", "route_m": [[0.0, 0.0]], "goal": {"x_m": 0.0, "y_m": 0.0},
             "map": {"x_range_m": [-1.0, 6.0], "y_range_m": [-3.0, 3.0]}}
    table.update(lists)
    return parse_scenario(table)


def cell_of(x, y, origin=(0.0, 0.0)):
    """(row, column) of the cell containing world (x, y)."""
    return int(np.floor((y - origin[1]) / RES)), int(np.floor((x - origin[0]) / RES))


def test_aligned_box_fills_exactly_its_cell():
    sc = scenario_with(boxes=[{"name": "b", "center_m": [2.25, 1.25], "size_m": [0.5, 0.5, 1.0]}])
    truth = ground_truth(sc, (0.0, 0.0), RES, (6, 8), boundary_margin_m=0.0)
    expected = np.full((6, 8), FREE)
    expected[cell_of(2.25, 1.25)] = OBS
    assert np.array_equal(truth.cell_class, expected)  # sharing an edge does not touch
    assert not truth.boundary.any()
    assert truth.admissible_height_m[cell_of(2.25, 1.25)] == pytest.approx(-0.25)
    assert np.isinf(truth.admissible_height_m[truth.cell_class == FREE]).all()


def test_offset_box_marks_every_touched_cell_and_boundary():
    sc = scenario_with(boxes=[{"name": "b", "center_m": [2.1, 1.1], "size_m": [0.5, 0.5, 1.0]}])
    truth = ground_truth(sc, (0.0, 0.0), RES, (6, 8), boundary_margin_m=0.0)
    touched = {cell_of(x, y) for x in (1.9, 2.3) for y in (0.9, 1.3)}
    assert {tuple(c) for c in np.argwhere(truth.cell_class == OBS)} == touched
    assert {tuple(c) for c in np.argwhere(truth.boundary)} == touched


def test_boundary_margin_flags_cells_near_a_face():
    # faces on cell edges: the box's cell and its four edge neighbours are within 0.1 m of the
    # outline; diagonal neighbours only touch the grown footprint at a corner square -> also near
    sc = scenario_with(boxes=[{"name": "b", "center_m": [2.25, 1.25], "size_m": [0.5, 0.5, 1.0]}])
    truth = ground_truth(sc, (0.0, 0.0), RES, (6, 8))
    r, c = cell_of(2.25, 1.25)
    assert {tuple(x) for x in np.argwhere(truth.boundary)} == {
        (r + dr, c + dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1)}
    assert (truth.cell_class == OBS).sum() == 1  # classes do not depend on the margin
    # a big box: its inner cells are more than 0.1 m from the outline and not boundary
    big = scenario_with(boxes=[{"name": "b", "center_m": [2.0, 1.5], "size_m": [1.5, 1.5, 1.0]}])
    truth = ground_truth(big, (0.0, 0.0), RES, (6, 8))
    assert not truth.boundary[cell_of(2.0, 1.5)]
    assert truth.boundary[cell_of(1.4, 1.5)] and truth.boundary[cell_of(2.9, 1.5)]
    near = scenario_with(boxes=[{"name": "b", "center_m": [2.25, 1.3], "size_m": [0.5, 0.5, 1.0]}])
    truth = ground_truth(near, (0.0, 0.0), RES, (6, 8))
    assert truth.boundary[cell_of(2.25, 1.75)] and truth.cell_class[cell_of(2.25, 1.75)] == OBS
    assert truth.boundary[cell_of(2.25, 0.75)] and truth.cell_class[cell_of(2.25, 0.75)] == FREE


def test_rotated_box_touches_edge_neighbours_not_diagonals():
    sc = scenario_with(boxes=[{"name": "b", "center_m": [2.25, 1.25], "size_m": [0.5, 0.5, 1.0],
                               "yaw_deg": 45.0}])
    truth = ground_truth(sc, (0.0, 0.0), RES, (6, 8), boundary_margin_m=0.0)
    r, c = cell_of(2.25, 1.25)
    expected = {(r, c), (r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)}
    assert {tuple(x) for x in np.argwhere(truth.cell_class == OBS)} == expected
    assert truth.boundary[r, c]  # the diamond leaves the cell's corners uncovered


def test_overhang_heights_and_thresholds():
    sc = scenario_with(overhangs=[
        {"name": "low", "center_m": [0.75, 0.75], "size_m": [0.5, 0.5], "clearance_m": 0.9},
        {"name": "mid", "center_m": [1.75, 0.75], "size_m": [0.5, 0.5], "clearance_m": 1.0},
        {"name": "edge", "center_m": [2.75, 0.75], "size_m": [0.5, 0.5], "clearance_m": 1.25},
        {"name": "high", "center_m": [3.75, 0.75], "size_m": [0.5, 0.5], "clearance_m": 1.6},
        {"name": "under", "center_m": [4.75, 0.75], "size_m": [0.5, 0.5], "clearance_m": 1.6},
        {"name": "over", "center_m": [4.75, 0.75], "size_m": [0.5, 0.5], "clearance_m": 1.1},
    ])
    h, cls = ground_truth_grid(sc, (0.0, 0.0), RES, (4, 12))
    row = cell_of(0, 0.75)[0]
    assert h[row, 1:10:2] == pytest.approx([0.65, 0.75, 1.0, 1.35, 0.85])
    assert list(cls[row, 1:10:2]) == [OBS, HC, FREE, FREE, HC]
    assert set(np.unique(cls)) <= {FREE, HC, OBS}


def test_height_constrained_arch_ground_truth():
    sc = load_scenario(REPO / "scenarios/height_constrained.toml")
    origin = (-1.5, -2.5)
    truth = ground_truth(sc, origin, RES, (10, 23), boundary_margin_m=0.0)
    cls, h = truth.cell_class, truth.admissible_height_m

    def at(x, y):
        return cell_of(x, y, origin)

    # arch: slab underside 1.0 m over x 3.25..4.75, passage y -0.5..0.5, posts y 0.5..0.7
    for x in (3.75, 4.25):
        for y in (-0.25, 0.25):
            assert cls[at(x, y)] == HC and h[at(x, y)] == pytest.approx(0.75)
            assert not truth.boundary[at(x, y)]
    for x in (3.4, 4.6):  # cells only partly under the slab still carry its height
        assert cls[at(x, 0.25)] == HC and truth.boundary[at(x, 0.25)]
    for x in (3.4, 3.75, 4.25, 4.6):
        assert cls[at(x, 0.75)] == OBS and cls[at(x, -0.75)] == OBS  # posts
    assert cls[at(1.25, 0.25)] == OBS and cls[at(1.25, -0.25)] == OBS  # obstacle 1
    assert cls[at(6.5, 0.6)] == OBS and cls[at(6.5, -0.1)] == OBS  # obstacle 2
    assert cls[at(6.5, -0.75)] == FREE
    assert cls[at(2.25, -1.25)] == FREE and cls[at(8.0, 0.0)] == FREE
    assert (cls[:, 0] == OBS).all()  # wall behind the start
    assert (cls != CellClass.UNEXPLORED).all()


def test_slope_arches_have_constant_admissible_height_and_slope_is_free():
    sc = load_scenario(REPO / "scenarios/slopes.toml")
    origin = (-1.5, -2.5)
    h, cls = ground_truth_grid(sc, origin, RES, (10, 33))
    assert h[cell_of(3.25, 0.25, origin)] == pytest.approx(0.80)
    assert h[cell_of(9.75, -0.25, origin)] == pytest.approx(0.85)
    for x in (2.25, 5.25, 7.75, 11.25):  # on the slopes, away from arches and the box
        assert cls[cell_of(x, -1.25, origin)] == FREE


def test_door_lintel_is_free_and_leaf_is_obstacle():
    sc = load_scenario(REPO / "scenarios/obstructed_door.toml")
    origin = (-1.5, -2.5)
    h, cls = ground_truth_grid(sc, origin, RES, (18, 30))
    assert cls[cell_of(8.25, 1.25, origin)] == HC  # hanging obstacle in front of the door
    assert h[cell_of(8.25, 1.25, origin)] == pytest.approx(0.75)
    assert cls[cell_of(8.75, 2.75, origin)] == OBS  # opened leaf along x = 8.6
    assert cls[cell_of(8.25, 4.75, origin)] == FREE


def test_classify_thresholds_and_no_mutation():
    h = np.array([-0.25, 0.69, 0.7, 0.99, 1.0, np.inf])
    before = h.copy()
    assert list(classify(h)) == [OBS, OBS, HC, HC, FREE, FREE]
    assert np.array_equal(h, before)


@pytest.mark.parametrize("kwargs", [
    {"resolution_m": 0.0}, {"resolution_m": float("nan")}, {"shape": (0, 4)},
    {"shape": (2.5, 4)}, {"origin_xy": (float("inf"), 0.0)}, {"margin": -0.1},
])
def test_bad_grid_arguments_raise(kwargs):
    args = {"origin_xy": (0.0, 0.0), "resolution_m": RES, "shape": (4, 4), "margin": 0.1} | kwargs
    with pytest.raises(ValueError):
        ground_truth(scenario_with(), args["origin_xy"], args["resolution_m"], args["shape"],
                     boundary_margin_m=args["margin"])
