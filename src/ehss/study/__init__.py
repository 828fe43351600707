"""Studies at scale: Monte Carlo robustness, sweeps, Latin hypercubes, Sobol sensitivity and
gain tuning over any scenario field, run chunk by chunk through
:func:`~ehss.simulation.simulate_batch` on local cores or a dask.distributed cluster, into a
resumable Parquet table (:func:`load_study`) with a report.

:mod:`ehss.study.spec` (what varies), :mod:`ehss.study.run` (execution, table, resume,
shards), :mod:`ehss.study.worst` (worst cases as scenario files), :mod:`ehss.study.report`
(the answers), :mod:`ehss.study.tune` (optuna). ``ehss study CONFIG.toml --out DIR`` reads a
study file (:mod:`ehss.cli.study`).
"""

from ehss.study.run import StudyInterrupted, load_study, merge_studies, run_chunk, run_study
from ehss.study.spec import DISTRIBUTIONS, KINDS, Parameter, StudySpec
from ehss.study.summary import StudySummary, summarize

__all__ = ["DISTRIBUTIONS", "KINDS", "Parameter", "StudyInterrupted", "StudySpec",
           "StudySummary", "load_study", "merge_studies", "run_chunk", "run_study", "summarize"]
