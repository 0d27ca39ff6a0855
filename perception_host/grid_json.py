"""The grid as JSON (format in docs/grid_format.md): what `hcnav map` writes and tests read back.

JSON has no infinity, so `admissible_height_m` holds `null` where nothing is overhead (+inf in
`GridMapData`). Rows are y, columns x, row 0 first (the southmost row, lowest y).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from messages.grid import GridMapData

FORMAT = "hcnav.grid"
FORMAT_VERSION = 1


def grid_to_json_dict(grid: GridMapData, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """Plain-JSON form of the grid; `extra` (JSON-able) is stored under "meta"."""
    heights = [[None if math.isinf(h) else round(float(h), 4) for h in row]
               for row in grid.admissible_height_m]
    return {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "origin_xy_m": [float(grid.origin_xy_m[0]), float(grid.origin_xy_m[1])],
        "resolution_m": float(grid.resolution_m),
        "rows": int(grid.shape[0]),
        "cols": int(grid.shape[1]),
        "stamp_s": float(grid.stamp_s),
        "classes": {"0": "unexplored", "1": "free", "2": "height_constrained", "3": "obstacle"},
        "cell_class": grid.cell_class.astype(int).tolist(),
        "admissible_height_m": heights,
        "meta": dict(extra or {}),
    }


def grid_from_json_dict(data: dict[str, Any]) -> GridMapData:
    """Inverse of `grid_to_json_dict`; raises ValueError naming the bad field."""
    if data.get("format") != FORMAT or data.get("version") != FORMAT_VERSION:
        raise ValueError(f"not a {FORMAT} v{FORMAT_VERSION} document: format={data.get('format')!r} "
                         f"version={data.get('version')!r}")
    try:
        classes = np.array(data["cell_class"], dtype=np.uint8)
        heights = np.array([[np.inf if h is None else h for h in row]
                            for row in data["admissible_height_m"]], dtype=np.float32)
        shape = (int(data["rows"]), int(data["cols"]))
        origin = tuple(float(v) for v in data["origin_xy_m"])
        resolution = float(data["resolution_m"])
        stamp = float(data["stamp_s"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"malformed grid document: {exc}") from exc
    if classes.shape != shape or heights.shape != shape:
        raise ValueError(f"cell_class {classes.shape} / admissible_height_m {heights.shape} do not "
                         f"match rows x cols {shape}")
    return GridMapData(origin_xy_m=origin, resolution_m=resolution, admissible_height_m=heights,
                       cell_class=classes, stamp_s=stamp)
