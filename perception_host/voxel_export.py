"""The occupied voxels the perception host publishes on ``map/voxels`` (for the viewers).

From the voxel map (``voxel_map.py``) take the occupied voxels that are not ground, by the grid's
rule (``grid_map.py``): a voxel in the column at world x is ground when its surface height z_v
satisfies z_v - z_g(x) < `ground_threshold_m`, z_g the known terrain profile. Of those keep the
`max_count` whose centres are nearest to the sensor position p (the newest camera position),
nearest first:

    c_k = o + (i_k + 0.5) s,     order by |c_k - p|, ties by the voxel's flat index

| symbol | meaning | unit |
|---|---|---|
| o | (x_0, y_0, z_min): corner of voxel (0, 0, 0), `VoxelMap.origin_xy_m` and `z_min_m` | m |
| i_k | (ix, iy, iz) of voxel k, x, y, z order (the map array is indexed [iy, ix, iz]) | voxels |
| s | `voxel_size_m` | m |

Indices travel as int16, so the map may be at most 32767 voxels along any axis.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from perception_host.voxel_map import VoxelMap

INT16_MAX = 32767


@dataclasses.dataclass(frozen=True)
class OccupiedVoxels:
    """Capped list of occupied non-ground voxels (see the module docstring)."""

    origin_m: NDArray[np.float64]  # (3,) corner of voxel (0, 0, 0)
    voxel_size_m: float
    index_xyz: NDArray[np.int16]  # (N, 3), nearest to `nearest_to_m` first
    nearest_to_m: NDArray[np.float64]  # (3,)
    occupied_count: int  # occupied non-ground voxels before the cap

    def centres_m(self) -> NDArray[np.float64]:
        return self.origin_m + (self.index_xyz.astype(np.float64) + 0.5) * self.voxel_size_m


def check_int16_shape(voxel_map: VoxelMap) -> None:
    """Raise ValueError when the map has more voxels along an axis than int16 indices reach."""
    if max(voxel_map.shape) > INT16_MAX + 1:
        raise ValueError(f"voxel map shape {voxel_map.shape} exceeds the int16 index range of "
                         f"map/voxels ({INT16_MAX + 1} voxels per axis)")


def nearest_occupied_voxels(voxel_map: VoxelMap, nearest_to_m: NDArray,
                            max_count: int) -> OccupiedVoxels:
    """The at most `max_count` occupied non-ground voxels nearest to `nearest_to_m` (reads the map,
    changes nothing). Raises ValueError before the first frame or for a bad cap."""
    if isinstance(max_count, bool) or not isinstance(max_count, int) or max_count < 0:
        raise ValueError(f"max_count must be a non-negative integer, got {max_count!r}")
    if voxel_map.origin_xy_m is None:
        raise ValueError("the voxel map has no origin yet (no frame integrated)")
    check_int16_shape(voxel_map)
    cfg = voxel_map.config
    s = cfg.voxel_size_m
    origin = np.array([voxel_map.origin_xy_m[0], voxel_map.origin_xy_m[1], cfg.z_min_m])
    point = np.asarray(nearest_to_m, dtype=np.float64).reshape(3)

    flat = voxel_map.occupied_indices()
    iy, ix, iz = np.unravel_index(flat, voxel_map.shape)
    overhead = voxel_map.surface_height_at(flat) >= cfg.ground_threshold_m
    index_xyz = np.column_stack([ix, iy, iz])[overhead]
    distance_m = np.linalg.norm(origin + (index_xyz + 0.5) * s - point, axis=1)
    order = np.lexsort((flat[overhead], distance_m))[:max_count]
    return OccupiedVoxels(origin_m=origin, voxel_size_m=float(s),
                          index_xyz=index_xyz[order].astype(np.int16), nearest_to_m=point.copy(),
                          occupied_count=int(overhead.sum()))
