"""Helpers shared by the benchmark scripts: interleaved best-of timing, peak RSS of a child
process, markdown tables. The machine may be shared, so every figure is the best of several
interleaved repeats and every comparison is a ratio measured in the same run."""

from __future__ import annotations

import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable

import numba


def machine() -> str:
    """One line naming the machine, Python and numba (printed at the top of every benchmark)."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next(ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name"))
    except (OSError, StopIteration):
        pass
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return (f"{cpu}, {os.cpu_count()} cores, load {load:.2f}; Python {platform.python_version()}"
            f", numba {numba.__version__} ({numba.config.NUMBA_NUM_THREADS} threads)")


def interleaved(cases: dict[str, Callable[[], float]], repeat: int) -> dict[str, float]:
    """Run every case ``repeat`` times, interleaved (a b c a b c ...), and keep the best of the
    figures each call returns (seconds, or whatever smaller-is-better figure it reports)."""
    best = {name: float("inf") for name in cases}
    for _ in range(repeat):
        for name, fn in cases.items():
            best[name] = min(best[name], fn())
    return best


def timed(fn: Callable[[], object]) -> Callable[[], float]:
    """A case for :func:`interleaved` that reports the wall time of ``fn()``."""

    def run() -> float:
        t0 = time.perf_counter()
        fn()
        return time.perf_counter() - t0

    return run


def run_child(code: str, env: dict | None = None, timeout: float | None = None):
    """Run ``python -c code`` in a fresh process; returns (stdout, wall s). A child that must
    report its peak RSS appends :data:`RSS_SNIPPET` (read back with :func:`parse_tag`)."""
    full_env = dict(os.environ)
    full_env.update(env or {})
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=full_env, text=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        raise RuntimeError(f"child timed out after {timeout} s:\n{err[-2000:]}") from None
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"child failed ({proc.returncode}):\n{err[-4000:]}")
    return out, wall


RSS_SNIPPET = (
    "import resource, sys\n"
    "try:\n"
    "    hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM:')]\n"
    "    peak = int(hwm[0].split()[1]) * 1024\n"
    "except (OSError, IndexError):\n"
    "    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024\n"
    "print('PEAK_RSS', peak)\n"
    "sys.stdout.flush()\n"
)
"""Code a child appends to report its own peak resident set size: VmHWM of /proc/self/status,
the high-water mark of the child's own memory (``ru_maxrss`` would do on Linux only for a
child of a small parent: it keeps the maximum across ``execve``, so a child started by a big
parent reports at least the parent's size)."""


def parse_tag(out: str, tag: str) -> float:
    for line in out.splitlines():
        if line.startswith(tag + " "):
            return float(line.split()[1])
    raise RuntimeError(f"child printed no {tag!r} line:\n{out[-2000:]}")


def table(header: list[str], rows: list[list[str]]) -> str:
    """A markdown table."""
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def start_bench(config, root, extra=()) -> tuple[subprocess.Popen, int]:
    """``ehss bench serve CONFIG`` in a second process (this tree's sources, a free loopback
    port, 300 s idle timeout, then the options ``extra``); returns the process and the port
    it answers on."""
    from pathlib import Path

    env = dict(os.environ, PYTHONPATH=str(Path(root) / "src") + os.pathsep
               + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-m", "ehss", "bench", "serve", str(config),
                             "--port", "0", "--idle-timeout", "300", *extra],
                            stdout=subprocess.PIPE, text=True, env=env)
    return proc, int(proc.stdout.readline().rsplit(":", 1)[1])
