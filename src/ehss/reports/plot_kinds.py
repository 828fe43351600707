"""The plot kinds of :meth:`Result.plot <ehss.simulation.result.Result.plot>`, by name.

Each kind is a function ``f(result, *, path=None, **options)`` that draws one figure of a
Result and returns it (saved at ``path`` when given). The built-in kinds are the views of
:mod:`ehss.reports.plots`, named here and imported on first use, so that importing this
registry (or :mod:`ehss.simulation`) does not import matplotlib. :func:`register_plot_kind`
adds a kind (or replaces one); :meth:`Result.plot` looks the kind up here when it is called
(:func:`plot_kind`).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

from ehss.errors import ConfigError

__all__ = ["kinds", "plot_kind", "register_plot_kind"]

#: kind -> the function drawing it, or the (module, name) it is imported from on first use.
_KINDS: dict[str, Callable[..., Any] | tuple[str, str]] = {
    "overview": ("ehss.reports.plots", "plot_overview"),
    "tracking": ("ehss.reports.plots", "plot_tracking"),
    "error": ("ehss.reports.plots", "plot_error"),
    "tracking_and_error": ("ehss.reports.plots", "plot_tracking_and_error"),
    "estimates": ("ehss.reports.plots", "plot_estimates"),
}


def register_plot_kind(name: str, function: Callable[..., Any]) -> None:
    """Make ``result.plot(name, path=..., **options)`` call ``function(result, path=...,
    **options)``; a kind of the same name is replaced."""
    if not isinstance(name, str) or not name:
        raise ConfigError(f"a plot kind needs a name, got {name!r}", path="kind")
    if not callable(function):
        raise ConfigError(f"plot kind {name!r}: {function!r} is not callable", path="kind")
    _KINDS[name] = function


def kinds() -> tuple[str, ...]:
    """The names of the registered plot kinds."""
    return tuple(_KINDS)


def plot_kind(name: str) -> Callable[..., Any]:
    """The function drawing plot kind ``name``; a :class:`~ehss.errors.ConfigError` naming the
    registered kinds for any other name."""
    entry = _KINDS.get(name) if isinstance(name, str) else None
    if entry is None:
        raise ConfigError(
            f"unknown plot kind {name!r}; choose one of {', '.join(_KINDS)}", path="kind"
        )
    if isinstance(entry, tuple):
        module, attr = entry
        entry = getattr(importlib.import_module(module), attr)
        _KINDS[name] = entry
    return entry
