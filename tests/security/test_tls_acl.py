"""The secure configs on loopback: who can make the robot move, and who is refused (issue 9).

The robot side is the real daemon path (``run_node`` with the shipped secure robot_host config) and
a node that records every ``control/cmd`` it is handed. Intruders are plain Zenoh sessions that
connect to the hosts' TLS ports without the access-control section (an attacker writes their own
config): without a valid certificate they never get a link, and with a certificate of the wrong host
their messages are dropped by the receiving host's access control. Each refusal is checked against an
identical message from the rightful publisher that does arrive.
"""

import itertools
import json
import socket
import threading
import time

import pytest
import zenoh

import messages as m
from runtime.node import Node
from hcnav.operator_tools import alive_hosts
from runtime.secure import SUBSCRIBERS, secure_loopback_config, tls_section
from runtime.zenoh_runtime import declare_publisher, open_session, put, run_node
from messages.samples import sample_messages
from tests.waiting import wait_for

pytestmark = pytest.mark.serial

ROBOT = "cassie"
SAMPLES = sample_messages()
_SEQ = itertools.count(1)
SETTLE_S = 0.6     # declarations reach the peers
DELIVER_S = 3.0    # upper bound for a message that should arrive


def _free_port_base(n: int = 4) -> int:
    """A base with ``n`` consecutive free loopback ports (asked of the OS, no randomness)."""
    for _ in range(50):
        with socket.socket() as probe:
            probe.bind(("127.0.0.1", 0))
            base = probe.getsockname()[1]
        socks = [socket.socket() for _ in range(n)]
        try:
            for i, sock in enumerate(socks):
                sock.bind(("127.0.0.1", base + i))
            return base
        except (OSError, OverflowError):
            continue
        finally:
            for sock in socks:
                sock.close()
    raise RuntimeError(f"no {n} consecutive free loopback ports")


class CommandRecorder(Node):
    """robot_host's side of the wire: every command and liveliness change it is handed."""

    host = "robot_host"

    def __init__(self) -> None:
        self.commands: list[m.Header] = []
        self.hosts: list[tuple[str, bool]] = []

    def setup(self, ctx) -> None:
        ctx.subscribe("control/cmd", lambda msg, head: self.commands.append(head))
        ctx.on_hosts(lambda host, alive: self.hosts.append((host, alive)))


def _host_session(host: str, port_base: int, cert_dir, listen: list[int] | None = None,
                  connect: list[int] | None = None) -> zenoh.Session:
    """A session from the shipped secure config of ``host``, optionally on other port offsets."""
    eps = (lambda offsets: None if offsets is None  # noqa: E731
           else [f"tls/127.0.0.1:{port_base + i}" for i in offsets])
    config = secure_loopback_config(host, port_base, cert_dir).with_endpoints(eps(listen), eps(connect))
    return open_session(config.zenoh)


