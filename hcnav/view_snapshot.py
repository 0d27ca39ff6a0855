"""A PNG of the view at one instant of a recording (``hcnav view --snapshot FILE --png OUT``).

The same content as the live Foxglove scene (``hcnav.foxglove_scene``), seen from above, drawn with
matplotlib so a picture can be made without a browser or display:

- left: the 2.5D grid coloured by cell class; right: coloured by admissible height (+inf blank);
- on both: robot trail and heading, global path with local goal and goal, local plan (CoM nodes and
  footholds) with its ceiling constraint ``h_min_m``, reactive plan;
- below: planned vs actual speed, planned vs actual height with ``h_min_m`` over time, the newest
  depth frame.

The state is built with ``view_state.ViewState`` from every recorded message up to ``at_s`` seconds
after the first message (log time; default the end of the recording). The depth frame is drawn as
an image; time axes count from the first stamp of the plotted series.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import messages as m
from hcnav.replay import read_recording
from hcnav.view_state import (CLASS_RGBA, HEIGHT_HI_M, HEIGHT_LO_M, HEIGHT_STOPS_RGB, ViewState, class_rgba,
                              height_rgba)
from messages import yaw_of

CLASS_NAMES = ("unexplored", "free", "height-constrained", "obstacle")


def state_at(recording: str | Path, at_s: float | None = None) -> tuple[ViewState, float]:
    """The view state after every decodable message with log time <= ``at_s``; and that time.

    """
    return _state_at(recording, at_s, relative=False)[:2]


def _state_at(recording: str | Path, at_s: float | None, relative: bool) -> tuple[ViewState, float, float]:
    state = ViewState()
    first_s = last_s = None
    for t_s, name, _key, data in read_recording(recording):
        first_s = t_s if first_s is None else first_s
        if at_s is not None and t_s > at_s + (first_s if relative else 0.0):
            break
        try:
            env = m.decode(data, m.topic(name).message)
        except m.DecodeError:
            continue
        state.update(name, env.body, env.header)
        last_s = t_s
    if last_s is None:
        raise ValueError(f"{recording}: no decodable message" + ("" if at_s is None else f" before {at_s} s"))
    return state, last_s, first_s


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


def _view_box(state: ViewState, margin_m: float = 1.5) -> tuple[float, float, float, float] | None:
    """x0, x1, y0, y1 holding the grid, the trail and the plans, at least ``2 margin_m`` wide."""
    pts = [state.trail()[:, :2]]
    grid = state.latest.get("map/grid")
    if grid is not None:
        rows, cols = grid.cell_class.shape
        corner = grid.origin_xy_m + grid.resolution_m * np.array([cols, rows])
        pts.append(np.array([grid.origin_xy_m, corner]))
    path = state.latest.get("nav/global_path")
    if path is not None:
        pts += [path.waypoints_xy_m, path.goal_xy_m[None]]
    for name in ("nav/local_plan", "nav/reactive_plan"):
        if name in state.latest:
            pts.append(state.latest[name].states[:, :2])
    xy = np.concatenate([p for p in pts if len(p)]) if any(len(p) for p in pts) else None
    if xy is None:
        return None
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    mid, half = (lo + hi) / 2, np.maximum((hi - lo) / 2 + 0.2, margin_m)
    return mid[0] - half[0], mid[0] + half[0], mid[1] - half[1], mid[1] + half[1]


def _draw_depth(ax, state: ViewState) -> None:
    frame = state.latest.get("sensors/depth")
    ax.set_title("depth frame (sensors/depth)", fontsize=10)
    ax.set_xticks([])
    ax.set_yticks([])
    if frame is None:
        ax.text(0.5, 0.5, "no depth frame received", transform=ax.transAxes, ha="center")
        return
    depth = np.where(frame.depth_m > 0, frame.depth_m, np.nan)
    image = ax.imshow(depth, cmap="viridis", vmin=frame.min_range_m, vmax=frame.max_range_m)
    ax.figure.colorbar(image, ax=ax, label="depth [m] (blank: no return)", shrink=0.9)


def _draw_map(ax, state: ViewState, rgba_of, title: str) -> None:
    grid = state.latest.get("map/grid")
    ax.set_title(title, fontsize=10)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if grid is None:
        ax.text(0.5, 0.92, "no map/grid received", transform=ax.transAxes, ha="center")
    else:
        rows, cols = grid.cell_class.shape
        x0, y0 = grid.origin_xy_m
        extent = (x0, x0 + cols * grid.resolution_m, y0, y0 + rows * grid.resolution_m)
        ax.imshow(rgba_of(grid), origin="lower", extent=extent, interpolation="nearest")
    _draw_overlays(ax, state)
    box = _view_box(state)
    if box is not None:
        ax.set_xlim(box[0], box[1])
        ax.set_ylim(box[2], box[3])


def _draw_series(ax, state: ViewState, pairs: list[tuple[str, str, str]], ylabel: str, t0_s: float) -> None:
    for name, label, style in pairs:
        t, v = state.series[name].arrays()
        if len(t):
            ax.plot(t - t0_s, v, style, label=label, lw=1.2, ms=3)
    ax.set_xlabel("stamp since the first recorded stamp [s]")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    if ax.lines:
        ax.legend(fontsize=8, loc="best")


def render_snapshot(recording: str | Path, png: str | Path, at_s: float | None = None,
                    dpi: int = 110) -> float:
    """Draw the view of ``recording`` at ``at_s`` seconds after its first message (default: its
    end) to ``png``; returns the seconds since the first message of the instant drawn."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import LinearSegmentedColormap, Normalize
    from matplotlib.cm import ScalarMappable
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    state, t_s, first_s = _state_at(recording, at_s, relative=True)
    stamps = [t for series in state.series.values() for t in list(series.t_s)[:1]]
    t0_stamp = min(stamps) if stamps else 0.0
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
    ax_speed, ax_h, ax_depth = bottom.subplots(1, 3, width_ratios=[1.0, 1.0, 0.8])
    _draw_series(ax_speed, state, [("planned_speed_mps", "planned |v| (control/cmd)", "-"),
                                   ("actual_speed_mps", "actual |v| (state/robot)", "-")], "speed [m/s]",
                 t0_stamp)
    _draw_series(ax_h, state, [("planned_height_m", "planned q_z (control/cmd)", "-"),
                               ("actual_height_m", "actual walking height (state/robot)", "-"),
                               ("h_min_m", "h_min of local plan", "o--")], "height [m]", t0_stamp)
    _draw_depth(ax_depth, state)
    events = "; ".join(f"{e[1]}: {e[3][:40]}" for e in list(state.events)[-3:])
    fig.suptitle(f"{Path(recording).name}, {t_s - first_s:.2f} s after its first message"
                 + (f"   events: {events}" if events else ""), fontsize=11)
    fig.savefig(png, dpi=dpi)
    return t_s - first_s
