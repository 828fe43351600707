"""The issue-10 hardware-in-the-loop check at full length: a 10 s run of the real-time target
paced at 1 kHz against ``ehss bench serve`` in a second process (UDP on the loopback), scored
against ``ehss simulate`` of the same sampled scenario.

    python benchmarks/bench_hil.py [--seconds 10] [--config examples/bench_rt.toml]

The test suite runs the same 10 s comparison (tests/test_rt_hil.py); this script prints the
figures and takes other lengths and configurations. As there, the VM's stalls are counted,
not held against the run (overrun and link-error trips off, 50 missed replies in a row
allowed, 0.9 T_s for the bench to answer): a missed reply holds the last command, which is
what the paced run may do differently from the simulation. Printed: PE and RMSE of both and
their ratios (target: within 5 %), missed replies, overruns and lateness.

Last line: the PE and RMSE ratios (target / simulate).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from _common import machine, start_bench

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--config", type=Path, default=ROOT / "examples" / "bench_rt.toml")
    args = ap.parse_args()
    import ehss
    from ehss.cli.config import load_scenario
    from ehss.realtime.links import UdpBackend
    from ehss.realtime.runtime import RtSettings, Target

    print(machine())
    sc = load_scenario(args.config, {"duration": args.seconds}).scenario
    proc, port = start_bench(args.config, ROOT)
    try:
        st = RtSettings.from_table({"backend": "udp", "port": port, "overrun_limit": 1e9,
                                    "link_error_limit": 1e9, "max_missed": 50,
                                    "reply_wait": 0.9e-3}, sc)
        tg = Target(sc, st, UdpBackend(port=port))
        res = tg.run()
    finally:
        proc.kill()
        proc.wait()
    sim = ehss.simulate(sc)
    m, ms = res.metrics(), sim.metrics()
    s = res.stats["target"]
    print(f"{args.seconds:g} s paced at 1 kHz, {s['ticks']} ticks, state {s['state']}: "
          f"missed replies {s['missed_replies']}, overruns {s['overruns']}, periods skipped "
          f"{s['periods_skipped']}, lateness p99 {s['lateness_p99_s'] * 1e6:.1f} us, "
          f"compute p50 {s['compute_p50_s'] * 1e6:.1f} us, p99 {s['compute_p99_s'] * 1e6:.1f} us")
    print("metric | target (paced HIL) | simulate | ratio")
    for key in ("pe", "rmse"):
        print(f"{key} | {m[key]:.6g} | {ms[key]:.6g} | {m[key] / ms[key]:.4f}")
    rp, rr = m["pe"] / ms["pe"], m["rmse"] / ms["rmse"]
    ok = abs(rp - 1) <= 0.05 and abs(rr - 1) <= 0.05
    print(f"PE ratio {rp:.4f}, RMSE ratio {rr:.4f} (within 5 %: {ok})")


if __name__ == "__main__":
    main()
