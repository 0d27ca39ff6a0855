"""Perception configuration: depth filtering, the 0.1 m voxel map and the 0.1 m 2.5D grid.

Defaults follow the paper (§VI-A/B) and docs/design.md §6:

| field | default | meaning |
|---|---|---|
| `voxel_size_m` | 0.1 | voxel edge of the 3D map (paper: 0.1 m OctoMap) |
| `cell_size_m` | 0.1 | cell edge of the 2.5D grid: one voxel, so doorways keep their width (the paper's 0.5 m still works, e.g. for figures); a whole number of voxels |
| `extent_m` | 20.0 | side of the square map (paper: about 20 m); a whole number of cells |
| `z_min_m`, `z_max_m` | -1.0, 3.0 | world-z band the voxel map stores (absolute heights) |
| `min_depth_m`, `max_depth_m` | 0.3, 6.0 | valid camera depth (optical z), RealSense D435-like |
| `carve_no_return` | True | rays without return are free up to `max_depth_m` (when trusted) |
| `no_return_max_fraction` | 0.5 | above this share of blank pixels, no ray without return is trusted |
| `no_return_near_m`, `no_return_guard_px` | 0.6, 3 | blank pixels this close to a near return are not trusted |
| `downsample_voxel_m` | 0.05 | Open3D voxel down-sampling of each frame's cloud (0 = off) |
| `outlier_method` | "statistical" | outlier removal: "statistical" (Open3D's statistical filter, same result computed by `outliers.py` in about 2.7 ms a frame) or Open3D's "radius" on the cloud, "image" (isolated pixels, below: ~2.5 ms less per frame, but about 4 times the spurious obstacle cells under noise) or "none" |
| `outlier_neighbors`, `outlier_std_ratio` | 6, 2.5 | "statistical": k nearest points (the point itself among them) and ratio r; a point is kept while its mean distance to them is below mu + r sigma of that distance over the cloud (`outliers.py`); a cloud of at most k points is kept whole |
| `outlier_radius_m`, `outlier_min_points` | 0.15, 4 | "radius": a point is kept when at least this many other points lie within this radius of it |
| `outlier_pixel_neighbors`, `outlier_depth_tol_m` | 2, 0.05 | "image": a return needs this many of its 8 neighbour pixels within tol + 3 k d^2 of its depth |
| `max_free_rays` | 4000 | rays per frame that carve free space (subsampled evenly) |
| `hit_push_m` | 0.0005 | a return counts in the voxel this much further along its ray, so a point on a face lies in the voxel behind the face (the obstacle's side of a boundary) |
| `min_hit_frames`, `occupied_ratio` | 2, 0.1 | occupancy rule (below) |
| `ground_threshold_m` | 0.15 | a voxel whose surface lies below terrain + this is ground |
| `underside_gap_m` | 0.05 | an overhead surface is an underside when free space was seen this close below it |
| `solid_from_ground_m` | 0.2 | a column whose lowest surface was seen within this of the ground threshold stands on the ground (an obstacle); a higher surface whose underside or the space under it was not seen leaves the cell unexplored, with the height seen so far |
| `solid_seen_fraction` | 0.1 | a column with something overhead and less than `explored_fraction` of the space under it seen is solid (an obstacle) when less than this share was seen (the inside of a box seen from above), unexplored otherwise (rays passed under an overhang's edge) |
| `overhang_min_m` | 0.6 | a surface not seen from below takes the lowest underside seen from below of the same overhang (connected columns at walkable heights: admissible at least this) |
| `overhang_close_m` | 0.2 | holes of nothing overhead inside an overhang, up to twice this wide, take the lowest overhang height around (0 = off) |
| `gap_fill_m` | 0.2 | non-obstacle runs of at most this width between obstacle cells (row, column, diagonal) become obstacles; 0 = off |
| `sensor_stack_m` | 0.25 | admissible height = lowest overhead surface - this (paper remark §VI-B) |
| `obstacle_below_m` | 0.7 | admissible height below this: obstacle (lowest walking height 0.65 m + the planner's 0.05 m ceiling margin) |
| `class_tolerance_m` | 0.01 | measurement tolerance of that threshold: obstacle below `obstacle_below_m` - this |
| `free_from_m` | 1.0 | admissible height at or above this: free (largest walking height) |
| `explored_fraction` | 0.5 | share of a cell's walking band (ground to 1.0 m) that must be observed |
| `explored_head_fraction` | 0.9 | share of its head band (1.0 to 1.25 m) that must be observed |
| `explored_layer_fraction` | 0.75 | share of the head band's 1.25 cm layers that must have been seen free (a slab inside observed voxels) |
| `terrain_profile` | ((0, 0),) | piecewise-linear ground height along world x, flat beyond the ends |

Occupancy by hit ratio: each frame counts one hit for every voxel holding one of its returns and
one miss for every voxel its rays cross before their return; a voxel is occupied while it has at
least `min_hit_frames` hits and hits / (hits + misses) >= `occupied_ratio`. When a voxel's counts
pass `count_cap` both are halved, so old evidence fades. An occupied voxel seen free often enough
falls below the ratio and disappears from the grid (moving objects, noise). The ratio is low on
purpose: a voxel a surface cuts through is also crossed by rays passing the surface on its free
side (grazing rays under a ceiling), and those misses must not erase the surface. Rays stop short of
their return by `free_stop_before_hit_m` + 3 k r^2 (k = `depth_noise_k_per_m`, the stereo depth
noise model sigma = k r^2), so depth noise does not carve a surface's own voxel.

Edge spill (`edge_spill_factor`): with depth noise, returns from a face lying on a cell edge fall on
both sides of it. The voxel on the camera side is also crossed by rays (its hit ratio is about
0.5), the one behind the face is not (ratio near 1). When two occupied voxels face each other
across a cell edge, one's returns lie within `edge_spill_band_m` of the edge on average and its
hit ratio is below `edge_spill_factor` times the other's, the grid ignores it (0 turns this off).

Map recentring: with `recentre_margin_m` > 0 the map follows the camera: when the camera comes
closer than the margin to an edge, the map is re-centred on it (snapped to whole cells) and the part
that leaves the extent is forgotten. `centre_xy_m` fixes the initial centre (default: the first
frame's camera position).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

OUTLIER_METHODS = ("image", "statistical", "radius", "none")


def _whole_multiple(value: float, unit: float) -> bool:
    ratio = value / unit
    return abs(ratio - round(ratio)) < 1e-6 and round(ratio) >= 1


@dataclasses.dataclass(frozen=True)
class PerceptionConfig:
    voxel_size_m: float = 0.1
    cell_size_m: float = 0.1
    extent_m: float = 20.0
    z_min_m: float = -1.0
    z_max_m: float = 3.0
    centre_xy_m: tuple[float, float] | None = None
    recentre_margin_m: float = 4.0

    min_depth_m: float = 0.3
    max_depth_m: float = 6.0
    carve_no_return: bool = True
    no_return_max_fraction: float = 0.5
    no_return_near_m: float = 0.6
    no_return_guard_px: int = 3
    downsample_voxel_m: float = 0.05
    outlier_method: str = "statistical"
    outlier_neighbors: int = 6
    outlier_std_ratio: float = 2.5
    outlier_radius_m: float = 0.15
    outlier_min_points: int = 4
    outlier_pixel_neighbors: int = 2
    outlier_depth_tol_m: float = 0.05

    max_free_rays: int = 4000
    free_stop_before_hit_m: float = 0.03
    depth_noise_k_per_m: float = 0.0025
    hit_push_m: float = 0.0005
    min_hit_frames: int = 2
    occupied_ratio: float = 0.1
    count_cap: int = 200
    edge_spill_factor: float = 0.75
    edge_spill_band_m: float = 0.03

    ground_threshold_m: float = 0.15
    underside_gap_m: float = 0.05
    overhang_min_m: float = 0.6
    solid_from_ground_m: float = 0.2
    solid_seen_fraction: float = 0.1
    gap_fill_m: float = 0.2
    overhang_close_m: float = 0.2
    sensor_stack_m: float = 0.25
    obstacle_below_m: float = 0.7
    class_tolerance_m: float = 0.01
    free_from_m: float = 1.0
    explored_fraction: float = 0.5
    explored_head_fraction: float = 0.9
    explored_layer_fraction: float = 0.75
    terrain_profile: tuple[tuple[float, float], ...] = ((0.0, 0.0),)

    def __post_init__(self) -> None:
        for name in ("voxel_size_m", "cell_size_m", "extent_m", "min_depth_m", "max_depth_m",
                     "outlier_std_ratio", "outlier_radius_m", "sensor_stack_m",
                     "free_from_m"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        for name in ("downsample_voxel_m", "recentre_margin_m", "free_stop_before_hit_m",
                     "depth_noise_k_per_m", "edge_spill_band_m", "outlier_depth_tol_m",
                     "hit_push_m", "ground_threshold_m", "obstacle_below_m", "class_tolerance_m",
                     "underside_gap_m", "overhang_min_m", "gap_fill_m", "overhang_close_m",
                     "solid_from_ground_m", "solid_seen_fraction"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a non-negative finite number, got {value!r}")
        if not _whole_multiple(self.cell_size_m, self.voxel_size_m):
            raise ValueError(f"cell_size_m {self.cell_size_m} is not a whole number of voxels "
                             f"of {self.voxel_size_m} m")
        if not _whole_multiple(self.extent_m, self.cell_size_m):
            raise ValueError(f"extent_m {self.extent_m} is not a whole number of cells "
                             f"of {self.cell_size_m} m")
        if not _whole_multiple(self.z_max_m - self.z_min_m, self.voxel_size_m):
            raise ValueError(f"z band [{self.z_min_m}, {self.z_max_m}] is not a whole number of "
                             f"voxels of {self.voxel_size_m} m")
        if self.recentre_margin_m >= self.extent_m / 2:
            raise ValueError(f"recentre_margin_m {self.recentre_margin_m} must be below half the "
                             f"extent ({self.extent_m / 2} m)")
        if self.min_depth_m >= self.max_depth_m:
            raise ValueError(f"min_depth_m {self.min_depth_m} must be below max_depth_m "
                             f"{self.max_depth_m}")
        if self.outlier_method not in OUTLIER_METHODS:
            raise ValueError(f"outlier_method must be one of {OUTLIER_METHODS}, "
                             f"got {self.outlier_method!r}")
        for name in ("outlier_neighbors", "outlier_min_points", "outlier_pixel_neighbors", "max_free_rays", "min_hit_frames",
                     "count_cap", "no_return_guard_px"):
            value = getattr(self, name)
            if not (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if not (isinstance(self.no_return_max_fraction, (int, float))
                and 0 <= self.no_return_max_fraction <= 1):
            raise ValueError(f"no_return_max_fraction must be in [0, 1], got "
                             f"{self.no_return_max_fraction!r}")
        if not (isinstance(self.no_return_near_m, (int, float)) and self.no_return_near_m >= 0):
            raise ValueError(f"no_return_near_m must be >= 0, got {self.no_return_near_m!r}")
        if not (isinstance(self.occupied_ratio, (int, float)) and 0 < self.occupied_ratio <= 1):
            raise ValueError(f"occupied_ratio must be in (0, 1], got {self.occupied_ratio!r}")
        if not (isinstance(self.edge_spill_factor, (int, float)) and 0 <= self.edge_spill_factor < 1):
            raise ValueError(f"edge_spill_factor must be in [0, 1), got {self.edge_spill_factor!r}")
        if self.count_cap < 2 * self.min_hit_frames:
            raise ValueError(f"count_cap {self.count_cap} must be at least twice min_hit_frames "
                             f"{self.min_hit_frames}")
        if self.obstacle_below_m > self.free_from_m:
            raise ValueError(f"obstacle_below_m {self.obstacle_below_m} exceeds free_from_m "
                             f"{self.free_from_m}")
        for name in ("explored_fraction", "explored_head_fraction", "explored_layer_fraction"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0 < value <= 1):
                raise ValueError(f"{name} must be in (0, 1], got {value!r}")
        if self.ground_threshold_m >= self.free_from_m + self.sensor_stack_m:
            raise ValueError(f"ground_threshold_m {self.ground_threshold_m} is above the robot")
        if self.centre_xy_m is not None:
            centre = tuple(float(c) for c in self.centre_xy_m)
            if len(centre) != 2 or not all(math.isfinite(c) for c in centre):
                raise ValueError(f"centre_xy_m must be two finite numbers, got {self.centre_xy_m!r}")
            object.__setattr__(self, "centre_xy_m", centre)
        object.__setattr__(self, "terrain_profile", _validated_profile(self.terrain_profile))

    @property
    def voxels_per_cell(self) -> int:
        return int(round(self.cell_size_m / self.voxel_size_m))

    @property
    def cells_per_side(self) -> int:
        return int(round(self.extent_m / self.cell_size_m))

    @property
    def voxel_levels(self) -> int:
        return int(round((self.z_max_m - self.z_min_m) / self.voxel_size_m))

    @property
    def robot_height_m(self) -> float:
        """Top of the volume a cell must have observed: largest walking height + sensor stack."""
        return self.free_from_m + self.sensor_stack_m

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> PerceptionConfig:
        """Build from a plain mapping (TOML/JSON5 table); unknown keys raise ValueError."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"unknown perception config keys: {unknown}")
        kwargs = dict(values)
        if "terrain_profile" in kwargs:
            kwargs["terrain_profile"] = tuple(tuple(p) for p in kwargs["terrain_profile"])
        if kwargs.get("centre_xy_m") is not None:
            kwargs["centre_xy_m"] = tuple(kwargs["centre_xy_m"])
        return cls(**kwargs)


def _validated_profile(profile: Any) -> tuple[tuple[float, float], ...]:
    try:
        points = tuple((float(x), float(z)) for x, z in profile)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"terrain_profile must be [[x, z], ...], got {profile!r}") from exc
    if not points:
        raise ValueError("terrain_profile must have at least one [x, z] point")
    if not all(math.isfinite(x) and math.isfinite(z) for x, z in points):
        raise ValueError(f"terrain_profile has non-finite values: {points!r}")
    xs = [x for x, _ in points]
    if any(b <= a for a, b in zip(xs, xs[1:])):
        raise ValueError(f"terrain_profile x values must increase strictly, got {xs}")
    return points
