"""The hcnav wire messages, one frozen dataclass per topic of docs/design.md §1.

Units are SI, angles in radians. The world frame is z up; the heading frame is x forward, y left,
rotated by the pelvis yaw. Array fields are numpy arrays of the dtype and shape in their spec; on
decode they are read-only views of the received bytes.
"""

from __future__ import annotations

import enum
import math

import numpy as np

from messages import limits
from messages.schema import ANY, array, choice, f64, flag, i64, message, num_map, str_list, text


class CellClass(enum.IntEnum):
    """Class of a 2.5D grid cell (docs/design.md §6)."""

    UNEXPLORED = 0
    FREE = 1
    HEIGHT_CONSTRAINED = 2
    OBSTACLE = 3


class StanceLeg(enum.Enum):
    LEFT = "left"
    RIGHT = "right"
    NONE = "none"


class ControllerMode(enum.Enum):
    WALKING = "walking"
    STOPPING = "stopping"  # command watchdog: decelerating to stepping in place at current height
    DAMPING = "damping"  # motors in safe damping mode
    FALLEN = "fallen"
    IDLE = "idle"


class PlanStatus(enum.Enum):
    OK = "ok"
    FALLBACK = "fallback"  # tail of the last valid plan, decelerating to a stop
    FAILED = "failed"


class PathStatus(enum.Enum):
    OK = "ok"
    NO_PATH = "no_path"
    GOAL_OCCUPIED = "goal_occupied"
    START_OCCUPIED = "start_occupied"
    NO_MAP = "no_map"


class EventKind(enum.Enum):
    FALL = "fall"
    COLLISION = "collision"
    GOAL_REACHED = "goal_reached"
    GOAL_REJECTED = "goal_rejected"
    GOAL_CANCELLED = "goal_cancelled"  # an operator's cancel (Goal.cancel): the robot stops in place
    NO_PATH = "no_path"
    SOLVER_FAILURE = "solver_failure"
    STALE_INPUT = "stale_input"
    WATCHDOG = "watchdog"
    DAMPING = "damping"
    HOST_UP = "host_up"
    HOST_DOWN = "host_down"
    HOST_FAULT = "host_fault"
    INFO = "info"


class Severity(enum.Enum):
    INFO = "info"
    WARNING = "warning"
    ERROR = "error"


@message("hcnav.DepthFrame", 1)
class DepthFrame:
    """A depth image in the camera's optical frame (x right, y down, z forward).

    ``depth_m[v, u]`` is the z distance in metres; 0 means no return.
    ``T_world_camera`` maps optical-frame points into the world frame.
    """

    depth_m: np.ndarray = array("<f4", (ANY, ANY), lo=0.0, hi=100.0)
    fx_px: float = f64(1e-3, 1e5)
    fy_px: float = f64(1e-3, 1e5)
    cx_px: float = f64(-1e5, 1e5)
    cy_px: float = f64(-1e5, 1e5)
    T_world_camera: np.ndarray = array("<f8", (4, 4), lo=-1e6, hi=1e6)
    min_range_m: float = f64(0.0, 100.0)
    max_range_m: float = f64(0.0, 100.0)

    def check(self) -> list[tuple[str, str]]:
        problems = []
        h, w = self.depth_m.shape
        if h < 1 or w < 1 or h * w > 4_000_000:
            problems.append(("depth_m", f"image size {w}x{h} out of range"))
        if self.min_range_m >= self.max_range_m:
            problems.append(("min_range_m", "must be below max_range_m"))
        return problems


@message("hcnav.Odometry", 1)
class Odometry:
    """Pelvis pose and twist from the tracking camera (VIO). Quaternion is (w, x, y, z)."""

    position_m: np.ndarray = array("<f8", (3,), lo=-1e5, hi=1e5)
    orientation_wxyz: np.ndarray = array("<f8", (4,), lo=-1.0, hi=1.0)
    lin_vel_world_mps: np.ndarray = array("<f8", (3,), lo=-50.0, hi=50.0)
    ang_vel_body_radps: np.ndarray = array("<f8", (3,), lo=-100.0, hi=100.0)

    def check(self) -> list[tuple[str, str]]:
        norm = float(np.linalg.norm(self.orientation_wxyz))
        if abs(norm - 1.0) > 1e-3:
            return [("orientation_wxyz", f"not a unit quaternion (norm {norm:.4f})")]
        return []


def yaw_of(orientation_wxyz: np.ndarray) -> float:
    """Heading (rad, about world z) of a unit quaternion (w, x, y, z), e.g. ``Odometry.orientation_wxyz``."""
    w, x, y, z = (float(v) for v in orientation_wxyz)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


