"""The 0.1 m voxel map: occupancy by hit ratio plus the space observed free (paper §VI-A).

A dense array over the map's square extent and the z band [z_min, z_max), indexed
`[iy, ix, iz]` with

    ix = floor((x - x_0) / s),   iy = floor((y - y_0) / s),   iz = floor((z - z_min) / s)

where (x_0, y_0) = `origin_xy_m` is the world xy of voxel (0, 0)'s corner and s = `voxel_size_m`.

Occupancy per voxel from frame counts (each frame counts at most one hit and one miss per voxel;
a voxel can get both in one frame, which is what tells a noise spill voxel in front of a face from
the voxel behind it):

    n_hit  <- n_hit + 1    for voxels holding a return of the frame
    n_miss <- n_miss + 1   for voxels a ray of the frame crossed before its return
    (n_hit, n_miss) <- (n_hit, n_miss) / 2   once n_hit + n_miss > count_cap (old evidence fades)
    occupied  <=>  n_hit >= min_hit_frames  and  n_hit / (n_hit + n_miss) >= occupied_ratio

A low ratio keeps a surface that cuts a voxel although rays pass the voxel's free part (OctoMap's
log-odds loses thin slabs that way); transient returns and noise are outvoted by many misses.

A ray crosses the voxels from the camera up to d_stop = `free_stop_before_hit_m` + 3 k r^2 short of
its return at range r (k = `depth_noise_k_per_m`, depth noise sigma = k r^2), or up to `max_depth_m`
along the ray when the pixel had no return. Returns are assigned to the voxel
`hit_push_m` further along their ray, so a point on a face lies in the voxel behind the face (the
obstacle's side of a boundary). Each voxel also keeps its surface height: the mean over the frames
that hit it of the lowest return height above the terrain (z - z_g(x) at the return's own x) in
the voxel in that frame (sub-voxel accuracy for the bottom edge of an overhang, averaged over
frames against noise, and exact on a slope). A voxel is `observed` once any
ray crossed it or ended in it. Free space is also kept at finer height: each voxel holds
`FREE_BINS_PER_VOXEL` layers of s / 8 (1.25 cm), bit b of `free_bins()` set once a free-ray
sample fell in layer b (height z_min + (iz + b / 8) s to z_min + (iz + (b + 1) / 8) s). That is
how the grid tells a surface seen from below (free space reaches up to it) from the top of a
slab seen past its front edge (free space ends a slab's thickness lower; see grid_map.py).

Rays are sampled at one voxel per step with a deterministic per-ray offset that changes from frame to
frame (a vectorised stand-in for exact voxel traversal); at most `max_free_rays` rays per frame carve
free space (evenly chosen among returns and no-returns). Recentring (`recentre_margin_m` > 0) shifts
the array by whole cells so the camera stays inside the extent; what leaves is forgotten.

A frame's update is compiled (numba): the ray march (`_march`), the layer bits and once-per-frame
misses (`_carve`) and the hit bookkeeping with the halving at the cap (`_count_hits`) leave the
arrays numpy's unbuffered ufuncs (np.unique, np.minimum.at, np.bincount) left, bit for bit
(tests/perception_host/test_voxel_map_compiled.py).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from perception_host.config import PerceptionConfig
from perception_host.depth_cloud import DepthCloud
from perception_host.terrain import terrain_height_m

_GOLDEN = 0.6180339887498949
FREE_BINS_PER_VOXEL = 8
RISING_DIR_Z = 0.02
"""A return whose ray rises more than this against the terrain under it (d_z - g'(x) d_x, g' the
profile's slope; about 1 deg) was seen from below: only such returns give a voxel's surface
where there are any (`surface_height_at`). Against the terrain, not the horizontal: on the 10 deg
incline a ray rising 5 deg meets the top of a slab parallel to the slope."""
"""Height layers per voxel in the free-space bit mask (`VoxelMap.free_bins`, one uint8 bit each)."""


class VoxelMap:
    """Dense rolling voxel map over the configured extent (see module docstring)."""

    def __init__(self, config: PerceptionConfig) -> None:
        self.config = config
        side = config.cells_per_side * config.voxels_per_cell
        self.shape = (side, side, config.voxel_levels)
        self._height_sum_m = np.zeros(self.shape, dtype=np.float32)  # above the terrain
        # the same from rising rays only (returns seen from below) and their frame count
        self._up_height_sum_m = np.zeros(self.shape, dtype=np.float32)
        self._up_hits = np.zeros(self.shape, dtype=np.float32)
        self._xy_sum_m = np.zeros(self.shape + (2,), dtype=np.float32)  # offsets from the corner
        self._hits = np.zeros(self.shape, dtype=np.float32)
        self._misses = np.zeros(self.shape, dtype=np.float32)
        self._observed = np.zeros(self.shape, dtype=bool)
        self._free_bins = np.zeros(self.shape, dtype=np.uint8)
        # scratch of integrate (not map state): a hit voxel's group in the frame, -1 elsewhere
        self._group_of = np.full(self._hits.size, -1, dtype=np.int32)
        self._origin_xy_m: tuple[float, float] | None = None
        self.frames = 0
        self.recentres = 0
        if config.centre_xy_m is not None:
            self._origin_xy_m = self._origin_for_centre(config.centre_xy_m)

    @property
    def origin_xy_m(self) -> tuple[float, float] | None:
        """World xy of voxel (0, 0)'s corner; None until the first frame fixes it."""
        return self._origin_xy_m

    def occupied(self) -> NDArray[np.bool_]:
        cfg = self.config
        return ((self._hits >= cfg.min_hit_frames)
                & (self._hits >= cfg.occupied_ratio * (self._hits + self._misses)))

    def observed(self) -> NDArray[np.bool_]:
        return self._observed.copy()

    def occupied_indices(self) -> NDArray[np.int64]:
        """Flat (row-major) indices of the occupied voxels, ascending (a new array)."""
        cfg = self.config
        flat_hits = self._hits.reshape(-1)
        candidates = np.flatnonzero(flat_hits >= cfg.min_hit_frames)
        hits = flat_hits[candidates]
        keep = hits >= cfg.occupied_ratio * (hits + self._misses.reshape(-1)[candidates])
        return candidates[keep]

    def underside_indices(self) -> NDArray[np.int64]:
        """Flat indices, ascending, of the occupied voxels and of those hit by rising rays in at
        least `min_hit_frames` frames whatever their hit ratio: an underside lying just above a
        voxel's lower face is also crossed by the many rays grazing under it to the underside
        further on, whose misses can outvote its hits. Not a voxel whose returns lie on one of
        its vertical faces on average (within `edge_spill_band_m`): that is a face seen edge-on
        in a voxel face's plane, such as a post's end face exactly on a voxel boundary, whose few
        returns fall into the next column. On a decline rays that descend less steeply than the
        ground rise against the terrain, so such returns counted as seen from below, and the
        column past a post's end held a ceiling at 0.99 m the world does not have."""
        cfg = self.config
        rising = np.flatnonzero(self._up_hits.reshape(-1) >= cfg.min_hit_frames)
        occupied = self.occupied_indices()
        rescued = np.setdiff1d(rising, occupied, assume_unique=True)
        if rescued.size and cfg.edge_spill_band_m > 0:
            iy, ix, _ = np.unravel_index(rescued, self.shape)
            mean = self.surface_xy_at(rescued)
            s = cfg.voxel_size_m
            with np.errstate(invalid="ignore"):
                off = np.stack([mean[:, 0] - ix * s, mean[:, 1] - iy * s], axis=1)
                on_face = np.any((off <= cfg.edge_spill_band_m) | (off >= s - cfg.edge_spill_band_m), axis=1)
            rescued = rescued[~on_face]
        return np.union1d(occupied, rescued)

    def rising_share_at(self, flat_indices: NDArray[np.int64]) -> NDArray[np.float32]:
        """Share of the hit frames of these voxels in which rising rays hit them (0 where none)."""
        hits = self._hits.reshape(-1)[flat_indices]
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(hits > 0, self._up_hits.reshape(-1)[flat_indices] / hits,
                            0.0).astype(np.float32)

    def hit_ratio_at(self, flat_indices: NDArray[np.int64]) -> NDArray[np.float32]:
        """hits / (hits + misses) of the voxels at these flat indices (0 where never counted)."""
        hits = self._hits.reshape(-1)[flat_indices]
        total = hits + self._misses.reshape(-1)[flat_indices]
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(total > 0, hits / total, 0.0).astype(np.float32)

    def surface_xy_at(self, flat_indices: NDArray[np.int64]) -> NDArray[np.float32]:
        """(N, 2) mean x, y of the returns of these voxels, as offsets from the map corner;
        NaN where none."""
        hits = self._hits.reshape(-1)[flat_indices]
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = self._xy_sum_m.reshape(-1, 2)[flat_indices] / hits[:, None]
        return np.where(hits[:, None] > 0, mean, np.nan).astype(np.float32)

    def observed_below(self) -> NDArray[np.unsignedinteger]:
        """(ny, nx, nz + 1): entry [iy, ix, k] counts the observed voxels of column (iy, ix) with
        iz < k (cumulative along z, so a band's count is a difference of two entries)."""
        ny, nx, nz = self.shape
        dtype = np.uint8 if nz < 256 else np.uint16
        out = np.zeros((ny, nx, nz + 1), dtype=dtype)
        np.cumsum(self._observed, axis=2, dtype=dtype, out=out[:, :, 1:])
        return out

    def free_bins_view(self) -> NDArray[np.uint8]:
        """The free-space layer bits (see `free_bins`) without a copy: read only."""
        view = self._free_bins.view()
        view.flags.writeable = False
        return view

    def free_bins_at(self, rows: NDArray[np.int64], cols: NDArray[np.int64]) -> NDArray[np.uint8]:
        """(N, nz) free-space layer bits (see `free_bins`) of the columns (rows[i], cols[i])."""
        return self._free_bins[rows, cols]

    def free_bins(self) -> NDArray[np.uint8]:
        """Per voxel, bit b set when a free-ray sample fell in its height layer b (module
        docstring); a new array."""
        return self._free_bins.copy()

    def surface_xy_m(self) -> NDArray[np.float32]:
        """(ny, nx, nz, 2) mean x, y of the returns per voxel (mean over frames of the frame's mean),
        as offsets from the map corner `origin_xy_m`; NaN where none."""
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = self._xy_sum_m / self._hits[..., None]
        return np.where(self._hits[..., None] > 0, mean, np.nan).astype(np.float32)

    def slab_stats(self, axis: int, indices: NDArray[np.int64]):
        """For the voxel planes `indices` along `axis` (0 = y rows, 1 = x columns): occupied mask,
        hit ratio (0 where unoccupied) and mean return coordinate along that axis (offset from the
        map corner; NaN where no return). Cheaper than the full-map arrays."""
        cfg = self.config
        hits, misses = self._hits.take(indices, axis), self._misses.take(indices, axis)
        coordinate = 1 - axis  # rows are y (xy index 1), columns are x (xy index 0)
        xy_sum = self._xy_sum_m[..., coordinate].take(indices, axis)
        occupied = (hits >= cfg.min_hit_frames) & (hits >= cfg.occupied_ratio * (hits + misses))
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = np.where(occupied, hits / (hits + misses), 0.0)
            mean = np.where(hits > 0, xy_sum / hits, np.nan)
        return occupied, ratio, mean

    def hit_counts(self) -> NDArray[np.float32]:
        return self._hits.copy()

    def miss_counts(self) -> NDArray[np.float32]:
        return self._misses.copy()

    def surface_height_at(self, flat_indices: NDArray[np.int64]) -> NDArray[np.float32]:
        """Surface height above the terrain of the voxels at these flat (row-major) indices: the
        mean over frames of the frame's lowest z - z_g(x) of the returns in the voxel, z_g the
        terrain profile at each return's own x (exact on a slope, where the ground rises 1.8 cm
        across a 0.1 m voxel at 10 deg). Where rays rising more than `RISING_DIR_Z` hit the voxel,
        only their returns count: an underside is what rays from below see, and the noisy
        returns of a slab's front face seen from above (which land a few centimetres behind the
        face, above the underside) would otherwise pull the mean up. NaN where no return."""
        flat = self._hits.reshape(-1)
        up = self._up_hits.reshape(-1)[flat_indices]
        hits = np.where(up > 0, up, flat[flat_indices])
        sums = np.where(up > 0, self._up_height_sum_m.reshape(-1)[flat_indices],
                        self._height_sum_m.reshape(-1)[flat_indices])
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(hits > 0, sums / hits, np.nan).astype(np.float32)

    def rising_hit_counts(self) -> NDArray[np.float32]:
        """Frames in which rays rising more than `RISING_DIR_Z` hit each voxel (a copy)."""
        return self._up_hits.copy()

    def surface_z_at(self, flat_indices: NDArray[np.int64]) -> NDArray[np.float32]:
        """World z of the surface of these voxels: `surface_height_at` plus the terrain height at
        the voxel column's centre; NaN where no return."""
        ix = np.unravel_index(flat_indices, self.shape)[1]
        x_m = self._origin_xy_m[0] + (ix + 0.5) * self.config.voxel_size_m
        ground = terrain_height_m(self.config.terrain_profile, x_m)
        return (self.surface_height_at(flat_indices) + ground).astype(np.float32)

    def surface_z_m(self) -> NDArray[np.float32]:
        """(ny, nx, nz) world z of the surface per voxel (see `surface_z_at`); NaN where none."""
        return self.surface_z_at(np.arange(self._hits.size)).reshape(self.shape)

    def voxel_centres_z_m(self) -> NDArray[np.float64]:
        s = self.config.voxel_size_m
        return self.config.z_min_m + (np.arange(self.shape[2]) + 0.5) * s

    # ------------------------------------------------------------------ update

    def integrate(self, cloud: DepthCloud) -> None:
        """Fold one frame's returns and free rays into the map."""
        cfg = self.config
        origin = cloud.origin_world_m
        if self._origin_xy_m is None:
            self._origin_xy_m = self._origin_for_centre((origin[0], origin[1]))
        elif cfg.recentre_margin_m > 0:
            self._recentre_if_needed(origin)

        points = cloud.points_world_m
        offsets = points - origin
        ranges_m = np.linalg.norm(offsets, axis=1)
        valid = ranges_m > 1e-6
        points, offsets, ranges_m = points[valid], offsets[valid], ranges_m[valid]
        dirs = offsets / ranges_m[:, None]

        hit_lin = self._linear_index(points + cfg.hit_push_m * dirs)
        inside = hit_lin >= 0
        hit_lin_in = hit_lin[inside]
        hit_z = points[inside, 2] - terrain_height_m(cfg.terrain_profile, points[inside, 0])
        hit_xy = points[inside, :2] - np.asarray(self._origin_xy_m)

        flat_hits = self._hits.reshape(-1)
        flat_misses = self._misses.reshape(-1)
        flat_observed = self._observed.reshape(-1)
        # free-space bits, and one miss per frame for each voxel crossed however many samples
        # fell in it; over_cap: crossed voxels with hits + misses > count_cap afterwards
        over_cap = self._carve_free(origin, dirs, ranges_m, cloud.no_return_dirs_world)

        rising = np.zeros(hit_lin_in.size, dtype=np.bool_)
        if hit_lin_in.size:
            # rising relative to the terrain under the return (a ceiling parallel to a slope)
            x_hit = points[inside, 0]
            slope = (terrain_height_m(cfg.terrain_profile, x_hit + 0.01)
                     - terrain_height_m(cfg.terrain_profile, x_hit - 0.01)) / 0.02
            rising = dirs[inside, 2] - slope * dirs[inside, 0] > RISING_DIR_Z
        _count_hits(hit_lin_in, hit_z, np.ascontiguousarray(hit_xy), rising, over_cap,
                    flat_hits, flat_misses, flat_observed, self._height_sum_m.reshape(-1),
                    self._up_height_sum_m.reshape(-1), self._up_hits.reshape(-1),
                    self._xy_sum_m.reshape(-1, 2), self._group_of, np.float32(cfg.count_cap))
        self.frames += 1

    def _carve_free(self, origin: NDArray, hit_dirs: NDArray, hit_ranges_m: NDArray,
                    no_return_dirs: NDArray) -> NDArray[np.int64]:
        """March the frame's free rays: set the free-space layer bit of every sample, count one
        miss per frame in each voxel crossed and mark it observed; returns the crossed voxels
        with hits + misses > count_cap afterwards."""
        cfg = self.config
        stop_m = cfg.free_stop_before_hit_m + 3.0 * cfg.depth_noise_k_per_m * hit_ranges_m ** 2
        lengths = np.concatenate([hit_ranges_m - stop_m,
                                  np.full(len(no_return_dirs), cfg.max_depth_m)])
        dirs = np.concatenate([hit_dirs, no_return_dirs.reshape(-1, 3)], axis=0)
        if len(dirs) > cfg.max_free_rays:
            pick = np.linspace(0, len(dirs) - 1, cfg.max_free_rays).round().astype(np.int64)
            pick = _rotated_unique(pick, self.frames * 7, len(dirs))
            dirs, lengths = dirs[pick], lengths[pick]
        keep = lengths > 0
        dirs, lengths = dirs[keep], lengths[keep]
        if len(dirs) == 0:
            return np.zeros(0, dtype=np.int64)
        # March in voxel units: sample k of ray r sits at t = (k + jitter_r) voxels from the
        # camera, k = 0 .. ceil(L_r / s - jitter_r) - 1 (all inside the ray's free length L_r).
        s = cfg.voxel_size_m
        x0, y0 = self._origin_xy_m
        origin_vox = (origin - np.array([x0, y0, cfg.z_min_m])) / s
        jitter = ((np.arange(len(dirs)) * _GOLDEN + self.frames * 0.381966) % 1.0)
        steps = np.maximum(np.ceil(lengths / s - jitter), 0).astype(np.int64)
        total = int(steps.sum())
        if total == 0:
            return np.zeros(0, dtype=np.int64)
        first = np.cumsum(steps) - steps
        lin = np.empty(total, dtype=np.int64)
        layer = np.empty(total, dtype=np.uint8)
        inside = _march(np.ascontiguousarray(dirs, dtype=np.float32),
                        (first - jitter).astype(np.float32), steps,
                        origin_vox.astype(np.float32), self.shape, lin, layer)
        return _carve(lin[:inside], layer[:inside], self._free_bins.reshape(-1),
                      self._misses.reshape(-1), self._hits.reshape(-1),
                      self._observed.reshape(-1), np.float32(cfg.count_cap))

    # ------------------------------------------------------------------ indexing

    def _linear_index(self, points: NDArray) -> NDArray[np.int64]:
        """Row-major index of each point's voxel in the flat array, -1 outside the map."""
        cfg = self.config
        s = cfg.voxel_size_m
        x0, y0 = self._origin_xy_m
        ix = np.floor((points[..., 0] - x0) / s).astype(np.int64)
        iy = np.floor((points[..., 1] - y0) / s).astype(np.int64)
        iz = np.floor((points[..., 2] - cfg.z_min_m) / s).astype(np.int64)
        ny, nx, nz = self.shape
        inside = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny) & (iz >= 0) & (iz < nz)
        return np.where(inside, (iy * nx + ix) * nz + iz, -1).reshape(-1)

    def _origin_for_centre(self, centre_xy_m) -> tuple[float, float]:
        cell = self.config.cell_size_m
        half = self.config.extent_m / 2
        # rounded to the nanometre so that -14 cells of 0.1 m read -1.4, not -1.4000000000000001
        return (round(math.floor((centre_xy_m[0] - half) / cell + 0.5) * cell, 9),
                round(math.floor((centre_xy_m[1] - half) / cell + 0.5) * cell, 9))

    def _recentre_if_needed(self, camera_world_m: NDArray) -> None:
        cfg = self.config
        x0, y0 = self._origin_xy_m
        lo, hi = cfg.recentre_margin_m, cfg.extent_m - cfg.recentre_margin_m
        dx, dy = camera_world_m[0] - x0, camera_world_m[1] - y0
        if lo <= dx <= hi and lo <= dy <= hi:
            return
        new_origin = self._origin_for_centre((camera_world_m[0], camera_world_m[1]))
        shift_x = int(round((new_origin[0] - x0) / cfg.voxel_size_m))
        shift_y = int(round((new_origin[1] - y0) / cfg.voxel_size_m))
        for name in ("_height_sum_m", "_up_height_sum_m", "_up_hits", "_hits", "_misses", "_observed", "_free_bins"):
            setattr(self, name, _shifted(getattr(self, name), shift_y, shift_x))
        # xy sums are offsets from the map corner: move them with the corner
        moved = _shifted(self._xy_sum_m, shift_y, shift_x)
        moved[..., 0] -= np.float32(shift_x * cfg.voxel_size_m) * self._hits
        moved[..., 1] -= np.float32(shift_y * cfg.voxel_size_m) * self._hits
        self._xy_sum_m = moved
        self._origin_xy_m = new_origin
        self.recentres += 1


