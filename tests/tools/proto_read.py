"""A minimal protobuf wire-format reader, to check Foxglove scene messages in tests.

``fields(data)`` maps field number -> list of raw values: ints for varints, bytes for
length-delimited fields (sub-messages, strings, packed arrays), 8-byte and 4-byte little-endian
bytes for fixed64 / fixed32. Proto3 leaves out fields at their default (0, empty), so a missing
number means the default.
"""

import struct


def _varint(data: bytes, pos: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        byte = data[pos]
        pos += 1
        value |= (byte & 0x7F) << shift
        if not byte & 0x80:
            return value, pos
        shift += 7


def fields(data: bytes) -> dict[int, list]:
    out: dict[int, list] = {}
    pos = 0
    while pos < len(data):
        key, pos = _varint(data, pos)
        number, wire = key >> 3, key & 7
        if wire == 0:
            value, pos = _varint(data, pos)
        elif wire == 1:
            value, pos = data[pos:pos + 8], pos + 8
        elif wire == 2:
            length, pos = _varint(data, pos)
            value, pos = data[pos:pos + length], pos + length
        elif wire == 5:
            value, pos = data[pos:pos + 4], pos + 4
        else:
            raise ValueError(f"unsupported wire type {wire} at byte {pos}")
        out.setdefault(number, []).append(value)
    return out


def double(msg: dict[int, list], number: int) -> float:
    """A double field (0.0 when absent)."""
    return struct.unpack("<d", msg[number][-1])[0] if number in msg else 0.0


def vector(msg: bytes, numbers: tuple[int, ...] = (1, 2, 3)) -> tuple[float, ...]:
    """The doubles of a sub-message such as foxglove.Vector3 (x=1, y=2, z=3) or Color (r, g, b, a)."""
    sub = fields(msg)
    return tuple(double(sub, n) for n in numbers)
