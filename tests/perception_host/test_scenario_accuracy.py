"""Mapping accuracy against each paper scenario's ground truth (simworld.world_truth).

The simulated depth camera sweeps kinematically along the scenario's route (hcnav.map_tool.sweep,
default camera height and tilt, one frame every 0.2 m to keep the suite short);
the grid is compared with the truth computed from the scenario file. "Observed" cells are those the
mapper does not call unexplored. Boundary cells (a footprint outline within one voxel of the cell)
are reported separately: which side of a face its returns fall on is voxel quantisation.
"""

import functools

import numpy as np
import pytest
from scipy import ndimage

from accuracy import compare
from hcnav.map_tool import resolve_world, sweep
from messages import CellClass
from simworld.worlds import load_scenario
from simworld.world_truth import ground_truth

SPACING_M = 0.2
SCENARIOS = ["sim_validation", "maze_2d", "height_constrained", "multiple_arches",
             "obstructed_door", "slopes"]


@functools.cache
def mapped(name: str, noise: bool):
    scenario = load_scenario(resolve_world(name))
    return scenario, sweep(scenario, noise=noise, spacing_m=SPACING_M).grid


def route_cells(grid, route, radius_m: float) -> np.ndarray:
    """Cells whose centre lies within radius_m of the route polyline."""
    rows, cols = np.indices(grid.shape)
    centres = np.stack([grid.origin_xy_m[0] + (cols + 0.5) * grid.resolution_m,
                        grid.origin_xy_m[1] + (rows + 0.5) * grid.resolution_m], axis=-1)
    near = np.zeros(grid.shape, dtype=bool)
    for a, b in zip(np.asarray(route[:-1], float), np.asarray(route[1:], float)):
        ab = b - a
        t = np.clip(((centres - a) @ ab) / max(ab @ ab, 1e-12), 0.0, 1.0)
        near |= np.linalg.norm(centres - (a + t[..., None] * ab), axis=-1) <= radius_m
    return near


@pytest.mark.parametrize("name", SCENARIOS)
def test_noise_free_map_matches_the_truth(name):
    scenario, grid = mapped(name, False)
    result = compare(grid, scenario)
    print(name, {k: v for k, v in result.items() if not isinstance(v, list)})
    assert result["interior"] >= 50
    assert result["interior_correct"] >= 0.95, result["wrong_interior"]
    assert result["boundary_correct"] >= 0.9
    assert result["missed_obstacle"] == 0, result["missed_obstacle_cells"]
    assert result["hc_marked_free"] == 0
    if result["true_hc"]:
        assert result["hc_matched"] >= 2
        assert result["hc_max_error_m"] <= 0.1


@pytest.mark.parametrize("name", SCENARIOS)
def test_route_surroundings_are_explored(name):
    scenario, grid = mapped(name, False)
    truth = ground_truth(scenario, grid.origin_xy_m, grid.resolution_m, grid.shape)
    near = route_cells(grid, scenario.route_m, 1.0) & (truth.cell_class == CellClass.FREE)
    explored = grid.cell_class[near] != CellClass.UNEXPLORED
    # 0.75 at 0.1 m cells: the head band must be seen free in its 1.25 cm layers (docs)
    assert explored.mean() >= 0.75, f"{explored.mean():.2f} of {near.sum()} free cells near the route"


@pytest.mark.parametrize("name", SCENARIOS)
def test_noise_adds_at_most_one_percent_spurious_obstacles(name):
    scenario, grid = mapped(name, True)
    result = compare(grid, scenario)
    print(name, {k: v for k, v in result.items() if not isinstance(v, list)})
    assert result["true_free_seen"] >= 50
    assert result["spurious_obstacle"] <= 0.01 * result["true_free_seen"]
    assert result["missed_obstacle"] == 0, result["missed_obstacle_cells"]
    assert result["interior_correct"] >= 0.95, result["wrong_interior"]
    # 0.1 m cells: a boundary cell is the voxel on either side of a face, and depth noise
    # (sigma 1-9 cm at 2-6 m) decides which side its returns fall on
    assert result["boundary_correct"] >= 0.7
    assert result["hc_marked_free"] == 0
    if result["true_hc"]:
        assert result["hc_matched"] >= 2
        assert result["hc_max_error_m"] <= 0.1


@pytest.mark.parametrize("noise", [False, True])
def test_slopes_are_not_obstacles(noise):
    scenario, grid = mapped("slopes", noise)
    truth = ground_truth(scenario, grid.origin_xy_m, grid.resolution_m, grid.shape)
    cols = np.arange(grid.shape[1])
    x_centre = grid.origin_xy_m[0] + (cols + 0.5) * grid.resolution_m
    on_slope = ((x_centre > 1.5) & (x_centre < 5.5)) | ((x_centre > 7.5) & (x_centre < 11.5))
    # off the walls by more than 0.3 m: on 0.1 m cells the noise of a wall seen from 5-6 m
    # (sigma 6-9 cm) reaches two voxels in front of it, which is not the slope
    near_walls = ndimage.binary_dilation(truth.cell_class == CellClass.OBSTACLE,
                                         np.ones((7, 7), dtype=bool))
    slope_free = (on_slope[None, :] & (truth.cell_class == CellClass.FREE) & ~truth.boundary
                  & ~near_walls)
    seen = slope_free & (grid.cell_class != CellClass.UNEXPLORED)
    assert seen.sum() >= 20
    assert not np.any(grid.cell_class[seen] == CellClass.OBSTACLE)
    assert np.all(grid.cell_class[seen] == CellClass.FREE)
