"""Agility Cassie's low-level UDP packets, packed and unpacked from the public struct definitions.

Cassie's robot computer (and its simulator) listen on UDP port 25000, the controller on 25001.
Every datagram is a 2-byte header followed by one packed struct (byte layout: docs/cassie.md):

- robot -> controller: ``cassie_out_t``, packed to 697 bytes (699 with the header): motor, joint
  and spring encoders of both legs, the VectorNav IMU, the radio, the battery and status words;
- controller -> robot: ``cassie_user_in_t``, packed to 58 bytes (60 with the header): ten motor
  torques and nine telemetry words.

The packed form is not the C memory layout: every ``double`` crosses the wire as a little-endian
IEEE float32, ``int``/``unsigned int`` as 4 bytes, ``short``/``unsigned short`` as 2, ``bool``
and ``unsigned char`` as 1, in declaration order with no padding.  The layouts below are tables of
named fields; a struct value is a nested ``dict`` keyed by the public field names (``leftLeg`` ->
``kneeDrive`` -> ``position``), arrays are lists.

The header: byte 0 is the sender's own packet counter (+1 per packet, wraps at 256), byte 1 the
last counter it received from the other side, looped back so the sender can measure the round trip
(``SequenceTracker``).

``pack_*`` / ``unpack_*`` raise ``CassiePacketError`` for a wrong length, a missing or unknown
field, an array of the wrong length, a non-finite float or an integer out of range, naming the
field.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Any, Mapping

ROBOT_PORT = 25000        # the robot (and its simulator) listens here
CONTROLLER_PORT = 25001   # the controller listens here
HEADER_SIZE = 2
SEQ_MODULUS = 256

N_MOTORS = 10
N_TELEMETRY = 9


class CassiePacketError(ValueError):
    """A Cassie packet that cannot be packed or unpacked; ``reason`` says why."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


# scalar wire types: struct code, Python kind
_SCALARS = {
    "f32": ("f", float),    # C double (or float) on the wire as float32
    "i32": ("i", int),
    "u32": ("I", int),
    "i16": ("h", int),
    "u16": ("H", int),
    "u8": ("B", int),
    "bool": ("?", bool),
}


@dataclass(frozen=True)
class Field:
    """A named field: a scalar wire type (``_SCALARS``) or a nested ``Layout``, ``count`` times."""

    name: str
    kind: "str | Layout"
    count: int = 1   # 1: a scalar or struct; >1: a fixed-length array

    def __post_init__(self):
        if not isinstance(self.kind, Layout) and self.kind not in _SCALARS:
            raise ValueError(f"field {self.name!r}: unknown wire type {self.kind!r}")
        if self.count < 1:
            raise ValueError(f"field {self.name!r}: count must be >= 1, got {self.count}")


