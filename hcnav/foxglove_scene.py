"""The Foxglove scene of hcnav: wire messages in, Foxglove well-known messages out.

Used by the live view (``hcnav.live_view``, logging to a WebSocket server) and by scene export
(logging to an MCAP file). Channels:

| Foxglove topic | schema | from |
|---|---|---|
| ``/map/class`` | foxglove.Grid (RGBA) | ``map/grid`` cell classes (``view_state.CLASS_RGBA``) |
| ``/map/admissible_height`` | foxglove.Grid (RGBA) | ``map/grid`` admissible height; +inf transparent |
| ``/scene/map`` | foxglove.SceneUpdate | obstacle cells as columns of ``OBSTACLE_DRAW_HEIGHT_M`` (the grid carries no obstacle height), height-constrained cells as slabs at their admissible height (the ceiling) |
| ``/scene/voxels`` | foxglove.SceneUpdate | ``map/voxels``: one cube per occupied voxel (edge ``voxel_size_m``), coloured by the z of its centre (``view_state.voxel_rgba``) |
| ``/scene/robot`` | foxglove.SceneUpdate | pelvis box and heading arrow from ``state/odom``, trail |
| ``/scene/plans`` | foxglove.SceneUpdate | global path, local goal, goal; local plan (CoM nodes, footholds); reactive plan; ``h_min_m`` of the local plan drawn at its height over the plan |
| ``/tf`` | foxglove.FrameTransform | world -> pelvis (odometry), world -> camera (``T_world_camera``) |
| ``/camera/depth`` | foxglove.RawImage 32FC1 | ``sensors/depth`` |
| ``/plot/speed_height`` | JSON | planned vs actual speed and height, ``h_min_m`` (``view_state``) |
| ``<zenoh key>`` | JSON + JSON Schema | every hcnav message, as recorded (``hcnav.mcap_schema``) |

The voxels are those the perception host sends: occupied, not ground, at most its cap (8192 by
default) nearest the camera, every 2 s. A full update of 8192 cubes is about 0.75 MB.
"""

from __future__ import annotations

from typing import Any

import foxglove
import numpy as np
from foxglove import channels as fc
from foxglove import messages as fm

import messages as m
from hcnav.mcap_schema import json_schema, message_json
from hcnav.view_state import ViewState, class_rgba, height_rgba, rotation_wxyz, voxel_rgba
from messages import yaw_of

WORLD = "world"
OBSTACLE_DRAW_HEIGHT_M = 1.0  # display only: the 2.5D grid says a cell is blocked, not how tall
CEILING_SLAB_M = 0.03
MAX_CELL_PRIMITIVES = 20000
SCENE_MIN_PERIOD_S = 0.05  # robot and plan scene at most 20 Hz
PLOT_SCHEMA = {"title": "hcnav.view.SpeedHeight", "type": "object", "properties": {
    name: {"type": "number"} for name in ("t_s", *ViewState.SERIES)}}


def _color(rgba: tuple[float, float, float, float]) -> fm.Color:
    return fm.Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])


def _vec3(xyz: Any) -> fm.Vector3:
    return fm.Vector3(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))


def _quat(wxyz: Any) -> fm.Quaternion:
    return fm.Quaternion(w=float(wxyz[0]), x=float(wxyz[1]), y=float(wxyz[2]), z=float(wxyz[3]))


def _pose(xyz: Any = (0.0, 0.0, 0.0), wxyz: Any = (1.0, 0.0, 0.0, 0.0)) -> fm.Pose:
    return fm.Pose(position=_vec3(xyz), orientation=_quat(wxyz))


def _line(points: np.ndarray, rgba: tuple, thickness_px: float = 3.0) -> fm.LinePrimitive:
    return fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineStrip, pose=_pose(), thickness=thickness_px,
                            scale_invariant=True, color=_color(rgba),
                            points=[fm.Point3(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in points])


def _stamp(t_s: float) -> fm.Timestamp:
    return fm.Timestamp.from_epoch_secs(max(0.0, t_s))


def _rgba_grid(rgba: np.ndarray, grid: m.MapGrid, t_s: float, z_m: float) -> fm.Grid:
    rows, cols = rgba.shape[:2]
    u8 = fm.PackedElementFieldNumericType.Uint8
    fields = [fm.PackedElementField(name=n, offset=i, type=u8) for i, n in enumerate(("red", "green", "blue", "alpha"))]
    return fm.Grid(timestamp=_stamp(t_s), frame_id=WORLD,
                   pose=_pose((grid.origin_xy_m[0], grid.origin_xy_m[1], z_m)), column_count=cols,
                   cell_size=fm.Vector2(x=grid.resolution_m, y=grid.resolution_m),
                   row_stride=4 * cols, cell_stride=4, fields=fields,
                   data=np.ascontiguousarray(rgba, dtype=np.uint8).tobytes())


