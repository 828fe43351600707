"""Time signals: the reference y_d(t) and the uncertainty sources Delta_1(t), Delta_2(t), F_L(t),
mu(t).

A signal is a sum of terms (``Sine(2.0, 1.0) + Step(0.5, 1.0)``). Each term packs into rows of the
signal table the compiled kernel evaluates (:func:`eval_signals`), so the Python API and the
kernel share one definition. The reference needs derivatives up to third order (Assumption 1);
every term provides them analytically (a step's derivatives are zero away from its jump, so a
step is allowed for disturbances but rejected as a reference).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ehss import _layout as L
from ehss._jit import inline_law, law
from ehss._validate import finite, nonnegative, positive
from ehss.errors import ParameterError

TWO_PI = 2.0 * math.pi


@inline_law
def _term(row, t, out4):
    """Value and first three time derivatives of one term at time t."""
    kind = int(row[1])
    a = row[2]
    out4[0] = 0.0
    out4[1] = 0.0
    out4[2] = 0.0
    out4[3] = 0.0
    if kind == L.SK_CONST:
        out4[0] = a
    elif kind == L.SK_SINE:
        w = 2.0 * math.pi * row[3]
        ph = w * t + row[4]
        s = math.sin(ph)
        c = math.cos(ph)
        out4[0] = a * s
        out4[1] = a * w * c
        out4[2] = -a * w * w * s
        out4[3] = -a * w * w * w * c
    elif kind == L.SK_STEP:
        if t >= row[3]:
            out4[0] = a
    elif kind == L.SK_RAMP:
        if t >= row[3]:
            out4[0] = a * (t - row[3])
            out4[1] = a
    elif kind == L.SK_CHIRP:
        f0 = row[3]
        f1 = row[4]
        t0 = row[5]
        T = row[6]
        tau = t - t0
        if tau >= 0.0 and tau <= T:
            k = (f1 - f0) / T
            psi = 2.0 * math.pi * (f0 * tau + 0.5 * k * tau * tau)
            d1 = 2.0 * math.pi * (f0 + k * tau)
            d2 = 2.0 * math.pi * k
            s = math.sin(psi)
            c = math.cos(psi)
            out4[0] = a * s
            out4[1] = a * c * d1
            out4[2] = a * (-s * d1 * d1 + c * d2)
            out4[3] = a * (-c * d1 * d1 * d1 - 3.0 * s * d1 * d2)


@law
def eval_signals(S, t, sv, tmp):
    """Evaluate the signal table ``S`` at time ``t`` into the signal vector ``sv`` (layout SV_*);
    ``tmp`` is a scratch array of length 4 (no allocation in the hot loop).

    Sine rows that share frequency and phase with the previous sine row reuse its sin/cos (the
    paper's y_d, Delta_1 and Delta_2 are all 1 Hz sines), and only the reference needs the
    derivatives; both only skip repeated work, the values are identical.
    """
    for i in range(L.NSV):
        sv[i] = 0.0
    last_f = -1.0
    last_p = 0.0
    s = 0.0
    c = 0.0
    for r in range(S.shape[0]):
        kind = int(S[r, 1])
        if kind == L.SK_NONE:
            continue
        ch = int(S[r, 0])
        if kind == L.SK_SINE:
            a = S[r, 2]
            f = S[r, 3]
            if f != last_f or S[r, 4] != last_p:
                ph = 2.0 * math.pi * f * t + S[r, 4]
                s = math.sin(ph)
                c = math.cos(ph)
                last_f = f
                last_p = S[r, 4]
            if ch == L.SIG_REF:
                w = 2.0 * math.pi * f
                sv[L.SV_YD] += a * s
                sv[L.SV_DYD] += a * w * c
                sv[L.SV_DDYD] -= a * w * w * s
                sv[L.SV_DDDYD] -= a * w * w * w * c
            else:
                sv[ch] += a * s
            continue
        _term(S[r], t, tmp)
        if ch == L.SIG_REF:
            sv[L.SV_YD] += tmp[0]
            sv[L.SV_DYD] += tmp[1]
            sv[L.SV_DDYD] += tmp[2]
            sv[L.SV_DDDYD] += tmp[3]
        else:
            sv[ch] += tmp[0]


# ----------------------------------------------------------------------------- Python terms
class _Term:
    smooth = True  # has bounded derivatives up to third order everywhere

    def rows(self) -> list[list[float]]:  # pragma: no cover - abstract
        raise NotImplementedError

    def __add__(self, other) -> Signal:
        return Signal((self,)) + other

    def __radd__(self, other):
        if other == 0:
            return Signal((self,))
        return NotImplemented

    def __call__(self, t):
        return Signal((self,))(t)

    def table(self, channel: int = L.SIG_REF) -> np.ndarray:
        return Signal((self,)).table(channel)

    def derivatives(self, t) -> np.ndarray:
        return Signal((self,)).derivatives(t)

    def to_dict(self) -> dict:
        d = {"type": type(self).__name__}
        d.update(self.__dict__)
        return d


@dataclass(frozen=True)
class Constant(_Term):
    """A constant value."""

    value: float

    def __post_init__(self):
        object.__setattr__(self, "value", finite("Constant.value", self.value))

    def rows(self):
        return [[L.SK_CONST, self.value, 0, 0, 0, 0, 0]]


@dataclass(frozen=True)
class Sine(_Term):
    """amplitude * sin(2 pi frequency t + phase); frequency in Hz, phase in rad.

    The paper's study uses ``Sine(0.01, 1.0)`` as y_d [m], ``Sine(2.0, 1.0)`` as Delta_1 [m/s^2]
    and ``Sine(2e9, 1.0)`` as Delta_2 [Pa/s] (Sect. 4, with omega = 1 Hz).
    """

    amplitude: float
    frequency: float
    phase: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "amplitude", finite("Sine.amplitude", self.amplitude))
        object.__setattr__(self, "frequency", nonnegative("Sine.frequency", self.frequency, "Hz"))
        object.__setattr__(self, "phase", finite("Sine.phase", self.phase))

    def rows(self):
        return [[L.SK_SINE, self.amplitude, self.frequency, self.phase, 0, 0, 0]]


@dataclass(frozen=True)
class Step(_Term):
    """amplitude for t >= time, else 0."""

    amplitude: float
    time: float = 0.0
    smooth = False

    def __post_init__(self):
        object.__setattr__(self, "amplitude", finite("Step.amplitude", self.amplitude))
        object.__setattr__(self, "time", finite("Step.time", self.time))

    def rows(self):
        return [[L.SK_STEP, self.amplitude, self.time, 0, 0, 0, 0]]


@dataclass(frozen=True)
class Ramp(_Term):
    """slope * (t - start) for t >= start, else 0."""

    slope: float
    start: float = 0.0
    smooth = False

    def __post_init__(self):
        object.__setattr__(self, "slope", finite("Ramp.slope", self.slope))
        object.__setattr__(self, "start", finite("Ramp.start", self.start))

    def rows(self):
        return [[L.SK_RAMP, self.slope, self.start, 0, 0, 0, 0]]


@dataclass(frozen=True)
class Chirp(_Term):
    """Linear chirp amplitude * sin(2 pi (f0 tau + (f1 - f0) tau^2 / (2 T))), tau = t - start,
    active for 0 <= tau <= duration and zero outside."""

    amplitude: float
    f0: float
    f1: float
    duration: float
    start: float = 0.0
    smooth = False

    def __post_init__(self):
        object.__setattr__(self, "amplitude", finite("Chirp.amplitude", self.amplitude))
        object.__setattr__(self, "f0", nonnegative("Chirp.f0", self.f0, "Hz"))
        object.__setattr__(self, "f1", nonnegative("Chirp.f1", self.f1, "Hz"))
        object.__setattr__(self, "duration", positive("Chirp.duration", self.duration, "s"))
        object.__setattr__(self, "start", finite("Chirp.start", self.start))

    def rows(self):
        return [[L.SK_CHIRP, self.amplitude, self.f0, self.f1, self.start, self.duration, 0]]


@dataclass(frozen=True)
class BandLimitedNoise(_Term):
    """Seeded band-limited noise: a sum of ``components`` sines with frequencies evenly spread
    over (0, bandwidth] Hz and random phases drawn from ``seed``, scaled to the requested RMS.

    A random-phase multisine is smooth, evaluable at any RK4 stage time, exactly reproducible from
    its seed and strictly band-limited, which sampled white noise is not.
    """

    rms: float
    bandwidth: float
    seed: int = 0
    components: int = 64

    def __post_init__(self):
        object.__setattr__(self, "rms", nonnegative("BandLimitedNoise.rms", self.rms))
        object.__setattr__(
            self, "bandwidth", positive("BandLimitedNoise.bandwidth", self.bandwidth, "Hz")
        )
        if int(self.components) < 1:
            raise ParameterError(
                "BandLimitedNoise.components must be >= 1", field="components",
                value=self.components,
            )
        object.__setattr__(self, "components", int(self.components))
        object.__setattr__(self, "seed", int(self.seed))

    def rows(self):
        rng = np.random.default_rng(self.seed)
        n = self.components
        freqs = self.bandwidth * np.arange(1, n + 1) / n
        phases = rng.uniform(0.0, TWO_PI, n)
        amp = self.rms * math.sqrt(2.0 / n)  # each sine has RMS amp/sqrt(2)
        return [[L.SK_SINE, amp, f, p, 0, 0, 0] for f, p in zip(freqs, phases, strict=True)]


_TERM_TYPES = {c.__name__: c for c in (Constant, Sine, Step, Ramp, Chirp, BandLimitedNoise)}


@dataclass(frozen=True)
class Signal:
    """A sum of terms. ``Signal(())`` is identically zero."""

    terms: tuple = ()

    def __add__(self, other) -> Signal:
        if isinstance(other, _Term):
            return Signal(self.terms + (other,))
        if isinstance(other, Signal):
            return Signal(self.terms + other.terms)
        if other == 0:
            return self
        return NotImplemented

    __radd__ = __add__

    @property
    def smooth(self) -> bool:
        return all(t.smooth for t in self.terms)

    def rows(self, channel: int) -> list[list[float]]:
        return [[channel, *r] for term in self.terms for r in term.rows()]

    def table(self, channel: int = L.SIG_REF) -> np.ndarray:
        rows = self.rows(channel)
        if not rows:
            return np.zeros((0, L.SIG_COLS))
        return np.asarray(rows, dtype=np.float64)

    def __call__(self, t):
        """Value at time(s) t (evaluated by the same compiled code as the kernel)."""
        return self.derivatives(t)[0]

    def derivatives(self, t) -> np.ndarray:
        """Array (4, len(t)) of the value and its first three derivatives."""
        tab = self.table(L.SIG_REF)
        ts = np.atleast_1d(np.asarray(t, dtype=float))
        out = np.zeros((4, ts.size))
        sv = np.zeros(L.NSV)
        tmp = np.zeros(4)
        for i, ti in enumerate(ts):
            eval_signals(tab, ti, sv, tmp)
            out[:, i] = sv[L.SV_YD : L.SV_DDDYD + 1]
        if np.ndim(t) == 0:
            return out[:, 0]
        return out

    def to_list(self) -> list[dict]:
        return [t.to_dict() for t in self.terms]

    @classmethod
    def from_list(cls, items) -> Signal:
        terms = []
        for i, d in enumerate(items):
            d = dict(d)
            typ = d.pop("type", None)
            if typ not in _TERM_TYPES:
                raise ParameterError(
                    f"signal term {i}: unknown type {typ!r}; use one of {sorted(_TERM_TYPES)}",
                    field="type", value=typ,
                )
            try:
                terms.append(_TERM_TYPES[typ](**d))
            except TypeError as exc:
                raise ParameterError(f"signal term {i} ({typ}): {exc}", field=typ) from None
        return cls(tuple(terms))


def as_signal(x) -> Signal:
    """Accept a Signal, a term, a list of term tables, one term table, a number (constant) or
    None (zero)."""
    if x is None:
        return Signal(())
    if isinstance(x, Signal):
        return x
    if isinstance(x, _Term):
        return Signal((x,))
    if isinstance(x, int | float):
        return Signal((Constant(float(x)),)) if x != 0 else Signal(())
    if isinstance(x, list | tuple):
        return Signal.from_list(x)
    if isinstance(x, dict):  # one term written as a table: {type = "Sine", ...}
        return Signal.from_list([x])
    raise ParameterError(f"cannot interpret {x!r} as a time signal", value=x)
