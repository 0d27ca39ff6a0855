"""What makes a Zenoh publisher look like a ROS 2 one to rmw_zenoh: keys, liveliness tokens and the
sample attachment (rmw_zenoh's docs/design.md).

- Data key: ``<domain_id>/<fully qualified name>/<DDS type name>/<RIHS01 type hash>``, the name
  without its leading ``/``, e.g.
  ``0/odom/nav_msgs::msg::dds_::Odometry_/RIHS01_3cc97dc7...``.
- Liveliness token of a node:
  ``@ros2_lv/<domain_id>/<session id>/<node id>/<node id>/NN/<enclave>/<namespace>/<node name>``;
  of a publisher (``MP``) or subscription (``MS``):
  ``@ros2_lv/<domain_id>/<session id>/<node id>/<entity id>/MP/<enclave>/<namespace>/<node name>/
  <topic>/<DDS type name>/<type hash>/<qos>``. Names are *mangled*: every ``/`` becomes ``%``, so the
  root namespace and the default enclave are ``%`` and ``/odom`` is ``%odom``.
- QoS, compactly: ``<reliability>:<durability>:<history>,<depth>:<deadline s>,<ns>:<lifespan s>,<ns>:
  <liveliness>,<lease s>,<ns>`` where a value equal to rmw_zenoh's default (reliable, volatile,
  keep-last, depth 42, infinite durations, automatic liveliness) is left empty; enum values are
  rmw's (reliability 1 reliable, 2 best effort; durability 1 transient local, 2 volatile; history
  1 keep last, 2 keep all). Keep-last depth 10, reliable: ``::,10:,:,:,,``.
- Attachment of every sample: int64 sequence number, int64 source timestamp (ns since the UNIX
  epoch), both little-endian, then the publisher GID as one length byte (16) and 16 bytes.
  rmw_zenoh derives a GID by hashing the entity's token (XXH3-128); the gateway uses the first 16
  bytes of its SHA-256, which serves the same purpose (a stable id unique to the entity).
"""

from __future__ import annotations

import hashlib
import re
import struct
from dataclasses import dataclass

from ros2_gateway.msgdefs import TYPES, Registry, dds_type_name

ADMIN_SPACE = "@ros2_lv"
GID_SIZE = 16
_ATTACHMENT = struct.Struct("<qqB")
_NAME_TOKEN = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")

RELIABILITY = {"reliable": 1, "best_effort": 2}
DURABILITY = {"transient_local": 1, "volatile": 2}
HISTORY = {"keep_last": 1, "keep_all": 2}
DEFAULT_QOS = ("reliable", "volatile", "keep_last", 42)


def _check_tokens(what: str, name: str) -> None:
    for token in name.strip("/").split("/"):
        if not _NAME_TOKEN.match(token):
            raise ValueError(f"{what} {name!r}: {token!r} is not a ROS 2 name token "
                             "(letters, digits, _; not starting with a digit)")


def namespace(ns: str) -> str:
    """A node namespace, normalised to ``/`` or ``/a/b``."""
    if ns in ("", "/"):
        return "/"
    if not ns.startswith("/") or ns.endswith("/") or "//" in ns:
        raise ValueError(f"namespace {ns!r}: must be absolute, e.g. /cassie")
    _check_tokens("namespace", ns)
    return ns


def node_name(name: str) -> str:
    if not _NAME_TOKEN.match(name):
        raise ValueError(f"node name {name!r}: letters, digits and _ only, not starting with a digit")
    return name


def fully_qualified(ns: str, name: str) -> str:
    """``/ns/name`` for a relative topic name, the name itself for an absolute one."""
    if name.startswith("/"):
        full = name
    else:
        base = namespace(ns)
        full = (base if base != "/" else "") + "/" + name
    if full.endswith("/") or "//" in full:
        raise ValueError(f"topic {name!r}: not a valid ROS 2 topic name")
    _check_tokens("topic", full)
    return full


def mangle(name: str) -> str:
    return name.replace("/", "%")


