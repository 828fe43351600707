"""
The scenario files, run
=======================

Every ``examples/*.toml`` scenario read by the loader the command line uses
(:func:`ehss.cli.config.load_scenario`, :func:`ehss.cli.config.load_compare`), simulated and
plotted, as ``ehss simulate FILE`` and ``ehss compare FILE`` would. The docs build runs each
for 0.5 s of simulated time (``EHSS_EXAMPLE_DURATION``, in seconds; unset: each file's own
duration). :ref:`config` documents every field these files may hold.
"""

import os
from pathlib import Path

import ehss
from ehss.cli.config import load_compare, load_scenario
from ehss.reports import plot_comparison

# the examples folder (sphinx-gallery runs a script in its own folder, without __file__)
HERE = Path(globals().get("__file__", "scenario_files.py")).resolve().parent
DURATION = os.environ.get("EHSS_EXAMPLE_DURATION") or ("0.5" if os.environ.get("EHSS_DOCS")
                                                       else None)
SHORT = {"duration": float(DURATION)} if DURATION else None


def window(cfg):
    """The file's metrics window, or the whole of a shortened run."""
    return None if SHORT else cfg.window


def run(name: str):
    """Simulate one ``ehss simulate`` file; its tracking figure."""
    cfg = load_scenario(HERE / name, SHORT)
    result = ehss.simulate(cfg.scenario)
    print(f"{name}: {cfg.scenario.controller.type_name}, {result.duration:.2f} s, "
          f"status {result.status}, PE {result.metrics(window=window(cfg))['pe']:.3g} m")
    return result.plot("tracking")


def compare(name: str):
    """Simulate every ``[[controllers]]`` entry of one ``ehss compare`` file; their errors."""
    cfg = load_compare(HERE / name, SHORT)
    results = {label: ehss.simulate(sc) for label, sc in cfg.scenarios.items()}
    for label, r in results.items():
        print(f"{name} {label}: status {r.status}, PE {r.metrics(window=window(cfg))['pe']:.3g} m")
    return plot_comparison(results, title=name)


# %%
# The paper's ESMO-based OCNCS (Sect. 4 iv), every field spelled out
# ------------------------------------------------------------------
fig_paper = run("paper_esmo_ocncs.toml")

# %%
# The four controllers of Sect. 4 on the paper's scenario
# -------------------------------------------------------
fig_comparison = compare("paper_comparison.toml")

# %%
# The servo valve in the loop, mismatch, friction and a load step
# ---------------------------------------------------------------
fig_bench_like = run("bench_like.toml")

# %%
# The simulated experimental bench (Sect. 4.2): sampled at 1 ms, fed by noisy sensors
# -----------------------------------------------------------------------------------
fig_bench = run("bench.toml")

# %%
# An industrial PID baseline against the OCNCS and the ESMO-OCNCS
# ---------------------------------------------------------------
fig_pid = compare("pid_vs_ocncs.toml")

# %%
# Your own controller: the sliding-mode plug-in of ``custom_controller.py``
# -------------------------------------------------------------------------
# The file names its law as ``law = "custom_controller:SlidingMode"``; the loader imports it
# from beside the file.
fig_custom = run("custom_controller.toml")
