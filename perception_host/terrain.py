"""Known terrain height for ground removal (paper §IX (iii): compensate the terrain height).

The terrain is plain data, a piecewise-linear height profile along world x,
`[[x0, z0], [x1, z1], ...]`, flat beyond the ends (docs/ARCHITECTURE.md). Flat ground is `((0, 0),)`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def terrain_height_m(profile: tuple[tuple[float, float], ...], x_m: ArrayLike) -> NDArray[np.float64]:
    """Ground height (world z, metres) under world x `x_m` (any shape); returns a new array."""
    points = np.asarray(profile, dtype=np.float64).reshape(-1, 2)
    x = np.asarray(x_m, dtype=np.float64)
    if points.shape[0] == 1:
        return np.full(x.shape, points[0, 1])
    return np.interp(x, points[:, 0], points[:, 1])