@message("hcnav.RobotState", 2)
class RobotState:
    """Estimator and controller state of the robot, 100 Hz."""

    walking_height_m: float = f64(0.0, 3.0)
    vel_heading_mps: np.ndarray = array("<f8", (2,), lo=-50.0, hi=50.0)
    yaw_rad: float = f64(-1e4, 1e4)
    yaw_rate_radps: float = f64(-100.0, 100.0)
    gait_phase: float = f64(0.0, 1.0)
    stance_leg: StanceLeg = choice(StanceLeg)
    mode: ControllerMode = choice(ControllerMode)
    fallen: bool = flag()
    last_cmd: np.ndarray = array("<f8", (4,), lo=-10.0, hi=10.0)  # [vx, vy, qz, yaw_rate] applied
    ground_slope_deg: float = f64(-60.0, 60.0)  # ground slope along the heading (+ uphill), from footholds


@message("hcnav.MapGrid", 1)
class MapGrid:
    """The 2.5D admissible-height grid (docs/design.md §6).

    Row index = y, column index = x; ``origin_xy_m`` is the world xy of the lower-left corner of
    cell (0, 0). ``admissible_height_m`` is +inf where nothing is overhead.
    """

    origin_xy_m: np.ndarray = array("<f8", (2,), lo=-1e5, hi=1e5)
    resolution_m: float = f64(0.01, 10.0)
    admissible_height_m: np.ndarray = array("<f4", (ANY, ANY), lo=-100.0, hi=100.0, allow_inf=True)
    cell_class: np.ndarray = array("|u1", (ANY, ANY), lo=0, hi=3)
    depth_stamp_s: float = f64(-1e9, 1e12, optional=True)  # newest depth frame integrated

    def check(self) -> list[tuple[str, str]]:
        if self.admissible_height_m.shape != self.cell_class.shape:
            return [("cell_class", f"shape {self.cell_class.shape} differs from "
                                   f"admissible_height_m {self.admissible_height_m.shape}")]
        if self.cell_class.size > 4_000_000:
            return [("cell_class", "grid larger than 4e6 cells")]
        return []


MAX_VOXELS = 200_000  # decode limit of MapVoxels; publishers cap far lower (perception: 8192)


@message("hcnav.MapVoxels", 1)
class MapVoxels:
    """Occupied voxels of the perception host's 0.1 m voxel map, nearest the sensor first.

    Voxel k spans ``origin_m + voxel_size_m * index_xyz[k]`` to that plus ``voxel_size_m`` on each
    axis (world frame, index order x, y, z); its centre is ``origin_m + (index_xyz[k] + 0.5) s``.
    The publisher keeps at most a capped number of the voxels closest to ``nearest_to_m`` (the
    newest camera position); ``occupied_count`` is how many there were before the cap.
    """

    origin_m: np.ndarray = array("<f8", (3,), lo=-1e5, hi=1e5)
    voxel_size_m: float = f64(0.01, 10.0)
    index_xyz: np.ndarray = array("<i2", (ANY, 3))
    nearest_to_m: np.ndarray = array("<f8", (3,), lo=-1e5, hi=1e5)
    occupied_count: int = i64(0, 1 << 40)
    depth_stamp_s: float | None = f64(-1e9, 1e12, optional=True)  # newest depth frame integrated

    def check(self) -> list[tuple[str, str]]:
        n = self.index_xyz.shape[0]
        if n > MAX_VOXELS:
            return [("index_xyz", f"{n} voxels exceed {MAX_VOXELS}")]
        if n > self.occupied_count:
            return [("occupied_count", f"{self.occupied_count} is below the {n} voxels sent")]
        return []

    def centres_m(self) -> np.ndarray:
        """(N, 3) float64 world centres of the voxels."""
        return self.origin_m + (self.index_xyz.astype(np.float64) + 0.5) * self.voxel_size_m


@message("hcnav.Goal", 2)
class Goal:
    """A navigation goal in the world frame, or with ``cancel`` the end of the current goal: the
    planning host stops the robot in place and raises a ``goal_cancelled`` event. A cancel names no
    place (x_m = y_m = 0, no yaw_rad; ``Goal.cancel_current()``). Version 2 added ``cancel``."""

    x_m: float = f64(-1e5, 1e5)
    y_m: float = f64(-1e5, 1e5)
    yaw_rad: float | None = f64(-1e4, 1e4, optional=True)
    cancel: bool = flag(False)

    def check(self) -> list[tuple[str, str]]:
        if self.cancel and (self.x_m != 0.0 or self.y_m != 0.0 or self.yaw_rad is not None):
            return [("cancel", "a cancel names no goal: x_m and y_m must be 0 and yaw_rad absent")]
        return []

    @staticmethod
    def cancel_current() -> "Goal":
        return Goal(x_m=0.0, y_m=0.0, yaw_rad=None, cancel=True)


