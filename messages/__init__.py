"""The hcnav wire contract: message types, the msgpack codec and the topic table.

Plain data; imports no host. See ``messages.types`` for every message and ``messages.topics`` for
keys, rates and QoS.
"""

from messages.codec import Envelope, Header, decode, encode, to_jsonable
from messages.errors import DecodeError, EncodeError
from messages.topics import TOPICS, Topic, alive_key, topic
from messages.types import (MAX_VOXELS, CellClass, Clock, ControllerMode, DepthFrame, Event, EventKind,
                            GlobalPath, Goal, Health, LocalPlan, MapGrid, MapVoxels, Odometry,
                            PathStatus, PlanStatus, ReactivePlan, RobotState, Severity, StanceLeg,
                            WalkCommand, yaw_of)

__all__ = [
    "MAX_VOXELS", "CellClass", "Clock", "ControllerMode", "DecodeError", "DepthFrame", "EncodeError",
    "Envelope", "Event", "EventKind", "GlobalPath", "Goal", "Header", "Health", "LocalPlan", "MapGrid",
    "MapVoxels", "Odometry", "PathStatus", "PlanStatus", "ReactivePlan", "RobotState", "Severity",
    "StanceLeg", "TOPICS", "Topic", "WalkCommand", "alive_key", "decode", "encode", "to_jsonable", "topic", "yaw_of",
]
