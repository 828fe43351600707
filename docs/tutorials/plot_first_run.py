"""
A first closed-loop run
=======================

The paper's ESMO-based OCNCS tracking ``y_d = 0.01 sin(2 pi t)`` m, scored by the metrics of
Tables 2-3. The docs build runs it for 0.5 s (``EHSS_DOCS``); run it yourself for the paper's
5 s.
"""

import os

import ehss

duration = 0.5 if os.environ.get("EHSS_DOCS") else 5.0
scenario = ehss.paper_setup("ESMO-OCNCS", sim=ehss.SimSettings(duration=duration))
result = ehss.simulate(scenario)
print(result.status, f"{result.duration:.2f} s simulated")

# %%
# The tracking and its error; ``Result.plot`` returns a matplotlib figure.
fig = result.plot("tracking")

# %%
# The scores of Tables 2-3 over the run.
metrics = result.metrics()
print({k: f"{metrics[k]:.3g}" for k in ("pe", "rmse", "r2")})
