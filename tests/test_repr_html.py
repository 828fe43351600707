"""Notebook views: Result, Scenario, the metrics of a run and a study's summary render as
compact HTML (``_repr_html_``), and ``repr(Scenario)`` fits a screen."""

from __future__ import annotations

import html.parser
import json
import pickle

import numpy as np
import pytest

import ehss
from ehss.metrics.display import Metrics, compact_repr, html_table


class _Tags(html.parser.HTMLParser):
    """Counts rows and checks that every opened tag is closed in order."""

    def __init__(self):
        super().__init__()
        self.stack: list[str] = []
        self.rows = 0
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.stack.append(tag)
        self.rows += tag == "tr"

    def handle_endtag(self, tag):
        assert self.stack and self.stack.pop() == tag, tag

    def handle_data(self, data):
        self.text.append(data)


def _parse(markup: str) -> _Tags:
    p = _Tags()
    p.feed(markup)
    p.close()
    assert not p.stack, p.stack
    return p


def _result(n=101, status="ok", message=""):
    t = np.linspace(0.0, 1.0, n)
    sig = {"t": t, "y": 0.01 * np.sin(2 * np.pi * t), "y_d": 0.01 * np.sin(2 * np.pi * t) + 1e-6}
    sig.update({f"s{i}": np.full(n, float(i)) for i in range(30)})
    units = {"t": "s", "y": "m", "y_d": "m"} | {f"s{i}": "Pa" for i in range(30)}
    return ehss.Result(signals=sig, units=units, config={"controller": {"kb": 0.001}}, seed=7,
                       version="x", status=status, message=message)


def test_html_table_escapes_every_cell():
    out = html_table(["a<b"], [["<script>"]], caption="c&d")
    assert "<script>" not in out and "&lt;script&gt;" in out and "c&amp;d" in out
    assert _parse(out).rows == 2


def test_result_html_is_compact_and_names_units_and_ranges():
    r = _result()
    out = r._repr_html_()
    p = _parse(out)
    text = "".join(p.text)
    assert "status 'ok'" in text and "101 samples" in text and "seed 7" in text
    assert p.rows == 1 + 24 + 1  # header, 24 signals, "... 8 more"
    assert "8 more" in text
    assert "Pa" in text and "-0.01" in text  # a unit and a minimum
    assert len(out) < 6000


def test_result_html_shows_why_a_run_stopped():
    out = _result(status="diverged", message="x2 left its limit <10 m/s>")._repr_html_()
    assert "&lt;10 m/s&gt;" in out and "diverged" in out


def test_metrics_are_a_plain_dict_with_a_table_view():
    r = _result()
    m = r.metrics()
    assert isinstance(m, Metrics) and isinstance(m, dict)
    plain = ehss.compute_metrics(r.t, r["y"], r["y_d"], kb=0.001)
    assert m == plain and json.loads(json.dumps(m)) == json.loads(json.dumps(plain))
    assert pickle.loads(pickle.dumps(m)) == plain
    p = _parse(m._repr_html_())
    text = "".join(p.text)
    assert "PE of |z1|" in text and "RMSE" in text and "k_b violations" in text
    assert p.rows == 15  # header and the 14 rows of Tables 2-3
    assert repr(m).startswith("Metrics(pe=")


def test_scenario_repr_fits_a_screen_and_shows_what_differs():
    for name in ehss.CONTROLLERS:
        s = ehss.paper_setup(name)
        lines = repr(s).splitlines()
        assert len(lines) <= 20, repr(s)
        assert max(map(len, lines)) <= 100
        assert lines[0] == "Scenario(" and lines[-1] == ")"
    s = ehss.paper_setup("ESMO-OCNCS")
    text = repr(s)
    # the gains always, the options only where they differ from the defaults
    assert "k1=200" in text and "L3=9e+09" in text and "use_estimates=True" in text
    assert "derivative=" not in text
    assert "derivative='simulink'" in repr(ehss.paper_setup("BC", derivative="simulink"))
    assert "reference=Sine(amplitude=0.01, frequency=1)" in text


def test_scenario_repr_of_a_busy_scenario_still_fits():
    s = ehss.Scenario(
        plant=ehss.Plant(mismatch=ehss.Mismatch(beta_e=0.8, B_p=1.2, C_il=1.5),
                         friction=ehss.Friction(coulomb=50.0), input="valve"),
        uncertainty=ehss.Uncertainty(delta1=ehss.Sine(2.0, 1.0) + ehss.Sine(0.5, 7.0, 0.3),
                                     load_force=ehss.Step(500.0, 1.0)),
        observer=ehss.ESMO.paper_simulation(),
        controller=ehss.OCNCS.paper_simulation(use_estimates=True, derivative="numeric"),
        sim=ehss.SimSettings(duration=2.0, dt=1e-6, log_rate=2000.0), seed=3, name="busy")
    lines = repr(s).splitlines()
    assert len(lines) <= 20, repr(s)
    assert "beta_e=0.8" in repr(s) and "Step(amplitude=500, time=1)" in repr(s)


def test_scenario_html_has_a_row_per_part():
    s = ehss.paper_setup("ESMO-RABC")
    p = _parse(s._repr_html_())
    assert p.rows == 1 + len(s._parts())
    assert "RABC(" in "".join(p.text)


def test_compact_repr_of_defaults_and_non_dataclasses():
    assert compact_repr(ehss.Plant()) == "Plant()"
    assert compact_repr(3.14159265) == "3.142"
    assert compact_repr(ehss.Uncertainty()) == "Uncertainty()"


def test_study_summary_renders():
    pd = pytest.importorskip("pandas")
    pytest.importorskip("scipy")
    from ehss.study import StudySummary, summarize

    df = pd.DataFrame({"controller": ["BC", "BC", "OCNCS", "OCNCS"],
                       "status": ["ok", "ok", "ok", "diverged"],
                       "kb_held": [True, False, True, False],
                       "pe": [1e-3, 2e-3, 1e-5, np.nan], "rmse": [1e-4, 2e-4, 1e-6, np.nan]})
    df.attrs["study"] = "mc"
    s = summarize(df)
    assert isinstance(s, StudySummary)
    assert [r["controller"] for r in s.rows] == ["BC", "OCNCS"]
    assert s.rows[1]["finished"] == 1 and s.rows[0]["kb_held"] == 1
    p = _parse(s._repr_html_())
    assert p.rows == 3 and "Study 'mc'" in "".join(p.text)
    text = repr(s).splitlines()
    assert text[0] == "StudySummary('mc')" and text[2].startswith("BC ")
    frame = s.to_pandas()
    assert list(frame["controller"]) == ["BC", "OCNCS"]
    assert frame["p_kb_held"].tolist() == [0.5, 0.5]
