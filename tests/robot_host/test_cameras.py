"""Simulated depth and tracking cameras."""

from __future__ import annotations

import math
import time

import mujoco
import numpy as np
import pytest

from messages.types import DepthFrame, Odometry
from simworld.cameras import (DepthCamera, DepthCameraConfig, TrackingCamera,
                                TrackingCameraConfig, kinematic_sweep_poses, optical_rotation,
                                pose_from_site)
from simworld.worlds import add_world, flat_scenario, parse_scenario

CAMERA_HEIGHT_M = 1.0


def wall_world(distance_m: float, robot_box: bool = False):
    """Flat ground and a 20 m x 5 m wall whose near face is ``distance_m`` ahead of the origin;
    optionally a group-2 box (like a robot geometry) right in front of the camera."""
    table = {"name": "wall", "route_m": [[-0.5, 0.0]], "goal": {"x_m": -0.5, "y_m": 0.0},
             "map": {"x_range_m": [-5.0, 15.0], "y_range_m": [-12.0, 12.0]},
             "start": {"x_m": -0.5},
             "boxes": [{"name": "wall", "center_m": [distance_m + 0.5, 0.0],
                        "size_m": [1.0, 20.0, 5.0]}]}
    spec = mujoco.MjSpec()
    add_world(spec, parse_scenario(table))
    if robot_box:
        spec.worldbody.add_geom(name="robot/blocker", type=mujoco.mjtGeom.mjGEOM_BOX,
                                pos=[0.4, 0.0, CAMERA_HEIGHT_M], size=[0.05, 2.0, 2.0], group=2)
    spec.worldbody.add_site(name="test/camera", pos=[0.0, 0.0, CAMERA_HEIGHT_M],
                            quat=_quat_of(optical_rotation(0.0, 0.0)))
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def _quat_of(rot: np.ndarray) -> list[float]:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rot).reshape(-1))
    return quat.tolist()


def level_pose() -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = optical_rotation(0.0, 0.0)
    T[2, 3] = CAMERA_HEIGHT_M
    return T


def upper_half(frame: DepthFrame) -> np.ndarray:
    """Pixels looking at or above the horizon (they can only see the wall)."""
    return frame.depth_m[: int(frame.cy_px)]


def test_default_config_matches_spec():
    cfg = DepthCameraConfig()
    assert (cfg.width_px, cfg.height_px) == (212, 120)
    assert (cfg.hfov_deg, cfg.vfov_deg) == (87.0, 58.0)
    assert (cfg.min_range_m, cfg.max_range_m) == (0.3, 6.0)
    assert cfg.noise is False
    fx, fy, cx, cy = cfg.intrinsics
    assert 2 * math.degrees(math.atan(106 / fx)) == pytest.approx(87.0)
    assert 2 * math.degrees(math.atan(60 / fy)) == pytest.approx(58.0)


@pytest.mark.parametrize("bad", [dict(width_px=0), dict(hfov_deg=float("nan")),
                                 dict(max_range_m=0.2), dict(noise_k_per_m=-1.0),
                                 dict(dropout_prob=1.5), dict(noise="yes")])
def test_bad_depth_config_raises(bad):
    with pytest.raises(ValueError):
        DepthCameraConfig(**bad)


@pytest.mark.parametrize("distance_m", [1.0, 2.5, 5.5])
def test_wall_depth_is_exact_without_noise(distance_m):
    model, data = wall_world(distance_m)
    frame = DepthCamera(model).render(data, level_pose())
    assert frame.depth_m.dtype == np.float32 and frame.depth_m.shape == (120, 212)
    wall = upper_half(frame)
    assert (wall > 0).all()
    assert np.abs(wall - distance_m).max() < 0.01
    # the bottom row sees the ground at z = h f_y / (v - c_y) unless the wall is nearer
    v = frame.depth_m.shape[0] - 1
    ground_z = CAMERA_HEIGHT_M * frame.fy_px / (v - frame.cy_px)
    assert frame.depth_m[v, 106] == pytest.approx(min(ground_z, distance_m), abs=0.01)


