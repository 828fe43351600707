"""
Robustness and sensitivity studies, locally and on Dask
=======================================================

How robust are the paper's laws to what the paper calls system uncertainties (the bulk
modulus, damping and leakage estimated rather than measured, Remark 4)? A Monte Carlo study
draws the true-over-nominal factors of those parameters and runs every controller on the same
draws (a paired comparison); a Sobol study apportions the variance of the peak error among
them. Both run chunk by chunk through :func:`ehss.simulate_batch` into one Parquet table,
locally or on a dask.distributed cluster, with the same table either way.

The sizes here are tiny so that the page builds quickly; ``ehss study
examples/studies/montecarlo.toml --out DIR`` is the full-size study (1,000 draws x 4
controllers) from a TOML file.
"""

# %%
# The study
# ---------
# A :class:`ehss.study.StudySpec` holds the base scenario of each controller (its
# ``to_dict()``), the varied fields by dotted path with their distributions, and the design.
# The mismatch factors are already relative (true over nominal); ``relative=True`` would make
# a distribution's numbers factors on any other field's nominal value. The metrics window
# leaves the start-up out, as the paper's tables do.
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt

import ehss
from ehss.study import Parameter, StudySpec, run_study, summarize

sim = ehss.SimSettings(duration=0.3, dt=2e-6, log_rate=1000.0)
controllers = ["OCNCS", "ESMO-OCNCS"]
scenarios = {name: ehss.paper_setup(name, sim=sim).to_dict() for name in controllers}
parameters = (
    Parameter("plant.mismatch.beta_e", dist="truncnormal", mean=1.0, sd=0.15, low=0.6,
              high=1.4, name="beta_e"),
    Parameter("plant.mismatch.B_p", dist="uniform", low=0.5, high=2.0, name="B_p"),
    Parameter("plant.mismatch.C_il", dist="loguniform", low=0.3, high=3.0, name="C_il"),
)
mc = StudySpec(kind="montecarlo", scenarios=scenarios, parameters=parameters, n=12, seed=2026,
               window=(0.1, 0.3), chunk_draws=4, name="tutorial-mc")
out = Path(tempfile.mkdtemp(prefix="ehss-tutorial-"))

# %%
# Monte Carlo, locally
# --------------------
# :func:`ehss.study.run_study` checks the whole study before it runs (an unknown path or a
# distribution leaving a field's valid range is refused), then writes ``results.parquet``,
# the worst cases as scenario files and a report. :func:`ehss.load_study` reads the table.
run_study(mc, out / "mc", report=False)
table = ehss.load_study(out / "mc")
print(table[["draw", "controller", "beta_e", "B_p", "C_il", "pe", "kb_held"]].head(6))

# %%
# :func:`ehss.study.summarize` is the report's first table: the share of runs that held
# :math:`|z_1| < k_b` with its 95 % interval, and PE quantiles. In a notebook it renders as HTML.
summary = summarize(table)
summary  # noqa: B018

# %%
print(summary)

# %%
# The same study on Dask
# ----------------------
# Each chunk is one task. A local cluster of two workers stands in for a real one (on a
# cluster: ``dask scheduler`` on the head node, ``dask worker tcp://HEAD:8786`` on each
# compute node, then ``ehss study run FILE.toml --dask tcp://HEAD:8786``). Threads in this
# process (``processes=False``) share the compiled kernels, which keeps this page quick.
from distributed import Client, LocalCluster  # noqa: E402

with LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                  dashboard_address=None) as cluster, Client(cluster) as client:
    run_study(mc, out / "mc-dask", dask=client, report=False)
on_dask = ehss.load_study(out / "mc-dask")
same = table.sort_values("run").reset_index(drop=True).equals(
    on_dask.sort_values("run").reset_index(drop=True))
print("Dask table equals the local one:", same)

# %%
# Sobol indices
# -------------
# A ``sobol`` design (SALib's Saltelli scheme) takes ``n (d + 2)`` draws for ``d``
# parameters, ``n`` a power of two. :func:`ehss.study.report.sobol_indices` gives the
# first-order and total indices of PE (with so few draws their confidence intervals are wide:
# the full study uses ``n = 64`` or more).
from ehss.study.report import sobol_indices  # noqa: E402

sobol = StudySpec(kind="sobol", scenarios={"ESMO-OCNCS": scenarios["ESMO-OCNCS"]},
                  parameters=parameters, n=4, seed=11, window=(0.1, 0.3), chunk_draws=10,
                  name="tutorial-sobol")
run_study(sobol, out / "sobol", report=False)
sobol_table = ehss.load_study(out / "sobol")
idx = sobol_indices(sobol, sobol_table, "ESMO-OCNCS")
names = list(idx)
for name, v in idx.items():
    print(f"{name:7s} S1 {v['S1']:+.2f} +- {v['S1_conf']:.2f}   ST {v['ST']:+.2f} +- "
          f"{v['ST_conf']:.2f}")

fig, ax = plt.subplots(figsize=(5, 2.6))
x = range(len(names))
ax.bar([i - 0.2 for i in x], [idx[n]["S1"] for n in names], width=0.4, label="first order S1")
ax.bar([i + 0.2 for i in x], [idx[n]["ST"] for n in names], width=0.4, label="total ST")
ax.set_xticks(list(x), names)
ax.set_ylabel("Sobol index of PE")
ax.legend(fontsize=8)
fig.tight_layout()

# %%
# The full report (``report=True``, the default) adds :math:`P(|z_1| < k_b)` with Wilson and
# Clopper-Pearson intervals, box and violin plots, empirical CDFs, the paired comparison
# (Wilcoxon signed-rank), Spearman correlations and robustness heat maps; the study's folder
# is resumable (``resume=True`` after a kill continues with nothing lost or repeated).
