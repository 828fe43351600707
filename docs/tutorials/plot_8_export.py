"""
Exporting to pandas, xarray and MATLAB
======================================

A :class:`ehss.Result` holds named signals with units, the run's full configuration, seed,
ehss version, status and counters. It converts to a pandas DataFrame and an xarray Dataset
(``pip install -e ".[frames]"``; ``import ehss`` never imports them) and saves to ``.npz``,
``.csv``, ``.parquet`` and ``.mat``, each read back exactly by :func:`ehss.load_result`, which
refuses a file that was edited, truncated or damaged (a SHA-256 over data and metadata).
The formats are specified in the reference; this page shows them in use.
"""

# %%
# A run to export
# ---------------
import json
import tempfile
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import scipy.io

import ehss

result = ehss.simulate(ehss.paper_setup("ESMO-OCNCS", sim=ehss.SimSettings(
    duration=0.2, dt=1e-6, log_rate=1000.0)))
result  # noqa: B018

# %%
# pandas
# ------
# ``to_pandas()`` is a DataFrame indexed by ``t``, one float64 column per signal; the units,
# config, seed, version, status and stats are in ``df.attrs``. ``Result.from_pandas`` is its
# exact inverse.
df = result.to_pandas()
print(df[["y_d", "y", "z1", "u"]].head())
print("units of x3:", df.attrs["units"]["x3"])
back = ehss.Result.from_pandas(df)
print("round trip exact:", back.equals(result))

# %%
# xarray
# ------
# A Dataset over the coordinate ``t``, each variable with ``attrs["units"]``; config and stats
# as JSON strings in ``ds.attrs`` (netCDF-safe).
ds = result.to_xarray()
print(ds["y"].attrs["units"], list(ds.data_vars)[:6])
print(json.loads(ds.attrs["config"])["controller"]["type"])

# %%
# Files
# -----
# Parquet columns carry their unit in the field metadata. A CSV is two files: the table,
# which a plain ``pd.read_csv`` reads exactly (shortest round-trip decimals; on pandas 2 pass
# ``float_precision="round_trip"``), and a ``.json`` sidecar with units and metadata, which
# ``load_result`` requires and checks.
out = Path(tempfile.mkdtemp(prefix="ehss-export-"))
for suffix in ("npz", "csv", "parquet", "mat"):
    result.save(out / f"run.{suffix}")
    print(f"{suffix:8s} {sum(f.stat().st_size for f in out.glob(f'run.{suffix}*')):8d} bytes, "
          f"reads back equal: {ehss.load_result(out / f'run.{suffix}').equals(result)}")
print("parquet unit of x3:", pq.read_schema(out / "run.parquet").field("x3").metadata)
table = pd.read_csv(out / "run.csv")
print("plain read_csv exact:", (table["y"].to_numpy() == result["y"]).all())
units = json.loads((out / "run.csv.json").read_text())["units"]
print("CSV sidecar unit of u:", units["u"])

# %%
# A damaged file is refused, not read:
text = (out / "run.csv").read_text().splitlines()
text[5] = text[5].replace(text[5].split(",")[1], "0.5", 1)
(out / "run.csv").write_text("\n".join(text) + "\n")
try:
    ehss.load_result(out / "run.csv")
except ehss.EhssError as exc:
    print("refused:", str(exc)[:110], "...")

# %%
# MATLAB and GNU Octave
# ---------------------
# ``S = load('run.mat')`` gives one column vector per signal and the units as a struct:
# ``plot(S.t, S.y); ylabel(['y [' S.units.y ']'])``; ``jsondecode(S.ehss_meta)`` is the whole
# metadata. ``ts = timeseries(S.y, S.t); ts.DataInfo.Units = S.units.y;`` makes a timeseries
# where one is wanted. scipy reads the same file:
mat = scipy.io.loadmat(out / "run.mat", squeeze_me=True)
print("signals:", [k for k in mat if not k.startswith("__")][:8], "...")
print("unit of y:", mat["units"]["y"].item())

# %%
# Batches and studies
# -------------------
# ``simulate_batch(..., metrics_only=True, as_frame=True)`` and
# ``load_metrics(DIR, as_frame=True)`` give one row per scenario; ``ehss.load_study(DIR)`` a
# study's table (Parquet) as a DataFrame.
runs = [ehss.paper_setup(n, sim=ehss.SimSettings(duration=0.05, dt=1e-6, log_rate=1000.0))
        for n in ehss.CONTROLLERS]
frame = ehss.simulate_batch(runs, metrics_only=True, as_frame=True)
print(frame[["pe", "rmse"]].assign(controller=list(ehss.CONTROLLERS)))
