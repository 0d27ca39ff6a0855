"""Simulated cameras: a RealSense D435-like depth camera and a T265-like tracking camera (docs/design.md §3).

Depth camera (pinhole, optical frame x right, y down, z forward). For an image of W x H pixels and
field of view (hfov, vfov):

    f_x = (W / 2) / tan(hfov / 2),   f_y = (H / 2) / tan(vfov / 2),
    c_x = (W - 1) / 2,               c_y = (H - 1) / 2,
    ray of pixel (u, v) (integer pixel coordinates) in the optical frame:
        d = [(u - c_x) / f_x, (v - c_y) / f_y, 1],
    depth z = z coordinate of the hit point = (distance along the unit ray) / |d|,
    so a hit point back-projects as  p = z [(u - c_x) / f_x, (v - c_y) / f_y, 1].

Rays are cast with ``mujoco.mj_multiRay`` against geom group 0 only (ground and world, never the
robot). ``backend = "open3d"`` casts the same rays against a triangle copy of those (static) geoms
with Open3D's Embree scene instead: identical depths to float32 precision, several times faster
on the box worlds of ``worlds.py``. A pixel is 0 (no return) when nothing is hit or z is outside
[min_range, max_range]. Noise (off by default): z_meas = z + N(0, (k z^2)^2), the stereo error
model of the D435 (sigma = z^2 * subpixel / (f * baseline); about 0.0025 m^-1 * z^2 for 0.08 px, 50 mm, 674 px).

Tracking camera (VIO): ground-truth pose and twist of a body or site plus white noise and a
random-walk drift in position and yaw (the drift VIO accumulates; roll and pitch stay observable
from gravity):

    delta_p(t_k) = delta_p(t_{k-1}) + N(0, sigma_p_rw^2 dt) per axis,
    delta_psi(t_k) = delta_psi(t_{k-1}) + N(0, sigma_psi_rw^2 dt),
    p_meas = R_z(delta_psi) p + delta_p + N(0, sigma_p^2),  R_meas = R_z(delta_psi) R exp([n_R]x),
    v_meas = R_z(delta_psi) v_world + N(0, sigma_v^2),      w_meas = w_body + N(0, sigma_w^2).

| symbol | config field | unit |
|---|---|---|
| k | ``noise_k_per_m`` | 1/m |
| sigma_p_rw | ``pos_drift_m_per_sqrt_s`` | m/sqrt(s) |
| sigma_psi_rw | ``yaw_drift_rad_per_sqrt_s`` | rad/sqrt(s) |
| sigma_p, sigma_R | ``pos_noise_m``, ``rot_noise_rad`` | m, rad |
| sigma_v, sigma_w | ``lin_vel_noise_mps``, ``ang_vel_noise_radps`` | m/s, rad/s |

All randomness comes from a ``numpy.random.Generator`` seeded from the config.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from messages.types import DepthFrame, Odometry

__all__ = ["DepthCameraConfig", "DepthCamera", "TrackingCameraConfig", "TrackingCamera",
           "pose_from_site", "optical_rotation", "kinematic_sweep_poses"]

_GEOMGROUP_WORLD = np.array([1, 0, 0, 0, 0, 0], dtype=np.uint8)


def _check(name: str, value: float, lo: float | None = None, hi: float | None = None,
           lo_open: bool = False) -> None:
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    if lo is not None and (value <= lo if lo_open else value < lo):
        raise ValueError(f"{name} must be {'>' if lo_open else '>='} {lo}, got {value!r}")
    if hi is not None and value > hi:
        raise ValueError(f"{name} must be <= {hi}, got {value!r}")


@dataclass(frozen=True)
class DepthCameraConfig:
    """D435-like depth camera at reduced resolution (defaults: docs/design.md §3)."""

    width_px: int = 212  # image width, px (about a sixth of the D435's 1280)
    height_px: int = 120  # image height, px (a sixth of the D435's 720)
    hfov_deg: float = 87.0  # horizontal field of view, deg (D435 depth); sets f_x with width_px
    vfov_deg: float = 58.0  # vertical field of view, deg; sets f_y with height_px
    min_range_m: float = 0.3  # a pixel whose depth z (optical axis) is below this is 0 (no return), m
    max_range_m: float = 6.0  # a pixel whose depth z is above this is 0 (no return); also the ray cutoff, m
    noise: bool = False  # add depth noise N(0, (noise_k_per_m z^2)^2) (false: exact depths)
    noise_k_per_m: float = 0.0025  # k of the D435 stereo noise model, std = k z^2, 1/m (used only with noise)
    dropout_prob: float = 0.0  # probability that a valid pixel is dropped (set to 0, no return); 0 = none
    # nominal frame rate, Hz; the camera does not read it: the robot host renders at its depth_rate_hz
    rate_hz: float = 30.0
    seed: int = 0  # seed of the noise and dropout random generator
    # ray casting: "mujoco" (mj_multiRay) or "open3d" (an Embree copy of the world's geoms, built on
    # the first frame; needs a static world of boxes and planes: the same depths, faster on many geoms)
    backend: str = "mujoco"

    def __post_init__(self):
        if self.backend not in ("mujoco", "open3d"):
            raise ValueError(f"backend must be 'mujoco' or 'open3d', got {self.backend!r}")
        for name in ("width_px", "height_px"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or not 1 <= v <= 4000:
                raise ValueError(f"{name} must be an integer in [1, 4000], got {v!r}")
        _check("hfov_deg", self.hfov_deg, 0.0, 170.0, lo_open=True)
        _check("vfov_deg", self.vfov_deg, 0.0, 170.0, lo_open=True)
        _check("min_range_m", self.min_range_m, 0.0)
        _check("max_range_m", self.max_range_m, self.min_range_m, lo_open=True)
        _check("noise_k_per_m", self.noise_k_per_m, 0.0)
        _check("dropout_prob", self.dropout_prob, 0.0, 1.0)
        _check("rate_hz", self.rate_hz, 0.0, lo_open=True)
        if not isinstance(self.noise, bool):
            raise ValueError(f"noise must be a bool, got {self.noise!r}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool):
            raise ValueError(f"seed must be an integer, got {self.seed!r}")

    @property
    def intrinsics(self) -> tuple[float, float, float, float]:
        """(f_x, f_y, c_x, c_y) in pixels."""
        fx = (self.width_px / 2) / math.tan(math.radians(self.hfov_deg) / 2)
        fy = (self.height_px / 2) / math.tan(math.radians(self.vfov_deg) / 2)
        return fx, fy, (self.width_px - 1) / 2, (self.height_px - 1) / 2


class DepthCamera:
    """Ray-cast depth images of the group-0 geometry of ``model`` (world only or with a robot)."""

    def __init__(self, model: mujoco.MjModel, config: DepthCameraConfig = DepthCameraConfig()):
        self.model, self.config = model, config
        fx, fy, cx, cy = config.intrinsics
        u = np.arange(config.width_px, dtype=float)
        v = np.arange(config.height_px, dtype=float)
        uu, vv = np.meshgrid(u, v)
        rays = np.stack([(uu - cx) / fx, (vv - cy) / fy, np.ones_like(uu)], axis=-1)
        norm = np.linalg.norm(rays, axis=-1, keepdims=True)
        self._dirs_optical = (rays / norm).reshape(-1, 3)  # unit rays, row-major (v, u)
        self._z_per_dist = self._dirs_optical[:, 2].copy()  # depth z per unit of ray distance
        self._cutoff_m = config.max_range_m / float(self._z_per_dist.min()) + 1e-6
        n = self._dirs_optical.shape[0]
        self._geomid = np.empty(n, dtype=np.int32)
        self._dist = np.empty(n, dtype=np.float64)
        self._rng = np.random.default_rng(config.seed)
        self._embree = None  # open3d scene of the static world, built on first render

    def _cast(self, data: mujoco.MjData, origin: np.ndarray, dirs_world: np.ndarray) -> tuple:
        """(hit mask, distance along the unit rays) for rays from ``origin``."""
        if self.config.backend == "mujoco":
            mujoco.mj_multiRay(self.model, data, origin, dirs_world.reshape(-1),
                               _GEOMGROUP_WORLD, 1, -1, self._geomid, self._dist, None,
                               dirs_world.shape[0], self._cutoff_m)
            return self._geomid >= 0, self._dist
        if self._embree is None:
            self._embree = _static_world_scene(self.model, data)
        import open3d as o3d

        rays = np.empty((dirs_world.shape[0], 6), dtype=np.float32)
        rays[:, :3] = origin
        rays[:, 3:] = dirs_world
        t_hit = self._embree.cast_rays(o3d.core.Tensor(rays), nthreads=1)["t_hit"].numpy()
        hit = np.isfinite(t_hit) & (t_hit <= self._cutoff_m)
        return hit, np.where(hit, t_hit, 0.0).astype(np.float64)

    def render(self, data: mujoco.MjData, T_world_camera: np.ndarray,
               T_world_camera_reported: np.ndarray | None = None) -> DepthFrame:
        """Depth image seen from the true camera pose ``T_world_camera`` (4x4, optical frame to
        world). The frame carries ``T_world_camera_reported`` if given (e.g. the pose in the
        drifting odometry frame, ``TrackingCamera.to_odom_frame(T_world_camera)``), else the true
        pose. ``data`` must hold current geom poses (after ``mj_forward``/``mj_step``)."""
        T = _pose(T_world_camera, "T_world_camera")
        T_out = T if T_world_camera_reported is None else _pose(T_world_camera_reported,
                                                                "T_world_camera_reported")
        cfg = self.config
        dirs_world = self._dirs_optical @ T[:3, :3].T
        hit, dist = self._cast(data, T[:3, 3].copy(), dirs_world)
        z = np.where(hit, dist * self._z_per_dist, 0.0)
        if cfg.noise:
            z = z + self._rng.standard_normal(z.shape) * cfg.noise_k_per_m * z * z
        valid = hit & (z >= cfg.min_range_m) & (z <= cfg.max_range_m)
        if cfg.dropout_prob > 0.0:
            valid &= self._rng.random(z.shape) >= cfg.dropout_prob
        depth = np.where(valid, z, 0.0).astype(np.float32).reshape(cfg.height_px, cfg.width_px)
        fx, fy, cx, cy = cfg.intrinsics
        return DepthFrame(depth_m=depth, fx_px=fx, fy_px=fy, cx_px=cx, cy_px=cy,
                          T_world_camera=T_out.copy(), min_range_m=cfg.min_range_m,
                          max_range_m=cfg.max_range_m)


def _pose(T, name: str) -> np.ndarray:
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError(f"{name} must be a finite 4x4 matrix, got {T!r}")
    return T


_BOX_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
_BOX_TRIANGLES = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                           [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]],
                          dtype=np.uint32)


def _static_world_scene(model: mujoco.MjModel, data: mujoco.MjData):
    """Open3D (Embree) triangle scene of the group-0 geoms: the same boxes and planes MuJoCo
    ray casts, for the faster ``backend = "open3d"``. The world must be static and made of boxes
    and planes (true of every ``worlds.add_world`` world)."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    for g in range(model.ngeom):
        if model.geom_group[g] != 0:
            continue
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g)
        if model.body_weldid[model.geom_bodyid[g]] != 0:
            raise ValueError(f"open3d depth backend needs a static world; geom {name!r} moves")
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
            half = model.geom_size[g].copy()
        elif model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
            half = np.array([model.geom_size[g][0] or 1e3, model.geom_size[g][1] or 1e3, 0.0])
        else:
            raise ValueError(f"open3d depth backend handles boxes and planes; geom {name!r} is "
                             f"type {int(model.geom_type[g])}")
        verts = (_BOX_CORNERS * half) @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]
        scene.add_triangles(o3d.core.Tensor(verts.astype(np.float32)),
                            o3d.core.Tensor(_BOX_TRIANGLES))
    return scene


