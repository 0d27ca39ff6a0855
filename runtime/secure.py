"""Zenoh over mutual TLS with access control for the three-computer deployment.

Every host (and the operator's tools) holds a certificate from one hcnav CA whose common name (CN) is
its host name (``scripts/make_certs.sh``). Links are TLS only, both sides present a certificate
(mTLS), and every host enforces the same access-control list against the CN of the peer at the
other end of each link, with everything not listed denied:

| right | who |
|---|---|
| put ``control/cmd``, ``nav/global_path``, ``nav/local_plan``, ``nav/reactive_plan`` | planning_host |
| put ``state/*``, ``sensors/*``, ``clock`` | robot_host |
| put ``map/grid``, ``map/voxels`` | perception_host |
| put ``nav/goal`` | operator, ros2_gateway (ROS 2 goals, :data:`EXTRA_PUBLISHERS`) |
| put ``events``, ``health/<own name>``, liveliness token ``alive/<own name>`` | every host |
| subscribe to a topic | the hosts in :data:`SUBSCRIBERS` (who reads each topic, `docs/design.md` §1 and `docs/wire.md`; the operator monitors all) |
| query ``param/<host>`` (read and set parameters, ``runtime.params``) | operator only; each host declares and answers its own |

Publishing rights come from the topic table (``messages.topics``, field ``publisher``); a topic added
there without a :data:`SUBSCRIBERS` entry is an error here. Rules name key expressions with ``*`` for
the robot id, so one policy serves every robot. A host checks messages from a peer on *ingress*
(what the peer may publish or subscribe to) and to a peer on *egress* (what it may receive);
announcing its own subscriptions and watching liveliness are allowed towards every certified peer.

Certificate paths in the shipped files start with :data:`CERT_DIR_PLACEHOLDER`;
:func:`expand_cert_paths` replaces it with the certificate directory, which :func:`resolve_cert_dir`
takes from an argument, else ``$HCNAV_CERT_DIR``, else ``deploy/secure/certs``.
"""

from __future__ import annotations

import copy
import os
from dataclasses import replace
from pathlib import Path

from runtime.config import DEPLOY_DIR, ConfigError, HostConfig, load_host_config, loopback_endpoints
from messages.topics import HOSTS, TOPICS, alive_key
from runtime.params import param_key

CERT_DIR_ENV = "HCNAV_CERT_DIR"
CERT_DIR_PLACEHOLDER = "${HCNAV_CERT_DIR}"
SECURE_DIR = DEPLOY_DIR / "secure"
DEFAULT_CERT_DIR = SECURE_DIR / "certs"
ROBOT_WILDCARD = "*"
TLS_PATH_KEYS = ("root_ca_certificate", "listen_private_key", "listen_certificate",
                 "connect_private_key", "connect_certificate")

# Who subscribes to each topic (docs/design.md §1; the operator's monitors subscribe to everything).
# ros2_gateway (optional) reads what it maps to ROS 2 (ros2_gateway.mapping.ROUTES).
SUBSCRIBERS: dict[str, tuple[str, ...]] = {
    "sensors/depth": ("perception_host", "ros2_gateway"),
    "state/odom": ("perception_host", "planning_host", "ros2_gateway"),
    "state/robot": ("planning_host",),
    "map/grid": ("planning_host", "ros2_gateway"),
    "map/voxels": (),  # for the viewers and the recorder (the operator's monitor)
    "nav/goal": ("planning_host",),
    "nav/global_path": ("ros2_gateway",),
    "nav/local_plan": ("ros2_gateway",),
    "nav/reactive_plan": (),
    "control/cmd": ("robot_host", "ros2_gateway"),
    "clock": ("robot_host", "perception_host", "planning_host", "ros2_gateway"),
    "events": ("robot_host", "perception_host", "planning_host"),
    "health": ("robot_host", "perception_host", "planning_host"),
}
MONITOR = "operator"
# Put rights beyond the topic table's publisher: the ROS 2 gateway forwards ROS 2 goals.
EXTRA_PUBLISHERS: dict[str, tuple[str, ...]] = {"nav/goal": ("ros2_gateway",)}


def _check_host(host: str) -> None:
    if host not in HOSTS:
        raise ValueError(f"unknown host {host!r}; hosts: {HOSTS}")