def test_backprojection_recovers_world_points():
    model, data = wall_world(3.0)
    T = np.eye(4)
    T[:3, :3] = optical_rotation(0.3, math.radians(35.0))
    T[:3, 3] = (0.2, -0.1, 1.1)
    frame = DepthCamera(model).render(data, T)
    v, u = np.nonzero(frame.depth_m)
    z = frame.depth_m[v, u].astype(float)
    pts = np.stack([(u - frame.cx_px) / frame.fx_px * z, (v - frame.cy_px) / frame.fy_px * z, z])
    world = T[:3, :3] @ pts + T[:3, 3:4]
    on_wall = np.isclose(world[0], 3.0, atol=0.01)
    on_ground = np.isclose(world[2], 0.0, atol=0.01)
    assert (on_wall | on_ground).all()
    assert on_wall.sum() > 1000 and on_ground.sum() > 1000


def test_no_returns_beyond_max_or_nearer_than_min_range():
    far_model, far_data = wall_world(7.0)
    far = DepthCamera(far_model).render(far_data, level_pose())
    assert (upper_half(far) == 0).all()
    near_model, near_data = wall_world(0.2)
    near = DepthCamera(near_model).render(near_data, level_pose())
    assert (near.depth_m == 0).all()
    flat_model, flat_data = wall_world(30.0)
    frame = DepthCamera(flat_model, DepthCameraConfig(noise=True, seed=3)).render(
        flat_data, level_pose())
    valid = frame.depth_m[frame.depth_m > 0]
    assert valid.size > 0 and valid.min() >= 0.3 and valid.max() <= 6.0


def test_robot_geometry_is_invisible():
    model, data = wall_world(2.0, robot_box=True)
    frame = DepthCamera(model).render(data, level_pose())
    assert np.abs(upper_half(frame) - 2.0).max() < 0.01


def test_noise_statistics_match_config():
    distance_m, k = 3.0, 0.004
    model, data = wall_world(distance_m)
    cam = DepthCamera(model, DepthCameraConfig(noise=True, noise_k_per_m=k, seed=7))
    err = np.concatenate([upper_half(cam.render(data, level_pose())).ravel() - distance_m
                          for _ in range(4)])
    sigma = k * distance_m**2
    assert abs(err.mean()) < 0.05 * sigma
    assert err.std() == pytest.approx(sigma, rel=0.03)
    again = DepthCamera(model, DepthCameraConfig(noise=True, noise_k_per_m=k, seed=7))
    assert np.array_equal(again.render(data, level_pose()).depth_m,
                          DepthCamera(model, again.config).render(data, level_pose()).depth_m)


def test_dropout_fraction_matches_config():
    model, data = wall_world(2.0)
    frame = DepthCamera(model, DepthCameraConfig(dropout_prob=0.2, seed=1)).render(data, level_pose())
    assert (upper_half(frame) == 0).mean() == pytest.approx(0.2, abs=0.02)


def test_pose_from_site_and_render_time():
    model, data = wall_world(2.5)
    T = pose_from_site(model, data, "test/camera")
    assert np.allclose(T, level_pose(), atol=1e-9)
    with pytest.raises(ValueError, match="no site"):
        pose_from_site(model, data, "robot/nothing")
    cam = DepthCamera(model)
    cam.render(data, T)
    start = time.perf_counter()
    for _ in range(10):
        cam.render(data, T)
    per_frame_s = (time.perf_counter() - start) / 10
    assert per_frame_s < 0.1  # a loose bound for a shared machine; typical is a few ms


def test_render_rejects_bad_pose():
    model, data = wall_world(2.5)
    with pytest.raises(ValueError):
        DepthCamera(model).render(data, np.full((4, 4), np.nan))


