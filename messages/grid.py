"""The 2.5D admissible-height grid in memory (docs/design.md §6, paper §VI-B): ``GridMapData``.

One type for both hosts: the perception host builds it (``perception_host.grid_map.build_grid``)
and publishes its fields as ``messages.MapGrid`` on ``map/grid``; the planning host turns that
message back into a ``GridMapData`` (``planning_host.planning_node.grid_from_message``) and its
pure planners work on it. It is not a wire message itself (the wire form is ``MapGrid``); it lives
beside the messages so that neither host imports the other (docs/ARCHITECTURE.md).

Layout
------
- ``admissible_height_m[row, col]`` and ``cell_class[row, col]``, shape ``(H, W)``;
  row = y index, col = x index.
- ``origin_xy_m`` is the world xy of the lower-left corner of cell (0, 0) (its smallest x and y),
  so cell ``(r, c)`` covers ``[ox + c res, ox + (c+1) res) x [oy + r res, oy + (r+1) res)`` and its
  centre is ``(ox + (c + 0.5) res, oy + (r + 0.5) res)``.
- Admissible height = lowest overhanging surface above the cell - 0.25 m (the sensor head);
  ``+inf`` means nothing overhead.
- Classes (``messages.CellClass``): 0 unexplored, 1 free (admissible >= 1.0 m),
  2 height-constrained (0.7 m .. 1.0 m), 3 obstacle (< 0.7 m, not traversable).

A ``GridMapData`` holds its own read-only copies: ``origin_xy_m`` a tuple of two floats,
``admissible_height_m`` float32, ``cell_class`` uint8.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from messages.types import CellClass

__all__ = ["GridMapData", "OutsideMap", "grid_from_classes"]


class OutsideMap(ValueError):
    """A world position lies outside the grid."""


@dataclasses.dataclass(frozen=True)
class GridMapData:
    """A 2.5D grid map (see the module docstring for the layout)."""

    origin_xy_m: tuple[float, float]
    resolution_m: float
    admissible_height_m: np.ndarray  # (H, W) float32, +inf where nothing is overhead
    cell_class: np.ndarray  # (H, W) uint8, messages.CellClass values
    stamp_s: float

    def __post_init__(self) -> None:
        origin = np.array(self.origin_xy_m, dtype=np.float64)
        if origin.shape != (2,) or not np.all(np.isfinite(origin)):
            raise ValueError(f"origin_xy_m must be 2 finite numbers, got {self.origin_xy_m!r}")
        if not (np.isfinite(self.resolution_m) and self.resolution_m > 0.0):
            raise ValueError(f"resolution_m must be positive, got {self.resolution_m!r}")
        height = np.array(self.admissible_height_m, dtype=np.float32)
        cls = np.array(self.cell_class)
        if height.ndim != 2 or height.shape[0] < 1 or height.shape[1] < 1:
            raise ValueError(f"admissible_height_m must be a non-empty H x W array, got shape {height.shape}")
        if cls.shape != height.shape:
            raise ValueError(f"cell_class shape {cls.shape} differs from admissible_height_m {height.shape}")
        if np.any(np.isnan(height)) or np.any(height == -np.inf):
            raise ValueError("admissible_height_m must be finite or +inf")
        if not np.issubdtype(cls.dtype, np.integer) or cls.min() < 0 or cls.max() > max(CellClass):
            raise ValueError(f"cell_class must hold integers 0..{int(max(CellClass))}, got dtype {cls.dtype}, "
                             f"range [{cls.min()}, {cls.max()}]")
        if not np.isfinite(self.stamp_s):
            raise ValueError(f"stamp_s must be finite, got {self.stamp_s!r}")
        origin.setflags(write=False)
        height.setflags(write=False)
        cls = cls.astype(np.uint8)
        cls.setflags(write=False)
        object.__setattr__(self, "origin_xy_m", (float(origin[0]), float(origin[1])))
        object.__setattr__(self, "_origin", origin)  # the same as an array, for the vector methods
        object.__setattr__(self, "resolution_m", float(self.resolution_m))
        object.__setattr__(self, "admissible_height_m", height)
        object.__setattr__(self, "cell_class", cls)
        object.__setattr__(self, "stamp_s", float(self.stamp_s))

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) = (rows along y, columns along x)."""
        return self.cell_class.shape  # type: ignore[return-value]

    def world_to_cell(self, xy_m: np.ndarray) -> np.ndarray:
        """Integer (row, col) of the cells containing world points ``xy_m`` (..., 2).

        Points outside the grid get indices outside ``[0, H) x [0, W)``; use :meth:`contains`.
        """
        xy = np.asarray(xy_m, dtype=np.float64)
        col_row = np.floor((xy - self._origin) / self.resolution_m).astype(np.int64)
        return col_row[..., ::-1].copy()

    def cell_center(self, row_col: np.ndarray) -> np.ndarray:
        """World xy (..., 2) of the centres of cells ``row_col`` (..., 2)."""
        rc = np.asarray(row_col, dtype=np.float64)
        return self._origin + (rc[..., ::-1] + 0.5) * self.resolution_m

    def contains(self, row_col: np.ndarray) -> np.ndarray:
        """Whether each (row, col) lies inside the grid."""
        rc = np.asarray(row_col)
        h, w = self.shape
        return (rc[..., 0] >= 0) & (rc[..., 0] < h) & (rc[..., 1] >= 0) & (rc[..., 1] < w)

    def cell_of(self, xy_m: np.ndarray) -> tuple[int, int]:
        """(row, col) of the one cell holding world point ``xy_m``; raises :class:`OutsideMap`."""
        rc = self.world_to_cell(np.asarray(xy_m, dtype=np.float64).reshape(2))
        if not bool(self.contains(rc)):
            raise OutsideMap(f"point {np.asarray(xy_m).tolist()} is outside the grid "
                             f"(origin {list(self.origin_xy_m)}, shape {self.shape}, "
                             f"resolution {self.resolution_m} m)")
        return int(rc[0]), int(rc[1])

    def all_cell_centers(self) -> np.ndarray:
        """World xy of every cell centre, shape (H, W, 2)."""
        h, w = self.shape
        rows, cols = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
        return self.cell_center(np.stack([rows, cols], axis=-1))

    def with_cells(self, cell_class: np.ndarray, admissible_height_m: np.ndarray, stamp_s: float) -> GridMapData:
        """A new map with the same geometry and new cell contents."""
        return GridMapData(self.origin_xy_m, self.resolution_m, admissible_height_m, cell_class, stamp_s)


def grid_from_classes(cell_class: np.ndarray, *, resolution_m: float = 0.5,
                      origin_xy_m: tuple[float, float] = (0.0, 0.0),
                      admissible_height_m: np.ndarray | None = None, stamp_s: float = 0.0) -> GridMapData:
    """Build a grid from a class array, deriving heights from the class where not given.

    Free and unexplored cells get +inf, height-constrained 0.85 m, obstacles 0.0 m.
    Convenient for crafted maps in tests and benchmarks.
    """
    cls = np.asarray(cell_class, dtype=np.uint8)
    if admissible_height_m is None:
        table = np.array([np.inf, np.inf, 0.85, 0.0], dtype=np.float32)
        admissible_height_m = table[cls]
    return GridMapData(origin_xy_m, resolution_m, admissible_height_m, cls, stamp_s)