class Layout:
    """A packed struct: an ordered table of ``Field`` s, compiled once into a ``struct.Struct``."""

    def __init__(self, name: str, fields: tuple[Field, ...], packed_size: int | None = None):
        self.name = name
        self.fields = fields
        self._leaves: list[tuple[str, str]] = []    # (dotted path, scalar kind) in wire order
        for f in fields:
            for i in range(f.count):
                path = f.name + (f"[{i}]" if f.count > 1 else "")
                if isinstance(f.kind, Layout):
                    self._leaves.extend((f"{path}.{sub}", kind) for sub, kind in f.kind._leaves)
                else:
                    self._leaves.append((path, f.kind))
        self._struct = struct.Struct("<" + "".join(_SCALARS[k][0] for _, k in self._leaves))
        self.size = self._struct.size
        if packed_size is not None and self.size != packed_size:
            raise ValueError(f"{name}: layout packs to {self.size} bytes, expected {packed_size}")

    @property
    def leaf_paths(self) -> tuple[str, ...]:
        """Dotted paths of every scalar in wire order, e.g. ``leftLeg.kneeDrive.position``."""
        return tuple(p for p, _ in self._leaves)

    @property
    def leaf_kinds(self) -> tuple[str, ...]:
        """Wire type of every scalar in wire order (``f32``, ``i32``, ``u16``, ``bool`` ...)."""
        return tuple(k for _, k in self._leaves)

    # -- values <-> flat list -------------------------------------------------------------------
    def _flatten(self, value: Mapping[str, Any], prefix: str, out: list) -> None:
        if not isinstance(value, Mapping):
            raise CassiePacketError(f"{self.name}: {prefix or 'value'} must be a mapping")
        unknown = set(value) - {f.name for f in self.fields}
        if unknown:
            raise CassiePacketError(f"{self.name}: unknown field(s) {sorted(unknown)} at "
                                    f"{prefix or 'top level'}")
        for f in self.fields:
            path = prefix + f.name
            if f.name not in value:
                raise CassiePacketError(f"{self.name}: missing field {path}")
            items = value[f.name]
            if f.count > 1:
                try:
                    items = list(items)
                except TypeError:
                    raise CassiePacketError(f"{self.name}: {path} must be an array of {f.count}")
                if len(items) != f.count:
                    raise CassiePacketError(
                        f"{self.name}: {path} has {len(items)} elements, expected {f.count}")
            else:
                items = [items]
            for i, item in enumerate(items):
                item_path = path + (f"[{i}]" if f.count > 1 else "")
                if isinstance(f.kind, Layout):
                    f.kind._flatten(item, item_path + ".", out)
                else:
                    out.append(_check_scalar(self.name, item_path, f.kind, item))

    def _nest(self, flat: list, pos: int) -> tuple[dict, int]:
        value: dict[str, Any] = {}
        for f in self.fields:
            items = []
            for _ in range(f.count):
                if isinstance(f.kind, Layout):
                    item, pos = f.kind._nest(flat, pos)
                else:
                    item, pos = flat[pos], pos + 1
                items.append(item)
            value[f.name] = items if f.count > 1 else items[0]
        return value, pos

    # -- public ---------------------------------------------------------------------------------
    def pack(self, value: Mapping[str, Any]) -> bytes:
        """The packed bytes of ``value`` (a nested dict with every field of this layout)."""
        return self._struct.pack(*self.flatten(value))

    def unpack(self, data: bytes) -> dict:
        """The nested dict of a packed struct; non-finite floats are rejected."""
        if len(data) != self.size:
            raise CassiePacketError(f"{self.name}: {len(data)} bytes, expected {self.size}")
        flat = list(self._struct.unpack(data))
        for (path, kind), item in zip(self._leaves, flat):
            if kind == "f32" and not math.isfinite(item):
                raise CassiePacketError(f"{self.name}: {path} is not finite ({item})")
        value, _ = self._nest(flat, 0)
        return value

    # -- the flat form: every scalar in wire order (a fast path for the 2 kHz link) ---------------
    def leaf_index(self, path: str) -> int:
        """Position of the scalar at dotted ``path`` in the flat form (``leaf_paths``)."""
        if not hasattr(self, "_index"):
            self._index = {p: i for i, (p, _) in enumerate(self._leaves)}
            self._f32 = [i for i, (_, k) in enumerate(self._leaves) if k == "f32"]
        try:
            return self._index[path]
        except KeyError:
            raise CassiePacketError(f"{self.name}: no field {path}") from None

    def pack_flat(self, flat: list) -> bytes:
        """The packed bytes of the flat form; the caller has checked the values (floats finite)."""
        try:
            return self._struct.pack(*flat)
        except struct.error as exc:
            raise CassiePacketError(f"{self.name}: {exc}") from None

    def unpack_flat(self, data: bytes) -> tuple:
        """The flat form of packed bytes; a wrong length or a non-finite float is an error."""
        if len(data) != self.size:
            raise CassiePacketError(f"{self.name}: {len(data)} bytes, expected {self.size}")
        flat = self._struct.unpack(data)
        self.leaf_index(self._leaves[0][0])
        if not math.isfinite(sum([flat[i] for i in self._f32])):   # inf or nan anywhere: not finite
            bad = next(p for (p, k), v in zip(self._leaves, flat) if k == "f32" and not math.isfinite(v))
            raise CassiePacketError(f"{self.name}: {bad} is not finite")
        return flat

    def flatten(self, value: Mapping[str, Any]) -> list:
        """The flat form of a nested value (checked as ``pack`` checks it)."""
        flat: list = []
        self._flatten(value, "", flat)
        return flat

    def zero(self) -> dict:
        """A value of this layout with every field zero / False."""
        flat = [_SCALARS[kind][1]() for _, kind in self._leaves]
        return self._nest(flat, 0)[0]


