"""The issue-11 check at full size: the example Monte Carlo study (1,000 draws x the paper's
four controllers, ``examples/studies/montecarlo.toml``) run locally and on a dask.distributed
LocalCluster of single-threaded worker processes over loopback tcp gives the identical table,
row for row (the suite's test does the same on a small study).

    python benchmarks/check_study_dask.py [--duration 0.05] [--workers 2] [-n 1000]

Prints both wall times, the row count and whether the tables are identical (exit 1 if not).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from _common import machine

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=0.05, help="simulated time per run [s]")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("-n", "--draws", type=int, default=None, help="draws (default: the file's)")
    args = ap.parse_args(argv)
    import distributed
    import pandas as pd

    from ehss.cli.study import load_study_config
    from ehss.study import load_study, run_study

    print(machine())
    spec = load_study_config(ROOT / "examples" / "studies" / "montecarlo.toml", n=args.draws,
                             duration=args.duration)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        local = load_study(run_study(spec, Path(tmp) / "local", report=True))
        t_local = time.perf_counter() - t0
        with distributed.LocalCluster(n_workers=args.workers, threads_per_worker=1,
                                      processes=True, protocol="tcp://", host="127.0.0.1",
                                      dashboard_address=None) as cluster:
            t0 = time.perf_counter()
            out = run_study(spec, Path(tmp) / "dask", dask=cluster.scheduler_address,
                            report=False)
            t_dask = time.perf_counter() - t0
        remote = load_study(out)
    try:
        pd.testing.assert_frame_equal(remote, local)
        same = True
    except AssertionError as exc:
        print(exc)
        same = False
    print(f"{spec.draws()} draws x {len(spec.labels)} controllers = {len(local)} rows, "
          f"{args.duration:g} s each: local (report included) {t_local:.1f} s, dask "
          f"{args.workers} workers {t_dask:.1f} s; tables identical: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
