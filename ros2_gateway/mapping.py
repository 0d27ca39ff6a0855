"""hcnav wire messages -> ROS 2 messages (as CDR-ready dicts), and ROS 2 goals -> ``nav/goal``.

The mapping is :data:`ROUTES`: each hcnav topic gives one or more ROS 2 topics (``docs/ros2.md``
prints it as a table, and a test holds the two equal). Names are relative, resolved against the
gateway's namespace; frames come from :class:`Frames`. ROS 2 goals arrive on :data:`GOAL_TOPIC`.

Conventions: stamps are the hcnav header stamp (UNIX time, or simulation time under the sim clock,
then ``clock`` carries it); quaternions are (x, y, z, w) on the ROS side, (w, x, y, z) in hcnav.
Odometry's twist is in the child (base) frame as nav_msgs requires: the world-frame linear velocity
is rotated by the inverse of the pelvis orientation; covariances are zero (not estimated).
OccupancyGrid data: free 0, height-constrained 50, obstacle 100, unexplored -1; cell (0, 0) at the
grid origin, rows along y, as in hcnav. GridMap (grid_map's index order: cell (0, 0) at the corner of
largest x and y, layers stored column-major, ``column_index``/``row_index`` layout labels) has the
layers ``admissible_height`` (metres above the local ground, +inf where nothing is overhead) and
``cell_class`` (0-3 as ``messages.CellClass``; the basic layer, so every cell is valid).
The walking command c = [vx, vy, qz, yaw_rate] (heading frame) is split into a TwistStamped
(linear x, y and angular z; linear z and angular x, y are 0) and a PointStamped at (0, 0, qz): the
commanded pelvis height above the ground, both with the same stamp.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

import messages as m

INT32_MAX = 2**31 - 1
OCCUPANCY = np.array([-1, 0, 50, 100], dtype=np.int8)  # indexed by messages.CellClass
GRID_MAP_LAYERS = ("admissible_height", "cell_class")


class MappingError(ValueError):
    """An hcnav message cannot be expressed in its ROS 2 type (e.g. a stamp beyond int32 seconds)."""


class GoalRejected(ValueError):
    """A ROS 2 goal that cannot become an hcnav goal; the message says why."""


@dataclass(frozen=True)
class Frames:
    world: str = "odom"  # hcnav's world frame: z up, origin at the start (REP 105's odom)
    base: str = "base_link"  # the pelvis
    heading: str = "base_footprint"  # x forward, y left, rotated by the pelvis yaw only
    camera: str = "camera_depth_optical_frame"  # the depth camera's optical frame

    def __post_init__(self) -> None:
        for name in ("world", "base", "heading", "camera"):
            value = getattr(self, name)
            if not isinstance(value, str) or not value or value.startswith("/") or " " in value:
                raise ValueError(f"frame {name}: {value!r} is not a tf frame id")


@dataclass(frozen=True)
class Route:
    source: str  # hcnav topic
    topic: str  # ROS 2 topic, relative to the gateway's namespace
    type_name: str
    frame: str  # for the docs: which Frames entries the message uses


ROUTES: tuple[Route, ...] = (
    Route("state/odom", "odom", "nav_msgs/msg/Odometry", "world -> base"),
    Route("state/odom", "tf", "tf2_msgs/msg/TFMessage", "world -> base"),
    Route("sensors/depth", "depth/image", "sensor_msgs/msg/Image", "camera"),
    Route("sensors/depth", "depth/camera_info", "sensor_msgs/msg/CameraInfo", "camera"),
    Route("sensors/depth", "tf", "tf2_msgs/msg/TFMessage", "world -> camera"),
    Route("map/grid", "map", "nav_msgs/msg/OccupancyGrid", "world"),
    Route("map/grid", "grid_map", "grid_map_msgs/msg/GridMap", "world"),
    Route("nav/global_path", "plan", "nav_msgs/msg/Path", "world"),
    Route("nav/local_plan", "local_plan", "nav_msgs/msg/Path", "world"),
    Route("control/cmd", "walking_cmd", "geometry_msgs/msg/TwistStamped", "heading"),
    Route("control/cmd", "walking_height", "geometry_msgs/msg/PointStamped", "heading"),
    Route("clock", "clock", "rosgraph_msgs/msg/Clock", "-"),
)
GOAL_TOPIC = "goal_pose"
GOAL_TYPE = "geometry_msgs/msg/PoseStamped"
SOURCES = tuple(dict.fromkeys(r.source for r in ROUTES))


def ros_topics() -> dict[str, str]:
    """ROS 2 topic -> type of everything the gateway publishes (one type per topic)."""
    out: dict[str, str] = {}
    for route in ROUTES:
        if out.setdefault(route.topic, route.type_name) != route.type_name:
            raise ValueError(f"ROS 2 topic {route.topic} mapped to two types")
    return out


# --- small builders --------------------------------------------------------------------------
def ros_time(t_s: float) -> dict:
    """builtin_interfaces/Time of ``t_s`` seconds (nanoseconds rounded)."""
    if not math.isfinite(t_s):
        raise MappingError(f"stamp {t_s} is not finite")
    sec = math.floor(t_s)
    nanosec = round((t_s - sec) * 1e9)  # t_s - sec is exact in float64; t_s * 1e9 is not
    if nanosec == 1_000_000_000:
        sec, nanosec = sec + 1, 0
    if not -(2**31) <= sec <= INT32_MAX:
        raise MappingError(f"stamp {t_s} s does not fit builtin_interfaces/Time (int32 seconds)")
    return {"sec": int(sec), "nanosec": int(nanosec)}


def time_s(stamp: dict) -> float:
    return stamp["sec"] + stamp["nanosec"] * 1e-9


def header(stamp_s: float, frame: str) -> dict:
    return {"stamp": ros_time(stamp_s), "frame_id": frame}


def xyz(v: Any) -> dict:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def quat_xyzw(wxyz: Any) -> dict:
    return {"x": float(wxyz[1]), "y": float(wxyz[2]), "z": float(wxyz[3]), "w": float(wxyz[0])}


def yaw_quat(yaw_rad: float) -> np.ndarray:
    """(w, x, y, z) of a rotation by ``yaw_rad`` about z."""
    return np.array([math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2)])


def quat_matrix(wxyz: np.ndarray) -> np.ndarray:
    w, x, y, z = np.asarray(wxyz, dtype=float) / np.linalg.norm(wxyz)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def matrix_quat(rot: np.ndarray) -> np.ndarray:
    """(w, x, y, z), w >= 0, of a rotation matrix (the nearest rotation's, for a slightly
    non-orthonormal one)."""
    u, _, vt = np.linalg.svd(np.asarray(rot, dtype=float))
    r = u @ vt
    k = np.array([  # Bar-Itzhack: the eigenvector of the largest eigenvalue is the quaternion
        [r[0, 0] - r[1, 1] - r[2, 2], r[1, 0] + r[0, 1], r[2, 0] + r[0, 2], r[2, 1] - r[1, 2]],
        [r[1, 0] + r[0, 1], r[1, 1] - r[0, 0] - r[2, 2], r[2, 1] + r[1, 2], r[0, 2] - r[2, 0]],
        [r[2, 0] + r[0, 2], r[2, 1] + r[1, 2], r[2, 2] - r[0, 0] - r[1, 1], r[1, 0] - r[0, 1]],
        [r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1], r[0, 0] + r[1, 1] + r[2, 2]]]) / 3.0
    vals, vecs = np.linalg.eigh(k)
    x, y, z, w = vecs[:, np.argmax(vals)]
    q = np.array([w, x, y, z])
    return -q if w < 0 else q


def pose(position: Any, wxyz: Any) -> dict:
    return {"position": xyz(position), "orientation": quat_xyzw(wxyz)}


def transform(stamp_s: float, parent: str, child: str, position: Any, wxyz: Any) -> dict:
    return {"header": header(stamp_s, parent), "child_frame_id": child,
            "transform": {"translation": xyz(position), "rotation": quat_xyzw(wxyz)}}


# --- one function per hcnav message ----------------------------------------------------------
def _odom(msg: m.Odometry, stamp_s: float, f: Frames) -> dict:
    vel_body = quat_matrix(msg.orientation_wxyz).T @ msg.lin_vel_world_mps
    zeros = np.zeros(36)
    return {
        "odom": {"header": header(stamp_s, f.world), "child_frame_id": f.base,
                 "pose": {"pose": pose(msg.position_m, msg.orientation_wxyz), "covariance": zeros},
                 "twist": {"twist": {"linear": xyz(vel_body), "angular": xyz(msg.ang_vel_body_radps)},
                           "covariance": zeros}},
        "tf": {"transforms": [transform(stamp_s, f.world, f.base, msg.position_m, msg.orientation_wxyz)]},
    }


def depth_image_m(depth_m: np.ndarray) -> np.ndarray:
    """hcnav depth (0 = no return) as REP 118 float depth (NaN = no return)."""
    return np.where(depth_m > 0.0, depth_m, np.float32(np.nan)).astype("<f4")


def _depth(msg: m.DepthFrame, stamp_s: float, f: Frames) -> dict:
    h, w = msg.depth_m.shape
    t = msg.T_world_camera
    fx, fy, cx, cy = msg.fx_px, msg.fy_px, msg.cx_px, msg.cy_px
    return {
        "depth/image": {"header": header(stamp_s, f.camera), "height": h, "width": w, "encoding": "32FC1",
                        "is_bigendian": 0, "step": 4 * w, "data": depth_image_m(msg.depth_m).tobytes()},
        "depth/camera_info": {  # the simulated (and rectified real) depth image is an ideal pinhole
            "header": header(stamp_s, f.camera), "height": h, "width": w, "distortion_model": "plumb_bob",
            "d": np.zeros(5), "k": np.array([fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0]), "r": np.eye(3).reshape(-1),
            "p": np.array([fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0]), "binning_x": 0, "binning_y": 0,
            "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False}},
        "tf": {"transforms": [transform(stamp_s, f.world, f.camera, t[:3, 3], matrix_quat(t[:3, :3]))]},
    }


def grid_map_layer(values: np.ndarray) -> np.ndarray:
    """An hcnav grid array (rows along y, columns along x, cell (0, 0) at the origin) in grid_map's
    storage: index (i, j) counts from the corner of largest x (i) and y (j), column-major, so element
    ``j * n_x + i``."""
    return np.ascontiguousarray(values[::-1, ::-1], dtype="<f4").reshape(-1)


def _grid(msg: m.MapGrid, stamp_s: float, f: Frames) -> dict:
    rows, cols = msg.cell_class.shape
    res = msg.resolution_m
    origin = np.array([msg.origin_xy_m[0], msg.origin_xy_m[1], 0.0])
    identity = np.array([1.0, 0.0, 0.0, 0.0])
    occupancy = OCCUPANCY[msg.cell_class.reshape(-1)]
    centre = origin + np.array([cols * res / 2, rows * res / 2, 0.0])
    layout = {"dim": [{"label": "column_index", "size": rows, "stride": rows * cols},
                      {"label": "row_index", "size": cols, "stride": cols}], "data_offset": 0}
    layers = [{"layout": layout, "data": grid_map_layer(msg.admissible_height_m)},
              {"layout": layout, "data": grid_map_layer(msg.cell_class.astype(np.float32))}]
    return {
        "map": {"header": header(stamp_s, f.world),
                "info": {"map_load_time": ros_time(stamp_s), "resolution": res, "width": cols, "height": rows,
                         "origin": pose(origin, identity)},
                "data": occupancy},
        "grid_map": {"header": header(stamp_s, f.world),
                     "info": {"resolution": res, "length_x": cols * res, "length_y": rows * res,
                              "pose": pose(centre, identity)},
                     "layers": list(GRID_MAP_LAYERS), "basic_layers": ["cell_class"], "data": layers,
                     "outer_start_index": 0, "inner_start_index": 0},
    }


def path_yaws(xy: np.ndarray) -> np.ndarray:
    """Heading of each waypoint: towards the next one (the last keeps its predecessor's)."""
    if len(xy) < 2:
        return np.zeros(len(xy))
    d = np.diff(xy, axis=0)
    yaws = np.arctan2(d[:, 1], d[:, 0])
    return np.append(yaws, yaws[-1])


def _global_path(msg: m.GlobalPath, stamp_s: float, f: Frames) -> dict:
    xy = msg.waypoints_xy_m
    poses = [{"header": header(stamp_s, f.world), "pose": pose((x, y, 0.0), yaw_quat(yaw))}
             for (x, y), yaw in zip(xy, path_yaws(xy))]
    return {"plan": {"header": header(stamp_s, f.world), "poses": poses}}


def _local_plan(msg: m.LocalPlan, stamp_s: float, f: Frames) -> dict:
    # state x = [q_x, q_y, q_z, q_phi, ...]: z is the planned walking height, yaw the heading
    poses = [{"header": header(float(t), f.world), "pose": pose(x[:3], yaw_quat(float(x[3])))}
             for t, x in zip(msg.t_s, msg.states)]
    return {"local_plan": {"header": header(stamp_s, f.world), "poses": poses}}


def _cmd(msg: m.WalkCommand, stamp_s: float, f: Frames) -> dict:
    return {
        "walking_cmd": {"header": header(stamp_s, f.heading),
                        "twist": {"linear": xyz((msg.vx_mps, msg.vy_mps, 0.0)),
                                  "angular": xyz((0.0, 0.0, msg.yaw_rate_radps))}},
        "walking_height": {"header": header(stamp_s, f.heading), "point": xyz((0.0, 0.0, msg.qz_m))},
    }


def _clock(msg: m.Clock, stamp_s: float, f: Frames) -> dict:
    return {"clock": {"clock": ros_time(msg.sim_time_s)}}


_CONVERTERS: dict[str, Callable[[Any, float, Frames], dict]] = {
    "state/odom": _odom, "sensors/depth": _depth, "map/grid": _grid, "nav/global_path": _global_path,
    "nav/local_plan": _local_plan, "control/cmd": _cmd, "clock": _clock,
}


def to_ros(topic_name: str, msg: Any, stamp_s: float, frames: Frames = Frames()) -> list[tuple[str, str, dict]]:
    """``[(ros topic, ros type, value), ...]`` for one hcnav message of ``topic_name``."""
    convert = _CONVERTERS.get(topic_name)
    if convert is None:
        raise KeyError(f"hcnav topic {topic_name!r} has no ROS 2 mapping; mapped: {sorted(_CONVERTERS)}")
    values = convert(msg, stamp_s, frames)
    types = ros_topics()
    return [(route.topic, types[route.topic], values[route.topic])
            for route in ROUTES if route.source == topic_name]


# --- ROS 2 -> hcnav --------------------------------------------------------------------------
def yaw_of(q: dict) -> float | None:
    """Yaw of a geometry_msgs/Quaternion; None for the all-zero quaternion (no heading given)."""
    x, y, z, w = q["x"], q["y"], q["z"], q["w"]
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if norm < 1e-9:
        return None
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def goal_from_ros(value: dict, frames: Frames = Frames()) -> m.Goal:
    """A geometry_msgs/PoseStamped goal as ``messages.Goal``; :class:`GoalRejected` says why not."""
    frame = value["header"]["frame_id"]
    if frame != frames.world:
        raise GoalRejected(f"goal in frame {frame!r}; hcnav takes goals in {frames.world!r}")
    p, q = value["pose"]["position"], value["pose"]["orientation"]
    numbers = [p["x"], p["y"], p["z"], q["x"], q["y"], q["z"], q["w"]]
    if not all(math.isfinite(v) for v in numbers):
        raise GoalRejected("goal has a non-finite coordinate")
    goal = m.Goal(x_m=float(p["x"]), y_m=float(p["y"]), yaw_rad=yaw_of(q))
    try:
        m.encode(goal, stamp_s=0.0, seq=0, source="ros2_gateway")
    except m.EncodeError as exc:
        raise GoalRejected(f"goal out of range: {exc}") from None
    return goal
