"""A built-in law against the same law written as a plug-in (``tests/plugins/pid_plugin.py``,
the PID against the public API only): single run and batch, best of ``--repeat`` interleaved
runs, in one process.

    python benchmarks/bench_plugin.py [--duration 2] [--dt 1e-6] [--n 64] [--repeat 5]

The plug-in runs through a copy of the kernel's loop compiled with its law (ehss.simulation.
family); both sides are compiled (or loaded from the cache) before timing, and their results
are checked bit for bit. Last line: the headline ratios plug-in / built-in (target <= 1.1).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

import ehss
from _common import interleaved, machine

sys.path.insert(0, str(Path(__file__).parents[1] / "tests" / "plugins"))
from pid_plugin import PIDPlugin  # noqa: E402


def scenario(controller, sim):
    return dataclasses.replace(ehss.paper_setup("OCNCS", sim=sim), controller=controller)


def main(argv=None) -> tuple[float, float]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--dt", type=float, default=1e-6)
    ap.add_argument("--n", type=int, default=64)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    print(machine())
    sim = ehss.SimSettings(duration=args.duration, dt=args.dt, log_rate=1e3)
    bsim = ehss.SimSettings(duration=args.duration, dt=args.dt * 10, log_rate=1e3)
    short = ehss.SimSettings(duration=1e-3, dt=args.dt, log_rate=1e3)
    gains = np.linspace(0.9, 1.1, args.n)
    batch = {
        "builtin": [scenario(ehss.PID(kp=0.0188 * g), bsim) for g in gains],
        "plugin": [scenario(PIDPlugin(kp=0.0188 * g), bsim) for g in gains],
    }
    a = ehss.simulate(scenario(ehss.PID(), short))
    b = ehss.simulate(scenario(PIDPlugin(), short))
    assert all(np.array_equal(a[k], b[k]) for k in a.names), "plug-in differs from built-in"
    for v in batch.values():
        ehss.simulate_batch(v[:16], metrics_only=True)
    ra = ehss.simulate_batch(batch["builtin"], metrics_only=True)
    rb = ehss.simulate_batch(batch["plugin"], metrics_only=True)
    assert all(np.array_equal(ra[k], rb[k], equal_nan=True) for k in ("pe", "rmse")), "batch"

    def single(ctrl):
        def run() -> float:
            t0 = time.perf_counter()
            ehss.simulate(scenario(ctrl, sim))
            return time.perf_counter() - t0
        return run

    def many(key):
        def run() -> float:
            t0 = time.perf_counter()
            ehss.simulate_batch(batch[key], metrics_only=True)
            return time.perf_counter() - t0
        return run

    best = interleaved({"single builtin": single(ehss.PID()), "single plugin": single(PIDPlugin()),
                        "batch builtin": many("builtin"), "batch plugin": many("plugin")},
                       args.repeat)
    steps = sim.steps
    bsteps = bsim.steps * args.n
    for k, v in best.items():
        per = v / (steps if k.startswith("single") else bsteps) * 1e9
        print(f"{k:16s} {v:8.4f} s  {per:7.2f} ns/(scenario-)step")
    rs = best["single plugin"] / best["single builtin"]
    rb_ = best["batch plugin"] / best["batch builtin"]
    print(f"headline: plug-in / built-in PID = {rs:.3f} single run, {rb_:.3f} batch "
          "(target <= 1.1)")
    return rs, rb_


if __name__ == "__main__":
    main()
