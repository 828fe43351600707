"""Batch throughput and memory: many OCNCS scenarios (different gains, references,
uncertainties, parameter mismatch, seeds) through ``ehss.simulation.batch.simulate_batch``.

    python benchmarks/bench_batch.py [--n 256] [--duration 1] [--dt 1e-5] [--repeat 3]
                                     [--rss-n 10000] [--skip-rss]

Throughput, in scenario-steps per second (integration steps summed over scenarios, divided by
wall time), best of ``--repeat`` interleaved runs:

* ``simulate_batch(metrics_only=True)`` end to end (packing, kernel, metrics) with its default
  (``lanes=None``: these scenarios share one structure, so they run in SIMD lane groups), on all
  threads and on 1 thread, and with ``lanes=False`` (each scenario through the single-run
  kernel, one per thread);
* the kernel part alone (the same stacked arrays, the parallel driver only), both ways;
* a loop of ``ehss.simulate`` calls (what one would do without the batch runner);
* the hand-written scalar OCNCS kernel of ``handloop.py`` in a ``prange`` (the scalar floor).

The lane and single-run paths are checked to give the same metrics table, bit for bit.

Memory: ``--rss-n`` scenarios of ``--duration`` s run in a child process, once streaming full
results to disk (``out=``), once as metrics only; the child's peak RSS is printed (the target is
under 1 GiB for 10,000 scenarios of 1 s).

"cores busy" is the process's CPU time over wall time during the best run: below 2 on the
2-thread lines means another process held a core (the machine is shared), and the 2-thread
figures are then lower bounds.

Last line: the headline throughput on all threads (target >= 50 million scenario-steps/s).
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

import ehss
from _common import RSS_SNIPPET, interleaved, machine, parse_tag, run_child
from ehss.simulation.batch import Chunk, simulate_batch
from ehss.simulation.lanes import LANES
from handloop import run_hand_ocncs_many


def scenarios(n: int, duration: float, dt: float, log_rate: float = 1e3, seed: int = 0):
    """n OCNCS scenarios that differ in gains, reference, uncertainties, mismatch and seed."""
    rng = np.random.default_rng(seed)
    sim = ehss.SimSettings(duration=duration, dt=dt, log_rate=log_rate)
    out = []
    for i in range(n):
        g = rng.uniform(0.9, 1.1, 3)
        out.append(ehss.Scenario(
            controller=ehss.OCNCS(k1=200.0 * g[0], k2=2000.0 * g[1], k3=200.0 * g[2], kb=1e-3),
            plant=ehss.Plant(mismatch=ehss.Mismatch(beta_e=rng.uniform(0.9, 1.1))),
            uncertainty=ehss.Uncertainty(delta1=ehss.Sine(rng.uniform(1.0, 3.0), 1.0),
                                         delta2=ehss.Sine(rng.uniform(1e9, 3e9), 1.0)),
            reference=ehss.Sine(0.01 * rng.uniform(0.8, 1.2), rng.uniform(0.8, 1.2)),
            sim=sim, seed=i, name=f"ocncs-{i}",
        ))
    return out


RSS_CHILD = """
import sys, time, json
sys.path.insert(0, {bench!r})
from bench_batch import scenarios
from ehss.simulation.batch import simulate_batch
scs = scenarios({n}, {duration}, {dt})
t0 = time.perf_counter()
res = simulate_batch(scs, metrics_only={metrics_only}, out={out!r})
wall = time.perf_counter() - t0
steps = sum(r.stats['steps'] for r in res) if not {metrics_only} else int(res['steps'].sum())
print('WALL', wall)
print('STEPS', steps)
""" + RSS_SNIPPET


def main(argv=None) -> float:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=256)
    ap.add_argument("--duration", type=float, default=1.0)
    ap.add_argument("--dt", type=float, default=1e-5)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--rss-n", type=int, default=10_000)
    ap.add_argument("--skip-rss", action="store_true")
    args = ap.parse_args(argv)
    top = numba.config.NUMBA_NUM_THREADS
    print(machine())
    scs = scenarios(args.n, args.duration, args.dt)
    # compile / load from cache
    warm = scenarios(2, 1e-2, args.dt)
    simulate_batch(warm, metrics_only=True, lanes=True)
    simulate_batch(warm, metrics_only=True, lanes=False)
    ehss.simulate(warm[0])
    P, _I, _S, X0 = ehss.paper_setup("OCNCS").pack()
    PP = np.tile(P, (args.n, 1))
    XX = np.tile(X0, (args.n, 1))
    run_hand_ocncs_many(PP[:2], XX[:2], 1e-2, args.dt, 1e3)

    table = simulate_batch(scs, metrics_only=True)
    scalar = simulate_batch(scs, metrics_only=True, lanes=False)
    same = all(np.array_equal(table[k], scalar[k], equal_nan=table[k].dtype.kind == "f")
               for k in table)
    steps = int(table["steps"].sum())
    ok = int(np.sum(table["status"] == "ok"))
    groups, rest = Chunk(scs, 0).lane_groups(None)
    print(f"{args.n} OCNCS scenarios of {args.duration} s at dt = {args.dt} s, log 1 kHz: "
          f"{ok} ran to the end, {steps} scenario-steps in all; default path: {len(groups)} "
          f"lane groups of {LANES}, {rest.size} single runs; metrics of lane groups and single "
          f"runs bit-identical: {same}; best of {args.repeat}")

    def batch(threads, lanes=None):
        def run():
            t0 = time.perf_counter()
            simulate_batch(scs, metrics_only=True, threads=threads, lanes=lanes)
            return time.perf_counter() - t0
        return run

    def kernel_only(threads, lanes=None):
        def run():
            prev = numba.get_num_threads()
            numba.set_num_threads(threads)
            try:
                chunk = Chunk(scs, 0)
                t0 = time.perf_counter()
                chunk.run(lanes)
                return time.perf_counter() - t0
            finally:
                numba.set_num_threads(prev)
        return run

    def loop():
        t0 = time.perf_counter()
        for sc in scs:
            ehss.simulate(sc, raise_on_failure=False).metrics()
        return time.perf_counter() - t0

    def hand(threads):
        def run():
            prev = numba.get_num_threads()
            numba.set_num_threads(threads)
            try:
                n, wall = run_hand_ocncs_many(PP, XX, args.duration, args.dt, 1e3)
            finally:
                numba.set_num_threads(prev)
            return wall * steps / n  # scaled to the same number of steps
        return run

    cases = {f"simulate_batch, {top} threads": batch(top), "simulate_batch, 1 thread": batch(1),
             f"simulate_batch lanes=False, {top} thr": batch(top, False),
             "simulate_batch lanes=False, 1 thread": batch(1, False),
             f"kernel part only, {top} threads": kernel_only(top),
             f"kernel part only lanes=False, {top} thr": kernel_only(top, False),
             "loop of ehss.simulate (1 thread)": loop,
             f"hand scalar kernel, prange, {top} threads": hand(top),
             "hand scalar kernel, 1 thread": hand(1)}
    cores: dict[str, float] = {}

    def with_cpu(name, fn):
        def run():
            c0 = os.times()
            wall = fn()
            c1 = os.times()
            cpu = (c1.user - c0.user) + (c1.system - c0.system)
            if wall < best_seen.get(name, float("inf")):
                best_seen[name] = wall
                cores[name] = cpu / wall
            return wall
        return run

    best_seen: dict[str, float] = {}
    best = interleaved({k: with_cpu(k, f) for k, f in cases.items()}, args.repeat)
    rate = {k: steps / v for k, v in best.items()}
    for k, v in rate.items():
        print(f"{k:40s} {v / 1e6:8.2f} M scenario-steps/s  ({best[k] / steps * 1e9:6.1f} ns/step,"
              f" {cores[k]:.2f} cores busy)")
    b2, b1 = rate[f"simulate_batch, {top} threads"], rate["simulate_batch, 1 thread"]
    share = 1 - best[f"kernel part only, {top} threads"] / best[f"simulate_batch, {top} threads"]
    s2 = rate[f"simulate_batch lanes=False, {top} thr"]
    print(f"thread scaling {b2 / b1:.2f}x; Python share (packing + metrics) of the batch call: "
          f"{share:.0%}; lane groups vs single-run kernel: {b2 / s2:.2f}x; batch vs loop of "
          f"simulate: {b2 / rate['loop of ehss.simulate (1 thread)']:.2f}x")

    if not args.skip_rss:
        bench = str(Path(__file__).resolve().parent)
        tmp = Path(tempfile.mkdtemp(prefix="ehss-batch-rss-"))
        try:
            base_out, _ = run_child(
                "import ehss; from ehss.simulation.batch import simulate_batch; import sys; "
                f"sys.path.insert(0, {bench!r}); from bench_batch import scenarios; "
                "simulate_batch(scenarios(2, 1e-2, 1e-5), metrics_only=True)\n" + RSS_SNIPPET)
            print(f"peak RSS of a child that only imports ehss and runs 2 tiny scenarios: "
                  f"{parse_tag(base_out, 'PEAK_RSS') / 2**20:.0f} MiB")
            for metrics_only in (False, True):
                out = None if metrics_only else str(tmp / "runs")
                code = RSS_CHILD.format(bench=bench, n=args.rss_n, duration=args.duration,
                                        dt=args.dt, metrics_only=metrics_only, out=out)
                text, _ = run_child(code)
                rss = parse_tag(text, "PEAK_RSS")
                wall = parse_tag(text, "WALL")
                n = parse_tag(text, "STEPS")
                disk = sum(p.stat().st_size for p in (tmp / "runs").glob("*")) if out else 0
                what = "metrics only, in memory" if metrics_only else "full results -> out/"
                print(f"{args.rss_n} scenarios of {args.duration} s, {what}: peak RSS "
                      f"{rss / 2**20:.0f} MiB ({'under' if rss < 2**30 else 'OVER'} 1 GiB), "
                      f"{wall:.1f} s, {n / wall / 1e6:.2f} M scenario-steps/s"
                      + (f", {disk / 2**30:.2f} GiB on disk" if out else ""))
        finally:
            shutil.rmtree(tmp, ignore_errors=True)

    print(f"headline: simulate_batch {b2 / 1e6:.1f} M scenario-steps/s on {top} threads "
          f"(target >= 50 M: {'reached' if b2 >= 50e6 else f'short by {50e6 / b2:.1f}x'})")
    return b2


if __name__ == "__main__":
    main()
