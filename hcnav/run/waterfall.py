"""Where the latency from a depth frame to an applied command goes: the chain in a run's trace.

For every command the robot host applied (its ``applied`` mark) the chain is rebuilt from the hops
(``runtime.trace``) backwards, each link the newest input its stage had when it started:

| stage | from | to |
|---|---|---|
| depth -> voxels | the robot publishes the depth frame | the perception host has integrated it into the voxel map (end of its ``sensors/depth`` handler) |
| voxels -> grid | that integration | the ``map/grid`` of the grid build (``map`` task) it went into |
| grid -> local plan | that grid published | the ``nav/local_plan`` of the planning host's ``global`` tick that planned on it |
| local plan -> reactive plan | that local plan published | the ``nav/reactive_plan`` of the ``reactive`` tick that sent the command |
| reactive plan -> command | the reactive plan published | the command published (same tick) |
| command -> robot | the command published | the robot host received it |
| robot -> applied | received | applied by the 2 kHz loop (command gate) |

Links go backwards from the command, each to the newest input its stage had when it started: the
reactive tick to the newest local plan whose tick had ended, that tick to the newest grid received
before it started, that grid's build to the newest frame whose integration had ended.
Stage shares are of the mean total. ``write_trace`` writes
``trace.json`` (Chrome/Perfetto), ``waterfall.png`` and ``waterfall.json`` into a run's folder.
"""

from __future__ import annotations

import bisect
import json
from pathlib import Path

import numpy as np

from runtime.trace import chrome_trace, load_hops

STAGES = ("depth -> voxels", "voxels -> grid", "grid -> local plan", "local plan -> reactive plan",
          "reactive plan -> command", "command -> robot", "robot -> applied")


class _Index:
    """Sorted lookups over one host's hops."""

    def __init__(self, events: list[tuple]) -> None:
        self.pub: dict[tuple[str, int], tuple] = {}
        self.recv: dict[tuple[str, str, int], tuple] = {}
        self.spans: dict[str, list[tuple]] = {}  # track -> spans sorted by start
        self.recv_by_topic: dict[str, list[tuple]] = {}
        self.pubs_by_track: dict[tuple[str, str], list[tuple]] = {}  # (track, topic) -> pubs by time
        self.marks: list[tuple] = []
        for e in sorted(events, key=lambda e: (e[1], e[2])):
            kind, t0, t1, track, name, args = e
            if kind == "pub":
                self.pub[(name, int(args["seq"]))] = e
                self.pubs_by_track.setdefault((track, name), []).append(e)
            elif kind == "recv":
                self.recv[(name, args["source"], int(args["seq"]))] = e
                self.recv_by_topic.setdefault(name, []).append(e)
            elif kind in ("task", "handler"):
                self.spans.setdefault(track, []).append(e)
            elif kind == "mark":
                self.marks.append(e)
        self.starts = {track: [s[1] for s in spans] for track, spans in self.spans.items()}
        self.pub_times = {key: [e[1] for e in pubs] for key, pubs in self.pubs_by_track.items()}
        self.recv_t = {topic: [r[1] for r in rs] for topic, rs in self.recv_by_topic.items()}

    def span_at(self, track: str, t: float) -> tuple | None:
        """The span of ``track`` that made a publish at ``t``: the one containing ``t``; of two that
        touch at ``t``, the one ending there (a run's outputs leave at its end, never at the start
        of a run that lasts)."""
        i = bisect.bisect_right(self.starts.get(track, []), t) - 1
        if i < 0:
            return None
        spans = self.spans[track]
        if i > 0 and spans[i][1] == t and spans[i][2] > t and spans[i - 1][2] >= t - 1e-12:
            i -= 1
        span = spans[i]
        return span if span[1] <= t <= span[2] + 1e-12 else None

    def first_span_after(self, track: str, t: float, strict: bool = False) -> tuple | None:
        starts = self.starts.get(track, [])
        i = (bisect.bisect_right if strict else bisect.bisect_left)(starts, t)
        return self.spans[track][i] if i < len(starts) else None

    def last_span_ending_by(self, track: str, t: float) -> tuple | None:
        """The newest span of ``track`` that ended at or before ``t``."""
        i = bisect.bisect_right(self.starts.get(track, []), t) - 1
        while i >= 0:
            span = self.spans[track][i]
            if span[2] <= t + 1e-12:
                return span
            i -= 1
        return None

    def last_recv_by(self, topic: str, t: float) -> tuple | None:
        i = bisect.bisect_right(self.recv_t.get(topic, []), t) - 1
        return self.recv_by_topic[topic][i] if i >= 0 else None

    def pub_in(self, span: tuple, topic: str) -> tuple | None:
        """The ``topic`` publish made by ``span``: on its track, the last within its time (a run
        ending where this one starts published at its start)."""
        pubs = self.pubs_by_track.get((span[3], topic), [])
        i = bisect.bisect_right(self.pub_times.get((span[3], topic), []), span[2] + 1e-12) - 1
        return pubs[i] if i >= 0 and pubs[i][1] >= span[1] - 1e-12 else None


