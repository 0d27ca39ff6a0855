"""The robot's approach to the incline arch of `slopes`: the grid never over-estimates a ceiling.

The robot's own depth camera (mount and 20 degree tilt from the biped model) moves kinematically
with a level pelvis along y = 0.1 m at 0.35 m/s, 15 frames/s, as in a closed-loop run: standing at
q_z = 1.0 m for 2 s at the start, then crouching to 0.77 m over the first 0.7 m of walking (or
crouched from the start), and walking on to x = 4.0 m, under the arch. The grid is built once a
second (the daemon's rate) and compared with `simworld.world_truth`.

From the standing camera (1.16 m, above the plane of the tilted slab's underside) the slab shows
its front face and its top, never its underside; the top is 0.1 m (the slab's thickness) above
the underside. Counting the top as the ceiling over-estimated the admissible height by 0.10 m and
the robot hit the slab.
"""

import functools
import math

import mujoco
import numpy as np
import pytest

from hcnav.map_tool import perception_config_for, resolve_world
from messages import CellClass
from perception_host.mapper import Mapper
from robot_host import biped_constants as bc
from robot_host.biped_model import build_biped_spec
from simworld.cameras import DepthCamera, DepthCameraConfig, pose_from_site
from simworld.world_truth import ground_truth
from simworld.worlds import load_scenario, terrain_profile, world_model

SPEED_MPS = 0.35
FRAME_RATE_HZ = 15.0
STAND_S = 2.0
CROUCH_OVER_M = 0.7
WALK_QZ_M = 0.77
PATH_Y_M = 0.1
END_X_M = 4.0
OVER_ESTIMATE_TOLERANCE_M = 0.02
ARCH_X_M, ARCH_Y_M = (2.5, 4.5), (-1.0, 1.0)  # cells around the incline arch


@functools.cache
def camera_in_pelvis() -> np.ndarray:
    """T_pelvis_camera (4x4) of the biped model's depth camera."""
    model = build_biped_spec().compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    pelvis = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, bc.PELVIS_BODY)
    T_world_pelvis = np.eye(4)
    T_world_pelvis[:3, :3] = data.xmat[pelvis].reshape(3, 3)
    T_world_pelvis[:3, 3] = data.xpos[pelvis]
    return np.linalg.inv(T_world_pelvis) @ pose_from_site(model, data, bc.DEPTH_CAMERA_SITE)


def pelvis_track(start_qz_m: float):
    """(stamp_s, x, pelvis height above the ground) at FRAME_RATE_HZ until x = END_X_M; a robot
    starting above the walking height stands STAND_S first."""
    stand_s = STAND_S if start_qz_m > WALK_QZ_M else 0.0
    for k in range(int((stand_s + END_X_M / SPEED_MPS) * FRAME_RATE_HZ) + 1):
        t_s = k / FRAME_RATE_HZ
        x_m = SPEED_MPS * max(t_s - stand_s, 0.0)
        blend = min(x_m / CROUCH_OVER_M, 1.0)
        yield t_s, x_m, start_qz_m + (WALK_QZ_M - start_qz_m) * blend


@functools.cache
def approach(start_qz_m: float, noise: bool):
    """Grids built once a second along the approach, with the pelvis x of each, and the truth."""
    scenario = load_scenario(resolve_world("slopes"))
    profile = np.asarray(terrain_profile(scenario), dtype=float)
    model, data = world_model(scenario)
    camera = DepthCamera(model, DepthCameraConfig(noise=noise, seed=3))
    mapper = Mapper(perception_config_for(scenario))
    T_pelvis_camera = camera_in_pelvis()
    grids, next_grid_s = [], 1.0
    for stamp_s, x_m, qz_m in pelvis_track(start_qz_m):
        T_world_pelvis = np.eye(4)
        T_world_pelvis[:3, 3] = (x_m, PATH_Y_M, np.interp(x_m, profile[:, 0], profile[:, 1]) + qz_m)
        frame = camera.render(data, T_world_pelvis @ T_pelvis_camera)
        mapper.integrate(frame.depth_m, frame.fx_px, frame.fy_px, frame.cx_px, frame.cy_px,
                         frame.T_world_camera, stamp_s)
        if stamp_s >= next_grid_s:
            grids.append((x_m, mapper.grid()))
            next_grid_s += 1.0
    grids.append((x_m, mapper.grid()))
    grid = grids[-1][1]
    return grids, ground_truth(scenario, grid.origin_xy_m, grid.resolution_m, grid.shape)


def arch_cells(grid) -> np.ndarray:
    rows, cols = np.indices(grid.shape)
    x = grid.origin_xy_m[0] + (cols + 0.5) * grid.resolution_m
    y = grid.origin_xy_m[1] + (rows + 0.5) * grid.resolution_m
    return (x > ARCH_X_M[0]) & (x < ARCH_X_M[1]) & (y > ARCH_Y_M[0]) & (y < ARCH_Y_M[1])


def test_the_camera_sits_on_the_sensor_head_tilted_down():
    T = camera_in_pelvis()
    assert 0.1 < T[2, 3] < 0.25  # below the top of the 0.25 m sensor head
    assert math.degrees(math.asin(-T[2, 2])) == pytest.approx(20.0, abs=1e-6)


@pytest.mark.parametrize("noise", [False, True])
@pytest.mark.parametrize("start_qz_m", [1.0, WALK_QZ_M])
def test_approach_never_over_estimates_the_arch(start_qz_m, noise):
    grids, truth = approach(start_qz_m, noise)
    true_hc = truth.cell_class == CellClass.HEIGHT_CONSTRAINED
    for x_m, grid in grids:
        near = arch_cells(grid)
        mapped = grid.cell_class
        heights = grid.admissible_height_m.astype(float)
        over = near & true_hc & np.isfinite(heights) & (
            heights > truth.admissible_height_m + OVER_ESTIMATE_TOLERANCE_M)
        assert not over.any(), (f"at x = {x_m:.2f} m: cells {np.argwhere(over).tolist()} "
                                f"report {heights[over]} over {truth.admissible_height_m[over]}")
        hc_free = near & true_hc & (mapped == CellClass.FREE)
        assert not hc_free.any(), f"at x = {x_m:.2f} m: arch cells {np.argwhere(hc_free)} free"
        missed = near & (truth.cell_class == CellClass.OBSTACLE) & ~truth.boundary & (
            (mapped == CellClass.FREE) | (mapped == CellClass.HEIGHT_CONSTRAINED))
        assert not missed.any(), f"at x = {x_m:.2f} m: obstacle cells {np.argwhere(missed)} passable"

    if start_qz_m == WALK_QZ_M:
        return  # crouched, the camera's top ray (+9 deg) never meets the 10 deg underside
    # not vacuous: by the time the robot is under the arch, its front cells are either mapped as
    # height-constrained, passable, at most 0.05 m under the truth, or (an underside this camera,
    # standing at 1.0 m and never crouching to look, did not see from below) unexplored with a
    # finite height that is no over-estimate: the planner crouches and looks before it walks on
    grid = grids[-1][1]
    for y_m in (-0.25, 0.25):
        cell = grid.cell_of((3.25, y_m))
        assert grid.cell_class[cell] in (CellClass.HEIGHT_CONSTRAINED, CellClass.UNEXPLORED)
        if grid.cell_class[cell] == CellClass.HEIGHT_CONSTRAINED:
            assert grid.admissible_height_m[cell] >= truth.admissible_height_m[cell] - 0.05
        else:
            assert np.isfinite(grid.admissible_height_m[cell])
