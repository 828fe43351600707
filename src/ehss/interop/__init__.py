"""Bridges from ehss to other toolkits.

:mod:`ehss.interop.control` turns the plant (5) with the valve (3)-(4) into python-control
systems: the model linearised at an operating point as a ``control.StateSpace`` and the nonlinear
model as a ``control.NonlinearIOSystem``, with Bode, margin and natural-frequency helpers; and
the closed loop of a scenario: its observer and controller as ``NonlinearIOSystem`` s over the
compiled laws, wired by ``control.interconnect``, linearised (poles, the loop transfer at the
plant input and its margins, the observer's error dynamics).

Each bridge imports its toolkit itself, so ``import ehss`` (and this package) never imports it;
importing a bridge without its toolkit raises an ImportError that says what to install.
"""
