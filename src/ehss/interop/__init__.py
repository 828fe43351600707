"""Bridges from ehss to other toolkits.

:mod:`ehss.interop.control` turns the plant (5) with the valve (3)-(4) into python-control
systems: the model linearised at an operating point as a ``control.StateSpace`` and the nonlinear
model as a ``control.NonlinearIOSystem``, with Bode, margin and natural-frequency helpers.

Each bridge imports its toolkit itself, so ``import ehss`` (and this package) never imports it;
importing a bridge without its toolkit raises an ImportError that says what to install.
"""
