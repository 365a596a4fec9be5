"""Charge-air line: a small gas system (filter, plenum, cooler, receiver, outlet orifice).

A small pressure-driven fluid/thermal system assembled from the component library, used to
develop and test discrepancy discovery (:mod:`seatwin.discovery`) where every solve takes
milliseconds. Topology (arrows: air flow)::

    supply (p_supply, T_supply) -> filter (QuadraticLoss) -> plenum (Volume)
        -> cooler (HeatExchanger, fixed coolant T_coolant) -> receiver (Volume)
        -> outlet (Restriction, Cd A) -> exhaust (Ambient, p_exhaust)

At steady state the mass flow m follows from the pressure drop over the three resistances:
``p_supply - p_plenum = k_filter m^2 / rho`` (Idelchik), the cooler core loss likewise, and the
compressible orifice ``m = Cd A psi(p_receiver, p_exhaust)`` (Heywood 1988, App. C); the cooler
removes ``Q = eps(NTU, C_r) C_min (T_plenum - T_coolant)`` (Incropera & DeWitt, sec. 11.4). The
volumes are adiabatic unless something is connected to their heat ports. Both volumes have a
free third port (closed while unconnected).

The numbers are illustrative (a small blower-fed cooler rig, about 0.2 kg/s), not those of a
particular machine. Operating conditions: ``supply.p`` [Pa] (the "load") and
``cooler.T_coolant_in`` [K] (the coolant / ambient temperature).
"""

from __future__ import annotations

from seatwin.assembly import System
from seatwin.components.fluid import Ambient, HeatExchanger, QuadraticLoss, Restriction, Volume
from seatwin.components.media import AirBurntGas

__all__ = ["build_air_line"]


def build_air_line(
    name: str = "air_line",
    p_supply: float = 1.6e5,
    T_supply: float = 420.0,
    p_exhaust: float = 1.0e5,
    T_coolant: float = 305.0,
    C_coolant: float = 4.0e3,
    UA: float = 400.0,
    UA_exponent: float = 0.6,
    dp_filter: float = 4.0e3,
    dp_cooler: float = 6.0e3,
    m_nominal: float = 0.25,
    rho_nominal: float = 1.5,
    Cd: float = 0.8,
    A: float = 1.2e-3,
    V: float = 0.05,
) -> System:
    """The charge-air line (see the module docstring); SI units.

    ``p_supply`` [Pa], ``T_supply`` [K] supply state; ``p_exhaust`` [Pa] outlet pressure;
    ``T_coolant`` [K], ``C_coolant`` [W/K] coolant inlet temperature and capacity rate;
    ``UA`` [W/K] cooler conductance at ``m_nominal`` [kg/s], scaling as
    ``(m / m_nominal)^UA_exponent``; ``dp_filter``, ``dp_cooler`` [Pa] pressure losses at
    ``m_nominal`` and ``rho_nominal`` [kg/m3]; ``Cd`` [-], ``A`` [m2] outlet orifice; ``V``
    [m3] each volume. Names: ``supply``, ``filter``, ``plenum``, ``cooler``, ``receiver``,
    ``outlet``, ``exhaust``.
    """
    gas = AirBurntGas()
    s = System(name)
    supply = s.add(Ambient("supply", gas, p=p_supply, T=T_supply))
    filt = s.add(
        QuadraticLoss(
            "filter",
            gas,
            dp_nominal=dp_filter,
            m_flow_nominal=m_nominal,
            rho_nominal=rho_nominal,
            T_start=T_supply,
        )
    )
    p_pl = p_supply - 0.4 * (p_supply - p_exhaust)
    plenum = s.add(Volume("plenum", gas, V=V, p_start=p_pl, T_start=T_supply, n_ports=3))
    cooler = s.add(
        HeatExchanger(
            "cooler",
            gas,
            UA_nominal=UA,
            m_flow_nominal=m_nominal,
            UA_exponent=UA_exponent,
            dp_nominal=dp_cooler,
            rho_nominal=rho_nominal,
            T_coolant_in=T_coolant,
            C_coolant=C_coolant,
            T_start=T_supply,
        )
    )
    p_rc = p_supply - 0.5 * (p_supply - p_exhaust)
    receiver = s.add(
        Volume("receiver", gas, V=V, p_start=p_rc, T_start=0.5 * (T_supply + T_coolant), n_ports=3)
    )
    outlet = s.add(Restriction("outlet", gas, Cd=Cd, A=A, T_start=T_coolant))
    exhaust = s.add(Ambient("exhaust", gas, p=p_exhaust, T=T_coolant))
    s.connect(supply.port, filt.port_a)
    s.connect(filt.port_b, plenum.port_1)
    s.connect(plenum.port_2, cooler.port_a)
    s.connect(cooler.port_b, receiver.port_1)
    s.connect(receiver.port_2, outlet.port_a)
    s.connect(outlet.port_b, exhaust.port)
    return s