def pose_from_site(model: mujoco.MjModel, data: mujoco.MjData, site_name: str) -> np.ndarray:
    """World pose (4x4) of a site's frame; for ``robot/depth_camera`` that is the optical frame."""
    site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site_name)
    if site_id < 0:
        raise ValueError(f"no site named {site_name!r} in the model")
    T = np.eye(4)
    T[:3, :3] = data.site_xmat[site_id].reshape(3, 3)
    T[:3, 3] = data.site_xpos[site_id]
    return T


def optical_rotation(yaw_rad: float, tilt_down_rad: float) -> np.ndarray:
    """Rotation (3x3, optical to world) of a camera heading ``yaw_rad``, pitched down by tilt."""
    c, s = math.cos(tilt_down_rad), math.sin(tilt_down_rad)
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    z_axis = np.array([cy * c, sy * c, -s])
    x_axis = np.array([sy, -cy, 0.0])
    return np.column_stack([x_axis, np.cross(z_axis, x_axis), z_axis])


def kinematic_sweep_poses(route, height_m: float, tilt_rad: float, spacing_m: float,
                          terrain_profile=None, max_turn_step_rad: float = math.radians(15.0)
                          ) -> list[np.ndarray]:
    """Camera poses (4x4 ``T_world_camera``) moving along ``route`` ([[x, y], ...]) every
    ``spacing_m``, looking along the current segment and pitched down by ``tilt_rad``, at
    ``height_m`` above the ground (``terrain_profile`` [[x, z], ...], default flat). At each
    corner the camera turns in place in steps of at most ``max_turn_step_rad``."""
    pts = np.asarray(route, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2 or not np.all(np.isfinite(pts)):
        raise ValueError(f"route must be at least two finite [x, y] points, got {route!r}")
    _check("height_m", height_m)
    _check("tilt_rad", tilt_rad, -math.pi / 2, math.pi / 2)
    _check("spacing_m", spacing_m, 0.0, lo_open=True)
    _check("max_turn_step_rad", max_turn_step_rad, 0.0, lo_open=True)
    profile = np.asarray(terrain_profile if terrain_profile is not None else [[0.0, 0.0]], float)

    def pose(x: float, y: float, yaw: float) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = optical_rotation(yaw, tilt_rad)
        T[:3, 3] = (x, y, float(np.interp(x, profile[:, 0], profile[:, 1])) + height_m)
        return T

    poses: list[np.ndarray] = []
    prev_yaw = None
    for a, b in zip(pts[:-1], pts[1:]):
        length = float(np.linalg.norm(b - a))
        if length < 1e-9:
            continue
        yaw = math.atan2(b[1] - a[1], b[0] - a[0])
        if prev_yaw is not None:
            turn = math.remainder(yaw - prev_yaw, 2 * math.pi)
            n_turn = int(math.ceil(abs(turn) / max_turn_step_rad))
            for k in range(1, n_turn):
                poses.append(pose(a[0], a[1], prev_yaw + turn * k / n_turn))
        n = max(int(math.ceil(length / spacing_m)), 1)
        for k in range(n):
            p = a + (b - a) * (k / n)
            poses.append(pose(p[0], p[1], yaw))
        prev_yaw = yaw
    if prev_yaw is None:
        raise ValueError("route has no segment of positive length")
    poses.append(pose(pts[-1][0], pts[-1][1], prev_yaw))
    return poses


# ---------------------------------------------------------------------------------------- tracking

@dataclass(frozen=True)
class TrackingCameraConfig:
    """T265-like odometry of a body (default the pelvis) or a site; all noise off by default."""

    frame_name: str = "robot/pelvis"  # the body or site tracked: its pose and twist are measured
    frame_kind: str = "body"  # what frame_name names: "body" or "site" (robot/tracking_camera is a site)
    # nominal sample rate, Hz (period_s = 1 / rate_hz); the camera does not read it: the robot host
    # samples at its odom_rate_hz
    rate_hz: float = 30.0
    pos_noise_m: float = 0.0  # white noise std on each position axis, m (0 = none)
    rot_noise_rad: float = 0.0  # white noise std of the orientation error (rotation vector, per axis), rad
    lin_vel_noise_mps: float = 0.0  # white noise std on each axis of the world linear velocity, m/s
    ang_vel_noise_radps: float = 0.0  # white noise std on each axis of the body angular velocity, rad/s
    # position random walk: each axis drifts by N(0, sigma^2 dt) between samples, m/sqrt(s) (0 = none)
    pos_drift_m_per_sqrt_s: float = 0.0
    # yaw random walk, rad/sqrt(s) (0 = none; roll and pitch do not drift, gravity observes them)
    yaw_drift_rad_per_sqrt_s: float = 0.0
    seed: int = 0  # seed of the noise and drift random generator: same seed and calls, same samples

    def __post_init__(self):
        if self.frame_kind not in ("body", "site"):
            raise ValueError(f"frame_kind must be 'body' or 'site', got {self.frame_kind!r}")
        if not isinstance(self.frame_name, str) or not self.frame_name:
            raise ValueError(f"frame_name must be a non-empty string, got {self.frame_name!r}")
        _check("rate_hz", self.rate_hz, 0.0, lo_open=True)
        for name in ("pos_noise_m", "rot_noise_rad", "lin_vel_noise_mps", "ang_vel_noise_radps",
                     "pos_drift_m_per_sqrt_s", "yaw_drift_rad_per_sqrt_s"):
            _check(name, getattr(self, name), 0.0)
        if not isinstance(self.seed, int) or isinstance(self.seed, bool):
            raise ValueError(f"seed must be an integer, got {self.seed!r}")

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz


def _rot_z(yaw_rad: float) -> np.ndarray:
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _small_rotation(rotvec: np.ndarray) -> np.ndarray:
    quat = np.zeros(4)
    mujoco.mju_axisAngle2Quat(quat, rotvec / max(np.linalg.norm(rotvec), 1e-300),
                              float(np.linalg.norm(rotvec)))
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, quat)
    return mat.reshape(3, 3)


