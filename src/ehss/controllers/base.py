"""What every controller shares: the options of the base class, the slots of the controller
interface, and the registry that gives each law its dispatch code.

A controller is a frozen dataclass (its gains and options, validated) plus a compiled law of
one record (see :mod:`ehss.plugins` for writing one)::

    law(c: Context) -> Q_L [m^3/s]

:class:`Context` holds what the loop gives every law: ``c.x`` the signals (x1, x2, x3) its
``feed`` option selects; ``c.est`` the observer's estimates Delta_hat_1, Delta_hat_2 and the
rate of Delta_hat_1 (zero unless ``use_estimates``); ``c.ref`` the signal vector (reference y_d
and its derivatives at ``ehss.plugins.REF``); the joint state ``c.X`` and its derivative
``c.dX`` (the law writes the derivatives of its own states); the parameters ``c.P`` and
switches ``c.I``; the memory of the last control instant ``c.mem`` with the time ``c.h`` since
then and whether it is ``c.valid``; and ``c.aux``, into which it writes its terms. Each reads
its slots by name: ``c.P[GAINS.k1]``, ``c.X[STATES.theta_hat2]``, ``c.aux[TERMS.z2]``.

The options every controller shares are the parameters of :class:`Controller`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple

from ehss.constraint import checked_bound
from ehss.core.slots import Block, Component, Registry, Slot, codes, declare
from ehss.core.units import to_si_fields
from ehss.core.validate import choice, positive
from ehss.errors import ParameterError

#: The virtual-control derivative modes (:mod:`ehss.controllers.backstepping`).
DERIV = codes("derivative", ("analytic", "numeric", "filter", "simulink"))
FEED = codes("feed", ("true", "observer", "measured"))
DERIVATIVES = DERIV._asdict()
FEEDS = FEED._asdict()
SIGNS = {"corrected": 0, "paper": 1}
NUMERIC_STARTS = {"analytic": 0, "zero": 1}

#: Parameters every controller has.
COMMON_P = declare("P", "controller.common", "controller", (
    Slot("count_bound", "m", "the bound |z1| < k_b violations are counted against (every "
         "controller; a barrier law in 'raise' mode stops there)"),
    Slot("filter_omega", "rad/s", "command-filter natural frequency omega_f (mode 'filter')"),
    Slot("filter_zeta", "-", "command-filter damping zeta_f (mode 'filter')"),
    Slot("velocity_tau", "s", "time constant of the measured-velocity low-pass (0: raw "
         "difference)"),
))
#: Switches every controller has.
COMMON_I = declare("I", "controller.common", "controller", (
    Slot("kind", "", "dispatch code of the controller (its registration order)"),
    Slot("derivative", "", "virtual-control derivative mode (DERIV)"),
    Slot("feed", "", "which signals the controller is fed (FEED)"),
    Slot("use_estimates", "", "1: the law compensates with Delta_hat from the observer"),
    Slot("signs", "", "0: corrected signs; 1: the paper's printed signs"),
    Slot("barrier", "", "1: a barrier (BLF) law: |z1| < k_b is enforced"),
    Slot("estimate_rate", "", "1: analytic alpha_2-dot includes d(Delta_hat_1)/dt"),
    Slot("on_violation", "", "0: stop at |z1| >= k_b (barrier laws); 1: record and continue"),
    Slot("numeric_start", "", "mode 'numeric' at the first instant: 0 analytic alpha-dot, "
         "1 zero"),
))
#: Terms every controller writes (zero where a law has no such term); logged unless marked.
TERMS = declare("A", "controller.common", "controller", (
    Slot("z1", "m", "z_1 = x_1 - y_d of the fed position (the logged z1 uses the true x_1)"),
    Slot("z2", "m/s", "z_2 = x_2 - alpha_1", logged=True),
    Slot("z3", "Pa", "z_3 = x_3 - alpha_2", logged=True),
    Slot("alpha1", "m/s", "virtual control alpha_1", logged=True),
    Slot("alpha2", "Pa", "virtual control alpha_2", logged=True),
    Slot("dalpha1", "m/s^2", "alpha_1-dot as the law used it", logged=True),
    Slot("dalpha2", "Pa/s", "alpha_2-dot as the law used it", logged=True),
    Slot("barrier", "1/m", "barrier term z_1/(k_b^2 - z_1^2) of (31) (0 for other laws)",
         logged=True),
    Slot("Q_cmd", "m^3/s", "commanded load flow"),
))
#: The command filter's states (mode 'filter'); each backstepping law declares them first
#: (declared here, with the mode that needs them: :meth:`Controller.state_rows` adds them).
FILTER_SLOTS = (
    Slot("alpha1_c", "m/s", "command-filtered alpha_1"),
    Slot("dalpha1_c", "m/s^2", "its rate, used as alpha_1-dot"),
    Slot("alpha2_c", "Pa", "command-filtered alpha_2"),
    Slot("dalpha2_c", "Pa/s", "its rate, used as alpha_2-dot"),
)
FILTER_X = declare("X", "controller", "backstepping", FILTER_SLOTS)
CPA = COMMON_P.at
CIA = COMMON_I.at
P_COUNT_BOUND = CPA.count_bound

REGISTRY = Registry("controller", "law")


class Fed(NamedTuple):
    """The signals a law is fed (its ``feed`` option: the true states, the observer's
    estimates, or the measurements)."""

    x1: float  #: position [m]
    x2: float  #: velocity [m/s]
    x3: float  #: load pressure p_L [Pa]


class Estimates(NamedTuple):
    """The observer's estimates a law compensates with (all zero unless ``use_estimates``)."""

    d1: float  #: Delta_hat_1 [m/s^2]
    d2: float  #: Delta_hat_2 [Pa/s]
    rate1: float  #: Delta_hat_1-dot [m/s^3] (zero unless ``estimate_rate``)


