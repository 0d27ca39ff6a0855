"""The summary figure and the HTML report of an ``hcnav eval`` (paper scenarios or ``--worlds``).

``summary.png`` has one row per scenario and planner variant (or per world class, then "all"):
success (share of runs, k/n), time to goal of each successful run (dots) and their mean (bar), and
the distributions of the local and reactive solve times over every planning cycle of the group's
runs (from ``solve_times_ms`` in each run's ``result.json``; box = p25..p75, whiskers p5..p95).

``report.html`` is one self-contained file: the eval's tables as HTML and the figures as ``data:``
URIs (the summary figure, and the top-down view of every failed run), no other file and nothing
from the network, so it can be mailed or attached to a CI run. ``write_report`` writes both next to
the eval's ``summary.json``; ``hcnav eval --report-only`` rebuilds them from it.
"""

from __future__ import annotations

import base64
import html
import inspect
import json
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

SUCCESS_COLOR = "#2e7d32"
FAIL_COLOR = "#c62828"
LOCAL_COLOR = "#1565c0"
REACTIVE_COLOR = "#ef6c00"
HEADER_COLOR = "#1f3b57"


def _kind(summary: dict) -> str:
    if isinstance(summary.get("rows"), list) and isinstance(summary.get("runs"), list):
        return "scenarios"
    if isinstance(summary.get("classes"), list) and isinstance(summary.get("worlds"), list):
        return "worlds"
    raise ValueError("not an hcnav eval summary (neither rows/runs nor classes/worlds)")


def _samples(results: list[dict], planner: str) -> list[float]:
    return [v for r in results for v in (r.get("solve_times_ms") or {}).get(planner, [])]


def groups(summary: dict, results: dict[str, dict]) -> list[dict]:
    """The figure's rows: label, runs, successes, times to goal, local and reactive solve samples.
    ``results``: each run's result.json by its folder name (worlds; scenarios carry theirs)."""
    out = []
    if _kind(summary) == "scenarios":
        for row in summary["rows"]:
            rs = [r for r in summary["runs"]
                  if r.get("scenario") == row["scenario"] and bool(r.get("use_feasible_set")) == bool(row["X_cfeas"])]
            out.append({"label": row["scenario"] + ("" if row["X_cfeas"] else " (no X_cfeas)"),
                        "runs": row["runs"], "successes": row["successes"],
                        "times": [r["time_to_goal_s"] for r in rs if r.get("success") and r.get("time_to_goal_s") is not None],
                        "local": _samples(rs, "local"), "reactive": _samples(rs, "reactive")})
        return out
    for cls in summary["classes"]:
        rows = [w for w in summary["worlds"] if cls["class"] == "all" or w["class"] == cls["class"]]
        rs = [results[w["world"]] for w in rows if w["world"] in results]
        out.append({"label": cls["class"], "runs": cls["runs"], "successes": cls["successes"],
                    "times": [w["time_to_goal_s"] for w in rows if w["success"] and w.get("time_to_goal_s") is not None],
                    "local": _samples(rs, "local"), "reactive": _samples(rs, "reactive")})
    return out


