"""Every gateway payload, decoded by rosbags (an independent CDR implementation), field by field
against the hcnav message it came from."""

import math

import numpy as np
import pytest

import messages as m
from messages.samples import sample_messages
from ros2_gateway import cdr
from ros2_gateway.mapping import (Frames, GoalRejected, MappingError, goal_from_ros, quat_matrix,
                                  ros_time, to_ros)
from tests.ros2.gateway_helpers import pose_stamped_cdr

SAMPLES = sample_messages()
STAMP_S = 1_765_000_123.25
FRAMES = Frames()


def _decoded(store, topic_name, msg, stamp_s=STAMP_S):
    """{ros topic: rosbags-decoded message} of one hcnav message; also checks our own decoder
    agrees with rosbags and that rosbags re-encodes to the same bytes."""
    out = {}
    for ros_topic, type_name, value in to_ros(topic_name, msg, stamp_s, FRAMES):
        data = cdr.serialize(type_name, value)
        decoded = store.deserialize_cdr(data, type_name)
        assert store.serialize_cdr(decoded, type_name).tobytes() == data
        ours = cdr.deserialize(type_name, data)
        assert set(ours) == set(value)
        out.setdefault(ros_topic, []).append(decoded)
    return {k: v[0] if len(v) == 1 else v for k, v in out.items()}


def _stamp(h, stamp_s=STAMP_S, frame=None):
    assert h.stamp.sec + h.stamp.nanosec * 1e-9 == pytest.approx(stamp_s, abs=1e-9)
    if frame is not None:
        assert h.frame_id == frame


def _vec(v, expected):
    np.testing.assert_allclose([v.x, v.y, v.z], expected, atol=1e-12)


def _quat_wxyz(q):
    return np.array([q.w, q.x, q.y, q.z])


def test_odometry_and_tf(store):
    msg = m.Odometry(position_m=np.array([1.0, 2.0, 1.0]),
                     orientation_wxyz=np.array([math.cos(0.3), 0.0, 0.0, math.sin(0.3)]),
                     lin_vel_world_mps=np.array([0.5, 0.2, -0.1]), ang_vel_body_radps=np.array([0.01, -0.02, 0.1]))
    out = _decoded(store, "state/odom", msg)
    odom = out["odom"]
    _stamp(odom.header, frame="odom")
    assert odom.child_frame_id == "base_link"
    _vec(odom.pose.pose.position, msg.position_m)
    np.testing.assert_allclose(_quat_wxyz(odom.pose.pose.orientation), msg.orientation_wxyz)
    # nav_msgs/Odometry: twist in the child frame
    _vec(odom.twist.twist.linear, quat_matrix(msg.orientation_wxyz).T @ msg.lin_vel_world_mps)
    lin = odom.twist.twist.linear
    assert math.hypot(lin.x, lin.y) == pytest.approx(math.hypot(0.5, 0.2))
    _vec(odom.twist.twist.angular, msg.ang_vel_body_radps)
    assert odom.pose.covariance.shape == (36,) and not odom.pose.covariance.any()
    (tf,) = out["tf"].transforms
    _stamp(tf.header, frame="odom")
    assert tf.child_frame_id == "base_link"
    _vec(tf.transform.translation, msg.position_m)
    np.testing.assert_allclose(_quat_wxyz(tf.transform.rotation), msg.orientation_wxyz)


def test_depth_image_and_camera_tf(store):
    msg = SAMPLES["hcnav.DepthFrame"]
    out = _decoded(store, "sensors/depth", msg)
    img = out["depth/image"]
    _stamp(img.header, frame="camera_depth_optical_frame")
    h, w = msg.depth_m.shape
    assert (img.height, img.width, img.encoding, img.is_bigendian, img.step) == (h, w, "32FC1", 0, 4 * w)
    depth = np.frombuffer(img.data.tobytes(), dtype="<f4").reshape(h, w)
    valid = msg.depth_m > 0
    np.testing.assert_array_equal(depth[valid], msg.depth_m[valid])
    assert np.isnan(depth[~valid]).all() and (~valid).sum() == 1  # REP 118: NaN = no return
    info = out["depth/camera_info"]
    _stamp(info.header, frame="camera_depth_optical_frame")
    assert (info.height, info.width, info.distortion_model) == (h, w, "plumb_bob")
    k = info.k.reshape(3, 3)
    np.testing.assert_array_equal(k, [[msg.fx_px, 0, msg.cx_px], [0, msg.fy_px, msg.cy_px], [0, 0, 1]])
    np.testing.assert_array_equal(info.p.reshape(3, 4)[:, :3], k)
    assert not info.d.any() and not info.p[3::4].any() and (info.r == np.eye(3).reshape(-1)).all()
    # the camera model puts a world point seen by the camera at the pixel the depth frame has it at
    v, u = 5, 9
    z = float(msg.depth_m[v, u])
    ray = np.array([(u - msg.cx_px) / msg.fx_px * z, (v - msg.cy_px) / msg.fy_px * z, z])
    np.testing.assert_allclose((k @ ray)[:2] / z, [u, v])
    (tf,) = out["tf"].transforms
    assert tf.child_frame_id == "camera_depth_optical_frame"
    _vec(tf.transform.translation, msg.T_world_camera[:3, 3])
    np.testing.assert_allclose(quat_matrix(_quat_wxyz(tf.transform.rotation)), msg.T_world_camera[:3, :3],
                               atol=1e-12)


