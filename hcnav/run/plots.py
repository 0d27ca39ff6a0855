"""Run figures in the paper's style: planned vs actual speeds and height (Figs. 8-11), top-down map (Fig. 7)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402

from hcnav.run.metrics import height_under  # noqa: E402


def plot_speeds_height(log, truth_height_fn, path: Path, title: str) -> None:
    cmd = np.array(log.commands, dtype=float) if log.commands else np.zeros((0, 6))
    st = np.array([row[:6] for row in log.state], dtype=float) if log.state else np.zeros((0, 6))
    odom = np.array(log.odom, dtype=float) if log.odom else np.zeros((0, 7))
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    for ax, ci, si, label in ((axes[0], 1, 2, r"$\dot q_x$ (m/s)"), (axes[1], 2, 3, r"$\dot q_y$ (m/s)")):
        ax.plot(st[:, 0], st[:, si], color="tab:blue", lw=1.0, label="actual")
        ax.step(cmd[:, 0], cmd[:, ci], where="post", color="tab:red", lw=1.2, label="planned (command)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    ax = axes[2]
    ax.plot(st[:, 0], st[:, 1], color="tab:blue", lw=1.0, label="actual walking height")
    ax.step(cmd[:, 0], cmd[:, 3], where="post", color="tab:red", lw=1.2, label="planned $q_z$")
    if len(odom):
        seen = height_under(log.grid, odom[:, 1:3])
        ax.plot(odom[:, 0], np.where(np.isfinite(seen), seen, np.nan), color="0.4", ls=":", lw=1.2,
                label="admissible height (final map)")
        if truth_height_fn is not None:
            true_h = truth_height_fn(odom[:, 1:3])
            ax.plot(odom[:, 0], np.where(np.isfinite(true_h), true_h, np.nan), color="k", lw=1.0, ls="--",
                    label="admissible height (world)")
    ax.set_ylim(0.55, 1.15)
    ax.set_ylabel(r"$q_z$ (m)")
    ax.set_xlabel("time (s)")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_topdown(log, scenario, path: Path, title: str) -> None:
    fig, ax = plt.subplots(figsize=(10, 5.5))
    grid = log.grid
    if grid is not None:
        h, w = grid.cell_class.shape
        res = grid.resolution_m
        x0, y0 = grid.origin_xy_m
        adm = np.clip(np.where(np.isinf(grid.admissible_height_m), 1.0, grid.admissible_height_m), 0.7, 1.0)
        shade = (adm - 0.7) / 0.3  # 0 = lowest walkable, 1 = free
        rgb = np.stack([0.35 + 0.65 * shade] * 3, axis=-1)
        rgb[grid.cell_class == 3] = (0.0, 0.0, 0.0)
        rgb[grid.cell_class == 0] = (0.75, 0.88, 1.0)
        ax.imshow(rgb, origin="lower", extent=(x0, x0 + w * res, y0, y0 + h * res), interpolation="nearest")
    for _, states, *_ in log.local_plans:
        ax.plot(states[:, 0], states[:, 1], color="gold", lw=0.8, alpha=0.8)
    if log.path is not None:
        ax.plot(log.path[:, 0], log.path[:, 1], color="tab:green", lw=2.0, label="global path (last)")
    if log.odom:
        odom = np.array(log.odom)
        ax.plot(odom[:, 1], odom[:, 2], color="tab:red", lw=1.5, label="robot trajectory")
        ax.plot(odom[0, 1], odom[0, 2], "o", color="tab:red")
    gx, gy = scenario.goal_xy_m
    ax.add_patch(plt.Circle((gx, gy), 0.5, color="tab:blue", alpha=0.35, label="goal (0.5 m)"))
    from simworld.worlds import scenario_solids

    for solid in scenario_solids(scenario):
        poly = np.array(solid.footprint_xy_m + (solid.footprint_xy_m[0],))
        style = dict(color="magenta", lw=0.8, ls="--") if solid.role == "overhang" else dict(color="tab:purple", lw=0.8)
        ax.plot(poly[:, 0], poly[:, 1], **style)
    ax.plot([], [], color="gold", label="local plans")
    ax.plot([], [], color="magenta", ls="--", label="overhang outline (world)")
    ax.set_aspect("equal")
    xr, yr = scenario.map_extent.x_range_m, scenario.map_extent.y_range_m
    ax.set_xlim(*xr)
    ax.set_ylim(*yr)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper left", fontsize=7, ncol=2)
    ax.set_title(title + "  (map: gray = admissible height, black = obstacle, blue = unexplored)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