@numba.njit(cache=True)
def _march(dirs, start, steps, origin_vox, shape, lin, layer):  # pragma: no cover - compiled
    """The free-ray samples of `_carve_free`, in ray order: sample m of ray r (m < steps[r]) at
    t = (first_r + m) - start[r] voxels, start[r] = first_r - jitter_r (float32 as the
    vectorised form computed it: the same voxels and layers bit for bit); writes the flat index
    and layer of each sample inside the map to `lin`, `layer` and returns their count."""
    ny, nx, nz = shape
    ox = origin_vox[0]
    oy = origin_vox[1]
    oz = origin_vox[2]
    out = 0
    sample = 0
    for r in range(dirs.shape[0]):
        dx = dirs[r, 0]
        dy = dirs[r, 1]
        dz = dirs[r, 2]
        s0 = start[r]
        for m in range(steps[r]):
            t = np.float32(sample) - s0
            sample += 1
            cx = dx * t + ox
            cy = dy * t + oy
            cz = dz * t + oz
            ix = int(np.floor(cx))
            iy = int(np.floor(cy))
            iz = int(np.floor(cz))
            if ix < 0 or ix >= nx or iy < 0 or iy >= ny or iz < 0 or iz >= nz:
                continue
            lin[out] = (iy * nx + ix) * nz + iz
            b = int((np.float64(cz) - iz) * FREE_BINS_PER_VOXEL)
            layer[out] = min(b, FREE_BINS_PER_VOXEL - 1)
            out += 1
    return out


