"""Thermodynamic properties of the working media of a marine diesel engine.

All quantities are SI: temperature T [K], pressure p [Pa], specific (per unit mass) enthalpy h and
internal energy u [J/kg], specific heats cp, cv, gas constant R and entropy s [J/(kg K)], mass
fractions [kg/kg], molar masses [kg/mol].

Every property function works identically on Python floats, numpy arrays (elementwise, numpy
output) and CasADi ``SX`` / ``MX`` / ``DM`` expressions (scalars or column vectors), so the same
code serves numeric post-processing and the symbolic equations of the components. Only arithmetic
and CasADi-compatible elementary functions (``log``, ``tanh``) are used; a small dispatch helper
picks ``casadi.<f>`` for CasADi arguments and ``numpy.<f>`` otherwise. Do not mix numpy arrays and
CasADi symbols in one call.

Contents
--------
- :class:`Species`: NASA 7-coefficient polynomials (two temperature ranges joined at 1000 K by a
  smooth blend, see below) for N2, O2, Ar, CO2, H2O (module constants :data:`N2` ...).
- :class:`IdealGasMixture`: fixed-composition ideal-gas mixture (mass-fraction mixing).
- :func:`dry_air`: standard dry air.
- :class:`Fuel` and :func:`stoichiometric_products`: liquid hydrocarbon CxHy and its burnt gas.
- :class:`AirBurntGas`: the engine gas, a mixture of dry air and stoichiometric combustion products
  whose composition is one scalar ``xb`` [kg/kg], the burnt-gas mass fraction (the composition
  stream variable ``xb_outflow`` of the fluid port).
- :func:`constant_property_medium`: a calorically perfect gas with the same interface (tests,
  analytic checks).

Enthalpy reference convention (important)
-----------------------------------------
The NASA polynomials give the *absolute* enthalpy: standard enthalpy of formation at 298.15 K plus
sensible enthalpy. Here the **primary enthalpy** ``h(T)`` returned by every medium, and used by
the components (and carried as ``h_outflow`` on fluid ports), is the **sensible enthalpy**
referenced to T_REF = 298.15 K::

    h(T) = h_sensible(T) = h_abs(T) - h_abs(298.15 K),    so h(298.15 K) = 0 for every composition.

The chemical energy of the fuel is therefore *not* contained in ``h``: the engine (combustion)
model adds it explicitly as ``m_fuel_burnt * LHV`` (:attr:`Fuel.lower_heating_value`). Using the
absolute enthalpy together with an LHV heat release would count the heat of combustion twice
(once through the formation enthalpies of CO2 and H2O, once through the LHV). ``h_absolute`` is
still provided for checks (e.g. computing a heating value from formation enthalpies). Internal
energy follows as ``u(T) = h(T) - R T`` with the sensible h (ideal gas, u = h - p v). The
sensible enthalpy of the injected liquid fuel itself is not part of these media; the combustion
model accounts for it if it matters.

Entropy
-------
``s0(T)`` [J/(kg K)] is the standard-state entropy function at P_REF = 1e5 Pa of the mixture
(mass-weighted species values, NASA absolute entropies), *without* the entropy of mixing (a constant
for a fixed composition, and nonlinear in ``xb``, which is why it is left out). It is meant for
processes at fixed composition, e.g. an isentropic compression from (T1, p1) to (T2, p2) solves
``s0(T2) - s0(T1) = R ln(p2 / p1)``; ``s(T, p) = s0(T) - R ln(p / P_REF)``.

Range switch at 1000 K (smooth blend)
-------------------------------------
The two NASA ranges are joined at T_mid = 1000 K. The printed coefficients are continuous in cp, h
and s at T_mid only to about 1e-6 relative, and dcp/dT jumps by up to ~20 % (O2), which would give
Newton-type solvers a kink. The dimensionless enthalpy is therefore blended with a logistic weight::

    w(T)   = 1 / (1 + exp(-(T - T_mid) / d)) = (1 + tanh((T - T_mid) / (2 d))) / 2,  d = BLEND_WIDTH
    h/R    = (1 - w) H_low(T) + w H_high(T)
    cp/R   = d(h/R)/dT = (1 - w) cp_low + w cp_high + w'(T) (H_high - H_low)
    s0/R   = (1 - w) S_low(T) + w S_high(T)

with d = BLEND_WIDTH = 5 K, i.e. 98.2 % of the transition within T_mid +- 20 K (``tanh`` is used as
the overflow-free form of the logistic function). The blended functions are infinitely smooth
(C-infinity, in particular C1 in cp) and cp is *exactly* dh/dT. Errors introduced (verified in
``tests/test_media.py``): cp deviates from the unblended piecewise polynomial by < 1e-4 relative
for all five species (requirement: < 0.1 %); ds0/dT deviates from cp/T by < 1e-4 relative inside
the band. Outside the band both effects decay like exp(-|T - T_mid| / d) (below 1e-12 relative
beyond +-150 K).

Temperature from enthalpy
-------------------------
``T_from_h`` / ``T_from_u`` invert h(T) / u(T) numerically by Newton iteration on floats and numpy
arrays. There is deliberately no symbolic inverse: in the equation-based models the components keep
T as an unknown and state ``h == medium.h(T, xb)`` as an equation, which the solver handles.

References
----------
- B. J. McBride, S. Gordon, M. A. Reno: "Coefficients for calculating thermodynamic and transport
  properties of individual species", NASA TM-4513, 1993 (the 7-coefficient polynomial form).
- NASA 7-coefficient polynomials, GRI-Mech 3.0 thermo data (Burcat): G. P. Smith et al.,
  GRI-Mech 3.0, http://combustion.berkeley.edu/gri-mech/version30/ (file ``thermo30.dat``),
  coefficients largely from A. Burcat's thermochemical database.
- J. B. Heywood: "Internal Combustion Engine Fundamentals", McGraw-Hill, 1988, ch. 3-4
  (stoichiometry, burnt-gas mixtures).
- Y. A. Çengel, M. A. Boles: "Thermodynamics: An Engineering Approach", Table A-2 (ideal-gas cp
  of air), used for the validation tests.

Size (about 950 lines): the property models (species polynomials, ideal-gas mixture, fuel, air
and burnt gas, constant-property media) share the float/numpy/CasADi dispatch and the species
data; a medium is one interface (ThermoMedium) with its implementations next to it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Protocol, TypeAlias

import casadi as ca
import numpy as np

__all__ = [
    "AR",
    "ATOMIC_MASS",
    "BLEND_WIDTH",
    "CO2",
    "H2O",
    "N2",
    "O2",
    "P_REF",
    "R_UNIVERSAL",
    "SPECIES",
    "T_REF",
    "AirBurntGas",
    "ConstantPropertyMedium",
    "Fuel",
    "IdealGasMixture",
    "Species",
    "ThermoMedium",
    "burnt_fraction_from_fuel_air_ratio",
    "constant_property_medium",
    "dry_air",
    "fuel_air_ratio_from_burnt_fraction",
    "nasa7_cp_over_R",
    "nasa7_h_over_RT",
    "nasa7_s0_over_R",
    "stoichiometric_products",
]

Value: TypeAlias = float | np.ndarray | ca.SX | ca.MX | ca.DM
"""A property argument or result: float, numpy array, or CasADi expression."""

R_UNIVERSAL = 8.314462618
"""Molar gas constant [J/(mol K)] (CODATA 2018, exact in the 2019 SI)."""

T_REF = 298.15
"""Reference temperature [K] of the sensible enthalpy, h(T_REF) = 0."""

P_REF = 1.0e5
"""Standard-state pressure [Pa] of the entropy function s0 (NASA/Burcat convention, 1 bar)."""

BLEND_WIDTH = 5.0
"""Logistic scale [K] of the blend between the NASA ranges; transition band is about +-4x this."""

ATOMIC_MASS = {"C": 12.011e-3, "H": 1.008e-3, "O": 15.999e-3, "N": 14.007e-3, "Ar": 39.948e-3}
"""Standard atomic weights [kg/mol] (IUPAC conventional/abridged values)."""

_CASADI_TYPES = (ca.SX, ca.MX, ca.DM)

# --------------------------------------------------------------------------------------------------
# Backend dispatch: casadi functions for casadi arguments, numpy functions otherwise.


def _is_symbolic(x: object) -> bool:
    """True if ``x`` is a CasADi matrix type (SX, MX or DM)."""
    return isinstance(x, _CASADI_TYPES)


def _numeric(x: Value) -> Value:
    """Return CasADi input unchanged; convert anything else to a float numpy array (0-d for
    scalars, so that arithmetic on it yields numpy float scalars, and lists work too)."""
    return x if _is_symbolic(x) else np.asarray(x, dtype=float)


def _log(x: Value) -> Value:
    """Natural logarithm, dispatched to ``casadi.log`` or ``numpy.log``."""
    return ca.log(x) if _is_symbolic(x) else np.log(x)


def _tanh(x: Value) -> Value:
    """Hyperbolic tangent, dispatched to ``casadi.tanh`` or ``numpy.tanh``."""
    return ca.tanh(x) if _is_symbolic(x) else np.tanh(x)


def _like(value: float, *shape_args: Value) -> Value:
    """Constant ``value`` broadcast to the type and shape of the arguments: value + 0*arg."""
    result: Value = value
    for arg in shape_args:
        result = result + 0.0 * _numeric(arg)
    return result


# --------------------------------------------------------------------------------------------------
# NASA 7-coefficient polynomials (a single temperature range).


def nasa7_cp_over_R(a: tuple[float, ...], T: Value) -> Value:
    """Dimensionless heat capacity of one NASA range [-].

    cp/R = a1 + a2 T + a3 T^2 + a4 T^3 + a5 T^4 (McBride et al., NASA TM-4513).

    ``a``: the 7 coefficients a1..a7 of the range; ``T`` [K].
    """
    T = _numeric(T)
    return a[0] + T * (a[1] + T * (a[2] + T * (a[3] + T * a[4])))


def _nasa7_h_over_R(a: tuple[float, ...], T: Value) -> Value:
    """h/R [K] of one NASA range: a1 T + a2 T^2/2 + a3 T^3/3 + a4 T^4/4 + a5 T^5/5 + a6."""
    return a[5] + T * (a[0] + T * (a[1] / 2 + T * (a[2] / 3 + T * (a[3] / 4 + T * a[4] / 5))))


def nasa7_h_over_RT(a: tuple[float, ...], T: Value) -> Value:
    """Dimensionless absolute enthalpy of one NASA range [-].

    h/(RT) = a1 + a2 T/2 + a3 T^2/3 + a4 T^3/4 + a5 T^4/5 + a6/T (NASA TM-4513).

    ``a``: the 7 coefficients a1..a7 of the range; ``T`` [K].
    """
    T = _numeric(T)
    return _nasa7_h_over_R(a, T) / T


def nasa7_s0_over_R(a: tuple[float, ...], T: Value) -> Value:
    """Dimensionless standard-state entropy of one NASA range [-].

    s0/R = a1 ln T + a2 T + a3 T^2/2 + a4 T^3/3 + a5 T^4/4 + a7 (NASA TM-4513).

    ``a``: the 7 coefficients a1..a7 of the range; ``T`` [K].
    """
    T = _numeric(T)
    return a[0] * _log(T) + a[6] + T * (a[1] + T * (a[2] / 2 + T * (a[3] / 3 + T * a[4] / 4)))


def _blend_weight(T: Value, T_mid: float) -> tuple[Value, Value]:
    """Logistic weight of the high range and its derivative.

    w = 1 / (1 + exp(-(T - T_mid)/d)) = (1 + tanh((T - T_mid)/(2 d)))/2 [-],
    dw/dT = w (1 - w) / d [1/K], with d = BLEND_WIDTH [K].
    """
    w = 0.5 * (1.0 + _tanh((T - T_mid) / (2.0 * BLEND_WIDTH)))
    return w, w * (1.0 - w) / BLEND_WIDTH


# --------------------------------------------------------------------------------------------------
# Species


@dataclass(frozen=True)
class Species:
    """An ideal-gas species with NASA 7-coefficient polynomials in two temperature ranges.

    ``name``: chemical formula; ``molar_mass`` [kg/mol]; ``coeffs_low`` / ``coeffs_high``: the 7
    coefficients a1..a7 for T_low..T_mid and T_mid..T_high; ``T_low``, ``T_mid``, ``T_high`` [K]:
    validity limits and switch temperature of the data set (outside them the polynomials are
    extrapolated); ``source``: data reference. The two ranges are blended smoothly around T_mid
    (see module docstring), so all properties are C-infinity functions of T.
    """

    name: str
    molar_mass: float
    coeffs_low: tuple[float, ...] = field(repr=False)
    coeffs_high: tuple[float, ...] = field(repr=False)
    T_low: float
    T_mid: float
    T_high: float
    source: str = field(
        default="NASA 7-coefficient polynomials, GRI-Mech 3.0 thermo data (Burcat)", repr=False
    )

    def __post_init__(self) -> None:
        if len(self.coeffs_low) != 7 or len(self.coeffs_high) != 7:
            raise ValueError(f"{self.name}: NASA polynomials need 7 coefficients per range")
        if self.molar_mass <= 0:
            raise ValueError(f"{self.name}: molar mass must be positive [kg/mol]")

    @property
    def R(self) -> float:
        """Specific gas constant R_i = R_UNIVERSAL / M_i [J/(kg K)]."""
        return R_UNIVERSAL / self.molar_mass

    def h_over_R(self, T: Value) -> Value:
        """Blended absolute enthalpy over R [K]: (1 - w) H_low(T) + w H_high(T)."""
        T = _numeric(T)
        w, _ = _blend_weight(T, self.T_mid)
        h_low = _nasa7_h_over_R(self.coeffs_low, T)
        return h_low + w * (_nasa7_h_over_R(self.coeffs_high, T) - h_low)

    def h_over_RT(self, T: Value) -> Value:
        """Dimensionless absolute enthalpy h/(R T) [-] (blended NASA polynomial); ``T`` [K]."""
        T = _numeric(T)
        return self.h_over_R(T) / T

    def cp_over_R(self, T: Value) -> Value:
        """Dimensionless heat capacity cp/R [-], the exact T-derivative of :meth:`h_over_R`.

        cp/R = (1 - w) cp_low + w cp_high + (dw/dT) (H_high - H_low); ``T`` [K].
        """
        T = _numeric(T)
        w, dw_dT = _blend_weight(T, self.T_mid)
        cp_low = nasa7_cp_over_R(self.coeffs_low, T)
        cp_high = nasa7_cp_over_R(self.coeffs_high, T)
        delta_h = _nasa7_h_over_R(self.coeffs_high, T) - _nasa7_h_over_R(self.coeffs_low, T)
        return cp_low + w * (cp_high - cp_low) + dw_dT * delta_h

    def s0_over_R(self, T: Value) -> Value:
        """Dimensionless standard-state entropy s0/R [-] at P_REF: (1 - w) S_low + w S_high."""
        T = _numeric(T)
        w, _ = _blend_weight(T, self.T_mid)
        s_low = nasa7_s0_over_R(self.coeffs_low, T)
        return s_low + w * (nasa7_s0_over_R(self.coeffs_high, T) - s_low)

    def cp(self, T: Value) -> Value:
        """Specific heat at constant pressure cp = R_i (cp/R) [J/(kg K)]; ``T`` [K]."""
        return self.R * self.cp_over_R(T)

    def h_absolute(self, T: Value) -> Value:
        """Absolute specific enthalpy (formation at 298.15 K + sensible) [J/kg]; ``T`` [K]."""
        return self.R * self.h_over_R(T)

    def h_sensible(self, T: Value) -> Value:
        """Sensible specific enthalpy h_abs(T) - h_abs(T_REF) [J/kg]; ``T`` [K]."""
        return self.R * (self.h_over_R(T) - float(self.h_over_R(T_REF)))

    def s0(self, T: Value) -> Value:
        """Specific standard-state entropy at P_REF, s0 = R_i (s0/R) [J/(kg K)]; ``T`` [K]."""
        return self.R * self.s0_over_R(T)


def _molar_mass(**atoms: float) -> float:
    """Molar mass [kg/mol] from atom counts, e.g. ``_molar_mass(C=1, O=2)``."""
    return sum(ATOMIC_MASS[element] * count for element, count in atoms.items())


# Coefficients transcribed from GRI-Mech 3.0 thermo30.dat (a1..a7; low range first).
N2 = Species(
    "N2",
    _molar_mass(N=2),
    (3.298677e00, 1.4082404e-03, -3.963222e-06, 5.641515e-09, -2.444854e-12, -1.0208999e03,
     3.950372e00),
    (2.92664e00, 1.4879768e-03, -5.68476e-07, 1.0097038e-10, -6.753351e-15, -9.227977e02,
     5.980528e00),
    T_low=300.0, T_mid=1000.0, T_high=5000.0,
)  # fmt: skip
"""Nitrogen N2 (GRI-Mech 3.0 record 121286, valid 300-5000 K)."""

O2 = Species(
    "O2",
    _molar_mass(O=2),
    (3.78245636e00, -2.99673416e-03, 9.84730201e-06, -9.68129509e-09, 3.24372837e-12,
     -1.06394356e03, 3.65767573e00),
    (3.28253784e00, 1.48308754e-03, -7.57966669e-07, 2.09470555e-10, -2.16717794e-14,
     -1.08845772e03, 5.45323129e00),
    T_low=200.0, T_mid=1000.0, T_high=3500.0,
)  # fmt: skip
"""Oxygen O2 (GRI-Mech 3.0 record TPIS89, valid 200-3500 K)."""

AR = Species(
    "Ar",
    _molar_mass(Ar=1),
    (2.5, 0.0, 0.0, 0.0, 0.0, -7.45375e02, 4.366e00),
    (2.5, 0.0, 0.0, 0.0, 0.0, -7.45375e02, 4.366e00),
    T_low=300.0, T_mid=1000.0, T_high=5000.0,
)  # fmt: skip
"""Argon Ar (GRI-Mech 3.0 record 120186, valid 300-5000 K; cp = 5/2 R)."""

CO2 = Species(
    "CO2",
    _molar_mass(C=1, O=2),
    (2.35677352e00, 8.98459677e-03, -7.12356269e-06, 2.45919022e-09, -1.43699548e-13,
     -4.83719697e04, 9.90105222e00),
    (3.85746029e00, 4.41437026e-03, -2.21481404e-06, 5.23490188e-10, -4.72084164e-14,
     -4.87591660e04, 2.27163806e00),
    T_low=200.0, T_mid=1000.0, T_high=3500.0,
)  # fmt: skip
"""Carbon dioxide CO2 (GRI-Mech 3.0 record L 7/88, valid 200-3500 K)."""

H2O = Species(
    "H2O",
    _molar_mass(H=2, O=1),
    (4.19864056e00, -2.03643410e-03, 6.52040211e-06, -5.48797062e-09, 1.77197817e-12,
     -3.02937267e04, -8.49032208e-01),
    (3.03399249e00, 2.17691804e-03, -1.64072518e-07, -9.70419870e-11, 1.68200992e-14,
     -3.00042971e04, 4.96677010e00),
    T_low=200.0, T_mid=1000.0, T_high=3500.0,
)  # fmt: skip
"""Water vapour H2O (GRI-Mech 3.0 record L 8/89, valid 200-3500 K)."""

SPECIES: dict[str, Species] = {s.name: s for s in (N2, O2, AR, CO2, H2O)}
"""The species of this module by name."""


# --------------------------------------------------------------------------------------------------
# Numeric inverse T(h), T(u)


def _numeric_arguments(what: str, *args: Value) -> list[np.ndarray]:
    """Broadcast numeric arguments to float arrays; TypeError for CasADi input.

    ``what`` names the caller in the message. There is no symbolic T(h) inverse: components keep T
    as an unknown and state ``h == medium.h(T, xb)`` as an equation.
    """
    if any(_is_symbolic(a) for a in args):
        raise TypeError(
            f"{what}: no symbolic inverse; keep T as an unknown and write the equation "
            "h == medium.h(T, xb) instead"
        )
    return list(np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in args)))


def _newton_temperature(
    target: Value,
    residual: Callable[[np.ndarray], np.ndarray],
    slope: Callable[[np.ndarray], np.ndarray],
    slope_ref: np.ndarray,
    what: str,
) -> float | np.ndarray:
    """Solve residual(T) = 0 for T [K] by Newton iteration, elementwise on numpy arrays.

    ``residual(T)`` = property(T) - target [J/kg], ``slope(T)`` its derivative (cp or cv)
    [J/(kg K)], ``slope_ref`` the slope at T_REF for the start value
    T0 = T_REF - residual(T_REF)/slope_ref. h(T) and u(T) are strictly increasing and nearly
    convex, so Newton converges from this start in a few steps; steps are limited to halving T so
    that T stays positive. Stops when every |dT| < 1e-10 K (well below the 1e-9 K round-trip
    requirement; the floating-point floor is ~1e-12 K). Float input gives a float.
    """
    (target,) = _numeric_arguments(what, target)
    T = T_REF - residual(np.full_like(target, T_REF)) / slope_ref
    T = np.maximum(T, 0.5 * T_REF)
    for _ in range(60):
        step = residual(T) / slope(T)
        T_new = np.maximum(T - step, 0.5 * T)
        converged = np.all(np.abs(T_new - T) < 1e-10)
        T = T_new
        if converged:
            return float(T) if T.ndim == 0 else T
    raise RuntimeError(f"{what}: Newton iteration did not converge (input {target!r})")


# --------------------------------------------------------------------------------------------------
# Fixed-composition ideal-gas mixture


@dataclass(frozen=True)
class IdealGasMixture:
    """Ideal-gas mixture of fixed composition, properties by mass-fraction mixing.

    ``species``: the component species; ``mass_fractions`` [kg/kg]: one per species, non-negative,
    summing to 1; ``name``: label. For a property per unit mass, phi = sum_i Y_i phi_i (ideal-gas
    mixing, e.g. Çengel & Boles ch. 13); the mixture molar mass is M = 1 / sum_i (Y_i / M_i).
    Use :meth:`from_mole_fractions` to build from a molar composition.
    """

    species: tuple[Species, ...]
    mass_fractions: tuple[float, ...]
    name: str = "mixture"

    def __post_init__(self) -> None:
        if len(self.species) != len(self.mass_fractions):
            raise ValueError("one mass fraction per species is required")
        if any(y < 0 for y in self.mass_fractions):
            raise ValueError("mass fractions must be non-negative")
        if abs(sum(self.mass_fractions) - 1.0) > 1e-9:
            raise ValueError(f"mass fractions must sum to 1, got {sum(self.mass_fractions)}")

    @classmethod
    def from_mole_fractions(
        cls, moles: Mapping[Species, float], name: str = "mixture"
    ) -> IdealGasMixture:
        """Mixture from mole fractions or amounts ``moles`` [mol] (normalised here).

        Y_i = x_i M_i / sum_j x_j M_j.
        """
        masses = {sp: n * sp.molar_mass for sp, n in moles.items()}
        total = sum(masses.values())
        if total <= 0:
            raise ValueError("the mixture needs a positive amount of substance")
        return cls(tuple(masses), tuple(m / total for m in masses.values()), name)

    @classmethod
    def from_mass_fractions(
        cls, masses: Mapping[Species, float], name: str = "mixture"
    ) -> IdealGasMixture:
        """Mixture from mass fractions or masses ``masses`` [kg] (normalised here)."""
        total = sum(masses.values())
        if total <= 0:
            raise ValueError("the mixture needs a positive mass")
        return cls(tuple(masses), tuple(m / total for m in masses.values()), name)

    @property
    def molar_mass(self) -> float:
        """Mixture molar mass M = 1 / sum_i (Y_i / M_i) [kg/mol]."""
        return 1.0 / sum(
            y / sp.molar_mass for sp, y in zip(self.species, self.mass_fractions, strict=True)
        )

    @property
    def mole_fractions(self) -> tuple[float, ...]:
        """Mole fractions x_i = Y_i M / M_i [mol/mol], one per species."""
        M = self.molar_mass
        return tuple(
            y * M / sp.molar_mass for sp, y in zip(self.species, self.mass_fractions, strict=True)
        )

    @property
    def R(self) -> float:
        """Specific gas constant R = sum_i Y_i R_i = R_UNIVERSAL / M [J/(kg K)]."""
        return R_UNIVERSAL / self.molar_mass

    def mass_fraction(self, species: Species) -> float:
        """Mass fraction [kg/kg] of ``species`` (0 if absent)."""
        return sum(
            y for sp, y in zip(self.species, self.mass_fractions, strict=True) if sp == species
        )

    def _mix(self, per_species: Callable[[Species], Value]) -> Value:
        """sum_i Y_i phi_i for a per-unit-mass species property phi_i = per_species(species)."""
        total: Value = 0.0
        for sp, y in zip(self.species, self.mass_fractions, strict=True):
            if y != 0.0:
                total = total + y * per_species(sp)
        return total

    def cp(self, T: Value) -> Value:
        """Specific heat at constant pressure cp = sum_i Y_i cp_i(T) [J/(kg K)]; ``T`` [K]."""
        T = _numeric(T)
        return self._mix(lambda sp: sp.cp(T))

    def cv(self, T: Value) -> Value:
        """Specific heat at constant volume cv = cp - R [J/(kg K)] (ideal gas); ``T`` [K]."""
        return self.cp(T) - self.R

    def h_absolute(self, T: Value) -> Value:
        """Absolute specific enthalpy sum_i Y_i h_abs,i(T) (includes formation) [J/kg]."""
        T = _numeric(T)
        return self._mix(lambda sp: sp.h_absolute(T))

    def h_sensible(self, T: Value) -> Value:
        """Sensible specific enthalpy h_abs(T) - h_abs(T_REF) [J/kg]; ``T`` [K]."""
        T = _numeric(T)
        return self._mix(lambda sp: sp.h_sensible(T))

    def h(self, T: Value) -> Value:
        """Primary specific enthalpy [J/kg] = :meth:`h_sensible` (zero at T_REF, see module doc)."""
        return self.h_sensible(T)

    @property
    def h_formation(self) -> float:
        """Enthalpy of formation of the mixture at T_REF, h_abs(T_REF) [J/kg]."""
        return float(self.h_absolute(T_REF))

    def u(self, T: Value) -> Value:
        """Specific internal energy u = h(T) - R T [J/kg] (sensible h); ``T`` [K]."""
        T = _numeric(T)
        return self.h(T) - self.R * T

    def gamma(self, T: Value) -> Value:
        """Ratio of specific heats gamma = cp / cv [-]; ``T`` [K]."""
        cp = self.cp(T)
        return cp / (cp - self.R)

    def s0(self, T: Value) -> Value:
        """Standard-state entropy function at P_REF, sum_i Y_i s0_i(T) [J/(kg K)].

        Entropy of mixing excluded (constant at fixed composition). ``T`` [K].
        """
        T = _numeric(T)
        return self._mix(lambda sp: sp.s0(T))

    def s(self, T: Value, p: Value) -> Value:
        """Specific entropy s = s0(T) - R ln(p / P_REF) [J/(kg K)]; ``T`` [K], ``p`` [Pa]."""
        p = _numeric(p)
        return self.s0(T) - self.R * _log(p / P_REF)

    def T_from_h(self, h: float | np.ndarray) -> float | np.ndarray:
        """Temperature [K] with h(T) = ``h`` [J/kg] (sensible h), Newton; numeric input only."""
        (h,) = _numeric_arguments(f"{self.name}.T_from_h", h)
        cp_ref = np.asarray(self.cp(T_REF))
        return _newton_temperature(
            h, lambda T: self.h(T) - h, self.cp, cp_ref, f"{self.name}.T_from_h"
        )

    def T_from_u(self, u: float | np.ndarray) -> float | np.ndarray:
        """Temperature [K] with u(T) = ``u`` [J/kg], Newton; numeric input only."""
        (u,) = _numeric_arguments(f"{self.name}.T_from_u", u)
        cv_ref = np.asarray(self.cv(T_REF))
        return _newton_temperature(
            u, lambda T: self.u(T) - u, self.cv, cv_ref, f"{self.name}.T_from_u"
        )


DRY_AIR_MOLE_FRACTIONS = {N2: 0.7808, O2: 0.2095, AR: 0.0093, CO2: 0.0004}
"""Dry air by mole [mol/mol]: standard composition (ISO 2533 rounded, CO2 updated to ~400 ppm)."""


def dry_air() -> IdealGasMixture:
    """Dry air: N2 0.7808, O2 0.2095, Ar 0.0093, CO2 0.0004 by mole.

    Molar mass 28.966 g/mol, R = 287.04 J/(kg K) (ISO 2533 standard atmosphere: 287.05).
    """
    return IdealGasMixture.from_mole_fractions(DRY_AIR_MOLE_FRACTIONS, name="dry air")


# --------------------------------------------------------------------------------------------------
# Fuel and stoichiometric combustion


@dataclass(frozen=True)
class Fuel:
    """Liquid hydrocarbon fuel of mean formula CxHy.

    ``carbon_atoms`` x and ``hydrogen_atoms`` y [-] per molecule (default C12H23, a common diesel /
    marine gas oil surrogate, H/C mass ratio 0.161); ``lower_heating_value`` [J/kg] (default
    42.7 MJ/kg, the ISO 3046-1 / ISO 15550 reference value for diesel engines), added by the
    combustion model as heat release (the medium enthalpy is sensible only, see module doc);
    ``name``: label. Use :meth:`from_hydrogen_carbon_mass_ratio` for an H/C mass ratio input.
    """

    carbon_atoms: float = 12.0
    hydrogen_atoms: float = 23.0
    lower_heating_value: float = 42.7e6
    name: str = "diesel/MGO (C12H23)"

    def __post_init__(self) -> None:
        if self.carbon_atoms <= 0 or self.hydrogen_atoms < 0:
            raise ValueError("a CxHy fuel needs x > 0 and y >= 0")

    @classmethod
    def from_hydrogen_carbon_mass_ratio(
        cls,
        hydrogen_carbon_mass_ratio: float,
        lower_heating_value: float = 42.7e6,
        name: str = "hydrocarbon fuel",
    ) -> Fuel:
        """Fuel CH_y from the H/C mass ratio [kg/kg]: y = ratio * M_C / M_H, x = 1.

        ``lower_heating_value`` [J/kg].
        """
        y = hydrogen_carbon_mass_ratio * ATOMIC_MASS["C"] / ATOMIC_MASS["H"]
        return cls(1.0, y, lower_heating_value, name)

    @property
    def molar_mass(self) -> float:
        """Molar mass M_f = x M_C + y M_H [kg/mol]."""
        return _molar_mass(C=self.carbon_atoms, H=self.hydrogen_atoms)

    @property
    def hydrogen_carbon_mass_ratio(self) -> float:
        """H/C mass ratio y M_H / (x M_C) [kg/kg]."""
        return self.hydrogen_atoms * ATOMIC_MASS["H"] / (self.carbon_atoms * ATOMIC_MASS["C"])

    @property
    def oxygen_demand(self) -> float:
        """O2 for complete combustion, x + y/4 [mol O2 per mol fuel].

        CxHy + (x + y/4) O2 -> x CO2 + (y/2) H2O.
        """
        return self.carbon_atoms + self.hydrogen_atoms / 4.0

    def stoichiometric_air_fuel_ratio(self, air: IdealGasMixture | None = None) -> float:
        """Stoichiometric air-fuel ratio [kg air / kg fuel] (Heywood 1988, ch. 3).

        AFR_st = (x + y/4) / x_O2,air * M_air / M_fuel, with ``air`` (default :func:`dry_air`);
        about 14.7 for C12H23 in dry air.
        """
        air = dry_air() if air is None else air
        moles_air = self.oxygen_demand / _mole_fraction(air, O2)
        return moles_air * air.molar_mass / self.molar_mass


def _mole_fraction(mixture: IdealGasMixture, species: Species) -> float:
    """Mole fraction [mol/mol] of ``species`` in ``mixture``; error if it is absent."""
    for sp, x in zip(mixture.species, mixture.mole_fractions, strict=True):
        if sp == species and x > 0:
            return x
    raise ValueError(f"{mixture.name} contains no {species.name}")


def stoichiometric_products(fuel: Fuel, air: IdealGasMixture | None = None) -> IdealGasMixture:
    """Burnt gas of complete stoichiometric combustion of ``fuel`` with ``air`` (default dry air).

    Per mol fuel, n_air = (x + y/4) / x_O2 mol of air react:
    CxHy + n_air * air -> (x + n_air x_CO2) CO2 + (y/2) H2O + n_air x_N2 N2 + n_air x_Ar Ar
    (all oxygen consumed; no dissociation). Returns the product mixture (mass fractions).
    """
    air = dry_air() if air is None else air
    moles_air = fuel.oxygen_demand / _mole_fraction(air, O2)
    products: dict[Species, float] = {}
    for sp, x in zip(air.species, air.mole_fractions, strict=True):
        if sp != O2:
            products[sp] = products.get(sp, 0.0) + moles_air * x
    products[CO2] = products.get(CO2, 0.0) + fuel.carbon_atoms
    products[H2O] = products.get(H2O, 0.0) + fuel.hydrogen_atoms / 2.0
    return IdealGasMixture.from_mole_fractions(
        products, name=f"stoichiometric products of {fuel.name}"
    )


def burnt_fraction_from_fuel_air_ratio(
    far: Value, fuel: Fuel | None = None, air: IdealGasMixture | None = None
) -> Value:
    """Burnt-gas mass fraction xb [kg/kg] after burning fuel at fuel-air ratio ``far`` [kg/kg].

    ``far`` is kg fuel per kg fresh air. Lean or stoichiometric mixtures (far <= 1/AFR_st): the
    fuel burns with AFR_st*far kg of air into (1 + AFR_st)*far kg of stoichiometric products, in a
    total mass 1 + far, so xb = (1 + AFR_st) far / (1 + far). xb = 1 at stoichiometry; the formula
    is not valid (xb > 1) for rich mixtures, which this two-component medium cannot represent.
    ``fuel`` default :class:`Fuel`, ``air`` default :func:`dry_air`.
    """
    afr_st = (Fuel() if fuel is None else fuel).stoichiometric_air_fuel_ratio(air)
    far = _numeric(far)
    return (1.0 + afr_st) * far / (1.0 + far)


def fuel_air_ratio_from_burnt_fraction(
    xb: Value, fuel: Fuel | None = None, air: IdealGasMixture | None = None
) -> Value:
    """Inverse of :func:`burnt_fraction_from_fuel_air_ratio`: far = xb / (1 + AFR_st - xb) [kg/kg].

    ``xb`` [kg/kg] in [0, 1]; ``fuel`` default :class:`Fuel`, ``air`` default :func:`dry_air`.
    """
    afr_st = (Fuel() if fuel is None else fuel).stoichiometric_air_fuel_ratio(air)
    xb = _numeric(xb)
    return xb / (1.0 + afr_st - xb)


# --------------------------------------------------------------------------------------------------
# Media with the composition variable xb


class ThermoMedium(Protocol):
    """Interface of an engine-gas medium; composition by burnt-gas mass fraction ``xb`` [kg/kg].

    All methods accept floats, numpy arrays or CasADi expressions (``T`` [K], ``p`` [Pa],
    ``xb`` [kg/kg]) and return values in SI units; ``T_from_h`` / ``T_from_u`` are numeric only.
    """

    def R(self, xb: Value = 0.0) -> Value: ...
    def cp(self, T: Value, xb: Value = 0.0) -> Value: ...
    def cv(self, T: Value, xb: Value = 0.0) -> Value: ...
    def h(self, T: Value, xb: Value = 0.0) -> Value: ...
    def u(self, T: Value, xb: Value = 0.0) -> Value: ...
    def gamma(self, T: Value, xb: Value = 0.0) -> Value: ...
    def s0(self, T: Value, xb: Value = 0.0) -> Value: ...
    def s(self, T: Value, p: Value, xb: Value = 0.0) -> Value: ...
    def T_from_h(
        self, h: float | np.ndarray, xb: float | np.ndarray = 0.0
    ) -> float | np.ndarray: ...
    def T_from_u(
        self, u: float | np.ndarray, xb: float | np.ndarray = 0.0
    ) -> float | np.ndarray: ...


@dataclass(frozen=True)
class AirBurntGas:
    """Engine gas: dry air mixed with stoichiometric combustion products of ``fuel``.

    The composition is one scalar, the burnt-gas mass fraction ``xb`` [kg/kg] in [0, 1] (xb = 0:
    fresh air, xb = 1: stoichiometric products). Per-unit-mass properties mix linearly in xb
    (mass-fraction mixing): phi(T, xb) = (1 - xb) phi_air(T) + xb phi_burnt(T), including
    R(xb) = (1 - xb) R_air + xb R_burnt. Lean exhaust with excess air is thereby exactly the
    mixture of air and stoichiometric products, see :func:`burnt_fraction_from_fuel_air_ratio`.

    ``fuel`` default :class:`Fuel` (C12H23); ``air`` default :func:`dry_air`. The enthalpy ``h``
    is sensible (zero at T_REF for any xb); fuel energy enters via ``fuel.lower_heating_value``.
    """

    fuel: Fuel = field(default_factory=Fuel)
    air: IdealGasMixture = field(default_factory=dry_air)
    burnt: IdealGasMixture = field(init=False, repr=False)
    """Stoichiometric combustion products (derived)."""
    air_fuel_ratio_stoichiometric: float = field(init=False)
    """AFR_st [kg air / kg fuel] (derived)."""
    _species: tuple[Species, ...] = field(init=False, repr=False)
    _y_air: tuple[float, ...] = field(init=False, repr=False)
    _y_burnt: tuple[float, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        burnt = stoichiometric_products(self.fuel, self.air)
        species = tuple(dict.fromkeys(self.air.species + burnt.species))
        object.__setattr__(self, "burnt", burnt)
        object.__setattr__(
            self, "air_fuel_ratio_stoichiometric", self.fuel.stoichiometric_air_fuel_ratio(self.air)
        )
        object.__setattr__(self, "_species", species)
        object.__setattr__(self, "_y_air", tuple(self.air.mass_fraction(sp) for sp in species))
        object.__setattr__(self, "_y_burnt", tuple(burnt.mass_fraction(sp) for sp in species))

    def mass_fractions(self, xb: Value = 0.0) -> dict[str, Value]:
        """Species mass fractions Y_i = (1 - xb) Y_i,air + xb Y_i,burnt [kg/kg], by name."""
        xb = _numeric(xb)
        return {
            sp.name: (1.0 - xb) * ya + xb * yb
            for sp, ya, yb in zip(self._species, self._y_air, self._y_burnt, strict=True)
        }

    def _mix(self, per_species: Callable[[Species], Value], xb: Value) -> Value:
        """sum_i [(1 - xb) Y_i,air + xb Y_i,burnt] phi_i for phi_i = per_species(species)."""
        xb = _numeric(xb)
        air_part: Value = 0.0
        burnt_part: Value = 0.0
        for sp, ya, yb in zip(self._species, self._y_air, self._y_burnt, strict=True):
            value = per_species(sp)
            if ya != 0.0:
                air_part = air_part + ya * value
            if yb != 0.0:
                burnt_part = burnt_part + yb * value
        return (1.0 - xb) * air_part + xb * burnt_part

    def R(self, xb: Value = 0.0) -> Value:
        """Specific gas constant R = (1 - xb) R_air + xb R_burnt [J/(kg K)]; ``xb`` [kg/kg]."""
        xb = _numeric(xb)
        return (1.0 - xb) * self.air.R + xb * self.burnt.R

    def molar_mass(self, xb: Value = 0.0) -> Value:
        """Molar mass M = R_UNIVERSAL / R(xb) [kg/mol]; ``xb`` [kg/kg]."""
        return R_UNIVERSAL / self.R(xb)

    def cp(self, T: Value, xb: Value = 0.0) -> Value:
        """Specific heat at constant pressure [J/(kg K)], mass-fraction mixing; ``T`` [K]."""
        T = _numeric(T)
        return self._mix(lambda sp: sp.cp(T), xb)

    def cv(self, T: Value, xb: Value = 0.0) -> Value:
        """Specific heat at constant volume cv = cp - R [J/(kg K)]; ``T`` [K], ``xb`` [kg/kg]."""
        return self.cp(T, xb) - self.R(xb)

    def h_sensible(self, T: Value, xb: Value = 0.0) -> Value:
        """Sensible specific enthalpy, zero at T_REF [J/kg]; ``T`` [K], ``xb`` [kg/kg]."""
        T = _numeric(T)
        return self._mix(lambda sp: sp.h_sensible(T), xb)

    def h(self, T: Value, xb: Value = 0.0) -> Value:
        """Primary specific enthalpy [J/kg] = :meth:`h_sensible` (see module doc)."""
        return self.h_sensible(T, xb)

    def h_absolute(self, T: Value, xb: Value = 0.0) -> Value:
        """Absolute specific enthalpy incl. formation enthalpies [J/kg] (checks only)."""
        T = _numeric(T)
        return self._mix(lambda sp: sp.h_absolute(T), xb)

    def u(self, T: Value, xb: Value = 0.0) -> Value:
        """Specific internal energy u = h - R T [J/kg] (sensible h); ``T`` [K], ``xb`` [kg/kg]."""
        T = _numeric(T)
        return self.h(T, xb) - self.R(xb) * T

    def gamma(self, T: Value, xb: Value = 0.0) -> Value:
        """Ratio of specific heats cp / cv [-]; ``T`` [K], ``xb`` [kg/kg]."""
        cp = self.cp(T, xb)
        return cp / (cp - self.R(xb))

    def s0(self, T: Value, xb: Value = 0.0) -> Value:
        """Standard-state entropy function at P_REF [J/(kg K)], linear in xb (no mixing term)."""
        T = _numeric(T)
        return self._mix(lambda sp: sp.s0(T), xb)

    def s(self, T: Value, p: Value, xb: Value = 0.0) -> Value:
        """Specific entropy s0(T, xb) - R(xb) ln(p / P_REF) [J/(kg K)]; ``p`` [Pa]."""
        p = _numeric(p)
        return self.s0(T, xb) - self.R(xb) * _log(p / P_REF)

    def T_from_h(self, h: float | np.ndarray, xb: float | np.ndarray = 0.0) -> float | np.ndarray:
        """Temperature [K] with h(T, xb) = ``h`` [J/kg], Newton; numeric input only."""
        h, xb = _numeric_arguments("AirBurntGas.T_from_h", h, xb)
        return _newton_temperature(
            h,
            lambda T: self.h(T, xb) - h,
            lambda T: self.cp(T, xb),
            np.asarray(self.cp(T_REF, xb)),
            "AirBurntGas.T_from_h",
        )

    def T_from_u(self, u: float | np.ndarray, xb: float | np.ndarray = 0.0) -> float | np.ndarray:
        """Temperature [K] with u(T, xb) = ``u`` [J/kg], Newton; numeric input only."""
        u, xb = _numeric_arguments("AirBurntGas.T_from_u", u, xb)
        return _newton_temperature(
            u,
            lambda T: self.u(T, xb) - u,
            lambda T: self.cv(T, xb),
            np.asarray(self.cv(T_REF, xb)),
            "AirBurntGas.T_from_u",
        )


@dataclass(frozen=True)
class ConstantPropertyMedium:
    """Calorically perfect gas with the :class:`ThermoMedium` interface (``xb`` is ignored).

    ``gas_constant`` R [J/(kg K)], ``cp_value`` cp [J/(kg K)], ``T_ref`` [K] where h = 0 and
    s0 = 0, ``name``. h = cp (T - T_ref), u = h - R T, s0 = cp ln(T / T_ref). Results are broadcast
    to the type and shape of the arguments.
    """

    gas_constant: float
    cp_value: float
    T_ref: float = T_REF
    name: str = "constant-property gas"

    def __post_init__(self) -> None:
        if not 0 < self.gas_constant < self.cp_value:
            raise ValueError("need 0 < R < cp [J/(kg K)]")

    def R(self, xb: Value = 0.0) -> Value:
        """Specific gas constant [J/(kg K)]."""
        return _like(self.gas_constant, xb)

    def cp(self, T: Value, xb: Value = 0.0) -> Value:
        """Specific heat at constant pressure [J/(kg K)]."""
        return _like(self.cp_value, T, xb)

    def cv(self, T: Value, xb: Value = 0.0) -> Value:
        """Specific heat at constant volume cp - R [J/(kg K)]."""
        return _like(self.cp_value - self.gas_constant, T, xb)

    def h(self, T: Value, xb: Value = 0.0) -> Value:
        """Specific enthalpy cp (T - T_ref) [J/kg]; ``T`` [K]."""
        return _like(0.0, xb) + self.cp_value * (_numeric(T) - self.T_ref)

    def h_sensible(self, T: Value, xb: Value = 0.0) -> Value:
        """Same as :meth:`h` [J/kg]."""
        return self.h(T, xb)

    def u(self, T: Value, xb: Value = 0.0) -> Value:
        """Specific internal energy h - R T [J/kg]; ``T`` [K]."""
        return self.h(T, xb) - self.gas_constant * _numeric(T)

    def gamma(self, T: Value, xb: Value = 0.0) -> Value:
        """Ratio of specific heats cp / (cp - R) [-]."""
        return _like(self.cp_value / (self.cp_value - self.gas_constant), T, xb)

    def s0(self, T: Value, xb: Value = 0.0) -> Value:
        """Entropy function cp ln(T / T_ref) [J/(kg K)]; ``T`` [K]."""
        return _like(0.0, xb) + self.cp_value * _log(_numeric(T) / self.T_ref)

    def s(self, T: Value, p: Value, xb: Value = 0.0) -> Value:
        """Specific entropy cp ln(T / T_ref) - R ln(p / P_REF) [J/(kg K)]; ``p`` [Pa]."""
        return self.s0(T, xb) - self.gas_constant * _log(_numeric(p) / P_REF)

    def T_from_h(self, h: Value, xb: Value = 0.0) -> Value:
        """Temperature T_ref + h / cp [K] (explicit, so also symbolic); ``h`` [J/kg]."""
        return _like(0.0, xb) + self.T_ref + _numeric(h) / self.cp_value

    def T_from_u(self, u: Value, xb: Value = 0.0) -> Value:
        """Temperature (u + cp T_ref) / cv [K] (explicit, so also symbolic); ``u`` [J/kg]."""
        cv = self.cp_value - self.gas_constant
        return _like(0.0, xb) + (_numeric(u) + self.cp_value * self.T_ref) / cv


def constant_property_medium(
    R: float, cp: float, T_ref: float = T_REF, name: str = "constant-property gas"
) -> ConstantPropertyMedium:
    """Calorically perfect gas with gas constant ``R`` and ``cp`` [J/(kg K)], h(T_ref [K]) = 0.

    E.g. ``constant_property_medium(287.05, 1005.0)`` for cold air.
    """
    return ConstantPropertyMedium(R, cp, T_ref, name)
