"""The perception pipeline's pure core: depth frames in, the 2.5D grid out (paper §VI-A/B).

    depth image --(intrinsics, T_world_camera)--> world point cloud (depth_cloud.py)
                --> 0.1 m voxel map (hit ratio) with observed-free space (voxel_map.py)
                --> 0.1 m admissible-height grid with cell classes (grid_map.py)
                --> (for viewers) the occupied voxels nearest the camera (voxel_export.py)

No I/O: the daemon (`python -m perception_host`) and the in-process runtime feed frames and publish
`grid()` at 5 Hz and `voxels()` at 0.5 Hz. Wall-clock timing of each stage is kept for the benchmark and health reports.
"""

from __future__ import annotations

import dataclasses
import time
from collections import deque

import numpy as np
from numpy.typing import NDArray

from messages.grid import GridMapData
from perception_host.config import PerceptionConfig
from perception_host.depth_cloud import depth_to_cloud
from perception_host.grid_map import build_grid
from perception_host.voxel_export import OccupiedVoxels, nearest_occupied_voxels
from perception_host.voxel_map import VoxelMap

TIMING_WINDOW = 10_000
"""Timing statistics cover at most this many recent frames / grids."""


@dataclasses.dataclass(frozen=True)
class MapperTiming:
    """Wall-clock cost of the stages so far (milliseconds)."""

    frames: int
    grids: int
    integrate_p50_ms: float
    integrate_p99_ms: float
    integrate_max_ms: float
    cloud_p50_ms: float
    voxel_p50_ms: float
    grid_last_ms: float
    grid_max_ms: float


class Mapper:
    """Integrates depth frames into the voxel map and projects it to the grid on demand."""

    def __init__(self, config: PerceptionConfig | None = None) -> None:
        self.config = PerceptionConfig() if config is None else config
        self.voxel_map = VoxelMap(self.config)
        self._last_stamp_s: float | None = None
        self._last_camera_m: NDArray[np.float64] | None = None
        self._cloud_ms: deque[float] = deque(maxlen=TIMING_WINDOW)
        self._voxel_ms: deque[float] = deque(maxlen=TIMING_WINDOW)
        self._grid_ms: deque[float] = deque(maxlen=TIMING_WINDOW)

    @property
    def frames(self) -> int:
        return self.voxel_map.frames

    @property
    def last_stamp_s(self) -> float | None:
        """Stamp of the newest integrated frame."""
        return self._last_stamp_s

    def integrate(self, frame_depth: NDArray, fx: float, fy: float, cx: float, cy: float,
                  T_world_camera: NDArray, stamp_s: float) -> None:
        """Fold one depth frame (H x W metres, 0 = no return, optical frame) into the map.

        Raises ValueError for a malformed frame (the map is then unchanged).
        """
        if not np.isfinite(stamp_s):
            raise ValueError(f"stamp_s must be finite, got {stamp_s!r}")
        start = time.perf_counter()
        cloud = depth_to_cloud(frame_depth, fx, fy, cx, cy, T_world_camera, self.config)
        mid = time.perf_counter()
        self.voxel_map.integrate(cloud)
        end = time.perf_counter()
        self._cloud_ms.append((mid - start) * 1e3)
        self._voxel_ms.append((end - mid) * 1e3)
        self._last_stamp_s = float(stamp_s)
        self._last_camera_m = np.array(cloud.origin_world_m, dtype=np.float64)

    def grid(self) -> GridMapData:
        """The current 2.5D grid, stamped with the newest frame's stamp (0 before any frame)."""
        start = time.perf_counter()
        grid = build_grid(self.voxel_map, 0.0 if self._last_stamp_s is None else self._last_stamp_s)
        self._grid_ms.append((time.perf_counter() - start) * 1e3)
        return grid

    @property
    def last_camera_m(self) -> NDArray[np.float64] | None:
        """World position of the camera in the newest integrated frame (None before any)."""
        return None if self._last_camera_m is None else self._last_camera_m.copy()

    def voxels(self, max_count: int) -> OccupiedVoxels:
        """The at most `max_count` occupied non-ground voxels nearest the newest camera position.

        Raises ValueError before the first frame."""
        if self._last_camera_m is None:
            raise ValueError("no frame integrated yet")
        return nearest_occupied_voxels(self.voxel_map, self._last_camera_m, max_count)

    def timing(self) -> MapperTiming:
        cloud = np.asarray(self._cloud_ms)
        voxel = np.asarray(self._voxel_ms)
        total = cloud + voxel
        grid = np.asarray(self._grid_ms)

        def pct(values: NDArray, q: float) -> float:
            return float(np.percentile(values, q)) if values.size else float("nan")

        return MapperTiming(
            frames=self.frames, grids=int(grid.size),
            integrate_p50_ms=pct(total, 50), integrate_p99_ms=pct(total, 99),
            integrate_max_ms=float(total.max()) if total.size else float("nan"),
            cloud_p50_ms=pct(cloud, 50), voxel_p50_ms=pct(voxel, 50),
            grid_last_ms=float(grid[-1]) if grid.size else float("nan"),
            grid_max_ms=float(grid.max()) if grid.size else float("nan"))
