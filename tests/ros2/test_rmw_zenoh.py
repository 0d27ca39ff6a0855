"""Keys, liveliness tokens, QoS strings and type hashes against rmw_zenoh's rules (its design
document's examples) and against published RIHS01 values."""

import pytest

from ros2_gateway import rmw_zenoh as rz
from ros2_gateway.mapping import GOAL_TYPE, ros_topics
from ros2_gateway.msgdefs import TYPES, Registry, dds_type_name

# Hashes published with ROS 2 (rosidl's <Type>.json as rmw_zenoh puts them in its keys): std_msgs
# String from rmw_zenoh's docs/design.md; the others as they appear in rmw_zenoh keys and tokens
# of ROS 2 Jazzy systems.
PUBLISHED = {
    "std_msgs/msg/String": "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
    "geometry_msgs/msg/Twist": "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a",
    "nav_msgs/msg/Odometry": "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0",
    "tf2_msgs/msg/TFMessage": "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
}
STRING_REG = Registry()
STRING_REG.add("std_msgs/msg/String", [("data", "string")])
for _name, _fields in TYPES.fields.items():
    STRING_REG.fields[_name] = _fields
DESIGN_SESSION = "aac3178e146ba6f1fc6e6a4085e77f21"


@pytest.mark.parametrize("name", sorted(PUBLISHED))
def test_type_hash_matches_published_value(name):
    assert STRING_REG.type_hash(name) == PUBLISHED[name]


def test_every_gateway_type_hash_matches_rosbags(store):
    """rosbags computes REP 2016 hashes from its own definitions (grid_map_msgs from our text)."""
    names = set(ros_topics().values()) | {GOAL_TYPE}
    for name in sorted(names) + TYPES.references("grid_map_msgs/msg/GridMap"):
        assert TYPES.type_hash(name) == store.hash_rihs01(name), name


def test_topic_keys_as_in_the_design_document():
    h = PUBLISHED["std_msgs/msg/String"]
    assert rz.topic_key(0, "/chatter", "std_msgs/msg/String", STRING_REG) == \
        f"0/chatter/std_msgs::msg::dds_::String_/{h}"
    assert rz.topic_key(0, rz.fully_qualified("/robot1", "chatter"), "std_msgs/msg/String", STRING_REG) == \
        f"0/robot1/chatter/std_msgs::msg::dds_::String_/{h}"
    assert rz.topic_key(7, "/odom", "nav_msgs/msg/Odometry") == \
        f"7/odom/nav_msgs::msg::dds_::Odometry_/{PUBLISHED['nav_msgs/msg/Odometry']}"
    assert dds_type_name("grid_map_msgs/msg/GridMap") == "grid_map_msgs::msg::dds_::GridMap_"
    with pytest.raises(ValueError):
        rz.topic_key(300, "/odom", "nav_msgs/msg/Odometry")


def test_liveliness_tokens_as_in_the_design_document():
    h = PUBLISHED["std_msgs/msg/String"]
    listener = rz.NodeIdentity(domain_id=2, session_id=DESIGN_SESSION, name="listener")
    assert listener.node_token() == f"@ros2_lv/2/{DESIGN_SESSION}/0/0/NN/%/%/listener"
    assert listener.entity_token(10, "MS", "/chatter", "std_msgs/msg/String", rz.qos_keyexpr(depth=10),
                                 STRING_REG) == \
        f"@ros2_lv/2/{DESIGN_SESSION}/0/10/MS/%/%/listener/%chatter/std_msgs::msg::dds_::String_/{h}/::,10:,:,:,,"
    talker = rz.NodeIdentity(domain_id=2, session_id="8b20917502ee955ac4476e0266340d5c", name="talker")
    assert talker.entity_token(10, "MP", "/chatter", "std_msgs/msg/String", rz.qos_keyexpr(depth=7),
                               STRING_REG).endswith(f"/MP/%/%/talker/%chatter/std_msgs::msg::dds_::String_/{h}/::,7:,:,:,,")
    ns = rz.NodeIdentity(domain_id=0, session_id="ab", name="hcnav_gateway", namespace="/cassie")
    assert ns.node_token() == "@ros2_lv/0/ab/0/0/NN/%/%cassie/hcnav_gateway"
    assert "/%cassie%odom/" in ns.entity_token(3, "MP", rz.fully_qualified("/cassie", "odom"),
                                               "nav_msgs/msg/Odometry", rz.qos_keyexpr())


def test_qos_strings():
    assert rz.qos_keyexpr() == ":" + ":" + ",:,:,:,,"  # everything rmw_zenoh's default
    assert rz.qos_keyexpr(depth=10) == "::,10:,:,:,,"
    assert rz.qos_keyexpr("best_effort", depth=5) == "2::,5:,:,:,,"
    assert rz.qos_keyexpr(durability="transient_local", depth=1) == ":1:,1:,:,:,,"  # /tf_static's
    with pytest.raises(ValueError):
        rz.qos_keyexpr("sometimes")


def test_attachment_layout():
    gid = rz.gid("@ros2_lv/0/ab/0/1/MP/%/%/n/%t/x/RIHS01_0/::,1:,:,:,,")
    att = rz.attachment(5, 1_700_000_000_123_456_789, gid)
    assert len(att) == 8 + 8 + 1 + 16
    assert att[:8] == (5).to_bytes(8, "little") and att[8:16] == (1_700_000_000_123_456_789).to_bytes(8, "little")
    assert att[16] == 16 and att[17:] == gid
    assert rz.parse_attachment(att) == (5, 1_700_000_000_123_456_789, gid)
    with pytest.raises(ValueError):
        rz.parse_attachment(att[:-1])


@pytest.mark.parametrize("bad", ["cassie", "/a//b", "/a/", "/1robot", "/a b"])
def test_bad_namespaces_are_refused(bad):
    with pytest.raises(ValueError):
        rz.namespace(bad)


def test_topic_names():
    assert rz.fully_qualified("/", "depth/image") == "/depth/image"
    assert rz.fully_qualified("/cassie", "/tf") == "/tf"
    with pytest.raises(ValueError):
        rz.fully_qualified("/", "bad-name")