@numba.njit(cache=True)
def _carve(lin, layer, free_bins, misses, hits, observed, cap):  # pragma: no cover - compiled
    """For the samples (lin[i], layer[i]): free_bins[lin[i]] |= 1 << layer[i]; misses[v] += 1
    once for each distinct v of `lin` (however often it occurs; the first occurrence stores
    -(misses + 1) as a mark, counts are never negative, and the pass over the crossed voxels
    restores the sign), observed[v] set. Returns the crossed v with misses + hits > cap
    afterwards."""
    n = lin.shape[0]
    crossed = np.empty(n, dtype=np.int64)
    count = 0
    for i in range(n):
        v = lin[i]
        free_bins[v] |= np.uint8(1 << layer[i])
        if misses[v] >= 0:
            misses[v] = -misses[v] - np.float32(1.0)
            crossed[count] = v
            count += 1
    full = np.empty(count, dtype=np.int64)
    n_full = 0
    for i in range(count):
        v = crossed[i]
        misses[v] = -misses[v]
        observed[v] = True
        if misses[v] + hits[v] > cap:
            full[n_full] = v
            n_full += 1
    return full[:n_full]


@numba.njit(cache=True)
def _count_hits(lin, height, xy, rising, over_cap, hits, misses, observed, height_sum,
                up_height_sum, up_hits, xy_sum, group_of, cap):  # pragma: no cover - compiled
    """A frame's returns into the map: return i lies in voxel lin[i] at `height[i]` above the
    terrain and `xy[i]` from the map corner. Per voxel hit in the frame: one hit, the lowest
    height added to `height_sum` (and the lowest of the rising returns to `up_height_sum`, one
    to `up_hits`, where any rose), the mean xy added to `xy_sum` (float64 sums in return order,
    as np.bincount); then the voxels hit or in `over_cap` with hits + misses > cap are halved,
    each once. `group_of` is all -1 and is left so."""
    n = lin.shape[0]
    voxel = np.empty(n, dtype=np.int64)
    low = np.empty(n)
    up_low = np.empty(n)
    sum_x = np.empty(n)
    sum_y = np.empty(n)
    count = np.empty(n, dtype=np.int64)
    groups = 0
    for i in range(n):
        v = lin[i]
        g = group_of[v]
        if g < 0:
            g = groups
            groups += 1
            group_of[v] = g
            voxel[g] = v
            low[g] = np.inf
            up_low[g] = np.inf
            sum_x[g] = 0.0
            sum_y[g] = 0.0
            count[g] = 0
        if height[i] < low[g]:
            low[g] = height[i]
        if rising[i] and height[i] < up_low[g]:
            up_low[g] = height[i]
        sum_x[g] += xy[i, 0]
        sum_y[g] += xy[i, 1]
        count[g] += 1
    for g in range(groups):
        v = voxel[g]
        observed[v] = True
        height_sum[v] += np.float32(low[g])
        if up_low[g] < np.inf:
            up_height_sum[v] += np.float32(up_low[g])
            up_hits[v] += np.float32(1.0)
        xy_sum[v, 0] += np.float32(sum_x[g] / count[g])
        xy_sum[v, 1] += np.float32(sum_y[g] / count[g])
        hits[v] += np.float32(1.0)
    for g in range(groups):
        v = voxel[g]
        if hits[v] + misses[v] > cap:
            _halve(v, hits, misses, height_sum, up_height_sum, up_hits, xy_sum)
            group_of[v] = -2  # halved
    for i in range(over_cap.shape[0]):
        v = over_cap[i]
        if group_of[v] != -2:
            _halve(v, hits, misses, height_sum, up_height_sum, up_hits, xy_sum)
    for g in range(groups):
        group_of[voxel[g]] = -1


