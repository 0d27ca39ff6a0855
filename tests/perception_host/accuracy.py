"""Compare a mapped grid with the scenario's ground truth (simworld.world_truth)."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from messages import CellClass
from messages.grid import GridMapData
from simworld.world_truth import ground_truth

VOXEL_M = 0.1


def compare(grid: GridMapData, scenario) -> dict:
    truth = ground_truth(scenario, grid.origin_xy_m, grid.resolution_m, grid.shape)
    mapped, true = grid.cell_class, truth.cell_class
    observed = mapped != CellClass.UNEXPLORED
    interior = observed & ~truth.boundary
    boundary = observed & truth.boundary
    correct = mapped == true
    true_obstacle = true == CellClass.OBSTACLE
    # a face within a voxel of a cell edge falls on either side of it: on a grid finer than
    # 0.2 m, a boundary cell counts as missed only without a cell mapped obstacle (or not seen)
    # within one voxel
    slack = int(round(VOXEL_M / grid.resolution_m))
    near_mapped = (mapped == CellClass.OBSTACLE) | (mapped == CellClass.UNEXPLORED)
    if slack:
        near_mapped = ndimage.binary_dilation(near_mapped, np.ones((2 * slack + 1,) * 2, bool))
    missed_obstacle = observed & true_obstacle & (
        (mapped == CellClass.FREE) | (mapped == CellClass.HEIGHT_CONSTRAINED)) & (
        ~truth.boundary | ~near_mapped)
    hc_marked_free = observed & (true == CellClass.HEIGHT_CONSTRAINED) & (mapped == CellClass.FREE)
    both_hc = (mapped == CellClass.HEIGHT_CONSTRAINED) & (true == CellClass.HEIGHT_CONSTRAINED)
    height_error = np.abs(grid.admissible_height_m[both_hc] - truth.admissible_height_m[both_hc])
    true_free_seen = observed & (true == CellClass.FREE) & ~truth.boundary
    spurious = true_free_seen & (mapped == CellClass.OBSTACLE)
    return {
        "observed": int(observed.sum()),
        "interior": int(interior.sum()),
        "interior_correct": float(correct[interior].mean()) if interior.any() else float("nan"),
        "boundary": int(boundary.sum()),
        "boundary_correct": float(correct[boundary].mean()) if boundary.any() else float("nan"),
        "missed_obstacle": int(missed_obstacle.sum()),
        "missed_obstacle_cells": [tuple(map(int, rc)) for rc in np.argwhere(missed_obstacle)],
        "hc_marked_free": int(hc_marked_free.sum()),
        "true_hc": int((true == CellClass.HEIGHT_CONSTRAINED).sum()),
        "hc_matched": int(both_hc.sum()),
        "hc_max_error_m": float(height_error.max()) if height_error.size else float("nan"),
        "spurious_obstacle": int(spurious.sum()),
        "true_free_seen": int(true_free_seen.sum()),
        "wrong_interior": [(tuple(map(int, rc)), int(true[tuple(rc)]), int(mapped[tuple(rc)]))
                           for rc in np.argwhere(interior & ~correct)],
    }
