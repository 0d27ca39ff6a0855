"""Cassie in the robot host: ``hcnav run --inproc --robot cassie`` walks under the planner's commands.

The corridor test world (scenarios/test/corridor.toml): the planner sends its first command at
about 2.2 s (after a look crouch to 0.67 m) and Cassie walks forward at about 0.3 m/s. The run is
cut 6 s after the goal is sent (about 7.2 s of simulation): in that time Cassie walks more than
1 m towards the goal without a fall or a collision. (Left longer, its lateral sway grows while the
planner corrects it with changing sideways commands, and near 10 s it touches the corridor's wall:
docs/cassie.md.)
"""

import json

from hcnav.run.main import main


def test_inproc_run_cassie_walks_forward_under_planner_commands(tmp_path):
    out = tmp_path / "run"
    code = main(["scenarios/test/corridor.toml", "--inproc", "--robot", "cassie", "--time-limit", "6",
                 "--no-record", "--out", str(out)])
    result = json.loads((out / "result.json").read_text())
    summary = {k: result.get(k) for k in ("robot", "outcome", "falls", "collisions", "final_xy_m", "sim_time_s")}
    assert code == 1, summary   # the goal is 7 m away: not reached in 6 s
    assert result["robot"] == "cassie", summary
    assert result["outcome"] == "timeout", summary   # the time limit ended it
    assert result["falls"] == 0 and result["collisions"] == [], summary
    x, y = result["final_xy_m"]
    # forward along the corridor, from the origin, clear of its walls at +-1.5 m (the lateral
    # sway grows: 0.005 to 0.55 m after 7 s, depending on the planner's first plans; crouched to
    # 0.68 m from 2 s, where its sagittal velocity bias builds up over some seconds: 0.98 m at the
    # end, docs/cassie.md, "Swing damping")
    assert x > 0.8 and abs(y) < 1.0, summary
    assert result["sim_time_s"] > 7.0, summary
    assert result["robot_loop"]["ticks"] >= 14000, summary   # the 2 kHz loop ran throughout


def test_robot_choice_is_checked_and_cassie_carries_the_cameras_on_its_pelvis():
    import mujoco
    import numpy as np
    import pytest

    from robot_host.robot_node import RobotHostParams, RobotSimNode
    from robot_host.robots import check_backend
    from simworld.cameras import pose_from_site

    with pytest.raises(ValueError, match="robot must be one of"):
        RobotHostParams(robot="atlas")
    with pytest.raises(ValueError, match="robot backend 'atlas'"):
        check_backend("atlas")
    assert [check_backend(b) for b in ("sim", "biped", "cassie", "udp:127.0.0.1:25000")]
    node = RobotSimNode(RobotHostParams(robot="cassie"))
    assert node.sim.robot == "cassie" and node.sim.controller.n_motors == 10
    model, data = node.model, node.data
    mujoco.mj_forward(model, data)
    pelvis = model.body("robot/pelvis").id
    cam = pose_from_site(model, data, "robot/depth_camera")
    offset = data.xmat[pelvis].reshape(3, 3).T @ (cam[:3, 3] - data.xpos[pelvis])
    np.testing.assert_allclose(offset, (0.17, 0.0, 0.08), atol=1e-9)
    # looking forward, 20 degrees down
    assert cam[:3, 2] @ (1.0, 0.0, 0.0) == pytest.approx(np.cos(np.radians(20.0)), abs=1e-6)


def test_the_daemon_builds_cassie_from_its_robot_flag():
    import argparse

    import pytest

    from robot_host.bridge_node import RobotBridgeNode
    from robot_host.daemon import make_node
    from robot_host.robot_node import RobotSimNode
    from runtime.config import HostConfig

    def args(robot, udp_port=None):
        return argparse.Namespace(robot=robot, scenario=None, rtf=None, udp_port=udp_port)

    config = HostConfig("robot_host", params={"robot": "biped"})
    node = make_node(config, args("cassie"))   # the flag overrides the config's robot
    assert isinstance(node, RobotSimNode) and node.sim.robot == "cassie"
    assert make_node(HostConfig("robot_host", params={"robot": "cassie"}), args("sim")).sim.robot == "cassie"
    bridge = make_node(config, args("cassie-udp:127.0.0.1:25000"))
    assert isinstance(bridge, RobotBridgeNode)
    assert (bridge.robot, bridge.robot_addr, bridge.local_port, bridge.controller.n_motors) == (
        "cassie", ("127.0.0.1", 25000), 25001, 10)
    assert make_node(config, args("udp:127.0.0.1:25000", udp_port=26001)).local_port == 26001
    with pytest.raises(ValueError, match="--udp-port needs"):
        make_node(config, args("cassie", udp_port=26001))
    with pytest.raises(ValueError, match="cassie-udp:HOST:PORT"):
        make_node(config, args("cassie-udp:127.0.0.1"))