class TrackingCamera:
    """Odometry from ground truth + white noise + random-walk drift (seeded, deterministic).

    Call :meth:`measure` at the camera rate with the simulation time; the drift integrates over
    the time between calls. :meth:`to_odom_frame` maps any true world pose into the drifting
    odometry frame (use it for the depth camera pose so that maps register with the odometry)."""

    def __init__(self, model: mujoco.MjModel, config: TrackingCameraConfig = TrackingCameraConfig()):
        self.model, self.config = model, config
        obj = mujoco.mjtObj.mjOBJ_BODY if config.frame_kind == "body" else mujoco.mjtObj.mjOBJ_SITE
        self._obj = obj
        self._id = mujoco.mj_name2id(model, obj, config.frame_name)
        if self._id < 0:
            raise ValueError(f"no {config.frame_kind} named {config.frame_name!r} in the model")
        self._rng = np.random.default_rng(config.seed)
        self._drift_pos_m = np.zeros(3)
        self._drift_yaw_rad = 0.0
        self._last_stamp_s: float | None = None

    @property
    def drift(self) -> tuple[np.ndarray, float]:
        """Current (position drift m (3,), yaw drift rad)."""
        return self._drift_pos_m.copy(), self._drift_yaw_rad

    def _advance(self, stamp_s: float) -> None:
        if self._last_stamp_s is not None:
            dt = stamp_s - self._last_stamp_s
            if dt < 0.0:
                raise ValueError(f"stamp_s went backwards: {stamp_s} after {self._last_stamp_s}")
            cfg = self.config
            sq = math.sqrt(dt)
            self._drift_pos_m = self._drift_pos_m + self._rng.standard_normal(3) * (
                cfg.pos_drift_m_per_sqrt_s * sq)
            self._drift_yaw_rad += float(self._rng.standard_normal()) * cfg.yaw_drift_rad_per_sqrt_s * sq
        self._last_stamp_s = stamp_s

    def to_odom_frame(self, T_world_x: np.ndarray) -> np.ndarray:
        """The pose a true world pose has in the drifting odometry frame (drift only, no noise)."""
        E = np.eye(4)
        E[:3, :3] = _rot_z(self._drift_yaw_rad)
        E[:3, 3] = self._drift_pos_m
        return E @ np.asarray(T_world_x, dtype=float)

    def true_state(self, data: mujoco.MjData):
        """(position m, rotation 3x3, world linear velocity m/s, body angular velocity rad/s)."""
        if self._obj == mujoco.mjtObj.mjOBJ_BODY:
            pos, mat = data.xpos[self._id], data.xmat[self._id]
        else:
            pos, mat = data.site_xpos[self._id], data.site_xmat[self._id]
        vel_world, vel_local = np.zeros(6), np.zeros(6)
        mujoco.mj_objectVelocity(self.model, data, self._obj, self._id, vel_world, 0)
        mujoco.mj_objectVelocity(self.model, data, self._obj, self._id, vel_local, 1)
        return pos.copy(), mat.reshape(3, 3).copy(), vel_world[3:].copy(), vel_local[:3].copy()

    def measure(self, data: mujoco.MjData, stamp_s: float) -> Odometry:
        """One odometry sample at simulation time ``stamp_s``."""
        _check("stamp_s", stamp_s)
        self._advance(float(stamp_s))
        cfg, rng = self.config, self._rng
        pos, rot, lin_vel, ang_vel = self.true_state(data)
        Rd = _rot_z(self._drift_yaw_rad)
        pos_meas = Rd @ pos + self._drift_pos_m + rng.standard_normal(3) * cfg.pos_noise_m
        rot_meas = Rd @ rot @ _small_rotation(rng.standard_normal(3) * cfg.rot_noise_rad)
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, rot_meas.reshape(-1))
        quat = quat / np.linalg.norm(quat)
        lin_meas = Rd @ lin_vel + rng.standard_normal(3) * cfg.lin_vel_noise_mps
        ang_meas = ang_vel + rng.standard_normal(3) * cfg.ang_vel_noise_radps
        return Odometry(position_m=pos_meas, orientation_wxyz=quat, lin_vel_world_mps=lin_meas,
                        ang_vel_body_radps=ang_meas)
