"""What the viewers show, as plain state built from wire messages (no viewer imported here).

``ViewState.update(topic_name, msg, header)`` keeps the newest map, pose, plans and command, a
bounded trail of robot positions and time series of planned vs actual speed and height. The live
Foxglove view (``hcnav.live_view``) and the PNG snapshot (``hcnav.view_snapshot``) both draw from it.

Everything here comes from the wire: the 2.5D grid (``map/grid``) and the occupied voxels the
perception host publishes (``map/voxels``, capped to those nearest the camera).

| series | planned (from) | actual (from) |
|---|---|---|
| speed_mps | ``|[vx, vy]|`` of ``control/cmd`` | ``|vel_heading_mps|`` of ``state/robot`` |
| height_m | ``qz_m`` of ``control/cmd`` | ``walking_height_m`` of ``state/robot`` |
| h_min_m | ``LocalPlan.h_min_m``, the ceiling constraint of the local plan | |

Colours: cell classes (``messages.CellClass``) use ``CLASS_RGBA``; admissible height h maps linearly
from ``HEIGHT_LO_M`` (red, too low to pass crouched) to ``HEIGHT_HI_M`` (blue, free standing) and
+inf ("nothing overhead") is transparent. Voxels are coloured by the world z of their centre, from
``VOXEL_Z_LO_M`` (dark purple) through ``VOXEL_STOPS_RGB`` to ``VOXEL_Z_HI_M`` (yellow), clipped.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import messages as m

CLASS_RGBA = np.array([
    [128, 128, 128, 60],   # UNEXPLORED: faint grey
    [120, 200, 120, 160],  # FREE: green
    [245, 170, 40, 200],   # HEIGHT_CONSTRAINED: orange
    [210, 40, 40, 230],    # OBSTACLE: red
], dtype=np.uint8)
HEIGHT_LO_M = 0.3
HEIGHT_HI_M = 1.5
HEIGHT_STOPS_RGB = np.array([[215, 48, 39], [252, 141, 89], [254, 224, 144], [145, 191, 219], [69, 117, 180]],
                         dtype=np.float64)
VOXEL_Z_LO_M = 0.0
VOXEL_Z_HI_M = 2.0
VOXEL_STOPS_RGB = np.array([[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]],
                           dtype=np.float64)  # viridis at 0, 1/4, ..., 1
TRAIL_MIN_STEP_M = 0.02


def class_rgba(cell_class: np.ndarray) -> np.ndarray:
    """(H, W, 4) uint8 colours of a cell-class grid; unknown class values draw as UNEXPLORED."""
    classes = np.asarray(cell_class)
    safe = np.where(classes < len(CLASS_RGBA), classes, 0)
    return CLASS_RGBA[safe]


def height_rgba(admissible_height_m: np.ndarray, lo_m: float = HEIGHT_LO_M,
                hi_m: float = HEIGHT_HI_M) -> np.ndarray:
    """(H, W, 4) uint8 colours of admissible heights; +inf (nothing overhead) is transparent."""
    if not hi_m > lo_m:
        raise ValueError(f"height colour range [{lo_m}, {hi_m}] is empty")
    h = np.asarray(admissible_height_m, dtype=np.float64)
    finite = np.isfinite(h)
    rgb = _ramp_rgb(np.where(finite, h, hi_m), lo_m, hi_m, HEIGHT_STOPS_RGB)
    alpha = np.where(finite, 210, 0)[..., None]
    return np.concatenate([rgb, alpha], axis=-1).round().astype(np.uint8)


def voxel_rgba(z_m: np.ndarray, lo_m: float = VOXEL_Z_LO_M, hi_m: float = VOXEL_Z_HI_M,
               alpha: int = 230) -> np.ndarray:
    """(..., 4) uint8 colours of voxel centre heights (world z), ``VOXEL_STOPS_RGB`` clipped to the range."""
    if not hi_m > lo_m:
        raise ValueError(f"voxel colour range [{lo_m}, {hi_m}] is empty")
    rgb = _ramp_rgb(np.asarray(z_m, dtype=np.float64), lo_m, hi_m, VOXEL_STOPS_RGB)
    return np.concatenate([rgb, np.full(rgb.shape[:-1] + (1,), alpha)], axis=-1).round().astype(np.uint8)


def _ramp_rgb(value: np.ndarray, lo: float, hi: float, stops_rgb: np.ndarray) -> np.ndarray:
    """(..., 3) float RGB: ``value`` clipped to [lo, hi], linear between equally spaced stops."""
    pos = np.clip((value - lo) / (hi - lo), 0.0, 1.0) * (len(stops_rgb) - 1)
    i = np.minimum(pos.astype(int), len(stops_rgb) - 2)
    frac = (pos - i)[..., None]
    return stops_rgb[i] * (1.0 - frac) + stops_rgb[i + 1] * frac


def rotation_wxyz(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method, w >= 0)."""
    tr = float(np.trace(R))
    if tr > 0.0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(max(1.0 + R[i, i] - R[j, j] - R[k, k], 1e-12))
        q = [0.0, 0.0, 0.0, 0.0]
        q[0] = (R[k, j] - R[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + k] = (R[k, i] + R[i, k]) / s
    q = np.array(q, dtype=float)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


@dataclass
class Series:
    """A bounded time series: (t_s, value) pairs."""

    maxlen: int = 6000
    t_s: deque = field(init=False)
    values: deque = field(init=False)

    def __post_init__(self) -> None:
        self.t_s = deque(maxlen=self.maxlen)
        self.values = deque(maxlen=self.maxlen)

    def add(self, t_s: float, value: float) -> None:
        self.t_s.append(t_s)
        self.values.append(value)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array(self.t_s, dtype=float), np.array(self.values, dtype=float)


class ViewState:
    """The newest of everything the viewers draw, plus trail and plot series."""

    SERIES = ("planned_speed_mps", "actual_speed_mps", "planned_height_m", "actual_height_m", "h_min_m")

    def __init__(self, trail_len: int = 5000, series_len: int = 6000, events_len: int = 20) -> None:
        self.latest: dict[str, Any] = {}  # topic name -> newest message
        self.stamps: dict[str, float] = {}  # topic name -> header stamp of that message
        self.trail_xyz: deque = deque(maxlen=trail_len)
        self.series = {name: Series(series_len) for name in self.SERIES}
        self.events: deque = deque(maxlen=events_len)
        self.now_s: float | None = None

    def update(self, topic_name: str, msg: Any, header: m.Header) -> None:
        stamp = header.stamp_s
        self.latest[topic_name] = msg
        self.stamps[topic_name] = stamp
        self.now_s = stamp if self.now_s is None else max(self.now_s, stamp)
        if topic_name == "state/odom":
            pos = np.array(msg.position_m, dtype=float)
            if not self.trail_xyz or np.linalg.norm(pos - self.trail_xyz[-1]) >= TRAIL_MIN_STEP_M:
                self.trail_xyz.append(pos)
        elif topic_name == "control/cmd":
            self.series["planned_speed_mps"].add(stamp, float(np.hypot(msg.vx_mps, msg.vy_mps)))
            self.series["planned_height_m"].add(stamp, msg.qz_m)
        elif topic_name == "state/robot":
            self.series["actual_speed_mps"].add(stamp, float(np.linalg.norm(msg.vel_heading_mps)))
            self.series["actual_height_m"].add(stamp, msg.walking_height_m)
        elif topic_name == "nav/local_plan":
            self.series["h_min_m"].add(stamp, msg.h_min_m)
        elif topic_name == "events":
            self.events.append((stamp, msg.kind.value, msg.severity.value, msg.detail))

    def trail(self) -> np.ndarray:
        """(N, 3) positions of the robot so far (empty (0, 3) before any odometry)."""
        return np.array(self.trail_xyz, dtype=float).reshape(-1, 3)

    def grid_cells(self, cell_class: int) -> np.ndarray:
        """(N, 2) world xy centres of the newest grid's cells of ``cell_class``."""
        grid = self.latest.get("map/grid")
        if grid is None:
            return np.zeros((0, 2))
        rows, cols = np.nonzero(grid.cell_class == cell_class)
        res = grid.resolution_m
        return np.column_stack([grid.origin_xy_m[0] + (cols + 0.5) * res,
                                grid.origin_xy_m[1] + (rows + 0.5) * res])
