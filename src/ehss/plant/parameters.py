"""Hydraulic parameters of the EHSS (Table 1 of the paper) and the derived constants of (5).

All values are SI. The derived constants theta_1..theta_5 are computed properties, never stored:

.. math::

    \\theta_1 = A_p/m,\\quad \\theta_2 = B_p/m,\\quad \\theta_3 = 4 A_p \\beta_e / V_t,\\quad
    \\theta_4 = 4 C_{il} \\beta_e / V_t,\\quad \\theta_5 = 4 \\beta_e / V_t

Table 1 prints the leakage coefficient as ``C_ul``; it is the total leakage coefficient
``C_il`` of (2). Table 1 lists ``p_s = 8 MPa`` below the valve's rated drop ``Delta p_r = 21 MPa``;
both are used as printed.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace

from ehss.core.validate import positive
from ehss.errors import ParameterError

_UNITS = {
    "A_p": "m^2",
    "m": "kg",
    "B_p": "N s/m",
    "C_il": "m^3/(s Pa)",
    "V_t": "m^3",
    "beta_e": "Pa",
    "p_s": "Pa",
    "u_max": "V",
    "dp_r": "Pa",
    "Q_r": "m^3/s",
}


@dataclass(frozen=True)
class HydraulicParameters:
    """Physical parameters of the valve-controlled cylinder, SI units (Table 1).

    Parameters
    ----------
    A_p : float
        Effective piston area [m^2].
    m : float
        Load mass [kg].
    B_p : float
        Viscous damping coefficient [N s/m].
    C_il : float
        Total leakage coefficient [m^3/(s Pa)].
    V_t : float
        Total volume of the two chambers [m^3].
    beta_e : float
        Effective bulk modulus of the oil [Pa].
    p_s : float
        Supply pressure [Pa].
    u_max : float
        Maximum valve control voltage [V].
    dp_r : float
        Rated load pressure drop of the servo valve [Pa].
    Q_r : float
        Rated flow of the servo valve [m^3/s].
    """

    A_p: float = 1.88e-3
    m: float = 500.0
    B_p: float = 7500.0
    C_il: float = 6.9e-13
    V_t: float = 0.38e-3
    beta_e: float = 6.9e8
    p_s: float = 8e6
    u_max: float = 10.0
    dp_r: float = 21e6
    Q_r: float = 30e-3 / 60.0

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "C_il":
                # leakage may be zero (ideal cylinder) but not negative
                from ehss.core.validate import nonnegative

                object.__setattr__(self, f.name, nonnegative(f.name, v, _UNITS[f.name]))
            else:
                object.__setattr__(self, f.name, positive(f.name, v, _UNITS[f.name]))

    # -- derived constants of (5) -------------------------------------------------------------
    @property
    def theta1(self) -> float:
        """theta_1 = A_p / m [m^2/kg] (5)."""
        return self.A_p / self.m

    @property
    def theta2(self) -> float:
        """theta_2 = B_p / m [1/s] (5)."""
        return self.B_p / self.m

    @property
    def theta3(self) -> float:
        """theta_3 = 4 A_p beta_e / V_t [Pa/m] (5)."""
        return 4.0 * self.A_p * self.beta_e / self.V_t

    @property
    def theta4(self) -> float:
        """theta_4 = 4 C_il beta_e / V_t [1/s] (5)."""
        return 4.0 * self.C_il * self.beta_e / self.V_t

    @property
    def theta5(self) -> float:
        """theta_5 = 4 beta_e / V_t [Pa/m^3] (5)."""
        return 4.0 * self.beta_e / self.V_t

    @property
    def thetas(self) -> tuple[float, float, float, float, float]:
        return (self.theta1, self.theta2, self.theta3, self.theta4, self.theta5)

    @property
    def natural_frequency(self) -> float:
        """Hydraulic natural frequency omega_h = sqrt(theta_1 theta_3)
        = sqrt(4 beta_e A_p^2/(V_t m)) [rad/s]."""
        return math.sqrt(self.theta1 * self.theta3)

    @property
    def valve_gain(self) -> float:
        """K_q = Q_r / (u_max sqrt(dp_r)) [m^3/(s V sqrt(Pa))], so that (4) reads
        Q_L = K_q u sqrt(p_s - sign(u) p_L); it equals C_d w k_sv / sqrt(rho) of (3)."""
        return self.Q_r / (self.u_max * math.sqrt(self.dp_r))

    # -- construction helpers -----------------------------------------------------------------
    @classmethod
    def table1(cls) -> HydraulicParameters:
        """The key hydraulic parameters of Table 1."""
        return cls()

    def scaled(self, **factors: float) -> HydraulicParameters:
        """A copy with parameters multiplied by factors, e.g. ``scaled(beta_e=0.8, B_p=1.2)``.

        Used for parameter mismatch between the true plant and the controller's nominal model.
        """
        unknown = set(factors) - {f.name for f in fields(self)}
        if unknown:
            raise ParameterError(
                f"unknown parameter(s) {sorted(unknown)}; valid names: "
                f"{[f.name for f in fields(self)]}",
                field=sorted(unknown)[0],
            )
        new = {}
        for k, f in factors.items():
            positive(f"mismatch factor for {k}", f)
            new[k] = getattr(self, k) * float(f)
        return replace(self, **new)

    def to_dict(self) -> dict:
        return asdict(self)

    @staticmethod
    def units() -> dict[str, str]:
        return dict(_UNITS)
