"""Timing of the real-time target at 1 kHz: tick lateness, compute time, overruns and the
round trip to the simulated bench.

    python benchmarks/bench_rt.py [--seconds 60] [--config examples/bench_rt.toml]
        [--cpu 0 --priority 50 --bench-cpu 1 --bench-spin] [--udp-only]

Two runs of the scenario's controller (``examples/bench_rt.toml``: the BC on the two-chamber
bench with noisy transmitters), paced at T_s = 1 ms with the safety layer counting but not
halting (as ``ehss rt check``):

* ``udp``: against ``ehss bench serve`` in a second process over the loopback (what a
  hardware-in-the-loop rehearsal runs); compute time = the target's own work per tick (read,
  checks, law, D/A code, send, log);
* ``mock``: the bench in the same process (compute time then includes the bench's plant
  integration, m = 10 RK4 steps of the two-chamber plant).

Before each run, 2000 sample requests measure the datagram round trip (send to reply, the
link and the bench's service time). Targets of issue 10 on the 2-core VM: compute p99 <= 50 us,
lateness p99 <= 0.5 ms; overruns are reported, not hidden.

Last line: udp compute p99 and lateness p99.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

from _common import machine, start_bench

ROOT = Path(__file__).resolve().parents[1]


def _run(backend_name: str, seconds: float, config: Path, bench_extra=(), cpu=None,
         priority=None) -> dict:
    from ehss.cli.config import load_scenario
    from ehss.realtime.bench import BenchCore
    from ehss.realtime.links import MockBackend, UdpBackend
    from ehss.realtime.runtime import RtSettings, Target, measure_round_trip

    sc = load_scenario(config, {"duration": seconds}).scenario
    st = RtSettings.from_table({"backend": backend_name}, sc)
    st = dataclasses.replace(st, limits=dataclasses.replace(
        st.limits, overrun_limit=1e12, link_error_limit=1e12, max_missed=2**62,
        on_barrier="record"), cpu=cpu, priority=priority)
    proc = None
    if backend_name == "udp":
        proc, port = start_bench(config, ROOT, bench_extra)
        backend = UdpBackend(port=port)
    else:
        backend = MockBackend(BenchCore(sc))
    try:
        tg = Target(sc, st, backend)  # (compiles or loads the law first)
        rtt = measure_round_trip(backend, 2000)
        res = tg.run(seconds, stop_on_fault=False)
    finally:
        backend.close()
        if proc is not None:
            proc.kill()
            proc.wait()
    s = dict(tg.stats)
    ok = rtt[np.isfinite(rtt)]
    s["rtt_p50_s"] = float(np.percentile(ok, 50))
    s["rtt_p99_s"] = float(np.percentile(ok, 99))
    s["missed"] = tg.safety.missed
    s["pe"] = res.metrics()["pe"]
    return s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--config", type=Path, default=ROOT / "examples" / "bench_rt.toml")
    ap.add_argument("--cpu", type=int, default=None, help="the target's CPU (rt.cpu)")
    ap.add_argument("--priority", type=int, default=None,
                    help="SCHED_FIFO priority of the target (rt.priority), when permitted")
    ap.add_argument("--bench-cpu", type=int, default=None,
                    help="the bench process's CPU (bench serve --cpu)")
    ap.add_argument("--bench-spin", action="store_true",
                    help="the bench polls without sleeping (bench serve --spin)")
    ap.add_argument("--udp-only", action="store_true", help="skip the mock backend")
    args = ap.parse_args()
    print(machine())
    extra = (["--spin"] if args.bench_spin else []) + (
        ["--cpu", str(args.bench_cpu)] if args.bench_cpu is not None else [])
    print(f"target cpu {args.cpu}, priority {args.priority}; bench {' '.join(extra) or '-'}")
    rows = {}
    for name in ("udp",) if args.udp_only else ("udp", "mock"):
        rows[name] = _run(name, args.seconds, args.config, extra, args.cpu, args.priority)

    def us(v):
        return f"{v * 1e6:9.1f}"

    print(f"{args.seconds:g} s paced at 1 kHz per backend (figures in us)")
    print("backend | lateness p50 | p99 | p99.9 | max | compute p50 | p99 | io p50 | p99 | "
          "work p50 | p99 | overruns | periods skipped | missed replies | round trip p50 | p99")
    for name, s in rows.items():
        print(f"{name:7s} | {us(s['lateness_p50_s'])} | {us(s['lateness_p99_s'])} | "
              f"{us(s['lateness_p999_s'])} | {us(s['lateness_max_s'])} | "
              f"{us(s['compute_p50_s'])} | {us(s['compute_p99_s'])} | {us(s['io_p50_s'])} | "
              f"{us(s['io_p99_s'])} | {us(s['work_p50_s'])} | {us(s['work_p99_s'])} | "
              f"{s['overruns']:8d} | "
              f"{s['periods_skipped']:6d} | {s['missed']:6d} | {us(s['rtt_p50_s'])} | "
              f"{us(s['rtt_p99_s'])}")
    u = rows["udp"]
    print(f"udp target scheduling: {u.get('realtime') or 'default'}")
    print(f"udp: compute p99 {u['compute_p99_s'] * 1e6:.1f} us (work {u['work_p99_s'] * 1e6:.1f}"
          f" us, io {u['io_p99_s'] * 1e6:.1f} us), lateness p99 "
          f"{u['lateness_p99_s'] * 1e6:.1f} us, overruns {u['overruns']} in {u['ticks']} ticks")


if __name__ == "__main__":
    main()
