"""A Foxglove layout for the hcnav view (``hcnav view --layout OUT.json``; import it in Foxglove).

Left, a 3D panel in the ``world`` frame following the pelvis, with the class grid, the scene
entities (map, voxels, robot, plans) and the frames on; the admissible-height grid is listed but off
(toggle it to compare).
Right, top to bottom: planned vs actual speed, planned vs actual height with ``h_min`` of the local
plan, and the depth image. Topic names are those of ``hcnav.foxglove_scene``.
"""

from __future__ import annotations

import foxglove.layouts as fl

PLOT = "/plot/speed_height"


def _plot(title: str, series: list[tuple[str, str]]) -> fl.PlotPanel:
    return fl.PlotPanel(title=title, config=fl.PlotConfig(
        paths=[fl.PlotSeries(value=f"{PLOT}.{field}", label=label) for field, label in series],
        show_legend=True))


def hcnav_layout() -> fl.Layout:
    """The layout object (``.to_json()`` gives the file Foxglove imports)."""
    rgba = "rgba-fields"
    three_d = fl.ThreeDeePanel(title="hcnav: map, robot, plans", config=fl.ThreeDeeConfig(
        fixed_frame="world", follow_tf="pelvis", follow_mode="position",
        topics={
            "/map/class": fl.BaseRendererGridTopicSettings(visible=True, color_mode=rgba),
            "/map/admissible_height": fl.BaseRendererGridTopicSettings(visible=False, color_mode=rgba),
            "/scene/map": fl.BaseRendererSceneUpdateTopicSettings(visible=True),
            "/scene/voxels": fl.BaseRendererSceneUpdateTopicSettings(visible=True),
            "/scene/robot": fl.BaseRendererSceneUpdateTopicSettings(visible=True),
            "/scene/plans": fl.BaseRendererSceneUpdateTopicSettings(visible=True),
        }))
    plots = [
        _plot("speed [m/s]", [("planned_speed_mps", "planned |v| (control/cmd)"),
                              ("actual_speed_mps", "actual |v| (state/robot)")]),
        _plot("height [m]", [("planned_height_m", "planned q_z (control/cmd)"),
                             ("actual_height_m", "actual walking height (state/robot)"),
                             ("h_min_m", "h_min of the local plan")]),
        fl.ImagePanel(title="depth", config=fl.ImageConfig(
            image_mode=fl.ImageModeConfig(image_topic="/camera/depth", color_map="turbo"))),
    ]
    right = fl.SplitContainer(direction="column", items=[fl.SplitItem(content=p) for p in plots])
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=2, content=three_d), fl.SplitItem(proportion=1, content=right)]))


def layout_json() -> str:
    return hcnav_layout().to_json()
