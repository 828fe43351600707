"""The rows of the study of the unstated choices: one (variant, controller) cell each
(:class:`SensitivityRow`), and all of them with the settings they were computed under
(:class:`SensitivityStudy`), as ``results.json`` and ``sensitivity.csv`` record them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ehss.paper.published import CONTROLLERS, PAPER_TABLES
from ehss.paper.unstated_choices.analysis import CLOSE_FACTOR, has_paper_shape, paper_consistency
from ehss.paper.unstated_choices.variants import Variant
from ehss.reports.tables import json_num, write_csv

__all__ = ["SensitivityRow", "SensitivityStudy"]


@dataclass
class SensitivityRow:
    """One (variant, controller) cell: metrics on the variant's window, or why there are none."""

    variant: Variant
    controller: str
    metrics: dict | None
    status: str
    message: str = ""
    window: tuple[float, float] | None = None
    wall_s: float = 0.0
    stop_time: float | None = None  # [s], when the run stopped early (SimulationError.time)
    z1: complex | None = None  # fitted fundamental of z1 on the window
    d1_err: complex | None = None  # fitted Delta_1 - Delta_hat_1 (observer runs)
    d2_err: complex | None = None
    d1hat: complex | None = None
    prediction: dict | None = None  # linear_prediction with the fitted estimation errors
    saturation: float | None = None  # fraction of window samples with |u| at u_max (valve)

    def ratio(self, key: str) -> float | None:
        if self.metrics is None:
            return None
        ours = self.metrics.get(key)
        paper = PAPER_TABLES[self.controller].get(key)
        if ours is None or paper in (None, 0):
            return None
        return float(ours) / float(paper)

    def ci_half_width(self) -> float | None:
        if self.metrics is None:
            return None
        return 0.5 * (self.metrics["ci_high"] - self.metrics["ci_low"])

    def ci_ratio(self) -> float | None:
        hw = self.ci_half_width()
        p = PAPER_TABLES[self.controller]
        return None if hw is None else hw / (0.5 * (p["ci_high"] - p["ci_low"]))

    def to_json(self) -> dict:
        m = self.metrics or {}
        keys = ("pe", "rmse", "r2", "nse", "rsr", "kurtosis", "ci_low", "ci_high", "n",
                "kb_violations")
        return {
            "variant": self.variant.key,
            "controller": self.controller,
            "status": self.status,
            "message": self.message,
            "window_s": list(self.window) if self.window else None,
            "metrics": {k: json_num(m.get(k)) for k in keys} if self.metrics else None,
            "pe_ratio": json_num(self.ratio("pe")),
            "rmse_ratio": json_num(self.ratio("rmse")),
            "ci_half_width_ratio": json_num(self.ci_ratio()),
            "z1_in_phase_m": json_num(self.z1.real) if self.z1 is not None else None,
            "z1_quadrature_m": json_num(self.z1.imag) if self.z1 is not None else None,
            "predicted_amplitude_m": (json_num(self.prediction["amplitude"])
                                      if self.prediction else None),
            "wall_time_s": round(self.wall_s, 3),
        }


@dataclass
class SensitivityStudy:
    """All rows plus the settings they were computed under."""

    level: str
    base: Any  # ReproduceSettings of the sensitivity runs
    window: tuple[float, float]
    main_window: tuple[float, float]
    rows: list[SensitivityRow] = field(default_factory=list)
    consistency: dict = field(default_factory=paper_consistency)
    wall_s: float = 0.0

    @property
    def variants(self) -> list[Variant]:
        seen: dict[str, Variant] = {}
        for r in self.rows:
            seen.setdefault(r.variant.key, r.variant)
        return list(seen.values())

    @property
    def controllers(self) -> list[str]:
        return [c for c in CONTROLLERS if any(r.controller == c for r in self.rows)]

    def get(self, key: str, controller: str) -> SensitivityRow | None:
        for r in self.rows:
            if r.variant.key == key and r.controller == controller:
                return r
        return None

    def closest(self, controller: str) -> SensitivityRow | None:
        """The row of ``controller`` whose PE is closest to the paper's (in |log ratio|),
        among rows whose error has the paper's shape
        (:func:`~ehss.paper.unstated_choices.analysis.has_paper_shape`); the default row wins ties
        within 1 %."""
        best, best_d = None, math.inf
        default = self.get("default", controller)
        for r in self.rows:
            if r.controller != controller:
                continue
            rr = r.ratio("pe")
            if rr is None or rr <= 0 or r.status != "ok" or not has_paper_shape(r.metrics):
                continue
            d = abs(math.log(rr))
            if d < best_d - 0.01 or (r is default and d <= best_d + 0.01):
                best, best_d = r, min(d, best_d)
        return best

    def to_json(self, conclusions: Mapping[str, list[str]]) -> dict:
        """The study as ``results.json`` records it, with its ``conclusions``
        (:func:`~ehss.paper.unstated_choices.conclusions.conclusions` of this study)."""
        return {
            "level": self.level,
            "window_s": list(self.window),
            "duration_s": self.base.duration,
            "close_factor": CLOSE_FACTOR,
            "variants": [{"key": v.key, "label": v.label, "probes": v.probes}
                         for v in self.variants],
            "rows": [r.to_json() for r in self.rows],
            "paper_consistency": self.consistency,
            "conclusions": dict(conclusions),
            "wall_time_s": round(self.wall_s, 3),
        }

    def write(self, out: Path) -> list[Path]:
        """``sensitivity.csv``: one line per row; returns its path in a list."""
        header = ["variant", "label", "probes", "controller", "status", "window_start_s",
                  "window_end_s", "n", "pe", "pe_paper", "pe_ratio", "rmse", "rmse_ratio",
                  "rsr", "ci_half_width", "ci_half_width_ratio", "predicted_amplitude",
                  "message"]
        lines = []
        for r in self.rows:
            m = r.metrics or {}
            p = PAPER_TABLES[r.controller]
            lines.append([
                r.variant.key, r.variant.label, r.variant.probes, r.controller, r.status,
                r.window[0] if r.window else None, r.window[1] if r.window else None,
                m.get("n"), m.get("pe"), p["pe"], r.ratio("pe"), m.get("rmse"),
                r.ratio("rmse"), m.get("rsr"), r.ci_half_width(), r.ci_ratio(),
                r.prediction["amplitude"] if r.prediction else None, r.message,
            ])
        return [write_csv(Path(out) / "sensitivity.csv", header, lines)]
