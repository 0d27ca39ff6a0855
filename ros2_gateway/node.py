"""The gateway node: hcnav topics in (as any host subscribes), ROS 2 topics out on rmw_zenoh keys.

It is an ordinary hcnav node on the hcnav session (strict decoding, stale samples dropped, health
reports, the ``alive/ros2_gateway`` token) that owns a second Zenoh session for the ROS 2 side. On
that session it announces itself as one ROS 2 node with a liveliness token per publisher and for the
goal subscription (what ``ros2 node list`` and ``ros2 topic list`` read), and publishes CDR on
rmw_zenoh's keys with rmw_zenoh's attachment.

Goals: a ``geometry_msgs/PoseStamped`` on ``goal_pose`` (RViz's "2D Goal Pose") is queued by the
Zenoh thread; the node's thread hands the newest valid one to hcnav at ``goal_rate_hz``; one that is
not in the world frame, not finite or out of range is refused with a ``goal_rejected`` event (at most
one a second). The subscription
takes any type hash of that type name (Humble's rmw_zenoh writes none), since the layout is the same.
"""

from __future__ import annotations

import queue
import time
from dataclasses import dataclass

import zenoh

import messages as m
from ros2_gateway import cdr
from ros2_gateway import rmw_zenoh as rz
from ros2_gateway.mapping import (GOAL_TOPIC, GOAL_TYPE, ROUTES, GoalRejected, MappingError, goal_from_ros,
                                  to_ros)
from ros2_gateway.msgdefs import dds_type_name
from ros2_gateway.params import GatewayParams
from runtime.node import Context, Node
from runtime.zenoh_runtime import open_session

MAX_PENDING_GOALS = 16
REJECT_EVENT_PERIOD_S = 1.0


@dataclass(frozen=True)
class Entity:
    """One ROS 2 publisher or subscription of the gateway, as rmw_zenoh sees it."""

    kind: str  # MP | MS
    topic: str  # fully qualified ROS 2 name
    type_name: str
    key: str  # the data key expression
    token: str  # the liveliness token
    reliability: str


def ros2_entities(params: GatewayParams, session_id: str) -> tuple[rz.NodeIdentity, list[Entity]]:
    """The gateway's node identity and entities, in declaration order (entity ids from 1)."""
    ident = rz.NodeIdentity(params.domain_id, session_id, params.node_name, params.namespace)
    topics: dict[str, tuple[str, str]] = {}
    for route in ROUTES:
        if route.source in params.forward:
            reliability = m.topic(route.source).reliability
            known = topics.setdefault(route.topic, (route.type_name, reliability))
            if known[1] != reliability:  # tf from two sources: reliable wins
                topics[route.topic] = (route.type_name, "reliable")
    wanted = [("MP", name, type_name, rel) for name, (type_name, rel) in topics.items()]
    if params.accept_goals:
        wanted.append(("MS", GOAL_TOPIC, GOAL_TYPE, "reliable"))
    entities = []
    for entity_id, (kind, name, type_name, reliability) in enumerate(wanted, start=1):
        fq = rz.fully_qualified(params.namespace, name)
        key = rz.topic_key(params.domain_id, fq, type_name)
        if kind == "MS":
            key = key.rsplit("/", 1)[0] + "/*"
        qos = rz.qos_keyexpr(reliability, depth=1 if kind == "MP" else 10)
        entities.append(Entity(kind, fq, type_name, key,
                               ident.entity_token(entity_id, kind, fq, type_name, qos), reliability))
    return ident, entities


class _RosPublisher:
    def __init__(self, session: zenoh.Session, entity: Entity) -> None:
        self.entity = entity
        self.gid = rz.gid(entity.token)
        self.seq = 0
        reliability = (zenoh.Reliability.BEST_EFFORT if entity.reliability == "best_effort"
                       else zenoh.Reliability.RELIABLE)
        self.publisher = session.declare_publisher(entity.key, congestion_control=zenoh.CongestionControl.DROP,
                                                   reliability=reliability)

    def put(self, data: bytes) -> None:
        self.seq += 1
        self.publisher.put(data, attachment=rz.attachment(self.seq, time.time_ns(), self.gid))


