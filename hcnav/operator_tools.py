"""Operator verbs that talk to a running robot over Zenoh: ``topics`` (with ``--hz``/``--bw``), ``echo``,
``goal`` (``docs/operating.md``)."""

from __future__ import annotations

import json
import math
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np
import zenoh

from hcnav.cli import fail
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


class FieldError(KeyError):
    """A ``--field`` path that names nothing in the message."""


def field_value(body: object, path: str) -> object:
    """The value at a dotted path into a message body: ``position_m.0``, ``rates_hz.reactive``."""
    value = body
    for part in path.split("."):
        if hasattr(value, "__dataclass_fields__") and part in value.__dataclass_fields__:
            value = getattr(value, part)
        elif isinstance(value, dict) and part in value:
            value = value[part]
        elif isinstance(value, (np.ndarray, list, tuple)) and part.lstrip("-").isdigit():
            try:
                value = value[int(part)]
            except IndexError:
                raise FieldError(f"{path}: index {part} out of range (length {len(value)})") from None
        else:
            have = (list(value.__dataclass_fields__) if hasattr(value, "__dataclass_fields__")
                    else list(value) if isinstance(value, dict) else [])
            raise FieldError(f"{path}: no field {part!r}" + (f" (fields: {', '.join(have)})" if have else ""))
    return value


def echo_main(robot: str, topic_name: str, count: int | None, host: str, port_base: int | None,
              config: str | None, timeout_s: float | None, field_path: str | None = None) -> int:
    try:
        topic = m.topic(topic_name)
    except KeyError as exc:
        print(exc.args[0], file=sys.stderr)
        return 2
    if field_path is not None and field_path.split(".")[0] not in topic.message.__dataclass_fields__:
        print(f"hcnav echo: {topic_name} ({topic.message.__name__}) has no field {field_path.split('.')[0]!r}; "
              f"fields: {', '.join(topic.message.__dataclass_fields__)}", file=sys.stderr)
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
        head = env.header
        if field_path is not None:
            try:
                print(json.dumps(_summarise(field_value(env.body, field_path))), flush=True)
            except FieldError as exc:
                print(f"# {exc.args[0]}", flush=True)
                return
        else:
            body = {k: _summarise(v) for k, v in m.codec.fields_of(env.body).items()}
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


def rate_window(arrivals: "deque[tuple[float, int]]", now_s: float, window_s: float) -> dict:
    """Rate and bandwidth over the arrivals ``(time_s, bytes)`` of the last ``window_s``."""
    while arrivals and arrivals[0][0] < now_s - window_s:
        arrivals.popleft()
    times = np.array([t for t, _ in arrivals])
    sizes = np.array([b for _, b in arrivals], dtype=float)
    out = {"count": int(times.size), "rate_hz": 0.0, "period_min_s": None, "period_max_s": None,
           "period_std_s": None, "bandwidth_Bps": 0.0, "mean_bytes": float(sizes.mean()) if sizes.size else 0.0}
    if times.size >= 2:
        periods = np.diff(times)
        span = times[-1] - times[0]
        out.update(rate_hz=(times.size - 1) / span if span > 0 else math.inf,
                   period_min_s=float(periods.min()), period_max_s=float(periods.max()),
                   period_std_s=float(periods.std()), bandwidth_Bps=float(sizes[1:].sum() / span) if span > 0 else 0.0)
    return out


