"""Cold start of the study: while the first process compiles the continuous-time kernel and
runs the four main simulations, a second process compiles the kernels the sensitivity study
needs later and that do not call the continuous kernel (the sampled-data loop, which the
batch runner runs too, and the command filters' start-up), and the stiff integrator of the
converged rows, so that the two compile at the same time on two cores instead of one after
the other. Numba's disk cache is the hand-over: what the second process writes, the first
loads when it gets there (:func:`~ehss.paper.reproduce.reproduce` waits for it first, so nothing is
compiled twice). The compiled code is the same either way, so the results are too.

It compiles the sensitivity study's kernels first and then says so on its standard output
(one line, :data:`READY`), so that the study's runs that need them start while it compiles
the stiff integrator (:func:`wait_ready`); the converged rows wait for it to exit
(:func:`wait`). Meanwhile the first process runs the study's runs that need only the
continuous-time loop it has compiled itself.

Started only when the cache is cold (:func:`ehss.core.cache.is_cold`); ``EHSS_WARMUP=0`` turns
it off. Run as ``python -m ehss.paper.warmup``.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

from ehss.core import cache as _cache
from ehss.paper.runs import run_controller
from ehss.paper.settings import ReproduceSettings, converged_settings
from ehss.paper.unstated_choices.variants import apply_changes
from ehss.simulation import batch
from ehss.simulation.family import shared_loops

__all__ = ["READY", "compile_later_kernels", "start", "wait", "wait_ready"]

#: The line the second process writes once the sensitivity study's kernels are compiled.
READY = "sensitivity kernels compiled"


@shared_loops()  # the loops reproduce runs (ehss.simulation.family)
def compile_later_kernels(ready=None) -> None:
    """Compile (and cache) the sampled-data loop, the command filters' start-up and the stiff
    integrator by running tiny scenarios of those kinds; nothing is written but the cache.
    ``ready()`` is called between the sensitivity study's kernels and the integrator."""
    tiny = ReproduceSettings(duration=0.004, dt=1e-5, window=(0.0, 0.004))
    sampled = apply_changes(tiny, {"mode": "sampled", "Ts": 1e-3})
    run_controller(sampled, "ESMO-OCNCS")  # the sampled loop
    filtered = apply_changes(tiny, {"derivative": "filter"})
    batch.Chunk([filtered.scenario("OCNCS")], 0)  # starts the filters: their kernels
    if ready is not None:
        ready()
    run_controller(converged_settings(tiny), "ESMO-OCNCS")  # the stiff integrator


def start() -> subprocess.Popen | None:
    """The second process, when the cache is cold (else, or when it cannot start, None)."""
    if os.environ.get("EHSS_WARMUP", "1") == "0":
        return None
    try:
        if not _cache.is_cold():
            return None
        env = dict(os.environ)  # the same NUMBA_CACHE_DIR / XDG_CACHE_HOME: the same cache
        src = str(Path(__file__).resolve().parents[2])  # and the same ehss sources
        env["PYTHONPATH"] = os.pathsep.join([src, *filter(None, [env.get("PYTHONPATH")])])
        return subprocess.Popen([sys.executable, "-m", "ehss.paper.warmup"], env=env,
                                stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                stderr=subprocess.DEVNULL, text=True)
    except OSError:
        return None


def wait_ready(proc: subprocess.Popen | None, timeout: float = 600.0) -> None:
    """Wait until the second process has compiled the sensitivity study's kernels (its
    :data:`READY` line), has exited, or ``timeout`` seconds have passed (whatever it did,
    the study goes on and compiles what is missing itself)."""
    out = getattr(proc, "stdout", None)
    if out is None:
        return
    import select

    deadline = time.monotonic() + timeout
    try:
        while (left := deadline - time.monotonic()) > 0:
            if not select.select([out], [], [], left)[0]:
                return  # timed out
            line = out.readline()
            if not line or line.strip() == READY:  # exited, or ready
                return
    except (OSError, ValueError):  # closed already
        return


def wait(proc: subprocess.Popen | None, timeout: float = 600.0) -> None:
    """Wait for the second process (it only fills the cache; whatever it did, the study goes
    on and compiles what is missing itself)."""
    if proc is None:
        return
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    finally:
        out = getattr(proc, "stdout", None)
        if out is not None:
            out.close()


def _say_ready() -> None:
    print(READY, flush=True)


if __name__ == "__main__":  # pragma: no cover - run in the second process
    compile_later_kernels(_say_ready)