class Ros2GatewayNode(Node):
    host = "ros2_gateway"

    def __init__(self, params: GatewayParams) -> None:
        self.params = params
        self.ctx: Context | None = None
        self.session: zenoh.Session | None = None
        self.identity: rz.NodeIdentity | None = None
        self.entities: list[Entity] = []
        self._publishers: dict[str, _RosPublisher] = {}
        self._declared: list = []
        self._goals: queue.Queue[bytes] = queue.Queue(maxsize=MAX_PENDING_GOALS)
        self._goal_pub = None
        self._last_reject_event_s = -float("inf")

    def setup(self, ctx: Context) -> None:
        self.ctx = ctx
        self.session = open_session(self.params.ros2_zenoh)
        self.identity, self.entities = ros2_entities(self.params, str(self.session.info.zid()))
        liveliness = self.session.liveliness()
        self._declared.append(liveliness.declare_token(self.identity.node_token()))
        for entity in self.entities:
            if entity.kind == "MP":
                self._publishers[entity.topic] = pub = _RosPublisher(self.session, entity)
                self._declared.append(pub.publisher)
            else:
                self._declared.append(self.session.declare_subscriber(entity.key, self._on_goal_sample))
                self._goal_pub = ctx.publisher("nav/goal")
                ctx.periodic("goals", self.params.goal_rate_hz, self._forward_goals)
            self._declared.append(liveliness.declare_token(entity.token))
        for source in self.params.forward:
            ctx.subscribe(source, self._handler(source))
        ctx.log.info("ROS 2 node %s%s on domain %d: %d publishers%s", self.identity.namespace.rstrip("/") + "/",
                     self.params.node_name, self.params.domain_id, len(self._publishers),
                     ", goals on " + rz.fully_qualified(self.params.namespace, GOAL_TOPIC)
                     if self.params.accept_goals else "")

    def _handler(self, source: str):
        def on_message(msg, head: m.Header) -> None:
            self.publish(source, msg, head.stamp_s)
        return on_message

    def publish(self, source: str, msg, stamp_s: float) -> None:
        """Map one hcnav message of topic ``source`` and put it on its ROS 2 topics."""
        assert self.ctx is not None
        try:
            outputs = to_ros(source, msg, stamp_s, self.params.frames)
            payloads = [(rz.fully_qualified(self.params.namespace, topic), cdr.serialize(type_name, value))
                        for topic, type_name, value in outputs]
        except (MappingError, cdr.CdrError) as exc:
            self.ctx.stats.count(f"ros2_unmapped/{source}")
            self.ctx._log_limited(f"ros2/{source}", "%s not published to ROS 2: %s", source, exc)
            return
        for fq_topic, data in payloads:
            self._publishers[fq_topic].put(data)
            self.ctx.stats.count(f"ros2_tx{fq_topic}")

    # goals: the Zenoh thread queues, the node thread forwards
    def _on_goal_sample(self, sample: zenoh.Sample) -> None:
        try:
            self._goals.put_nowait(sample.payload.to_bytes())
        except queue.Full:
            pass  # a flood of goals: the first ones wait, the rest are dropped

    def _forward_goals(self, now_s: float) -> None:
        """Hand the newest valid goal received since the last tick to hcnav (so a ROS 2 node that
        publishes goals fast cannot make the planner restart more than ``goal_rate_hz`` times a
        second); refusals are counted, with at most one ``goal_rejected`` event a second."""
        assert self.ctx is not None and self._goal_pub is not None
        newest = None
        while True:
            try:
                data = self._goals.get_nowait()
            except queue.Empty:
                break
            try:
                newest = self._goal(data)
            except GoalRejected as exc:
                self.ctx.stats.count("ros2_goals_rejected")
                self.ctx._log_limited("ros2/goal", "ROS 2 goal refused: %s", exc)
                if now_s - self._last_reject_event_s >= REJECT_EVENT_PERIOD_S:
                    self._last_reject_event_s = now_s
                    self.ctx.event(m.EventKind.GOAL_REJECTED, m.Severity.WARNING, f"ROS 2 goal refused: {exc}")
        if newest is not None:
            self._goal_pub.put(newest)
            self.ctx.stats.count("ros2_goals_forwarded")
            self.ctx.log.info("ROS 2 goal forwarded: x %.2f y %.2f yaw %s", newest.x_m, newest.y_m, newest.yaw_rad)

    def _goal(self, data: bytes) -> m.Goal:
        try:
            value = cdr.deserialize(GOAL_TYPE, data)
        except cdr.CdrError as exc:
            raise GoalRejected(f"not a {dds_type_name(GOAL_TYPE)} payload ({exc})") from None
        return goal_from_ros(value, self.params.frames)

    def close(self) -> None:
        for entity in reversed(self._declared):
            try:
                entity.undeclare()
            except Exception:
                pass
        self._declared.clear()
        if self.session is not None:
            self.session.close()
            self.session = None
