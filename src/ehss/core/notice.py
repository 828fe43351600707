"""The first call says what it does: a one-time notice when a run is about to compile.

Numba compiles ehss's loop the first time it runs in an installation (then it is loaded from
the disk cache, :mod:`ehss.core.cache`). A run that is about to compile says so once per loop
and process, after its inputs are validated and before the compilation starts:

* through :mod:`logging`, logger ``'ehss'``, level INFO: what compiles, roughly how long it
  takes, where it is cached; then how long it took;
* on a terminal or in Jupyter (stderr a TTY, or an IPython kernel), a progress line on stderr
  that counts the seconds while it compiles (the message itself when no logging handler shows
  it). ``EHSS_PROGRESS=0`` turns the progress line off, ``EHSS_PROGRESS=1`` turns it on
  elsewhere too. A caller with a progress display of its own (a study's bar) shows it there
  instead (:func:`display`).

:func:`ehss.simulate`, :func:`ehss.simulate_batch` and a study (:func:`ehss.study.run_study`,
``ehss study run``) announce each loop they are about to compile: the single-run loops, the
stiff integrator, a batch's lane-group kernel.

``ehss cache warm`` compiles on purpose (a bench PC before a session, a cluster image).
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import threading
import time

__all__ = ["compiling", "display", "will_compile"]

logger = logging.getLogger("ehss")

#: The loops announced in this process (each once).
_announced: set[str] = set()


def _index(fn) -> str | None:
    """The path of the disk-cache index of dispatcher ``fn`` (None: not cached on disk)."""
    try:
        return fn._cache._cache_file._index_path  # private numba API, guarded
    except AttributeError:
        return None


def _cached_inner(fn, seen: set) -> list[str]:
    """The disk-cache indexes of the dispatchers that ``fn`` (one that is not cached on disk
    itself, e.g. a generated caller) reaches through its closure, depth first."""
    out: list[str] = []
    for cell in getattr(getattr(fn, "py_func", None), "__closure__", None) or ():
        try:
            inner = cell.cell_contents
        except ValueError:  # an empty cell
            continue
        if id(inner) in seen or not hasattr(inner, "py_func"):
            continue
        seen.add(id(inner))
        index = _index(inner)
        out += [index] if index is not None else _cached_inner(inner, seen)
    return out


def will_compile(fn) -> bool:
    """Whether calling the compiled function ``fn`` (a numba dispatcher) compiles it: not yet
    compiled in this process, and no index of it in its disk cache. For a function that is
    not cached on disk itself (the lane kernel's generated callers, which compile in a moment
    in every process), whether one of the cached functions its closure reaches has no index;
    without either, whether ehss's cache is cold (:func:`ehss.core.cache.is_cold`)."""
    if getattr(fn, "signatures", None):
        return False
    index = _index(fn)
    if index is not None:
        return not os.path.exists(index)
    inner = _cached_inner(fn, set())
    if inner:
        return not all(os.path.exists(i) for i in inner)
    from ehss.core.cache import is_cold

    try:
        return is_cold()
    except OSError:
        return False


def _interactive() -> bool:
    flag = os.environ.get("EHSS_PROGRESS", "")
    if flag in ("0", "1"):
        return flag == "1"
    if "ipykernel" in sys.modules:
        return True
    try:
        return sys.stderr is not None and sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


#: Where the progress of a compile is shown instead of the notice's own line (:func:`display`):
#: a callable taking the text to show, or None when the compile is over.
_display = None


@contextlib.contextmanager
def display(show):
    """Show the compile notice's progress through ``show(text)`` (``show(None)`` once the
    compile is over) while the body runs, instead of the notice's own progress line: for a
    caller that already draws a progress display, e.g. the bar of :func:`ehss.study.run_study`,
    which a second line on stderr would garble."""
    global _display
    old, _display = _display, show
    try:
        yield
    finally:
        _display = old


class _Hook:
    """:class:`_Indicator`'s interface over a :func:`display` hook."""

    def __init__(self, show, text: str):
        self.show, self.t0 = show, time.perf_counter()
        show(text)

    def stop(self) -> None:
        self.show(None)


class _Indicator:
    """A progress line on stderr counting the seconds until :meth:`stop`."""

    def __init__(self, text: str):
        self.text = text
        self.t0 = time.perf_counter()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="ehss-compile-progress",
                                        daemon=True)
        self._write(f"\r{self.text} ...")
        self._thread.start()

    def _write(self, s: str) -> None:
        try:
            sys.stderr.write(s)
            sys.stderr.flush()
        except (OSError, ValueError, AttributeError):  # stderr closed or replaced
            pass

    def _run(self) -> None:
        while not self._stop.wait(1.0):
            self._write(f"\r{self.text} ... {time.perf_counter() - self.t0:.0f} s")

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()
        self._write(f"\r{self.text} ... done in {time.perf_counter() - self.t0:.1f} s\n")


@contextlib.contextmanager
def compiling(fn, what: str, seconds: float):
    """Around the first call of the compiled function ``fn``: when it will compile
    (:func:`will_compile`) and ``what`` was not announced yet in this process, log the notice
    (logger ``'ehss'``, INFO) and show the progress line while the body runs; log how long
    it took after."""
    if what in _announced or not will_compile(fn):
        yield
        return
    _announced.add(what)
    from ehss.core.cache import current_dir

    try:
        where = current_dir()
    except OSError:  # pragma: no cover - an unreadable home folder
        where = "numba's cache"
    message = (f"compiling {what}, one time, about {seconds:.0f} s on two cores (cached in "
               f"{where}; later runs skip this)")
    logger.info(message)
    shown = logger.isEnabledFor(logging.INFO) and logger.hasHandlers()
    indicator = None
    if _display is not None:
        indicator = _Hook(_display, f"compiling {what} (about {seconds:.0f} s)")
    elif _interactive():
        indicator = _Indicator("ehss: compiling" if shown else f"ehss: {message}")
    t0 = time.perf_counter()
    try:
        yield
    finally:
        if indicator is not None:
            indicator.stop()
        logger.info("compiled %s in %.1f s", what, time.perf_counter() - t0)