def chains(hops: dict[str, list[tuple]]) -> list[dict]:
    """One dict per applied command: stage -> seconds, plus ``total`` and ``applied_s``."""
    need = ("robot_host", "perception_host", "planning_host")
    if not all(h in hops for h in need):
        return []
    robot, perc, plan = (_Index(hops[h]) for h in need)
    out = []
    for mark in robot.marks:
        if mark[4] != "applied":
            continue
        seq = int(mark[5]["seq"])
        cmd_pub = plan.pub.get(("control/cmd", seq))
        cmd_recv = robot.recv.get(("control/cmd", "planning_host", seq))
        if cmd_pub is None or cmd_recv is None:
            continue
        react = plan.span_at("reactive", cmd_pub[1])
        if react is None:
            continue
        rp_pub = plan.pub_in(react, "nav/reactive_plan")
        glob = plan.last_span_ending_by("global", react[1])
        lp_pub = None if glob is None else plan.pub_in(glob, "nav/local_plan")
        if rp_pub is None or lp_pub is None:
            continue
        grid_recv = plan.last_recv_by("map/grid", glob[1])
        if grid_recv is None:
            continue
        grid_pub = perc.pub.get(("map/grid", int(grid_recv[5]["seq"])))
        build = None if grid_pub is None else perc.span_at("map", grid_pub[1])
        if build is None:
            continue
        integ = perc.last_span_ending_by("rx sensors/depth", build[1])
        if integ is None:
            continue
        depth_pub = robot.pub.get(("sensors/depth", int(integ[5]["seq"])))
        if depth_pub is None:
            continue
        t = [depth_pub[1], integ[2], grid_pub[1], lp_pub[1], rp_pub[1], cmd_pub[1], cmd_recv[1], mark[1]]
        row = {stage: t[i + 1] - t[i] for i, stage in enumerate(STAGES)}
        row["total"] = t[-1] - t[0]
        row["applied_s"] = mark[1]
        out.append(row)
    return out


def summarize(rows: list[dict]) -> dict:
    """Per stage and in total: count, mean, p50, p99 (ms) and share of the mean total."""
    if not rows:
        return {"count": 0}
    total = np.array([r["total"] for r in rows])
    out = {"count": len(rows), "total_ms": _stats(total), "stages": {}}
    mean_total = float(total.mean())
    for stage in STAGES:
        v = np.array([r[stage] for r in rows])
        out["stages"][stage] = {**_stats(v), "share": float(v.mean() / mean_total) if mean_total > 0 else None}
    return out


def _stats(v: np.ndarray) -> dict:
    return {"mean": float(v.mean() * 1e3), "p50": float(np.percentile(v, 50) * 1e3),
            "p99": float(np.percentile(v, 99) * 1e3)}


def plot_waterfall(summary: dict, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 4.2))
    if summary.get("count"):
        left, right = 0.0, 0.0
        colors = plt.cm.viridis(np.linspace(0.1, 0.9, len(STAGES)))
        for i, stage in enumerate(STAGES):
            s = summary["stages"][stage]
            ax.barh(i, s["mean"], left=left, color=colors[i], edgecolor="k", lw=0.5)
            ax.plot([left + s["p50"], left + s["p99"]], [i, i], color="k", lw=1.0)  # p50..p99 whisker
            ax.text(left + s["mean"] + 3, i, f"{s['mean']:.0f} ms ({100 * (s['share'] or 0):.0f} %)",
                    va="center", fontsize=8)
            right = max(right, left + s["p99"])
            left += s["mean"]
        tot = summary["total_ms"]
        title += (f"\n{summary['count']} applied commands: depth frame -> applied p50 {tot['p50']:.0f} ms, "
                  f"p99 {tot['p99']:.0f} ms (bars: mean, whisker: stage p50..p99)")
        ax.set_xlim(0, max(left * 1.25, right * 1.05, 1.0))
    else:
        ax.text(0.5, 0.5, "no complete chain in the trace", transform=ax.transAxes, ha="center")
    ax.set_yticks(range(len(STAGES)))
    ax.set_yticklabels(STAGES, fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("ms after the depth frame")
    ax.grid(axis="x", alpha=0.3)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_trace(out: Path, hops: dict[str, list[tuple]], clock: str) -> dict:
    """``trace.json``, ``waterfall.json`` and ``waterfall.png`` in ``out``; returns what result.json keeps."""
    out = Path(out)
    kept = sum(len(v) for v in hops.values())
    (out / "trace.json").write_text(json.dumps(chrome_trace(hops, clock, {"hosts": sorted(hops)})))
    summary = summarize(chains(hops))
    (out / "waterfall.json").write_text(json.dumps(summary, indent=1))
    plot_waterfall(summary, out / "waterfall.png", f"depth frame to applied command ({clock} clock)")
    return {"trace": str(out / "trace.json"), "waterfall": str(out / "waterfall.png"), "clock": clock,
            "events": kept, "chains": summary.get("count", 0),
            "depth_to_applied_ms": summary.get("total_ms")}


def trace_env(trace_dir: Path) -> dict[str, str]:
    """Environment for host daemons that trace into ``trace_dir`` (made empty of older hops)."""
    from runtime.trace import TRACE_ENV

    trace_dir = Path(trace_dir).resolve()
    trace_dir.mkdir(parents=True, exist_ok=True)
    for old in trace_dir.glob("*.hops.json"):
        old.unlink()
    return {TRACE_ENV: str(trace_dir)}


def write_trace_from_dir(out: Path, trace_dir: Path) -> dict:
    """The same from the ``*.hops.json`` files the hosts wrote over Zenoh (wall clock)."""
    files = sorted(Path(trace_dir).glob("*.hops.json"))
    if not files:
        return {"error": f"no hops files in {trace_dir}"}
    return write_trace(out, load_hops(files), "wall")
