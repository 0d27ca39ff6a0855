"""CDR (OMG XCDR1, little-endian), the serialization ROS 2 and rmw_zenoh use, for the types of
:mod:`ros2_gateway.msgdefs`.

A payload starts with the 4-byte encapsulation header ``00 01 00 00`` (CDR_LE). Every primitive is
aligned to its own size (8 for float64, int64), counted from the end of that header; strings are a
uint32 length including the terminating NUL, the UTF-8 bytes and the NUL; sequences a uint32 count
and their elements; fixed arrays only their elements. Nested messages are their fields in order.

Values are plain data: a message is a dict of its fields, a nested sequence a list of dicts, a
sequence or array of primitives a numpy array (or any sequence of numbers, or ``bytes`` for
``uint8``/``byte``/``int8`` data). Encoding refuses a missing or unknown field, a fixed array of the
wrong length, a bounded sequence or string over its bound and out-of-range integers
(:class:`CdrError`); decoding refuses a wrong header, a truncated payload and trailing bytes beyond
the final alignment padding.
"""

from __future__ import annotations

import struct
from typing import Any

import numpy as np

from ros2_gateway.msgdefs import PRIMITIVES, TYPES, FieldType, Registry

HEADER_LE = b"\x00\x01\x00\x00"
_U32 = struct.Struct("<I")


class CdrError(ValueError):
    """A value does not fit its ROS 2 type, or bytes are not a CDR payload of that type."""


class _Writer:
    def __init__(self) -> None:
        self.parts: list[bytes] = []
        self.pos = 0

    def align(self, size: int) -> None:
        pad = -self.pos % size
        if pad:
            self.parts.append(b"\x00" * pad)
            self.pos += pad

    def raw(self, data: bytes, align: int) -> None:
        self.align(align)
        self.parts.append(data)
        self.pos += len(data)


def _primitive_bytes(path: str, base: str, value: Any, count: int | None) -> bytes:
    """Little-endian bytes of ``count`` primitives (None: one scalar)."""
    fmt, _, dtype, _ = PRIMITIVES[base]
    if count is None:
        try:
            return struct.pack("<" + fmt, value)
        except struct.error as exc:
            raise CdrError(f"{path}: {value!r} does not fit {base} ({exc})") from None
    if isinstance(value, (bytes, bytearray, memoryview)) and dtype in ("u1", "i1"):
        return bytes(value)
    arr = np.asarray(value)
    if arr.ndim != 1:
        arr = arr.reshape(-1)
    if dtype != "?" and arr.dtype.kind in "iu" and np.dtype(dtype).kind in "iu" and arr.size:
        info = np.iinfo(np.dtype(dtype))
        if arr.min() < info.min or arr.max() > info.max:
            raise CdrError(f"{path}: values outside {base}")
    return np.ascontiguousarray(arr, dtype=np.dtype(dtype)).tobytes()


def _write_string(w: _Writer, path: str, value: Any, capacity: int) -> None:
    if not isinstance(value, str):
        raise CdrError(f"{path}: expected a string, got {type(value).__name__}")
    data = value.encode("utf-8")
    if b"\x00" in data:
        raise CdrError(f"{path}: NUL inside a string")
    if capacity and len(data) > capacity:
        raise CdrError(f"{path}: string longer than {capacity}")
    w.raw(_U32.pack(len(data) + 1), 4)
    w.raw(data + b"\x00", 1)


def _write_field(w: _Writer, reg: Registry, path: str, ft: FieldType, value: Any) -> None:
    if ft.kind == "single":
        if ft.nested:
            _write_struct(w, reg, path, ft.base, value)
        elif ft.base == "string":
            _write_string(w, path, value, ft.string_capacity)
        else:
            w.raw(_primitive_bytes(path, ft.base, value, None), PRIMITIVES[ft.base][1])
        return
    items = value if ft.nested or ft.base == "string" else None
    n = len(value)
    if ft.kind == "array" and n != ft.size:
        raise CdrError(f"{path}: fixed array of {ft.size}, got {n}")
    if ft.kind == "bounded" and n > ft.size:
        raise CdrError(f"{path}: sequence bound {ft.size}, got {n}")
    if ft.kind != "array":
        w.raw(_U32.pack(n), 4)
    if items is not None:
        for i, item in enumerate(items):
            if ft.nested:
                _write_struct(w, reg, f"{path}[{i}]", ft.base, item)
            else:
                _write_string(w, f"{path}[{i}]", item, ft.string_capacity)
    elif n:
        w.raw(_primitive_bytes(path, ft.base, value, n), PRIMITIVES[ft.base][1])