def _intruder_zenoh(port_base: int, tls: dict | None, proto: str = "tls") -> dict:
    conf = {"mode": "peer", "listen": {"endpoints": []},
            "connect": {"endpoints": [f"{proto}/127.0.0.1:{port_base + i}" for i in range(3)]},
            "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}}}
    if tls is not None:
        conf["transport"] = {"link": {"tls": tls}}
    return conf


def _wait(predicate, timeout_s: float = DELIVER_S) -> bool:
    return wait_for(predicate, timeout_s, poll_s=0.02)


def _publish(session: zenoh.Session, name: str, source: str, n: int = 5) -> set[int]:
    """Put ``n`` valid messages of topic ``name`` claiming ``source``; returns their sequence numbers."""
    topic = m.topic(name)
    pub = declare_publisher(session, topic, topic.key(ROBOT, host=source))
    seqs = set()
    for _ in range(n):
        seq = next(_SEQ)
        put(pub, m.encode(SAMPLES[topic.message.SCHEMA], stamp_s=time.time(), seq=seq, source=source))
        seqs.add(seq)
        time.sleep(0.02)
    pub.undeclare()
    return seqs


class SeqSink:
    """A plain subscriber that records the sequence numbers of what it receives."""

    def __init__(self, session: zenoh.Session, key: str) -> None:
        self.seqs: set[int] = set()
        self._sub = session.declare_subscriber(key, lambda s: self.seqs.add(
            m.decode(s.payload.to_bytes()).header.seq))

    def close(self) -> None:
        self._sub.undeclare()


@pytest.fixture(scope="module")
def deployment(cert_dirs):
    """The three hosts on ports base..base+2 (robot_host under run_node), a second robot_host session
    for its topics on base+3, and the operator connecting to all four."""
    base, good = _free_port_base(), cert_dirs["good"]
    recorder, stop, ready = CommandRecorder(), threading.Event(), threading.Event()
    robot = threading.Thread(target=run_node, daemon=True,
                             args=(recorder, secure_loopback_config("robot_host", base, good), stop, ready))
    robot.start()
    assert ready.wait(10.0), "robot_host did not start"
    sessions = {h: _host_session(h, base, good) for h in ("perception_host", "planning_host")}
    sessions["robot_aux"] = _host_session("robot_host", base, good, listen=[3], connect=[1, 2])
    sessions["operator"] = _host_session("operator", base, good, connect=[0, 1, 2, 3])
    try:
        for name, s in sessions.items():
            assert _wait(lambda s=s: len(list(s.info.peers_zid())) >= 3, 10.0), f"{name} not connected"
        yield {"base": base, "certs": cert_dirs, "recorder": recorder, "s": sessions}
    finally:
        for s in sessions.values():
            s.close()
        stop.set()
        robot.join(5.0)


def _planning_commands_arrive(deployment) -> set[int]:
    sent = _publish(deployment["s"]["planning_host"], "control/cmd", "planning_host")
    got = lambda: sent <= {h.seq for h in deployment["recorder"].commands}  # noqa: E731
    assert _wait(got), "planning_host's own commands did not reach robot_host"
    return sent


UNCERTIFIED = {
    "no_certificate": lambda certs: {"root_ca_certificate": str(certs["good"] / "ca.pem")},
    "certificate_of_another_ca": lambda certs: tls_section("planning_host", certs["foreign"]),
    "plain_tcp": None,
}


@pytest.mark.parametrize("case", sorted(UNCERTIFIED))
def test_peer_without_valid_certificate_cannot_make_the_robot_move(deployment, case):
    make_tls = UNCERTIFIED[case]
    conf = (_intruder_zenoh(deployment["base"], None, proto="tcp") if make_tls is None
            else _intruder_zenoh(deployment["base"], make_tls(deployment["certs"])))
    intruder = zenoh.open(zenoh.Config.from_json5(json.dumps(conf)))
    try:
        time.sleep(SETTLE_S)
        assert list(intruder.info.peers_zid()) == [], f"{case}: a link was accepted"
        forged = _publish(intruder, "control/cmd", "planning_host", n=10)  # claims to be the planner
        sent = _planning_commands_arrive(deployment)
        received = {h.seq for h in deployment["recorder"].commands}
        assert not forged & received, f"{case}: robot_host was handed a forged command"
        assert sent <= received
    finally:
        intruder.close()


OUT_OF_RIGHTS = [  # (topic, certified intruder, rightful publisher, receiving host)
    ("control/cmd", "perception_host", "planning_host", "robot_host"),
    ("control/cmd", "operator", "planning_host", "robot_host"),
    ("state/odom", "perception_host", "robot_host", "planning_host"),
    ("map/grid", "robot_host", "perception_host", "planning_host"),
    ("nav/goal", "perception_host", "operator", "planning_host"),
]


@pytest.mark.parametrize("name,intruder_host,owner,receiver", OUT_OF_RIGHTS)
def test_certified_host_publishing_outside_its_rights_is_refused(deployment, name, intruder_host,
                                                                  owner, receiver):
    certs, base, s = deployment["certs"], deployment["base"], deployment["s"]
    intruder = zenoh.open(zenoh.Config.from_json5(json.dumps(
        _intruder_zenoh(base, tls_section(intruder_host, certs["good"])))))
    sink = None if receiver == "robot_host" else SeqSink(s[receiver], m.topic(name).key(ROBOT))
    try:
        assert _wait(lambda: len(list(intruder.info.peers_zid())) == 3, 5.0), "intruder not linked"
        time.sleep(SETTLE_S)
        forged = _publish(intruder, name, owner, n=10)
        if receiver == "robot_host":
            sent = _planning_commands_arrive(deployment)
            received = {h.seq for h in deployment["recorder"].commands}
        else:
            owner_session = s["robot_aux" if owner == "robot_host" else owner]
            sent = _publish(owner_session, name, owner)
            assert _wait(lambda: sent <= sink.seqs), f"{owner}'s own {name} did not reach {receiver}"
            received = set(sink.seqs)
        assert not forged & received, f"{intruder_host} delivered {name} to {receiver}"
        assert sent <= received
    finally:
        if sink is not None:
            sink.close()
        intruder.close()


def test_forged_liveliness_token_is_refused_and_own_token_accepted(deployment, cert_dirs):
    intruder = zenoh.open(zenoh.Config.from_json5(json.dumps(
        _intruder_zenoh(deployment["base"], tls_section("perception_host", cert_dirs["good"])))))
    tokens = []
    try:
        tokens = [intruder.liveliness().declare_token(m.alive_key(ROBOT, h))
                  for h in ("planning_host", "perception_host")]
        hosts = deployment["recorder"].hosts
        assert _wait(lambda: ("perception_host", True) in hosts), "own token not seen by robot_host"
        time.sleep(SETTLE_S)
        assert ("planning_host", True) not in hosts, "perception_host passed itself off as the planner"
    finally:
        for token in tokens:
            token.undeclare()
        intruder.close()


def test_secure_hosts_carry_the_topic_table_and_nothing_more(deployment):
    """Every topic reaches each listed subscriber and the operator; other hosts' subscriptions are refused."""
    s = deployment["s"]
    session_of = {"robot_host": s["robot_aux"], "perception_host": s["perception_host"],
                  "planning_host": s["planning_host"], "operator": s["operator"]}
    monitor = SeqSink(s["operator"], f"hcnav/{ROBOT}/**")
    sinks = {(name, host): SeqSink(session_of[host], m.topic(name).key(ROBOT, host="*"))
             for name in m.TOPICS for host in session_of if host != "operator"}
    try:
        time.sleep(SETTLE_S)
        sent = {}
        for name, topic in m.TOPICS.items():
            owner = "perception_host" if topic.publisher == "any" else topic.publisher
            sent[name] = (owner, _publish(session_of[owner], name, owner, n=2))
        expected = {(name, host) for (name, host) in sinks if host in SUBSCRIBERS[name]}
        assert _wait(lambda: all(sent[n][1] <= sinks[n, h].seqs for n, h in expected)), \
            [k for k in expected if not sent[k[0]][1] <= sinks[k].seqs]
        all_sent = set().union(*(seqs for _, seqs in sent.values()))
        assert _wait(lambda: all_sent <= monitor.seqs), "the operator's monitor missed messages"
        refused = [(n, h) for (n, h) in sinks if h not in SUBSCRIBERS[n] and h != sent[n][0]]
        assert refused, "the table refuses some subscriptions"
        leaked = [(n, h) for (n, h) in refused if sinks[n, h].seqs & sent[n][1]]
        assert leaked == []
        assert "robot_host" in alive_hosts(s["operator"], ROBOT)
    finally:
        monitor.close()
        for sink in sinks.values():
            sink.close()
