"""What one reproduction produced (:class:`Reproduction`): its runs, their metrics, the
converged continuous-time rows (:class:`Converged`) and the study of the unstated choices, and
how they are recorded in ``results.json`` (:meth:`Reproduction.to_json`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ehss._version import __version__
from ehss.metrics import METRIC_KEYS
from ehss.paper.published import PAPER_KB_HELD, PAPER_TABLES
from ehss.paper.runs import Run, ratio
from ehss.paper.settings import CONVERGED_RTOL, ReproduceSettings
from ehss.paper.unstated_choices.conclusions import conclusions
from ehss.paper.unstated_choices.rows import SensitivityStudy
from ehss.reports.tables import json_num

__all__ = ["Converged", "Reproduction", "run_file_stem"]


@dataclass
class Converged:
    """One controller's converged continuous-time run: the :class:`~ehss.paper.runs.Run` and its
    metrics, or why there is none (``note``)."""

    run: Run | None
    metrics: dict | None
    note: str = ""

    def to_json(self, rk4: dict | None) -> dict:
        """results.json's ``converged`` entry of a row whose RK4 metrics are ``rk4``: the
        converged metrics and the difference RK4 - converged (the discretisation error of the
        published row's method, plus the bias of 'simulink' derivatives)."""
        m = self.metrics
        out: dict[str, Any] = {
            "metrics": {k: (json_num(m[k]) if m is not None else None) for k in METRIC_KEYS},
            "difference": {k: json_num(_difference(rk4, m, k)) for k in METRIC_KEYS},
            "method": "radau", "rtol": CONVERGED_RTOL, "note": self.note,
        }
        if self.run is not None:
            res = self.run.result
            out.update({
                "derivative": self.run.scenario.controller.derivative,
                "kb_held_whole_run": self.run.kb_held,
                "status": res.status if res is not None else "not_started",
                "message": self.run.error or "",
                "wall_time_s": round(self.run.wall_s, 4),
                "solver": {k: res.stats.get(k) for k in (
                    "accepted_steps", "rejected_steps", "jacobian_evaluations",
                    "lu_factorizations", "rhs_evaluations")} if res is not None else {},
            })
        return out


def _difference(a: dict | None, b: dict | None, key: str) -> float | None:
    if a is None or b is None or a.get(key) is None or b.get(key) is None:
        return None
    d = float(a[key]) - float(b[key])
    return d if math.isfinite(d) else None




@dataclass
class Reproduction:
    """Everything one reproduction produced (:func:`ehss.paper.reproduce.reproduce`)."""

    settings: ReproduceSettings
    runs: dict[str, Run]
    metrics: dict[str, dict | None]
    window: tuple[float, float]
    wall_s: float = 0.0
    sensitivity: SensitivityStudy | None = None
    files: list[Path] = field(default_factory=list)
    figures: dict[str, list[Path]] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)
    command: str = ""
    #: per controller, the converged continuous-time run
    #: (:func:`~ehss.paper.reproduce.converged_runs`)
    converged: dict[str, Converged] = field(default_factory=dict)

    @property
    def failed(self) -> list[str]:
        return [name for name, run in self.runs.items() if not run.ok]

    def row(self, name: str) -> dict:
        """results.json entry of controller ``name``."""
        run = self.runs[name]
        m = self.metrics.get(name)
        paper = PAPER_TABLES[name]
        metrics = {k: (json_num(m[k]) if m is not None else None) for k in METRIC_KEYS}
        extra = {}
        if m is not None:
            extra = {k: json_num(v) for k, v in m.items() if k not in METRIC_KEYS}
        return {
            "metrics": metrics,
            "paper": {k: json_num(paper.get(k)) for k in METRIC_KEYS},
            "ratio": {k: json_num(ratio(metrics[k], paper.get(k))) for k in METRIC_KEYS},
            "extra_metrics": extra,
            "kb_held_whole_run": run.kb_held,
            "kb_held_paper": PAPER_KB_HELD.get(name),
            "max_abs_z1_whole_run": json_num(run.max_abs_z1),
            "status": run.result.status if run.result is not None else "not_started",
            "message": run.error or "",
            "wall_time_s": round(run.wall_s, 4),
            "result_file": next((str(p.name) for p in self.files if p.stem == run_file_stem(name)
                                 and p.parent.name == "runs"), None),
            "scenario": run.scenario.to_dict(),
            **({"converged": self.converged[name].to_json(metrics)}
               if name in self.converged else {}),
        }

    def to_json(self) -> dict:
        out: dict[str, Any] = {"version": __version__}
        for name in self.settings.controllers:
            out[name] = self.row(name)
        out["assumptions"] = self.settings.assumptions()
        out["window_s"] = list(self.window)
        out["wall_time_s"] = round(self.wall_s, 3)
        out["timings_s"] = {k: round(v, 3) for k, v in self.timings.items()}
        if self.sensitivity is not None:
            out["sensitivity"] = self.sensitivity.to_json(conclusions(self.sensitivity))
        return out


def run_file_stem(name: str) -> str:
    """The stem of a controller's saved run under ``runs/``."""
    return name.lower().replace("-", "_")