@message("hcnav.GlobalPath", 1)
class GlobalPath:
    status: PathStatus = choice(PathStatus)
    waypoints_xy_m: np.ndarray = array("<f8", (ANY, 2), lo=-1e5, hi=1e5)
    local_goal_xy_m: np.ndarray = array("<f8", (2,), lo=-1e5, hi=1e5)
    goal_xy_m: np.ndarray = array("<f8", (2,), lo=-1e5, hi=1e5)
    cost: float = f64(0.0, 1e9)


@message("hcnav.LocalPlan", 1)
class LocalPlan:
    """Local vSLIP trajectory: N+1 nodes of state (8) and input (4), footholds of each step.

    States are x = [q_x, q_y, q_z, q_phi, dq_x, dq_y, dq_z, dq_phi] (docs/design.md §4), world frame.
    """

    status: PlanStatus = choice(PlanStatus)
    t_s: np.ndarray = array("<f8", (ANY,), lo=-1e9, hi=1e12)
    states: np.ndarray = array("<f8", (ANY, 8), lo=-1e5, hi=1e5)
    inputs: np.ndarray = array("<f8", (ANY, 4), lo=-1e5, hi=1e5)
    footholds_xy_m: np.ndarray = array("<f8", (ANY, 2), lo=-1e5, hi=1e5)
    target: np.ndarray = array("<f8", (8,), lo=-1e5, hi=1e5)
    h_min_m: float = f64(0.0, 100.0)
    solve_time_s: float = f64(0.0, 1e4)
    solver: str = text(32)

    def check(self) -> list[tuple[str, str]]:
        n = self.t_s.shape[0]
        if self.states.shape[0] != n or self.inputs.shape[0] != n:
            return [("states", "t_s, states and inputs must have the same number of nodes")]
        return []


@message("hcnav.ReactivePlan", 1)
class ReactivePlan:
    """Reactive vSLIP trajectory (N = 6) whose node 1 becomes the walking command."""

    status: PlanStatus = choice(PlanStatus)
    t_s: np.ndarray = array("<f8", (ANY,), lo=-1e9, hi=1e12)
    states: np.ndarray = array("<f8", (ANY, 8), lo=-1e5, hi=1e5)
    inputs: np.ndarray = array("<f8", (ANY, 4), lo=-1e5, hi=1e5)
    target: np.ndarray = array("<f8", (8,), lo=-1e5, hi=1e5)
    solve_time_s: float = f64(0.0, 1e4)
    solver: str = text(32)

    check = LocalPlan.check


@message("hcnav.WalkCommand", 2)
class WalkCommand:
    """Walking command c = [vx, vy, qz, yaw_rate] in the heading frame (docs/design.md §3): the one
    command type of hcnav, on the wire and inside the robot host (gate output, controller input).

    Ranges here are the wire's sanity limits (``messages.limits``); the robot host's command gate
    projects every command into X_cfeas ∩ box before it reaches the controller. ``state_stamp_s``
    is the stamp of the state estimate (odometry) the command was planned from: the robot host
    reports the age of each command it applies as its own time then minus this stamp.
    """

    vx_mps: float = f64(limits.WIRE_VX_MPS.lo, limits.WIRE_VX_MPS.hi)
    vy_mps: float = f64(limits.WIRE_VY_MPS.lo, limits.WIRE_VY_MPS.hi)
    qz_m: float = f64(limits.WIRE_Q_Z_M.lo, limits.WIRE_Q_Z_M.hi)
    yaw_rate_radps: float = f64(limits.WIRE_YAW_RATE_RADPS.lo, limits.WIRE_YAW_RATE_RADPS.hi)
    depth_stamp_s: float | None = f64(-1e9, 1e12, optional=True)  # depth frame behind this command
    state_stamp_s: float | None = f64(-1e9, 1e12, optional=True)  # state estimate it was planned from

    def as_array(self) -> np.ndarray:
        return np.array([self.vx_mps, self.vy_mps, self.qz_m, self.yaw_rate_radps])


@message("hcnav.Clock", 1)
class Clock:
    sim_time_s: float = f64(0.0, 1e9)
    real_time_factor: float = f64(0.0, 1e6)


@message("hcnav.Event", 2)
class Event:
    """Version 2 added the kind ``goal_cancelled``."""

    kind: EventKind = choice(EventKind)
    severity: Severity = choice(Severity)
    detail: str = text(1024)
    event_time_s: float = f64(-1e9, 1e12)
    geoms: tuple[str, ...] = str_list()


@message("hcnav.Health", 1)
class Health:
    """A host's self-report, 1 Hz: uptime, loop rates and overruns, counters of dropped input."""

    host: str = text(64)
    uptime_s: float = f64(0.0, 1e9)
    rates_hz: dict = num_map()
    overruns: dict = num_map()
    counters: dict = num_map()
