"""Tests of ehss.simulation.result (the Result object, its file formats) and ehss.reports.plots.

All results are synthetic (seeded), so nothing here depends on the simulator.
"""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile

import numpy as np
import pytest
from matplotlib.figure import Figure

from ehss.errors import ConfigError, EhssError
from ehss.reports import (
    plot_comparison,
    plot_error,
    plot_estimates,
    plot_overview,
    plot_tracking,
    plot_tracking_and_error,
    save_figure,
)
from ehss.simulation.result import SIGNAL_UNITS, Result, load_result
from ehss.simulation.result_io import FORMATS

KB = 1e-3  # barrier bound k_b [m], as in the paper's simulation study
FORMAT_LIST = list(FORMATS)


def make_result(
    n: int = 801, *, noise: float = 2e-4, seed: int = 7, kb: float | None = KB, **kw
) -> Result:
    """All simulator signals: y_d = 0.01 sin(2 pi t), y = y_d + seeded noise, the rest noise."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 2.0, n)
    y_d = 0.01 * np.sin(2 * np.pi * t)
    y = y_d + noise * rng.standard_normal(n)
    signals = {name: rng.standard_normal(n) for name in SIGNAL_UNITS}
    signals.update(t=t, y_d=y_d, dy_d=0.02 * np.pi * np.cos(2 * np.pi * t), y=y, z1=y - y_d)
    signals["x1"] = y
    signals["x_hat1"] = y + 1e-5 * rng.standard_normal(n)
    signals["x2"] = signals["dy_d"]
    signals["x_hat2"] = signals["x2"] + 1e-3 * rng.standard_normal(n)
    signals["x3"] = 2e6 * np.sin(2 * np.pi * t + 0.3)
    signals["x_hat3"] = signals["x3"] * (1 - np.exp(-20 * t))
    signals["Delta1"] = 50 * np.sin(4 * np.pi * t)
    signals["Delta_hat1"] = signals["Delta1"] * (1 - np.exp(-30 * t))
    signals["Delta2"] = 3e8 * np.cos(4 * np.pi * t)
    signals["Delta_hat2"] = signals["Delta2"] * (1 - np.exp(-30 * t))
    signals["Q_L"] = 1e-4 * np.cos(2 * np.pi * t)
    signals["u"] = 5 * np.cos(2 * np.pi * t)
    config = {"controller": {"name": "ESMO-based OCNCS", "kb": kb, "gains": [200, 2000, 200]},
              "plant": {"m": 10.0, "note": "µ-unicode ok"}, "dt": 1e-3}
    if kb is None:
        del config["controller"]["kb"]
    args = dict(
        signals=signals, units=dict(SIGNAL_UNITS), config=config, seed=seed, version="0.1.0",
        stats={"steps": n - 1, "wall_time_s": 0.125},
    )
    args.update(kw)
    return Result(**args)


@pytest.fixture(scope="module")
def result() -> Result:
    return make_result()


def small(**kw) -> dict:
    base = dict(signals={"t": [0.0, 1.0], "y": [1.0, 2.0]}, units={"t": "s", "y": "m"},
                config={}, seed=None, version="0.1.0")
    base.update(kw)
    return base


# ---------------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"signals": {"t": [0.0, 1.0], "y": [1.0, 2.0, 3.0]}}, "'y' has 3 samples but 't' has 2"),
        ({"units": {"t": "s"}}, r"missing unit for signal\(s\) y \(known units: y \[m\]\)"),
        ({"units": {"t": "s", "y": "m", "q": "V"}}, "not signals: q"),
        ({"status": "exploded"}, "status must be one of 'ok', 'diverged', 'constraint_violated'"),
        ({"signals": {"y": [1.0]}}, "needs a time signal 't'"),
        ({"signals": {"t": [0.0, 1.0], "y": [[1.0], [2.0]]}}, r"'y' must be 1-D, got shape"),
        ({"signals": {"t": [1.0, 0.0]}, "units": {"t": "s"}}, "'t' must be non-decreasing"),
        ({"signals": {"t": [0.0, np.nan]}, "units": {"t": "s"}}, "'t' contains NaN"),
        ({"signals": {"t": [0.0], "y ": [1.0]}}, "signal name 'y ' is not allowed"),
        ({"signals": {"t": [0.0], "units": [1.0]}, "units": {"t": "s", "units": "1"}},
         "reserved"),
        ({"config": {"f": object()}}, "config must be JSON-serialisable"),
        ({"seed": 1.5}, "seed must be an int or None"),
        ({"signals": {"t": [0.0, 1.0], "y": [1j, 2.0]}}, "complex"),
    ],
)
def test_validation_errors(change, match):
    with pytest.raises(ConfigError, match=match):
        Result(**small(**change))


def test_config_normalised_to_json_form():
    r = Result(**small(config={"gains": (1, 2), "k": np.float64(0.5), "n": np.int64(3)},
                       seed=np.int64(4)))
    assert r.config == {"gains": [1, 2], "k": 0.5, "n": 3}
    assert type(r.config["n"]) is int and r.seed == 4 and type(r.seed) is int


def test_from_signals_fills_units_and_version():
    from ehss import __version__

    r = Result.from_signals({"t": [0.0, 1.0], "y": [0.0, 1.0], "p_A": [1.0, 2.0]},
                            units={"p_A": "Pa"}, seed=1)
    assert r.units == {"t": "s", "y": "m", "p_A": "Pa"} and r.version == __version__
    with pytest.raises(ConfigError, match="missing unit for signal"):
        Result.from_signals({"t": [0.0], "mystery": [1.0]})


# ---------------------------------------------------------------------------- access
def test_access(result):
    assert result.names == tuple(SIGNAL_UNITS)
    assert "y" in result and "nope" not in result
    assert len(result) == 801 and result.duration == pytest.approx(2.0)
    assert result.t is result["t"] and result["t"].dtype == np.float64
    with pytest.raises(KeyError, match=r"no signal 'nope'.*available: t, y_d"):
        result["nope"]
    text = repr(result)
    assert text == f"Result(status='ok', {len(SIGNAL_UNITS)} signals, 801 samples, t=[0, 2] s)"
    with pytest.raises(TypeError):
        iter(result)


def test_window_inclusive_copy(result):
    w = result.window(0.5, 1.0)
    assert w.t[0] == 0.5 and w.t[-1] == 1.0  # both ends kept (t is on a 2.5 ms grid)
    assert np.array_equal(w["y"], result["y"][(result.t >= 0.5) & (result.t <= 1.0)])
    assert w.names == result.names and w.config == result.config and w.seed == result.seed
    w["y"][:] = 0.0
    w.config["controller"]["kb"] = 5.0
    assert result["y"][200] != 0.0 and result.config["controller"]["kb"] == KB
    assert len(result.window(None, 0.0)) == 1 and len(result.window(3.0, 4.0)) == 0
    with pytest.raises(ConfigError, match="t0 <= t1"):
        result.window(1.0, 0.5)


def test_dict_round_trip(result):
    d = result.to_dict()
    assert Result.from_dict(d).equals(result)
    lists = result.to_dict(arrays=False)
    assert Result.from_dict(json.loads(json.dumps(lists))).equals(result)
    with pytest.raises(EhssError, match="no 'signals' entry"):
        Result.from_dict({"units": {}})


# ---------------------------------------------------------------------------- files
def assert_same(a: Result, b: Result) -> None:
    assert a.names == b.names
    for name in a.names:
        assert np.array_equal(a[name], b[name], equal_nan=True), name
        assert b[name].dtype == np.float64 and b[name].ndim == 1
    assert a.units == b.units and a.config == b.config and a.seed == b.seed
    assert (a.version, a.status, a.message, a.stats) == (b.version, b.status, b.message, b.stats)


@pytest.mark.parametrize("fmt", FORMAT_LIST)
def test_round_trip_exact(result, tmp_path, fmt):
    path = result.save(tmp_path / "new" / "dir" / f"run.{fmt}")  # parent created
    assert path == tmp_path / "new" / "dir" / f"run.{fmt}" and path.stat().st_size > 0
    # no temp file left; a CSV result is the table and its metadata sidecar
    expected = [f"run.{fmt}", "run.csv.json"] if fmt == "csv" else [f"run.{fmt}"]
    assert sorted(p.name for p in path.parent.iterdir()) == expected
    back = load_result(path)
    assert_same(result, back)
    assert Result.load(path).equals(result)


@pytest.mark.parametrize("fmt", FORMAT_LIST)
def test_round_trip_diverged_with_nan_and_awkward_values(tmp_path, fmt):
    t = np.array([0.0, 1e-3, 2e-3, 3e-3])
    y = np.array([np.pi, -0.0, 1e-310, np.nan])  # subnormal, negative zero, NaN
    r = Result(signals={"t": t, "y": y, "x3": [np.inf, -np.inf, 1.7976931348623157e308, 0.1]},
               units={"t": "s", "y": "m", "x3": ""}, config={"seed_note": None}, seed=None,
               version="9.9", status="diverged", message="x3 left its limits at t = 3 ms",
               stats={})
    back = load_result(r.save(tmp_path / f"d.{fmt}"))
    assert_same(r, back)
    assert np.signbit(back["y"][1])


def test_round_trip_empty(tmp_path):
    r = Result(**small(signals={"t": [], "y": []}))
    for fmt in FORMAT_LIST:
        assert load_result(r.save(tmp_path / f"e.{fmt}")).equals(r)


def test_explicit_format_overrides_suffix(result, tmp_path):
    path = result.save(tmp_path / "run.dat", format="npz")
    assert path.name == "run.dat"  # numpy did not append '.npz'
    assert load_result(path, format="npz").equals(result)
    with pytest.raises(ConfigError, match="no suffix"):
        result.save(tmp_path / "run")


def test_unknown_suffix(result, tmp_path):
    with pytest.raises(ConfigError, match=r"unsupported result format '\.xlsx'.*\.npz, \.csv, "
                                          r"\.parquet, \.mat"):
        result.save(tmp_path / "run.xlsx")
    with pytest.raises(ConfigError, match="supported"):
        load_result(tmp_path / "run.h5")


def test_save_and_load_go_through_the_format_registry(result, tmp_path, monkeypatch):
    """One registry entry per format, picked by suffix or name; a registered file format is
    what save() writes and load() reads."""
    from pathlib import Path

    from ehss.simulation import result_io

    assert FORMATS == ("npz", "csv", "parquet", "mat")
    for name in (*FORMATS, "pandas", "xarray"):
        entry = result_io.get(name)
        assert entry.name == name and callable(entry.write) and callable(entry.read)
        assert entry.suffix == (f".{name}" if name in FORMATS else None)
    assert result_io.file_format(None, Path("a/run.PARQUET")).name == "parquet"
    assert result_io.file_format(".mat", Path("run.dat")).name == "mat"
    monkeypatch.setattr(result_io, "_REGISTRY", dict(result_io._REGISTRY))  # undone afterwards
    written = []

    def write(r, path):
        written.append(path)
        path.write_text(result_io.meta_json(r))

    result_io.register(result_io.ResultFormat(
        "json", write, lambda cls, path: cls.from_dict({**json.loads(path.read_text()),
                                                        "signals": result.signals}),
        suffix=".json"))
    path = result.save(tmp_path / "run.json")
    assert written == [path] and load_result(path).equals(result)
    with pytest.raises(ConfigError, match="no result format 'hdf5'"):
        result_io.get("hdf5")


def test_file_layouts_for_other_tools(result, tmp_path):
    import pyarrow.parquet as pq
    from scipy.io import loadmat

    lines = result.save(tmp_path / "r.csv").read_text(encoding="utf-8").splitlines()
    assert lines[0].split(",") == list(result.names)  # one header row of plain names
    assert len(lines) == 1 + len(result)
    side = json.loads((tmp_path / "r.csv.json").read_text(encoding="utf-8"))
    assert side["units"] == result.units and side["names"] == list(result.names)

    table = pq.read_table(result.save(tmp_path / "r.parquet"))
    assert table.column_names == list(result.names)
    assert json.loads(table.schema.metadata[b"ehss"])["seed"] == result.seed

    mat = loadmat(result.save(tmp_path / "r.mat"))
    assert mat["y"].shape == (len(result), 1) and np.array_equal(mat["y"][:, 0], result["y"])
    assert json.loads(str(mat["ehss_meta"][0]))["names"] == list(result.names)
    assert str(mat["units"]["x3"][0, 0][0]) == "Pa"


def test_loading_foreign_files_fails_clearly(tmp_path):
    np.savez(tmp_path / "other.npz", a=np.arange(3.0))
    with pytest.raises(EhssError, match="not an ehss result: it has no 'ehss_meta' entry"):
        load_result(tmp_path / "other.npz")
    (tmp_path / "other.csv").write_text("a,b\n1,2\n")
    with pytest.raises(EhssError, match="not an ehss result"):
        load_result(tmp_path / "other.csv")
    (tmp_path / "junk.npz").write_bytes(b"not a zip file")
    with pytest.raises(EhssError, match="could not be read as an ehss .npz result"):
        load_result(tmp_path / "junk.npz")
    import pyarrow as pa
    import pyarrow.parquet as pq
    from scipy.io import savemat

    pq.write_table(pa.table({"a": [1.0]}), tmp_path / "other.parquet")
    with pytest.raises(EhssError, match="no 'ehss' key"):
        load_result(tmp_path / "other.parquet")
    savemat(tmp_path / "other.mat", {"a": np.ones(3)})
    with pytest.raises(EhssError, match="no 'ehss_meta' variable"):
        load_result(tmp_path / "other.mat")
    with pytest.raises(FileNotFoundError):
        load_result(tmp_path / "missing.npz")


def test_npz_entries_are_plain_arrays(result, tmp_path):
    path = result.save(tmp_path / "r.npz")
    with zipfile.ZipFile(path) as zf:
        assert set(zf.namelist()) == {f"{k}.npy" for k in result.names} | {"ehss_meta.npy"}


# ---------------------------------------------------------------------------- metrics, plot
def test_metrics_delegates_with_config_kb(result, monkeypatch):
    import ehss.metrics

    calls = []

    def fake(t, y, y_d, *, kb=None, window=None, ci_level=0.95):
        calls.append((t, y, y_d, kb, window))
        return {"ok": True}

    monkeypatch.setattr(ehss.metrics, "compute_metrics", fake, raising=False)
    assert result.metrics() == {"ok": True}
    t, y, y_d, kb, window = calls[-1]
    assert t is result.t and y is result["y"] and y_d is result["y_d"]
    assert kb == KB and window is None
    result.metrics(window=(1.0, 2.0), kb=2e-3)
    assert calls[-1][3:] == (2e-3, (1.0, 2.0))
    make_result(n=5, kb=None).metrics()
    assert calls[-1][3] is None


def test_result_plot_dispatch(result, tmp_path):
    fig = result.plot("tracking_and_error", path=tmp_path / "f.png")
    assert isinstance(fig, Figure) and (tmp_path / "f.png").stat().st_size > 0
    assert len(result.plot().axes) == 4
    with pytest.raises(ConfigError, match="unknown plot kind 'bode'; choose one of overview"):
        result.plot("bode")


def test_result_plot_looks_its_kind_up_in_the_registry(result, monkeypatch):
    """A kind registered in ehss.reports.plot_kinds is drawn by Result.plot, with its path and
    options; the built-in kinds are there by name."""
    from ehss.reports import plot_kinds

    assert set(plot_kinds.kinds()) >= {"overview", "tracking", "error", "tracking_and_error",
                                       "estimates"}
    monkeypatch.setattr(plot_kinds, "_KINDS", dict(plot_kinds._KINDS))  # undone afterwards
    calls = []
    plot_kinds.register_plot_kind("bode", lambda r, *, path=None, **kw: calls.append(
        (r, path, kw)) or "figure")
    assert result.plot("bode", path="p.png", title="x") == "figure"
    assert calls == [(result, "p.png", {"title": "x"})]
    with pytest.raises(ConfigError, match="not callable"):
        plot_kinds.register_plot_kind("nyquist", 3)


# ---------------------------------------------------------------------------- plots
def labelled(fig: Figure) -> None:
    for ax in fig.axes:
        assert ax.get_ylabel() and "[" in ax.get_ylabel(), ax.get_ylabel()
    assert fig.axes[-1].get_xlabel() == "time t [s]"


@pytest.mark.parametrize(
    ("name", "n_axes"),
    [("tracking", 1), ("error", 1), ("tracking_and_error", 2), ("estimates", 5),
     ("comparison", 1), ("overview", 4)],
)
def test_every_plot_builds_labels_and_saves(result, tmp_path, name, n_axes):
    other = make_result(noise=2e-3, seed=3)
    funcs = {
        "tracking": lambda p: plot_tracking(result, path=p),
        "error": lambda p: plot_error(result, path=p),
        "tracking_and_error": lambda p: plot_tracking_and_error(result, path=p),
        "estimates": lambda p: plot_estimates(result, path=p),
        "comparison": lambda p: plot_comparison({"OCNCS": result, "BC": other}, path=p),
        "overview": lambda p: plot_overview(result, path=p),
    }
    fig = funcs[name](tmp_path / "out" / name)  # no suffix: PNG and SVG
    assert isinstance(fig, Figure) and len(fig.axes) == n_axes
    labelled(fig)
    for ax in fig.axes:
        assert ax.get_legend() is not None and ax.get_legend().get_texts()
        assert ax.get_xgridlines()[0].get_visible()  # grid on
    for suffix in ("png", "svg"):
        f = tmp_path / "out" / f"{name}.{suffix}"
        assert f.is_file() and f.stat().st_size > 1000
    assert (tmp_path / "out" / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def bound_lines(ax):
    return {line.get_gid(): line for line in ax.get_lines() if line.get_gid()}


def test_plot_error_bound_lines_and_violation():
    ok = make_result(noise=1e-4)  # |z1| < 0.5 mm < kb
    fig = plot_error(ok, kb=KB)
    ax = fig.axes[0]
    lines = bound_lines(ax)
    assert np.array_equal(lines["kb_upper"].get_ydata(), [KB * 1e3] * 2)  # drawn in mm
    assert np.array_equal(lines["kb_lower"].get_ydata(), [-KB * 1e3] * 2)
    assert lines["kb_upper"].get_linestyle() == "--"
    assert "kb_violations" not in lines
    assert ax.get_ylabel() == "tracking error $z_1$ [mm]"
    assert not any("violated" in t.get_text() for t in ax.get_legend().get_texts())

    bad = make_result(noise=1e-3)  # noise std = kb: many samples outside
    ax = plot_error(bad).axes[0]  # kb taken from config['controller']['kb']
    lines = bound_lines(ax)
    assert np.array_equal(lines["kb_upper"].get_ydata(), [1.0, 1.0])
    assert np.all(np.abs(lines["kb_violations"].get_ydata()) > 1.0)
    frac = np.mean(np.abs(bad["z1"]) > KB)
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any(f"bound violated on {frac:.1%} of samples" in t for t in legend), legend

    ax = plot_error(make_result(kb=None)).axes[0]  # no bound known: none drawn
    assert not bound_lines(ax)
    with pytest.raises(ConfigError, match="kb must be a finite number > 0"):
        plot_error(ok, kb=-1.0)


def test_plot_error_computes_z1_when_not_logged():
    r = make_result()
    signals = {k: v for k, v in r.signals.items() if k != "z1"}
    r2 = Result(signals=signals, units={k: r.units[k] for k in signals}, config=r.config,
                seed=1, version="0")
    line = plot_error(r2).axes[0].get_lines()[0]
    assert np.allclose(line.get_ydata(), (r["y"] - r["y_d"]) * 1e3)


def test_plot_estimates_missing_signals(result):
    keep = [k for k in result.names if k not in ("x_hat3", "Delta_hat2")]
    r = Result(signals={k: result[k] for k in keep}, units={k: result.units[k] for k in keep},
               config={}, seed=None, version="0")
    with pytest.raises(EhssError, match=r"plot_estimates needs signal\(s\) x_hat3, Delta_hat2"):
        plot_estimates(r)
    fig = plot_estimates(result)
    styles = [[line.get_linestyle() for line in ax.get_lines()] for ax in fig.axes]
    assert styles == [["-", "--"]] * 5  # truth solid, estimate dashed
    assert fig.axes[2].get_ylabel() == "$x_3$ [MPa]"


def test_plot_comparison_bound_and_kb_conflict(result):
    fig = plot_comparison({"a": result, "b": make_result(kb=None)})
    lines = bound_lines(fig.axes[0])
    assert np.array_equal(lines["kb_upper"].get_ydata(), [1.0, 1.0])
    texts = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert texts[0].startswith("a (peak |z₁| = ") and texts[1].startswith("b (")
    with pytest.raises(ConfigError, match="different kb"):
        plot_comparison({"a": result, "b": make_result(kb=2e-3)})
    with pytest.raises(ConfigError, match="at least one"):
        plot_comparison({})


def test_plot_overview_without_u(result):
    keep = [k for k in result.names if k != "u"]
    r = Result(signals={k: result[k] for k in keep}, units={k: result.units[k] for k in keep},
               config=result.config, seed=None, version="0", status="constraint_violated",
               message="|z1| reached kb at t = 1.2 s")
    fig = plot_overview(r)
    assert len(fig.axes) == 3 and fig.axes[2].get_ylabel() == "load flow $Q_L$ [L/min]"
    assert "constraint_violated" in fig._suptitle.get_text()


def test_long_signals_are_thinned_but_keep_peaks():
    n = 200_001
    t = np.linspace(0.0, 10.0, n)
    y_d = np.zeros(n)
    y = np.zeros(n)
    y[123_457] = 5e-3  # one-sample spike beyond kb
    r = Result(signals={"t": t, "y_d": y_d, "y": y}, units={"t": "s", "y_d": "m", "y": "m"},
               config={"controller": {"kb": KB}}, seed=None, version="0")
    ax = plot_error(r).axes[0]
    line = ax.get_lines()[0]
    assert len(line.get_xdata()) <= 20_002 and line.get_ydata().max() == 5.0
    assert len(bound_lines(ax)["kb_violations"].get_ydata()) == 1


def test_save_figure_formats(result, tmp_path):
    fig = plot_tracking(result)
    assert save_figure(fig, tmp_path / "a.svg") == [tmp_path / "a.svg"]
    assert save_figure(fig, tmp_path / "b") == [tmp_path / "b.png", tmp_path / "b.svg"]
    assert save_figure(fig, tmp_path / "c.png", formats=("png", "pdf")) == [
        tmp_path / "c.png", tmp_path / "c.pdf"]
    with pytest.raises(ConfigError, match="cannot save a figure as '.jpg'"):
        save_figure(fig, tmp_path / "d.jpg")


def test_save_figure_lays_out_once_and_gives_the_layout_engine_back(result, tmp_path):
    # the formats after the first keep the layout the first computed; the figure keeps its
    # engine (a later save lays it out again)
    fig = plot_tracking(result)
    engine = fig.get_layout_engine()
    calls = []
    execute = engine.execute
    engine.execute = lambda f: (calls.append(1), execute(f))[1]
    save_figure(fig, tmp_path / "one", ("png",))
    once = len(calls)
    save_figure(fig, tmp_path / "a", ("png", "svg", "pdf"))
    assert len(calls) == 2 * once > 0  # three formats, one layout
    assert fig.get_layout_engine() is engine
    boxes = [ax.get_position().bounds for ax in fig.axes]
    fig.set_layout_engine("none")
    save_figure(fig, tmp_path / "b", ("svg",))  # no engine: nothing to lay out
    assert [ax.get_position().bounds for ax in fig.axes] == boxes
    assert all((tmp_path / f"a.{f}").stat().st_size > 0 for f in ("png", "svg", "pdf"))


def test_headless_without_pyplot(tmp_path):
    code = (
        "import sys, numpy as np\n"
        "import ehss.reports\n"
        "from ehss.simulation.result import Result\n"
        "t = np.linspace(0, 1, 50)\n"
        "r = Result(signals={'t': t, 'y_d': t, 'y': t}, units={'t': 's', 'y_d': 'm', 'y': 'm'},"
        " config={}, seed=None, version='0')\n"
        f"r.plot('tracking', path={str(tmp_path / 'h.png')!r})\n"
        "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot was imported'\n"
    )
    env = {"MPLBACKEND": "", "DISPLAY": "", "PATH": "/usr/bin:/bin"}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "h.png").stat().st_size > 0


def test_matplotlib_is_imported_only_where_figures_are_drawn():
    # the cold start's second process imports the study without drawing (0.3 s saved)
    code = ("import sys\n"
            "import ehss.reports, ehss.reports.tables, ehss.reports.plot_kinds\n"
            "import ehss.paper.reproduce, ehss.paper.bench_study\n"
            "assert 'matplotlib' not in sys.modules, 'matplotlib was imported'\n"
            "ehss.reports.plot_tracking\n"
            "assert 'matplotlib' in sys.modules\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stderr