def summary_figure(rows: list[dict], path: Path, title: str = "") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = max(1, len(rows))
    fig, (ax_s, ax_t, ax_p) = plt.subplots(1, 3, figsize=(14, 1.2 + 0.55 * n), sharey=True,
                                           gridspec_kw={"width_ratios": [1, 1.3, 1.6]})
    y = np.arange(len(rows))[::-1]
    labels = [r["label"] for r in rows]
    share = [r["successes"] / r["runs"] if r["runs"] else 0.0 for r in rows]
    ax_s.barh(y, [1.0] * len(rows), color=FAIL_COLOR, alpha=0.25, height=0.6)
    ax_s.barh(y, share, color=SUCCESS_COLOR, height=0.6)
    for yi, r in zip(y, rows):
        ax_s.text(0.02, yi, f"{r['successes']}/{r['runs']}", va="center", ha="left", fontsize=9,
                  color="white" if r["successes"] / max(1, r["runs"]) > 0.1 else FAIL_COLOR,
                  fontweight="bold")
    ax_s.set_xlim(0, 1)
    ax_s.set_xlabel("success (share of runs)")
    ax_s.set_yticks(y, labels)
    for yi, r in zip(y, rows):
        if r["times"]:
            ax_t.barh(yi, float(np.mean(r["times"])), color=SUCCESS_COLOR, alpha=0.35, height=0.6)
            ax_t.plot(r["times"], [yi] * len(r["times"]), "o", color=SUCCESS_COLOR, ms=4)
        else:
            ax_t.text(0.5, yi, "no goal reached", transform=ax_t.get_yaxis_transform(), ha="center",
                      va="center", color=FAIL_COLOR, fontsize=8)
    ax_t.set_xlabel("time to goal s (dots: runs, bar: mean)")
    ax_t.set_xlim(left=0)
    drew = False
    for planner, color, dy in (("local", LOCAL_COLOR, 0.15), ("reactive", REACTIVE_COLOR, -0.15)):
        data = [(yi + dy, r[planner]) for yi, r in zip(y, rows) if r[planner]]
        if not data:
            continue
        drew = True
        # horizontal boxes: ``orientation`` from Matplotlib 3.10 on, ``vert`` before
        horizontal = ({"orientation": "horizontal"} if "orientation" in inspect.signature(ax_p.boxplot).parameters
                      else {"vert": False})
        ax_p.boxplot([d for _, d in data], positions=[p for p, _ in data], widths=0.25, whis=(5, 95),
                     showfliers=False, patch_artist=True, manage_ticks=False, **horizontal,
                     boxprops={"facecolor": color, "color": color}, medianprops={"color": "black"},
                     whiskerprops={"color": color}, capprops={"color": color})
    if drew:
        ax_p.set_xscale("log")
    else:
        ax_p.text(0.5, 0.5, "no solve times in these results", transform=ax_p.transAxes, ha="center")
    ax_p.set_xlabel("solve time ms: local (blue, upper), reactive (orange)\nbox p25-p75, whiskers p5-p95")
    for ax in (ax_s, ax_t, ax_p):
        ax.grid(axis="x", alpha=0.3)
    ax_s.set_ylim(-0.6, len(rows) - 0.4)
    if title:
        fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


# -- HTML -------------------------------------------------------------------------------------
_CSS = f"""
body {{ font-family: 'DejaVu Sans', Arial, sans-serif; margin: 24px; color: #222; }}
h1 {{ font-size: 22px; margin-bottom: 4px; }} h2 {{ font-size: 17px; margin-top: 28px; }}
p.meta {{ color: #555; font-size: 13px; margin-top: 0; }}
table {{ border-collapse: collapse; font-size: 13px; margin: 8px 0 16px 0; }}
th {{ background: {HEADER_COLOR}; color: white; padding: 6px 8px; text-align: left; }}
td {{ border-bottom: 1px solid #ccc; padding: 4px 8px; }}
tr:nth-child(even) td {{ background: #f3f5f7; }}
td.ok {{ color: {SUCCESS_COLOR}; font-weight: bold; }} td.fail {{ color: {FAIL_COLOR}; font-weight: bold; }}
img {{ max-width: 100%; border: 1px solid #ddd; }} figure.failure img {{ max-width: 640px; }}
figure {{ margin: 8px 0 24px 0; }} figcaption {{ font-size: 13px; color: #444; }}
"""