_INT_RANGES = {"i32": (-2**31, 2**31 - 1), "u32": (0, 2**32 - 1), "i16": (-2**15, 2**15 - 1),
               "u16": (0, 2**16 - 1), "u8": (0, 255)}
_F32_MAX = 3.4028234663852886e38


def _check_scalar(layout: str, path: str, kind: str, item: Any):
    if kind == "bool":
        if not isinstance(item, (bool, int)) or item not in (0, 1):
            raise CassiePacketError(f"{layout}: {path} must be a bool, got {item!r}")
        return bool(item)
    if kind == "f32":
        try:
            x = float(item)
        except (TypeError, ValueError):
            raise CassiePacketError(f"{layout}: {path} must be a number, got {item!r}")
        if not math.isfinite(x) or abs(x) > _F32_MAX:
            raise CassiePacketError(f"{layout}: {path} = {x} cannot be sent as a finite float32")
        return x
    if isinstance(item, bool) or not isinstance(item, int) and not hasattr(item, "__index__"):
        raise CassiePacketError(f"{layout}: {path} must be an integer, got {item!r}")
    lo, hi = _INT_RANGES[kind]
    n = int(item)
    if not lo <= n <= hi:
        raise CassiePacketError(f"{layout}: {path} = {n} is outside {kind} [{lo}, {hi}]")
    return n


# -- the public struct definitions, field for field ---------------------------------------------
F = Field

ELMO_OUT = Layout("elmo_out_t", (
    F("statusWord", "u16"), F("position", "f32"), F("velocity", "f32"), F("torque", "f32"),
    F("driveTemperature", "f32"), F("dcLinkVoltage", "f32"), F("torqueLimit", "f32"),
    F("gearRatio", "f32")))

JOINT_OUT = Layout("cassie_joint_out_t", (F("position", "f32"), F("velocity", "f32")))

LEG_OUT = Layout("cassie_leg_out_t", (
    F("hipRollDrive", ELMO_OUT), F("hipYawDrive", ELMO_OUT), F("hipPitchDrive", ELMO_OUT),
    F("kneeDrive", ELMO_OUT), F("footDrive", ELMO_OUT),
    F("shinJoint", JOINT_OUT), F("tarsusJoint", JOINT_OUT), F("footJoint", JOINT_OUT),
    F("medullaCounter", "u8"), F("medullaCpuLoad", "u16"), F("reedSwitchState", "bool")))

BATTERY_OUT = Layout("battery_out_t", (
    F("dataGood", "bool"), F("stateOfCharge", "f32"), F("voltage", "f32", 12),
    F("current", "f32"), F("temperature", "f32", 4)))

RADIO_OUT = Layout("radio_out_t", (
    F("radioReceiverSignalGood", "bool"), F("receiverMedullaSignalGood", "bool"),
    F("channel", "f32", 16)))

TARGET_PC_OUT = Layout("target_pc_out_t", (
    F("etherCatStatus", "i32", 6), F("etherCatNotifications", "i32", 21),
    F("taskExecutionTime", "f32"), F("overloadCounter", "u32"), F("cpuTemperature", "f32")))

VECTORNAV_OUT = Layout("vectornav_out_t", (
    F("dataGood", "bool"), F("vpeStatus", "u16"), F("pressure", "f32"), F("temperature", "f32"),
    F("magneticField", "f32", 3), F("angularVelocity", "f32", 3),
    F("linearAcceleration", "f32", 3), F("orientation", "f32", 4)))

PELVIS_OUT = Layout("cassie_pelvis_out_t", (
    F("targetPc", TARGET_PC_OUT), F("battery", BATTERY_OUT), F("radio", RADIO_OUT),
    F("vectorNav", VECTORNAV_OUT), F("medullaCounter", "u8"), F("medullaCpuLoad", "u16"),
    F("bleederState", "bool"), F("leftReedSwitchState", "bool"),
    F("rightReedSwitchState", "bool"), F("vtmTemperature", "f32")))

