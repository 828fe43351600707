"""What the browser host costs the tick: compute p99 and lateness p99 of a paced 1 kHz target
with the page open (``ehss host`` polling the target's host link at 20 Hz for a headless
Chromium page) against no page, in one run.

    python benchmarks/bench_host.py [--seconds 60] [--segment 10] [--client chromium|python]
                                    [--priority P --cpu N --host-cpu M]

One ``ehss rt run --backend mock --host-link`` process (examples/bench.toml's plant, sensor
chain and ESMO with the paper's BC at T_s = 1 ms; the VM's stalls are counted, never a
fault; no heartbeat timeout, so a segment without a page is a target without a host),
started over the link, then alternating segments of ``--segment`` s: "page" (a Chromium
tab on the host's page: the host application asks ``scope`` 20 times a second and the page
redraws its six scopes) and "none" (the tab on about:blank: no WebSocket, no poll, nothing
on the link). The host application and the browser run throughout, so both segments share
every process; what differs is the page and its polls. Each segment's first 0.5 s is left
out (the page loading). ``--client python`` puts a Python WebSocket client in the page's place
when there is no chromium.

Printed: per condition the ticks, compute and lateness p50/p99/p99.9/max, overruns, and the
differences page - none of the p99s (issue: <= 5 us compute, <= 20 us lateness) with their
ratios. Last line: ``compute_p99_diff_us lateness_p99_diff_us``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _common import machine, table

ROOT = Path(__file__).resolve().parents[1]


def _config(tmp: Path) -> Path:
    import tomllib

    import tomli_w

    d = tomllib.loads((ROOT / "examples" / "bench.toml").read_text())
    d["controller"] = {"type": "BC", "k1": 130.0, "k2": 125.0, "k3": 110.0, "kb": 0.001,
                       "feed": "measured", "use_estimates": True}
    d["sim"]["duration"] = 3600.0
    d["rt"] = {"backend": "mock", "overrun_limit": 1e12, "link_error_limit": 1e12,
               "max_missed": 2**62, "heartbeat_timeout": 1e9, "on_barrier": "record"}
    p = tmp / "bench_host.toml"
    p.write_text(tomli_w.dumps(d))
    return p


def _spawn(args, pattern, log: Path, cpus=None):
    fh = open(log, "w+")
    proc = subprocess.Popen([sys.executable, "-m", "ehss.cli.main", *args], stdout=fh,
                            stderr=subprocess.STDOUT, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"},
                            preexec_fn=None if cpus is None else
                            lambda: os.sched_setaffinity(0, cpus))
    t0 = time.monotonic()
    while True:
        m = re.search(pattern, log.read_text())
        if m:
            return proc, m
        if proc.poll() is not None or time.monotonic() - t0 > 300:
            proc.kill()
            raise SystemExit(f"ehss {' '.join(args)} did not start:\n{log.read_text()}")
        time.sleep(0.1)


def _cpu_s(match: str) -> float:
    """CPU seconds (user + system) of the processes whose command line contains ``match``."""
    tck = os.sysconf("SC_CLK_TCK")
    total = 0.0
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            if match not in (d / "cmdline").read_bytes().decode(errors="replace"):
                continue
            f = (d / "stat").read_text().rsplit(")", 1)[1].split()
            total += (int(f[11]) + int(f[12])) / tck
        except (OSError, IndexError, ValueError):
            continue
    return total


class PythonPage:
    """A WebSocket client in the page's place (reads every message, as the page does)."""

    def __init__(self, url: str):
        import threading

        self.url = url.replace("http://", "ws://") + "ws"
        self.origin = url.rstrip("/")
        self._on = threading.Event()
        self._stop = False
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        from websockets.sync.client import connect

        while not self._stop:
            if not self._on.wait(0.1):
                continue
            with connect(self.url, origin=self.origin, max_size=None, proxy=None) as ws:
                while self._on.is_set() and not self._stop:
                    try:
                        json.loads(ws.recv(timeout=0.2))
                    except TimeoutError:
                        pass

    def open(self, url):
        self._on.set()

    def blank(self):
        self._on.clear()

    def close(self):
        self._stop = True
        self._on.clear()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="total run time [s]")
    ap.add_argument("--segment", type=float, default=10.0, help="seconds per segment")
    ap.add_argument("--client", choices=("chromium", "python"), default=None)
    ap.add_argument("--priority", type=int, default=None)
    ap.add_argument("--cpu", type=int, default=None, help="the target's CPU (rt run --cpu)")
    ap.add_argument("--host-cpu", type=int, default=None,
                    help="run ehss host and the browser (or the Python client) on this CPU")
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = ap.parse_args()
    from ehss.host.browser import Browser, find_chromium
    from ehss.realtime.host import request
    from ehss.realtime.runtime import load_rt_log

    client = args.client or ("chromium" if find_chromium() else "python")
    print(machine())
    print(f"load average before: {os.getloadavg()}")
    tmp = Path(tempfile.mkdtemp(prefix="ehss-bench-host-"))
    cfg = _config(tmp)
    out = tmp / "run"
    extra = []
    if args.priority is not None:
        extra += ["--priority", str(args.priority)]
    if args.cpu is not None:
        extra += ["--cpu", str(args.cpu)]
    target, m = _spawn(["rt", "run", str(cfg), "--backend", "mock", "--host-link", "0",
                        "--out", str(out), "-q", *extra], r"host link on [\d.]+:(\d+)",
                       tmp / "target.log")
    link = int(m.group(1))
    hc = None if args.host_cpu is None else {args.host_cpu}
    host, m = _spawn(["host", "--link-port", str(link), "--port", "0", "--rate", "20"],
                     r"ehss host on (http://[\d.]+:\d+/)", tmp / "host.log", hc)
    url = m.group(1)
    if hc is not None and client == "python":
        os.sched_setaffinity(0, hc)  # this process runs the Python client
    page = Browser(cpus=hc) if client == "chromium" else PythonPage(url)
    marks = []  # (condition, first tick, last tick)
    cpu = {"page": [0.0, 0.0, 0.0], "none": [0.0, 0.0, 0.0]}  # browser s, host s, wall s
    browser_tag = getattr(page, "_profile", "\0none")
    host_tag = f"--link-port\0{link}"
    try:
        request(link, "start", heartbeat=False)
        while request(link, "status", heartbeat=False)["state"] != "RUN":
            time.sleep(0.05)
        n = max(2, int(round(args.seconds / args.segment)))
        for i in range(n):
            cond = "page" if i % 2 == 0 else "none"
            if cond == "page":
                page.open(url)
            else:
                page.open("about:blank") if client == "chromium" else page.blank()
            t0 = request(link, "telemetry", heartbeat=False).get("tick", 0)
            c0 = (_cpu_s(browser_tag), _cpu_s(host_tag))
            time.sleep(args.segment)
            t1 = request(link, "telemetry", heartbeat=False).get("tick", 0)
            c1 = (_cpu_s(browser_tag), _cpu_s(host_tag))
            marks.append((cond, t0, t1))
            cpu[cond][0] += c1[0] - c0[0]
            cpu[cond][1] += c1[1] - c0[1]
            cpu[cond][2] += args.segment
            print(f"segment {i}: {cond:4} ticks {t0}..{t1}; CPU of the browser "
                  f"{(c1[0] - c0[0]) / args.segment:.0%}, of ehss host "
                  f"{(c1[1] - c0[1]) / args.segment:.0%}", flush=True)
        if client == "chromium":
            page.open("about:blank")
        request(link, "quit", heartbeat=False)
        target.wait(120)
    finally:
        page.close()
        for p in (host, target):
            if p.poll() is None:
                p.terminate()
                p.wait(30)
    print(f"load average after: {os.getloadavg()}")
    res = load_rt_log(out)
    tick = res["tick"].astype(int)
    comp, late = res["compute_time"], res["lateness"]
    skip = 500  # the first 0.5 s of a segment: the page loading, or leaving
    figs = {}
    for cond in ("page", "none"):
        sel = np.zeros(tick.size, dtype=bool)
        for c, a, b in marks:
            if c == cond:
                sel |= (tick >= a + skip) & (tick < b)
        c_, l_ = comp[sel], late[sel]
        figs[cond] = {"ticks": int(sel.sum()),
                      **{f"compute_p{q}_us": float(np.percentile(c_, q)) * 1e6
                         for q in (50, 99, 99.9)},
                      "compute_max_us": float(c_.max()) * 1e6,
                      **{f"lateness_p{q}_us": float(np.percentile(l_, q)) * 1e6
                         for q in (50, 99, 99.9)},
                      "lateness_max_us": float(l_.max()) * 1e6,
                      "overruns": int((l_ >= 1e-3).sum())}
    for cond in ("page", "none"):
        b_, h_, w_ = cpu[cond]
        figs[cond]["browser_cpu_pct"] = 100.0 * b_ / w_ if client == "chromium" else 0.0
        figs[cond]["host_app_cpu_pct"] = 100.0 * h_ / w_
    rows = [[k] + [f"{figs[c][k]:.1f}" if isinstance(figs[c][k], float) else
                   str(figs[c][k]) for c in ("none", "page")] for k in figs["page"]]
    print(table(["figure", "no page", "page at 20 Hz"], rows))
    dc = figs["page"]["compute_p99_us"] - figs["none"]["compute_p99_us"]
    dl = figs["page"]["lateness_p99_us"] - figs["none"]["lateness_p99_us"]
    rc = figs["page"]["compute_p99_us"] / figs["none"]["compute_p99_us"]
    rl = figs["page"]["lateness_p99_us"] / figs["none"]["lateness_p99_us"]
    print(f"client {client}; {len(marks)} segments of {args.segment:g} s "
          f"({args.seconds:g} s at 1 kHz, one run); target CPU {args.cpu}, priority "
          f"{args.priority}, host and page CPU {args.host_cpu}")
    print(f"compute p99: page - none = {dc:+.1f} us (ratio {rc:.3f}); issue: <= 5 us")
    print(f"lateness p99: page - none = {dl:+.1f} us (ratio {rl:.3f}); issue: <= 20 us")
    if args.json:
        args.json.write_text(json.dumps({"figures": figs, "marks": marks, "client": client,
                                         "compute_p99_diff_us": dc,
                                         "lateness_p99_diff_us": dl}, indent=1))
    print(f"{dc:.2f} {dl:.2f}")


if __name__ == "__main__":
    main()
