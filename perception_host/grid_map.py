"""The 0.5 m 2.5D admissible-height grid built from the voxel map (paper §VI-B, docs/design.md §6).

Grid convention: `cell_class[row, col]` with row = y index, col = x index; `origin_xy_m` is the
world xy of cell (0, 0)'s corner (its minimum x and y), so cell (r, c) covers
x in [x_0 + c r_g, x_0 + (c + 1) r_g), y in [y_0 + r r_g, y_0 + (r + 1) r_g), r_g = `resolution_m`.

Occupied voxels come from `VoxelMap.occupied()`, less edge spill (see `config.py`). Per voxel
column at world x with terrain height z_g(x) (the known profile, paper §IX (iii)), an
occupied voxel is ground when its surface height (mean z of its returns) satisfies
z - z_g(x) < `ground_threshold_m`. For a cell C,

    h_over(C) = min over occupied non-ground voxels v in C's columns of (z_v - z_g(x_v))
    h_adm(C)  = h_over(C) - 0.25                       (+inf when nothing is overhead)

| symbol | meaning | unit |
|---|---|---|
| h_over | lowest overhanging surface above the local ground | m |
| h_adm | admissible height = largest walking height q_z under that surface | m |
| 0.25 | sensor stack on top of the pelvis (`sensor_stack_m`, §VI-B remark) | m |

The lowest overhead surface z_s of a column counts only where it was seen from below: unless
free space was observed within `underside_gap_m` under it (free-space layers of 1/8 voxel), what
was seen may be the top of a slab whose underside the camera never saw, and the column takes the
lowest walkable ceiling seen from below within `underside_reach_m` (if lower than z_s), else the
top of the observed free space under z_s (0 when there is none). A column whose space
below its lowest overhead surface was mostly (more than 1 - `explored_fraction`) never observed
counts as solid from the ground (h = 0): the top of a box seen only from above is not an overhang.

Classes (`messages.CellClass`), in this order of precedence:
obstacle if h_adm < 0.7; unexplored if less than `explored_fraction` of the cell's robot-height
volume (voxels with centre between the ground threshold and min(1.25 m, h_over) above the local
ground) has been observed, checked separately below and above 1.0 m; height-constrained if 0.7 <= h_adm < 1.0; free otherwise (h_adm >= 1.0
or nothing overhead). An unexplored cell still reports the h_adm measured so far.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import minimum_filter

from messages import CellClass
from perception_host.config import PerceptionConfig
from perception_host.terrain import terrain_height_m
from perception_host.voxel_map import FREE_BINS_PER_VOXEL, VoxelMap


@dataclasses.dataclass(frozen=True)
class GridMapData:
    """The 2.5D grid (see module docstring for the row/column convention)."""

    origin_xy_m: tuple[float, float]
    resolution_m: float
    admissible_height_m: NDArray[np.float32]  # (H, W), +inf where nothing is overhead
    cell_class: NDArray[np.uint8]  # (H, W), messages.CellClass values
    stamp_s: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.resolution_m) and self.resolution_m > 0):
            raise ValueError(f"resolution_m must be positive, got {self.resolution_m!r}")
        if len(self.origin_xy_m) != 2 or not np.all(np.isfinite(self.origin_xy_m)):
            raise ValueError(f"origin_xy_m must be two finite numbers, got {self.origin_xy_m!r}")
        heights, classes = self.admissible_height_m, self.cell_class
        if heights.ndim != 2 or heights.dtype != np.float32:
            raise ValueError(f"admissible_height_m must be 2-D float32, got {heights.dtype} "
                             f"{heights.shape}")
        if classes.shape != heights.shape or classes.dtype != np.uint8:
            raise ValueError(f"cell_class must be uint8 of shape {heights.shape}, got "
                             f"{classes.dtype} {classes.shape}")
        if np.any(np.isnan(heights)) or np.any(heights == -np.inf):
            raise ValueError("admissible_height_m must be finite or +inf")
        if classes.size and int(classes.max()) > max(CellClass):
            raise ValueError(f"cell_class holds unknown class {int(classes.max())}")

    @property
    def shape(self) -> tuple[int, int]:
        return self.cell_class.shape

    def cell_of(self, x_m: float, y_m: float) -> tuple[int, int] | None:
        """(row, col) of the cell holding world (x, y), or None outside the grid."""
        col = int(np.floor((x_m - self.origin_xy_m[0]) / self.resolution_m))
        row = int(np.floor((y_m - self.origin_xy_m[1]) / self.resolution_m))
        if 0 <= row < self.shape[0] and 0 <= col < self.shape[1]:
            return row, col
        return None

    def cell_centre_xy_m(self, row: int, col: int) -> tuple[float, float]:
        return (self.origin_xy_m[0] + (col + 0.5) * self.resolution_m,
                self.origin_xy_m[1] + (row + 0.5) * self.resolution_m)


def classify(admissible_height_m: NDArray, explored: NDArray[np.bool_],
             config: PerceptionConfig) -> NDArray[np.uint8]:
    """Cell classes from admissible heights and the explored mask (precedence as documented)."""
    classes = np.full(admissible_height_m.shape, CellClass.FREE, dtype=np.uint8)
    classes[admissible_height_m < config.free_from_m] = CellClass.HEIGHT_CONSTRAINED
    classes[~explored] = CellClass.UNEXPLORED
    classes[admissible_height_m < config.obstacle_below_m] = CellClass.OBSTACLE
    return classes


def build_grid(voxel_map: VoxelMap, stamp_s: float) -> GridMapData:
    """Project the voxel map onto the 2.5D grid (reads the map, changes nothing)."""
    cfg = voxel_map.config
    n_cells = cfg.cells_per_side
    v = cfg.voxels_per_cell
    ny, nx, nz = voxel_map.shape
    if voxel_map.origin_xy_m is None:
        empty = np.full((n_cells, n_cells), np.inf, dtype=np.float32)
        origin = (0.0, 0.0) if cfg.centre_xy_m is None else voxel_map._origin_for_centre(
            cfg.centre_xy_m)
        return GridMapData(origin, cfg.cell_size_m, empty,
                           np.zeros((n_cells, n_cells), dtype=np.uint8), float(stamp_s))
    x0, y0 = voxel_map.origin_xy_m
    column_x_m = x0 + (np.arange(nx) + 0.5) * cfg.voxel_size_m
    ground_z_m = terrain_height_m(cfg.terrain_profile, column_x_m)  # (nx,)

    occupied_idx = np.flatnonzero(_without_edge_spill(voxel_map))
    iy, ix, _ = np.unravel_index(occupied_idx, voxel_map.shape)
    surface_z = voxel_map.surface_z_at(occupied_idx)
    height_rel = surface_z - ground_z_m[ix]
    overhead = height_rel >= cfg.ground_threshold_m
    h_column = np.full(ny * nx, np.inf)
    np.minimum.at(h_column, iy[overhead] * nx + ix[overhead], height_rel[overhead])
    h_column = _ceiling_at_free_top(voxel_map, ground_z_m, h_column.reshape(ny, nx))
    h_column = _solid_below_unseen(voxel_map, ground_z_m, h_column)
    h_over = h_column.reshape(n_cells, v, n_cells, v).min(axis=(1, 3))

    explored = _explored(voxel_map, ground_z_m, h_over)
    admissible = (h_over - cfg.sensor_stack_m).astype(np.float32)
    return GridMapData(origin_xy_m=(float(x0), float(y0)), resolution_m=cfg.cell_size_m,
                       admissible_height_m=admissible, cell_class=classify(admissible, explored, cfg),
                       stamp_s=float(stamp_s))


def _ceiling_at_free_top(voxel_map: VoxelMap, ground_z_m: NDArray,
                         h_column: NDArray) -> NDArray:
    """Columns whose lowest overhead surface was not seen from below get a lower, safe ceiling.

    A surface is seen from below when free space was observed up to within `underside_gap_m` of
    it (`VoxelMap.free_bins`, 1.25 cm layers). A camera above the plane of a slab's underside sees
    the slab's front face and its top, never the underside: its columns report the top, a slab's
    thickness too high (on the 10 deg incline 0.90 m for 0.80 m). Such a column takes
    min(surface, the lowest seen-from-below ceiling, relative to the local ground, among the
    columns within `underside_reach_m`): the slab's front edge, seen from below, stands for the
    underside behind it (only ceilings high enough to walk under count). With no such ceiling in
    reach it takes the top of the free space observed under the surface (0 when none). Returns a
    new (ny, nx) array."""
    cfg = voxel_map.config
    rows, cols = np.nonzero(np.isfinite(h_column))
    if rows.size == 0:
        return h_column.copy()
    nz = voxel_map.shape[2]
    layer_m = cfg.voxel_size_m / FREE_BINS_PER_VOXEL
    layer_bottom_m = cfg.z_min_m + np.arange(nz * FREE_BINS_PER_VOXEL) * layer_m
    surface_m = (h_column[rows, cols] + ground_z_m[cols])[:, None]
    free = np.unpackbits(voxel_map.free_bins()[rows, cols], axis=1, bitorder="little")
    below = free.astype(bool) & (layer_bottom_m[None, :] + layer_m <= surface_m + 1e-4)
    top_m = np.where(below, layer_bottom_m[None, :], -np.inf).max(axis=1)
    seen_from_below = top_m >= surface_m[:, 0] - cfg.underside_gap_m
    # only ceilings one could walk under stand in for their neighbours (not the foot of a wall)
    walkable = h_column[rows, cols] - cfg.sensor_stack_m >= cfg.obstacle_below_m
    ref = seen_from_below & walkable
    undersides = np.full(h_column.shape, np.inf)
    # the top of the free space under it, not the surface: a noisy face can sit a layer high
    undersides[rows[ref], cols[ref]] = top_m[ref] - ground_z_m[cols[ref]]
    reach = 2 * int(round(cfg.underside_reach_m / cfg.voxel_size_m)) + 1
    nearby = minimum_filter(undersides, size=reach, mode="constant", cval=np.inf)[rows, cols]
    fallback = np.maximum(top_m - ground_z_m[cols], 0.0)
    unseen_value = np.where(np.isfinite(nearby), np.minimum(h_column[rows, cols], nearby), fallback)
    out = h_column.copy()
    out[rows, cols] = np.where(seen_from_below, h_column[rows, cols], unseen_value)
    return out


def _solid_below_unseen(voxel_map: VoxelMap, ground_z_m: NDArray,
                        h_column: NDArray) -> NDArray:
    """Columns whose space below their lowest overhead surface was mostly never observed are
    treated as solid from the ground up (h = 0): a surface seen only from above, such as the top of
    a box whose sides were out of view, is not an overhang until the space under it is seen.
    Returns a new (ny, nx) array."""
    cfg = voxel_map.config
    centre_rel = voxel_map.voxel_centres_z_m()[None, :] - ground_z_m[:, None]  # (nx, nz)
    below = ((centre_rel[None, :, :] >= cfg.ground_threshold_m)
             & (centre_rel[None, :, :] < h_column[:, :, None]))
    volume = below.sum(axis=2)
    seen = (below & voxel_map.observed()).sum(axis=2)
    unseen = np.isfinite(h_column) & (seen < cfg.explored_fraction * volume)
    return np.where(unseen, 0.0, h_column)


def _without_edge_spill(voxel_map: VoxelMap) -> NDArray[np.bool_]:
    """Occupied voxels, minus edge spill: an occupied voxel in a cell's border column is ignored
    when its returns lie within `edge_spill_band_m` of the cell edge on average and, across the
    edge (x or y), an occupied voxel at the same height or one voxel above or below has a hit ratio
    more than 1 / `edge_spill_factor` times its own. (A thin wall across the edge, seen from both
    sides, keeps both faces: each face's returns lie half a voxel from the edge.)"""
    cfg = voxel_map.config
    occupied = voxel_map.occupied()
    if cfg.edge_spill_factor <= 0:
        return occupied
    v, s = cfg.voxels_per_cell, cfg.voxel_size_m
    keep = occupied.copy()
    for axis in (0, 1):  # 0: edges between rows (y), 1: between columns (x)
        last = np.arange(v - 1, occupied.shape[axis] - 1, v)
        edge_m = ((last + 1) * s).reshape([-1 if a == axis else 1 for a in range(3)])
        _, a, a_mean = voxel_map.slab_stats(axis, last)
        _, b, b_mean = voxel_map.slab_stats(axis, last + 1)
        with np.errstate(invalid="ignore"):
            a_close = np.abs(a_mean - edge_m) <= cfg.edge_spill_band_m
            b_close = np.abs(b_mean - edge_m) <= cfg.edge_spill_band_m
        a_near, b_near = _max_over_z_neighbours(a), _max_over_z_neighbours(b)
        index_a = [slice(None)] * 3
        index_b = [slice(None)] * 3
        index_a[axis], index_b[axis] = last, last + 1
        keep[tuple(index_a)] &= ~((a > 0) & (a < cfg.edge_spill_factor * b_near) & a_close)
        keep[tuple(index_b)] &= ~((b > 0) & (b < cfg.edge_spill_factor * a_near) & b_close)
    return keep


def _max_over_z_neighbours(values: NDArray) -> NDArray:
    """Per voxel, the largest value at its own height or one voxel above or below (new array)."""
    out = values.copy()
    np.maximum(out[..., 1:], values[..., :-1], out=out[..., 1:])
    np.maximum(out[..., :-1], values[..., 1:], out=out[..., :-1])
    return out


def _explored(voxel_map: VoxelMap, ground_z_m: NDArray, h_over: NDArray) -> NDArray[np.bool_]:
    """Cells whose robot-height volume below the lowest overhang was observed well enough.

    Two bands are checked separately: the walking band [ground threshold, min(free_from, top))
    needs `explored_fraction` observed, the head band [free_from, top) `explored_head_fraction`,
    top = min(robot height, h_over). The head band is what tells free from height-constrained, so a cell whose
    floor was seen but whose space at head height was not stays unexplored.
    """
    cfg = voxel_map.config
    n_cells = cfg.cells_per_side
    v = cfg.voxels_per_cell
    nz = voxel_map.shape[2]
    centre_rel = voxel_map.voxel_centres_z_m()[None, :] - ground_z_m[:, None]  # (nx, nz)
    top = np.repeat(np.repeat(np.minimum(h_over, cfg.robot_height_m), v, axis=0), v, axis=1)
    observed = voxel_map.observed()
    explored = np.ones((n_cells, n_cells), dtype=bool)
    for lo_m, hi_m, fraction in ((cfg.ground_threshold_m, cfg.free_from_m, cfg.explored_fraction),
                                 (cfg.free_from_m, np.inf, cfg.explored_head_fraction)):
        band_top = np.minimum(top, hi_m)[:, :, None]  # (ny, nx, 1)
        in_band = (centre_rel[None, :, :] >= lo_m) & (centre_rel[None, :, :] < band_top)
        volume = in_band.reshape(n_cells, v, n_cells, v, nz).sum(axis=(1, 3, 4))
        seen = (in_band & observed).reshape(n_cells, v, n_cells, v, nz).sum(axis=(1, 3, 4))
        explored &= (volume == 0) | (seen >= fraction * volume)
    return explored
