"""msgpack codec for hcnav messages.

Wire layout (a msgpack map)::

    {"h": [schema: str, version: int, stamp_s: float, seq: int, source: str],
     "b": {field: value, ...}}

numpy arrays travel as ``{"dtype": "<f4", "shape": [h, w], "data": <bytes>}`` (little-endian typed
binary); enums as their value. Decoding is strict: unknown schema or version, missing or extra
fields, wrong types, shapes, non-finite values and out-of-range values raise :class:`DecodeError`
naming the field.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass
from typing import Any

import msgpack
import numpy as np

from messages.errors import DecodeError, EncodeError
from messages.schema import REGISTRY, FieldSpec, check_value

MAX_MESSAGE_BYTES = 64 * 1024 * 1024


@dataclass(frozen=True)
class Header:
    schema: str
    version: int
    stamp_s: float
    seq: int
    source: str


@dataclass(frozen=True, eq=False)
class Envelope:
    header: Header
    body: Any


def _pack_value(spec: FieldSpec, value: Any) -> Any:
    if value is None:
        return None
    if spec.kind == "array":
        arr = np.ascontiguousarray(value)
        return {"dtype": arr.dtype.str, "shape": list(arr.shape), "data": arr.tobytes()}
    if spec.kind == "enum":
        return value.value
    if spec.kind == "str_list":
        return list(value)
    return value


def _unpack_array(path: str, spec: FieldSpec, raw: Any) -> np.ndarray:
    if not isinstance(raw, dict) or set(raw) != {"dtype", "shape", "data"}:
        raise DecodeError(path, "expected an array map with dtype, shape and data")
    dtype_txt, shape, data = raw["dtype"], raw["shape"], raw["data"]
    if not isinstance(dtype_txt, str) or dtype_txt != spec.dtype:
        raise DecodeError(path, f"expected dtype {spec.dtype}, got {dtype_txt!r}")
    if (not isinstance(shape, list) or len(shape) > 4
            or not all(isinstance(d, int) and not isinstance(d, bool) and 0 <= d < 1 << 31 for d in shape)):
        raise DecodeError(path, f"bad shape {shape!r}")
    if not isinstance(data, bytes):
        raise DecodeError(path, "array data must be binary")
    dtype = np.dtype(dtype_txt)
    count = math.prod(shape)
    if count * dtype.itemsize != len(data):
        raise DecodeError(path, f"{len(data)} bytes do not hold shape {tuple(shape)} of {dtype_txt}")
    return np.frombuffer(data, dtype=dtype, count=count).reshape(shape)


def encode(msg: Any, *, stamp_s: float, seq: int, source: str) -> bytes:
    """Validate ``msg`` and pack it with its header. Raises :class:`EncodeError`."""
    cls = type(msg)
    if getattr(cls, "SCHEMA", None) not in REGISTRY:
        raise EncodeError("<message>", f"{cls.__name__} is not a registered hcnav message")
    if not (isinstance(stamp_s, (int, float)) and math.isfinite(stamp_s)):
        raise EncodeError("header.stamp_s", f"must be finite, got {stamp_s!r}")
    body = {}
    for name, spec in cls.SPECS.items():
        value = check_value(name, spec, getattr(msg, name), EncodeError)
        body[name] = _pack_value(spec, value)
    for field, reason in getattr(msg, "check", lambda: [])():
        raise EncodeError(field, reason)
    header = [cls.SCHEMA, cls.VERSION, float(stamp_s), int(seq), source]
    return msgpack.packb({"h": header, "b": body}, use_bin_type=True)


def _decode_header(raw: Any) -> Header:
    if not isinstance(raw, list) or len(raw) != 5:
        raise DecodeError("header", "expected [schema, version, stamp_s, seq, source]")
    schema, version, stamp_s, seq, source = raw
    if not isinstance(schema, str):
        raise DecodeError("header.schema", "expected a string")
    if isinstance(version, bool) or not isinstance(version, int):
        raise DecodeError("header.version", "expected an integer")
    if isinstance(stamp_s, bool) or not isinstance(stamp_s, (int, float)) or not math.isfinite(stamp_s):
        raise DecodeError("header.stamp_s", f"expected a finite number, got {stamp_s!r}")
    if isinstance(seq, bool) or not isinstance(seq, int) or seq < 0:
        raise DecodeError("header.seq", f"expected a non-negative integer, got {seq!r}")
    if not isinstance(source, str) or len(source) > 64:
        raise DecodeError("header.source", "expected a short string")
    return Header(schema, version, float(stamp_s), seq, source)


def decode(data: bytes, expected: type | None = None) -> Envelope:
    """Unpack and validate one message. ``expected`` pins the message type (topic contract)."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise DecodeError("<bytes>", f"expected bytes, got {type(data).__name__}")
    if len(data) > MAX_MESSAGE_BYTES:
        raise DecodeError("<bytes>", f"{len(data)} bytes exceed {MAX_MESSAGE_BYTES}")
    try:
        raw = msgpack.unpackb(bytes(data), raw=False, strict_map_key=True, use_list=True)
    except Exception as exc:  # msgpack raises several unrelated types for bad input
        raise DecodeError("<bytes>", f"not valid msgpack ({type(exc).__name__}: {exc})") from None
    if not isinstance(raw, dict) or set(raw) != {"h", "b"}:
        raise DecodeError("<envelope>", "expected a map with keys 'h' and 'b'")
    header = _decode_header(raw["h"])
    cls = REGISTRY.get(header.schema)
    if cls is None:
        raise DecodeError("header.schema", f"unknown schema {header.schema!r}")
    if expected is not None and cls is not expected:
        raise DecodeError("header.schema", f"got {header.schema}, this topic carries {expected.SCHEMA}")
    if header.version != cls.VERSION:
        raise DecodeError("header.version",
                          f"{header.schema} version {header.version} is not supported (have {cls.VERSION})")
    body = raw["b"]
    if not isinstance(body, dict):
        raise DecodeError("body", "expected a map")
    extra = set(body) - set(cls.SPECS)
    if extra:
        raise DecodeError(sorted(extra)[0], "unknown field")
    values = {}
    for name, spec in cls.SPECS.items():
        if name not in body:
            if spec.optional:
                values[name] = None
                continue
            raise DecodeError(name, "missing")
        item = body[name]
        if spec.kind == "array" and item is not None:
            item = _unpack_array(name, spec, item)
        values[name] = check_value(name, spec, item, DecodeError)
    msg = cls(**values)
    for field, reason in getattr(msg, "check", lambda: [])():
        raise DecodeError(field, reason)
    return Envelope(header, msg)


def fields_of(msg: Any) -> dict[str, Any]:
    """The message's fields as a plain dict (arrays stay numpy)."""
    return {f.name: getattr(msg, f.name) for f in dataclasses.fields(msg)}


def to_jsonable(value: Any) -> Any:
    """A JSON-ready copy of a message or field value (for logs and ``hcnav echo``)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {k: to_jsonable(v) for k, v in fields_of(value).items()}
    if isinstance(value, np.ndarray):
        return [to_jsonable(v) for v in value.tolist()] if value.ndim else to_jsonable(value.item())
    if isinstance(value, enum.Enum):
        return value.value
    if isinstance(value, float) and not math.isfinite(value):
        return "inf" if value > 0 else ("-inf" if value < 0 else "nan")
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, dict):
        return {k: to_jsonable(v) for k, v in value.items()}
    return value