def _grid_msg():
    rng = np.random.default_rng(7)
    classes = rng.integers(0, 4, size=(5, 7)).astype(np.uint8)
    heights = rng.uniform(0.2, 1.5, size=(5, 7)).astype(np.float32)
    heights[classes == 1] = np.inf
    return m.MapGrid(origin_xy_m=np.array([-2.0, -1.5]), resolution_m=0.5, admissible_height_m=heights,
                     cell_class=classes, depth_stamp_s=3.0)


def test_occupancy_grid(store):
    msg = _grid_msg()
    grid = _decoded(store, "map/grid", msg)["map"]
    _stamp(grid.header, frame="odom")
    info = grid.info
    assert (info.width, info.height, info.resolution) == (7, 5, 0.5)
    _vec(info.origin.position, [-2.0, -1.5, 0.0])
    data = grid.data.reshape(5, 7)
    lut = {0: -1, 1: 0, 2: 50, 3: 100}
    for (r, c), cls in np.ndenumerate(msg.cell_class):
        assert data[r, c] == lut[int(cls)]


def test_grid_map_cell_positions(store):
    """Each grid_map cell, located by grid_map's own index rules, holds the hcnav cell at that spot."""
    msg = _grid_msg()
    gm = _decoded(store, "map/grid", msg)["grid_map"]
    _stamp(gm.header, frame="odom")
    res, lx, ly = gm.info.resolution, gm.info.length_x, gm.info.length_y
    assert (res, lx, ly) == (0.5, 3.5, 2.5)
    assert gm.layers == ["admissible_height", "cell_class"] and gm.basic_layers == ["cell_class"]
    assert (gm.outer_start_index, gm.inner_start_index) == (0, 0)
    centre = np.array([gm.info.pose.position.x, gm.info.pose.position.y])
    for layer, source in zip(gm.data, (msg.admissible_height_m, msg.cell_class)):
        dims = layer.layout.dim
        assert [d.label for d in dims] == ["column_index", "row_index"]
        n_rows, n_cols = dims[1].size, dims[0].size  # grid_map matrix: rows along x, columns along y
        assert (n_rows, n_cols) == (7, 5) and dims[0].stride == 35 and dims[1].stride == 7
        for i in range(n_rows):
            for j in range(n_cols):
                value = layer.data[layer.layout.data_offset + j * dims[1].stride + i]  # column-major
                # grid_map: position = centre + (length / 2 - res / 2) - res * index
                x, y = centre + np.array([lx, ly]) / 2 - res / 2 - res * np.array([i, j])
                c, r = int((x - msg.origin_xy_m[0]) // res), int((y - msg.origin_xy_m[1]) // res)
                assert value == pytest.approx(float(source[r, c]))


def test_global_path(store):
    msg = SAMPLES["hcnav.GlobalPath"]
    path = _decoded(store, "nav/global_path", msg)["plan"]
    _stamp(path.header, frame="odom")
    assert len(path.poses) == len(msg.waypoints_xy_m)
    for k, (ps, xy) in enumerate(zip(path.poses, msg.waypoints_xy_m)):
        _stamp(ps.header, frame="odom")
        _vec(ps.pose.position, [xy[0], xy[1], 0.0])
        nxt = msg.waypoints_xy_m[min(k + 1, len(msg.waypoints_xy_m) - 1)]
        prev = msg.waypoints_xy_m[k if k + 1 < len(msg.waypoints_xy_m) else k - 1]
        yaw = math.atan2(nxt[1] - prev[1], nxt[0] - prev[0])
        q = ps.pose.orientation
        assert (q.x, q.y) == (0.0, 0.0)
        assert 2 * math.atan2(q.z, q.w) == pytest.approx(yaw)
    empty = m.GlobalPath(status=m.PathStatus.NO_PATH, waypoints_xy_m=np.zeros((0, 2)),
                         local_goal_xy_m=np.zeros(2), goal_xy_m=np.array([5.0, 0.0]), cost=0.0)
    assert _decoded(store, "nav/global_path", empty)["plan"].poses == []


def test_local_plan(store):
    msg = SAMPLES["hcnav.LocalPlan"]
    path = _decoded(store, "nav/local_plan", msg)["local_plan"]
    _stamp(path.header, frame="odom")
    assert len(path.poses) == len(msg.t_s)
    for ps, t, x in zip(path.poses, msg.t_s, msg.states):
        _stamp(ps.header, stamp_s=t, frame="odom")
        _vec(ps.pose.position, x[:3])  # z: the planned walking height q_z
        assert 2 * math.atan2(ps.pose.orientation.z, ps.pose.orientation.w) == pytest.approx(x[3])


def test_walking_command(store):
    msg = SAMPLES["hcnav.WalkCommand"]
    out = _decoded(store, "control/cmd", msg)
    tw, height = out["walking_cmd"], out["walking_height"]
    _stamp(tw.header, frame="base_footprint")
    _stamp(height.header, frame="base_footprint")
    _vec(tw.twist.linear, [msg.vx_mps, msg.vy_mps, 0.0])
    _vec(tw.twist.angular, [0.0, 0.0, msg.yaw_rate_radps])
    _vec(height.point, [0.0, 0.0, msg.qz_m])


def test_clock(store):
    msg = SAMPLES["hcnav.Clock"]
    clock = _decoded(store, "clock", msg)["clock"]
    assert (clock.clock.sec, clock.clock.nanosec) == (12, 500_000_000)


def test_stamps_round_and_refuse_int32_overflow():
    assert ros_time(1.9999999999) == {"sec": 2, "nanosec": 0}
    assert ros_time(-0.25) == {"sec": -1, "nanosec": 750_000_000}
    with pytest.raises(MappingError):
        ros_time(3e9)
    with pytest.raises(MappingError):
        ros_time(float("nan"))


def _pose_stamped(store, frame="odom", x=3.0, y=-1.0, q=(0.0, 0.0, math.sin(0.4), math.cos(0.4))):
    """A PoseStamped encoded by rosbags, decoded by the gateway."""
    return cdr.deserialize("geometry_msgs/msg/PoseStamped", pose_stamped_cdr(store, frame, x, y, q))


def test_goal_from_pose_stamped(store):
    goal = goal_from_ros(_pose_stamped(store))
    assert (goal.x_m, goal.y_m) == (3.0, -1.0)
    assert goal.yaw_rad == pytest.approx(0.8)
    assert goal_from_ros(_pose_stamped(store, q=(0.0, 0.0, 0.0, 0.0))).yaw_rad is None


@pytest.mark.parametrize("kwargs, reason", [
    ({"frame": "map"}, "frame"),
    ({"x": float("nan")}, "non-finite"),
    ({"x": 1e7}, "out of range"),
])
def test_bad_goals_are_rejected(store, kwargs, reason):
    with pytest.raises(GoalRejected, match=reason):
        goal_from_ros(_pose_stamped(store, **kwargs))


def test_cdr_refuses_bad_values_and_bytes():
    good = {"clock": {"sec": 1, "nanosec": 2}}
    data = cdr.serialize("rosgraph_msgs/msg/Clock", good)
    assert cdr.deserialize("rosgraph_msgs/msg/Clock", data) == good
    with pytest.raises(cdr.CdrError, match="missing"):
        cdr.serialize("rosgraph_msgs/msg/Clock", {"clock": {"sec": 1}})
    with pytest.raises(cdr.CdrError, match="does not fit"):
        cdr.serialize("rosgraph_msgs/msg/Clock", {"clock": {"sec": 1, "nanosec": -1}})
    with pytest.raises(cdr.CdrError, match="truncated"):
        cdr.deserialize("rosgraph_msgs/msg/Clock", data[:-1])
    with pytest.raises(cdr.CdrError, match="header"):
        cdr.deserialize("rosgraph_msgs/msg/Clock", b"\x00\x00\x00\x00" + data[4:])
    with pytest.raises(cdr.CdrError, match="after the end"):
        cdr.deserialize("rosgraph_msgs/msg/Clock", data + b"\x00" * 8)
    with pytest.raises(cdr.CdrError, match="fixed array"):
        cdr.serialize("geometry_msgs/msg/PoseWithCovariance",
                      {"pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
                                "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
                       "covariance": np.zeros(35)})
