"""``python -m ros2_gateway`` on loopback: hcnav messages in, rmw_zenoh keys, CDR, attachments and
liveliness tokens out; a PoseStamped goal (encoded by rosbags) back in as ``nav/goal``.

Own ports, multicast scouting off. The test plays the hcnav hosts on one session (the gateway
connects to it) and a ROS 2 machine on another (it connects to the gateway's ROS 2 side)."""

import itertools
import math
import signal
import time

import pytest
import zenoh

import messages as m
from messages.samples import sample_messages
from ros2_gateway import rmw_zenoh as rz
from tests.ros2.gateway_helpers import REPO, Collector, plain_session, pose_stamped_cdr, start_gateway, stop
from tests.ros2.gateway_helpers import wait_for as _wait

pytestmark = pytest.mark.serial

SAMPLES = sample_messages()
STAMP0 = 1_765_000_000.0


@pytest.fixture
def gateway(port_base):
    hcnav_ep, ros_ep = f"tcp/127.0.0.1:{port_base}", f"tcp/127.0.0.1:{port_base + 1}"
    hosts = plain_session([hcnav_ep], [])
    proc = start_gateway(REPO / "deploy/loopback/ros2_gateway.json5", "--listen", "", "--connect", hcnav_ep,
                         "--ros2-listen", ros_ep, "--domain-id", "3")
    ros = plain_session([], [ros_ep])
    try:
        yield hosts, ros, proc
    finally:
        stop(proc)
        ros.close()
        hosts.close()


def test_daemon_publishes_on_rmw_zenoh_keys_and_forwards_goals(gateway, store):
    hosts, ros, proc = gateway
    data, tokens = Collector(), Collector()
    subs = [ros.declare_subscriber("3/**", data),
            ros.liveliness().declare_subscriber("@ros2_lv/3/**", tokens, history=True)]
    goals, events = Collector(), Collector()
    subs += [hosts.declare_subscriber("hcnav/cassie/nav/goal", goals),
             hosts.declare_subscriber("hcnav/cassie/events", events)]
    odom_pub = hosts.declare_publisher("hcnav/cassie/state/odom")
    cmd_pub = hosts.declare_publisher("hcnav/cassie/control/cmd")
    seq = itertools.count()
    odom_key = rz.topic_key(3, "/odom", "nav_msgs/msg/Odometry")
    cmd_key = rz.topic_key(3, "/walking_cmd", "geometry_msgs/msg/TwistStamped")

    def feed() -> None:
        n = next(seq)
        odom_pub.put(m.encode(SAMPLES["hcnav.Odometry"], stamp_s=STAMP0 + 0.1 * n, seq=n, source="robot_host"))
        cmd_pub.put(m.encode(SAMPLES["hcnav.WalkCommand"], stamp_s=STAMP0 + 0.1 * n, seq=n, source="planning_host"))

    try:
        assert _wait(lambda: (feed(), {odom_key, cmd_key} <= data.keys())[1], 20.0), \
            (data.keys(), proc.poll())
        # payload: CDR that rosbags decodes to the hcnav message
        payload, att, _ = data.get(odom_key)[-1]
        odom = store.deserialize_cdr(payload, "nav_msgs/msg/Odometry")
        assert (odom.header.frame_id, odom.child_frame_id) == ("odom", "base_link")
        assert odom.pose.pose.position.x == SAMPLES["hcnav.Odometry"].position_m[0]
        stamp = odom.header.stamp.sec + odom.header.stamp.nanosec * 1e-9
        assert STAMP0 <= stamp < STAMP0 + 0.1 * next(seq)
        cmd = store.deserialize_cdr(data.get(cmd_key)[-1][0], "geometry_msgs/msg/TwistStamped")
        assert cmd.twist.linear.x == SAMPLES["hcnav.WalkCommand"].vx_mps
        # attachment: rmw_zenoh's (sequence numbers count up, stamps are wall-clock ns)
        atts = [rz.parse_attachment(a) for _, a, _ in data.get(odom_key)]
        assert [s for s, _, _ in atts] == list(range(atts[0][0], atts[0][0] + len(atts)))
        assert abs(atts[-1][1] * 1e-9 - time.time()) < 30.0
        # liveliness: the node and one publisher token per topic, each naming its key's type and hash
        assert _wait(lambda: any("/NN/" in k for k in tokens.keys()))
        keys = tokens.keys()
        (node,) = [k for k in keys if "/NN/" in k]
        parts = node.split("/")
        assert parts[:2] == ["@ros2_lv", "3"] and parts[5:] == ["NN", "%", "%", "hcnav_gateway"]
        session_id = parts[2]
        ident = rz.NodeIdentity(3, session_id, "hcnav_gateway")
        pubs = {k.split("/")[9]: k for k in keys if "/MP/" in k}
        assert {"%odom", "%tf", "%map", "%grid_map", "%plan", "%local_plan", "%depth%image", "%depth%camera_info", "%walking_cmd",
                "%walking_height", "%clock"} == set(pubs)
        odom_token = pubs["%odom"]
        entity_id = int(odom_token.split("/")[4])
        assert odom_token == ident.entity_token(entity_id, "MP", "/odom", "nav_msgs/msg/Odometry", rz.qos_keyexpr(depth=1))
        assert atts[-1][2] == rz.gid(odom_token)
        assert pubs["%depth%image"].endswith("/2::,1:,:,:,,")  # best effort, as hcnav sends depth
        (goal_sub,) = [k for k in keys if "/MS/" in k]
        assert "/%goal_pose/geometry_msgs::msg::dds_::PoseStamped_/" in goal_sub

        # a goal from ROS 2 (RViz's 2D Goal Pose), then one in the wrong frame
        def pose_stamped(frame: str, x: float, y: float, yaw: float) -> bytes:
            return pose_stamped_cdr(store, frame, x, y, (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)))

        goal_key = rz.topic_key(3, "/goal_pose", "geometry_msgs/msg/PoseStamped")
        goal_pub = ros.declare_publisher(goal_key)
        gid = rz.gid("test")
        assert _wait(lambda: (goal_pub.put(pose_stamped("odom", 7.5, -1.25, 0.5),
                                           attachment=rz.attachment(1, time.time_ns(), gid)),
                              bool(goals.get("hcnav/cassie/nav/goal")))[1])
        env = m.decode(goals.get("hcnav/cassie/nav/goal")[0][0], m.Goal)
        assert (env.body.x_m, env.body.y_m) == (7.5, -1.25) and env.body.yaw_rad == pytest.approx(0.5)
        assert env.header.source == "ros2_gateway"
        goal_pub.put(pose_stamped("map", 1.0, 1.0, 0.0))
        assert _wait(lambda: any(m.decode(p, m.Event).body.kind is m.EventKind.GOAL_REJECTED
                                 for p, _, _ in events.get("hcnav/cassie/events")))
        time.sleep(0.2)
        forwarded = [m.decode(p, m.Goal).body.x_m for p, _, _ in goals.get("hcnav/cassie/nav/goal")]
        assert set(forwarded) == {7.5}  # the refused goal went nowhere

        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=10)
        assert proc.returncode == 0, out.decode(errors="replace")[-2000:]
        # its tokens go with it: ROS 2 sees the node leave
        assert _wait(lambda: any(kind == zenoh.SampleKind.DELETE for _, _, kind in tokens.get(node)), 5.0)
    finally:
        for sub in subs:
            sub.undeclare()
