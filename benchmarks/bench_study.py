"""Study path overhead, memory of a large metrics-only study, and Dask scaling.

    python benchmarks/bench_study.py [--draws 96] [--duration 0.5] [--rss-n 100000]
                                     [--dask-draws 32] [--skip-rss] [--skip-dask]

Throughput: a Monte Carlo study of the paper's four controllers (``--draws`` draws x 4, dt =
1 us, ``--duration`` s, three varied parameters) through ``ehss.study.run_study`` (design,
scenario building, one ``simulate_batch`` call per chunk, each chunk's Parquet file and the
journal, the final table; no report) against one ``simulate_batch(metrics_only=True)`` call
on the same, pre-built scenarios. Best of interleaved repeats; the target is study >= 80 % of
raw.

Memory: ``--rss-n`` runs (OCNCS, 10 ms at dt = 0.1 ms: the study machinery, not the
integration, dominates) metrics only in a child process; its peak RSS (VmHWM) is printed
(target < 1 GiB).

Dask: ``--dask-draws`` x 4 paper runs on a LocalCluster of 1 and of 2 single-threaded worker
processes (loopback tcp), best of two each, the ratio in one run (target >= 1.6x; it needs two
free cores).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import ehss
from _common import RSS_SNIPPET, machine, parse_tag, run_child
from ehss.simulation import SimSettings, simulate_batch
from ehss.study import Parameter, StudySpec, run_study


def paper_spec(draws: int, duration: float, chunk: int, dt: float = 1e-6) -> StudySpec:
    sim = SimSettings(duration=duration, dt=dt, log_rate=1000.0)
    scs = {n: ehss.paper_setup(n, sim=sim, derivative="numeric").to_dict()
           for n in ehss.CONTROLLERS}
    return StudySpec(
        kind="montecarlo", scenarios=scs, n=draws, seed=1, chunk_draws=chunk, worst=0,
        parameters=(Parameter("plant.mismatch.beta_e", "uniform", low=0.7, high=1.3),
                    Parameter("plant.mismatch.B_p", "uniform", low=0.5, high=2.0),
                    Parameter("uncertainty.delta1[0].amplitude", "uniform", low=0.0, high=2.0,
                              relative=True)))


def raw_scenarios(spec: StudySpec):
    cols, seeds = spec.design()
    return [spec.scenario(lab, {k: v[d] for k, v in cols.items()}, int(seeds[d]))
            for d in range(len(seeds)) for lab in spec.labels]


RSS_CHILD = """
import sys, time
sys.path.insert(0, {bench!r})
import ehss
from ehss.simulation import SimSettings
from ehss.study import Parameter, StudySpec, run_study, load_study
sim = SimSettings(duration=0.01, dt=1e-4, log_rate=1000.0)
spec = StudySpec(kind="montecarlo", scenarios={{"OCNCS": ehss.paper_setup("OCNCS", sim=sim)
                 .to_dict()}}, n={n}, seed=1, chunk_draws={chunk}, worst=0,
                 parameters=(Parameter("plant.mismatch.beta_e", "uniform", low=0.7, high=1.3),
                             Parameter("plant.mismatch.B_p", "uniform", low=0.5, high=2.0)))
t0 = time.perf_counter()
run_study(spec, {out!r}, report=False)
wall = time.perf_counter() - t0
df = load_study({out!r})
print('WALL', wall)
print('ROWS', len(df))
""" + RSS_SNIPPET


def main(argv=None) -> float:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=96)
    ap.add_argument("--duration", type=float, default=0.5)
    ap.add_argument("--chunk", type=int, default=48)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--rss-n", type=int, default=100_000)
    ap.add_argument("--dask-draws", type=int, default=32)
    ap.add_argument("--skip-rss", action="store_true")
    ap.add_argument("--skip-dask", action="store_true")
    ap.add_argument("--skip-throughput", action="store_true")
    args = ap.parse_args(argv)
    print(machine())
    tmp = Path(tempfile.mkdtemp(prefix="ehss-bench-study-"))
    try:
        ratio = float("nan")
        spec = paper_spec(args.draws if not args.skip_throughput else 2, args.duration,
                          args.chunk)
        scs = raw_scenarios(spec)
        steps = sum(sc.sim.steps for sc in scs)
        simulate_batch(scs[:8], metrics_only=True)  # load the compiled code
        best = {"raw": float("inf"), "study": float("inf")}
        for r in range(0 if args.skip_throughput else args.repeat + 1):  # round 0: warm-up
            t0 = time.perf_counter()
            simulate_batch(scs, metrics_only=True, window=spec.window)
            t_raw = time.perf_counter() - t0
            out = tmp / f"s{r}"
            t0 = time.perf_counter()
            run_study(spec, out, report=False)
            t_study = time.perf_counter() - t0
            shutil.rmtree(out)
            if r:
                best["raw"] = min(best["raw"], t_raw)
                best["study"] = min(best["study"], t_study)
            print(f"round {r}{' (warm-up)' if not r else ''}: raw {t_raw:.2f} s, study "
                  f"{t_study:.2f} s", flush=True)
        if not args.skip_throughput:
            ratio = best["raw"] / best["study"]
            print(f"{len(scs)} runs ({args.draws} draws x 4 controllers, {args.duration} s at "
                  f"dt = 1 us, {steps / 1e6:.0f} M scenario-steps): raw simulate_batch "
                  f"{steps / best['raw'] / 1e6:.1f} M steps/s, study path "
                  f"{steps / best['study'] / 1e6:.1f} M steps/s: study/raw = {ratio:.1%} "
                  f"(target >= 80 %)", flush=True)

        if not args.skip_rss:
            bench = str(Path(__file__).resolve().parent)
            code = RSS_CHILD.format(bench=bench, n=args.rss_n, chunk=4096,
                                    out=str(tmp / "rss"))
            text, _ = run_child(code)
            rss = parse_tag(text, "PEAK_RSS")
            print(f"{args.rss_n} runs metrics only (study path, chunks of 4096): peak RSS "
                  f"{rss / 2**20:.0f} MiB ({'under' if rss < 2**30 else 'OVER'} 1 GiB), "
                  f"{parse_tag(text, 'WALL'):.1f} s, {parse_tag(text, 'ROWS'):.0f} rows",
                  flush=True)

        if not args.skip_dask:
            from distributed import LocalCluster

            dspec = paper_spec(args.dask_draws, args.duration, 4)
            walls = {}
            for workers in (1, 2):
                with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                  dashboard_address=None, host="127.0.0.1") as cluster:
                    times = []
                    for r in range(3):  # the first one loads the compiled code in the workers
                        out = tmp / f"d{workers}-{r}"
                        t0 = time.perf_counter()
                        run_study(dspec, out, dask=cluster.scheduler_address, report=False)
                        times.append(time.perf_counter() - t0)
                        shutil.rmtree(out)
                    walls[workers] = min(times[1:])
                print(f"dask LocalCluster, {workers} worker(s): {walls[workers]:.2f} s "
                      f"(runs {', '.join(f'{t:.2f}' for t in times)})", flush=True)
            print(f"dask 2 workers / 1 worker: {walls[1] / walls[2]:.2f}x (target >= 1.6x)")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"study path / raw simulate_batch throughput: {ratio:.1%}")
    return ratio


if __name__ == "__main__":
    main(sys.argv[1:])
