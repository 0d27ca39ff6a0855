"""The gateway's rights in the secure deployment: it reads what it maps and puts only goals."""

import pytest

from runtime import secure as sec
from runtime.config import DEPLOY_DIR, load_host_config
from ros2_gateway.mapping import SOURCES
from ros2_gateway.params import GatewayParams


def test_gateway_reads_exactly_the_mapped_topics():
    assert {t for t, hosts in sec.SUBSCRIBERS.items() if "ros2_gateway" in hosts} == set(SOURCES)


def test_gateway_puts_only_goals_events_and_its_health():
    assert sorted(sec.publish_keys("ros2_gateway")) == [
        "hcnav/*/events", "hcnav/*/health/ros2_gateway", "hcnav/*/nav/goal"]
    assert "hcnav/*/control/cmd" not in sec.publish_keys("ros2_gateway")


@pytest.mark.parametrize("layout", ["loopback", "lab"])
def test_shipped_configs_load(layout):
    for path in (DEPLOY_DIR / layout / "ros2_gateway.json5", sec.secure_config_path("ros2_gateway", layout)):
        config = load_host_config(path)
        params = GatewayParams.from_dict(config.params)
        assert config.host == "ros2_gateway" and params.node_name == "hcnav_gateway"
        assert params.ros2_zenoh["scouting"]["multicast"]["enabled"] is False
    secure = load_host_config(sec.secure_config_path("ros2_gateway", layout)).zenoh
    assert all(ep.startswith("tls/") for ep in secure["connect"]["endpoints"])
    assert secure["access_control"] == sec.access_control()


@pytest.mark.parametrize("raw, match", [
    ({"domain_id": 300}, "domain_id"),
    ({"namespace": "cassie"}, "absolute"),
    ({"forward": ["state/robot"]}, "no ROS 2 mapping"),
    ({"frames": {"world": "/odom"}}, "tf frame"),
    ({"frames": {"planet": "mars"}}, "planet"),
    ({"colour": "red"}, "colour"),
    ({"accept_goals": "yes"}, "accept_goals"),
])
def test_bad_params_are_refused(raw, match):
    with pytest.raises(ValueError, match=match):
        GatewayParams.from_dict(raw)


def test_hcnav_up_ros2_command():
    from hcnav.up import host_command, ros2_gateway_args

    cmd = host_command("ros2_gateway", 31000, ros2_gateway_args(31000))
    assert cmd[1:5] == ["-m", "ros2_gateway", "--config", str(DEPLOY_DIR / "loopback" / "ros2_gateway.json5")]
    opts = dict(zip(cmd[5::2], cmd[6::2]))
    assert opts == {"--listen": "", "--ros2-listen": "tcp/127.0.0.1:31003",
                    "--connect": "tcp/127.0.0.1:31000,tcp/127.0.0.1:31001,tcp/127.0.0.1:31002"}
