"""The alternatives to the default conditions that the sensitivity study runs, one unstated
choice changed at a time (:data:`VARIANTS`), and how a variant's changes apply to the settings
(:func:`apply_changes`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ehss.paper.scenarios import check_fields

__all__ = [
    "ESMO_CONTROLLERS",
    "LEVELS",
    "SENS_DURATION",
    "VARIANTS",
    "Variant",
    "apply_changes",
]

#: How much of the study :func:`~ehss.paper.unstated_choices.run_sensitivity` runs ('none': none).
LEVELS = ("none", "quick", "full")
#: Sensitivity runs are this long [s] and scored on their last 2 s (steady state, n = 2001 at
#: 1 kHz); the first 3 s of a longer default run are the same run, so the default row is scored
#: on the default runs themselves.
SENS_DURATION = 3.0
ESMO_CONTROLLERS = ("ESMO-RABC", "ESMO-OCNCS")


@dataclass(frozen=True)
class Variant:
    """One alternative to the default conditions.

    ``changes`` replaces fields of :class:`~ehss.paper.settings.ReproduceSettings` (``None``:
    no rerun, the default runs are scored differently); ``window`` is ``'sens'`` (the
    sensitivity window), ``'main'`` (the report's window), ``'whole'`` or ``(t0, t1)``;
    ``decimate`` keeps every k-th logged sample (a lower log rate, exactly); ``only`` limits the
    controllers it applies to; ``level`` is the lowest study level that runs it.
    """

    key: str
    label: str
    probes: str
    changes: Mapping[str, Any] | None = None
    window: str | tuple[float, float] = "sens"
    decimate: int = 1
    only: tuple[str, ...] | None = None
    level: str = "quick"

    def applies(self, name: str) -> bool:
        return self.only is None or name in self.only


VARIANTS: tuple[Variant, ...] = (
    Variant("default", "default conditions", "-"),
    Variant("report_window", "default, scored on the report's window", "metric window",
            window="main"),
    Variant("whole_run", "default, whole run scored (start-up transient inside)",
            "metric window", window="whole"),
    Variant("first_2s", "default, first 2 s scored (start-up transient inside)",
            "metric window", window=(0.0, 2.0)),
    Variant("trajectory_first_2s", "start on the reference trajectory, first 2 s scored",
            "initial state", changes={"initial": "trajectory"}, window=(0.0, 2.0)),
    Variant("analytic", "analytic virtual-control derivatives", "derivative",
            changes={"derivative": "analytic"}),
    Variant("filter", "command-filtered derivatives (omega_f = 1e4 rad/s)", "derivative",
            changes={"derivative": "filter"}),
    Variant("analytic_no_rate", "analytic derivatives without d(Delta_hat_1)/dt",
            "derivative", changes={"derivative": "analytic",
                                   "overrides": {"*": {"estimate_rate": False}}},
            only=ESMO_CONTROLLERS),
    Variant("dt_1e-5", "RK4 step dt = 1e-5 s", "integration step", changes={"dt": 1e-5}),
    Variant("dt_1e-7", "RK4 step dt = 1e-7 s", "integration step", changes={"dt": 1e-7},
            level="full"),
    Variant("log_500hz", "logged at 500 Hz (half the samples)", "sample count", decimate=2),
    Variant("log_250hz", "logged at 250 Hz (a quarter of the samples)", "sample count",
            decimate=4),
    Variant("log_10khz", "logged at 10 kHz (ten times the samples)", "sample count",
            changes={"log_rate": 10000.0}, level="full"),
    Variant("delta2_minus", "Delta_2 with the sign printed in (5)", "model sign",
            changes={"delta2_sign": -1}),
    Variant("feed_observer", "law fed the ESMO's x_hat instead of the true states",
            "signals fed", changes={"overrides": {"*": {"feed": "observer"}}},
            only=ESMO_CONTROLLERS),
    Variant("signs_paper", "control law with the printed signs (Sect. 4 i, (58))", "law signs",
            changes={"overrides": {"*": {"signs": "paper"}}}, only=("BC", "ESMO-RABC")),
    Variant("bc_experiment_gains", "BC with the experiment's gains k = 130, 125, 110",
            "gains", changes={"overrides": {"BC": {"k1": 130.0, "k2": 125.0, "k3": 110.0}}},
            only=("BC",)),
    Variant("valve", "servo valve (3)-(4) in the loop", "valve", changes={"valve": True}),
    Variant("sampled_1ms", "law sampled at Ts = 1 ms (the bench's rate), zero-order hold",
            "law evaluation", changes={"mode": "sampled", "Ts": 1e-3}),
)


def apply_changes(base, changes: Mapping[str, Any]):
    """``base`` (a :class:`~ehss.paper.settings.ReproduceSettings`) with ``changes``
    applied; the controller ``overrides`` of ``changes`` are merged into those of ``base``
    (per controller name, field by field) instead of replacing them.

    Raises
    ------
    ConfigError
        For a key of ``changes`` that is not a field of the settings (naming the valid ones),
        or a change the settings refuse.
    """
    check_fields(type(base), changes, "changes")
    changes = dict(changes)
    if "overrides" in changes:
        merged = {k: dict(v) for k, v in base.overrides.items()}
        for k, v in changes["overrides"].items():
            merged.setdefault(k, {}).update(v)
        changes["overrides"] = merged
    return base.replace(**changes)
