"""The perception host node: depth frames in, the 2.5D admissible-height grid out.

Inputs: ``sensors/depth`` (latest value; when integration is slower than the camera, older frames
are skipped, never queued). Output: ``map/grid`` at 1 Hz, stamped with the newest integrated frame
(``depth_stamp_s``) so the planner can report the latency from a depth frame to the command that
used it. Malformed frames are dropped and counted; a frame the mapper refuses is counted too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

import messages as m
from hcnav.node import Context, Node
from perception_host.config import PerceptionConfig
from perception_host.mapper import Mapper
from hcnav.config import from_dict_strict


@dataclass(frozen=True)
class PerceptionHostParams:
    map_rate_hz: float = 1.0
    mapper: dict = field(default_factory=dict)  # PerceptionConfig fields

    def __post_init__(self) -> None:
        if not (math.isfinite(self.map_rate_hz) and 0 < self.map_rate_hz <= 30):
            raise ValueError(f"map_rate_hz must be in (0, 30], got {self.map_rate_hz!r}")

    @staticmethod
    def from_dict(raw: dict) -> "PerceptionHostParams":
        return from_dict_strict(PerceptionHostParams, raw, "perception_host params")


def grid_message(grid) -> m.MapGrid:
    return m.MapGrid(origin_xy_m=np.asarray(grid.origin_xy_m, dtype=np.float64),
                     resolution_m=float(grid.resolution_m),
                     admissible_height_m=np.ascontiguousarray(grid.admissible_height_m, dtype=np.float32),
                     cell_class=np.ascontiguousarray(grid.cell_class, dtype=np.uint8),
                     depth_stamp_s=None)


class PerceptionNode(Node):
    host = "perception_host"

    def __init__(self, params: PerceptionHostParams = PerceptionHostParams()) -> None:
        self.params = params
        self.mapper = Mapper(PerceptionConfig.from_dict(params.mapper))
        self.rejected_frames = 0

    def setup(self, ctx: Context) -> None:
        self.ctx = ctx
        self.pub_grid = ctx.publisher("map/grid")
        ctx.subscribe("sensors/depth", self._on_depth)
        ctx.periodic("map", self.params.map_rate_hz, self._publish_map)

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
