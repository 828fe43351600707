"""The package's error hierarchy.

Every error says what was wrong and what to change. Errors raised by a running simulation carry
the time, the state and the partial :class:`~ehss.simulation.result.Result`, so nothing already
computed is lost (see :class:`SimulationError`).
"""

from __future__ import annotations

from typing import Any


def did_you_mean(word: Any, choices) -> str:
    """`` (did you mean 'duration'?)`` when one of ``choices`` is close to ``word``
    (:func:`difflib.get_close_matches`), else ``''``: appended to an "unknown ..." message."""
    import difflib

    found = difflib.get_close_matches(str(word), [str(c) for c in choices], n=1, cutoff=0.6)
    return f" (did you mean {found[0]!r}?)" if found else ""


class EhssError(Exception):
    """Base class of every error raised on purpose by ehss."""


class ParameterError(EhssError, ValueError):
    """A parameter, gain or setting is invalid (negative mass, k_b <= 0, NaN, ...).

    ``field`` names the offending parameter and ``value`` its value.
    """

    def __init__(self, message: str, *, field: str | None = None, value: Any = None):
        super().__init__(message)
        self.field = field
        self.value = value


class ConfigError(EhssError, ValueError):
    """A scenario file or configuration mapping is invalid; ``path`` names the field.

    ``errors`` lists every error found in the file or mapping (validation goes on past the
    first; one line each, each naming its field); ``[self]`` for a single error."""

    def __init__(self, message: str, *, path: str | None = None,
                 errors: list[ConfigError] | None = None):
        super().__init__(message)
        self.path = path
        self.errors: list[ConfigError] = list(errors) if errors else [self]

    @classmethod
    def combine(cls, errors: list[ConfigError]) -> ConfigError:
        """One error standing for ``errors`` (itself when there is one): its message has one
        line per error, its ``errors`` lists them all (nested combinations flattened)."""
        flat = [e for err in errors for e in err.errors]
        if len(flat) == 1:
            return flat[0]
        return cls("\n".join(str(e) for e in flat), path=flat[0].path, errors=flat)


class IntegrityError(EhssError, ValueError):
    """A file or folder ehss wrote no longer matches what it recorded: a checksum or size that
    differs from its manifest or journal, a listed file missing, a file that cannot be read
    (cut short, edited), a manifest whose counts disagree with its files. ``path`` names it.
    The CLI treats it as bad input (exit 2)."""

    def __init__(self, message: str, *, path: str | None = None):
        super().__init__(message)
        self.path = path


class IncompleteWarning(UserWarning):
    """A loader was asked for (``partial=True``) and gave what an unfinished or damaged folder
    holds: the data are marked incomplete (e.g. ``df.attrs['complete'] = False``)."""


class SimulationError(EhssError, RuntimeError):
    """A run stopped early.

    Attributes
    ----------
    time : float
        Simulated time [s] at which the run stopped.
    state : dict
        Named plant/observer state at that time.
    result : Result or None
        Everything logged up to the stop (``result.status`` says why it stopped).
    """

    def __init__(self, message: str, *, time: float, state: dict | None = None, result=None):
        super().__init__(message)
        self.time = time
        self.state = state or {}
        self.result = result


class DivergenceError(SimulationError):
    """The state became NaN/Inf or left its physical limits."""


class ConstraintViolationError(SimulationError):
    """The output constraint |z_1| < k_b of a barrier (BLF) controller was reached."""


class RunInterrupted(KeyboardInterrupt):
    """A run stopped by Ctrl-C (or, in the CLI, SIGTERM) while it was simulating.

    A :class:`KeyboardInterrupt` (code that catches that keeps working) carrying what was
    simulated up to the stop: ``result`` (status ``'interrupted'``) and ``time`` [s].
    ``signal_number`` is the signal that stopped it (2 SIGINT, 15 SIGTERM)."""

    def __init__(self, message: str, *, time: float, result=None, signal_number: int = 2):
        super().__init__(message)
        self.time = time
        self.result = result
        self.signal_number = signal_number
