"""A scenario: everything that defines one closed-loop run, validated at construction, and its
packing into the flat arrays of the compiled kernel."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ehss.controllers import OCNCS, Controller
from ehss.core import layout as L
from ehss.core.config import from_dict, to_dict
from ehss.core.units import to_si_fields
from ehss.core.validate import choice, finite, positive
from ehss.errors import ParameterError
from ehss.observers import Observer
from ehss.observers.base import EST
from ehss.plant import Bench, Plant, Uncertainty
from ehss.signals import Signal, Sine, as_signal
from ehss.simulation.logtable import columns, sources


@dataclass(frozen=True)
class SimSettings:
    """Integration and logging settings.

    Parameters
    ----------
    duration : float
        Simulated time [s].
    dt : float
        Fixed RK4 step [s] (down to 1e-7 s).
    mode : {'continuous', 'sampled'}
        'continuous': the law at every RK4 stage (the paper's simulation study); 'sampled': the
        controller and observer at ``Ts`` with zero-order hold, the plant at ``dt``.
    Ts : float or None
        Control period [s] for mode 'sampled'; must be a whole multiple of dt.
    log_rate : float or None
        Logging rate [Hz]; ``None`` logs every step. The log always ends at ``duration``.
    t0 : float
        Start time [s].
    observer_discretisation : {'implicit', 'euler'}
        Sampled mode only: how the observer steps at T_s. 'implicit' (default) takes the ESMO
        (29) injections by backward Euler (stable at 1 ms with the experimental gains; see
        :func:`ehss.observers.esmo.esmo_discrete_step`); 'euler' is plain forward Euler,
        what a discrete-time integrator block computes, which chatters and can diverge with
        those gains. Other observers always step by forward Euler. Either way the law's
        Delta_hat_1 rate (``estimate_rate``) is the one the observer's step applies: the
        injection r_1 under forward Euler, the rate the semi-implicit step applied over the
        last period, (Delta_hat_1[k] - Delta_hat_1[k-1])/T_s, under 'implicit'.
    observer_substeps : int
        Sampled mode only: the observer steps N times at T_s/N within each control period, on
        the readings and the observer's Q_L of that sample (held over the period), its own
        discrete step or forward Euler alike (default 1: one step of T_s). N large gives the
        continuous-time observer (29) fed the same held samples, so N = 1 against N = 1000
        measures the observer's discretisation error at T_s
        (``benchmarks/bench_observer_substeps.py``). The controller states still step once.
    filter_discretisation : {'backward_euler', 'exact_ramp'}
        Sampled mode, derivative mode 'filter' only: how the command filters step at T_s.
        'backward_euler' (default) is stable for any omega_f T_s but lags by one extra period
        (an O(T_s) error: at T_s = dt = 1 us it moves the RMSE by up to 4 % against the
        continuous loop, tests/test_esmo_discrete.py); 'exact_ramp' is the exact solution of
        the filter over the period for the virtual control's ramp through the last two
        samples (:func:`ehss.simulation.kernel.command_filter_exact`), stable for any
        omega_f T_s and second order.
    method : {'rk4', 'radau'}
        The integrator. 'rk4' (default) is the fixed-step classical RK4 at ``dt`` (the
        paper's Simulink ode4 study); 'radau' the adaptive stiff integrator Radau IIA of order
        5 (:mod:`ehss.simulation.radau`) with error control at ``rtol``, ``atol``, which
        converges to the continuous-time ODE. With 'radau', ``dt`` only sets the grid of the
        log, of the post-step check and of ``duration``. In mode 'continuous' it integrates
        the closed loop, and the derivative mode 'numeric' and the measured-velocity feed
        (which need a fixed step) are refused; in mode 'sampled' it integrates the plant
        between the samples under the held command, the sampled controller and observer
        stepping at each sample exactly as with 'rk4' (the converged counterpart of a
        sampled run; every derivative mode and feed).
    rtol : float
        Relative tolerance of 'radau' (default 1e-8).
    atol : float or None
        Absolute tolerance of 'radau' for every state, in the state's SI unit; ``None``
        (default) uses rtol times a typical magnitude of each state's unit
        (:data:`ehss.simulation.radau.UNIT_SCALE`: 1e-2 m, 0.1 m/s, 1e6 Pa, 1 m/s^2, 1e9 Pa/s).
    max_steps : int
        The most steps 'radau' may take (the run stops with status 'diverged' beyond).
    """

    duration: float = 5.0
    dt: float = 1e-6
    mode: str = "continuous"
    Ts: float | None = None
    log_rate: float | None = 1000.0
    t0: float = 0.0
    observer_discretisation: str = "implicit"
    observer_substeps: int = 1
    filter_discretisation: str = "backward_euler"
    method: str = "rk4"
    rtol: float = 1e-8
    atol: float | None = None
    max_steps: int = 10_000_000

    def __post_init__(self):
        to_si_fields(self, {"duration": "s", "dt": "s", "Ts": "s", "log_rate": "Hz", "t0": "s"})
        positive("duration", self.duration, "s")
        positive("dt", self.dt, "s")
        choice("mode", self.mode, ("continuous", "sampled"))
        choice("observer_discretisation", self.observer_discretisation, ("implicit", "euler"))
        finite("t0", self.t0)
        choice("filter_discretisation", self.filter_discretisation,
               ("backward_euler", "exact_ramp"))
        n = self.observer_substeps
        if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= 1_000_000:
            raise ParameterError(f"observer_substeps must be an integer in [1, 1e6], got {n!r}",
                                 field="observer_substeps", value=n)
        if n > 1 and self.mode != "sampled":
            raise ParameterError(
                "observer_substeps sub-divides the control period T_s of mode 'sampled'; in mode "
                "'continuous' the observer is integrated with the plant at every step",
                field="observer_substeps", value=n)
        choice("method", self.method, ("rk4", "radau"))
        positive("rtol", self.rtol)
        if not 1e-14 <= self.rtol <= 0.1:
            raise ParameterError(f"rtol = {self.rtol!r} is outside [1e-14, 0.1]", field="rtol",
                                 value=self.rtol)
        if self.atol is not None:
            positive("atol", self.atol)
        if (not isinstance(self.max_steps, int) or isinstance(self.max_steps, bool)
                or self.max_steps < 1):
            raise ParameterError(f"max_steps must be a positive integer, got "
                                 f"{self.max_steps!r}", field="max_steps", value=self.max_steps)
        if self.log_rate is not None:
            positive("log_rate", self.log_rate, "Hz")
        if self.mode == "sampled":
            if self.Ts is None:
                raise ParameterError(
                    "mode 'sampled' needs Ts, the control period [s] (e.g. Ts = 1e-3)", field="Ts"
                )
            positive("Ts", self.Ts, "s")
            m = round(self.Ts / self.dt)
            if m < 1 or abs(m * self.dt - self.Ts) > 1e-9 * self.Ts:
                raise ParameterError(
                    f"Ts = {self.Ts!r} s is not a whole multiple of dt = {self.dt!r} s; "
                    f"choose dt = Ts/n, e.g. dt = {self.Ts / math.ceil(self.Ts / self.dt)!r}",
                    field="Ts", value=self.Ts,
                )
        elif self.Ts is not None:
            positive("Ts", self.Ts, "s")
        if self.steps > 2**62:
            raise ParameterError("duration/dt is too large", field="dt", value=self.dt)
        if self.steps < 1:
            raise ParameterError(
                f"duration = {self.duration!r} s is shorter than half a step dt = {self.dt!r} s: "
                "the run would take no step", field="duration", value=self.duration)
        end = abs(self.t0) + self.duration
        if math.ulp(end) > 1e-3 * self.dt:  # float64 time stamps could not resolve the step
            which = "duration" if self.duration >= abs(self.t0) else "t0"
            raise ParameterError(
                f"the run reaches t = {end:.6g} s (t0 = {self.t0!r} s, duration = "
                f"{self.duration!r} s), where float64 times are {math.ulp(end):.3g} s apart: "
                f"too coarse for dt = {self.dt!r} s; "
                + ("shorten the run" if which == "duration" else "start nearer t = 0"),
                field=which, value=getattr(self, which))

    @property
    def steps(self) -> int:
        return int(round(self.duration / self.dt))

    @property
    def steps_per_sample(self) -> int:
        return int(round(self.Ts / self.dt)) if self.mode == "sampled" else 1

    def adjustments(self) -> dict[str, tuple[float, float]]:
        """What the fixed step makes of the requested duration and log interval, where it
        differs: ``{name: (requested, simulated)}`` [s] (the run takes round(duration/dt)
        steps and logs every round(1/(log_rate dt)) steps). Stored in every result's stats."""
        out = {}
        d = self.steps * self.dt
        if abs(d - self.duration) > 1e-9 * self.duration:
            out["duration"] = (self.duration, d)
        if self.log_rate is not None:
            want = 1.0 / self.log_rate
            got = self.log_every * self.dt
            if abs(got - want) > 1e-9 * want:
                out["log_interval"] = (want, got)
        return out

    @property
    def log_every(self) -> int:
        if self.log_rate is None:
            return 1
        return max(1, int(round(1.0 / (self.log_rate * self.dt))))


@dataclass(frozen=True)
class InitialState:
    """Initial plant and observer state. ``x1 = None`` starts on the reference, x1(0) = y_d(0);
    the plant starts at rest (x2 = 0, x3 = 0) unless told otherwise; ``x_hat1 = None`` starts the
    observer at the initial position, the other estimates at zero.

    Parameters
    ----------
    x1 : float or None
        Initial position [m] (``None``: y_d(t0)).
    x2 : float
        Initial velocity [m/s].
    x3 : float
        Initial load pressure p_L [Pa].
    x_hat1 : float or None
        Observer's initial position estimate [m] (``None``: the initial position).
    x_hat2 : float
        Observer's initial velocity estimate [m/s].
    x_hat3 : float
        Observer's initial load-pressure estimate [Pa].
    Delta_hat1 : float
        Observer's initial estimate of Delta_1 [m/s^2].
    Delta_hat2 : float
        Observer's initial estimate of Delta_2 [Pa/s].
    """

    x1: float | None = None
    x2: float = 0.0
    x3: float = 0.0
    x_hat1: float | None = None
    x_hat2: float = 0.0
    x_hat3: float = 0.0
    Delta_hat1: float = 0.0
    Delta_hat2: float = 0.0

    def __post_init__(self):
        to_si_fields(self, {"x1": "m", "x2": "m/s", "x3": "Pa", "x_hat1": "m", "x_hat2": "m/s",
                            "x_hat3": "Pa", "Delta_hat1": "m/s^2", "Delta_hat2": "Pa/s"})
        for n in ("x1", "x_hat1"):
            if getattr(self, n) is not None:
                finite(n, getattr(self, n))
        for n in ("x2", "x3", "x_hat2", "x_hat3", "Delta_hat1", "Delta_hat2"):
            finite(n, getattr(self, n))


@dataclass(frozen=True)
class Scenario:
    """One closed-loop run: plant, uncertainties, reference, observer, controller, settings.

    Parameters
    ----------
    controller : Controller
        The control law and its gains (:mod:`ehss.controllers`, or a plug-in); in a file, a
        ``[controller]`` table whose ``type`` names the class.
    observer : Observer or None
        The observer (:mod:`ehss.observers`) or none; in a file, an ``[observer]`` table.
    plant : Plant
        The simulated actuator.
    uncertainty : Uncertainty
        The disturbances Delta_1, Delta_2, F_L, mu.
    reference : Signal
        The reference y_d [m]: smooth terms only (Assumption 1: Sine, Constant).
    sim : SimSettings
        Integration and logging.
    initial : InitialState
        Initial plant and observer states.
    bench : Bench or None
        The bench's sensors, converters and computation delay (sampled mode only).
    seed : int
        Seed of every random draw of the run (sensor noise, noise terms).
    name : str
        Free text naming the run (``ehss compare`` labels set it).
    """

    controller: Controller = field(default_factory=OCNCS)
    observer: Observer | None = None
    plant: Plant = field(default_factory=Plant)
    uncertainty: Uncertainty = field(default_factory=Uncertainty)
    reference: Signal = field(default_factory=lambda: Signal((Sine(0.01, 1.0),)))
    sim: SimSettings = field(default_factory=SimSettings)
    initial: InitialState = field(default_factory=InitialState)
    bench: Bench | None = None
    seed: int = 0
    name: str = ""

    def __post_init__(self):
        object.__setattr__(self, "reference", as_signal(self.reference, "m", "reference"))
        if not self.reference.smooth:
            raise ParameterError(
                "reference must be smooth with bounded derivatives up to third order "
                "(Assumption 1): use Sine/Constant terms, not Step, Ramp or Chirp",
                field="reference",
            )
        if not isinstance(self.controller, Controller):
            raise ParameterError("controller must be a Controller (BC, OCNCS, RABC, PID)",
                                 field="controller", value=self.controller)
        if self.observer is not None and not isinstance(self.observer, Observer):
            raise ParameterError("observer must be an Observer (ESMO, ESMOSign, ESO) or None",
                                 field="observer", value=self.observer)
        if self.observer is None:
            if self.controller.use_estimates:
                raise ParameterError(
                    f"{self.controller.type_name} has use_estimates=True but the scenario has no "
                    "observer: add one (e.g. observer=ESMO.paper_simulation()) or set "
                    "use_estimates=False",
                    field="observer",
                )
            if self.controller.feed == "observer":
                raise ParameterError(
                    "feed='observer' needs an observer; add one or use feed='true'/'measured'",
                    field="observer",
                )
        if self.sim.method == "radau":
            from ehss.simulation.radau import refusal

            why = refusal(self)
            if why is not None:
                raise ParameterError(why, field="sim.method", value="radau")
        if self.bench is not None and self.sim.mode != "sampled":
            raise ParameterError(
                "a bench signal chain samples at T_s: set sim.mode = 'sampled' and sim.Ts",
                field="bench",
            )
        if not isinstance(self.seed, int) or isinstance(self.seed, bool):
            raise ParameterError(f"seed must be an integer, got {self.seed!r}", field="seed")
        if not 0 <= self.seed < 2**64:  # what the noise streams take (ehss.plant.rng)
            raise ParameterError(f"seed must be in [0, 2**64), got {self.seed!r}; use a "
                                 "non-negative integer", field="seed", value=self.seed)

    # ------------------------------------------------------------------ display
    def _parts(self) -> list[tuple[str, str]]:
        """(part, compact text) rows: every part of the scenario, each showing only what
        differs from its defaults (a controller's and an observer's gains always)."""
        import dataclasses

        from ehss.metrics.display import compact_repr

        def gains(comp) -> list[str]:
            base = Controller if isinstance(comp, Controller) else Observer
            own = {f.name for f in dataclasses.fields(base)}
            return [f.name for f in dataclasses.fields(comp) if f.name not in own]

        rows = []
        if self.name:
            rows.append(("name", repr(self.name)))
        rows.append(("controller", compact_repr(self.controller,
                                                always=gains(self.controller))))
        rows.append(("observer", "None" if self.observer is None else
                     compact_repr(self.observer, always=gains(self.observer))))
        for part in ("plant", "uncertainty", "reference", "sim", "initial"):
            rows.append((part, compact_repr(getattr(self, part))))
        if self.bench is not None:
            rows.append(("bench", compact_repr(self.bench)))
        rows.append(("seed", str(self.seed)))
        return rows

    def __repr__(self) -> str:
        """One line per part, only the values that differ from the defaults (fits a
        screen); ``to_dict()`` has every field."""
        import textwrap

        lines = ["Scenario("]
        for part, text in self._parts():
            lines += textwrap.wrap(f"{part}={text},", width=96, initial_indent="    ",
                                   subsequent_indent="        ", break_long_words=False,
                                   break_on_hyphens=False)
        lines.append(")")
        return "\n".join(lines)

    def _repr_html_(self) -> str:
        """A compact HTML table for Jupyter, one row per part (see :meth:`__repr__`)."""
        from ehss.metrics.display import html_table

        return html_table(["part", "differs from the defaults"], self._parts(),
                          caption="Scenario")

    # ------------------------------------------------------------------ config round trip
    def to_dict(self) -> dict:
        return to_dict(self)

    @classmethod
    def from_dict(cls, data: dict, path: str = "scenario") -> Scenario:
        data = dict(data)
        for key in ("observer", "bench"):
            if data.get(key, 0) in (None, {}, "none"):
                data.pop(key, None)
        return from_dict(cls, data, path)

    # ------------------------------------------------------------------ packing
    def initial_state(self) -> np.ndarray:
        X = np.zeros(L.NX)
        yd0 = float(self.reference(self.sim.t0))
        ini = self.initial
        X[L.X_X1] = yd0 if ini.x1 is None else ini.x1
        X[L.X_X2] = ini.x2
        X[L.X_X3] = ini.x3
        est = EST.at
        X[est.x_hat1] = X[L.X_X1] if ini.x_hat1 is None else ini.x_hat1
        X[est.x_hat2] = ini.x_hat2
        X[est.x_hat3] = ini.x_hat3
        X[est.Delta_hat1] = ini.Delta_hat1
        X[est.Delta_hat2] = ini.Delta_hat2
        X[L.X_P1], X[L.X_P2] = self.plant.initial_pressures(X[L.X_X3])
        for comp in (self.controller, self.observer):
            if comp is None:
                continue
            values = comp.initial_states(self.plant)
            if values:
                for name, v in values.items():
                    X[comp.states[name]] = v
        return X

    def active_rows(self) -> int:
        """How many leading rows of X the loop integrates: the plant and observer rows, and
        every row a block of this scenario declares (the rest keep derivative zero); all of X
        when the plant has its extra rows (the two-chamber model or a spool), of which the
        rows from :meth:`live_front` to ``X_PLANT_EXTRA`` are then left out."""
        if self.plant.model == "two_chamber" or self.plant.spool is not None:
            return L.NX
        return self.live_front()

    def live_front(self) -> int:
        """The end of the leading rows of X the loop integrates (``I[I_LIVE_FRONT]``): the
        plant and observer rows and every row the controller and observer declare. With the
        plant's extra rows the loop integrates [0, live_front) and [X_PLANT_EXTRA,
        :meth:`active_rows`), not the unused component capacity between them."""
        from ehss.simulation.kernel import X_CTRL

        rows = list(self.controller.state_rows())
        if self.observer is not None:
            rows += list(self.observer.state_rows())
        return max([X_CTRL] + [r + 1 for r in rows])

    def live_rows(self) -> list[int]:
        """The rows of X the loop integrates, in order: [0, :meth:`live_front`) and, when the
        plant has them, its extra rows [X_PLANT_EXTRA, :meth:`active_rows`)."""
        front, nxa = self.live_front(), self.active_rows()
        return list(range(front)) + list(range(L.X_PLANT_EXTRA, max(nxa, L.X_PLANT_EXTRA)))

    def pack(self):
        """(P, I, S, X0): the parameter vector, switches, signal table and initial state."""
        P = np.zeros(L.NP)
        I = np.zeros(L.NI, dtype=np.int64)
        self.plant.pack(P, I)
        self.controller.pack(P, I)
        if self.observer is not None:
            self.observer.pack(P, I)
        sim = self.sim
        if self.bench is not None:
            self.bench.pack(P, I, self.seed, sim.dt, sim.Ts)
        P[L.P_DT] = sim.dt
        P[L.P_TS] = sim.Ts if sim.mode == "sampled" else sim.dt
        I[L.I_SAMPLED] = 1 if sim.mode == "sampled" else 0
        I[L.I_OBS_DISC] = 1 if sim.observer_discretisation == "implicit" else 0
        I[L.I_OBS_SUB] = sim.observer_substeps
        I[L.I_FILT_DISC] = 1 if sim.filter_discretisation == "exact_ramp" else 0
        I[L.I_M] = sim.steps_per_sample
        I[L.I_NSTEPS] = sim.steps
        I[L.I_LOG_EVERY] = sim.log_every
        I[L.I_NXA] = self.active_rows()
        I[L.I_LIVE_FRONT] = self.live_front()
        I[L.I_LOGMAP : L.I_LOGMAP + L.NLC] = -1
        srcs = sources(self.controller, self.observer, self.plant)
        for k, (_name, _unit, code) in enumerate(srcs):
            I[L.I_LOGMAP + k] = code
        rows = self.reference.rows(L.SIG_REF) + self.uncertainty.rows()
        S = np.asarray(rows, dtype=np.float64) if rows else np.zeros((0, L.SIG_COLS))
        return P, I, S, self.initial_state()

    def log_columns(self) -> list:
        """(name, unit, column) of the signals a run of this scenario logs."""
        return columns(self.controller, self.observer, self.plant)

    def replace(self, **changes) -> Scenario:
        import dataclasses

        return dataclasses.replace(self, **changes)
