"""The ROS 2 message types the gateway speaks, as data, and what ROS 2 derives from them.

Each type is a list of ``(field name, field type)`` in ``.msg`` syntax: a primitive (``float64``,
``uint8``, ``string``, ``string<=N``), a full type name ``pkg/msg/Type``, either followed by ``[]``
(sequence), ``[N]`` (fixed array) or ``[<=N]`` (bounded sequence). Constants and default values are
left out: neither changes the CDR layout nor the type hash.

From a definition this module derives
- the DDS type name rmw_zenoh puts in its keys (``nav_msgs::msg::dds_::Odometry_``),
- the RIHS01 type hash of REP 2016: SHA-256 of the JSON form of the type description (the type's
  fields, then every type it refers to, sorted by name; each field as name, type id, capacity,
  string capacity and nested type name), printed with ``", "`` and ``": "`` separators,
- the ``ros2msg`` schema text rosbag2 stores in MCAP: the type's own fields, then each referenced type
  after a line of 80 ``=`` and ``MSG: pkg/Type``.
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass

# name -> (struct format, size in bytes, numpy dtype, REP 2016 field type id)
PRIMITIVES: dict[str, tuple[str, int, str, int]] = {
    "bool": ("?", 1, "?", 15),
    "byte": ("B", 1, "u1", 16),
    "char": ("B", 1, "u1", 3),  # rosidl maps .msg char to uint8
    "int8": ("b", 1, "i1", 2),
    "uint8": ("B", 1, "u1", 3),
    "int16": ("h", 2, "<i2", 4),
    "uint16": ("H", 2, "<u2", 5),
    "int32": ("i", 4, "<i4", 6),
    "uint32": ("I", 4, "<u4", 7),
    "int64": ("q", 8, "<i8", 8),
    "uint64": ("Q", 8, "<u8", 9),
    "float32": ("f", 4, "<f4", 10),
    "float64": ("d", 8, "<f8", 11),
}
TYPE_ID_NESTED = 1
TYPE_ID_STRING = 17
TYPE_ID_BOUNDED_STRING = 21
ID_OFFSET = {"single": 0, "array": 48, "bounded": 96, "sequence": 144}
SEPARATOR = "=" * 80

_FIELD_TYPE = re.compile(r"^(?P<base>[A-Za-z0-9_/]+)(?:<=(?P<strcap>\d+))?"
                         r"(?:\[(?P<bound><=)?(?P<size>\d*)\])?$")


@dataclass(frozen=True)
class FieldType:
    base: str  # a primitive, "string", or a full type name pkg/msg/Type
    kind: str = "single"  # single | array (fixed size) | bounded | sequence
    size: int = 0  # array size or sequence bound
    string_capacity: int = 0

    @property
    def nested(self) -> bool:
        return self.base not in PRIMITIVES and self.base != "string"

    @staticmethod
    def parse(text: str) -> "FieldType":
        match = _FIELD_TYPE.match(text)
        if match is None:
            raise ValueError(f"field type {text!r} is not .msg syntax")
        base, size = match["base"], match["size"]
        if match["bound"]:
            kind = "bounded"
        elif match.group(0).endswith("[]"):
            kind = "sequence"
        elif size:
            kind = "array"
        else:
            kind = "single"
        if kind in ("bounded", "array") and not size:
            raise ValueError(f"field type {text!r}: missing size")
        if base not in PRIMITIVES and base != "string" and base.count("/") != 2:
            raise ValueError(f"field type {text!r}: nested types are written pkg/msg/Type")
        strcap = int(match["strcap"] or 0)
        if strcap and base != "string":
            raise ValueError(f"field type {text!r}: only strings take <=N")
        return FieldType(base, kind, int(size or 0), strcap)

    def short(self) -> str:
        """The type as a .msg file writes it (nested types as pkg/Type)."""
        base = self.base
        if self.nested:
            pkg, _, name = base.split("/")
            base = f"{pkg}/{name}"
        elif self.string_capacity:
            base = f"string<={self.string_capacity}"
        suffix = {"single": "", "array": f"[{self.size}]", "bounded": f"[<={self.size}]",
                  "sequence": "[]"}[self.kind]
        return base + suffix

    def description(self) -> dict:
        """The field type as REP 2016's type description holds it."""
        if self.nested:
            type_id = TYPE_ID_NESTED
        elif self.base == "string":
            type_id = TYPE_ID_BOUNDED_STRING if self.string_capacity else TYPE_ID_STRING
        else:
            type_id = PRIMITIVES[self.base][3]
        return {"type_id": type_id + ID_OFFSET[self.kind],
                "capacity": self.size if self.kind in ("array", "bounded") else 0,
                "string_capacity": self.string_capacity,
                "nested_type_name": self.base if self.nested else ""}