def data_uri(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def html_table(table_id: str, columns: list[tuple[str, str]], rows: list[dict], status=None) -> str:
    """A table of ``rows`` under ``columns`` (key, heading), cells formatted as in the Markdown;
    ``status(row)`` -> "ok" / "fail" / "" marks the row's first cell."""
    from hcnav.run.eval import _fmt

    head = "".join(f"<th>{html.escape(h)}</th>" for _, h in columns)
    body = []
    for r in rows:
        mark = status(r) if status else ""
        cells = [f"<td{f' class={chr(34)}{mark}{chr(34)}' if i == 0 and mark else ''}>{html.escape(_fmt(r.get(k)))}</td>"
                 for i, (k, _) in enumerate(columns)]
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f'<table id="{table_id}"><thead><tr>{head}</tr></thead><tbody>{"".join(body)}</tbody></table>'


RUN_COLUMNS = [("run_dir", "run"), ("scenario", "scenario"), ("seed", "seed"), ("use_feasible_set", "X_cfeas"),
               ("outcome", "outcome"), ("time_to_goal_s", "time to goal s"),
               ("min_ground_clearance_m", "min ground clearance m"), ("min_ceiling_clearance_m", "min ceiling clearance m"),
               ("path_length_gait_m", "path m"), ("share_commands_in_X_cfeas", "share in X_cfeas"),
               ("real_time_factor", "real-time factor"), ("wall_time_s", "wall s")]


def _ok(r: dict) -> str:
    return "ok" if r.get("success") else "fail"


def render_html(out: Path, summary: dict, figure_png: bytes, title: str) -> str:
    """The report's text: tables from ``summary``, the figure and the failed runs' top-down views
    (``out/<run>/topdown.png``, where it exists) embedded."""
    kind = _kind(summary)
    parts = [f"<h1>{html.escape(title)}</h1>",
             f'<p class="meta">{html.escape(str(out))} &middot; written '
             f'{datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")}</p>']
    if kind == "scenarios":
        from hcnav.run.eval import SUMMARY_COLUMNS

        ok = sum(r["successes"] for r in summary["rows"])
        total = sum(r["runs"] for r in summary["rows"])
        parts.append(f"<p>{ok} of {total} runs reached the goal without a fall or a collision.</p>")
        parts.append("<h2>Per scenario and planner variant</h2>")
        parts.append(html_table("summary", SUMMARY_COLUMNS, summary["rows"],
                                lambda r: "ok" if r["successes"] == r["runs"] else "fail"))
        failed = [(r.get("run_dir"), f"{r.get('scenario')} seed {r.get('seed')}: {r.get('outcome')}")
                  for r in summary["runs"] if not r.get("success")]
        runs_html = ("<h2>Runs</h2>" + html_table("runs", RUN_COLUMNS, summary["runs"], _ok))
    else:
        from hcnav.run.eval_worlds import CLASS_COLUMNS, WORLD_COLUMNS

        every = next((c for c in summary["classes"] if c["class"] == "all"), None)
        if every:
            parts.append(f"<p>{every['successes']} of {every['runs']} worlds from "
                         f"{html.escape(str(summary.get('worlds_dir', '?')))} reached the goal.</p>")
        parts.append("<h2>Per world class</h2>")
        parts.append(html_table("summary", CLASS_COLUMNS, summary["classes"],
                                lambda r: "ok" if r["successes"] == r["runs"] else "fail"))
        failed = [(w["world"], f"{w['world']} ({w['class']}): {w['cause']}") for w in summary["worlds"]
                  if not w["success"]]
        runs_html = "<h2>Worlds</h2>" + html_table("runs", WORLD_COLUMNS, summary["worlds"], _ok)
    parts.append(f'<figure id="summary-figure"><img alt="summary figure" src="{data_uri(figure_png)}">'
                 "<figcaption>Success, time to goal (dots: runs, bar: mean) and solve-time distributions "
                 "(box p25-p75, whiskers p5-p95, over every planning cycle)</figcaption></figure>")
    parts.append(runs_html)
    views = [(name, text, out / name / "topdown.png") for name, text in failed if name]
    views = [(name, text, p) for name, text, p in views if p.is_file()]
    if views:
        parts.append("<h2>Failed runs: top-down views</h2>")
        for name, text, p in views:
            parts.append(f'<figure class="failure"><img alt="{html.escape(name)} top-down view" '
                         f'src="{data_uri(p.read_bytes())}"><figcaption>{html.escape(text)}</figcaption></figure>')
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{html.escape(title)}</title><style>{_CSS}</style></head>\n<body>\n"
            + "\n".join(parts) + "\n</body></html>\n")


def write_report(out: Path, summary: dict, results: list[dict] | dict | None = None) -> tuple[Path, Path]:
    """``out/summary.png`` and ``out/report.html`` from an eval's summary. For ``--worlds``,
    ``results`` (each world's result.json by world name) gives the solve times; read from the
    worlds' folders when None. Raises ValueError on a summary that is not an eval's."""
    kind = _kind(summary)
    by_name: dict[str, dict] = {}
    if kind == "worlds":
        if isinstance(results, dict):
            by_name = results
        else:
            for w in summary["worlds"]:
                path = out / w["world"] / "result.json"
                if path.is_file():
                    try:
                        by_name[w["world"]] = json.loads(path.read_text())
                    except ValueError:
                        continue  # a broken result counts as none
    title = f"hcnav eval{' --worlds' if kind == 'worlds' else ''}: {out.name}"
    figure = out / "summary.png"
    summary_figure(groups(summary, by_name), figure, title)
    report = out / "report.html"
    report.write_text(render_html(out, summary, figure.read_bytes(), title))
    return figure, report
