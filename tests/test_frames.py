"""Results and batch tables as pandas DataFrames and xarray Datasets (issue 14, "Data frames"):
``Result.to_pandas``/``from_pandas`` and ``to_xarray``/``from_xarray`` are exact inverses, a
frame saves through ``Result.from_pandas(df).save`` and loads back exactly in every format, a
plain ``pandas.read_csv`` reads a saved CSV as the right table, Parquet columns carry their
units, the batch tables come as frames, and ``import ehss`` imports neither pandas nor xarray.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import ehss
from ehss.errors import ConfigError, EhssError, ParameterError
from ehss.simulation.batch_store import METRIC_COLUMNS, results_frame
from ehss.simulation.result import SIGNAL_UNITS, Result, load_result
from ehss.simulation.result_io import FORMATS, csv_sidecar

pd = pytest.importorskip("pandas", reason="needs pandas (pip install ehss[frames])")
xr = pytest.importorskip("xarray", reason="needs xarray (pip install ehss[frames])")


def _result(**kw) -> Result:
    """A run with awkward values: -0.0, a subnormal, NaN, +-Inf, repeated time instants."""
    rng = np.random.default_rng(14)
    t = np.concatenate([np.linspace(0.0, 0.01, 11), [0.01], np.linspace(0.011, 0.02, 10)])
    n = t.size
    y = 1e-3 * np.sin(2 * np.pi * 50 * t) + 1e-7 * rng.standard_normal(n)
    x3 = 2e6 * rng.standard_normal(n)
    x3[[3, 4, 5]] = [np.inf, -np.inf, 5e-324]
    u = rng.standard_normal(n)
    u[[0, 7]] = [-0.0, np.nan]
    args = dict(
        signals={"t": t, "y_d": y + 1e-6, "y": y, "x1": y, "x3": x3, "u": u},
        units={"t": "s", "y_d": "m", "y": "m", "x1": "m", "x3": "Pa", "u": "V"},
        config={"controller": {"type": "OCNCS", "kb": 1e-3, "gains": [1, 2.5]},
                "note": "µ and ü", "sim": {"dt": 1e-6}},
        seed=2**40 + 3, version="0.9.1", status="diverged", message="x3 left its limits",
        stats={"steps": 20000, "max_abs_z1": 1.5e-6, "kb_first_violation": None},
    )
    args.update(kw)
    return Result(**args)


def _same(a: Result, b: Result) -> None:
    assert a.names == b.names
    for k in a.names:
        assert b[k].dtype == np.float64
        # bit for bit: NaN payloads and the sign of zero included
        assert np.array_equal(a[k].view(np.int64), b[k].view(np.int64)), k
    assert a.units == b.units and a.config == b.config and a.seed == b.seed
    assert (a.version, a.status, a.message, a.stats) == (b.version, b.status, b.message, b.stats)
    assert a.equals(b)


# ----------------------------------------------------------------------------- pandas
def test_to_pandas_layout():
    r = _result()
    df = r.to_pandas()
    assert df.index.name == "t" and df.index.dtype == np.float64
    assert list(df.columns) == [k for k in r.names if k != "t"]
    assert all(df[k].dtype == np.float64 for k in df.columns)
    assert np.array_equal(df.index.to_numpy().view(np.int64), r.t.view(np.int64))
    for k in df.columns:
        assert np.array_equal(df[k].to_numpy().view(np.int64), r[k].view(np.int64)), k
    assert df.attrs["units"] == r.units and list(df.attrs["units"]) == list(r.names)
    assert df.attrs["units"]["t"] == "s" and df.attrs["units"]["x3"] == "Pa"
    assert {k: df.attrs[k] for k in ("config", "seed", "version", "status", "message",
                                     "stats")} == {
        "config": r.config, "seed": r.seed, "version": r.version, "status": r.status,
        "message": r.message, "stats": r.stats}
    assert df.attrs["format"] == "ehss-result"
    # the frame is a copy: editing it leaves the Result alone
    df.iloc[0, 0] = 123.0
    df.attrs["config"]["controller"]["kb"] = 5.0
    df.attrs["units"]["y"] = "mm"
    assert r["y_d"][0] != 123.0 and r.config["controller"]["kb"] == 1e-3 and r.units["y"] == "m"


@pytest.mark.parametrize("case", ["awkward", "simulator_signals", "empty", "t_last", "t_only"])
def test_pandas_round_trip_exact(case):
    if case == "awkward":
        r = _result()
    elif case == "simulator_signals":
        n = 101
        rng = np.random.default_rng(3)
        sig = {k: rng.standard_normal(n) for k in SIGNAL_UNITS}
        sig["t"] = np.linspace(0.0, 0.1, n)
        r = Result.from_signals(sig, config={"a": [1, 2]}, seed=None)
    elif case == "empty":
        r = _result(signals={"t": [], "y": []}, units={"t": "s", "y": "m"})
    elif case == "t_last":  # an order the simulator never makes: still kept
        r = _result(signals={"y": [1.0, 2.0], "t": [0.0, 1.0]}, units={"y": "m", "t": "s"})
    else:
        r = _result(signals={"t": [0.0, 0.5]}, units={"t": "s"}, seed=None, stats={})
    _same(r, Result.from_pandas(r.to_pandas()))


@pytest.mark.parametrize("fmt", FORMATS)
def test_result_to_pandas_to_file_to_load_result_exact(tmp_path, fmt):
    r = _result()
    df = r.to_pandas()
    path = Result.from_pandas(df).save(tmp_path / f"run.{fmt}")
    _same(r, load_result(path))


def test_a_derived_frame_saves_with_its_own_columns(tmp_path):
    """pandas keeps attrs through a column selection; from_pandas takes the units of the
    columns left, and a new column needs a unit (given, or from SIGNAL_UNITS)."""
    r = _result()
    df = r.to_pandas()[["y", "x3"]].copy()
    df["z1"] = df["y"] - r["y_d"]  # a simulator name: its unit comes from SIGNAL_UNITS
    back = load_result(Result.from_pandas(df).save(tmp_path / "d.parquet"))
    assert back.names == ("t", "y", "x3", "z1")
    assert back.units == {"t": "s", "y": "m", "x3": "Pa", "z1": "m"}
    assert np.array_equal(back["z1"], r["y"] - r["y_d"]) and back.seed == r.seed
    df["power"] = 1.0
    with pytest.raises(ConfigError, match="missing unit for signal.*power"):
        Result.from_pandas(df)
    assert Result.from_pandas(df, units={"power": "W"}, status="ok").units["power"] == "W"


def test_from_pandas_refuses_what_is_not_a_run():
    with pytest.raises(ConfigError, match="index named 't' or as a column 't'"):
        Result.from_pandas(pd.DataFrame({"y": [1.0]}))
    with pytest.raises(ConfigError, match="cannot be converted to float"):
        Result.from_pandas(pd.DataFrame({"t": [0.0], "y": ["a"]}))
    with pytest.raises(ConfigError, match="both an index and a column named 't'"):
        Result.from_pandas(pd.DataFrame({"t": [0.0]}, index=pd.Index([0.0], name="t")))
    with pytest.raises(ConfigError, match="non-decreasing"):
        Result.from_pandas(pd.DataFrame({"t": [1.0, 0.0], "y": [1.0, 2.0]}))


# ----------------------------------------------------------------------------- CSV, Parquet
def _read_csv(path, **kw):
    """A plain read_csv. pandas 2's default float parser can be 1 ulp off, which is why the
    tests install pandas >= 3; on pandas 2 the documented advice is float_precision."""
    if int(pd.__version__.split(".")[0]) < 3:
        kw.setdefault("float_precision", "round_trip")
    return pd.read_csv(path, **kw)


def test_plain_read_csv_gives_the_table(tmp_path):
    r = _result()
    path = r.save(tmp_path / "run.csv")
    df = _read_csv(path)  # no arguments: no comment line, no units in the names
    assert list(df.columns) == list(r.names)
    assert len(df) == len(r) and all(df[k].dtype == np.float64 for k in r.names)
    for k in r.names:
        assert np.array_equal(df[k].to_numpy().view(np.int64), r[k].view(np.int64)), k
    # the units and the rest beside it, in the sidecar
    meta = json.loads(csv_sidecar(path).read_text(encoding="utf-8"))
    assert meta["units"] == r.units and meta["status"] == "diverged"
    # indexed by time it is the to_pandas frame, and from_pandas with the sidecar's units
    # rebuilds the signals
    indexed = _read_csv(path, index_col="t")
    pd.testing.assert_frame_equal(indexed, r.to_pandas(), check_exact=True)
    back = Result.from_pandas(df, units=meta["units"])
    assert all(np.array_equal(back[k], r[k], equal_nan=True) for k in r.names)


def test_parquet_columns_carry_their_units(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    r = _result()
    path = r.save(tmp_path / "run.parquet")
    schema = pq.read_schema(path)
    assert schema.names == list(r.names)
    assert {f.name: f.metadata[b"unit"].decode() for f in schema} == r.units
    assert json.loads(schema.metadata[b"ehss"])["units"] == r.units
    df = pd.read_parquet(path)  # a plain pandas read gives the table too
    assert list(df.columns) == list(r.names)
    assert np.array_equal(df["x3"].to_numpy(), r["x3"])
    # a column unit edited in the file (the metadata left alone) is refused
    table = pq.read_table(path)
    fields = [f.with_metadata({b"unit": b"bar"}) if f.name == "x3" else f for f in table.schema]
    edited = pa.Table.from_arrays(table.columns, schema=pa.schema(fields,
                                                                  table.schema.metadata))
    pq.write_table(edited, tmp_path / "edited.parquet", write_page_checksum=True)
    with pytest.raises(EhssError, match="column 'x3' says unit 'bar'"):
        load_result(tmp_path / "edited.parquet")


# ----------------------------------------------------------------------------- xarray
def test_to_xarray_units_and_metadata(tmp_path):
    r = _result(seed=7)  # netCDF3 (scipy's writer) holds 32-bit integer attributes
    ds = r.to_xarray()
    assert list(ds.coords) == ["t"] and ds["t"].attrs["units"] == "s"
    assert list(ds.data_vars) == [k for k in r.names if k != "t"]
    for k in r.names:
        assert ds[k].attrs["units"] == r.units[k]
        assert np.array_equal(ds[k].values.view(np.int64), r[k].view(np.int64)), k
    assert json.loads(ds.attrs["config"]) == r.config
    assert json.loads(ds.attrs["stats"]) == r.stats
    assert (ds.attrs["seed"], ds.attrs["status"], ds.attrs["version"]) == (7, "diverged",
                                                                           "0.9.1")
    _same(r, Result.from_xarray(ds))
    # the attributes are flat, so the Dataset goes through netCDF as it is
    ds.to_netcdf(tmp_path / "run.nc", engine="scipy")
    with xr.open_dataset(tmp_path / "run.nc", engine="scipy") as back:
        _same(r, Result.from_xarray(back.load()))
    assert "seed" not in _result(seed=None).to_xarray().attrs


def test_from_xarray_refuses_what_is_not_a_run():
    with pytest.raises(ConfigError, match="no time coordinate"):
        Result.from_xarray(xr.Dataset({"y": ("s", [1.0])}))
    ds = xr.Dataset({"y": (("t", "k"), [[1.0, 2.0]])}, coords={"t": [0.0]})
    with pytest.raises(ConfigError, match="a signal needs"):
        Result.from_xarray(ds)


# ----------------------------------------------------------------------------- batches
@pytest.fixture(scope="module")
def scenarios():
    short = ehss.SimSettings(duration=0.004, dt=1e-6, log_rate=5e3)
    return [ehss.paper_setup(name, sim=short) for name in ehss.CONTROLLERS]


def test_metrics_table_as_frame(scenarios, tmp_path):
    table = ehss.simulate_batch(scenarios, metrics_only=True, out=tmp_path / "m")
    assert isinstance(table, dict)  # the default return type is unchanged
    assert isinstance(ehss.load_metrics(tmp_path / "m"), dict)
    for df in (ehss.simulate_batch(scenarios, metrics_only=True, as_frame=True),
               ehss.load_metrics(tmp_path / "m", as_frame=True)):
        assert df.index.name == "index" and len(df) == len(scenarios)
        flat = df.reset_index()
        assert list(flat.columns) == list(METRIC_COLUMNS)
        for c in METRIC_COLUMNS:
            if table[c].dtype.kind == "f":
                assert np.array_equal(flat[c].to_numpy(), table[c], equal_nan=True), c
            else:
                assert list(flat[c]) == list(table[c]), c
        assert list(df["name"]) == [sc.name for sc in scenarios]
        assert df.attrs["units"]["pe"] == "m" and df.attrs["units"]["kb_violation_time"] == "s"
    with pytest.raises(ParameterError, match="as_frame=True applies to metrics_only"):
        ehss.simulate_batch(scenarios, as_frame=True)


def test_results_as_frame(scenarios, tmp_path):
    results = ehss.simulate_batch(scenarios)
    assert isinstance(results, list)
    df = results_frame(results)
    assert df.index.name == "index" and list(df.index) == list(range(len(scenarios)))
    assert list(df["name"]) == [sc.name for sc in scenarios]
    assert list(df["status"]) == [r.status for r in results]
    assert list(df["seed"]) == [r.seed for r in results]
    assert list(df["samples"]) == [len(r) for r in results]
    assert list(df["t_end"]) == [r.t[-1] for r in results]
    assert list(df["steps"]) == [r.stats["steps"] for r in results]
    assert list(df["max_abs_z1"]) == [r.stats["max_abs_z1"] for r in results]
    assert df.attrs["units"]["max_abs_z1"] == "m" and df.attrs["units"]["t_end"] == "s"
    # a streamed batch gives the same table from its chunk files
    streamed = ehss.simulate_batch(scenarios, out=tmp_path / "r", chunk_size=3)
    pd.testing.assert_frame_equal(ehss.load_batch(tmp_path / "r").to_pandas(), df,
                                  check_exact=True)
    assert streamed.to_pandas().attrs == df.attrs
    # and every run's signals as one long frame
    long = pd.concat({k: r.to_pandas() for k, r in enumerate(results)}, names=["index"])
    assert len(long) == sum(len(r) for r in results)
    assert np.array_equal(long.loc[2]["x1"].to_numpy(), results[2]["x1"])


# ----------------------------------------------------------------------------- lazy imports
def test_import_ehss_does_not_import_pandas_or_xarray(tmp_path):
    """pandas and xarray are imported only inside the methods that need them, and saving or
    loading any format needs neither."""
    code = f"""
import sys
import ehss
from ehss.simulation.result import Result
r = Result.from_signals({{"t": [0.0, 1.0], "y": [1.0, 2.0]}})
for fmt in ("npz", "csv", "parquet", "mat"):
    assert ehss.load_result(r.save({str(tmp_path)!r} + "/r." + fmt)).equals(r)
print(sorted(m for m in ("pandas", "xarray") if m in sys.modules))
r.to_pandas()
print(sorted(m for m in ("pandas", "xarray") if m in sys.modules))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split("\n")[:2] == ["[]", "['pandas']"]
