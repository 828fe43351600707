"""The one decorator every compiled law uses.

Laws are compiled with numba's ``njit(cache=True)`` and without its reference-counting runtime
(``_nrt=False``): they never allocate, and the closed-loop kernel calls them at every RK4 stage
with a dozen array arguments, where the atomic reference counts numba would otherwise emit cost
about ten times the arithmetic (measured: 334 ns against 16 ns per closed-loop evaluation).
Compiled code is cached on disk, so a second process does not compile again.
"""

from numba import njit

law = njit(cache=True, _nrt=False)
"""Decorator for a compiled, non-allocating law."""

inline_law = njit(cache=True, _nrt=False, inline="always")
"""Decorator for a tiny helper that is inlined into its callers at numba IR level."""
