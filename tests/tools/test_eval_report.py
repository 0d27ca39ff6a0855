"""The HTML report and summary figure of ``hcnav eval``, and the report as headless Chromium shows it.

The fixture ``fixtures/eval_report`` is a real eval's output, committed: ``summary.json`` and
``summary.md`` as the eval wrote them and the top-down views of its two failed runs, from

    hcnav eval --scenarios scenarios/test/overhang.toml,height_constrained --seeds 2 \\
               --ablation scenarios/test/overhang.toml --time-limit 20 --out DIR

(height_constrained needs about 27 s, so both of its runs time out at 20 s; the four overhang
runs reach the goal).
"""

import html.parser
import io
import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from hcnav.cli import main as hcnav
from hcnav.run.eval import SUMMARY_COLUMNS, _fmt
from hcnav.run.report import HEADER_COLOR, LOCAL_COLOR, REACTIVE_COLOR, SUCCESS_COLOR, groups, write_report

FIXTURE = Path(__file__).parent / "fixtures" / "eval_report"


@pytest.fixture
def report(tmp_path):
    out = tmp_path / "eval-fixture"
    shutil.copytree(FIXTURE, out)
    assert hcnav(["eval", "--report-only", "--out", str(out)]) == 0
    return out


class _Tables(html.parser.HTMLParser):
    """Every table's cells by table id, every src/href attribute, the tags seen."""

    def __init__(self):
        super().__init__()
        self.tables, self.refs, self.tags = {}, [], set()
        self._table = self._row = self._cell = None

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        self.tags.add(tag)
        self.refs += [(tag, k, v) for k, v in attrs.items() if k in ("src", "href")]
        if tag == "table":
            self._table = self.tables.setdefault(attrs.get("id"), [])
        elif tag == "tr" and self._table is not None:
            self._row = []
            self._table.append(self._row)
        elif tag in ("td", "th") and self._row is not None:
            self._cell = []

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self._row.append("".join(self._cell).strip())
            self._cell = None
        elif tag == "table":
            self._table = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


def _parse(text: str) -> _Tables:
    p = _Tables()
    p.feed(text)
    return p


def test_the_report_holds_the_summary_tables_and_only_embedded_figures(report):
    summary = json.loads((FIXTURE / "summary.json").read_text())
    page = _parse((report / "report.html").read_text())
    # self-contained: every reference is a data: URI, no script, stylesheet link or frame
    assert page.refs and all(k == "src" and v.startswith("data:image/png;base64,") for _, k, v in page.refs)
    assert not page.tags & {"script", "link", "iframe", "object"}
    # the summary figure and the two failed runs' top-down views
    assert len(page.refs) == 3
    head, *rows = page.tables["summary"]
    assert head == [h for _, h in SUMMARY_COLUMNS]
    assert rows == [[_fmt(r[k]) for k, _ in SUMMARY_COLUMNS] for r in summary["rows"]]
    assert [r[0] for r in page.tables["runs"][1:]] == [r["run_dir"] for r in summary["runs"]]
    fig = (report / "summary.png").read_bytes()
    assert fig.startswith(b"\x89PNG") and len(fig) > 20_000


def test_the_figure_groups_follow_the_summary(report):
    summary = json.loads((FIXTURE / "summary.json").read_text())
    rows = groups(summary, {})
    assert [(g["label"], g["runs"], g["successes"]) for g in rows] == [
        ("height_constrained", 2, 0), ("test_overhang", 2, 2), ("test_overhang (no X_cfeas)", 2, 2)]
    overhang = [r for r in summary["runs"] if r["scenario"] == "test_overhang" and r["use_feasible_set"]]
    assert rows[1]["times"] == [r["time_to_goal_s"] for r in overhang]
    assert len(rows[1]["reactive"]) == sum(len(r["solve_times_ms"]["reactive"]) for r in overhang) > 100
    assert rows[0]["times"] == [] and rows[0]["local"]


def test_report_only_refuses_what_is_not_an_eval_summary(tmp_path, capsys):
    assert hcnav(["eval", "--report-only", "--out", str(tmp_path)]) == 2
    assert "cannot read" in capsys.readouterr().err
    (tmp_path / "summary.json").write_text(json.dumps({"rows": 3}))
    assert hcnav(["eval", "--report-only", "--out", str(tmp_path)]) == 2
    assert "not an hcnav eval summary" in capsys.readouterr().err
    with pytest.raises(ValueError):
        write_report(tmp_path, {"classes": []})


# -- headless Chromium -------------------------------------------------------------------------
# A closed network: no background connections, no component updates; a fresh profile per run.
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--hide-scrollbars", "--force-device-scale-factor=1"]
WIDTH, HEIGHT = 1400, 1600


def _chromium() -> str:
    for name in ("chromium", "chromium-browser"):
        path = shutil.which(name)
        if path:
            return path
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail("headless Chromium is missing: scripts/setup.sh installs Debian's chromium")
    pytest.skip("no chromium on this machine (scripts/setup.sh installs it)")


def _run_chromium(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([_chromium(), *CHROMIUM_FLAGS, f"--user-data-dir={tmp_path / 'profile'}", *args],
                          capture_output=True, text=True, timeout=120)


def _near(img: np.ndarray, color: str, tol: int = 12) -> np.ndarray:
    rgb = np.array([int(color[i:i + 2], 16) for i in (1, 3, 5)])
    return (np.abs(img[:, :, :3].astype(int) - rgb).max(axis=2) <= tol)


def test_headless_chromium_renders_the_report(report, tmp_path):
    from PIL import Image

    url = (report / "report.html").as_uri()
    shot = tmp_path / "report.png"
    proc = _run_chromium(tmp_path, f"--window-size={WIDTH},{HEIGHT}", f"--screenshot={shot}", url)
    assert shot.exists(), proc.stderr[-2000:]
    img = np.asarray(Image.open(shot).convert("RGB"))
    assert img.shape == (HEIGHT, WIDTH, 3)
    assert img.std() > 20, "the page is blank"
    # the tables' header rows: bands of the header colour across the page's top, the summary's
    # first (it comes before the figure)
    header = _near(img, HEADER_COLOR, tol=6)
    band_rows = np.flatnonzero(header.sum(axis=1) > 0.4 * WIDTH)
    assert len(band_rows) >= 2 * 20, "no table header drawn"
    # the embedded figure decoded and drawn: its success bars, local and reactive boxes
    for color, what, least in ((SUCCESS_COLOR, "success bars", 5000), (LOCAL_COLOR, "local solve boxes", 300),
                               (REACTIVE_COLOR, "reactive solve boxes", 300)):
        assert _near(img, color, tol=20).sum() > least, f"the summary figure's {what} are not on the page"
    first_band = band_rows.min()
    figure_rows = np.flatnonzero(_near(img, SUCCESS_COLOR, tol=20).sum(axis=1) > 50)
    assert first_band < figure_rows.min(), "the summary table is not above the figure"
    # the text of the table cells as Chromium parsed them
    dom = _run_chromium(tmp_path, "--dump-dom", url)
    assert dom.returncode == 0, dom.stderr[-2000:]
    page = _parse(dom.stdout)
    summary = json.loads((FIXTURE / "summary.json").read_text())
    assert page.tables["summary"][1:] == [[_fmt(r[k]) for k, _ in SUMMARY_COLUMNS] for r in summary["rows"]]
    assert len(page.tables["runs"]) == 1 + len(summary["runs"])
