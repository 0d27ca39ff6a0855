"""The gateway in the secure deployment: mutual TLS with its own certificate (CN ros2_gateway), the
shipped secure config; the hosts' ACL gives it what it maps and lets it put goals, and nothing
else: a session holding the gateway's certificate cannot command the robot."""

import itertools
import shutil
import subprocess
import time

import pytest

import messages as m
from messages.samples import sample_messages
from ros2_gateway import rmw_zenoh as rz
from runtime.secure import secure_config_path, secure_loopback_config, tls_section
from runtime.zenoh_runtime import open_session
from tests.ros2.gateway_helpers import (REPO, Collector, plain_session, pose_stamped_cdr, start_gateway, stop,
                                        wait_for)

pytestmark = pytest.mark.serial

SAMPLES = sample_messages()
SEQ = itertools.count(1)


@pytest.fixture(scope="module")
def certs(tmp_path_factory):
    if shutil.which("openssl") is None:
        pytest.fail("openssl not found: the TLS tests need it (apt-get install openssl)")
    out = tmp_path_factory.mktemp("certs")
    done = subprocess.run(["bash", str(REPO / "scripts/make_certs.sh"), str(out)], capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    return out


def _put(session, name: str, source: str, n: int = 1) -> set[int]:
    topic = m.topic(name)
    pub = session.declare_publisher(topic.key("cassie", host=source))
    seqs = set()
    for _ in range(n):
        seq = next(SEQ)
        pub.put(m.encode(SAMPLES[topic.message.SCHEMA], stamp_s=time.time(), seq=seq, source=source))
        seqs.add(seq)
    pub.undeclare()
    return seqs


def test_gateway_over_tls_reads_odometry_forwards_goals_and_cannot_command(port_base, certs, store):
    robot = open_session(secure_loopback_config("robot_host", port_base, certs).zenoh)
    planning = open_session(secure_loopback_config("planning_host", port_base, certs).zenoh)
    ros_ep = f"tcp/127.0.0.1:{port_base + 3}"
    proc = start_gateway(secure_config_path("ros2_gateway"), "--connect",
                         f"tls/127.0.0.1:{port_base},tls/127.0.0.1:{port_base + 2}", "--ros2-listen", ros_ep,
                         env={"HCNAV_CERT_DIR": str(certs)})
    ros = plain_session([], [ros_ep])
    data, goals, cmds = Collector(), Collector(), Collector()
    subs = [ros.declare_subscriber("0/**", data),
            planning.declare_subscriber("hcnav/cassie/nav/goal", goals),
            robot.declare_subscriber("hcnav/cassie/control/cmd", cmds)]
    intruder = None
    try:
        odom_key = rz.topic_key(0, "/odom", "nav_msgs/msg/Odometry")
        assert wait_for(lambda: (_put(robot, "state/odom", "robot_host"), odom_key in data.keys())[1], 20.0), \
            proc.poll()
        odom = store.deserialize_cdr(data.get(odom_key)[-1][0], "nav_msgs/msg/Odometry")
        assert odom.pose.pose.position.y == SAMPLES["hcnav.Odometry"].position_m[1]

        goal_pub = ros.declare_publisher(rz.topic_key(0, "/goal_pose", "geometry_msgs/msg/PoseStamped"))
        payload = pose_stamped_cdr(store, "odom", 4.0, 0.5)
        assert wait_for(lambda: (goal_pub.put(payload), bool(goals.get("hcnav/cassie/nav/goal")))[1])
        assert m.decode(goals.get("hcnav/cassie/nav/goal")[0][0], m.Goal).body.x_m == 4.0

        # the gateway's certificate gives no command right: robot_host's ACL drops it on ingress
        intruder = open_session({
            "mode": "peer", "listen": {"endpoints": []}, "connect": {"endpoints": [f"tls/127.0.0.1:{port_base}"]},
            "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
            "transport": {"link": {"protocols": ["tls"], "tls": tls_section("ros2_gateway", certs)}}})
        assert wait_for(lambda: len(list(intruder.info.peers_zid())) >= 1)
        time.sleep(0.5)
        forged = _put(intruder, "control/cmd", "planning_host", n=5)
        rightful = set()
        assert wait_for(lambda: (rightful.update(_put(planning, "control/cmd", "planning_host")),
                                 bool(cmds.get("hcnav/cassie/control/cmd")))[1])
        time.sleep(0.3)
        got = {m.decode(p, m.WalkCommand).header.seq for p, _, _ in cmds.get("hcnav/cassie/control/cmd")}
        assert got and got <= rightful and not got & forged
    finally:
        for sub in subs:
            sub.undeclare()
        code = stop(proc)
        for session in (intruder, ros, planning, robot):
            if session is not None:
                session.close()
    assert code == 0, proc.stdout.read().decode(errors="replace")[-2000:]
