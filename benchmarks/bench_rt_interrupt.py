"""How long ``ehss rt run`` takes to exit after SIGINT (Ctrl-C) or SIGTERM, with its partial
result written (the log, rt_summary.json, result.npz, faults.json, metrics.json, the manifest).

Each case forks a child running ``ehss rt run examples/bench_rt.toml --backend mock`` paced at
1 kHz (the compiled code is inherited: the child starts at once), waits until its log holds
``--after`` seconds of chunks, signals it and times the signal to the child's exit; then checks
that the folder verifies and loads with status 'interrupted'. The overrun limit is lifted (a
paced run on a shared machine must still be running when it is signalled)::

    python benchmarks/bench_rt_interrupt.py --after 1 5 20 --repeat 3
    python benchmarks/bench_rt_interrupt.py --after 30 --repeat 2 --process
"""

from __future__ import annotations

import argparse
import os
import signal
import tempfile
import time
from pathlib import Path

CONFIG = Path(__file__).resolve().parents[1] / "examples" / "bench_rt.toml"


def one(cfg: str, out: Path, after_s: float, sig: int, process: bool = False):
    from ehss.cli.main import main
    from ehss.outputs import verify_output
    from ehss.realtime.runtime import load_rt_log

    argv = ["rt", "run", cfg, "--backend", "mock", "--duration", str(after_s + 60), "--out",
            str(out), "-q"]
    if process:  # a whole `python -m ehss` process: its interpreter's exit counted too
        import subprocess
        import sys

        proc = subprocess.Popen([sys.executable, "-m", "ehss", *argv],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        pid = proc.pid
    else:
        pid = os.fork()
    if pid == 0:  # pragma: no cover
        code = 3
        try:
            fd = os.open(os.devnull, os.O_WRONLY)
            os.dup2(fd, 1)
            os.dup2(fd, 2)
            code = main(argv)
        finally:
            os._exit(code)
    chunk = out / "log" / f"chunk_{max(0, int(after_s * 2) - 1):06d}.npy"  # 500 ticks a chunk
    while not chunk.exists():
        if os.waitpid(pid, os.WNOHANG)[0]:
            raise SystemExit("the run ended before it was signalled")
        time.sleep(0.002)
    t = time.monotonic()
    os.kill(pid, sig)
    _, status = os.waitpid(pid, 0)
    dt = time.monotonic() - t
    verify_output(out)
    res = load_rt_log(out)
    assert res.status == "interrupted", res.status
    return dt, os.waitstatus_to_exitcode(status), len(res)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--after", type=float, nargs="+", default=[1.0, 5.0, 20.0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--process", action="store_true",
                    help="run each target as its own python -m ehss process (interpreter "
                         "start-up before, teardown in the figure) instead of a fork")
    args = ap.parse_args()
    from ehss.cli.main import main as ehss

    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "long.toml"
        cfg.write_text(CONFIG.read_text().replace("overrun_limit = 10.0",
                                                  "overrun_limit = 1e9"))
        # warm: compile or load the target's code once in this process (the children inherit)
        ehss(["rt", "run", str(cfg), "--backend", "mock", "--unpaced", "--duration", "0.05",
              "--out", f"{tmp}/warm", "-q"])
        import platform

        print(f"machine: {platform.processor() or platform.machine()}, "
              f"{os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}")
        for after in args.after:
            for r in range(args.repeat):
                for sig in (signal.SIGINT, signal.SIGTERM):
                    out = Path(tmp) / f"run_{after:g}_{r}_{int(sig)}"
                    dt, code, ticks = one(str(cfg), out, after, sig, args.process)
                    print(f"{signal.Signals(sig).name:7s} after {after:5.1f} s: exit {code} "
                          f"{dt:.3f} s after the signal, {ticks} ticks written", flush=True)


if __name__ == "__main__":
    main()