class Registry:
    """ROS 2 message definitions by full name (``pkg/msg/Type``), each a list of fields."""

    def __init__(self) -> None:
        self.fields: dict[str, tuple[tuple[str, FieldType], ...]] = {}

    def add(self, name: str, fields: list[tuple[str, str]]) -> None:
        if name.count("/") != 2 or "/msg/" not in name:
            raise ValueError(f"type name {name!r} is not pkg/msg/Type")
        if not fields:
            raise ValueError(f"{name}: a message needs at least one field")
        self.fields[name] = tuple((fname, FieldType.parse(ftype)) for fname, ftype in fields)

    def __getitem__(self, name: str) -> tuple[tuple[str, FieldType], ...]:
        try:
            return self.fields[name]
        except KeyError:
            raise KeyError(f"unknown ROS 2 type {name!r}") from None

    def references(self, name: str) -> list[str]:
        """Every type ``name`` refers to, directly or not, sorted by name."""
        seen: set[str] = set()
        todo = [ft.base for _, ft in self[name] if ft.nested]
        while todo:
            ref = todo.pop()
            if ref not in seen:
                seen.add(ref)
                todo.extend(ft.base for _, ft in self[ref] if ft.nested)
        return sorted(seen)

    def type_description(self, name: str) -> dict:
        def individual(type_name: str) -> dict:
            return {"type_name": type_name,
                    "fields": [{"name": fname, "type": ft.description()} for fname, ft in self[type_name]]}

        return {"type_description": individual(name),
                "referenced_type_descriptions": [individual(ref) for ref in self.references(name)]}

    def type_hash(self, name: str) -> str:
        """The RIHS01 hash of REP 2016 (what rosidl writes into ``<Type>.json``)."""
        text = json.dumps(self.type_description(name), ensure_ascii=True, allow_nan=False,
                          indent=None, separators=(", ", ": "), sort_keys=False)
        return "RIHS01_" + hashlib.sha256(text.encode("utf-8")).hexdigest()

    def schema_text(self, name: str) -> str:
        """The ``ros2msg`` schema rosbag2 stores in MCAP for ``name``."""
        def body(type_name: str) -> str:
            return "\n".join(f"{ft.short()} {fname}" for fname, ft in self[type_name])

        parts = [body(name)]
        for ref in self.references(name):
            pkg, _, short = ref.split("/")
            parts.append(f"{SEPARATOR}\nMSG: {pkg}/{short}\n{body(ref)}")
        return "\n".join(parts) + "\n"


def dds_type_name(name: str) -> str:
    """``nav_msgs/msg/Odometry`` -> ``nav_msgs::msg::dds_::Odometry_`` (the name in rmw_zenoh keys)."""
    pkg, sub, short = name.split("/")
    return f"{pkg}::{sub}::dds_::{short}_"


