"""The 2.5D admissible-height grid built from the voxel map (paper §VI-B, docs/design.md §6),
0.1 m cells by default.

Grid convention: `cell_class[row, col]` with row = y index, col = x index; `origin_xy_m` is the
world xy of cell (0, 0)'s corner (its minimum x and y), so cell (r, c) covers
x in [x_0 + c r_g, x_0 + (c + 1) r_g), y in [y_0 + r r_g, y_0 + (r + 1) r_g), r_g = `resolution_m`.

Occupied voxels come from `VoxelMap.underside_indices()` (the occupied voxels and those seen
from below in at least `min_hit_frames` frames), less edge spill (see `config.py`). Per voxel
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
obstacle if h_adm < 0.7 - `class_tolerance_m` (1 cm, the measurement's accuracy: a ceiling at
exactly 0.70 m admissible measures 0.69-0.70 m under depth noise, and must stay passable); unexplored if less than `explored_fraction` of the cell's robot-height
volume (voxels with centre between the ground threshold and min(1.25 m, h_over) above the local
ground) has been observed, checked separately below and above 1.0 m; height-constrained if 0.7 <= h_adm < 1.0; free otherwise (h_adm >= 1.0
or nothing overhead). An unexplored cell still reports the h_adm measured so far.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from messages import CellClass
from messages.grid import GridMapData
from perception_host.config import PerceptionConfig
from perception_host.terrain import terrain_height_m
from perception_host.voxel_map import FREE_BINS_PER_VOXEL, VoxelMap


def classify(admissible_height_m: NDArray, explored: NDArray[np.bool_],
             config: PerceptionConfig) -> NDArray[np.uint8]:
    """Cell classes from admissible heights and the explored mask (precedence as documented)."""
    classes = np.full(admissible_height_m.shape, CellClass.FREE, dtype=np.uint8)
    classes[admissible_height_m < config.free_from_m] = CellClass.HEIGHT_CONSTRAINED
    classes[~explored] = CellClass.UNEXPLORED
    obstacle_below = config.obstacle_below_m - config.class_tolerance_m
    classes[admissible_height_m < obstacle_below] = CellClass.OBSTACLE
    return classes


# A column's lowest overhead surface is an underside seen from below (never solid from the ground
# up, however little of the space under it was seen) when rays rising against the terrain hit it
# and the column holds at most UNDERSIDE_LAYER_VOXELS occupied voxels within UNDERSIDE_LAYER_M
# above it: a slab seen from below shows one layer (two under depth noise), a wall's or a post's
# face whose foot is hidden shows a stack.
UNDERSIDE_LAYER_M = 0.35
UNDERSIDE_LAYER_VOXELS = 2
# A column not seen from below takes the lowest underside seen from below of its overhang only
# from those at most this far below its own surface (a slab's top lies a thickness above its
# underside; a surface far lower is something else, such as a door jamb's face)
STANDIN_BELOW_M = 0.5


def build_grid(voxel_map: VoxelMap, stamp_s: float) -> GridMapData:
    """Project the voxel map onto the 2.5D grid (reads the map, changes nothing)."""
    cfg = voxel_map.config
    n_cells = cfg.cells_per_side
    v = cfg.voxels_per_cell
    ny, nx, _ = voxel_map.shape
    if voxel_map.origin_xy_m is None:
        empty = np.full((n_cells, n_cells), np.inf, dtype=np.float32)
        origin = (0.0, 0.0) if cfg.centre_xy_m is None else voxel_map._origin_for_centre(
            cfg.centre_xy_m)
        return GridMapData(origin, cfg.cell_size_m, empty,
                           np.zeros((n_cells, n_cells), dtype=np.uint8), float(stamp_s))
    x0, y0 = voxel_map.origin_xy_m
    column_x_m = x0 + (np.arange(nx) + 0.5) * cfg.voxel_size_m
    ground_z_m = terrain_height_m(cfg.terrain_profile, column_x_m)  # (nx,)

    occupied = voxel_map.underside_indices()
    occupied = occupied[_not_edge_spill(voxel_map, occupied)]
    iy, ix, _ = np.unravel_index(occupied, voxel_map.shape)
    height_rel = voxel_map.surface_height_at(occupied)
    overhead = height_rel >= cfg.ground_threshold_m
    h_column = np.full(ny * nx, np.inf)
    np.minimum.at(h_column, iy[overhead] * nx + ix[overhead], height_rel[overhead])
    # the lowest overhead surface hit by rays rising against the terrain (seen from below)
    rising = overhead & (voxel_map.rising_share_at(occupied) > 0)
    h_rising = np.full(ny * nx, np.inf)
    np.minimum.at(h_rising, iy[rising] * nx + ix[rising], height_rel[rising])
    # how many occupied voxels a column holds within UNDERSIDE_LAYER_M above its lowest overhead
    # surface: one or two for an underside seen from below, more for a face (wall, post, box)
    flat = iy[overhead] * nx + ix[overhead]
    near_low = height_rel[overhead] < h_column[flat] + UNDERSIDE_LAYER_M
    layer = np.zeros(ny * nx, dtype=np.int64)
    np.add.at(layer, flat[near_low], 1)
    bands = _BandCounter(voxel_map, ground_z_m)
    h_surface = h_column.reshape(ny, nx)  # the lowest overhead surface seen, before the rules below
    h_rising = h_rising.reshape(ny, nx)
    # the lowest surface a layer hit by rising rays: an underside (``_solid_below_unseen``)
    from_below = (np.isfinite(h_surface) & (h_rising <= h_surface + cfg.underside_gap_m)
                  & (layer.reshape(ny, nx) <= UNDERSIDE_LAYER_VOXELS))
    h_column, ceiling_unseen = _ceiling_at_free_top(voxel_map, ground_z_m, h_surface, h_rising)
    h_column, solid_unseen = _solid_below_unseen(cfg, bands, h_column, from_below)
    ceiling_unseen = ceiling_unseen | solid_unseen
    h_open = h_column
    h_column = _close_overhang_holes(cfg, h_column)
    # a hole closed from overhang columns whose ceiling is not yet seen is not seen either
    filled = np.isinf(h_open) & np.isfinite(h_column)
    if filled.any() and ceiling_unseen.any():
        size = 2 * int(round(cfg.overhang_close_m / cfg.voxel_size_m)) + 1
        ceiling_unseen = ceiling_unseen | (filled & ndimage.maximum_filter(ceiling_unseen, size=size))
    h_over = h_column if v == 1 else h_column.reshape(n_cells, v, n_cells, v).min(axis=(1, 3))

    explored, walk_seen = _explored(cfg, bands, h_over, voxel_map, ground_z_m)
    # to the millimetre: float32 sums put a ceiling at exactly 0.95 m at 0.94999 m, which would
    # flip a 0.70 m admissible height to an obstacle
    admissible = np.round(h_over - cfg.sensor_stack_m, 3).astype(np.float32)
    # nothing overhead seen and the walking band seen, the head band not: the cell stays
    # unexplored but reports the height the free space seen allows (a ceiling assumed right above
    # the highest free space seen below 1.0 m), so the planner knows it may walk there crouched
    seen_low = walk_seen & ~explored & np.isinf(h_over)
    if seen_low.any():
        rows, cols = np.nonzero(np.repeat(np.repeat(seen_low, v, axis=0), v, axis=1) if v > 1 else seen_low)
        top_m = _highest_free_layer_below(voxel_map, rows, cols, ground_z_m[cols] + cfg.free_from_m)
        top_rel = top_m + cfg.voxel_size_m / FREE_BINS_PER_VOXEL - ground_z_m[cols]
        assumed = np.full((ny, nx), np.inf)
        assumed[rows, cols] = np.minimum(top_rel, cfg.free_from_m) - cfg.sensor_stack_m
        if v > 1:
            assumed = assumed.reshape(n_cells, v, n_cells, v).min(axis=(1, 3))
        low_ok = seen_low & (assumed >= cfg.obstacle_below_m)
        admissible[low_ok] = np.round(assumed[low_ok], 3).astype(np.float32)
    # an overhang whose underside no ray reached from below is not known to be low: its height is
    # only bounded by the free space seen under it (reported), and the cell stays unexplored until
    # the robot looks from below (docs/perception.md, "ceilings not yet seen from below")
    unsure = ceiling_unseen if v == 1 else ceiling_unseen.reshape(n_cells, v, n_cells, v).any(axis=(1, 3))
    unsure &= (admissible < cfg.free_from_m) & _unsure_only(cfg, h_surface, v, n_cells)
    admissible = _close_narrow_gaps(admissible, cfg, unsure)
    classes = classify(admissible, explored, cfg)
    classes[unsure] = CellClass.UNEXPLORED
    return GridMapData(origin_xy_m=(float(x0), float(y0)), resolution_m=cfg.cell_size_m,
                       admissible_height_m=admissible, cell_class=classes, stamp_s=float(stamp_s))


def _unsure_only(cfg: PerceptionConfig, h_surface: NDArray, v: int, n_cells: int) -> NDArray[np.bool_]:
    """Cells none of whose columns shows something standing on the ground (a post, a wall, a
    box seen from the side: a lowest surface seen within ``solid_from_ground_m`` of the ground)."""
    solid = h_surface < cfg.ground_threshold_m + cfg.solid_from_ground_m
    if v > 1:
        solid = solid.reshape(n_cells, v, n_cells, v).any(axis=(1, 3))
    return ~solid


class _BandCounter:
    """Observed and total voxel counts of each column between two heights above its ground.

    A voxel belongs to the band [lo, hi) of its column when its centre's height above the local
    ground lies in it; counts come from the map's cumulative observed counts along z, so a band
    costs two look-ups per column."""

    def __init__(self, voxel_map: VoxelMap, ground_z_m: NDArray) -> None:
        cfg = voxel_map.config
        self._cumulative = voxel_map.observed_below()
        self._nz = voxel_map.shape[2]
        # voxel iz is in [lo, hi) iff ceil(t(lo)) <= iz < ceil(t(hi)), t(h) = (z_g + h - z_min)/s - 0.5
        self._offset = (ground_z_m - cfg.z_min_m) / cfg.voxel_size_m - 0.5  # (nx,)
        self._scale = 1.0 / cfg.voxel_size_m

    def _index(self, height_m) -> NDArray[np.int64]:
        t = np.asarray(height_m, dtype=np.float64) * self._scale + self._offset
        with np.errstate(invalid="ignore"):
            return np.clip(np.ceil(np.nan_to_num(t, posinf=self._nz, neginf=0)), 0,
                           self._nz).astype(np.int64)

    def counts(self, lo_m, hi_m) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """(observed, volume), each (ny, nx), of the bands [lo_m, hi_m) (scalars or (ny, nx))."""
        ny, nx = self._cumulative.shape[:2]
        lo = np.broadcast_to(self._index(lo_m), (ny, nx))
        hi = np.maximum(np.broadcast_to(self._index(hi_m), (ny, nx)), lo)
        seen = (np.take_along_axis(self._cumulative, hi[..., None], axis=2)[..., 0].astype(np.int64)
                - np.take_along_axis(self._cumulative, lo[..., None], axis=2)[..., 0])
        return seen, hi - lo


def _highest_free_layer_below(voxel_map: VoxelMap, rows: NDArray, cols: NDArray,
                              surface_m: NDArray) -> NDArray[np.float64]:
    """Per column (rows[i], cols[i]), the bottom height (world z) of the highest free-space layer
    lying entirely below surface_m[i]; -inf where there is none."""
    cfg = voxel_map.config
    s, nz = cfg.voxel_size_m, voxel_map.shape[2]
    layer_m = s / FREE_BINS_PER_VOXEL
    bins = voxel_map.free_bins_at(rows, cols)  # (N, nz)
    rel = (surface_m + 1e-4 - cfg.z_min_m) / s
    iz_s = np.floor(rel).astype(np.int64)
    # layers of voxel iz_s wholly below the surface: b < n_below
    n_below = np.clip(np.floor((rel - iz_s) * FREE_BINS_PER_VOXEL), 0, FREE_BINS_PER_VOXEL)
    partial = ((1 << n_below.astype(np.int64)) - 1).astype(np.uint8)
    levels = np.arange(nz)[None, :]
    masked = np.where(levels < iz_s[:, None], bins, 0).astype(np.uint8)
    inside = (iz_s >= 0) & (iz_s < nz)
    idx = np.flatnonzero(inside)
    masked[idx, iz_s[idx]] = bins[idx, iz_s[idx]] & partial[idx]
    masked[iz_s >= nz] = bins[iz_s >= nz]
    nonzero = masked != 0
    any_free = nonzero.any(axis=1)
    top_voxel = nz - 1 - np.argmax(nonzero[:, ::-1], axis=1)
    top_bits = masked[np.arange(len(rows)), top_voxel]
    top_layer = _HIGHEST_BIT[top_bits]
    bottom_m = cfg.z_min_m + top_voxel * s + top_layer * layer_m
    return np.where(any_free, bottom_m, -np.inf)


_HIGHEST_BIT = np.array([0] + [int(b).bit_length() - 1 for b in range(1, 256)], dtype=np.int64)


def _ceiling_at_free_top(voxel_map: VoxelMap, ground_z_m: NDArray, h_column: NDArray,
                         h_rising: NDArray) -> tuple[NDArray, NDArray]:
    """Columns whose lowest overhead surface was not seen from below get a safe ceiling.

    A surface is seen from below when free space was observed up to within `underside_gap_m` of
    it (`VoxelMap.free_bins`, 1.25 cm layers) and rays rising against the terrain hit it. A camera above the plane of a slab's underside sees
    the slab's front face and its top, never the underside: such columns report the top, a slab's
    thickness too high (on the 10 deg incline 0.90 m for 0.80 m). Such a column takes
    min(surface, the lowest underside seen from below of the same overhang), where
    an overhang is a connected region (8-neighbours) of columns whose surface is at a walkable
    height (admissible at least `overhang_min_m`) and only undersides at such heights count, hit
    by rays rising against the terrain: the slab's front edge, seen from below, stands for the
    underside behind it however deep the slab is. An underside higher than the column's own surface does not count (the column holds
    something lower). With none, the column takes the top of the free space observed under its
    surface (below it by the terrain's rise across the column and one layer; 0 when none).
    Returns a new (ny, nx) array and the (ny, nx) mask of the walkable-height columns that got
    neither their own underside nor one of their overhang's: their ceiling is not yet seen."""
    cfg = voxel_map.config
    rows, cols = np.nonzero(np.isfinite(h_column))
    ceiling_unseen = np.zeros(h_column.shape, dtype=bool)
    if rows.size == 0:
        return h_column.copy(), ceiling_unseen
    h_s = h_column[rows, cols]
    surface_m = h_s + ground_z_m[cols]
    top_m = _highest_free_layer_below(voxel_map, rows, cols, surface_m)
    top_rel = top_m - ground_z_m[cols]
    # seen from below: free space observed up to within the gap under the surface, and the
    # surface hit by rays rising against the terrain. Free space alone is not enough: on a slope
    # the free space just above a slab's tilted top, on the column's downhill side, lies below the
    # column's mean surface, and on a slab's side outline free space beside it reaches its top
    seen_from_below = ((top_m >= surface_m - cfg.underside_gap_m)
                       & (h_rising[rows, cols] <= h_s + cfg.underside_gap_m))
    walkable = h_s - cfg.sensor_stack_m >= cfg.overhang_min_m
    ref = seen_from_below & walkable
    # the fallback: the top of the free space under the surface, leaving out the free space that
    # can lie above the surface itself within the column (a tilted top on a slope is lower on
    # the column's downhill side by up to slope x voxel) and one layer
    x_m = voxel_map.origin_xy_m[0] + (cols + 0.5) * cfg.voxel_size_m
    half = cfg.voxel_size_m / 2
    tilt_m = np.abs(terrain_height_m(cfg.terrain_profile, x_m + half)
                    - terrain_height_m(cfg.terrain_profile, x_m - half))
    margin_m = tilt_m + cfg.voxel_size_m / FREE_BINS_PER_VOXEL
    below_m = _highest_free_layer_below(voxel_map, rows, cols, surface_m - margin_m)
    fallback = np.maximum(below_m - ground_z_m[cols], 0.0)
    out = h_column.copy()
    unseen = ~seen_from_below
    out[rows[unseen], cols[unseen]] = fallback[unseen]
    # unsure only where rays passed under it (free space seen there): a surface seen only from
    # above, with nothing seen under it, is the top of something solid
    under_seen = fallback > cfg.ground_threshold_m
    ceiling_unseen[rows[unseen & walkable & under_seen], cols[unseen & walkable & under_seen]] = True
    if not ref.any() or not (unseen & walkable).any():
        return out, ceiling_unseen

    member = np.zeros(h_column.shape, dtype=bool)
    member[rows[walkable], cols[walkable]] = True
    labels, count = ndimage.label(member, structure=np.ones((3, 3), dtype=bool))
    # the lowest underside seen from below of each overhang (not the nearest: a column on the
    # overhang's side outline, partly outside it, sees free space beside the slab up to its top
    # and would pass the slab's top off as an underside)
    # ... among those at most STANDIN_BELOW_M below the column's own surface: a stray low surface
    # of the same overhang (a door jamb's face seen at 0.92 m beside a 2 m lintel) stands in for
    # no column whose surface lies far above it
    pick = unseen & walkable
    r, c = rows[pick], cols[pick]
    nearby = _lowest_within(labels[rows[ref], cols[ref]], h_s[ref], labels[r, c], h_s[pick] - STANDIN_BELOW_M)
    usable = np.isfinite(nearby) & (nearby <= h_s[pick] + cfg.underside_gap_m)
    out[r[usable], c[usable]] = np.minimum(h_s[pick][usable], nearby[usable])
    ceiling_unseen[r[usable], c[usable]] = False
    return out, ceiling_unseen


def _lowest_within(ref_labels: NDArray, ref_heights: NDArray, labels: NDArray, floors: NDArray) -> NDArray:
    """For each query (label, floor): the lowest reference height of that label at or above the
    floor (+inf when none)."""
    out = np.full(labels.shape, np.inf)
    for label in np.unique(labels):
        heights = np.sort(ref_heights[ref_labels == label])
        if heights.size == 0:
            continue
        q = labels == label
        k = np.searchsorted(heights, floors[q], side="left")
        out[q] = np.where(k < heights.size, heights[np.minimum(k, heights.size - 1)], np.inf)
    return out


def _close_overhang_holes(cfg: PerceptionConfig, h_column: NDArray) -> NDArray:
    """Columns with nothing overhead inside an overhang take the lowest overhang height around.

    An underside seen at a grazing angle is sampled sparsely (one image row every few decimetres
    at a few metres' range), and a voxel needs `min_hit_frames` frames of hits, so a fine grid
    shows holes in a slab. Overhang columns (admissible at least `overhang_min_m`) are closed
    morphologically with a square of side 2 `overhang_close_m` + one voxel: a column with no
    surface that the closing covers takes the lowest overhang height within that square. The
    outline of an overhang does not grow (closing fills holes and gaps, it does not dilate).
    Returns a new (ny, nx) array."""
    radius = int(round(cfg.overhang_close_m / cfg.voxel_size_m))
    overhang = np.isfinite(h_column) & (h_column - cfg.sensor_stack_m >= cfg.overhang_min_m)
    if radius < 1 or not overhang.any():
        return h_column.copy()
    size = 2 * radius + 1
    closed = _square_filter(_square_filter(overhang.view(np.uint8), size, ndimage.maximum_filter1d,
                                           0), size, ndimage.minimum_filter1d, 1)
    hole = closed.astype(bool) & np.isinf(h_column)
    out = h_column.copy()
    if hole.any():
        lowest = _square_filter(np.where(overhang, h_column, np.inf), size,
                                ndimage.minimum_filter1d, np.inf)
        out[hole] = lowest[hole]
    return out


def _square_filter(values: NDArray, size: int, filter1d, outside) -> NDArray:
    """A size x size maximum or minimum filter as two 1-D passes; `outside` beyond the edges."""
    once = filter1d(values, size, axis=0, mode="constant", cval=outside)
    return filter1d(once, size, axis=1, mode="constant", cval=outside)


def _solid_below_unseen(cfg: PerceptionConfig, bands: _BandCounter, h_column: NDArray,
                        from_below: NDArray) -> tuple[NDArray, NDArray]:
    """Columns whose space below their lowest overhead surface was mostly never observed are
    treated as solid from the ground up (h = 0): a surface seen only from above, such as the top of
    a box whose sides were out of view, is not an overhang until the space under it is seen.
    Returns a new (ny, nx) array and the mask of those columns of which at least
    ``solid_seen_fraction`` of that space was seen (rays passed under an overhang's edge: the grid
    keeps them unexplored rather than solid), or whose surface is an underside (``from_below``:
    a layer hit by rays rising against the terrain, never the top of a box seen from above). An
    arch's slab seen from a few metres, past the post nearer the camera, shows its underside
    while the space under it stays hidden behind the post: classed solid, it closed half the
    arch and the robot turned back for a long way round (071_slope, docs/perception.md)."""
    seen, volume = bands.counts(cfg.ground_threshold_m, h_column)
    unseen = np.isfinite(h_column) & (seen < cfg.explored_fraction * volume)
    # some of the space under it seen (rays passed under the edge of something overhead), or the
    # surface seen from below: unsure; next to none (the inside of a box seen from above): solid
    partly = unseen & (((seen >= cfg.solid_seen_fraction * volume) & (volume > 0)) | from_below)
    return np.where(unseen & ~partly, 0.0, h_column), partly


def _not_edge_spill(voxel_map: VoxelMap, occupied: NDArray[np.int64]) -> NDArray[np.bool_]:
    """Mask over the occupied voxels (flat indices, ascending): False for edge spill.

    An occupied voxel beside a cell edge is spill when its returns lie within
    `edge_spill_band_m` of the edge on average and, across the edge (x or y), an occupied voxel at
    the same height or one voxel above or below whose returns also lie within that band of the
    edge (a face on the edge) has a hit ratio more than 1 / `edge_spill_factor` times its own.
    (The second band keeps the sparse returns of a surface that merely crosses the edge, such as
    a box top seen at its far corner.) (A thin wall across the edge, seen from both sides, keeps both faces: each
    face's returns lie half a voxel from the edge.) A voxel hit mostly by rising rays (an
    underside) is kept. With one voxel per cell every voxel face is a cell edge."""
    cfg = voxel_map.config
    keep = np.ones(occupied.size, dtype=bool)
    if cfg.edge_spill_factor <= 0 or occupied.size == 0:
        return keep
    ny, nx, nz = voxel_map.shape
    v, s = cfg.voxels_per_cell, cfg.voxel_size_m
    position = np.unravel_index(occupied, voxel_map.shape)  # (iy, ix, iz)
    ratio = voxel_map.hit_ratio_at(occupied)
    mean_xy = voxel_map.surface_xy_at(occupied)  # offsets from the map corner
    iz = position[2]
    # an underside (mostly hit by rising rays) is never spill: removing it would raise the
    # ceiling the column reports (on a tilted slab the underside runs along a voxel face)
    exempt = voxel_map.rising_share_at(occupied) >= 0.5
    for axis, stride, size, coordinate in ((0, nx * nz, ny, 1), (1, nz, nx, 0)):
        index = position[axis]
        for step in (-1, 1):
            edge = index + (step > 0)  # index of the voxel face between this voxel and the next
            across = index + step
            candidate = (edge % v == 0) & (across >= 0) & (across < size) & ~exempt
            with np.errstate(invalid="ignore"):
                candidate &= np.abs(mean_xy[:, coordinate] - edge * s) <= cfg.edge_spill_band_m
            if not candidate.any():
                continue
            which = np.flatnonzero(candidate)
            edge_m = (edge * s)[which]
            best = np.zeros(which.size, dtype=np.float32)
            for dz in (-1, 0, 1):
                level = iz[which] + dz
                target = occupied[which] + step * stride + dz
                found_at = np.minimum(np.searchsorted(occupied, target), occupied.size - 1)
                found = (occupied[found_at] == target) & (level >= 0) & (level < nz)
                with np.errstate(invalid="ignore"):
                    found &= np.abs(mean_xy[found_at, coordinate] - edge_m) <= cfg.edge_spill_band_m
                best = np.maximum(best, np.where(found, ratio[found_at], 0.0))
            keep[which[ratio[which] < cfg.edge_spill_factor * best]] = False
    return keep


def _close_narrow_gaps(admissible: NDArray[np.float32], cfg: PerceptionConfig,
                       not_obstacle: NDArray[np.bool_] | None = None) -> NDArray[np.float32]:
    """Cells in a run of at most `gap_fill_m` (whole cells) between two obstacle cells along a row,
    a column or a diagonal become obstacles (they take the higher of the two obstacle heights).

    Nothing fits through such a gap, and on a fine grid a wall seen from afar or at a grazing
    angle can miss a voxel column: without this, A* would thread a path through the hole. An
    opening wider than `gap_fill_m` is never touched. Cells of ``not_obstacle`` (unexplored
    whatever their height) neither close a gap nor are filled. Returns a new array."""
    run = int(math.floor(cfg.gap_fill_m / cfg.cell_size_m + 1e-9))
    out = admissible.copy()
    if run < 1:
        return out
    h = np.asarray(admissible, dtype=np.float64)
    obstacle = h < cfg.obstacle_below_m
    if not_obstacle is not None:
        obstacle &= ~not_obstacle
    rows, cols = h.shape
    pad = run + 1
    h_pad = np.pad(h, pad, constant_values=np.inf)
    ob_pad = np.pad(obstacle, pad, constant_values=False)
    fill_value = np.full(h.shape, np.inf)
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        for length in range(1, run + 1):
            for j in range(length):
                a, b = j + 1, length - j  # obstacle a cells back and b cells ahead
                sa = (slice(pad - a * dr, pad - a * dr + rows), slice(pad - a * dc, pad - a * dc + cols))
                sb = (slice(pad + b * dr, pad + b * dr + rows), slice(pad + b * dc, pad + b * dc + cols))
                both = ob_pad[sa] & ob_pad[sb]
                value = np.where(both, np.maximum(h_pad[sa], h_pad[sb]), np.inf)
                np.minimum(fill_value, value, out=fill_value)
    fill = ~obstacle & np.isfinite(fill_value)
    if not_obstacle is not None:
        fill &= ~not_obstacle
    out[fill] = fill_value[fill].astype(np.float32)
    return out


def _explored(cfg: PerceptionConfig, bands: _BandCounter, h_over: NDArray, voxel_map: VoxelMap,
              ground_z_m: NDArray) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Cells whose robot-height volume below the lowest overhang was observed well enough, and
    (second) the cells whose walking band alone was.

    Two bands are checked separately: the walking band [ground threshold, min(free_from, top))
    needs `explored_fraction` observed, the head band [free_from, top) `explored_head_fraction`,
    top = min(robot height, h_over). The head band is what tells free from height-constrained, so
    a cell whose floor was seen but whose space at head height was not stays unexplored; its
    1.25 cm free layers must also be seen free (`_head_band_seen_through`).
    """
    n_cells = cfg.cells_per_side
    v = cfg.voxels_per_cell
    top = np.minimum(h_over, cfg.robot_height_m)
    if v > 1:
        top = np.repeat(np.repeat(top, v, axis=0), v, axis=1)
    bands_ok = []
    for lo_m, hi_m, fraction in ((cfg.ground_threshold_m, cfg.free_from_m, cfg.explored_fraction),
                                 (cfg.free_from_m, np.inf, cfg.explored_head_fraction)):
        seen, volume = bands.counts(lo_m, np.minimum(top, hi_m))
        if v > 1:
            seen = seen.reshape(n_cells, v, n_cells, v).sum(axis=(1, 3))
            volume = volume.reshape(n_cells, v, n_cells, v).sum(axis=(1, 3))
        bands_ok.append((volume == 0) | (seen >= fraction * volume))
    walk_seen, head_seen = bands_ok
    return walk_seen & head_seen & _head_band_seen_through(voxel_map, ground_z_m, top, cfg), walk_seen


def _head_band_seen_through(voxel_map: VoxelMap, ground_z_m: NDArray, top: NDArray,
                            cfg: PerceptionConfig) -> NDArray[np.bool_]:
    """Cells (``top``: the height of the lowest overhang over each voxel column) with nothing
    overhead below the robot's height whose head band [free_from, robot height) was seen free in at least `explored_layer_fraction` of its 1.25 cm layers (per
    voxel column; a 0.5 m cell needs it in half of its columns). Other cells pass.

    A voxel is observed once any ray crossed part of it: a slab lying inside two voxels, seen
    free just below and just above it but never hit (its front face hid it), leaves every voxel
    of the band observed and nothing overhead, and the column would be free under a 0.80 m
    arch. Its layers show the slab: 8 of the band's 20 never seen free."""
    ny, nx, nz = voxel_map.shape
    s = cfg.voxel_size_m
    per = FREE_BINS_PER_VOXEL
    v = cfg.voxels_per_cell
    top_col = top  # per voxel column (``_explored`` spreads the cells' tops)
    if top_col.shape != (ny, nx):
        raise ValueError(f"top has shape {top_col.shape}, the voxel columns {(ny, nx)}")
    check = top_col >= cfg.robot_height_m  # nothing overhead below the robot's height
    ok = np.ones((ny, nx), dtype=bool)
    if check.any():
        # layer L holds heights z_min + [L, L + 1) s / per; a layer is in the band when its
        # centre is: L in [ceil(t(lo)), ceil(t(hi))), t(z) = (z - z_min) per / s - 0.5
        t_lo = (ground_z_m + cfg.free_from_m - cfg.z_min_m) * per / s - 0.5  # (nx,)
        t_hi = (ground_z_m + cfg.robot_height_m - cfg.z_min_m) * per / s - 0.5
        layer_lo = np.clip(np.ceil(t_lo).astype(np.int64), 0, nz * per)
        layer_hi = np.clip(np.ceil(t_hi).astype(np.int64), 0, nz * per)
        first = np.minimum(layer_lo // per, nz - 1)  # first voxel of the band, per column x
        span = int(math.ceil((cfg.robot_height_m - cfg.free_from_m) / s)) + 2
        rows, cols = np.nonzero(check)
        levels = np.minimum(first[cols][:, None] + np.arange(span), nz - 1)  # (N, span)
        bins = voxel_map.free_bins_view()[rows[:, None], cols[:, None], levels]
        bits = np.unpackbits(bins[..., None], axis=2, bitorder="little").reshape(len(rows), -1)
        seen = np.zeros((len(rows), bits.shape[1] + 1), dtype=np.int16)
        np.cumsum(bits, axis=1, out=seen[:, 1:])
        base = first[cols] * per
        lo = np.clip(layer_lo[cols] - base, 0, bits.shape[1])
        hi = np.clip(layer_hi[cols] - base, 0, bits.shape[1])
        index = np.arange(len(rows))
        volume = hi - lo
        free = seen[index, hi] - seen[index, lo]
        ok[rows, cols] = (volume <= 0) | (free >= cfg.explored_layer_fraction * volume)
    if v > 1:
        ok = ok.reshape(cfg.cells_per_side, v, cfg.cells_per_side, v).mean(axis=(1, 3)) >= 0.5
    return ok
