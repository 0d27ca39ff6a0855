"""Figures in the paper's style: the feasible set and X_cfeas (Fig. 4), the fitted heuristics (Fig. 6)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.spatial import ConvexHull  # noqa: E402

from hcnav.characterize.fit import leg_coordinates  # noqa: E402


def plot_feasible_set(record: dict, path: Path) -> None:
    tested = np.array(record["tested"], dtype=float)
    feas = tested[tested[:, 3] > 0.5]
    verts = np.array(record["X_cfeas"]["vertices"])
    hull = ConvexHull(verts)
    fig = plt.figure(figsize=(12, 4.8))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    ax.scatter(feas[:, 0], feas[:, 1], feas[:, 2], c="gold", s=10, label="feasible command")
    for simplex in hull.simplices:
        tri = verts[np.append(simplex, simplex[0])]
        ax.plot(tri[:, 0], tri[:, 1], tri[:, 2], color="red", lw=0.4, alpha=0.6)
    ax.scatter(verts[:, 0], verts[:, 1], verts[:, 2], c="red", s=25, label=r"$\mathcal{X}_{cfeas}$ vertices")
    ax.set_xlabel(r"$\dot q_x$ (m/s)")
    ax.set_ylabel(r"$\dot q_y$ (m/s)")
    ax.set_zlabel(r"$q_z$ (m)")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(f"slope {record['slope_deg']:+.0f} deg: X_cfeas {100 * record['X_cfeas']['volume_fraction']:.0f}% of feasible volume")
    views = [(0, 1, r"$\dot q_x$", r"$\dot q_y$"), (0, 2, r"$\dot q_x$", r"$q_z$"), (1, 2, r"$\dot q_y$", r"$q_z$")]
    for i, (a, b, la, lb) in enumerate(views):
        axv = fig.add_subplot(3, 2, 2 * (i + 1))
        axv.scatter(feas[:, a], feas[:, b], c="gold", s=6)
        proj = verts[:, [a, b]]
        h2 = ConvexHull(proj)
        loop = proj[np.append(h2.vertices, h2.vertices[0])]
        axv.plot(loop[:, 0], loop[:, 1], color="red", lw=1.2)
        axv.scatter(verts[:, a], verts[:, b], c="red", s=10)
        axv.set_xlabel(la, fontsize=8)
        axv.set_ylabel(lb, fontsize=8)
        axv.tick_params(labelsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_foot_placement(record: dict, touchdowns: np.ndarray, path: Path) -> None:
    fp = record["foot_placement"]
    A, b = np.array(fp["A"]), np.array(fp["b"])
    y = leg_coordinates(touchdowns, fp["half_width_m"])
    p = touchdowns[:, :3]
    names = [r"$q_{LL}$ (m)", r"$q_{LA}$ (rad)", r"$q_1$ (rad)"]
    axes_of = [(0, 2), (0, 2), (1, 2)]  # the two gait parameters each row depends on (eq. 6)
    labels = [r"$\dot q_x$", r"$\dot q_y$", r"$q_z$"]
    fig = plt.figure(figsize=(13, 4.2))
    for row in range(3):
        a, c = axes_of[row]
        ax = fig.add_subplot(1, 3, row + 1, projection="3d")
        ax.scatter(p[:, a], p[:, c], y[:, row], s=6, c="tab:blue")
        ga, gc = np.meshgrid(np.linspace(p[:, a].min(), p[:, a].max(), 12), np.linspace(p[:, c].min(), p[:, c].max(), 12))
        full = np.zeros((ga.size, 3))
        full[:, a], full[:, c] = ga.ravel(), gc.ravel()
        surf = (full @ A[row] + b[row]).reshape(ga.shape)
        ax.plot_surface(ga, gc, surf, alpha=0.35, color="tab:orange")
        ax.set_xlabel(labels[a])
        ax.set_ylabel(labels[c])
        ax.set_zlabel(names[row])
        ax.set_title(f"R$^2$ = {fp['r2'][row]:.3f}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
