"""Observers: the ESMO with saturation functions (29) (and its RABC copy (57)), the ESMO with
sign functions (8) and a linear ESO, one file each (:mod:`~ehss.observers.esmo`,
:mod:`~ehss.observers.esmo_sign`, :mod:`~ehss.observers.eso`); what they share is
:mod:`~ehss.observers.base`.

Presets carry the paper's gains: ``ESMO.paper_simulation()`` (Sect. 4 iv simulation: L1 = 70,
L2 = 5e3, L3 = 9e9, L4 = 400, L5 = 200, delta_1 = delta_2 = 0.01, delta_3 = 0.05) and
``ESMO.paper_experiment()`` = ``ESMO.paper_rabc()`` (L1 = 5, L2 = 0.8, L3 = 30, L4 = 45,
L5 = 4e9, delta_1 = 0.001, delta_2 = 0.003, delta_3 = 0.0005; Sect. 4 iii and iv experiment).
"""

from __future__ import annotations

from ehss.observers.base import Observer, register, registered
from ehss.observers.esmo import ESMO
from ehss.observers.esmo_sign import ESMOSign

from ehss.observers.eso import ESO  # isort: skip (registration order: ESMO, ESMOSign, ESO)

#: The built-in observers, by dispatch code (index 0: none).
BUILTIN = tuple(registered())

__all__ = ["BUILTIN", "ESMO", "ESO", "ESMOSign", "Observer", "register", "registered"]
