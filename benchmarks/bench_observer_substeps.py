"""The bench's observer discretisation error: the ESMO at T_s = 1 ms against sub-steps.

    python benchmarks/bench_observer_substeps.py [--seeds 4] [--duration 5] [--substeps 1000]

For the experiment study of :mod:`ehss.paper.bench_setup` (the simulated bench, T_s = 1 ms,
the ESMO gains of (57)), each ESMO-based row and noise seed runs twice through the same sampled
controller: the observer stepping once per period (the study's runs, N = 1) and ``--substeps``
times at T_s/N (``SimSettings(observer_substeps=N)``, in the limit the continuous-time observer
(29) fed the same held samples). Printed per row and seed, as a markdown table: PE (on the
displacement sensor, window t >= 0.5 s, as Tables 4-5) at N = 1 and at N, its relative change,
and the RMS of Delta_hat_1, Delta_hat_2 at both with the RMS of their difference. A numerical
figure, not a timing: the machine's load does not change it.
"""

from __future__ import annotations

import argparse
import statistics

from _common import machine
from ehss.paper.bench_study import OBSERVER_REFERENCE_SUBSTEPS, observer_error


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--substeps", type=int, default=OBSERVER_REFERENCE_SUBSTEPS)
    a = ap.parse_args(argv)
    print(machine())
    oe = observer_error(seeds=tuple(range(a.seeds)), duration=a.duration, substeps=a.substeps)
    n = a.substeps
    print(f"\nbench study, T_s = 1 ms, {a.duration:g} s, window t >= 0.5 s; N = 1 against "
          f"N = {n}\n")
    print(f"| controller | seed | PE N=1 [m] | PE N={n} [m] | PE change | Delta_hat_1 RMS N=1 / "
          f"N={n} [m/s^2] | RMS diff | Delta_hat_2 RMS N=1 / N={n} [Pa/s] | RMS diff |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, r in oe.items():
        for q, sd in enumerate(r["seeds"]):
            (p1, pn), rel = r["pe"][q], r["pe_rel"][q]
            d1, d2 = r["delta_hat1_rms"][q], r["delta_hat2_rms"][q]
            print(f"| {name} | {sd} | {p1:.4e} | {pn:.4e} | {rel * 100:+.2f} % | "
                  f"{d1[0]:.4g} / {d1[1]:.4g} | {r['delta_hat1_diff_rms'][q]:.3g} "
                  f"({r['delta_hat1_diff_rel'][q] * 100:.1f} %) | {d2[0]:.4g} / {d2[1]:.4g} | "
                  f"{r['delta_hat2_diff_rms'][q]:.3g} "
                  f"({r['delta_hat2_diff_rel'][q] * 100:.1f} %) |")
    for name, r in oe.items():
        rels = [x for x in r["pe_rel"] if x is not None]
        print(f"\n{name}: median PE change {statistics.median(rels) * 100:+.2f} % over "
              f"{len(rels)} seeds (range {min(rels) * 100:+.2f} .. {max(rels) * 100:+.2f} %)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