def _write_struct(w: _Writer, reg: Registry, path: str, type_name: str, value: Any) -> None:
    fields = reg[type_name]
    if not isinstance(value, dict):
        raise CdrError(f"{path or type_name}: expected a dict for {type_name}, got {type(value).__name__}")
    names = [name for name, _ in fields]
    if set(value) != set(names):
        missing, extra = sorted(set(names) - set(value)), sorted(set(value) - set(names))
        raise CdrError(f"{path or type_name}: {type_name} fields: missing {missing}, unknown {extra}")
    for name, ft in fields:
        _write_field(w, reg, f"{path}.{name}" if path else name, ft, value[name])


def serialize(type_name: str, value: dict, registry: Registry = TYPES) -> bytes:
    """CDR bytes (with the encapsulation header) of ``value`` as ROS 2 type ``type_name``."""
    w = _Writer()
    _write_struct(w, registry, "", type_name, value)
    return HEADER_LE + b"".join(w.parts)


class _Reader:
    def __init__(self, data: bytes) -> None:
        self.buf = memoryview(data)
        self.pos = 0

    def take(self, n: int, align: int) -> memoryview:
        self.pos += -self.pos % align
        end = self.pos + n
        if end > len(self.buf):
            raise CdrError(f"payload truncated at byte {self.pos + 4}")
        out = self.buf[self.pos:end]
        self.pos = end
        return out


def _read_string(r: _Reader) -> str:
    n = _U32.unpack(r.take(4, 4))[0]
    if n == 0:
        raise CdrError("string without its terminating NUL")
    data = bytes(r.take(n, 1))
    if data[-1] != 0:
        raise CdrError("string without its terminating NUL")
    try:
        return data[:-1].decode("utf-8")
    except UnicodeDecodeError as exc:
        raise CdrError(f"string is not UTF-8 ({exc})") from None


def _read_field(r: _Reader, reg: Registry, ft: FieldType) -> Any:
    if ft.kind == "single":
        if ft.nested:
            return _read_struct(r, reg, ft.base)
        if ft.base == "string":
            return _read_string(r)
        fmt, size, _, _ = PRIMITIVES[ft.base]
        return struct.unpack("<" + fmt, r.take(size, size))[0]
    n = ft.size if ft.kind == "array" else _U32.unpack(r.take(4, 4))[0]
    if ft.kind == "bounded" and n > ft.size:
        raise CdrError(f"sequence of {n} over its bound {ft.size}")
    if ft.nested:
        return [_read_struct(r, reg, ft.base) for _ in range(n)]
    if ft.base == "string":
        return [_read_string(r) for _ in range(n)]
    _, size, dtype, _ = PRIMITIVES[ft.base]
    if n == 0:
        return np.zeros(0, dtype=dtype)
    return np.frombuffer(r.take(n * size, size), dtype=dtype).copy()


def _read_struct(r: _Reader, reg: Registry, type_name: str) -> dict:
    return {name: _read_field(r, reg, ft) for name, ft in reg[type_name]}


def deserialize(type_name: str, data: bytes, registry: Registry = TYPES) -> dict:
    """The value of a CDR payload (little-endian encapsulation) of ROS 2 type ``type_name``."""
    if len(data) < 4 or bytes(data[:4]) != HEADER_LE:
        raise CdrError(f"not a little-endian CDR payload (header {bytes(data[:4]).hex() or 'missing'})")
    r = _Reader(bytes(data[4:]))
    value = _read_struct(r, registry, type_name)
    if len(r.buf) - r.pos > 3:  # at most alignment padding may follow the last field
        raise CdrError(f"{len(r.buf) - r.pos} bytes after the end of {type_name}")
    return value
