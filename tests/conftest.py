"""The suite on several workers (``make test``: ``pytest -n 2 --dist loadgroup``, issue 26 item 5).

Most of a cold run is numba compiling the built-in loops, which every test file needs. Numba's
disk cache (:mod:`ehss.core.cache`) is shared by processes, so before the workers start, the
controlling process fills it (:func:`pytest_configure`, ``tests/_warm_kernels.py``): the
continuous-time loop (``ehss cache warm``) and the real-time tick in one process, the
sampled-data loop, the command filters' start and the stiff integrator in another
(:func:`ehss.paper.warmup.compile_later_kernels`), at the same time on two cores; each worker
then loads them instead of both compiling the same kernel. Only when the cache is cold
(:func:`ehss.core.cache.is_cold`) and the run has workers; ``EHSS_TEST_WARMUP=0`` turns it off.
The warm-up only fills the cache: a failed one is reported and the tests compile what they need
themselves, as they do in a serial run.

Distribution (:func:`pytest_collection_modifyitems`): each test file is one ``xdist_group``,
so the tests of a file, which share module fixtures and the plug-in families they compile, run
in one worker; the files that spawn cold-compile subprocesses or drive a browser share one
group (:data:`ALONE`), so they run one after the other, never beside each other. The tests
that time deadlines (:data:`EXCLUSIVE`: real-time ticks, heartbeats, signals) run with the
other worker paused (:func:`pytest_runtest_protocol`), as in a serial run. The files that take
longest are scheduled first (:data:`LONG_FIRST`), so that neither worker is left with a long
file at the end. Without xdist (a plain ``pytest``) none of this applies: the run is as before.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import subprocess
import sys
import time

import pytest

#: The suite runs many built-in (controller, observer) pairs: in the shared built-in loop
#: (:mod:`ehss.simulation.family`) it compiles each mode once, as the warm-up fills it, instead of a
#: loop per pair. The tests of the default (a loop per scenario) set ``EHSS_LOOPS`` themselves
#: (``tests/test_family.py``); ``EHSS_LOOPS=scenario pytest ...`` runs the whole suite on it.
os.environ.setdefault("EHSS_LOOPS", "shared")

#: Files that must not run beside each other: real-time loops and host links with deadlines,
#: signals sent to subprocesses at set times, cold-compile subprocesses, a headless browser
#: (one group: one worker runs them in turn).
ALONE = frozenset({
    "test_docs_browser.py", "test_first_call.py", "test_host_app.py", "test_host_browser.py",
    "test_host_scope.py", "test_interrupt.py", "test_realtime.py", "test_report_render.py",
    "test_rt_cli.py", "test_rt_hil.py", "test_rt_host.py", "test_rt_loop.py",
    "test_warmup.py",
})

#: Files whose tests time deadlines (real-time ticks, heartbeats, a signal's delivery, a
#: host link's replies): each of their tests runs with the other worker paused between tests
#: (:func:`pytest_runtest_protocol`), as in a serial run.
EXCLUSIVE = frozenset({
    "test_host_app.py", "test_host_browser.py", "test_host_scope.py", "test_interrupt.py",
    "test_realtime.py", "test_rt_cli.py", "test_rt_hil.py", "test_rt_host.py",
    "test_rt_loop.py",
})

#: The longest files of a cold run, longest first (scheduled before the others; measured with
#: ``--durations=0``). The rest keep their collection order after them.
LONG_FIRST = (
    "test_wheel.py", "test_reproduce.py", "test_first_call.py", "test_golden.py",
)

#: The group of the files of :data:`ALONE`.
ALONE_GROUP = "alone"


def _is_controller(config) -> bool:
    """True in the process that starts xdist workers (not in a worker, not in a serial run)."""
    if hasattr(config, "workerinput") or config.option.collectonly:
        return False
    n = getattr(config.option, "numprocesses", None)
    return bool(n) and getattr(config.option, "dist", "no") != "no"


def _warm_cache() -> str | None:
    """Fill the kernel cache in two processes at once; a line saying what was done, or None."""
    from ehss.core import cache

    if not cache.is_cold():
        return None
    script = os.path.join(os.path.dirname(__file__), "_warm_kernels.py")
    jobs = {
        "continuous-time loop, real-time tick": [sys.executable, script, "loop"],
        "sampled-data loop, command filters, stiff integrator": [sys.executable, script,
                                                                  "later"],
    }
    env = dict(os.environ, EHSS_WARMUP="0")
    t0 = time.perf_counter()
    procs = {what: subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL,
                                    stderr=subprocess.PIPE, text=True)
             for what, cmd in jobs.items()}
    failed = []
    for what, p in procs.items():
        _, err = p.communicate()
        if p.returncode != 0:
            failed.append(f"{what} (exit {p.returncode}: {err.strip().splitlines()[-1:]})")
    took = time.perf_counter() - t0
    if failed:
        return (f"ehss: warming the kernel cache failed for {'; '.join(failed)}; the tests "
                f"compile what they need ({took:.0f} s)")
    return f"ehss: kernel cache warmed in two processes before the workers ({took:.0f} s)"


def pytest_configure(config):
    if not _is_controller(config):
        return
    # the lock files of pytest_runtest_protocol (the workers inherit the environment)
    folder = config.rootpath / ".pytest_cache" / "ehss-xdist"
    folder.mkdir(parents=True, exist_ok=True)
    os.environ["EHSS_TEST_LOCK"] = str(folder / f"lock-{os.getpid()}")
    if os.environ.get("EHSS_TEST_WARMUP", "1") == "0":
        return
    line = _warm_cache()
    if line is not None:
        print(line, file=sys.stderr, flush=True)


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(session, config, items):
    rank = {name: i for i, name in enumerate(LONG_FIRST)}
    for item in items:
        name = item.path.name
        if item.get_closest_marker("xdist_group") is None:
            group = ALONE_GROUP if name in ALONE else name
            item.add_marker(pytest.mark.xdist_group(group))
    if hasattr(config, "workerinput"):
        # (every worker collects and sorts alike) stable: a file's tests keep their order
        items.sort(key=lambda it: rank.get(it.path.name, len(rank)))


@contextlib.contextmanager
def _turn(exclusive: bool):
    """In a worker: hold the suite's lock, exclusively for a test of :data:`EXCLUSIVE` (after
    the other worker's current test), shared otherwise. A turnstile lock taken first keeps a
    waiting exclusive test from being passed over by the other worker's next tests."""
    base = os.environ["EHSS_TEST_LOCK"]
    with open(base + ".turn", "a") as turn, open(base, "a") as main:
        fcntl.flock(turn, fcntl.LOCK_EX)
        try:
            fcntl.flock(main, fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH)
        finally:
            if not exclusive:
                fcntl.flock(turn, fcntl.LOCK_UN)
        try:
            yield
        finally:
            fcntl.flock(main, fcntl.LOCK_UN)
            fcntl.flock(turn, fcntl.LOCK_UN)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    if not hasattr(item.config, "workerinput") or "EHSS_TEST_LOCK" not in os.environ:
        yield
        return
    with _turn(item.path.name in EXCLUSIVE):
        yield


def pytest_unconfigure(config):
    if _is_controller(config) and "EHSS_TEST_LOCK" in os.environ:
        base = os.environ.pop("EHSS_TEST_LOCK")
        for path in (base, base + ".turn"):
            with contextlib.suppress(OSError):
                os.remove(path)
