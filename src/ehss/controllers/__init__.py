"""Controllers of the paper's comparison (Sect. 4 i-iv) and a PID baseline, one file each.

Each class is a frozen, validated set of gains and options with its compiled law beside it:
:mod:`~ehss.controllers.bc`, :mod:`~ehss.controllers.ocncs` (31), :mod:`~ehss.controllers.rabc`
(57)-(58), :mod:`~ehss.controllers.pid`; the backstepping chain they share is
:mod:`~ehss.controllers.backstepping`, the options and slots every controller has
:mod:`~ehss.controllers.base`. Presets: ``BC.paper_simulation()``, ``BC.paper_experiment()``,
``OCNCS.paper_simulation()`` ... (gains of Sect. 4). The proposed ESMO-based OCNCS is
``OCNCS(use_estimates=True)`` fed by :class:`ehss.observers.ESMO`; see
:func:`ehss.paper.scenarios.paper_setup` for the four configurations of the paper.

A controller of your own is one file (:mod:`ehss.plugins`); the built-ins register in the
order imported here, which gives their dispatch codes.
"""

from __future__ import annotations

from ehss.controllers.base import DERIVATIVES, FEEDS, Controller, register, registered
from ehss.controllers.bc import BC
from ehss.controllers.ocncs import OCNCS
from ehss.controllers.rabc import RABC

from ehss.controllers.pid import PID  # isort: skip (registration order: BC, OCNCS, RABC, PID)

#: The built-in controllers, by dispatch code (index 0: none).
BUILTIN = tuple(registered())

__all__ = ["BC", "BUILTIN", "OCNCS", "PID", "RABC", "Controller", "DERIVATIVES", "FEEDS",
           "register", "registered"]
