"""The perception host node: depth frames in, the 2.5D admissible-height grid out.

Inputs: ``sensors/depth`` (latest value; when integration is slower than the camera, older frames
are skipped, never queued). Outputs:

- ``map/grid`` at ``map_rate_hz`` (5 Hz), stamped with the newest integrated frame
  (``depth_stamp_s``) so the planner can report the latency from a depth frame to the command that
  used it;
- ``map/voxels`` at ``voxel_rate_hz`` (0.5 Hz; 0 = off) for the viewers: the occupied non-ground
  voxels of the voxel map, at most ``voxel_max_count`` (8192, 6 bytes each on the wire) nearest the
  newest camera position (``voxel_export.py``).

Nothing is published before the first frame. Malformed frames are dropped and counted; a frame the
mapper refuses is counted too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

import messages as m
from runtime.node import Context, Node
from perception_host.config import PerceptionConfig
from perception_host.mapper import Mapper
from perception_host.voxel_export import OccupiedVoxels, check_int16_shape
from runtime.config import from_dict_strict


@dataclass(frozen=True)
class PerceptionHostParams:
    map_rate_hz: float = 5.0  # map/grid; a grid build costs 15-35 ms at 0.1 m cells, 20 m map
    voxel_rate_hz: float = 0.5  # map/voxels; 0 = not published
    voxel_max_count: int = 8192  # cap of map/voxels: the voxels nearest the camera
    mapper: dict = field(default_factory=dict)  # PerceptionConfig fields

    def __post_init__(self) -> None:
        if not (math.isfinite(self.map_rate_hz) and 0 < self.map_rate_hz <= 30):
            raise ValueError(f"map_rate_hz must be in (0, 30], got {self.map_rate_hz!r}")
        if not (math.isfinite(self.voxel_rate_hz) and 0 <= self.voxel_rate_hz <= 5):
            raise ValueError(f"voxel_rate_hz must be in [0, 5] (0 = off), got {self.voxel_rate_hz!r}")
        count = self.voxel_max_count
        if isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= m.MAX_VOXELS:
            raise ValueError(f"voxel_max_count must be an integer in [1, {m.MAX_VOXELS}], got {count!r}")

    @staticmethod
    def from_dict(raw: dict) -> "PerceptionHostParams":
        return from_dict_strict(PerceptionHostParams, raw, "perception_host params")


def grid_message(grid) -> m.MapGrid:
    return m.MapGrid(origin_xy_m=np.asarray(grid.origin_xy_m, dtype=np.float64),
                     resolution_m=float(grid.resolution_m),
                     admissible_height_m=np.ascontiguousarray(grid.admissible_height_m, dtype=np.float32),
                     cell_class=np.ascontiguousarray(grid.cell_class, dtype=np.uint8),
                     depth_stamp_s=None)


def voxels_message(voxels: OccupiedVoxels, depth_stamp_s: float | None) -> m.MapVoxels:
    return m.MapVoxels(origin_m=np.asarray(voxels.origin_m, dtype=np.float64),
                       voxel_size_m=float(voxels.voxel_size_m),
                       index_xyz=np.ascontiguousarray(voxels.index_xyz, dtype=np.int16),
                       nearest_to_m=np.asarray(voxels.nearest_to_m, dtype=np.float64),
                       occupied_count=voxels.occupied_count, depth_stamp_s=depth_stamp_s)


class PerceptionNode(Node):
    host = "perception_host"
    live_params = frozenset({"voxel_max_count"})  # read by every map/voxels tick
    param_sections = {"mapper": PerceptionConfig}

    def __init__(self, params: PerceptionHostParams = PerceptionHostParams()) -> None:
        self.params = params
        self.mapper = Mapper(PerceptionConfig.from_dict(params.mapper))
        check_int16_shape(self.mapper.voxel_map)
        self.rejected_frames = 0

    def setup(self, ctx: Context) -> None:
        self.ctx = ctx
        self.pub_grid = ctx.publisher("map/grid")
        ctx.subscribe("sensors/depth", self._on_depth)
        ctx.periodic("map", self.params.map_rate_hz, self._publish_map)
        if self.params.voxel_rate_hz > 0:
            self.pub_voxels = ctx.publisher("map/voxels")
            ctx.periodic("voxels", self.params.voxel_rate_hz, self._publish_voxels)

    def _on_depth(self, frame: m.DepthFrame, head: m.Header) -> None:
        try:
            self.mapper.integrate(frame.depth_m, frame.fx_px, frame.fy_px, frame.cx_px, frame.cy_px,
                                  frame.T_world_camera, head.stamp_s)
        except ValueError as exc:
            self.rejected_frames += 1
            self.ctx.stats.count("rejected_frames")
            self.ctx._log_limited("frame", "depth frame refused by the mapper: %s", exc)

    def _publish_map(self, now_s: float) -> None:
        if self.mapper.frames == 0:
            return  # nothing observed yet: publish nothing rather than an empty world
        grid = self.mapper.grid()
        msg = grid_message(grid)
        self.pub_grid.put(m.MapGrid(msg.origin_xy_m, msg.resolution_m, msg.admissible_height_m,
                                    msg.cell_class, depth_stamp_s=self.mapper.last_stamp_s))

    def _publish_voxels(self, now_s: float) -> None:
        if self.mapper.frames == 0:
            return
        voxels = self.mapper.voxels(self.params.voxel_max_count)
        self.pub_voxels.put(voxels_message(voxels, self.mapper.last_stamp_s))