CASSIE_OUT = Layout("cassie_out_t", (
    F("pelvis", PELVIS_OUT), F("leftLeg", LEG_OUT), F("rightLeg", LEG_OUT),
    F("isCalibrated", "bool"), F("messages", "i16", 4)), packed_size=697)

CASSIE_USER_IN = Layout("cassie_user_in_t", (
    F("torque", "f32", N_MOTORS), F("telemetry", "i16", N_TELEMETRY)), packed_size=58)

CASSIE_OUT_SIZE = CASSIE_OUT.size                        # 697
CASSIE_USER_IN_SIZE = CASSIE_USER_IN.size                # 58
CASSIE_OUT_DATAGRAM_SIZE = HEADER_SIZE + CASSIE_OUT_SIZE          # 699
CASSIE_USER_IN_DATAGRAM_SIZE = HEADER_SIZE + CASSIE_USER_IN_SIZE  # 60

# The ten motors in cassie_user_in_t.torque order (and the leg drives of cassie_out_t).
MOTOR_ORDER = ("left_hip_roll", "left_hip_yaw", "left_hip_pitch", "left_knee", "left_foot",
               "right_hip_roll", "right_hip_yaw", "right_hip_pitch", "right_knee", "right_foot")
LEG_DRIVES = ("hipRollDrive", "hipYawDrive", "hipPitchDrive", "kneeDrive", "footDrive")


def pack_cassie_out(value: Mapping[str, Any]) -> bytes:
    """697 bytes of a ``cassie_out_t`` value."""
    return CASSIE_OUT.pack(value)


def unpack_cassie_out(data: bytes) -> dict:
    return CASSIE_OUT.unpack(data)


def pack_cassie_user_in(value: Mapping[str, Any]) -> bytes:
    """58 bytes of a ``cassie_user_in_t`` value (``torque``: 10 N m at the motor, ``telemetry``)."""
    return CASSIE_USER_IN.pack(value)


def unpack_cassie_user_in(data: bytes) -> dict:
    return CASSIE_USER_IN.unpack(data)


# -- the 2-byte header --------------------------------------------------------------------------
def frame(header: bytes, payload: bytes) -> bytes:
    """One datagram: the 2-byte header, then the packed struct."""
    if len(header) != HEADER_SIZE:
        raise CassiePacketError(f"header has {len(header)} bytes, expected {HEADER_SIZE}")
    return bytes(header) + bytes(payload)


def split_datagram(data: bytes, layout: Layout) -> tuple[bytes, dict]:
    """(header, unpacked struct) of one datagram carrying ``layout``; a wrong length is an error."""
    expected = HEADER_SIZE + layout.size
    if len(data) != expected:
        raise CassiePacketError(
            f"{layout.name} datagram: {len(data)} bytes, expected {expected} "
            f"({HEADER_SIZE}-byte header + {layout.size})")
    return bytes(data[:HEADER_SIZE]), layout.unpack(bytes(data[HEADER_SIZE:]))


def _int8(n: int) -> int:
    n &= 0xFF
    return n - 256 if n >= 128 else n


@dataclass
class SequenceTracker:
    """One side's header bookkeeping: its own counter, the other side's, the round trip.

    ``answer(header_in)`` advances the own counter and returns the header to send:
    ``[own counter, counter of header_in]``.  ``delay`` is the number of own packets sent since the
    one the other side last looped back; ``seq_in_diff`` is how far the incoming counter moved
    (1 when nothing was lost), both as signed 8-bit differences.
    """

    seq_out: int = 0
    seq_in_last: int = 0
    delay: int = 0
    seq_in_diff: int = 0

    def answer(self, header_in: bytes) -> bytes:
        if len(header_in) != HEADER_SIZE:
            raise CassiePacketError(f"header has {len(header_in)} bytes, expected {HEADER_SIZE}")
        self.seq_out = (self.seq_out + 1) % SEQ_MODULUS
        seq_in, loopback = header_in[0], header_in[1]
        self.delay = _int8(self.seq_out - loopback)
        self.seq_in_diff = _int8(seq_in - self.seq_in_last)
        self.seq_in_last = seq_in
        return bytes((self.seq_out, seq_in))
