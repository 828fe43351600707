r"""Tracking-performance metrics for position control of an EHSS.

All metrics are computed on sampled signals: the measured output
:math:`y = x_1` (the displacement sensor signal, :math:`R_{out}` in the paper),
the reference :math:`y_d` (:math:`R_{in}`) and the tracking error

.. math::

    z_1 = y - y_d .

They reproduce the performance indicators of Sect. 4.1 of the paper: eq. (59)
(PE and RMSE), Table 2 (PE, RMSE, R-squared, NSE, RSR) and Table 3 (mean,
median, skewness, kurtosis, CV and the 95 % confidence interval of the mean
error).  Tables 4 and 5 (experiments) use the same definitions.

Conventions
-----------
* Inputs may be any array-like; they are converted to 1-D ``float64`` arrays
  and checked (equal lengths, non-empty, finite).  Bad input raises
  :class:`ValueError` naming the offending argument.
* Population moments (``ddof=0``) are used everywhere except for the sample
  standard deviation of the error in the CV and the confidence interval
  (``ddof=1``).
* Quantities that are mathematically undefined for the given data (e.g. NSE
  or R-squared for a constant reference) are returned as ``float('nan')``
  rather than raising, so that a whole report can still be produced.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import numpy as np
from scipy import special

from ehss.constraint import at_barrier_array, checked_bound

__all__ = [
    "METRIC_KEYS",
    "METRIC_UNITS",
    "bound_violations",
    "coefficient_of_variation",
    "compute_metrics",
    "confidence_interval",
    "kurtosis",
    "mean_error",
    "median_error",
    "nse",
    "peak_error",
    "r_squared",
    "rmse",
    "rsr_hydrology",
    "rsr_std_ratio",
    "skewness",
]

#: Keys of :func:`compute_metrics` reported in Tables 2-3 of the paper (plus
#: the number of samples violating the output constraint ``|z_1| < k_b``).
METRIC_KEYS: tuple[str, ...] = (
    "pe",
    "rmse",
    "r2",
    "nse",
    "rsr",
    "mean",
    "median",
    "skewness",
    "kurtosis",
    "cv",
    "ci_low",
    "ci_high",
    "kb_violations",
)

#: Unit of every key returned by :func:`compute_metrics` (signals in metres,
#: times in seconds, ``'-'`` for dimensionless numbers and counts).
METRIC_UNITS: dict[str, str] = {
    "pe": "m",
    "rmse": "m",
    "r2": "-",
    "nse": "-",
    "rsr": "-",
    "rsr_hydrology": "-",
    "mean": "m",
    "median": "m",
    "skewness": "-",
    "kurtosis": "-",
    "cv": "-",
    "ci_low": "m",
    "ci_high": "m",
    "kb_violations": "-",
    "kb_violation_episodes": "-",
    "kb_violation_time": "s",
    "kb_first_violation": "s",
    "n": "-",
    "t_start": "s",
    "t_end": "s",
}

_MIN_SAMPLES = 3


# ---------------------------------------------------------------------------
# validation helpers
# ---------------------------------------------------------------------------


def _as_1d(x: object, name: str) -> np.ndarray:
    """Convert ``x`` to a finite, non-empty 1-D float64 array or raise ValueError."""
    if np.iscomplexobj(x):
        raise ValueError(f"{name} must be real-valued, got complex data")
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array-like: {exc}") from exc
    if a.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got an array with shape {a.shape}")
    if a.size == 0:
        raise ValueError(f"{name} is empty; at least one sample is required")
    finite = np.isfinite(a)
    if not finite.all():
        bad = np.flatnonzero(~finite)
        raise ValueError(
            f"{name} contains {bad.size} non-finite value(s) (NaN or inf); "
            f"the first is at index {bad[0]} ({float(a[bad[0]])})"
        )
    return a


def _pair(y: object, y_d: object) -> tuple[np.ndarray, np.ndarray]:
    ya = _as_1d(y, "y")
    yda = _as_1d(y_d, "y_d")
    if ya.shape != yda.shape:
        raise ValueError(
            f"y and y_d must have the same length, got len(y)={ya.size} and len(y_d)={yda.size}"
        )
    return ya, yda


def _check_time(t: np.ndarray) -> None:
    if t.size > 1:
        dt = np.diff(t)
        if not (dt > 0).all():
            i = int(np.flatnonzero(dt <= 0)[0])
            raise ValueError(
                f"t must be strictly increasing; "
                f"t[{i}]={float(t[i])} >= t[{i + 1}]={float(t[i + 1])}"
            )


def _check_kb(kb: float) -> float:
    return checked_bound(kb, "kb")


def _check_level(level: float) -> float:
    try:
        lv = float(level)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"level must be a number in (0, 1), got {level!r}") from exc
    if not 0.0 < lv < 1.0:
        raise ValueError(f"level must be in the open interval (0, 1), got {lv}")
    return lv


# ---------------------------------------------------------------------------
# unchecked kernels (arrays already validated)
# ---------------------------------------------------------------------------


def _safe_div(num: float, den: float) -> float:
    return float(num / den) if den > 0.0 else float("nan")


def _pe(y: np.ndarray, y_d: np.ndarray) -> float:
    return float(np.max(np.abs(y - y_d)))


def _rmse(y: np.ndarray, y_d: np.ndarray) -> float:
    return float(np.sqrt(np.mean((y_d - y) ** 2)))


def _r2(y: np.ndarray, y_d: np.ndarray) -> float:
    dy = y - y.mean()
    dyd = y_d - y_d.mean()
    syy = float(np.dot(dy, dy))
    sdd = float(np.dot(dyd, dyd))
    if syy <= 0.0 or sdd <= 0.0:
        return float("nan")
    sxy = float(np.dot(dy, dyd))
    # Guard against round-off pushing r^2 marginally above 1.
    return min(sxy * sxy / (syy * sdd), 1.0)


def _nse(y: np.ndarray, y_d: np.ndarray) -> float:
    dyd = y_d - y_d.mean()
    sstot = float(np.dot(dyd, dyd))
    if sstot <= 0.0:
        return float("nan")
    res = y - y_d
    return 1.0 - float(np.dot(res, res)) / sstot


def _rsr_std(y: np.ndarray, y_d: np.ndarray) -> float:
    return _safe_div(float(np.std(y)), float(np.std(y_d)))


def _rsr_hyd(y: np.ndarray, y_d: np.ndarray) -> float:
    return _safe_div(_rmse(y, y_d), float(np.std(y_d)))


def _central_moments(e: np.ndarray) -> tuple[float, float, float]:
    """The 2nd, 3rd and 4th central moments of e scaled by a power of two 2^-k near max |e - mean|
    (exact, so skewness and kurtosis, which do not depend on the scale, are unchanged): the
    4th power of an error of 1e80 m no longer overflows. NaN when e is not finite."""
    d = e - e.mean()
    big = float(np.max(np.abs(d))) if d.size else 0.0
    if not math.isfinite(big):
        return math.nan, math.nan, math.nan
    if big > 0.0:
        d = d * 2.0 ** -math.frexp(big)[1]
    d2 = d * d
    return float(d2.mean()), float((d2 * d).mean()), float((d2 * d2).mean())


def _skew(e: np.ndarray) -> float:
    m2, m3, _ = _central_moments(e)
    return float(m3 / m2**1.5) if m2 > 0.0 else float("nan")


def _kurt(e: np.ndarray) -> float:
    m2, _, m4 = _central_moments(e)
    return float(m4 / m2**2) if m2 > 0.0 else float("nan")


def _cv(e: np.ndarray) -> float:
    if e.size < 2:
        return float("nan")
    s = float(np.std(e, ddof=1))
    m = float(e.mean())
    if m == 0.0:
        return float("inf") if s > 0.0 else float("nan")
    return s / m


@functools.lru_cache(maxsize=256)
def _t_quantile(p: float, dof: int) -> float:
    """Student-t quantile (cached: a batch scores many runs of the same length, and one
    scipy ppf call costs more than the rest of the metrics of a 1000-sample run): the inverse
    of the t distribution function, ``scipy.special.stdtrit``, which ``scipy.stats.t.ppf``
    evaluates (bit-identical, checked in tests/test_metrics.py); importing scipy.special
    instead of scipy.stats saves half a second at every start of ehss."""
    return float(special.stdtrit(dof, p))


def _ci(e: np.ndarray, level: float) -> tuple[float, float]:
    n = e.size
    m = float(e.mean())
    if n < 2:
        return float("nan"), float("nan")
    q = _t_quantile(0.5 * (1.0 + level), n - 1)
    half = q * float(np.std(e, ddof=1)) / math.sqrt(n)
    return m - half, m + half


def _violations(t: np.ndarray, z1: np.ndarray, kb: float) -> tuple[int, int, float, float | None]:
    """(samples, episodes, duration, first_time) of ``|z1| >= kb``."""
    viol = at_barrier_array(z1, kb)
    n_samples = int(np.count_nonzero(viol))
    if n_samples == 0:
        return 0, 0, 0.0, None
    # Rising edges, with an implicit "not violating" state before the first sample.
    prev = np.concatenate(([False], viol[:-1]))
    episodes = int(np.count_nonzero(viol & ~prev))
    if t.size > 1:
        dt = np.diff(t)
        dt = np.append(dt, dt[-1])
    else:
        dt = np.zeros(1)
    duration = float(np.sum(dt[viol]))
    first = float(t[int(np.argmax(viol))])
    return n_samples, episodes, duration, first


# ---------------------------------------------------------------------------
# Table 2 / eq. (59): fit indicators of y against y_d
# ---------------------------------------------------------------------------


def peak_error(y: object, y_d: object) -> float:
    r"""Peak error (PE) of the tracking error, eq. (59) of the paper.

    .. math::

        PE = \max_{i = 1 \dots n} |z_{1,i}| = \max_i |y_i - y_{d,i}|

    Parameters
    ----------
    y : array_like
        Measured output :math:`y = x_1` (m).
    y_d : array_like
        Reference :math:`y_d`, same length as `y` (m).

    Returns
    -------
    float
        PE in the unit of the signals ("PE of :math:`|z_1|`" column of Table 2).
    """
    ya, yda = _pair(y, y_d)
    return _pe(ya, yda)


def rmse(y: object, y_d: object) -> float:
    r"""Root-mean-square tracking error, eq. (59) of the paper.

    .. math::

        RMSE = \sqrt{\frac{1}{n} \sum_{i=1}^{n} (y_{d,i} - y_i)^2}

    with :math:`y_d = R_{in}` the reference and :math:`y = R_{out}` the
    displacement sensor signal (RMSE column of Table 2).

    Parameters
    ----------
    y, y_d : array_like
        Output and reference, same length (m).

    Returns
    -------
    float
        RMSE (m).
    """
    ya, yda = _pair(y, y_d)
    return _rmse(ya, yda)


def r_squared(y: object, y_d: object) -> float:
    r"""R-squared as the squared Pearson correlation of `y_d` and `y` (Table 2).

    .. math::

        R^2 = \left( \frac{\sum_i (y_{d,i} - \bar y_d)(y_i - \bar y)}
              {\sqrt{\sum_i (y_{d,i} - \bar y_d)^2} \sqrt{\sum_i (y_i - \bar y)^2}}
              \right)^2

    This is deliberately *not* the coefficient of determination
    :math:`1 - SS_{res}/SS_{tot}`: that quantity is identical to the NSE, yet
    Table 2 reports :math:`R^2 = 0.9996` and NSE :math:`= 0.9512` for the same
    BC run, so the paper's R-squared must be the correlation-based one.  It
    is insensitive to gain and offset errors (:math:`y = g y_d + c` gives
    :math:`R^2 = 1` for any :math:`g \ne 0`).

    Parameters
    ----------
    y, y_d : array_like
        Output and reference, same length.

    Returns
    -------
    float
        :math:`R^2 \in [0, 1]`, or ``nan`` when `y` or `y_d` is constant
        (the correlation is undefined).
    """
    ya, yda = _pair(y, y_d)
    return _r2(ya, yda)


def nse(y: object, y_d: object) -> float:
    r"""Nash-Sutcliffe efficiency of `y` with respect to the reference (Table 2).

    .. math::

        NSE = 1 - \frac{\sum_i (y_i - y_{d,i})^2}{\sum_i (y_{d,i} - \bar y_d)^2}

    NSE = 1 is perfect tracking; NSE = 0 means the output is no better than
    the constant :math:`\bar y_d`.  For :math:`y = g\, y_d` with a zero-mean
    reference, :math:`NSE = 1 - (g-1)^2`.

    Parameters
    ----------
    y, y_d : array_like
        Output and reference, same length.

    Returns
    -------
    float
        NSE in :math:`(-\infty, 1]`, or ``nan`` when `y_d` is constant
        (zero variance: undefined).
    """
    ya, yda = _pair(y, y_d)
    return _nse(ya, yda)


def rsr_std_ratio(y: object, y_d: object) -> float:
    r"""Ratio of standard deviations :math:`\sigma_y / \sigma_{y_d}`: the paper's "RSR".

    .. math::

        RSR_{paper} = \frac{\operatorname{std}(y)}{\operatorname{std}(y_d)}
        = \sqrt{\frac{\sum_i (y_i - \bar y)^2}{\sum_i (y_{d,i} - \bar y_d)^2}}

    Sect. 4.1 calls RSR the "ratio of standard deviation" and Table 2 lists
    values close to 1 (ideal value 1, not 0).  The BC row (RMSE 0.0015,
    PE 0.0022, RSR 1.2176, NSE 0.9512 for :math:`y_d = 0.01 \sin(2\pi t)`) is
    consistent with :math:`y \approx 1.2176\, y_d`: then PE
    :math:`= 0.2176 \cdot 0.01 \approx 0.0022`, RMSE
    :math:`= 0.002176/\sqrt 2 \approx 0.0015` and
    :math:`NSE = 1 - 0.2176^2 \approx 0.95`, i.e. it is a std ratio and not
    the hydrology RSR (which would be :math:`\approx 0.22`; see
    :func:`rsr_hydrology`).

    The ratio does not depend on ``ddof`` (population std is used).

    Parameters
    ----------
    y, y_d : array_like
        Output and reference, same length.

    Returns
    -------
    float
        The ratio, or ``nan`` when `y_d` is constant.
    """
    ya, yda = _pair(y, y_d)
    return _rsr_std(ya, yda)


def rsr_hydrology(y: object, y_d: object) -> float:
    r"""RMSE-observations standard deviation ratio (Moriasi et al., 2007).

    .. math::

        RSR_{hyd} = \frac{RMSE}{\operatorname{std}_0(y_d)}
        = \sqrt{\frac{\sum_i (y_i - y_{d,i})^2}{\sum_i (y_{d,i} - \bar y_d)^2}}
        = \sqrt{1 - NSE}

    The standard RSR of the hydrology literature (ideal value 0).  The
    population standard deviation (``ddof=0``) is used so that the identity
    with the NSE holds exactly.  The paper's Table 2 "RSR" is *not* this
    quantity; see :func:`rsr_std_ratio`.

    Parameters
    ----------
    y, y_d : array_like
        Output and reference, same length.

    Returns
    -------
    float
        :math:`RSR_{hyd} \ge 0`, or ``nan`` when `y_d` is constant.
    """
    ya, yda = _pair(y, y_d)
    return _rsr_hyd(ya, yda)


# ---------------------------------------------------------------------------
# Table 3: statistics of the tracking error e = z_1 = y - y_d
# ---------------------------------------------------------------------------


def mean_error(e: object) -> float:
    r"""Mean of the tracking error (Table 3, "mean").

    .. math::

        \bar e = \frac{1}{n} \sum_{i=1}^{n} e_i, \qquad e = z_1 = y - y_d

    Parameters
    ----------
    e : array_like
        Tracking error samples (m).

    Returns
    -------
    float
        The mean error (m).
    """
    return float(_as_1d(e, "e").mean())


def median_error(e: object) -> float:
    r"""Median of the tracking error (Table 3, "median").

    .. math::

        \tilde e = \operatorname{median}(e_1, \dots, e_n), \qquad e = y - y_d

    Parameters
    ----------
    e : array_like
        Tracking error samples (m).

    Returns
    -------
    float
        The median error (m); the mean of the two middle values for even `n`.
    """
    return float(np.median(_as_1d(e, "e")))


def skewness(e: object) -> float:
    r"""Population skewness of the tracking error (Table 3, "skewness").

    .. math::

        g_1 = \frac{m_3}{m_2^{3/2}}, \qquad
        m_k = \frac{1}{n} \sum_{i=1}^{n} (e_i - \bar e)^k

    (biased/population estimator, as ``scipy.stats.skew(e, bias=True)``).

    Parameters
    ----------
    e : array_like
        Tracking error samples.

    Returns
    -------
    float
        The skewness, or ``nan`` for a constant error (``m_2 = 0``).
    """
    return _skew(_as_1d(e, "e"))


def kurtosis(e: object) -> float:
    r"""Pearson (non-excess) kurtosis of the tracking error (Table 3, "kurtosis").

    .. math::

        \beta_2 = \frac{m_4}{m_2^{2}}, \qquad
        m_k = \frac{1}{n} \sum_{i=1}^{n} (e_i - \bar e)^k

    This is *not* the excess kurtosis: a Gaussian gives 3 and a pure sine
    gives 1.5, which is the value (1.4999-1.5007) the paper reports for the
    nearly sinusoidal errors of its simulations.  Equals
    ``scipy.stats.kurtosis(e, fisher=False, bias=True)``.

    Parameters
    ----------
    e : array_like
        Tracking error samples.

    Returns
    -------
    float
        The kurtosis, or ``nan`` for a constant error (``m_2 = 0``).
    """
    return _kurt(_as_1d(e, "e"))


def coefficient_of_variation(e: object) -> float:
    r"""Signed coefficient of variation of the tracking error (Table 3, "CV").

    .. math::

        CV = \frac{s}{\bar e}, \qquad
        s = \sqrt{\frac{1}{n-1} \sum_{i=1}^{n} (e_i - \bar e)^2}

    The sign follows the mean, like the paper's CV of -620.142 for the BC.
    A near-zero mean error gives a huge :math:`|CV|`, so the CV is only
    meaningful for errors with a clear bias.

    Degenerate cases: if the mean is exactly zero, ``+inf`` is returned
    when :math:`s > 0` (the sign of a zero mean is ignored, so a zero mean
    is treated as ``+0``) and ``nan`` when :math:`s = 0` (0/0).  With a single
    sample :math:`s` is undefined and ``nan`` is returned.

    Parameters
    ----------
    e : array_like
        Tracking error samples.

    Returns
    -------
    float
        The CV (dimensionless).
    """
    return _cv(_as_1d(e, "e"))


def confidence_interval(e: object, level: float = 0.95) -> tuple[float, float]:
    r"""Student-t confidence interval of the mean tracking error (Table 3, "CI").

    .. math::

        \bar e \pm t_{(1+\ell)/2,\, n-1} \frac{s}{\sqrt n}, \qquad
        s = \sqrt{\frac{1}{n-1} \sum_{i=1}^{n} (e_i - \bar e)^2}

    with :math:`\ell` the confidence `level` and :math:`t_{p, \nu}` the
    :math:`p`-quantile of Student's t with :math:`\nu` degrees of freedom.
    For the record lengths of the paper (:math:`n \approx 2000`) the
    quantile :math:`t_{0.975, 1999} = 1.9612` is within 0.06 % of the normal
    quantile 1.9600 (they agree to 3 significant digits), so a normal-based
    interval is practically the same.  The samples of a tracking error are
    autocorrelated, so this interval describes the sample mean under an
    i.i.d. assumption only.

    Parameters
    ----------
    e : array_like
        Tracking error samples (m).
    level : float, optional
        Confidence level in the open interval (0, 1); default 0.95.

    Returns
    -------
    (float, float)
        ``(low, high)`` bounds (m); ``(nan, nan)`` for a single sample.
    """
    lv = _check_level(level)
    return _ci(_as_1d(e, "e"), lv)


# ---------------------------------------------------------------------------
# output constraint |z_1| < k_b
# ---------------------------------------------------------------------------


def bound_violations(t: object, z1: object, kb: float) -> dict[str, int | float | None]:
    r"""Violations of the output constraint :math:`|z_1| < k_b` (Sect. 4.1).

    A sample :math:`i` violates the constraint when :math:`|z_{1,i}| \ge k_b`
    (the paper uses :math:`k_b = 0.001` m).

    .. math::

        \text{samples} = \#\{i : |z_{1,i}| \ge k_b\}, \qquad
        \text{duration} = \sum_{i : |z_{1,i}| \ge k_b} \Delta t_i

    with :math:`\Delta t_i = t_{i+1} - t_i` and, for the last sample,
    :math:`\Delta t_n = t_n - t_{n-1}` (zero for a single sample).

    Parameters
    ----------
    t : array_like
        Strictly increasing sample times (s).
    z1 : array_like
        Tracking error :math:`z_1 = y - y_d`, same length as `t` (m).
    kb : float
        Constraint bound, finite and > 0 (m).

    Returns
    -------
    dict
        ``samples`` (int): number of violating samples;
        ``episodes`` (int): number of entries into violation (rising edges;
        a violation at the first sample counts as one entry);
        ``duration`` (float): total violating time (s);
        ``first_time`` (float or None): time of the first violating sample,
        ``None`` if there is none.
    """
    ta = _as_1d(t, "t")
    za = _as_1d(z1, "z1")
    if ta.shape != za.shape:
        raise ValueError(
            f"t and z1 must have the same length, got len(t)={ta.size} and len(z1)={za.size}"
        )
    _check_time(ta)
    samples, episodes, duration, first = _violations(ta, za, _check_kb(kb))
    return {"samples": samples, "episodes": episodes, "duration": duration, "first_time": first}


# ---------------------------------------------------------------------------
# all-in-one
# ---------------------------------------------------------------------------


def compute_metrics(
    t: object,
    y: object,
    y_d: object,
    *,
    kb: float | None = None,
    window: Sequence[float] | None = None,
    ci_level: float = 0.95,
) -> dict[str, float | int | None]:
    r"""All tracking metrics of Tables 2-3 of the paper, as a plain dict.

    Parameters
    ----------
    t : array_like
        Strictly increasing sample times (s).
    y : array_like
        Measured output :math:`y = x_1` (m).
    y_d : array_like
        Reference :math:`y_d` (m).
    kb : float, optional
        Output-constraint bound :math:`k_b > 0` (m).  When ``None`` the
        constraint is not evaluated and the ``kb_*`` entries are
        ``0, 0, 0.0, None``.
    window : (float, float), optional
        Inclusive time window ``(t0, t1)``; only samples with
        :math:`t_0 \le t \le t_1` are scored.  It must select at least 3
        samples.
    ci_level : float, optional
        Level of the confidence interval of the mean error, in (0, 1).

    Returns
    -------
    dict
        Python ``float``/``int``/``None`` values under exactly these keys
        (units in :data:`METRIC_UNITS`):

        ``pe``, ``rmse`` (eq. (59)); ``r2`` (:func:`r_squared`), ``nse``,
        ``rsr`` (the paper's std ratio, :func:`rsr_std_ratio`),
        ``rsr_hydrology`` (Table 2 and its standard variant); ``mean``,
        ``median``, ``skewness``, ``kurtosis``, ``cv``, ``ci_low``,
        ``ci_high`` (Table 3, on :math:`z_1 = y - y_d`); ``kb_violations``
        (violating samples), ``kb_violation_episodes``,
        ``kb_violation_time`` (s), ``kb_first_violation`` (s or None)
        (:func:`bound_violations`); ``n`` (samples scored), ``t_start``,
        ``t_end`` (first and last scored time).

    Raises
    ------
    ValueError
        For inputs of different lengths, empty or non-finite inputs, a
        non-increasing `t`, ``kb <= 0``, `ci_level` outside (0, 1), a
        malformed window or one selecting fewer than 3 samples.
    """
    ta = _as_1d(t, "t")
    ya = _as_1d(y, "y")
    yda = _as_1d(y_d, "y_d")
    if not (ta.size == ya.size == yda.size):
        raise ValueError(
            "t, y and y_d must have the same length, got "
            f"len(t)={ta.size}, len(y)={ya.size}, len(y_d)={yda.size}"
        )
    _check_time(ta)
    kbf = None if kb is None else _check_kb(kb)
    level = _check_level(ci_level)

    if window is not None:
        try:
            w0, w1 = window
            # None leaves that end open: (0.5, None) is "from 0.5 s to the end"
            t0 = float(ta[0]) if w0 is None else float(w0)
            t1 = float(ta[-1]) if w1 is None else float(w1)
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"window must be a pair (t0, t1) of numbers or None, got {window!r}"
            ) from exc
        if not (math.isfinite(t0) and math.isfinite(t1)) or t0 > t1:
            raise ValueError(f"window must be finite with t0 <= t1, got ({t0}, {t1})")
        sel = (ta >= t0) & (ta <= t1)
        k = int(np.count_nonzero(sel))
        if k < _MIN_SAMPLES:
            raise ValueError(
                f"window ({t0}, {t1}) selects {k} sample(s), at least "
                f"{_MIN_SAMPLES} are required; the data spans t = "
                f"[{float(ta[0])}, {float(ta[-1])}] with {ta.size} samples"
            )
        ta, ya, yda = ta[sel], ya[sel], yda[sel]
    elif ta.size < _MIN_SAMPLES:
        raise ValueError(f"at least {_MIN_SAMPLES} samples are required, got {ta.size}")

    e = ya - yda
    ci_low, ci_high = _ci(e, level)
    samples, episodes, duration, first = (
        (0, 0, 0.0, None) if kbf is None else _violations(ta, e, kbf)
    )

    return {
        "pe": _pe(ya, yda),
        "rmse": _rmse(ya, yda),
        "r2": _r2(ya, yda),
        "nse": _nse(ya, yda),
        "rsr": _rsr_std(ya, yda),
        "rsr_hydrology": _rsr_hyd(ya, yda),
        "mean": float(e.mean()),
        "median": float(np.median(e)),
        "skewness": _skew(e),
        "kurtosis": _kurt(e),
        "cv": _cv(e),
        "ci_low": float(ci_low),
        "ci_high": float(ci_high),
        "kb_violations": samples,
        "kb_violation_episodes": episodes,
        "kb_violation_time": duration,
        "kb_first_violation": first,
        "n": int(ta.size),
        "t_start": float(ta[0]),
        "t_end": float(ta[-1]),
    }
