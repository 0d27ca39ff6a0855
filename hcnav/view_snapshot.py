"""A PNG of the view at one instant of a recording (``hcnav view --snapshot FILE --png OUT``).

The same content as the live Foxglove scene (``hcnav.foxglove_scene``), seen from above, drawn with
matplotlib so a picture can be made without a browser or display:

- left: the 2.5D grid coloured by cell class; right: coloured by admissible height (+inf blank);
- on both: robot trail and heading, global path with local goal and goal, local plan (CoM nodes and
  footholds) with its ceiling constraint ``h_min_m``, reactive plan;
- below: planned vs actual speed, and planned vs actual height with ``h_min_m`` over time.

The state is built with ``view_state.ViewState`` from every recorded message up to ``at_s`` (log
time; default the end of the recording).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import messages as m
from hcnav.replay import read_recording
from hcnav.view_state import (CLASS_RGBA, HEIGHT_HI_M, HEIGHT_LO_M, HEIGHT_STOPS_RGB, ViewState, class_rgba,
                              height_rgba, yaw_of)

CLASS_NAMES = ("unexplored", "free", "height-constrained", "obstacle")


def state_at(recording: str | Path, at_s: float | None = None) -> tuple[ViewState, float]:
    """The view state after every decodable message with log time <= ``at_s``; and that time."""
    state = ViewState()
    last_s = None
    for t_s, name, _key, data in read_recording(recording):
        if at_s is not None and t_s > at_s:
            break
        try:
            env = m.decode(data, m.topic(name).message)
        except m.DecodeError:
            continue
        state.update(name, env.body, env.header)
        last_s = t_s
    if last_s is None:
        raise ValueError(f"{recording}: no decodable message" + ("" if at_s is None else f" before {at_s} s"))
    return state, last_s


def _draw_overlays(ax, state: ViewState) -> None:
    trail = state.trail()
    if len(trail):
        ax.plot(trail[:, 0], trail[:, 1], color="#2060d0", lw=1.5, label="trail")
    odom = state.latest.get("state/odom")
    if odom is not None:
        yaw = yaw_of(odom.orientation_wxyz)
        ax.quiver(odom.position_m[0], odom.position_m[1], np.cos(yaw), np.sin(yaw), color="#1030a0",
                  scale=12, width=0.012, zorder=5)
    path = state.latest.get("nav/global_path")
    if path is not None:
        ax.plot(path.waypoints_xy_m[:, 0], path.waypoints_xy_m[:, 1], color="#109030", lw=1.5, label="global path")
        ax.plot(*path.local_goal_xy_m, marker="*", color="#e0c010", ms=12, mec="k", label="local goal")
        ax.plot(*path.goal_xy_m, marker="*", color="#10c030", ms=14, mec="k", label="goal")
    local = state.latest.get("nav/local_plan")
    if local is not None:
        ax.plot(local.states[:, 0], local.states[:, 1], color="#8030b0", lw=2, label="local plan")
        if len(local.footholds_xy_m):
            ax.plot(local.footholds_xy_m[:, 0], local.footholds_xy_m[:, 1], "o", color="#8030b0", ms=3)
        ax.annotate(f"h_min {local.h_min_m:.2f} m", local.states[-1, :2], color="#c01890", fontsize=8)
    reactive = state.latest.get("nav/reactive_plan")
    if reactive is not None:
        ax.plot(reactive.states[:, 0], reactive.states[:, 1], color="#10c0e0", lw=3, label="reactive plan")


def _draw_map(ax, state: ViewState, rgba_of, title: str) -> None:
    grid = state.latest.get("map/grid")
    ax.set_title(title, fontsize=10)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if grid is None:
        ax.text(0.5, 0.5, "no map/grid received", transform=ax.transAxes, ha="center")
    else:
        rows, cols = grid.cell_class.shape
        x0, y0 = grid.origin_xy_m
        extent = (x0, x0 + cols * grid.resolution_m, y0, y0 + rows * grid.resolution_m)
        ax.imshow(rgba_of(grid), origin="lower", extent=extent, interpolation="nearest")
    _draw_overlays(ax, state)


def _draw_series(ax, state: ViewState, pairs: list[tuple[str, str, str]], ylabel: str) -> None:
    for name, label, style in pairs:
        t, v = state.series[name].arrays()
        if len(t):
            ax.plot(t, v, style, label=label, lw=1.2, ms=3)
    ax.set_xlabel("stamp [s]")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    if ax.lines:
        ax.legend(fontsize=8, loc="best")


def render_snapshot(recording: str | Path, png: str | Path, at_s: float | None = None,
                    dpi: int = 110) -> float:
    """Draw the view of ``recording`` at log time ``at_s`` to ``png``; returns the time drawn."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import LinearSegmentedColormap, Normalize
    from matplotlib.cm import ScalarMappable
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    state, t_s = state_at(recording, at_s)
    fig = Figure(figsize=(13, 8.5), layout="constrained")
    FigureCanvasAgg(fig)
    top, bottom = fig.subfigures(2, 1, height_ratios=[2.0, 1.0])
    ax_class, ax_height = top.subplots(1, 2, sharex=True, sharey=True)
    _draw_map(ax_class, state, lambda g: class_rgba(g.cell_class), "2.5D grid: cell class")
    _draw_map(ax_height, state, lambda g: height_rgba(g.admissible_height_m), "2.5D grid: admissible height")
    handles = [Patch(color=CLASS_RGBA[i] / 255.0, label=n) for i, n in enumerate(CLASS_NAMES)]
    handles += [h for h in ax_class.get_legend_handles_labels()[0]]
    ax_class.legend(handles=handles, fontsize=7, loc="upper left", framealpha=0.8)
    cmap = LinearSegmentedColormap.from_list("admissible_height", HEIGHT_STOPS_RGB / 255.0)
    top.colorbar(ScalarMappable(Normalize(HEIGHT_LO_M, HEIGHT_HI_M), cmap), ax=ax_height,
                 label="admissible height [m] (blank: nothing overhead)", shrink=0.8)
    ax_speed, ax_h = bottom.subplots(1, 2)
    _draw_series(ax_speed, state, [("planned_speed_mps", "planned |v| (control/cmd)", "-"),
                                   ("actual_speed_mps", "actual |v| (state/robot)", "-")], "speed [m/s]")
    _draw_series(ax_h, state, [("planned_height_m", "planned q_z (control/cmd)", "-"),
                               ("actual_height_m", "actual walking height (state/robot)", "-"),
                               ("h_min_m", "h_min of local plan", "o--")], "height [m]")
    events = "; ".join(f"{e[1]}: {e[3][:40]}" for e in list(state.events)[-3:])
    fig.suptitle(f"{Path(recording).name} at log time {t_s:.2f} s" + (f"   events: {events}" if events else ""),
                 fontsize=11)
    fig.savefig(png, dpi=dpi)
    return t_s
