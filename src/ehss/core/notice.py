"""The first call says what it does: a one-time notice when a run is about to compile.

Numba compiles ehss's loop the first time it runs in an installation (then it is loaded from
the disk cache, :mod:`ehss.core.cache`). A run that is about to compile says so once per loop
and process, after its inputs are validated and before the compilation starts:

* through :mod:`logging`, logger ``'ehss'``, level INFO: what compiles, roughly how long it
  takes, where it is cached; then how long it took;
* on a terminal or in Jupyter (stderr a TTY, or an IPython kernel), a progress line on stderr
  that counts the seconds while it compiles (the message itself when no logging handler shows
  it). ``EHSS_PROGRESS=0`` turns the progress line off, ``EHSS_PROGRESS=1`` turns it on
  elsewhere too.

``ehss cache warm`` compiles on purpose (a bench PC before a session, a cluster image).
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import threading
import time

__all__ = ["compiling", "will_compile"]

logger = logging.getLogger("ehss")

#: The loops announced in this process (each once).
_announced: set[str] = set()


def will_compile(fn) -> bool:
    """Whether calling the compiled function ``fn`` (a numba dispatcher) compiles it: not yet
    compiled in this process, and no index of it in its disk cache."""
    if getattr(fn, "signatures", None):
        return False
    try:
        index = fn._cache._cache_file._index_path  # private numba API, guarded
    except AttributeError:
        from ehss.core.cache import is_cold

        try:
            return is_cold()
        except OSError:
            return False
    return not os.path.exists(index)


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
    if _interactive():
        indicator = _Indicator("ehss: compiling" if shown else f"ehss: {message}")
    t0 = time.perf_counter()
    try:
        yield
    finally:
        if indicator is not None:
            indicator.stop()
        logger.info("compiled %s in %.1f s", what, time.perf_counter() - t0)
