"""Observers: the ESMO with saturation functions (29) (and its RABC copy (57)), the ESMO with
sign functions (8) and a linear ESO. The maths is in :mod:`ehss.observers.laws`.

Presets carry the paper's gains: ``ESMO.paper_simulation()`` (Sect. 4 iv simulation: L1 = 70,
L2 = 5e3, L3 = 9e9, L4 = 400, L5 = 200, delta_1 = delta_2 = 0.01, delta_3 = 0.05) and
``ESMO.paper_experiment()`` = ``ESMO.paper_rabc()`` (L1 = 5, L2 = 0.8, L3 = 30, L4 = 45,
L5 = 4e9, delta_1 = 0.001, delta_2 = 0.003, delta_3 = 0.0005; Sect. 4 iii and iv experiment).
"""

from __future__ import annotations

from dataclasses import dataclass

from ehss import _layout as L
from ehss._validate import choice, positive


@dataclass(frozen=True)
class Observer:
    kind = L.OBS_NONE
    type_name = "none"

    @staticmethod
    def registry() -> dict[str, type]:
        return {c.type_name: c for c in (ESMO, ESMOSign, ESO)}

    def pack(self, P, I):
        I[L.I_OBS] = self.kind


@dataclass(frozen=True)
class ESMO(Observer):
    """Extended sliding mode observer with saturation functions, (29); also (57)."""

    L1: float = 70.0
    L2: float = 5.0e3
    L3: float = 9.0e9
    L4: float = 400.0
    L5: float = 200.0
    delta1: float = 0.01
    delta2: float = 0.01
    delta3: float = 0.05
    kind = L.OBS_ESMO_SAT
    type_name = "ESMO"

    def __post_init__(self):
        for n in ("L1", "L2", "L3", "L4", "L5", "delta1", "delta2", "delta3"):
            positive(n, getattr(self, n))

    @classmethod
    def paper_simulation(cls) -> ESMO:
        """Gains of the ESMO-based OCNCS in the simulation study (Sect. 4 iv)."""
        return cls()

    @classmethod
    def paper_rabc(cls) -> ESMO:
        """Gains of (57) for the ESMO-based RABC (Sect. 4 iii)."""
        return cls(L1=5.0, L2=0.8, L3=30.0, L4=45.0, L5=4e9, delta1=0.001, delta2=0.003,
                   delta3=0.0005)

    paper_experiment = paper_rabc

    def pack(self, P, I):
        super().pack(P, I)
        P[L.P_L1:L.P_L5 + 1] = (self.L1, self.L2, self.L3, self.L4, self.L5)
        P[L.P_D1:L.P_D3 + 1] = (self.delta1, self.delta2, self.delta3)


@dataclass(frozen=True)
class ESMOSign(Observer):
    """ESMO with sign functions (8), signs corrected to agree with (9) unless
    ``signs='paper'``; needs a velocity signal (the true x_2 or differentiated x_1)."""

    L1: float = 70.0
    L2: float = 5.0e3
    L3: float = 9.0e9
    L4: float = 400.0
    L5: float = 200.0
    signs: str = "corrected"
    kind = L.OBS_ESMO_SIGN
    type_name = "ESMOSign"

    def __post_init__(self):
        for n in ("L1", "L2", "L3", "L4", "L5"):
            positive(n, getattr(self, n))
        choice("signs", self.signs, ("corrected", "paper"))

    def pack(self, P, I):
        super().pack(P, I)
        P[L.P_L1:L.P_L5 + 1] = (self.L1, self.L2, self.L3, self.L4, self.L5)
        if self.signs == "paper":
            I[L.I_OBS_SIGNS] = 1


@dataclass(frozen=True)
class ESO(Observer):
    """Linear extended state observer (bandwidth parameterisation): position chain
    (s + omega)^3, pressure chain (s + omega_p)^2."""

    omega: float = 1000.0
    omega_p: float = 2000.0
    kind = L.OBS_ESO
    type_name = "ESO"

    def __post_init__(self):
        positive("omega", self.omega, "rad/s")
        positive("omega_p", self.omega_p, "rad/s")

    def pack(self, P, I):
        super().pack(P, I)
        P[L.P_ESO_W] = self.omega
        P[L.P_ESO_WP] = self.omega_p


__all__ = ["ESMO", "ESO", "ESMOSign", "Observer"]