@numba.njit(cache=True, inline="always")
def _halve(v, hits, misses, height_sum, up_height_sum, up_hits, xy_sum):  # pragma: no cover
    half = np.float32(0.5)
    hits[v] *= half
    misses[v] *= half
    height_sum[v] *= half
    up_height_sum[v] *= half
    up_hits[v] *= half
    xy_sum[v, 0] *= half
    xy_sum[v, 1] *= half


def _rotated_unique(pick: NDArray[np.int64], shift: int, n: int) -> NDArray[np.int64]:
    """np.unique((pick + shift) % n) for a non-decreasing `pick` in [0, n): the shifted values
    are two sorted runs (those wrapped past n first), so no sort is needed (np.unique took
    0.3 ms a frame on 4000 rays)."""
    shifted = pick + shift % n
    wrap = np.searchsorted(shifted, n)
    rotated = np.concatenate([shifted[wrap:] - n, shifted[:wrap]])
    new = np.empty(rotated.size, dtype=bool)
    new[:1] = True
    np.not_equal(rotated[1:], rotated[:-1], out=new[1:])
    return rotated[new]


def _shifted(array: NDArray, shift_y: int, shift_x: int) -> NDArray:
    """New array whose [iy, ix] holds the old [iy + shift_y, ix + shift_x]; zeros elsewhere."""
    out = np.zeros_like(array)
    ny, nx = array.shape[:2]
    if abs(shift_y) >= ny or abs(shift_x) >= nx:
        return out
    src_y = slice(max(shift_y, 0), min(ny + shift_y, ny))
    dst_y = slice(max(-shift_y, 0), min(ny - shift_y, ny))
    src_x = slice(max(shift_x, 0), min(nx + shift_x, nx))
    dst_x = slice(max(-shift_x, 0), min(nx - shift_x, nx))
    out[dst_y, dst_x] = array[src_y, src_x]
    return out