class Context(NamedTuple):
    """Everything the loop hands a controller's law at one evaluation (a numba named tuple:
    passed to an inlined law it costs nothing). Arrays are the loop's own; a law writes only
    ``dX`` (its own states' rows) and ``aux`` (its terms)."""

    x: Fed  #: the fed signals
    est: Estimates  #: Delta_hat_1, Delta_hat_2, Delta_hat_1-dot
    ref: Any  #: signal vector: reference y_d and derivatives at ``REF.yd`` ... ``REF.dddyd``
    X: Any  #: joint state (read ``X[STATES.name]``)
    dX: Any  #: its derivative (write ``dX[STATES.name]`` for each of the law's states)
    P: Any  #: parameters (``P[GAINS.name]``, the design model's ``P[DESIGN_P.at.m_th1]``)
    I: Any  #: switches (``I[COMMON_I.at.derivative]`` ...)
    mem: Any  #: memory of the last control instant (numeric derivatives, measured velocity)
    h: float  #: time since the last control instant [s]
    valid: bool  #: whether ``mem`` holds a control instant (and h > 0)
    aux: Any  #: terms (write ``aux[TERMS.at.z1]`` ... and the law's own)


@dataclass(frozen=True)
class Controller(Component):
    """Options shared by every controller (see the module docstring).

    A subclass declares, as class attributes, ``type_name``, ``params`` (a Block of its own
    gains in the controller region of P; its dataclass fields of the same names fill them),
    optionally ``states`` (its states in X, with their initial values from
    :meth:`initial_states`) and ``terms`` (extra logged terms in A), ``law`` (compiled, a
    function of one :class:`Context`) and optionally ``project`` (compiled
    ``project(X, P, I)``, run after every integration step). :func:`register` gives it its
    dispatch code.

    Parameters
    ----------
    derivative : {'analytic', 'numeric', 'filter', 'simulink'}
        How alpha_1-dot and alpha_2-dot are obtained (see :mod:`ehss.controllers.backstepping`):
        'numeric' converges to the true derivative as O(dt); 'simulink' is the chained Simulink
        Derivative blocks (the reproduction's default), whose continuous-mode bias does not shrink.
    numeric_start : {'analytic', 'zero'}
        What mode 'numeric' gives at the first control instant, where there is no earlier value to
        difference against: the analytic alpha-dot (default), or zero (what a Simulink Derivative
        block outputs; mode 'simulink' always starts at zero).
    feed : {'true', 'observer', 'measured'}
        The signals the law is given: the true states (the paper's simulation), the observer
        estimates x_hat_1..3, or measurements (x_1 and p_L measured, velocity by differentiating
        x_1, optionally low-pass filtered with time constant ``velocity_tau``).
    signs : {'corrected', 'paper'}
        'paper' uses the printed signs of the BC (Sect. 4 i), which are unstable, and of Q_L in
        (58), whose +theta_1 z2 leaves an uncancelled 2 theta_1 z2 z3 in V-dot (harmless in practice
        since theta_1^2 << k2 k3, but not what the Lyapunov argument needs).
    kb : float
        Output-constraint bound k_b [m]: the bound |z_1| < k_b against which every controller's
        violations are counted (the ``count_bound`` slot every controller has). A barrier law also
        declares the barrier of (33) as a gain of its own (``GAINS.kb`` of
        :mod:`ehss.controllers.ocncs`), filled from the same field: for the OCNCS ``kb`` sets both,
        as the paper's k_b is both.
    use_estimates : bool
        Compensate with Delta_hat_1, Delta_hat_2 from the observer.
    estimate_rate : bool
        In mode 'analytic', include d(Delta_hat_1)/dt (the observer's own injection L_4 v_2) in
        alpha_2-dot; without it the chain rule treats Delta_hat_1 as piecewise constant. In sampled
        mode it is the rate the observer's discrete step applies (after the semi-implicit ESMO step:
        (Delta_hat_1[k] - Delta_hat_1[k-1])/T_s; see ``SimSettings.observer_discretisation``).
    filter_omega : float
        Command-filter natural frequency omega_f [rad/s] (mode 'filter').
    filter_zeta : float
        Command-filter damping zeta_f (mode 'filter').
    velocity_tau : float
        Feed 'measured': time constant [s] of the low-pass filter on the differentiated x_1 (0:
        none).
    """

    derivative: str = "analytic"
    feed: str = "true"
    signs: str = "corrected"
    kb: float = 0.001
    use_estimates: bool = False
    estimate_rate: bool = True
    filter_omega: float = 1.0e4
    filter_zeta: float = 0.9
    velocity_tau: float = 0.0
    numeric_start: str = "analytic"

    type_name: ClassVar[str] = "none"
    barrier: ClassVar[bool] = False
    kind: ClassVar[int] = 0
    params: ClassVar[Block | None] = None
    states: ClassVar[Block | None] = None
    terms: ClassVar[Block | None] = None
    law: ClassVar = None
    project: ClassVar = None
    uses_command_filter: ClassVar[bool] = False
    _registry: ClassVar = REGISTRY

    def __post_init__(self):
        to_si_fields(self, {"kb": "m", "filter_omega": "rad/s", "velocity_tau": "s"})
        choice("derivative", self.derivative, tuple(DERIVATIVES))
        choice("feed", self.feed, tuple(FEEDS))
        choice("signs", self.signs, tuple(SIGNS))
        choice("numeric_start", self.numeric_start, tuple(NUMERIC_STARTS))
        checked_bound(self.kb, "kb")
        positive("filter_omega", self.filter_omega, "rad/s")
        positive("filter_zeta", self.filter_zeta)
        from ehss.core.validate import nonnegative

        nonnegative("velocity_tau", self.velocity_tau, "s")
        for name in ("use_estimates", "estimate_rate"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(
                    f"{name} must be true or false, got {getattr(self, name)!r}",
                    field=name, value=getattr(self, name),
                )
        self._check_component()

    def pack(self, P, I):
        """Write the options and gains into the parameter vector P and switches into I."""
        I[CIA.kind] = self.kind
        I[CIA.derivative] = DERIVATIVES[self.derivative]
        I[CIA.feed] = FEEDS[self.feed]
        I[CIA.signs] = SIGNS[self.signs]
        I[CIA.use_estimates] = int(self.use_estimates)
        I[CIA.estimate_rate] = int(self.estimate_rate)
        I[CIA.barrier] = int(self.barrier)
        I[CIA.numeric_start] = NUMERIC_STARTS[self.numeric_start]
        I[CIA.on_violation] = 0 if getattr(self, "on_violation", "raise") == "raise" else 1
        COMMON_P.pack(P, {"count_bound": self.kb, "filter_omega": self.filter_omega,
                          "filter_zeta": self.filter_zeta, "velocity_tau": self.velocity_tau})
        if self.params is not None:
            self.params.pack(P, self.gains())

    def state_rows(self) -> tuple[int, ...]:
        """Rows of X this controller integrates (its own states)."""
        rows = tuple(self.states.offsets) if self.states is not None else ()
        if self.derivative == "filter" and self.uses_command_filter:
            rows = tuple(sorted(set(rows) | set(FILTER_X.offsets)))
        return rows


def register(cls):
    """Give controller class ``cls`` its dispatch code and make it known by ``type_name``
    (TOML ``type = "..."``). Returns ``cls``, so it works as a class decorator."""
    return REGISTRY.register(cls)


def registered() -> list:
    """The registered controller classes by dispatch code (index 0: none)."""
    return list(REGISTRY.by_code)