TYPES = Registry()
_DEFS: dict[str, list[tuple[str, str]]] = {
    "builtin_interfaces/msg/Time": [("sec", "int32"), ("nanosec", "uint32")],
    "std_msgs/msg/Header": [("stamp", "builtin_interfaces/msg/Time"), ("frame_id", "string")],
    "std_msgs/msg/MultiArrayDimension": [("label", "string"), ("size", "uint32"), ("stride", "uint32")],
    "std_msgs/msg/MultiArrayLayout": [("dim", "std_msgs/msg/MultiArrayDimension[]"),
                                      ("data_offset", "uint32")],
    "std_msgs/msg/Float32MultiArray": [("layout", "std_msgs/msg/MultiArrayLayout"), ("data", "float32[]")],
    "geometry_msgs/msg/Point": [("x", "float64"), ("y", "float64"), ("z", "float64")],
    "geometry_msgs/msg/Vector3": [("x", "float64"), ("y", "float64"), ("z", "float64")],
    "geometry_msgs/msg/Quaternion": [("x", "float64"), ("y", "float64"), ("z", "float64"), ("w", "float64")],
    "geometry_msgs/msg/Pose": [("position", "geometry_msgs/msg/Point"),
                               ("orientation", "geometry_msgs/msg/Quaternion")],
    "geometry_msgs/msg/PoseStamped": [("header", "std_msgs/msg/Header"), ("pose", "geometry_msgs/msg/Pose")],
    "geometry_msgs/msg/PoseWithCovariance": [("pose", "geometry_msgs/msg/Pose"), ("covariance", "float64[36]")],
    "geometry_msgs/msg/Twist": [("linear", "geometry_msgs/msg/Vector3"), ("angular", "geometry_msgs/msg/Vector3")],
    "geometry_msgs/msg/TwistStamped": [("header", "std_msgs/msg/Header"), ("twist", "geometry_msgs/msg/Twist")],
    "geometry_msgs/msg/TwistWithCovariance": [("twist", "geometry_msgs/msg/Twist"),
                                              ("covariance", "float64[36]")],
    "geometry_msgs/msg/PointStamped": [("header", "std_msgs/msg/Header"), ("point", "geometry_msgs/msg/Point")],
    "geometry_msgs/msg/Transform": [("translation", "geometry_msgs/msg/Vector3"),
                                    ("rotation", "geometry_msgs/msg/Quaternion")],
    "geometry_msgs/msg/TransformStamped": [("header", "std_msgs/msg/Header"), ("child_frame_id", "string"),
                                           ("transform", "geometry_msgs/msg/Transform")],
    "tf2_msgs/msg/TFMessage": [("transforms", "geometry_msgs/msg/TransformStamped[]")],
    "nav_msgs/msg/Odometry": [("header", "std_msgs/msg/Header"), ("child_frame_id", "string"),
                              ("pose", "geometry_msgs/msg/PoseWithCovariance"),
                              ("twist", "geometry_msgs/msg/TwistWithCovariance")],
    "nav_msgs/msg/Path": [("header", "std_msgs/msg/Header"), ("poses", "geometry_msgs/msg/PoseStamped[]")],
    "nav_msgs/msg/MapMetaData": [("map_load_time", "builtin_interfaces/msg/Time"), ("resolution", "float32"),
                                 ("width", "uint32"), ("height", "uint32"),
                                 ("origin", "geometry_msgs/msg/Pose")],
    "nav_msgs/msg/OccupancyGrid": [("header", "std_msgs/msg/Header"), ("info", "nav_msgs/msg/MapMetaData"),
                                   ("data", "int8[]")],
    "sensor_msgs/msg/Image": [("header", "std_msgs/msg/Header"), ("height", "uint32"), ("width", "uint32"),
                              ("encoding", "string"), ("is_bigendian", "uint8"), ("step", "uint32"),
                              ("data", "uint8[]")],
    "sensor_msgs/msg/RegionOfInterest": [("x_offset", "uint32"), ("y_offset", "uint32"), ("height", "uint32"),
                                         ("width", "uint32"), ("do_rectify", "bool")],
    "sensor_msgs/msg/CameraInfo": [("header", "std_msgs/msg/Header"), ("height", "uint32"), ("width", "uint32"),
                                   ("distortion_model", "string"), ("d", "float64[]"), ("k", "float64[9]"),
                                   ("r", "float64[9]"), ("p", "float64[12]"), ("binning_x", "uint32"),
                                   ("binning_y", "uint32"), ("roi", "sensor_msgs/msg/RegionOfInterest")],
    "rosgraph_msgs/msg/Clock": [("clock", "builtin_interfaces/msg/Time")],
    # grid_map_msgs as in ANYbotics/grid_map's ROS 2 branches (humble, jazzy, rolling)
    "grid_map_msgs/msg/GridMapInfo": [("resolution", "float64"), ("length_x", "float64"),
                                      ("length_y", "float64"), ("pose", "geometry_msgs/msg/Pose")],
    "grid_map_msgs/msg/GridMap": [("header", "std_msgs/msg/Header"), ("info", "grid_map_msgs/msg/GridMapInfo"),
                                  ("layers", "string[]"), ("basic_layers", "string[]"),
                                  ("data", "std_msgs/msg/Float32MultiArray[]"),
                                  ("outer_start_index", "uint16"), ("inner_start_index", "uint16")],
}
for _name, _fields in _DEFS.items():
    TYPES.add(_name, _fields)