class FoxgloveScene:
    """Turns hcnav messages into Foxglove channels; log to a server or an MCAP via ``context``."""

    def __init__(self, context: foxglove.Context | None = None, robot: str = "cassie") -> None:
        kw = {} if context is None else {"context": context}
        self.state = ViewState()
        self._ctx_kw = kw
        self.map_class = fc.GridChannel("/map/class", **kw)
        self.map_height = fc.GridChannel("/map/admissible_height", **kw)
        self.scene_map = fc.SceneUpdateChannel("/scene/map", **kw)
        self.scene_voxels = fc.SceneUpdateChannel("/scene/voxels", **kw)
        self.scene_robot = fc.SceneUpdateChannel("/scene/robot", **kw)
        self.scene_plans = fc.SceneUpdateChannel("/scene/plans", **kw)
        self.tf = fc.FrameTransformChannel("/tf", **kw)
        self.depth = fc.RawImageChannel("/camera/depth", **kw)
        self.plot = foxglove.Channel("/plot/speed_height", schema=PLOT_SCHEMA, **kw)
        self._raw: dict[str, foxglove.Channel] = {}
        self._last_scene_s: dict[str, float] = {}
        for topic in m.TOPICS.values():  # up front, so clients see every topic from the start
            if "{host}" not in topic.key_template:  # per-host keys (health) appear as hosts do
                self._raw_channel(topic.key(robot), topic.message)

    def on_message(self, topic_name: str, key: str, env: m.Envelope, log_time_ns: int | None = None) -> None:
        msg, t_s = env.body, env.header.stamp_s
        self.state.update(topic_name, msg, env.header)
        lt = {"log_time": log_time_ns} if log_time_ns is not None else {}
        self._raw_channel(key, type(msg)).log(message_json(env), **lt)
        if topic_name == "map/grid":
            self.map_class.log(_rgba_grid(class_rgba(msg.cell_class), msg, t_s, 0.0), **lt)
            self.map_height.log(_rgba_grid(height_rgba(msg.admissible_height_m), msg, t_s, 0.005), **lt)
            self.scene_map.log(self._map_scene(msg, t_s), **lt)
        elif topic_name == "map/voxels":
            self.scene_voxels.log(self._voxel_scene(msg, t_s), **lt)
        elif topic_name == "state/odom":
            self.tf.log(fm.FrameTransform(timestamp=_stamp(t_s), parent_frame_id=WORLD, child_frame_id="pelvis",
                                          translation=_vec3(msg.position_m),
                                          rotation=_quat(msg.orientation_wxyz)), **lt)
            if self._due("robot", t_s):
                self.scene_robot.log(self._robot_scene(msg, t_s), **lt)
        elif topic_name == "sensors/depth":
            self._log_depth(msg, t_s, lt)
        elif topic_name in ("nav/global_path", "nav/local_plan", "nav/reactive_plan"):
            self.scene_plans.log(self._plans_scene(t_s), **lt)
        if topic_name in ("control/cmd", "state/robot", "nav/local_plan"):
            row = {"t_s": t_s}
            for name, series in self.state.series.items():
                if series.values:
                    row[name] = series.values[-1]
            self.plot.log(row, **lt)

    def _due(self, what: str, t_s: float) -> bool:
        last = self._last_scene_s.get(what)
        if last is not None and 0.0 <= t_s - last < SCENE_MIN_PERIOD_S:
            return False
        self._last_scene_s[what] = t_s
        return True

    def _raw_channel(self, key: str, cls: type) -> foxglove.Channel:
        if key not in self._raw:
            self._raw[key] = foxglove.Channel(key, schema=json_schema(cls), **self._ctx_kw)
        return self._raw[key]

    def _log_depth(self, frame: m.DepthFrame, t_s: float, lt: dict) -> None:
        h, w = frame.depth_m.shape
        self.depth.log(fm.RawImage(timestamp=_stamp(t_s), frame_id="camera", width=w, height=h, encoding="32FC1",
                                   step=4 * w, data=np.ascontiguousarray(frame.depth_m).tobytes()), **lt)
        T = frame.T_world_camera
        self.tf.log(fm.FrameTransform(timestamp=_stamp(t_s), parent_frame_id=WORLD, child_frame_id="camera",
                                      translation=_vec3(T[:3, 3]), rotation=_quat(rotation_wxyz(T[:3, :3]))),
                      **lt)

    def _map_scene(self, grid: m.MapGrid, t_s: float) -> fm.SceneUpdate:
        res = grid.resolution_m
        obstacles = self.state.grid_cells(m.CellClass.OBSTACLE)[:MAX_CELL_PRIMITIVES]
        cubes = [fm.CubePrimitive(pose=_pose((x, y, OBSTACLE_DRAW_HEIGHT_M / 2)),
                                  size=fm.Vector3(x=res, y=res, z=OBSTACLE_DRAW_HEIGHT_M),
                                  color=_color((0.82, 0.16, 0.16, 0.8))) for x, y in obstacles]
        rows, cols = np.nonzero((grid.cell_class == m.CellClass.HEIGHT_CONSTRAINED)
                                & np.isfinite(grid.admissible_height_m))
        slabs = []
        for r, c in list(zip(rows, cols))[:MAX_CELL_PRIMITIVES]:
            x = grid.origin_xy_m[0] + (c + 0.5) * res
            y = grid.origin_xy_m[1] + (r + 0.5) * res
            z = float(grid.admissible_height_m[r, c]) + CEILING_SLAB_M / 2
            slabs.append(fm.CubePrimitive(pose=_pose((x, y, z)), size=fm.Vector3(x=res, y=res, z=CEILING_SLAB_M),
                                          color=_color((0.96, 0.67, 0.16, 0.45))))
        return fm.SceneUpdate(entities=[
            fm.SceneEntity(timestamp=_stamp(t_s), frame_id=WORLD, id="obstacles", cubes=cubes),
            fm.SceneEntity(timestamp=_stamp(t_s), frame_id=WORLD, id="ceiling", cubes=slabs)])

    def _voxel_scene(self, voxels: m.MapVoxels, t_s: float) -> fm.SceneUpdate:
        centres = voxels.centres_m()
        rgba = voxel_rgba(centres[:, 2]) / 255.0
        edge = fm.Vector3(x=voxels.voxel_size_m, y=voxels.voxel_size_m, z=voxels.voxel_size_m)
        cubes = [fm.CubePrimitive(pose=_pose(c), size=edge, color=_color(col)) for c, col in zip(centres, rgba)]
        return fm.SceneUpdate(entities=[fm.SceneEntity(timestamp=_stamp(t_s), frame_id=WORLD, id="voxels",
                                                       cubes=cubes)])

    def _robot_scene(self, odom: m.Odometry, t_s: float) -> fm.SceneUpdate:
        yaw = yaw_of(odom.orientation_wxyz)
        heading = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
        body = fm.CubePrimitive(pose=_pose(odom.position_m, odom.orientation_wxyz),
                                size=fm.Vector3(x=0.25, y=0.35, z=0.2), color=_color((0.2, 0.4, 0.9, 0.9)))
        arrow = fm.ArrowPrimitive(pose=_pose(odom.position_m, heading), shaft_length=0.35, shaft_diameter=0.04,
                                  head_length=0.12, head_diameter=0.09, color=_color((0.1, 0.2, 0.7, 1.0)))
        trail = self.state.trail()
        lines = [_line(trail, (0.2, 0.4, 0.9, 0.8), 2.0)] if len(trail) >= 2 else []
        return fm.SceneUpdate(entities=[fm.SceneEntity(timestamp=_stamp(t_s), frame_id=WORLD, id="robot",
                                                       cubes=[body], arrows=[arrow], lines=lines)])

    def _plans_scene(self, t_s: float) -> fm.SceneUpdate:
        entities = []
        stamp = _stamp(t_s)
        path = self.state.latest.get("nav/global_path")
        if path is not None:
            pts = np.column_stack([path.waypoints_xy_m, np.full(len(path.waypoints_xy_m), 0.05)])
            spheres = [fm.SpherePrimitive(pose=_pose((*xy, 0.05)), size=fm.Vector3(x=0.15, y=0.15, z=0.15),
                                          color=_color(rgba))
                       for xy, rgba in ((path.local_goal_xy_m, (0.9, 0.8, 0.1, 1.0)),
                                        (path.goal_xy_m, (0.1, 0.8, 0.2, 1.0)))]
            entities.append(fm.SceneEntity(timestamp=stamp, frame_id=WORLD, id="global_path",
                                           lines=[_line(pts, (0.1, 0.7, 0.2, 1.0))] if len(pts) >= 2 else [],
                                           spheres=spheres))
        local = self.state.latest.get("nav/local_plan")
        if local is not None:
            com = local.states[:, :3]
            feet = [fm.SpherePrimitive(pose=_pose((*xy, 0.0)), size=fm.Vector3(x=0.06, y=0.06, z=0.02),
                                       color=_color((0.5, 0.2, 0.7, 1.0))) for xy in local.footholds_xy_m]
            ceiling = np.column_stack([com[:, :2], np.full(len(com), local.h_min_m)])
            label = fm.TextPrimitive(pose=_pose(ceiling[-1] if len(ceiling) else (0, 0, local.h_min_m)),
                                     billboard=True, font_size=14.0, scale_invariant=True,
                                     color=_color((0.8, 0.1, 0.6, 1.0)), text=f"h_min {local.h_min_m:.2f} m")
            lines = [_line(com, (0.5, 0.2, 0.7, 1.0)), _line(ceiling, (0.8, 0.1, 0.6, 0.7), 1.5)] if len(com) >= 2 else []
            entities.append(fm.SceneEntity(timestamp=stamp, frame_id=WORLD, id="local_plan", lines=lines,
                                           spheres=feet, texts=[label]))
        reactive = self.state.latest.get("nav/reactive_plan")
        if reactive is not None and len(reactive.states) >= 2:
            entities.append(fm.SceneEntity(timestamp=stamp, frame_id=WORLD, id="reactive_plan",
                                           lines=[_line(reactive.states[:, :3], (0.1, 0.8, 0.9, 1.0), 4.0)]))
        return fm.SceneUpdate(entities=entities)
