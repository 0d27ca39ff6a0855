"""JSON Schemas and the JSON encoding of hcnav messages, for MCAP recordings and viewers.

msgpack is exact but no viewer can display it, so a recording carries every message twice
(see ``hcnav.record``): the original msgpack bytes, and a JSON copy described by a JSON Schema
generated here from the field specs of ``messages.schema`` (``cls.SPECS``). Foxglove and Rerun read
JSON channels with a ``jsonschema`` schema; plots and raw-message panels work on them directly.

JSON layout of one message::

    {"header": {"schema": "hcnav.MapGrid", "version": 1, "stamp_s": 12.5, "seq": 3,
                "source": "perception_host"},
     <field>: <value>, ...}

Encoding rules (display copy; the msgpack channel is the exact record):

| field kind | JSON |
|---|---|
| float, int, bool, str | number, integer, boolean, string (optional fields: null when absent) |
| enum | its value (all wire enums are strings) |
| array | nested lists in the array's shape (row-major); float32 arrays rounded to 1e-6 |
| array with ``allow_inf`` | ``null`` for a non-finite element: in ``MapGrid.admissible_height_m`` null is +inf, "nothing overhead" (the codec rejects NaN; no publisher emits -inf) |
| str_list | list of strings |
| num_map | object of numbers |

JSON has no infinity, and a large sentinel would wreck plot axes, so null it is.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

import messages as m
from messages.schema import ANY, REGISTRY, FieldSpec

JSON_SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"
F32_DECIMALS = 6  # display rounding of float32 arrays (below float32 resolution above ~10 m)


def _bounded(schema: dict, spec: FieldSpec) -> dict:
    if spec.lo is not None:
        schema["minimum"] = spec.lo
    if spec.hi is not None:
        schema["maximum"] = spec.hi
    return schema


def _array_schema(spec: FieldSpec) -> dict:
    dtype = np.dtype(spec.dtype)
    leaf_type = "integer" if dtype.kind in "iu" else "number"
    leaf: dict[str, Any] = _bounded({"type": ["number", "null"] if spec.allow_inf else leaf_type}, spec)
    if spec.allow_inf:
        leaf["description"] = "null where the value is +inf (nothing overhead)"
    schema = leaf
    for dim in reversed(spec.shape or ()):
        schema = {"type": "array", "items": schema}
        if dim != ANY:
            schema["minItems"] = schema["maxItems"] = dim
    schema["description"] = f"{dtype.str} array of shape {tuple('*' if d == ANY else d for d in spec.shape)}"
    return schema


def field_schema(spec: FieldSpec) -> dict:
    """The JSON Schema of one field."""
    kind = spec.kind
    if kind == "float":
        schema = _bounded({"type": "number"}, spec)
    elif kind == "int":
        schema = _bounded({"type": "integer"}, spec)
    elif kind == "bool":
        schema = {"type": "boolean"}
    elif kind == "str":
        schema = {"type": "string", "maxLength": spec.max_len}
    elif kind == "enum":
        values = [member.value for member in spec.enum_type]
        json_type = "string" if all(isinstance(v, str) for v in values) else "integer"
        schema = {"type": json_type, "enum": values}
    elif kind == "array":
        schema = _array_schema(spec)
    elif kind == "str_list":
        schema = {"type": "array", "items": {"type": "string", "maxLength": 256}, "maxItems": spec.max_len}
    elif kind == "num_map":
        schema = {"type": "object", "additionalProperties": {"type": "number"}, "maxProperties": 256}
    else:
        raise ValueError(f"unknown field kind {kind!r}")
    if spec.optional:
        return {"anyOf": [schema, {"type": "null"}]}
    return schema


def header_schema(cls: type) -> dict:
    return {
        "type": "object",
        "properties": {
            "schema": {"type": "string", "const": cls.SCHEMA},
            "version": {"type": "integer", "const": cls.VERSION},
            "stamp_s": {"type": "number", "description": "publish stamp, seconds of the clock in use"},
            "seq": {"type": "integer", "minimum": 0},
            "source": {"type": "string", "maxLength": 64},
        },
        "required": ["schema", "version", "stamp_s", "seq", "source"],
        "additionalProperties": False,
    }


def json_schema(cls: type) -> dict:
    """The JSON Schema of the JSON encoding of message type ``cls`` (a registered message)."""
    if getattr(cls, "SCHEMA", None) not in REGISTRY:
        raise ValueError(f"{cls!r} is not a registered hcnav message")
    if "header" in cls.SPECS:
        raise ValueError(f"{cls.SCHEMA} has a field named 'header', which the JSON layout reserves")
    doc = (cls.__doc__ or "").strip().splitlines()
    properties = {"header": header_schema(cls)}
    properties.update({name: field_schema(spec) for name, spec in cls.SPECS.items()})
    return {
        "$schema": JSON_SCHEMA_DIALECT,
        "title": cls.SCHEMA,
        "description": f"{cls.SCHEMA} v{cls.VERSION}" + (f": {doc[0]}" if doc else ""),
        "type": "object",
        "properties": properties,
        "required": ["header", *[n for n, s in cls.SPECS.items() if not s.optional]],
        "additionalProperties": False,
    }


def json_schema_bytes(cls: type) -> bytes:
    return json.dumps(json_schema(cls), sort_keys=True).encode()


def _array_json(spec: FieldSpec, value: np.ndarray) -> list:
    if value.dtype.kind != "f":
        return value.tolist()
    shown = np.round(value.astype(np.float64), F32_DECIMALS) if value.dtype.itemsize == 4 else value
    if spec.allow_inf:
        finite = np.isfinite(shown)
        if not finite.all():
            obj = shown.astype(object)
            obj[~finite] = None
            return obj.tolist()
    return shown.tolist()


def field_json(spec: FieldSpec, value: Any) -> Any:
    if value is None:
        return None
    if spec.kind == "array":
        return _array_json(spec, value)
    if spec.kind == "enum":
        return value.value
    if spec.kind == "str_list":
        return list(value)
    if spec.kind == "num_map":
        return dict(value)
    return value


def message_json(env: m.Envelope) -> dict:
    """The JSON form of a decoded message with its header (see the module docstring)."""
    head = env.header
    out: dict[str, Any] = {"header": {"schema": head.schema, "version": head.version,
                                      "stamp_s": head.stamp_s, "seq": head.seq, "source": head.source}}
    for name, spec in type(env.body).SPECS.items():
        out[name] = field_json(spec, getattr(env.body, name))
    return out


def message_json_bytes(env: m.Envelope) -> bytes:
    """UTF-8 JSON of ``message_json(env)``; strict JSON (no NaN/Infinity tokens)."""
    return json.dumps(message_json(env), allow_nan=False, separators=(",", ":")).encode()
