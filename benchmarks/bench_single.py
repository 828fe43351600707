"""Single run: ESMO-OCNCS under the paper's simulation conditions through the public API,
against a hand-written scalar numba RK4 kernel of the same closed loop (``handloop.py``).

    python benchmarks/bench_single.py [--duration 5] [--dt 1e-6] [--log-rate 1e4] [--repeat 5]

The library figure is the wall time of the whole public call
``ehss.simulate(ehss.paper_setup("ESMO-OCNCS", sim=SimSettings(...)))`` (packing, kernel,
Result); the baseline's is its kernel call alone. Both are compiled (and cached) before timing;
each figure is the best of ``--repeat`` interleaved runs. The baseline computes the same thing:
the agreement of the logged trajectories, the final state and the PE is printed.

Last line: the headline ratio ehss / hand-written (target <= 1.25).
"""

from __future__ import annotations

import argparse

import numpy as np

import ehss
from _common import interleaved, machine
from handloop import HAND_LOG, paper_constants, run_hand


def main(argv=None) -> float:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--dt", type=float, default=1e-6)
    ap.add_argument("--log-rate", type=float, default=1e4)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)

    sim = ehss.SimSettings(duration=args.duration, dt=args.dt, log_rate=args.log_rate)
    P, X0 = paper_constants("ESMO-OCNCS")
    steps = sim.steps
    print(machine())
    print(f"ESMO-OCNCS, {args.duration} s at dt = {args.dt} s ({steps} steps), log {args.log_rate}"
          f" Hz; best of {args.repeat} interleaved runs")

    # compile (or load from cache) both sides
    short = ehss.SimSettings(duration=1e-3, dt=args.dt, log_rate=args.log_rate)
    ehss.simulate(ehss.paper_setup("ESMO-OCNCS", sim=short))
    run_hand(P, X0, 1e-3, args.dt, args.log_rate)

    keep: dict = {}

    def lib() -> float:
        import time

        t0 = time.perf_counter()
        r = ehss.simulate(ehss.paper_setup("ESMO-OCNCS", sim=sim))
        wall = time.perf_counter() - t0
        keep["lib"] = r
        keep["lib_kernel"] = min(keep.get("lib_kernel", np.inf), r.stats["wall_time_s"])
        return wall

    def hand() -> float:
        log, xf, n, wall = run_hand(P, X0, args.duration, args.dt, args.log_rate)
        keep["hand"] = (log, xf, n)
        return wall

    def hand_checked() -> float:
        return run_hand(P, X0, args.duration, args.dt, args.log_rate, checked=True)[3]

    best = interleaved({"lib": lib, "hand": hand, "hand_checked": hand_checked}, args.repeat)

    # agreement
    r = keep["lib"]
    log, xf, n = keep["hand"]
    same = {}
    worst = 0.0
    for name in HAND_LOG:
        a = log[:, HAND_LOG.index(name)]
        b = r[name]
        same[name] = a.shape == b.shape and np.array_equal(a, b)
        if a.shape == b.shape:
            scale = max(np.max(np.abs(b)), 1e-300)
            worst = max(worst, float(np.max(np.abs(a - b)) / scale))
    pe_lib = r.metrics()["pe"]
    pe_hand = float(np.max(np.abs(log[:, HAND_LOG.index("x1")] - log[:, HAND_LOG.index("y_d")])))
    final_lib = np.array([r[k][-1] for k in HAND_LOG[2:10]])
    print(f"agreement: {sum(same.values())}/{len(same)} logged signals bit-identical "
          f"(worst relative difference {worst:.3g}); final state "
          f"{'bit-identical' if np.array_equal(final_lib, xf) else 'differs'} "
          f"(max rel {np.max(np.abs(final_lib - xf) / np.maximum(np.abs(xf), 1e-300)):.3g}); "
          f"PE ehss {pe_lib:.10g} m, hand {pe_hand:.10g} m")
    if r.status != "ok" or n != steps:
        print(f"WARNING: status {r.status!r}, hand steps {n} of {steps}")

    ns = {k: v / steps * 1e9 for k, v in best.items()}
    ns["lib_kernel"] = keep["lib_kernel"] / steps * 1e9
    print(f"hand-written scalar kernel          {ns['hand']:8.1f} ns/step")
    print(f"hand-written + the library's checks {ns['hand_checked']:8.1f} ns/step")
    print(f"ehss kernel (simulate_into alone)   {ns['lib_kernel']:8.1f} ns/step")
    print(f"ehss public API (whole call)        {ns['lib']:8.1f} ns/step")
    ratio = best["lib"] / best["hand"]
    print(f"ehss kernel / hand = {ns['lib_kernel'] / ns['hand']:.2f}; "
          f"ehss API / hand+checks = {best['lib'] / best['hand_checked']:.2f}")
    print(f"headline: ehss.simulate / hand-written RK4 = {ratio:.2f} (target <= 1.25)")
    return ratio


if __name__ == "__main__":
    main()
