"""Statistical outlier removal on a point cloud, compiled (numba): Open3D's
`remove_statistical_outlier`, same result, without its k-d tree.

For each point p_i, with d_i1 <= ... <= d_ik the distances to its k nearest points (p_i itself
among them, d_i1 = 0, as Open3D counts it):

    a_i = (d_i1 + ... + d_ik) / k,    mu = sum_{a_i > 0} a_i / N,
    sigma = sqrt(sum_{a_i > 0} (a_i - mu)^2 / (N - 1)),    keep i  <=>  0 < a_i < mu + r sigma

(r = `outlier_std_ratio`). The nearest points are found exactly on a uniform grid of cubes of side
`cell_m` (`depth_cloud` passes 0.7 times the 5 cm down-sampling voxel: a down-sampled cloud holds
at most one point per voxel, so a point's 5 nearest others lie within about 6 cm). The points are
bucketed by (x, y) column of cubes; a point's search looks at the points of the columns within
r_c cubes of its own whose cube lies within r_c of its own along z, r_c = 2, 3, 4, 8, 16, ...,
until the k-th distance found is no larger than the distance from the point to that block's
boundary (nothing outside can then be nearer); when the block would span more columns than there
are points, it looks at every point. The distances are those a k-d tree finds (exact squared
distances in double, summed nearest first), so the kept indices equal Open3D's (checked on
recorded frames and random clouds, tests/perception_host/test_outliers.py). On the frames of
`benchmarks/bench_perception.py` (about 6 000 points after down-sampling) it costs about 2.7 ms on
one thread, where Open3D's filter cost 6-7 ms of CPU (on two threads; docs/perception.md, Speed).
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray


def statistical_inliers(points: NDArray[np.float64], neighbors: int, std_ratio: float,
                        cell_m: float) -> NDArray[np.int64]:
    """Ascending indices of the points that pass the statistical filter (module docstring).

    `points` (N, 3), N > `neighbors` >= 1; `cell_m` > 0 sets only the speed, not the result."""
    points = np.ascontiguousarray(points, dtype=np.float64)
    count = points.shape[0]
    if neighbors < 1 or count <= neighbors:
        raise ValueError(f"need more than {neighbors} points and neighbors >= 1, got {count}")
    if not cell_m > 0:
        raise ValueError(f"cell_m must be positive, got {cell_m!r}")
    # a cloud spread far wider than its count would make the column table large: coarser cubes
    extent = points.max(axis=0) - points.min(axis=0)
    columns = (extent[0] / cell_m + 1.0) * (extent[1] / cell_m + 1.0)
    limit = max(4.0 * count, 65536.0)
    if columns > limit:
        cell_m *= float(np.sqrt(columns / limit)) * 1.01
    mean_distance = _knn_mean_distance(points, int(neighbors), float(cell_m))
    positive = mean_distance > 0
    mu = mean_distance[positive].sum() / count
    sigma = np.sqrt(np.square(mean_distance[positive] - mu).sum() / (count - 1))
    return np.flatnonzero(positive & (mean_distance < mu + std_ratio * sigma))


@numba.njit(cache=True)
def _knn_mean_distance(points, k, cell):  # pragma: no cover - compiled
    """Mean distance of each point to its k nearest points (itself included)."""
    n = points.shape[0]
    lo = np.empty(3)
    for a in range(3):
        lo[a] = points[0, a]
    for i in range(1, n):
        for a in range(3):
            if points[i, a] < lo[a]:
                lo[a] = points[i, a]
    cz = np.empty(n, dtype=np.int64)
    cxy = np.empty((n, 2), dtype=np.int64)
    nx = 1
    ny = 1
    for i in range(n):
        cx = int(np.floor((points[i, 0] - lo[0]) / cell))
        cy = int(np.floor((points[i, 1] - lo[1]) / cell))
        cxy[i, 0] = cx
        cxy[i, 1] = cy
        cz[i] = int(np.floor((points[i, 2] - lo[2]) / cell))
        nx = max(nx, cx + 1)
        ny = max(ny, cy + 1)
    # counting sort by (x, y) column of cubes
    start = np.zeros(nx * ny + 1, dtype=np.int64)
    for i in range(n):
        start[cxy[i, 0] * ny + cxy[i, 1] + 1] += 1
    for c in range(nx * ny):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        c = cxy[i, 0] * ny + cxy[i, 1]
        order[fill[c]] = i
        fill[c] += 1
    spts = np.empty((n, 3))
    scz = np.empty(n, dtype=np.int64)
    for j in range(n):
        for a in range(3):
            spts[j, a] = points[order[j], a]
        scz[j] = cz[order[j]]

    best = np.empty(k)
    out = np.empty(n)
    for i in range(n):
        px = spts[i, 0]
        py = spts[i, 1]
        pz = spts[i, 2]
        o = order[i]
        qx = cxy[o, 0]
        qy = cxy[o, 1]
        qz = scz[i]
        margin = min(px - lo[0] - qx * cell, lo[0] + (qx + 1) * cell - px,
                     py - lo[1] - qy * cell, lo[1] + (qy + 1) * cell - py,
                     pz - lo[2] - qz * cell, lo[2] + (qz + 1) * cell - pz)
        r = 2
        while True:
            for m in range(k):
                best[m] = np.inf
            everything = (2 * r + 1) * (2 * r + 1) > n
            if everything:
                _scan(spts, scz, 0, n, px, py, pz, qz, 1 << 62, best)  # no z limit
            else:
                y_lo = max(qy - r, 0)
                y_hi = min(qy + r, ny - 1)
                for gx in range(max(qx - r, 0), min(qx + r, nx - 1) + 1):
                    _scan(spts, scz, start[gx * ny + y_lo], start[gx * ny + y_hi + 1],
                          px, py, pz, qz, r, best)
            reach = margin + r * cell
            if everything or best[k - 1] <= reach * reach:
                break
            r = r + 1 if r < 4 else 2 * r
        total = 0.0
        for m in range(k):
            total += np.sqrt(best[m])
        out[o] = total / k
    return out


@numba.njit(cache=True, inline="always")
def _scan(spts, scz, j_lo, j_hi, px, py, pz, qz, r, best):  # pragma: no cover - compiled
    """Offer the points j_lo <= j < j_hi within r cubes of cube qz along z to `best`."""
    k = best.shape[0]
    for j in range(j_lo, j_hi):
        if abs(scz[j] - qz) > r:
            continue
        dx = spts[j, 0] - px
        dy = spts[j, 1] - py
        dz = spts[j, 2] - pz
        d2 = dx * dx + dy * dy + dz * dz
        if d2 < best[k - 1]:
            _insert(best, d2)


@numba.njit(cache=True, inline="always")
def _insert(best, d2):  # pragma: no cover - compiled
    """Insert a squared distance into the ascending k smallest so far."""
    k = best.shape[0]
    if d2 >= best[k - 1]:
        return
    m = k - 1
    while m > 0 and best[m - 1] > d2:
        best[m] = best[m - 1]
        m -= 1
    best[m] = d2