def topic_key(domain_id: int, fq_name: str, type_name: str, registry: Registry = TYPES) -> str:
    """The Zenoh key rmw_zenoh uses for a topic of ``type_name`` (``pkg/msg/Type``)."""
    if not 0 <= domain_id <= 232:
        raise ValueError(f"ROS domain id {domain_id} outside 0..232")
    return f"{domain_id}/{fq_name.lstrip('/')}/{dds_type_name(type_name)}/{registry.type_hash(type_name)}"


def qos_keyexpr(reliability: str = "reliable", durability: str = "volatile", history: str = "keep_last",
                depth: int = 42) -> str:
    """rmw_zenoh's compact QoS string; defaults (and the infinite deadline, lifespan and lease with
    automatic liveliness the gateway always uses) are empty."""
    if reliability not in RELIABILITY or durability not in DURABILITY or history not in HISTORY:
        raise ValueError(f"QoS {reliability}/{durability}/{history}: unknown value")
    if depth < 0:
        raise ValueError(f"QoS depth {depth} is negative")
    given = (reliability, durability, history, depth)
    r, d, h, n = (("" if v == dflt else str(code)) for v, dflt, code in zip(
        given, DEFAULT_QOS, (RELIABILITY[reliability], DURABILITY[durability], HISTORY[history], depth)))
    return f"{r}:{d}:{h},{n}:,:,:,,"


@dataclass(frozen=True)
class NodeIdentity:
    domain_id: int
    session_id: str  # the Zenoh session id, hex
    name: str
    namespace: str = "/"
    enclave: str = "/"
    node_id: int = 0

    def __post_init__(self) -> None:
        node_name(self.name)
        object.__setattr__(self, "namespace", namespace(self.namespace))
        if not re.fullmatch(r"[0-9a-f]+", self.session_id):
            raise ValueError(f"session id {self.session_id!r} is not hex")

    def _base(self, entity_id: int, kind: str) -> str:
        return (f"{ADMIN_SPACE}/{self.domain_id}/{self.session_id}/{self.node_id}/{entity_id}/{kind}/"
                f"{mangle(self.enclave)}/{mangle(self.namespace)}/{self.name}")

    def node_token(self) -> str:
        return self._base(self.node_id, "NN")

    def entity_token(self, entity_id: int, kind: str, fq_topic: str, type_name: str, qos: str,
                     registry: Registry = TYPES) -> str:
        if kind not in ("MP", "MS"):
            raise ValueError(f"entity kind {kind!r}: MP (publisher) or MS (subscription)")
        if entity_id == self.node_id:
            raise ValueError("an entity id must differ from its node's id")
        return (f"{self._base(entity_id, kind)}/{mangle(fq_topic)}/{dds_type_name(type_name)}/"
                f"{registry.type_hash(type_name)}/{qos}")


def gid(token: str) -> bytes:
    return hashlib.sha256(token.encode()).digest()[:GID_SIZE]


def attachment(seq: int, source_timestamp_ns: int, publisher_gid: bytes) -> bytes:
    if len(publisher_gid) != GID_SIZE:
        raise ValueError(f"a GID has {GID_SIZE} bytes, got {len(publisher_gid)}")
    return _ATTACHMENT.pack(seq, source_timestamp_ns, GID_SIZE) + publisher_gid


def parse_attachment(data: bytes) -> tuple[int, int, bytes]:
    """(sequence number, source timestamp ns, GID) of an rmw_zenoh attachment."""
    if len(data) != _ATTACHMENT.size + GID_SIZE:
        raise ValueError(f"attachment of {len(data)} bytes; rmw_zenoh's has {_ATTACHMENT.size + GID_SIZE}")
    seq, stamp_ns, n = _ATTACHMENT.unpack_from(data)
    if n != GID_SIZE:
        raise ValueError(f"attachment GID length {n}, expected {GID_SIZE}")
    return seq, stamp_ns, bytes(data[_ATTACHMENT.size:])
