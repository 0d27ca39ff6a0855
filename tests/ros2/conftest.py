"""rosbags as the independent ROS 2 implementation: its own message store (Jazzy) plus the
grid_map_msgs types, registered from the schema text the gateway writes into recordings."""

import pytest
from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # a test dependency (pyproject)

from ros2_gateway.msgdefs import TYPES

GRID_MAP_TYPES = ("grid_map_msgs/msg/GridMapInfo", "grid_map_msgs/msg/GridMap")


def rosbags_store():
    store = get_typestore(Stores.ROS2_JAZZY)
    extra = {}
    for name in GRID_MAP_TYPES:
        body = TYPES.schema_text(name).split("=" * 80)[0]
        extra.update(get_types_from_msg(body, name))
    store.register(extra)
    return store


@pytest.fixture(scope="session")
def store():
    return rosbags_store()