def test_kinematic_sweep_poses_follow_route_and_look_down():
    route = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]]
    tilt = math.radians(30.0)
    poses = kinematic_sweep_poses(route, 1.2, tilt, 0.5, terrain_profile=[[1.0, 0.0], [2.0, 0.5]])
    positions = np.array([T[:3, 3] for T in poses])
    assert np.allclose(positions[0], [0.0, 0.0, 1.2]) and np.allclose(positions[-1], [2.0, 2.0, 1.7])
    assert np.allclose(positions[2], [1.0, 0.0, 1.2]) and np.allclose(positions[3], [1.5, 0.0, 1.45])
    for T in poses:
        R = T[:3, :3]
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-12) and np.linalg.det(R) == pytest.approx(1)
        assert R[2, 2] == pytest.approx(-math.sin(tilt))  # optical z pitched down by tilt
        assert R[2, 0] == pytest.approx(0.0)  # optical x (right) stays horizontal
    headings = [math.atan2(T[1, 2], T[0, 2]) for T in poses]
    assert headings[0] == pytest.approx(0.0) and headings[-1] == pytest.approx(math.pi / 2)
    assert max(abs(b - a) for a, b in zip(headings, headings[1:])) <= math.radians(15.0) + 1e-9
    with pytest.raises(ValueError):
        kinematic_sweep_poses([[0.0, 0.0]], 1.2, tilt, 0.5)


# ---------------------------------------------------------------------------------------- tracking

def moving_body_world():
    spec = mujoco.MjSpec()
    add_world(spec, flat_scenario())
    body = spec.worldbody.add_body(name="robot/pelvis", pos=[0.0, 0.0, 1.0])
    body.add_freejoint(name="robot/root")
    body.add_geom(name="robot/pelvis", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.1], group=2)
    body.add_site(name="robot/tracking_camera", pos=[0.1, 0.0, 0.3])
    model = spec.compile()
    data = mujoco.MjData(model)
    data.qpos[:7] = [1.0, 2.0, 1.0, math.cos(0.2), 0.0, 0.0, math.sin(0.2)]
    data.qvel[:6] = [0.5, -0.2, 0.0, 0.0, 0.0, 0.3]
    mujoco.mj_forward(model, data)
    return model, data


def test_tracking_without_noise_is_ground_truth():
    model, data = moving_body_world()
    odom = TrackingCamera(model).measure(data, 0.0)
    assert isinstance(odom, Odometry)
    assert np.allclose(odom.position_m, [1.0, 2.0, 1.0])
    assert np.allclose(odom.orientation_wxyz, [math.cos(0.2), 0, 0, math.sin(0.2)])
    assert np.allclose(odom.lin_vel_world_mps, [0.5, -0.2, 0.0])
    assert np.allclose(odom.ang_vel_body_radps, [0.0, 0.0, 0.3])
    site = TrackingCamera(model, TrackingCameraConfig(frame_name="robot/tracking_camera",
                                                      frame_kind="site")).measure(data, 0.0)
    yaw = 0.4
    offset = np.array([0.1 * math.cos(yaw), 0.1 * math.sin(yaw), 0.3])
    assert np.allclose(site.position_m, np.array([1.0, 2.0, 1.0]) + offset)


def _drift_run(cfg: TrackingCameraConfig, duration_s: float, model, data):
    cam = TrackingCamera(model, cfg)
    out = []
    for k in range(int(round(duration_s * cfg.rate_hz)) + 1):
        out.append(cam.measure(data, k * cfg.period_s))
    return cam, out


def test_drift_grows_as_configured():
    model, data = moving_body_world()
    sigma_p, sigma_yaw, duration_s, runs = 0.02, 0.01, 3.0, 100
    sq_pos, sq_yaw = [], []
    for seed in range(runs):
        cfg = TrackingCameraConfig(pos_drift_m_per_sqrt_s=sigma_p,
                                   yaw_drift_rad_per_sqrt_s=sigma_yaw, seed=seed)
        cam, _ = _drift_run(cfg, duration_s, model, data)
        drift_pos, drift_yaw = cam.drift
        sq_pos.extend(drift_pos**2)
        sq_yaw.append(drift_yaw**2)
    assert np.mean(sq_pos) == pytest.approx(sigma_p**2 * duration_s, rel=0.25)
    assert np.mean(sq_yaw) == pytest.approx(sigma_yaw**2 * duration_s, rel=0.45)


