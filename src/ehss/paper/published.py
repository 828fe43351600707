"""The paper's published values: Tables 2-3 (simulation study) and Tables 4-5 (experimental
study) with their column keys and labels, and what the text states beside them (whether
|z_1| < k_b held, the reference, the experimental PE ranking). Nothing here is computed.
"""

from __future__ import annotations

from ehss.metrics import ERROR_STATISTICS_KEYS, FIT_KEYS, METRIC_LABELS

__all__ = [
    "CONTROLLERS",
    "KEY_LABELS",
    "PAPER_KB_HELD",
    "PAPER_RANKING",
    "PAPER_REFERENCE",
    "PAPER_TABLES",
    "PAPER_TABLES_EXPERIMENT",
    "TABLE2_KEYS",
    "TABLE3_KEYS",
    "TABLE4_KEYS",
    "TABLE5_KEYS",
]

#: The paper's four controllers, in the order of its tables.
CONTROLLERS = ("BC", "OCNCS", "ESMO-RABC", "ESMO-OCNCS")

#: The columns of Tables 2 and 4 (the fit indicators) and of Tables 3 and 5 (the error
#: statistics), in the paper's order, and their headers with units: those of
#: :mod:`ehss.metrics`, which computes them.
TABLE2_KEYS: tuple[str, ...] = FIT_KEYS
TABLE3_KEYS: tuple[str, ...] = ERROR_STATISTICS_KEYS
TABLE4_KEYS: tuple[str, ...] = FIT_KEYS
TABLE5_KEYS: tuple[str, ...] = ERROR_STATISTICS_KEYS
KEY_LABELS: dict[str, str] = METRIC_LABELS

#: Table 2 and Table 3 as published (simulation study); CI as (low, high).
PAPER_TABLES = {
    "BC": dict(pe=0.0022, rmse=0.0015, r2=0.9996, nse=0.9512, rsr=1.2176, mean=-2.485e-6,
               median=-3.782e-5, skewness=0.0048, kurtosis=1.4999, cv=-620.142,
               ci_low=-7.0394e-5, ci_high=6.3405e-5),
    "OCNCS": dict(pe=4.0509e-5, rmse=2.8648e-5, r2=0.9998, nse=0.9914, rsr=0.9951,
                  mean=3.5243e-9, median=5.1693e-8, skewness=-3.5834e-4, kurtosis=1.4999,
                  cv=8.1309e3, ci_low=-1.2133e-6, ci_high=1.2765e-6),
    "ESMO-RABC": dict(pe=3.1136e-5, rmse=2.2011e-5, r2=1.0, nse=1.0, rsr=1.0031,
                      mean=2.2138e-10, median=5.1729e-8, skewness=-3.0169e-5, kurtosis=1.5007,
                      cv=9.9451e4, ci_low=-9.294e-7, ci_high=9.8403e-7),
    "ESMO-OCNCS": dict(pe=1.9471e-5, rmse=1.3766e-5, r2=1.0, nse=1.0, rsr=0.9981,
                       mean=1.4018e-9, median=1.454e-9, skewness=-3.0159e-4, kurtosis=1.5005,
                       cv=9.8227e3, ci_low=-5.8447e-7, ci_high=5.8445e-7),
}
for _row in PAPER_TABLES.values():
    _row["kb_violations"] = None  # the paper reports no count (Figs 3-6 show BC exceeds k_b)

#: Whether |z_1| < k_b held in the paper's simulation (Sect. 4.1 on Figs 3-6): the BC "can't
#: constrain the tracking error within k_b = 0.001 m", the OCNCS "robustly confines" it and the
#: two ESMO-based laws track within a few 1e-5 m (Table 2).
PAPER_KB_HELD = {"BC": False, "OCNCS": True, "ESMO-RABC": True, "ESMO-OCNCS": True}

#: The reference amplitude [m] and frequency [Hz] of Sect. 4 (y_d = 0.01 sin(2 pi t)).
PAPER_REFERENCE = (0.01, 1.0)

#: Tables 4 and 5 as published (experimental study); CI as (low, high).
PAPER_TABLES_EXPERIMENT = {
    "BC": dict(pe=0.0015, rmse=7.0124e-4, r2=0.9925, nse=0.9902, rsr=1.0153,
               mean=-3.1117e-4, median=-3.0722e-4, skewness=-0.1066, kurtosis=1.7345, cv=2.02,
               ci_low=-3.3831e-4, ci_high=-2.8341e-4),
    "OCNCS": dict(pe=4.6075e-4, rmse=2.3704e-4, r2=0.9992, nse=0.9989, rsr=1.0035,
                  mean=-1.3154e-4, median=-1.298e-4, skewness=-0.0173, kurtosis=1.5474,
                  cv=1.4995, ci_low=-1.4062e-4, ci_high=-1.2277e-4),
    "ESMO-RABC": dict(pe=1.1513e-4, rmse=5.323e-5, r2=1.0, nse=0.999, rsr=1.0045,
                      mean=5.7202e-6, median=5.6463e-6, skewness=-0.0209, kurtosis=1.1874,
                      cv=9.2542, ci_low=3.4615e-6, ci_high=7.8823e-6),
    "ESMO-OCNCS": dict(pe=9.6837e-5, rmse=3.7659e-5, r2=1.0, nse=1.0, rsr=1.0033,
                       mean=-2.0344e-5, median=-1.5603e-5, skewness=-0.218, kurtosis=1.9164,
                       cv=-1.5581, ci_low=-2.17e-5, ci_high=-1.9016e-5),
}
for _row in PAPER_TABLES_EXPERIMENT.values():
    _row["kb_violations"] = None  # not reported (Fig. 9 shows the BC leaves k_b)


#: The paper's PE ranking, best first (Table 4).
PAPER_RANKING = ("ESMO-OCNCS", "ESMO-RABC", "OCNCS", "BC")
