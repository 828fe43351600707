"""The reproduction's figures and report as a reader sees them: no text over text, no legend or
note over the data, every number with its unit and a sensible SI prefix, one file-naming
style, a table of contents whose links resolve, and report.html rendered in a real browser
(headless Chromium: every image loads, nothing overflows the page horizontally).

One small reproduction (1 s at dt = 1e-5 s, no sensitivity study) feeds every test: a few
seconds once numba has cached the kernels.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from itertools import combinations

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.legend import Legend
from matplotlib.text import Annotation, Text

from ehss.paper.published import CONTROLLERS, PAPER_TABLES
from ehss.paper.reproduce import reproduce
from ehss.paper.reproduction_outputs import FIGURE_NUMBERS
from ehss.paper.settings import ReproduceSettings
from ehss.reports.figures import figure_comparison, figure_estimates, figure_tracking
from ehss.reports.plots import plot_estimates, plot_tracking_and_error, si_text

SMALL = ReproduceSettings(duration=1.0, dt=1e-5, window=(0.5, 1.0))


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    rep = reproduce(SMALL, out, sensitivity="none", command="ehss reproduce (test)")
    assert not rep.failed
    return rep, out


@pytest.fixture(scope="module")
def figures(small):
    """Every figure of the study, built again as objects (as make_figures builds them)."""
    rep, _ = small
    res = {n: rep.runs[n].result for n in CONTROLLERS}
    figs = {f"fig{FIGURE_NUMBERS[n]}": figure_tracking(res[n], n, rep.window,
                                                        figure_number=FIGURE_NUMBERS[n],
                                                        paper_pe=PAPER_TABLES[n]["pe"])
            for n in CONTROLLERS}
    figs["fig7"] = figure_estimates(res["ESMO-OCNCS"], "ESMO-OCNCS", figure_number=7)
    figs["comparison"] = figure_comparison(res, rep.window,
                                           {n: PAPER_TABLES[n]["pe"] for n in CONTROLLERS})
    # the experimental study's plots share these functions
    figs["tracking_and_error"] = plot_tracking_and_error(res["ESMO-OCNCS"], kb=1e-3)
    figs["estimates"] = plot_estimates(res["ESMO-OCNCS"])
    return figs


# ------------------------------------------------------------------------------ helpers
def _drawn(fig):
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return canvas.get_renderer()


def _texts(fig):
    """The texts drawn: visible, not empty, and no tick label of a tick outside the view."""
    hidden = set()
    for ax in fig.axes:
        for axis, (lo, hi) in ((ax.xaxis, ax.get_xlim()), (ax.yaxis, ax.get_ylim())):
            lo, hi = min(lo, hi), max(lo, hi)
            span = hi - lo
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                if not lo - 1e-9 * span <= tick.get_loc() <= hi + 1e-9 * span:
                    hidden.update((id(tick.label1), id(tick.label2)))
    return [t for t in fig.findobj(Text)
            if t.get_visible() and t.get_text().strip() and id(t) not in hidden
            and (t.axes is None or t.axes.get_visible())]


def _tick_labels(fig):
    out = set()
    for ax in fig.axes:
        out.update(id(t) for t in ax.get_xticklabels() + ax.get_yticklabels())
    return out


def _overlap(a, b, tol=1.0) -> bool:
    return (min(a.x1, b.x1) - max(a.x0, b.x0) > tol) and (min(a.y1, b.y1) - max(a.y0, b.y0)
                                                          > tol)


def _line_points(line):
    """The display coordinates of a drawn line, densified so that a segment crossing a box
    between two far vertices (an axhline has two) still hits it."""
    x = np.asarray(line.get_xdata(), float)
    y = np.asarray(line.get_ydata(), float)
    if x.size < 2:
        return np.empty((0, 2))
    if x.size < 200:
        s = np.linspace(0, x.size - 1, 400)
        x, y = np.interp(s, np.arange(x.size), x), np.interp(s, np.arange(y.size), y)
    pts = line.get_transform().transform(np.column_stack([x, y]))
    bb = line.axes.bbox
    inside = ((pts[:, 0] >= bb.x0) & (pts[:, 0] <= bb.x1) & (pts[:, 1] >= bb.y0)
              & (pts[:, 1] <= bb.y1) & np.isfinite(pts).all(axis=1))
    return pts[inside]


# ------------------------------------------------------------------------------ figures
def test_no_text_overlaps_other_text(figures):
    for key, fig in figures.items():
        r = _drawn(fig)
        boxes = [(t, t.get_window_extent(r)) for t in _texts(fig)]
        clashes = [(a.get_text(), b.get_text()) for (a, ba), (b, bb) in combinations(boxes, 2)
                   if _overlap(ba, bb)]
        assert not clashes, (key, clashes[:5])


def test_no_legend_or_note_covers_plotted_data(figures):
    for key, fig in figures.items():
        r = _drawn(fig)
        boxes = [lg.get_window_extent(r) for lg in fig.findobj(Legend) if lg.get_visible()]
        boxes += [t.get_window_extent(r) for t in _texts(fig)
                  if isinstance(t, Annotation) or t.get_bbox_patch() is not None]
        for ax in fig.axes:
            for line in ax.get_lines():
                if not line.get_visible():
                    continue
                pts = _line_points(line)
                for box in boxes:
                    hit = ((pts[:, 0] > box.x0) & (pts[:, 0] < box.x1) & (pts[:, 1] > box.y0)
                           & (pts[:, 1] < box.y1))
                    assert not hit.any(), (key, line.get_label(), ax.get_title(loc="left"))


_UNIT = r"(?:[nµmkMG]?(?:m/s|m|Pa/s|Pa|s|N|Hz)|%|L/min|mm/s)\b"
_NUMBER = re.compile(r"(?<![\w.^_{\\])[-+±]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


def _unitless_numbers(text: str) -> list[str]:
    plain = re.sub(r"\$[^$]*\$", " ", text)  # mathtext: symbols and their subscripts
    plain = re.sub(r"Fig\. \d+|\(\w'?\)|\[\d+/\d+\]", " ", plain)  # figure and panel numbers
    bad = []
    for m in _NUMBER.finditer(plain):
        rest = plain[m.end():]
        if re.match(r"\s*" + _UNIT, rest) or re.match(r"-\d", rest):  # a unit, or a range
            continue
        bad.append(m.group() + rest[:12])
    return bad


def test_every_number_in_a_figure_has_a_unit_and_a_prefix(figures):
    for key, fig in figures.items():
        ticks = _tick_labels(fig)
        for t in _texts(fig):
            if id(t) in ticks:
                continue
            text = t.get_text()
            assert not re.search(r"\d[eE][-+]?\d", text), (key, text)  # no 2.2e+03
            assert not _unitless_numbers(text), (key, text, _unitless_numbers(text))


def test_si_text_picks_the_prefix():
    assert si_text(2.2e-3, "m") == "2.2 mm"
    assert si_text(2.83e-4, "m") == "283 µm"
    assert si_text(8.4e6, "Pa") == "8.4 MPa"
    assert si_text(0.05, "m/s") == "50 mm/s"
    assert si_text(999.96e-6, "m") == "1 mm"  # rounding up crosses into the next prefix
    assert si_text(-1.2e-6, "m") == "-1.2 µm"
    assert si_text(0.0, "m") == "0 m"


def test_fig7_has_an_estimation_error_beside_each_estimate(figures):
    fig = figures["fig7"]
    assert len(fig.axes) == 10
    errors = [ax for ax in fig.axes if "estimation error" in ax.get_title(loc="left")]
    assert len(errors) == 5
    for ax in errors:
        assert " - " in ax.get_ylabel() and "[" in ax.get_ylabel()


def test_figure_files_share_one_naming_style(small):
    rep, out = small
    stems = {p.stem for paths in rep.figures.values() for p in paths}
    assert stems == {f"fig{FIGURE_NUMBERS[n]}_{n.lower()}" for n in CONTROLLERS} | {
        "fig7_esmo-estimates", "tracking-errors"}
    for s in stems:
        assert re.fullmatch(r"(fig\d+_)?[a-z0-9]+(-[a-z0-9]+)*", s), s


# ------------------------------------------------------------------------------ report
def test_report_has_a_table_of_contents_that_resolves(small):
    _, out = small
    html = (out / "report.html").read_text()
    ids = set(re.findall(r'<h[23] id="([^"]+)"', html))
    links = re.findall(r'<li class="toc[23]"><a href="#([^"]+)"', html)
    assert len(links) >= 6 and set(links) == ids
    md = (out / "report.md").read_text()
    toc = re.findall(r"^\s*- \[([^\]]+)\]\(#([^)]+)\)$", md, re.M)
    headings = re.findall(r"^##+ (.+)$", md, re.M)
    assert [t for t, _ in toc] == headings
    assert "Table 2: performance indicators" in headings


def test_report_cell_legend_names_the_ratio(small):
    _, out = small
    md = (out / "report.md").read_text()
    assert "(ours / paper)" not in md.split("## Table 2")[1].split("##")[0].replace(
        "ratio ours / paper", "")
    assert "Each cell: ours / paper (in brackets the ratio ours / paper)" in md


_CHROMIUM = next((c for c in ("chromium", "chromium-browser", "google-chrome")
                  if shutil.which(c)), None)

_PROBE = """
<script>
window.addEventListener('load', function () {
  var de = document.documentElement, imgs = Array.from(document.images);
  var wide = Array.from(document.body.querySelectorAll('*')).filter(function (e) {
    var r = e.getBoundingClientRect();
    return r.right > de.clientWidth + 1 && !e.closest('.scroll');
  }).map(function (e) { return e.tagName; });
  var out = {clientWidth: de.clientWidth, scrollWidth: de.scrollWidth,
             images: imgs.map(function (i) { return [i.complete, i.naturalWidth,
                                                      i.getBoundingClientRect().right]; }),
             wide: wide.slice(0, 10)};
  var pre = document.createElement('pre');
  pre.id = 'ehss-probe';
  pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
});
</script>
"""


@pytest.mark.skipif(_CHROMIUM is None, reason="headless Chromium is not installed (Debian "
                    "package 'chromium'; .ci/run installs it when it can)")
@pytest.mark.parametrize("width", [1280, 800])
def test_report_renders_in_chromium(small, tmp_path, width):
    rep, out = small
    page = tmp_path / "probe.html"
    page.write_text((out / "report.html").read_text().replace("</body>", _PROBE + "</body>"))
    cmd = [_CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
           "--no-first-run", f"--user-data-dir={tmp_path / 'profile'}",
           f"--window-size={width},900", "--virtual-time-budget=10000", "--dump-dom",
           page.as_uri()]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    m = re.search(r'<pre id="ehss-probe">(.*?)</pre>', proc.stdout, re.S)
    assert m, (proc.returncode, proc.stderr[-2000:])
    probe = json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&"))
    assert len(probe["images"]) == len(rep.figures) > 0
    for complete, natural_width, right in probe["images"]:
        assert complete and natural_width > 0  # decoded
        assert right <= probe["clientWidth"] + 1  # scaled to the page
    assert probe["scrollWidth"] <= probe["clientWidth"], probe
    assert probe["wide"] == [], probe
