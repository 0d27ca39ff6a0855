"""Operator verbs that talk to a running robot over Zenoh: ``topics``, ``echo``, ``goal``."""

from __future__ import annotations

import json
import sys
import threading
import time
from dataclasses import dataclass, field

import numpy as np
import zenoh

import messages as m
from runtime.config import load_host_config, loopback_endpoints, default_config_path
from runtime.secure import with_certificates
from runtime.zenoh_runtime import declare_publisher, open_session, put, sent_time


def operator_session(port_base: int | None, config_path: str | None) -> zenoh.Session:
    config = load_host_config(config_path or default_config_path("operator"))
    if port_base is not None:
        listen, connect = loopback_endpoints("operator", port_base)
        config = config.with_endpoints(listen, connect)
    return open_session(with_certificates(config).zenoh)


def wait_for_peers(session: zenoh.Session, timeout_s: float = 3.0) -> int:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        peers = list(session.info.peers_zid())
        if peers:
            return len(peers)
        time.sleep(0.05)
    return 0


def alive_hosts(session: zenoh.Session, robot: str, timeout_s: float = 1.0) -> list[str]:
    hosts = []
    for reply in session.liveliness().get(m.alive_key(robot, "*"), timeout=timeout_s):
        if reply.ok is not None:
            hosts.append(str(reply.ok.key_expr).rsplit("/", 1)[-1])
    return sorted(set(hosts))


@dataclass
class TopicStats:
    count: int = 0
    bytes: int = 0
    malformed: int = 0
    first_s: float = 0.0
    last_s: float = 0.0
    latencies_s: list = field(default_factory=list)
    sources: set = field(default_factory=set)


def _schema_for_key(robot: str, key: str) -> tuple[str, type] | None:
    for topic in m.TOPICS.values():
        pattern = topic.key_template.format(robot=robot, host="*")
        if zenoh.KeyExpr(pattern).intersects(zenoh.KeyExpr(key)):
            return topic.name, topic.message
    return None


def topics_main(robot: str, duration_s: float, port_base: int | None, config: str | None,
                as_json: bool) -> int:
    session = operator_session(port_base, config)
    stats: dict[str, TopicStats] = {}
    lock = threading.Lock()

    def on_sample(sample: zenoh.Sample) -> None:
        now = time.time()
        key = str(sample.key_expr)
        data = sample.payload.to_bytes()
        sent = sent_time(sample)
        known = _schema_for_key(robot, key)
        ok = True
        source = "?"
        if known is not None:
            try:
                source = m.decode(data, known[1]).header.source
            except m.DecodeError:
                ok = False
        with lock:
            st = stats.setdefault(key, TopicStats(first_s=now))
            st.count += 1
            st.bytes += len(data)
            st.last_s = now
            st.malformed += 0 if ok else 1
            st.sources.add(source)
            if sent is not None:
                st.latencies_s.append(now - sent)

    sub = session.declare_subscriber(f"hcnav/{robot}/**", on_sample)
    wait_for_peers(session)
    time.sleep(duration_s)
    hosts = alive_hosts(session, robot)
    sub.undeclare()
    session.close()
    rows = []
    with lock:
        for key in sorted(stats):
            st = stats[key]
            span = st.last_s - st.first_s
            lat = np.array(st.latencies_s) * 1e3
            rows.append({
                "key": key, "count": st.count,
                "rate_hz": (st.count - 1) / span if st.count > 1 and span > 0 else 0.0,
                "mean_bytes": st.bytes / st.count, "malformed": st.malformed,
                "latency_p50_ms": float(np.percentile(lat, 50)) if lat.size else None,
                "latency_p99_ms": float(np.percentile(lat, 99)) if lat.size else None,
                "sources": sorted(st.sources),
            })
    if as_json:
        print(json.dumps({"alive_hosts": hosts, "topics": rows}, indent=2))
        return 0
    print(f"alive hosts ({len(hosts)}): {', '.join(hosts) if hosts else 'none'}")
    if not rows:
        print(f"no messages on hcnav/{robot}/** in {duration_s:.1f} s")
        return 0
    print(f"{'key':44} {'rate Hz':>8} {'bytes':>9} {'p50 ms':>8} {'p99 ms':>8} {'bad':>4}")
    for r in rows:
        p50 = "-" if r["latency_p50_ms"] is None else f"{r['latency_p50_ms']:.2f}"
        p99 = "-" if r["latency_p99_ms"] is None else f"{r['latency_p99_ms']:.2f}"
        print(f"{r['key']:44} {r['rate_hz']:8.1f} {r['mean_bytes']:9.0f} {p50:>8} {p99:>8} {r['malformed']:4d}")
    return 0


def _summarise(value: object) -> object:
    if isinstance(value, np.ndarray) and value.size > 16:
        finite = value[np.isfinite(value)] if value.dtype.kind == "f" else value
        return {"shape": list(value.shape), "dtype": value.dtype.str,
                "min": float(finite.min()) if finite.size else None,
                "max": float(finite.max()) if finite.size else None}
    return m.to_jsonable(value)


def echo_main(robot: str, topic_name: str, count: int | None, host: str, port_base: int | None,
              config: str | None, timeout_s: float | None) -> int:
    try:
        topic = m.topic(topic_name)
    except KeyError as exc:
        print(exc.args[0], file=sys.stderr)
        return 2
    session = operator_session(port_base, config)
    done = threading.Event()
    seen = [0]

    def on_sample(sample: zenoh.Sample) -> None:
        try:
            env = m.decode(sample.payload.to_bytes(), topic.message)
        except m.DecodeError as exc:
            print(f"# malformed message on {sample.key_expr}: {exc}", flush=True)
            return
        body = {k: _summarise(v) for k, v in m.codec.fields_of(env.body).items()}
        head = env.header
        print(json.dumps({"key": str(sample.key_expr), "stamp_s": head.stamp_s, "seq": head.seq,
                          "source": head.source, "msg": body}), flush=True)
        seen[0] += 1
        if count is not None and seen[0] >= count:
            done.set()

    sub = session.declare_subscriber(topic.key(robot, host=host), on_sample)
    try:
        done.wait(timeout_s)
    except KeyboardInterrupt:
        pass
    sub.undeclare()
    session.close()
    return 0 if count is None or seen[0] >= count else 1


def goal_main(robot: str, x: float, y: float, yaw: float | None, port_base: int | None,
              config: str | None) -> int:
    try:
        goal = m.Goal(x_m=x, y_m=y, yaw_rad=yaw)
        data = m.encode(goal, stamp_s=time.time(), seq=int(time.time() * 1e3) % (1 << 31), source="operator")
    except m.EncodeError as exc:
        print(f"invalid goal: {exc}", file=sys.stderr)
        return 2
    session = operator_session(port_base, config)
    topic = m.topic("nav/goal")
    pub = declare_publisher(session, topic, topic.key(robot))
    if not wait_for_peers(session):
        print("no hcnav host reachable; goal not sent", file=sys.stderr)
        session.close()
        return 1
    time.sleep(0.3)  # let subscriptions propagate after the link comes up
    put(pub, data)
    time.sleep(0.2)
    pub.undeclare()
    session.close()
    print(f"goal ({x:.2f}, {y:.2f}) sent to {topic.key(robot)}")
    return 0