def hz_main(robot: str, topic_name: str, window_s: float, duration_s: float | None, bandwidth: bool,
            host: str, port_base: int | None, config: str | None, as_json: bool = False) -> int:
    """``hcnav topics --hz TOPIC`` / ``--bw TOPIC``: a line a second over a sliding window, until
    Ctrl-C or ``duration_s``."""
    try:
        topic = m.topic(topic_name)
    except KeyError as exc:
        print(exc.args[0], file=sys.stderr)
        return 2
    if not (window_s > 0 and math.isfinite(window_s)):
        return fail("topics", f"--window must be > 0 s, got {window_s}", 2)
    session = operator_session(port_base, config)
    arrivals: deque[tuple[float, int]] = deque(maxlen=100_000)
    lock = threading.Lock()

    def on_sample(sample: zenoh.Sample) -> None:
        now = time.monotonic()
        with lock:
            arrivals.append((now, len(sample.payload)))

    sub = session.declare_subscriber(topic.key(robot, host=host), on_sample)
    started = time.monotonic()
    heard = False
    try:
        while duration_s is None or time.monotonic() - started < duration_s:
            time.sleep(min(1.0, max(0.05, (duration_s or 1.0) - (time.monotonic() - started))))
            with lock:
                stats = rate_window(arrivals, time.monotonic(), window_s)
            heard |= stats["count"] > 0
            if as_json:
                print(json.dumps({"topic": topic_name, "window_s": window_s, **stats}), flush=True)
            elif stats["count"] < 2:
                print(f"{topic_name}: no messages in the last {window_s:.0f} s" if not stats["count"]
                      else f"{topic_name}: 1 message in the last {window_s:.0f} s", flush=True)
            elif bandwidth:
                print(f"{topic_name}: {stats['bandwidth_Bps'] / 1e3:.1f} KB/s, mean {stats['mean_bytes']:.0f} B, "
                      f"{stats['rate_hz']:.1f} Hz over {stats['count']} messages", flush=True)
            else:
                print(f"{topic_name}: {stats['rate_hz']:.2f} Hz  period min {stats['period_min_s'] * 1e3:.1f} "
                      f"max {stats['period_max_s'] * 1e3:.1f} std {stats['period_std_s'] * 1e3:.2f} ms "
                      f"(window {stats['count']} messages)", flush=True)
    except KeyboardInterrupt:
        pass
    finally:
        sub.undeclare()
        session.close()
    return 0 if heard else 1


def goal_main(robot: str, x: float | None, y: float | None, yaw: float | None, port_base: int | None,
              config: str | None, cancel: bool = False, wait_s: float | None = None) -> int:
    """Send a goal, or with ``cancel`` the cancel of the current one. With ``wait_s``, wait that
    long for the planning host's event answering it and print it: a cancel's ``goal_cancelled``
    (or the info that there was no goal), a goal's ``goal_reached``, ``goal_rejected`` or
    ``no_path``. Exit 0 when sent (with ``wait_s``: cancelled or reached), 1 otherwise."""
    try:
        goal = m.Goal.cancel_current() if cancel else m.Goal(x_m=x, y_m=y, yaw_rad=yaw)
        data = m.encode(goal, stamp_s=time.time(), seq=int(time.time() * 1e3) % (1 << 31), source="operator")
    except m.EncodeError as exc:
        print(f"invalid goal: {exc}", file=sys.stderr)
        return 2
    what = "cancel" if cancel else f"goal ({x:.2f}, {y:.2f})"
    session = operator_session(port_base, config)
    topic = m.topic("nav/goal")
    pub = declare_publisher(session, topic, topic.key(robot))
    answers: list[m.Event] = []
    done = threading.Event()
    answer_kinds = ({m.EventKind.GOAL_CANCELLED, m.EventKind.INFO} if cancel else
                    {m.EventKind.GOAL_REJECTED, m.EventKind.NO_PATH, m.EventKind.GOAL_REACHED})

    def on_event(sample: zenoh.Sample) -> None:
        try:
            env = m.decode(sample.payload.to_bytes(), m.Event)
        except m.DecodeError:
            return
        kind, detail = env.body.kind, env.body.detail
        if env.header.source == "planning_host" and kind in answer_kinds and (
                kind is not m.EventKind.INFO or detail.startswith("cancel:")):
            answers.append(env.body)
            done.set()

    events = m.topic("events")
    sub = session.declare_subscriber(events.key(robot), on_event) if wait_s else None
    try:
        if not wait_for_peers(session):
            print(f"no hcnav host reachable; {what} not sent", file=sys.stderr)
            return 1
        time.sleep(0.3)  # let subscriptions propagate after the link comes up
        put(pub, data)
        print(f"{what} sent to {topic.key(robot)}")
        if not wait_s:
            time.sleep(0.2)
            return 0
        if not done.wait(wait_s):
            print(f"no answer from the planning host within {wait_s:g} s", file=sys.stderr)
            return 1
        event = answers[0]
        print(f"planning_host: {event.kind.value}: {event.detail}")
        return 0 if event.kind in (m.EventKind.GOAL_CANCELLED, m.EventKind.GOAL_REACHED) else 1
    finally:
        if sub is not None:
            sub.undeclare()
        pub.undeclare()
        session.close()
