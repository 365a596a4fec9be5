"""Incompressible liquids: fresh water, sea water, lubricating oil and a constant-property record.

Every medium gives, as functions of the temperature T [K] that accept floats, numpy arrays and
CasADi expressions:

- ``cp(T)`` [J/(kg K)] specific heat, ``h(T)`` [J/kg] specific enthalpy (exactly the integral of
  cp from ``T_ref``, where h = 0), ``u(T)`` = h (the p/rho part is neglected: 1 bar in water is
  0.024 K), ``cv(T)`` = cp;
- ``density(T)`` [kg/m3], ``viscosity(T)`` [Pa s] dynamic, ``conductivity(T)`` [W/(m K)].

Densities depend on T only (liquids at the pressures of a cooling circuit); the components treat
the liquid as incompressible and take the density of the fluid that flows (upstream) where a
volume flow or a head is needed.

Sources (each class names its own):

- UNESCO, *Tenth report of the joint panel on oceanographic tables and standards*, Technical
  Papers in Marine Science 36 (1981): the one-atmosphere equation of state of sea water (Millero
  & Poisson 1981) with the pure-water density of Bigg (1967);
- Jamieson, Tudhope, Morris & Cartwright, *Desalination* 7 (1969) 23-30: specific heat of sea
  water, 0-180 degC, 0-180 g/kg (with the coefficient correction b3 = -3.15e-6 given by
  Sharqawy, Lienhard & Zubair, *Desalination and Water Treatment* 16 (2010) 354-380);
- the Vogel equation for the viscosity of water (Viswanath & Natarajan, *Data Book on the
  Viscosity of Liquids*, 1989) and the Isdale (1972) salinity correction as given by Sharqawy et
  al. (2010) eq. 22;
- Ramires, Nieto de Castro et al., *J. Phys. Chem. Ref. Data* 24 (1995) 1377: thermal
  conductivity of water;
- ASTM D341 (Walther's equation) for the viscosity-temperature relation of petroleum oils, and
  Cragoe, *Thermal properties of petroleum products*, US Bureau of Standards Misc. Publ. 97
  (1929) for their specific heat and conductivity.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

T0 = 273.15  #: 0 degC [K]


def _ops(*args):
    return ca if any(isinstance(a, (ca.SX, ca.MX, ca.DM)) for a in args) else np


class LiquidMedium:
    """Interface of an incompressible liquid (subclasses give the property functions).

    ``name`` labels the medium in messages; ``T_ref`` [K] is where h = 0; ``T_min``, ``T_max``
    [K] the range of the correlations.
    """

    name = "liquid"
    T_ref = T0
    T_min, T_max = 273.15, 373.15
    is_liquid = True

    def cp(self, T):
        raise NotImplementedError

    def h(self, T):
        raise NotImplementedError

    def cv(self, T):
        """Specific heat at constant volume [J/(kg K)], equal to cp for an incompressible liquid."""
        return self.cp(T)

    def u(self, T):
        """Specific internal energy [J/kg], equal to h (no p/rho part)."""
        return self.h(T)

    def density(self, T):
        raise NotImplementedError

    def viscosity(self, T):
        raise NotImplementedError

    def conductivity(self, T):
        raise NotImplementedError

    def T_from_h(self, h, T_guess=300.0):
        """Temperature [K] of enthalpy ``h`` [J/kg] (numeric Newton to 1e-10 K)."""
        T = float(T_guess)
        for _ in range(50):
            dT = (float(self.h(T)) - float(h)) / float(self.cp(T))
            T -= dT
            if abs(dT) < 1e-10:
                return T
        raise ValueError(f"{self.name}: T_from_h({h}) did not converge")

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name!r}>"


class ConstantLiquid(LiquidMedium):
    """Constant properties: h = cp (T - T_ref) [J/kg], density ``rho`` [kg/m3].

    The record of Modelica.Thermal.FluidHeatFlow.Media (its default has rho = cp = cv = 1 and
    h = cp T, i.e. ``T_ref`` = 0 K); ``cv`` [J/(kg K)] is the capacity used for storage, as
    there; ``mu`` [Pa s] and ``k`` [W/(m K)] are constant too.
    """

    def __init__(
        self, cp=4184.0, rho=995.586, cv=None, mu=1e-3, k=0.6, T_ref=T0, name="constant liquid"
    ):
        if not (cp > 0 and rho > 0):
            raise ValueError(f"ConstantLiquid {name!r}: need cp > 0 [J/(kg K)] and rho > 0 [kg/m3]")
        self.cp_value, self.rho, self.cv_value = float(cp), float(rho), float(cv or cp)
        self.mu, self.k, self.T_ref, self.name = float(mu), float(k), float(T_ref), name
        self.T_min, self.T_max = 0.0, 1e4

    def cp(self, T):
        return self.cp_value + 0.0 * T

    def cv(self, T):
        return self.cv_value + 0.0 * T

    def h(self, T):
        return self.cp_value * (T - self.T_ref)

    def density(self, T):
        return self.rho + 0.0 * T

    def viscosity(self, T):
        return self.mu + 0.0 * T

    def conductivity(self, T):
        return self.k + 0.0 * T


# ---------------------------------------------------------------------- water and sea water
def unesco_density(T, S=0.0):
    """Density [kg/m3] of sea water at one atmosphere, T [K], practical salinity S [g/kg].

    UNESCO (1981) one-atmosphere equation of state (Millero & Poisson 1981), with t in degC
    (the 0.01 K between IPTS-68 and ITS-90 is below its 3.6e-3 kg/m3 accuracy)::

        rho_w = 999.842594 + 6.793952e-2 t - 9.095290e-3 t^2 + 1.001685e-4 t^3
                - 1.120083e-6 t^4 + 6.536332e-9 t^5                      (Bigg 1967)
        rho = rho_w + (0.824493 - 4.0899e-3 t + 7.6438e-5 t^2 - 8.2467e-7 t^3 + 5.3875e-9 t^4) S
              + (-5.72466e-3 + 1.0227e-4 t - 1.6546e-6 t^2) S^1.5 + 4.8314e-4 S^2

    Range 0-40 degC, 0-42 g/kg (1026.95 kg/m3 at 10 degC and S = 35, 998.21 at 20 degC and
    S = 0, as the UNESCO check values).
    """
    t = T - T0
    rho_w = (
        999.842594
        + 6.793952e-2 * t
        - 9.095290e-3 * t**2
        + 1.001685e-4 * t**3
        - 1.120083e-6 * t**4
        + 6.536332e-9 * t**5
    )
    if isinstance(S, (int, float)) and S == 0.0:
        return rho_w
    A = 0.824493 - 4.0899e-3 * t + 7.6438e-5 * t**2 - 8.2467e-7 * t**3 + 5.3875e-9 * t**4
    B = -5.72466e-3 + 1.0227e-4 * t - 1.6546e-6 * t**2
    return rho_w + A * S + B * S**1.5 + 4.8314e-4 * S**2


def _jamieson(S):
    """Coefficients (A, B, C, D) of cp = 1000 (A + B T68 + C T68^2 + D T68^3), S in g/kg."""
    return (
        5.328 - 9.76e-2 * S + 4.04e-4 * S**2,
        -6.913e-3 + 7.351e-4 * S - 3.15e-6 * S**2,
        9.6e-6 - 1.927e-6 * S + 8.23e-9 * S**2,
        2.5e-9 + 1.666e-9 * S - 7.125e-12 * S**2,
    )


class SeaWater(LiquidMedium):
    """Sea water of salinity ``S`` [g/kg] (35: the open ocean; 0: fresh water).

    - density: UNESCO (1981), :func:`unesco_density`;
    - cp = 1000 (A + B T68 + C T68^2 + D T68^3) [J/(kg K)], T68 = 1.00024 T, coefficients
      quadratic in S (Jamieson et al. 1969, b3 = -3.15e-6 as corrected by Sharqawy et al. 2010);
      4186 J/(kg K) for fresh water and 3993 for S = 35 at 20 degC;
    - h = the exact integral of cp from ``T_ref`` (0 degC);
    - viscosity mu_w = 2.939e-5 exp(507.88 / (T - 149.3)) [Pa s] (Vogel; 1.003e-3 at 20 degC),
      times 1 + A s + B s^2 with s = S/1000, A = 1.541 + 1.998e-2 t - 9.52e-5 t^2,
      B = 7.974 - 7.561e-2 t + 4.724e-4 t^2 (Isdale 1972, Sharqawy et al. 2010 eq. 22);
    - conductivity of water k = 0.6065 (-1.48445 + 4.12292 x - 1.63866 x^2), x = T / 298.15
      (Ramires et al. 1995); no salinity term is applied (sea water at S = 35 is within about
      1 % of fresh water, Sharqawy et al. 2010 §4.6).

    Range 0-40 degC for the density (the others to 100 degC and beyond).
    """

    def __init__(self, S=35.0, name=None):
        if not 0.0 <= S <= 42.0:
            raise ValueError(f"SeaWater: salinity S = {S} g/kg outside the UNESCO range [0, 42]")
        self.S = float(S)
        self.name = name or (f"sea water (S = {S:g} g/kg)" if S else "fresh water")
        self.T_min, self.T_max = 273.15, 313.15 if S else 373.15

    def cp(self, T):
        A, B, C, D = _jamieson(self.S)
        t68 = 1.00024 * T
        return 1000.0 * (A + B * t68 + C * t68**2 + D * t68**3)

    def h(self, T):
        A, B, C, D = _jamieson(self.S)

        def prim(T_):
            x = 1.00024 * T_
            return (A * x + B * x**2 / 2 + C * x**3 / 3 + D * x**4 / 4) / 1.00024

        return 1000.0 * (prim(T) - prim(self.T_ref))

    def density(self, T):
        return unesco_density(T, self.S)

    def viscosity(self, T):
        ops = _ops(T)
        mu_w = 2.939e-5 * ops.exp(507.88 / (T - 149.3))
        if self.S == 0.0:
            return mu_w
        t, s = T - T0, self.S / 1000.0
        A = 1.541 + 1.998e-2 * t - 9.52e-5 * t**2
        B = 7.974 - 7.561e-2 * t + 4.724e-4 * t**2
        return mu_w * (1 + A * s + B * s**2)

    def conductivity(self, T):
        x = T / 298.15
        return 0.6065 * (-1.48445 + 4.12292 * x - 1.63866 * x**2)


def kell_density(T):
    """Density [kg/m3] of air-free water at one atmosphere, 0-150 degC (Kell, *J. Chem. Eng.
    Data* 20 (1975) 97-105, eq. 16), t in degC::

        rho = (999.83952 + 16.945176 t - 7.9870401e-3 t^2 - 46.170461e-6 t^3
               + 105.56302e-9 t^4 - 280.54253e-12 t^5) / (1 + 16.879850e-3 t)

    998.20 kg/m3 at 20 degC, 958.36 at 100 degC (IAPWS-95: 998.21 and 958.35).
    """
    t = T - T0
    num = (
        999.83952
        + 16.945176 * t
        - 7.9870401e-3 * t**2
        - 46.170461e-6 * t**3
        + 105.56302e-9 * t**4
        - 280.54253e-12 * t**5
    )
    return num / (1.0 + 16.879850e-3 * t)


class FreshWater(SeaWater):
    """Fresh water, 0-100 degC: Kell's (1975) density (:func:`kell_density`, valid to 150 degC,
    where the UNESCO polynomial stops at 40 degC), and the S = 0 forms of :class:`SeaWater` for
    cp (Jamieson 1969: 4189 J/(kg K) at 20 degC, 4194 at 80 degC, against 4184 and 4197 of
    IAPWS-95), viscosity (Vogel) and conductivity (Ramires 1995)."""

    def __init__(self, name="fresh water"):
        super().__init__(0.0, name)
        self.T_max = 373.15

    def density(self, T):
        return kell_density(T)


# ---------------------------------------------------------------------- lubricating oil
class LubricatingOil(LiquidMedium):
    """Mineral lubricating oil from its data sheet: density at 15 degC and two viscosities.

    - density rho = rho_15 (1 - alpha (T - 288.15)), alpha = 6.4e-4 1/K (the thermal expansion
      of lubricating oils of density 850-950 kg/m3, ASTM D1250 / API 2540 Table 54);
    - kinematic viscosity by Walther's equation (ASTM D341):
      log10 log10(nu + 0.7) = A - B log10 T, nu in mm2/s, A and B through (40 degC, ``nu_40``)
      and (100 degC, ``nu_100``); mu = rho nu;
    - cp = (1.685 + 3.39e-3 t) / sqrt(d) [kJ/(kg K)], t in degC, d the relative density at
      15.6 degC (Cragoe 1929); h its exact integral from 0 degC;
    - conductivity k = 0.1172 (1 - 5.4e-4 t) / d [W/(m K)] (Cragoe 1929).

    Defaults: an SAE 30 / ISO VG 100 medium-speed engine oil (rho_15 = 890 kg/m3, 100 mm2/s at
    40 degC, 11.5 mm2/s at 100 degC), to be replaced by the oil's data sheet.
    """

    def __init__(self, rho_15=890.0, nu_40=100.0, nu_100=11.5, alpha=6.4e-4, name=None):
        if not (nu_40 > nu_100 > 0 and rho_15 > 0):
            raise ValueError("LubricatingOil: need rho_15 > 0 and nu_40 > nu_100 > 0 [mm2/s]")
        self.rho_15, self.alpha = float(rho_15), float(alpha)
        self.nu_40, self.nu_100 = float(nu_40), float(nu_100)
        T1, T2 = T0 + 40.0, T0 + 100.0
        y1 = math.log10(math.log10(nu_40 + 0.7))
        y2 = math.log10(math.log10(nu_100 + 0.7))
        self.B = (y1 - y2) / (math.log10(T2) - math.log10(T1))
        self.A = y1 + self.B * math.log10(T1)
        self.d = rho_15 / 999.0  # relative density to water at 15.6 degC
        self.name = name or f"lubricating oil ({nu_40:g} mm2/s at 40 degC)"
        self.T_min, self.T_max = 253.15, 423.15

    def cp(self, T):
        return 1000.0 * (1.685 + 3.39e-3 * (T - T0)) / math.sqrt(self.d)

    def h(self, T):
        t, tr = T - T0, self.T_ref - T0
        return 1000.0 * (1.685 * (t - tr) + 3.39e-3 / 2 * (t**2 - tr**2)) / math.sqrt(self.d)

    def density(self, T):
        return self.rho_15 * (1.0 - self.alpha * (T - 288.15))

    def kinematic_viscosity(self, T):
        """nu [m2/s] by Walther's equation (ASTM D341)."""
        ops = _ops(T)
        nu_cst = 10.0 ** (10.0 ** (self.A - self.B * ops.log10(T))) - 0.7
        return 1e-6 * nu_cst

    def viscosity(self, T):
        return self.density(T) * self.kinematic_viscosity(T)

    def conductivity(self, T):
        return 0.1172 * (1.0 - 5.4e-4 * (T - T0)) / self.d