def _check_table() -> None:
    if set(SUBSCRIBERS) != set(TOPICS):
        missing, extra = sorted(set(TOPICS) - set(SUBSCRIBERS)), sorted(set(SUBSCRIBERS) - set(TOPICS))
        raise ConfigError(f"runtime.secure.SUBSCRIBERS out of step with the topic table: "
                          f"missing {missing}, unknown {extra}")
    for name, hosts in SUBSCRIBERS.items():
        for host in hosts:
            _check_host(host)


def publish_keys(host: str, robot: str = ROBOT_WILDCARD) -> list[str]:
    """Key expressions ``host`` may put on: its topics, ``any`` topics, per-host keys under its name."""
    _check_host(host)
    return [t.key(robot, host=host) for t in TOPICS.values()
            if t.publisher in (host, "any") or host in EXTRA_PUBLISHERS.get(t.name, ())]


def subscribe_keys(host: str, robot: str = ROBOT_WILDCARD) -> list[str]:
    """Key expressions ``host`` may subscribe to (and so receive)."""
    _check_host(host)
    _check_table()
    if host == MONITOR:
        return [f"hcnav/{robot}/**"]
    return [TOPICS[name].key(robot, host="*") for name, hosts in SUBSCRIBERS.items() if host in hosts]


def access_control(robot: str = ROBOT_WILDCARD) -> dict:
    """The ``access_control`` section of a Zenoh config: default deny, one policy per host's CN."""
    alive_all = alive_key(robot, "*")
    rules = [{"id": "liveliness", "messages": ["declare_liveliness_subscriber", "liveliness_query"],
              "flows": ["ingress", "egress"], "permission": "allow", "key_exprs": [alive_all]},
             {"id": "liveliness/tokens_out", "messages": ["liveliness_token"], "flows": ["egress"],
              "permission": "allow", "key_exprs": [alive_all]},
             # Telling a certified peer what we subscribe to is harmless; what it may then send us
             # is decided by its put rights below.
             {"id": "subscriptions_out", "messages": ["declare_subscriber"], "flows": ["egress"],
              "permission": "allow", "key_exprs": [f"hcnav/{robot}/**"]},
             # Announcing our parameter queryable is harmless too: only the operator may query it.
             {"id": "param/queryables_out", "messages": ["declare_queryable"], "flows": ["egress"],
              "permission": "allow", "key_exprs": [param_key(robot, "*")]}]
    subjects, policies = [], []
    for host in HOSTS:
        pubs, subs = publish_keys(host, robot), subscribe_keys(host, robot)
        own = [  # (suffix, message, flow, keys): what the peer `host` may send us / we may send it
            ("put_in", "put", "ingress", pubs),
            ("subscribe_in", "declare_subscriber", "ingress", subs),
            ("put_out", "put", "egress", subs),
            ("token_in", "liveliness_token", "ingress", [alive_key(robot, host)]),
        ]
        if host == MONITOR:  # the operator queries every host's parameters and receives the replies
            own += [("param_query_in", "query", "ingress", [param_key(robot, "*")]),
                    ("param_reply_out", "reply", "egress", [param_key(robot, "*")])]
        else:  # a host declares its own parameter queryable and answers on it; we may query it
            own += [("param_queryable_in", "declare_queryable", "ingress", [param_key(robot, host)]),
                    ("param_reply_in", "reply", "ingress", [param_key(robot, host)]),
                    ("param_query_out", "query", "egress", [param_key(robot, host)])]
        ids = ["liveliness", "liveliness/tokens_out", "subscriptions_out", "param/queryables_out"]
        for suffix, message, flow, keys in own:
            if keys:
                rules.append({"id": f"{host}/{suffix}", "messages": [message], "flows": [flow],
                              "permission": "allow", "key_exprs": list(keys)})
                ids.append(f"{host}/{suffix}")
        subjects.append({"id": host, "cert_common_names": [host]})
        policies.append({"id": host, "rules": ids, "subjects": [host]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


def tls_section(host: str, cert_dir: str | Path = CERT_DIR_PLACEHOLDER) -> dict:
    """``transport.link.tls``: the CA, this host's key pair on both link sides, mTLS, name checks."""
    _check_host(host)
    cert, key = f"{cert_dir}/{host}.pem", f"{cert_dir}/{host}.key"
    return {"root_ca_certificate": f"{cert_dir}/ca.pem",
            "listen_private_key": key, "listen_certificate": cert,
            "connect_private_key": key, "connect_certificate": cert,
            "enable_mtls": True, "verify_name_on_connect": True, "close_link_on_expiration": True}


def tls_endpoints(endpoints: list[str]) -> list[str]:
    """``tcp/addr:port`` -> ``tls/addr:port``; TLS endpoints pass; anything else is refused."""
    out = []
    for ep in endpoints:
        proto, sep, rest = ep.partition("/")
        if not sep or proto not in ("tcp", "tls"):
            raise ConfigError(f"endpoint {ep!r}: a secure config takes tcp/ or tls/ endpoints only")
        out.append(f"tls/{rest}")
    return out


def secure_zenoh(zenoh: dict, host: str, cert_dir: str | Path = CERT_DIR_PLACEHOLDER,
                 robot: str = ROBOT_WILDCARD) -> dict:
    """A plain host Zenoh config turned secure: TLS-only endpoints and links, mTLS, the ACL."""
    out = copy.deepcopy(zenoh)
    for side in ("listen", "connect"):
        section = out.setdefault(side, {})
        section["endpoints"] = tls_endpoints(section.get("endpoints", []))
    link = out.setdefault("transport", {}).setdefault("link", {})
    link["protocols"] = ["tls"]
    link["tls"] = tls_section(host, cert_dir)
    out["access_control"] = access_control(robot)
    return out


def expand_cert_paths(zenoh: dict, cert_dir: str | Path) -> dict:
    """A copy of ``zenoh`` with :data:`CERT_DIR_PLACEHOLDER` in the TLS paths replaced by ``cert_dir``."""
    out = copy.deepcopy(zenoh)
    tls = out.get("transport", {}).get("link", {}).get("tls")
    if isinstance(tls, dict):
        for key in TLS_PATH_KEYS:
            value = tls.get(key)
            if isinstance(value, str):
                tls[key] = value.replace(CERT_DIR_PLACEHOLDER, str(cert_dir))
    return out


def cert_paths(zenoh: dict) -> list[str]:
    """The certificate and key files a Zenoh config refers to."""
    tls = zenoh.get("transport", {}).get("link", {}).get("tls", {})
    return [tls[key] for key in TLS_PATH_KEYS if isinstance(tls.get(key), str)]


def resolve_cert_dir(cert_dir: str | Path | None = None) -> Path:
    """The certificate directory: the argument, else ``$HCNAV_CERT_DIR``, else deploy/secure/certs."""
    if cert_dir is not None:
        return Path(cert_dir)
    env = os.environ.get(CERT_DIR_ENV)
    return Path(env) if env else DEFAULT_CERT_DIR


def with_certificates(config: HostConfig, cert_dir: str | Path | None = None) -> HostConfig:
    """``config`` with its certificate paths expanded and checked; unchanged if it has no TLS paths."""
    paths = cert_paths(config.zenoh)
    if not paths:
        return config
    zenoh = expand_cert_paths(config.zenoh, resolve_cert_dir(cert_dir))
    missing = [p for p in cert_paths(zenoh) if not Path(p).is_file()]
    if missing:
        raise ConfigError(f"{config.source}: certificate file {missing[0]} not found "
                          f"(make them with scripts/make_certs.sh DIR, point ${CERT_DIR_ENV} at DIR)")
    return replace(config, zenoh=zenoh)


def secure_config_path(host: str, layout: str = "loopback") -> Path:
    _check_host(host)
    if layout not in ("loopback", "lab"):
        raise ValueError(f"layout {layout!r} is not 'loopback' or 'lab'")
    return SECURE_DIR / layout / f"{host}.json5"


def secure_loopback_config(host: str, port_base: int = 7447,
                           cert_dir: str | Path | None = None) -> HostConfig:
    """The shipped secure loopback config of ``host`` on ``port_base`` (and the next two ports), certificates certificates resolved."""
    listen, connect = loopback_endpoints(host, port_base)
    config = load_host_config(secure_config_path(host, "loopback"))
    return with_certificates(config.with_endpoints(tls_endpoints(listen), tls_endpoints(connect)), cert_dir)
