"""Which unstated choices bring each row of Tables 2-3 closest to the paper, and why the rest
cannot be brought close.

The paper does not state its integration step, initial state, metric window, sample count or
how it differentiated the virtual controls. :func:`run_sensitivity` reruns the study with one
choice changed at a time (the variants) and scores every run on the same steady-state window;
the analyses explain what the numbers show and the conclusions put them into sentences:

* :mod:`~ehss.paper.unstated_choices.variants`: :data:`VARIANTS`, the alternatives to the
  default conditions, and how their changes apply to the settings;
* :mod:`~ehss.paper.unstated_choices.analysis`: :func:`paper_consistency` (the published rows read
  against each other: PE/RMSE, kurtosis, the sample count n implied by the CI, the in-phase
  error implied by RSR - 1, the RMSE implied by the NSE), :func:`fit_phasor`,
  :func:`has_paper_shape` and :func:`linear_prediction` (the steady-state response of the
  linearised tracking-error dynamics at the reference frequency);
* :mod:`~ehss.paper.unstated_choices.rows`: the rows, :class:`SensitivityRow` and all of them,
  :class:`SensitivityStudy`, as results.json and sensitivity.csv record them;
* :mod:`~ehss.paper.unstated_choices.conclusions`: :func:`conclusions`, the report's sentences,
  generated from the computed rows only;
* :mod:`~ehss.paper.unstated_choices.study`: :func:`run_sensitivity`, which runs the variants
  and fills the rows.
"""

from ehss.paper.unstated_choices.analysis import (
    CLOSE_FACTOR,
    fit_phasor,
    has_paper_shape,
    linear_prediction,
    paper_consistency,
)
from ehss.paper.unstated_choices.conclusions import conclusions
from ehss.paper.unstated_choices.rows import SensitivityRow, SensitivityStudy
from ehss.paper.unstated_choices.study import run_sensitivity
from ehss.paper.unstated_choices.variants import LEVELS, VARIANTS, Variant

__all__ = [
    "CLOSE_FACTOR",
    "LEVELS",
    "VARIANTS",
    "SensitivityRow",
    "SensitivityStudy",
    "Variant",
    "conclusions",
    "fit_phasor",
    "has_paper_shape",
    "linear_prediction",
    "paper_consistency",
    "run_sensitivity",
]
