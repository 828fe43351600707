"""Time signals: the reference y_d(t) and the uncertainty sources Delta_1(t), Delta_2(t), F_L(t),
mu(t).

A signal is a sum of terms (``Sine(2.0, 1.0) + Step(0.5, 1.0)``). Each term packs into rows of the
signal table the compiled kernel evaluates (:func:`eval_signals`), so the Python API and the
kernel share one definition. The reference needs derivatives up to third order (Assumption 1);
every term provides them analytically (a step's derivatives are zero away from its jump, so a
step is allowed for disturbances but rejected as a reference).

Every field of a term takes a number in SI or a string with any compatible unit, read by the one
unit layer of TOML files and the Python API (:mod:`ehss.core.units`): times, frequencies and
phases have their own units (:data:`TERM_UNITS`); a term's level (``value``, ``amplitude``,
``rms``, and ``slope`` per second: :data:`LEVEL_FIELDS`) is in the unit of the channel it is
placed on (:data:`CHANNEL_UNITS`), so a quantity string there is converted, its dimension
checked against the channel's, when the term is placed: ``Scenario(reference=Sine("2 mm",
"0.5 Hz"))`` holds ``Sine(0.002, 0.5)``, ``Uncertainty(load_force=Step("2 kN", "50 ms"))``
``Step(2000.0, 0.05)``, and ``Uncertainty(delta2=Sine("2 mm", 1))`` is refused in one line
naming ``delta2[0].amplitude``. (Until then such a term keeps its string; :meth:`Signal.to_si`
converts one by hand.)
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ehss.core.jit import inline_law, law
from ehss.core.slots import codes
from ehss.core.validate import finite, nonnegative, positive
from ehss.errors import ParameterError

TWO_PI = 2.0 * math.pi

#: SI unit of each signal term field whose unit is the same on every channel.
TERM_UNITS: dict[str, str] = {"frequency": "Hz", "f0": "Hz", "f1": "Hz", "bandwidth": "Hz",
                              "phase": "rad", "time": "s", "start": "s", "duration": "s"}
#: The term fields in the unit of the channel the term is on (``slope``: that unit per second).
LEVEL_FIELDS: tuple[str, ...] = ("value", "amplitude", "rms", "slope")
#: SI unit of each channel's signal: the reference y_d and the uncertainties of (5).
CHANNEL_UNITS: dict[str, str] = {"reference": "m", "delta1": "m/s^2", "delta2": "Pa/s",
                                 "load_force": "N", "mu": "m/s^2"}


def field_unit(channel_unit: str, key: str) -> str | None:
    """The SI unit of term field ``key`` on a channel in ``channel_unit`` (None: the field
    has no unit, e.g. a seed).

    >>> field_unit("N", "slope"), field_unit("N", "start")
    ('(N)/s', 's')
    """
    if key in TERM_UNITS:
        return TERM_UNITS[key]
    if key in LEVEL_FIELDS:
        return f"({channel_unit})/s" if key == "slope" else channel_unit
    return None


def _level(name: str, value, check=finite):
    """A level field (:data:`LEVEL_FIELDS`): a number, checked by ``check``; or a quantity
    string, read and its number checked now, kept as given until the term is placed on a
    channel (:meth:`Term.to_si`), whose unit it then takes."""
    if isinstance(value, str):
        from ehss.core.units import parse

        check(name, parse(value, name)[0])
        return value
    return check(name, value)

# ----------------------------------------------------------------------------- the signal table
# Each row of the signal table S is one term added to a channel, its columns named by
# :data:`COL`: [channel, kind, a, b, c, d, e, f] (what a, ..., f mean depends on the kind)
CHANNEL = codes("channel", ("delta1", "delta2", "load_force", "mu", "reference"))
SIG_DELTA1, SIG_DELTA2, SIG_FL, SIG_MU, SIG_REF = CHANNEL
N_CHANNELS = len(CHANNEL)
SK_NONE, SK_CONST, SK_SINE, SK_STEP, SK_CHIRP, SK_RAMP = codes(
    "signal_kind", ("none", "const", "sine", "step", "chirp", "ramp"))
#: the columns of a signal-table row
COL = codes("signal_column", ("channel", "kind", "a", "b", "c", "d", "e", "f"))
SIG_COLS = len(COL)
#: the evaluated signal vector: the value of each channel, then the reference's derivatives
SV = codes("sv", ("delta1", "delta2", "load_force", "mu", "yd", "dyd", "ddyd", "dddyd"))
SV_DELTA1, SV_DELTA2, SV_FL, SV_MU, SV_YD, SV_DYD, SV_DDYD, SV_DDDYD = SV
NSV = len(SV)


# fdlibm/musl kernel coefficients of sin and cos on [-pi/4, pi/4] (errors below 1 ulp there)
_S1 = -1.66666666666666324348e-01
_S2 = 8.33333333332248946124e-03
_S3 = -1.98412698298579493134e-04
_S4 = 2.75573137070700676789e-06
_S5 = -2.50507602534068634195e-08
_S6 = 1.58969099521155010221e-10
_C1 = 4.16666666666666019037e-02
_C2 = -1.38888888888741095749e-03
_C3 = 2.48015872894767294178e-05
_C4 = -2.75573143513906633035e-07
_C5 = 2.08757232129817482790e-09
_C6 = -1.13596475577881948265e-11
_TWO_PI_HI = 2.0 * math.pi
_TWO_PI_LO = 2.4492935982947064e-16  # 2 pi - _TWO_PI_HI
_INV_TWO_PI = 1.0 / (2.0 * math.pi)
_ROUND = 6755399441055744.0  # 1.5 * 2**52: (x + _ROUND) - _ROUND is x rounded to an integer


@inline_law
def sincos_cycles(u):
    """(sin(2 pi u), cos(2 pi u)) in straight-line arithmetic, for |u| < 2**51.

    The phase is reduced in cycles, exactly: r = u - round(u) in [-1/2, 1/2], then the nearest
    quarter turn q = round(4 r) and d = r - q/4 in [-1/8, 1/8] (Sterbenz: no rounding), so the
    only rounding before the fdlibm kernels is y = 2 pi d on [-pi/4, pi/4]; the quadrant only
    swaps and negates sin and cos. No branch and no library call, so a loop of it over many
    scenarios vectorises (numba's libm ``sin`` does not, and the SVML vector library is not in
    llvmlite's wheels); every kernel evaluates its signals with this one function, so a scenario
    gives the same bits alone and in a batch. Error: within 2 ulp of the exact sin(2 pi u),
    cos(2 pi u) of the double u, including near the zeros (``tests/test_sincos.py``, against an
    80-bit long-double reference), and reducing in cycles keeps long runs as accurate as t = 0.
    """
    r = u - ((u + _ROUND) - _ROUND)  # in [-1/2, 1/2], exact
    q = (4.0 * r + _ROUND) - _ROUND  # nearest quarter turn, in {-2, ..., 2}
    d = r - 0.25 * q  # in [-1/8, 1/8], exact
    y = d * _TWO_PI_HI + d * _TWO_PI_LO
    z = y * y
    w = z * z
    rs = _S2 + z * (_S3 + z * _S4) + z * w * (_S5 + z * _S6)
    s = y + z * y * (_S1 + z * rs)
    rc = z * (_C1 + z * (_C2 + z * _C3)) + w * w * (_C4 + z * (_C5 + z * _C6))
    hz = 0.5 * z
    w1 = 1.0 - hz
    c = w1 + (((1.0 - w1) - hz) + z * rc)
    n = int(q) & 3
    odd = (n & 1) == 1
    sgn = 1.0 - float(n & 2)  # +1 in quadrants 0, 1; -1 in 2, 3
    sn = c if odd else s
    cn = -s if odd else c
    return sgn * sn, sgn * cn


@inline_law
def sine_cycles(f, phase, t):
    """The phase of a sine row, in cycles: f t + phase / (2 pi)."""
    return f * t + phase * _INV_TWO_PI


@inline_law
def sine_values(a, f, s, c):
    """Value and first three time derivatives of a sin(2 pi f t + phase), given its sin s and
    cos c."""
    w = 2.0 * math.pi * f
    return a * s, a * w * c, -a * w * w * s, -a * w * w * w * c


@inline_law
def other_term_values(kind, a, c3, c4, c5, c6, t):
    """Value and first three time derivatives of a signal term that is not a sine (kind,
    amplitude ``a`` and the kind's columns c3..c6 of its table row) at time t. Kept apart from
    the sine so that each compiled signal evaluation holds one sincos per kind, not two."""
    if kind == SK_CONST:
        return a, 0.0, 0.0, 0.0
    if kind == SK_STEP:  # a for t >= c3
        return (a if t >= c3 else 0.0), 0.0, 0.0, 0.0
    if kind == SK_RAMP:  # a (t - c3) for t >= c3
        on = t >= c3
        return (a * (t - c3) if on else 0.0), (a if on else 0.0), 0.0, 0.0
    if kind == SK_CHIRP:  # f0 = c3, f1 = c4, start = c5, duration = c6
        tau = t - c5
        if tau >= 0.0 and tau <= c6:
            k = (c4 - c3) / c6
            s, c = sincos_cycles(c3 * tau + 0.5 * k * tau * tau)
            d1 = 2.0 * math.pi * (c3 + k * tau)
            d2 = 2.0 * math.pi * k
            return (a * s, a * c * d1, a * (-s * d1 * d1 + c * d2),
                    a * (-c * d1 * d1 * d1 - 3.0 * s * d1 * d2))
    return 0.0, 0.0, 0.0, 0.0


@inline_law
def add_term(sv, ch, v, d1, d2, d3):
    """Add one term's value to its channel of the signal vector, and for the reference its
    derivatives too."""
    if ch == SIG_REF:
        sv[SV_YD] += v
        sv[SV_DYD] += d1
        sv[SV_DDYD] += d2
        sv[SV_DDDYD] += d3
    else:
        sv[ch] += v


@law
def eval_signals(S, t, sv, tmp):
    """Evaluate the signal table ``S`` at time ``t`` into the signal vector ``sv`` (layout SV_*).

    Row by row, in order, each term adds its value to its channel (and, for the reference, its
    derivatives to SV_DYD..SV_DDDYD). A sine row with the frequency and phase of the sine row
    before it reuses that row's sin and cos (the paper's y_d, Delta_1 and Delta_2 are all 1 Hz
    sines): the same values, computed once. ``tmp`` is unused (kept for the callers'
    signature). The batch kernel of :mod:`ehss.simulation.lanes` evaluates the same functions
    in the same order, across scenarios.
    """
    for i in range(NSV):
        sv[i] = 0.0
    last_f = -1.0
    last_p = 0.0
    s = 0.0
    c = 0.0
    for r in range(S.shape[0]):
        kind = int(S[r, COL.kind])
        if kind == SK_NONE:
            continue
        if kind == SK_SINE:
            f = S[r, COL.b]
            if f != last_f or S[r, COL.c] != last_p:
                s, c = sincos_cycles(sine_cycles(f, S[r, COL.c], t))
                last_f = f
                last_p = S[r, COL.c]
            v, d1, d2, d3 = sine_values(S[r, COL.a], f, s, c)
        else:
            v, d1, d2, d3 = other_term_values(kind, S[r, COL.a], S[r, COL.b], S[r, COL.c],
                                              S[r, COL.d], S[r, COL.e], t)
        add_term(sv, int(S[r, COL.channel]), v, d1, d2, d3)


@law
def eval_signals_pair(S, ta, tb, sva, svb):
    """:func:`eval_signals` at two times in one pass over the table (``sva`` at ta, ``svb`` at
    tb): the same values, in the same order of accumulation, for half the table walking (the
    RK4 step needs t + dt/2 and t + dt)."""
    for i in range(NSV):
        sva[i] = 0.0
        svb[i] = 0.0
    last_f = -1.0
    last_p = 0.0
    sa = 0.0
    ca = 0.0
    sb = 0.0
    cb = 0.0
    for r in range(S.shape[0]):
        kind = int(S[r, COL.kind])
        if kind == SK_NONE:
            continue
        a = S[r, COL.a]
        if kind == SK_SINE:
            f = S[r, COL.b]
            if f != last_f or S[r, COL.c] != last_p:
                sa, ca = sincos_cycles(sine_cycles(f, S[r, COL.c], ta))
                sb, cb = sincos_cycles(sine_cycles(f, S[r, COL.c], tb))
                last_f = f
                last_p = S[r, COL.c]
            va, da1, da2, da3 = sine_values(a, f, sa, ca)
            vb, db1, db2, db3 = sine_values(a, f, sb, cb)
        else:
            b, c, d, e = S[r, COL.b], S[r, COL.c], S[r, COL.d], S[r, COL.e]
            va, da1, da2, da3 = other_term_values(kind, a, b, c, d, e, ta)
            vb, db1, db2, db3 = other_term_values(kind, a, b, c, d, e, tb)
        ch = int(S[r, COL.channel])
        add_term(sva, ch, va, da1, da2, da3)
        add_term(svb, ch, vb, db1, db2, db3)


# ----------------------------------------------------------------------------- Python terms
class Term:
    """What every term of a :class:`Signal` shares (:class:`Constant`, :class:`Sine`,
    :class:`Step`, :class:`Ramp`, :class:`Chirp`, :class:`BandLimitedNoise`): a term is a
    one-term signal (it adds, evaluates and tabulates as one)."""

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

    def table(self, channel: int = SIG_REF) -> np.ndarray:
        return Signal((self,)).table(channel)

    def derivatives(self, t) -> np.ndarray:
        return Signal((self,)).derivatives(t)

    def to_dict(self) -> dict:
        d = {"type": type(self).__name__}
        d.update(self.__dict__)
        return d

    def to_si(self, unit: str, where: str = "signal") -> Term:
        """This term with its level fields (:data:`LEVEL_FIELDS`) given as quantity strings
        converted to SI for a channel in ``unit``, their dimension checked; ``where`` names
        the term in a refusal (``'reference[0]'``: ``reference[0].amplitude: '2 N' is a
        force, but amplitude is a length [m]; ...``)."""
        from ehss.core.units import convert

        changes = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name in LEVEL_FIELDS and isinstance(v, str):
                changes[f.name] = convert(v, field_unit(unit, f.name), f"{where}.{f.name}")
        return dataclasses.replace(self, **changes) if changes else self

    def _unplaced(self) -> str | None:
        """The first level field still a quantity string (None: all SI numbers)."""
        for name in LEVEL_FIELDS:
            v = getattr(self, name, None)
            if isinstance(v, str):
                return name
        return None


@dataclass(frozen=True)
class Constant(Term):
    """A constant value.

    Parameters
    ----------
    value : float
        The value, in the channel's unit (y_d [m], Delta_1 [m/s^2], Delta_2 [Pa/s], F_L [N],
        mu [m/s^2]).
    """

    value: float

    def __post_init__(self):
        object.__setattr__(self, "value", _level("Constant.value", self.value))

    def rows(self):
        return [[SK_CONST, self.value, 0, 0, 0, 0, 0]]


@dataclass(frozen=True)
class Sine(Term):
    """amplitude * sin(2 pi frequency t + phase); frequency in Hz, phase in rad.

    The paper's study uses ``Sine(0.01, 1.0)`` as y_d [m], ``Sine(2.0, 1.0)`` as Delta_1 [m/s^2]
    and ``Sine(2e9, 1.0)`` as Delta_2 [Pa/s] (Sect. 4, with omega = 1 Hz).

    Parameters
    ----------
    amplitude : float
        Amplitude, in the channel's unit (y_d [m], Delta_1 [m/s^2], ...).
    frequency : float
        Frequency [Hz], >= 0.
    phase : float
        Phase [rad] at t = 0.
    """

    amplitude: float
    frequency: float
    phase: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "amplitude", _level("Sine.amplitude", self.amplitude))
        object.__setattr__(self, "frequency", nonnegative("Sine.frequency", self.frequency, "Hz"))
        object.__setattr__(self, "phase", finite("Sine.phase", self.phase, "rad"))

    def rows(self):
        return [[SK_SINE, self.amplitude, self.frequency, self.phase, 0, 0, 0]]


@dataclass(frozen=True)
class Step(Term):
    """amplitude for t >= time, else 0 (a disturbance only: a reference must be smooth).

    Parameters
    ----------
    amplitude : float
        Height of the step, in the channel's unit (F_L [N], Delta_1 [m/s^2], ...).
    time : float
        When the step happens [s].
    """

    amplitude: float
    time: float = 0.0
    smooth = False

    def __post_init__(self):
        object.__setattr__(self, "amplitude", _level("Step.amplitude", self.amplitude))
        object.__setattr__(self, "time", finite("Step.time", self.time, "s"))

    def rows(self):
        return [[SK_STEP, self.amplitude, self.time, 0, 0, 0, 0]]


@dataclass(frozen=True)
class Ramp(Term):
    """slope * (t - start) for t >= start, else 0 (a disturbance only).

    Parameters
    ----------
    slope : float
        Rate, in the channel's unit per second.
    start : float
        When the ramp starts [s].
    """

    slope: float
    start: float = 0.0
    smooth = False

    def __post_init__(self):
        object.__setattr__(self, "slope", _level("Ramp.slope", self.slope))
        object.__setattr__(self, "start", finite("Ramp.start", self.start, "s"))

    def rows(self):
        return [[SK_RAMP, self.slope, self.start, 0, 0, 0, 0]]


@dataclass(frozen=True)
class Chirp(Term):
    """Linear chirp amplitude * sin(2 pi (f0 tau + (f1 - f0) tau^2 / (2 T))), tau = t - start,
    active for 0 <= tau <= duration and zero outside (a disturbance only).

    Parameters
    ----------
    amplitude : float
        Amplitude, in the channel's unit.
    f0 : float
        Frequency at the start [Hz], >= 0.
    f1 : float
        Frequency at the end [Hz], >= 0.
    duration : float
        Length of the sweep T [s], > 0.
    start : float
        When the sweep starts [s].
    """

    amplitude: float
    f0: float
    f1: float
    duration: float
    start: float = 0.0
    smooth = False

    def __post_init__(self):
        object.__setattr__(self, "amplitude", _level("Chirp.amplitude", self.amplitude))
        object.__setattr__(self, "f0", nonnegative("Chirp.f0", self.f0, "Hz"))
        object.__setattr__(self, "f1", nonnegative("Chirp.f1", self.f1, "Hz"))
        object.__setattr__(self, "duration", positive("Chirp.duration", self.duration, "s"))
        object.__setattr__(self, "start", finite("Chirp.start", self.start, "s"))

    def rows(self):
        return [[SK_CHIRP, self.amplitude, self.f0, self.f1, self.start, self.duration, 0]]


@dataclass(frozen=True)
class BandLimitedNoise(Term):
    """Seeded band-limited noise: a sum of ``components`` sines with frequencies evenly spread
    over (0, bandwidth] Hz and random phases drawn from ``seed``, scaled to the requested RMS.

    A random-phase multisine is smooth, evaluable at any RK4 stage time, exactly reproducible from
    its seed and strictly band-limited, which sampled white noise is not.

    Parameters
    ----------
    rms : float
        Root-mean-square value, in the channel's unit, >= 0.
    bandwidth : float
        Highest frequency [Hz], > 0.
    seed : int
        Seed of the random phases.
    components : int
        Number of sines, >= 1.
    """

    rms: float
    bandwidth: float
    seed: int = 0
    components: int = 64

    def __post_init__(self):
        object.__setattr__(self, "rms", _level("BandLimitedNoise.rms", self.rms, nonnegative))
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
        return [[SK_SINE, amp, f, p, 0, 0, 0] for f, p in zip(freqs, phases, strict=True)]


_TERM_TYPES = {c.__name__: c for c in (Constant, Sine, Step, Ramp, Chirp, BandLimitedNoise)}


@dataclass(frozen=True)
class Signal:
    """A sum of terms. ``Signal(())`` is identically zero."""

    terms: tuple = ()

    def __add__(self, other) -> Signal:
        if isinstance(other, Term):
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
        for term in self.terms:
            name = term._unplaced()
            if name is not None:
                raise ParameterError(
                    f"{type(term).__name__}.{name} = {getattr(term, name)!r}: a level with a "
                    "unit takes the unit of the channel the signal is placed on; place it "
                    "(Scenario(reference=...), Uncertainty(delta1=...)) or convert it first "
                    "(signal.to_si('m'))", field=name, value=getattr(term, name))
        return [[channel, *r] for term in self.terms for r in term.rows()]

    def to_si(self, unit: str, where: str = "signal") -> Signal:
        """This signal for a channel in SI ``unit``: each term's level fields given with a
        unit converted (:meth:`Term.to_si`; term ``i`` is named ``f"{where}[{i}]"``)."""
        return Signal(tuple(t.to_si(unit, f"{where}[{i}]") for i, t in enumerate(self.terms)))

    def table(self, channel: int = SIG_REF) -> np.ndarray:
        rows = self.rows(channel)
        if not rows:
            return np.zeros((0, SIG_COLS))
        return np.asarray(rows, dtype=np.float64)

    def __call__(self, t):
        """Value at time(s) t (evaluated by the same compiled code as the kernel)."""
        return self.derivatives(t)[0]

    def derivatives(self, t) -> np.ndarray:
        """Array (4, len(t)) of the value and its first three derivatives."""
        tab = self.table(SIG_REF)
        ts = np.atleast_1d(np.asarray(t, dtype=float))
        out = np.zeros((4, ts.size))
        sv = np.zeros(NSV)
        tmp = np.zeros(4)
        for i, ti in enumerate(ts):
            eval_signals(tab, ti, sv, tmp)
            out[:, i] = sv[SV_YD : SV_DDDYD + 1]
        if np.ndim(t) == 0:
            return out[:, 0]
        return out

    def to_list(self) -> list[dict]:
        return [t.to_dict() for t in self.terms]

    @classmethod
    def from_list(cls, items) -> Signal:
        terms = []
        for i, d in enumerate(items):
            if isinstance(d, Term):
                terms.append(d)
                continue
            if not isinstance(d, dict):
                raise ParameterError(
                    f"signal term {i}: expected a table such as {{type = \"Sine\", ...}}, got "
                    f"{d!r}", field="type", value=d)
            d = dict(d)
            typ = d.pop("type", None)
            if not isinstance(typ, str) or typ not in _TERM_TYPES:
                raise ParameterError(
                    f"signal term {i}: unknown type {typ!r}; use one of {sorted(_TERM_TYPES)}",
                    field="type", value=typ,
                )
            try:
                terms.append(_TERM_TYPES[typ](**d))
            except TypeError as exc:
                raise ParameterError(f"signal term {i} ({typ}): {exc}", field=typ) from None
        return cls(tuple(terms))


def as_signal(x, unit: str | None = None, where: str = "signal") -> Signal:
    """Accept a Signal, a term, a list of term tables, one term table, a number or a quantity
    string (a constant) or None (zero). With ``unit`` (the SI unit of the channel it goes to),
    every level given as a quantity string is converted to it (:meth:`Signal.to_si`; ``where``
    names the signal in a refusal)."""
    if x is None:
        return Signal(())
    if isinstance(x, Signal):
        sig = x
    elif isinstance(x, Term):
        sig = Signal((x,))
    elif isinstance(x, int | float) and not isinstance(x, bool):
        return Signal((Constant(float(x)),)) if x != 0 else Signal(())
    elif isinstance(x, str):
        sig = Signal((Constant(x),))
    elif isinstance(x, list | tuple):
        sig = Signal.from_list(x)
    elif isinstance(x, dict):  # one term written as a table: {type = "Sine", ...}
        sig = Signal.from_list([x])
    else:
        raise ParameterError(f"cannot interpret {x!r} as a time signal", value=x)
    return sig.to_si(unit, where) if unit is not None else sig
