"""Field schemas and the message registry.

Every wire message is a frozen dataclass declared with :func:`message`. Each field carries a
:class:`FieldSpec` in its metadata that says what the codec accepts: scalar kind, numeric range,
array dtype and shape, finiteness. The same spec validates on encode and on decode, so a host can
neither publish nor accept a value outside the contract.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

ANY = -1  # wildcard dimension in an array shape


@dataclass(frozen=True)
class FieldSpec:
    kind: str  # float | int | bool | str | enum | array | str_list | num_map
    lo: float | None = None
    hi: float | None = None
    optional: bool = False
    allow_inf: bool = False
    dtype: str | None = None
    shape: tuple[int, ...] | None = None
    enum_type: type[enum.Enum] | None = None
    max_len: int = 256


def _field(spec: FieldSpec, default: Any = dataclasses.MISSING) -> Any:
    if default is dataclasses.MISSING:
        return dataclasses.field(metadata={"spec": spec})
    return dataclasses.field(default=default, metadata={"spec": spec})


def f64(lo: float | None = None, hi: float | None = None, *, optional: bool = False) -> Any:
    """A finite float in [lo, hi]; ``optional`` admits None (and defaults to it)."""
    spec = FieldSpec("float", lo=lo, hi=hi, optional=optional)
    return _field(spec, None) if optional else _field(spec)


def i64(lo: int | None = None, hi: int | None = None) -> Any:
    return _field(FieldSpec("int", lo=lo, hi=hi))


def flag(default: bool | None = None) -> Any:
    return _field(FieldSpec("bool"), dataclasses.MISSING if default is None else default)


def text(max_len: int = 256, default: str | None = None) -> Any:
    return _field(FieldSpec("str", max_len=max_len), dataclasses.MISSING if default is None else default)


def choice(enum_type: type[enum.Enum]) -> Any:
    return _field(FieldSpec("enum", enum_type=enum_type))


def array(dtype: str, shape: tuple[int, ...], lo: float | None = None, hi: float | None = None,
          *, allow_inf: bool = False) -> Any:
    """A numpy array of ``dtype`` (numpy string, e.g. "<f4") and ``shape`` (ANY for free dims)."""
    return _field(FieldSpec("array", lo=lo, hi=hi, dtype=np.dtype(dtype).str, shape=shape,
                            allow_inf=allow_inf))


def str_list(max_len: int = 64) -> Any:
    return _field(FieldSpec("str_list", max_len=max_len), ())


def num_map() -> Any:
    """A mapping from short strings to finite numbers (counters, rates)."""
    return dataclasses.field(default_factory=dict, metadata={"spec": FieldSpec("num_map")})


REGISTRY: dict[str, type] = {}


def _fields_equal(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.dtype == b.dtype
                and a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=False)))
    return a == b


def message(schema: str, version: int) -> Callable[[type], type]:
    """Declare a wire message: a frozen dataclass registered under ``schema`` at ``version``."""

    def wrap(cls: type) -> type:
        cls = dataclass(frozen=True, eq=False)(cls)
        cls.SCHEMA = schema
        cls.VERSION = version
        cls.SPECS = {f.name: f.metadata["spec"] for f in dataclasses.fields(cls)}

        def __eq__(self: Any, other: Any) -> bool:
            if type(self) is not type(other):
                return NotImplemented
            return all(_fields_equal(getattr(self, n), getattr(other, n)) for n in self.SPECS)

        cls.__eq__ = __eq__
        cls.__hash__ = None
        if schema in REGISTRY:
            raise ValueError(f"schema {schema!r} declared twice")
        REGISTRY[schema] = cls
        return cls

    return wrap


def check_value(path: str, spec: FieldSpec, value: Any, error: type[ValueError]) -> Any:
    """Validate ``value`` against ``spec``; return it normalised (enums, arrays). Raise ``error``."""
    if value is None:
        if spec.optional:
            return None
        raise error(path, "is missing (None)")
    kind = spec.kind
    if kind == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
            raise error(path, f"expected a number, got {type(value).__name__}")
        value = float(value)
        if not math.isfinite(value):
            raise error(path, f"must be finite, got {value}")
        _check_range(path, spec, value, error)
        return value
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise error(path, f"expected an integer, got {type(value).__name__}")
        value = int(value)
        _check_range(path, spec, value, error)
        return value
    if kind == "bool":
        if not isinstance(value, (bool, np.bool_)):
            raise error(path, f"expected a bool, got {type(value).__name__}")
        return bool(value)
    if kind == "str":
        if not isinstance(value, str):
            raise error(path, f"expected a string, got {type(value).__name__}")
        if len(value) > spec.max_len:
            raise error(path, f"longer than {spec.max_len} characters")
        return value
    if kind == "enum":
        assert spec.enum_type is not None
        if isinstance(value, spec.enum_type):
            return value
        try:
            return spec.enum_type(value)
        except ValueError:
            allowed = [m.value for m in spec.enum_type]
            raise error(path, f"{value!r} is not one of {allowed}") from None
    if kind == "str_list":
        if not isinstance(value, (list, tuple)):
            raise error(path, f"expected a list of strings, got {type(value).__name__}")
        out = []
        for i, item in enumerate(value):
            if not isinstance(item, str) or len(item) > 256:
                raise error(f"{path}[{i}]", "expected a string of at most 256 characters")
            out.append(item)
        if len(out) > spec.max_len:
            raise error(path, f"more than {spec.max_len} entries")
        return tuple(out)
    if kind == "num_map":
        if not isinstance(value, dict):
            raise error(path, f"expected a map, got {type(value).__name__}")
        if len(value) > 256:
            raise error(path, "more than 256 entries")
        out_map: dict[str, float | int] = {}
        for key, item in value.items():
            if not isinstance(key, str) or len(key) > 128:
                raise error(path, f"key {key!r} is not a short string")
            if isinstance(item, bool) or not isinstance(item, (int, float)) or not math.isfinite(item):
                raise error(f"{path}.{key}", f"expected a finite number, got {item!r}")
            out_map[key] = item
        return out_map
    if kind == "array":
        return _check_array(path, spec, value, error)
    raise error(path, f"unknown field kind {kind}")


def _check_range(path: str, spec: FieldSpec, value: float, error: type[ValueError]) -> None:
    if spec.lo is not None and value < spec.lo:
        raise error(path, f"{value} is below the minimum {spec.lo}")
    if spec.hi is not None and value > spec.hi:
        raise error(path, f"{value} is above the maximum {spec.hi}")


def _check_array(path: str, spec: FieldSpec, value: Any, error: type[ValueError]) -> np.ndarray:
    if not isinstance(value, np.ndarray):
        raise error(path, f"expected a numpy array, got {type(value).__name__}")
    if value.dtype.str != spec.dtype:
        raise error(path, f"expected dtype {spec.dtype}, got {value.dtype.str}")
    assert spec.shape is not None
    if value.ndim != len(spec.shape) or any(
            want != ANY and want != got for want, got in zip(spec.shape, value.shape)):
        want_txt = tuple("*" if d == ANY else d for d in spec.shape)
        raise error(path, f"expected shape {want_txt}, got {value.shape}")
    if value.size and value.dtype.kind == "f":
        lo, hi = float(value.min()), float(value.max())
        if not (math.isfinite(lo) and math.isfinite(hi)):  # slow path only for non-finite arrays
            if np.isnan(value).any():
                raise error(path, "contains NaN")
            if not spec.allow_inf:
                raise error(path, "contains inf")
            finite = value[np.isfinite(value)]
            if not finite.size:
                return value
            lo, hi = float(finite.min()), float(finite.max())
        _check_array_range(path, spec, lo, hi, error)
    elif value.size and value.dtype.kind in "iu":
        _check_array_range(path, spec, float(value.min()), float(value.max()), error)
    return value


def _check_array_range(path: str, spec: FieldSpec, lo: float, hi: float,
                       error: type[ValueError]) -> None:
    if spec.lo is not None and lo < spec.lo:
        raise error(path, f"element {lo} is below the minimum {spec.lo}")
    if spec.hi is not None and hi > spec.hi:
        raise error(path, f"element {hi} is above the maximum {spec.hi}")