def test_white_noise_statistics_and_determinism():
    model, data = moving_body_world()
    cfg = TrackingCameraConfig(pos_noise_m=0.01, lin_vel_noise_mps=0.05, ang_vel_noise_radps=0.02,
                               rot_noise_rad=0.01, seed=11)
    _, a = _drift_run(cfg, 20.0, model, data)
    pos_err = np.array([o.position_m for o in a]) - [1.0, 2.0, 1.0]
    vel_err = np.array([o.lin_vel_world_mps for o in a]) - [0.5, -0.2, 0.0]
    assert pos_err.std() == pytest.approx(0.01, rel=0.1)
    assert vel_err.std() == pytest.approx(0.05, rel=0.1)
    assert all(abs(np.linalg.norm(o.orientation_wxyz) - 1.0) < 1e-9 for o in a)
    _, b = _drift_run(cfg, 20.0, model, data)
    assert all(x == y for x, y in zip(a, b))
    _, c = _drift_run(TrackingCameraConfig(pos_noise_m=0.01, seed=12), 1.0, model, data)
    assert not np.allclose(c[5].position_m, a[5].position_m)


def test_to_odom_frame_applies_the_drift():
    model, data = moving_body_world()
    cfg = TrackingCameraConfig(pos_drift_m_per_sqrt_s=0.05, yaw_drift_rad_per_sqrt_s=0.05, seed=2)
    cam, samples = _drift_run(cfg, 5.0, model, data)
    T_true = np.eye(4)
    T_true[:3, 3] = [1.0, 2.0, 1.0]
    T_true[:3, :3] = optical_rotation(0.4, 0.0) @ optical_rotation(0.0, 0.0).T
    T_odom = cam.to_odom_frame(T_true)
    assert np.allclose(T_odom[:3, 3], samples[-1].position_m)  # noise-free: same as measured
    with pytest.raises(ValueError, match="backwards"):
        cam.measure(data, 1.0)


def test_open3d_backend_matches_mujoco_backend():
    from pathlib import Path

    from simworld.worlds import load_scenario

    scenario = load_scenario(Path(__file__).resolve().parents[2] / "scenarios/slopes.toml")
    spec = mujoco.MjSpec()
    add_world(spec, scenario)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    ref = DepthCamera(model)
    fast = DepthCamera(model, DepthCameraConfig(backend="open3d"))
    poses = kinematic_sweep_poses(scenario.route_m, 0.9, math.radians(35.0), 1.0,
                                  terrain_profile=[list(p) for p in scenario.ground.profile_m])
    for T in poses[::4]:
        a, b = ref.render(data, T).depth_m, fast.render(data, T).depth_m
        assert ((a > 0) == (b > 0)).mean() > 0.999  # only grazing rays at edges may differ
        both = (a > 0) & (b > 0)
        assert np.abs(a[both] - b[both]).max() < 1e-4


def test_open3d_backend_refuses_moving_world_geoms():
    spec = mujoco.MjSpec()
    add_world(spec, flat_scenario())
    body = spec.worldbody.add_body(name="crate", pos=[2.0, 0.0, 0.5])
    body.add_freejoint()
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.2, 0.2, 0.2], group=0)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with pytest.raises(ValueError, match="static world"):
        DepthCamera(model, DepthCameraConfig(backend="open3d")).render(data, level_pose())


def test_reported_pose_does_not_move_the_rays():
    model, data = wall_world(2.5)
    cam = DepthCamera(model)
    shifted = level_pose()
    shifted[:3, 3] += [0.7, -0.3, 0.2]
    frame = cam.render(data, level_pose(), T_world_camera_reported=shifted)
    assert np.array_equal(frame.depth_m, cam.render(data, level_pose()).depth_m)
    assert np.array_equal(frame.T_world_camera, shifted)
