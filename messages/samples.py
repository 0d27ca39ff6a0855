"""One deterministic example of every message, for golden wire fixtures, tests and benchmarks."""

from __future__ import annotations

import numpy as np

from messages import types as t


def _depth(height: int, width: int) -> np.ndarray:
    v, u = np.mgrid[0:height, 0:width]
    depth = (1.0 + 0.01 * u + 0.02 * v).astype(np.float32)
    depth[0, 0] = 0.0  # no return
    return depth


def sample_messages(depth_shape: tuple[int, int] = (12, 16)) -> dict[str, object]:
    """Map schema name -> an example message. Arrays are small unless ``depth_shape`` says else."""
    pose = np.eye(4)
    pose[:3, 3] = [0.1, -0.2, 1.25]
    states = np.tile(np.array([0.0, 0.0, 0.95, 0.0, 0.3, 0.0, 0.0, 0.0]), (7, 1))
    states[:, 0] = np.linspace(0.0, 0.15, 7)
    return {
        "hcnav.DepthFrame": t.DepthFrame(
            depth_m=_depth(*depth_shape), fx_px=110.0, fy_px=108.5, cx_px=depth_shape[1] / 2,
            cy_px=depth_shape[0] / 2, T_world_camera=pose, min_range_m=0.3, max_range_m=6.0),
        "hcnav.Odometry": t.Odometry(
            position_m=np.array([1.0, 2.0, 1.0]), orientation_wxyz=np.array([1.0, 0.0, 0.0, 0.0]),
            lin_vel_world_mps=np.array([0.5, 0.0, 0.0]), ang_vel_body_radps=np.array([0.0, 0.0, 0.1])),
        "hcnav.RobotState": t.RobotState(
            walking_height_m=0.95, vel_heading_mps=np.array([0.4, -0.05]), yaw_rad=0.25,
            yaw_rate_radps=0.05, gait_phase=0.375, stance_leg=t.StanceLeg.LEFT,
            mode=t.ControllerMode.WALKING, fallen=False, last_cmd=np.array([0.4, 0.0, 0.95, 0.0]),
            ground_slope_deg=2.5),
        "hcnav.MapGrid": t.MapGrid(
            origin_xy_m=np.array([-10.0, -10.0]), resolution_m=0.5,
            admissible_height_m=np.array([[np.inf, 0.75], [0.2, np.inf]], dtype=np.float32),
            cell_class=np.array([[1, 2], [3, 0]], dtype=np.uint8), depth_stamp_s=12.5),
        "hcnav.MapVoxels": t.MapVoxels(
            origin_m=np.array([-10.0, -10.0, -1.0]), voxel_size_m=0.1,
            index_xyz=np.array([[100, 100, 15], [101, 100, 15], [120, 95, 30]], dtype=np.int16),
            nearest_to_m=np.array([0.1, -0.2, 1.25]), occupied_count=5, depth_stamp_s=12.5),
        "hcnav.Goal": t.Goal(x_m=8.0, y_m=0.5, yaw_rad=None),
        "hcnav.GlobalPath": t.GlobalPath(
            status=t.PathStatus.OK, waypoints_xy_m=np.array([[0.0, 0.0], [0.5, 0.5], [1.0, 0.5]]),
            local_goal_xy_m=np.array([0.7, 0.5]), goal_xy_m=np.array([1.0, 0.5]), cost=1.9),
        "hcnav.LocalPlan": t.LocalPlan(
            status=t.PlanStatus.OK, t_s=np.linspace(10.0, 10.5, 7), states=states,
            inputs=np.zeros((7, 4)), footholds_xy_m=np.array([[0.05, 0.1]]), target=states[-1],
            h_min_m=1.0, solve_time_s=0.12, solver="ipopt"),
        "hcnav.ReactivePlan": t.ReactivePlan(
            status=t.PlanStatus.OK, t_s=np.linspace(10.0, 10.5, 7), states=states,
            inputs=np.zeros((7, 4)), target=states[-1], solve_time_s=0.012, solver="ipopt"),
        "hcnav.WalkCommand": t.WalkCommand(vx_mps=0.3, vy_mps=-0.1, qz_m=0.9, yaw_rate_radps=0.1,
                                           depth_stamp_s=12.5, state_stamp_s=13.05),
        "hcnav.Clock": t.Clock(sim_time_s=12.5, real_time_factor=0.8),
        "hcnav.Event": t.Event(kind=t.EventKind.COLLISION, severity=t.Severity.ERROR,
                               detail="sensor head touched arch slab", event_time_s=3.25,
                               geoms=("robot/sensor_head", "world/arch/slab")),
        "hcnav.Health": t.Health(host="planning_host", uptime_s=12.0, rates_hz={"reactive": 10.0},
                                 overruns={"reactive": 0}, counters={"dropped/map/grid": 1}),
    }
