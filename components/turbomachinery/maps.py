"""Turbocharger performance maps: SAE-format readers and smooth CasADi interpolants.

This module reads the compressor map, the turbine map and the shaft mechanical-loss table of a
turbocharger, and turns them into smooth (continuously differentiable, C1) functions that can be
used inside an equation-based CasADi model. Every evaluation accepts Python floats, numpy arrays
(elementwise, numpy output) or CasADi ``SX`` / ``MX`` / ``DM`` scalars, including CasADi symbols for
the calibration multipliers, so that the parameters of an assembled model stay symbolic.

Units (SI everywhere, read carefully)
-------------------------------------
=====================  ============================  ===========================================
quantity               unit in this module           unit in the source files
=====================  ============================  ===========================================
shaft / corrected      **rad/s**                     rev/min (maps), rev/s (loss table "1/s")
speed
turbine speed          **rad/s/sqrt(K)**             rev/min/sqrt(K)
parameter N/sqrt(T)
compressor corrected   kg/s                          kg/s
mass flow
turbine flow           **kg/s*sqrt(K)/Pa**           kg/s*sqrt(K)/kPa (divided by 1000 here)
parameter m*sqrt(T)/p
pressure ratios,       -                             -
efficiencies
loss torque / power    N m / W                       N m / W
=====================  ============================  ===========================================

Multiply a speed in rev/min by :data:`RPM` to get rad/s.

File format
-----------
The maps use the column layout commonly called the *SAE map format* (quantities and nomenclature of
SAE J922, "Turbocharger Nomenclature and Terminology"; corrected conditions of SAE J1826, "Turbo-
charger Gas Stand Test Code"): one map point per row, whitespace separated, rows grouped into
constant-speed lines. See :func:`read_compressor_map`, :func:`read_turbine_map` and
:func:`read_mechanical_losses` for the exact layouts accepted. Parsing only splits lines and
converts tokens that match a strict decimal-number pattern with :func:`float`; no text of a file is
ever evaluated. Any deviation raises :class:`MapFormatError` naming the file, the line and what was
expected.

Compressor: the beta-line method
--------------------------------
A compressor speed line is multivalued in pressure ratio near choke and in mass flow near surge, so
neither (N, m) nor (N, PR) is a good pair of independent variables. Following Kurzke (1996), "How to
get component maps for aircraft gas turbine performance calculations", ASME 96-GT-164, an auxiliary
coordinate ``beta`` is introduced along every speed line, running from 0 at the surge end (the
lowest-flow end, normally the highest pressure ratio) to 1 at the choke end. Here beta is the
normalised arc length of the speed line in the plane (m/dm_line, PR/dPR_line), where dm_line and
dPR_line are the ranges of the line (so that both directions weigh equally)::

    s_0 = 0,  s_i = s_(i-1) + sqrt((dm_i/dm_line)^2 + (dPR_i/dPR_line)^2),  beta_i = s_i / s_n

Every speed line is resampled (shape-preserving monotone cubic, Fritsch & Carlson 1980) onto common
beta values ``beta_grid``; the resulting rectangular tables m(N_j, beta_k), PR(N_j, beta_k) - 1 and
eta(N_j, beta_k) are interpolated by a tensor product of a monotone cubic Hermite in beta (C1,
Fritsch-Carlson slopes, so flow and PR stay monotone along each speed line) and a cubic spline in
the corrected speed N (C2; cardinal weights ``w_j(N)``)::

    f(N, beta) = sum_j w_j(N) f_j(beta),   f in {m, PR - 1, eta}

Outside the table (C1 junctions everywhere):

* beta < 0 or beta > 1: linear continuation in beta with the slope at the table edge;
* N below the lowest speed line N_1: fan (affinity) laws from the lowest line,
  ``m = m(N_1, beta) N/N_1``, ``PR - 1 = (PR(N_1, beta) - 1) (N/N_1)^2``,
  ``eta = eta(N_1, beta)``; the spline in N is clamped at N_1 to the slope of these laws, so value
  and first derivative are continuous there;
* N above the highest speed line: linear continuation in N of mass flow and PR (natural spline
  end); the efficiency is held at the top line's value (spline clamped to zero slope there);
* the efficiency of the map is bounded smoothly: ``eta_map = clip_s(eta_raw, eta_min, eta_max)``
  with the softplus clip ``clip_s`` of :func:`smooth_clip` (default 0.3 ... 0.95, width 0.01; the
  effect inside the measured map is below 1e-6).

The 0.5 % reproduction of the file's points is met with margin: with the default 21 beta values
the largest deviation at a map point is 2e-4 (relative), caused by the resampling.

All map quantities are corrected quantities (SAE J1826)::

    N_corr = N / sqrt(T_in/T_ref),   m_corr = m sqrt(T_in/T_ref) / (p_in/p_ref)

The SAE file does not state its reference state; the default ``T_ref = 298 K``,
``p_ref = 100 kPa`` is the one used with this ABB TPL map by its source toolbox
(KevinKSY/EngineToolBox, ``convCorrectedComp.m``). Both are constructor arguments.

Turbine
-------
Each turbine speed line (constant speed parameter N/sqrt(T_in)) is a function of the total-to-
static pressure ratio PR = p_in,total / p_out,static:

* flow parameter phi = m sqrt(T_in)/p_in: monotone piecewise cubic through the points (slopes of
  Fritsch & Carlson 1980 inside). Below the lowest PR of the line it blends into the nozzle /
  ellipse-law shape (Stodola's cone law; Watson & Janota 1982)::

      phi = psi(PR) sqrt(1 - PR^-2),   psi(PR) = psi_1 + a (PR - PR_1),
      psi_1 = phi_1 / sqrt(1 - PR_1^-2)

  with ``a`` from the first two points (limited for monotonicity) and the end slope of the cubic
  set to match, so phi is C1 and reaches exactly 0 at PR = 1. The square root is regularised as
  Modelica's ``Modelica.Fluid.Utilities.regRoot`` (``v / (v^2 + delta^2)^(1/4)``, delta = 0.01),
  so the slope is finite at PR = 1 and PR < 1 gives a small negative flow parameter (solver
  robustness only, not a reverse-flow map). Above the highest PR it chokes::

      phi = phi_n + (s_n PR_n / p) (1 - (PR/PR_n)^-p)     ->  phi_inf = phi_n + s_n PR_n / p

  where ``s_n`` is the slope at the last point of the saturating law ``A - B exp(-PR/L)`` through
  the last three points (also the end slope of the cubic: C1) and ``p = 4``
  (``choke_exponent``). Each speed line is monotone in PR by construction. The common algebraic
  decay keeps the tails of neighbouring lines nearly proportional, so the blend across speed lines
  (whose spline weights have small negative lobes) stays monotone too; this is checked on a dense
  grid by the tests rather than guaranteed (an exponential tail left decreases of ~1e-7
  relative). The choked flow parameters of the ABB TPL map lie within 2.60 ... 2.66
  kg/s*sqrt(K)/kPa on all 20 lines.
* total-to-static efficiency eta: a function of the blade speed ratio, computed up to a constant
  factor as ``x = (N/N_ref) / sqrt(1 - PR^-((kappa-1)/kappa))`` (``u/c_s = (D/2) (N/sqrt(T_in)) /
  sqrt(2 cp (1 - PR^-((kappa-1)/kappa)))``; kappa = 1.35, N_ref the mean line speed, the root
  regularised at PR = 1). Cubic spline through the points of each line, continued beyond them by
  the parabola of the classical law ``eta = eta_max (2 x/x_opt - (x/x_opt)^2)`` (Watson & Janota
  1982): ``eta = eta_e + s_e (x - x_e) + c/2 (x - x_e)^2`` with the curvature ``c < 0`` of a
  least-squares parabola of the line (C1 junction). Speed lines are thus compared at equal blade
  speed ratio, and the efficiency falls off physically as PR -> 1 (x -> large) or as N -> 0
  (x -> 0). It is bounded smoothly (default 0.1 ... 0.95; deviation inside the map below 5e-6).

Between speed lines both quantities are blended by the cardinal weights of a cubic spline in the
speed parameter (C2), with zero end slopes, so outside the speed range the nearest line is held
(the efficiency still follows the blade speed ratio there)::

    phi(N, PR) = sum_j w_j(N) phi_j(PR),   eta(N, PR) = sum_j w_j(N) eta_j(x(N, PR))

Calibration multipliers
-----------------------
All multipliers may be floats or CasADi symbols; they act on the *map* as engine simulation tools
do (a map scaled by them is the map of a geometrically similar machine):

* ``speed_scale``: the scaled map has its speed lines at ``speed_scale * N_map``; a query at N is
  answered by the original map at ``N / speed_scale``;
* ``flow_scale``: ``m = flow_scale * m_map`` (compressor corrected flow, turbine flow parameter);
* ``pr_scale`` (compressor): ``PR = 1 + pr_scale * (PR_map - 1)``;
* ``eff_scale``: ``eta = eff_scale * eta_map`` (applied after the smooth bounds, so the scaling is
  exact);
* mechanical losses: ``torque = scale * torque_map``.

Mechanical losses
-----------------
Loss torque versus shaft speed: piecewise cubic Hermite through the table (monotone slopes of
Fritsch & Carlson inside), continued quadratically in speed outside the table,
``T = T_1 omega |omega| / omega_1^2`` below and ``T = T_n (omega / omega_n)^2`` above, with the
end slopes of the table set to ``2 T / omega`` so the torque is C1 everywhere (inside the table
the ABB data grow like omega^1.4; the quadratic law is a conservative, windage-like choice
outside it).

References
----------
* SAE J922, Turbocharger Nomenclature and Terminology.
* SAE J1826, Turbocharger Gas Stand Test Code.
* J. Kurzke, How to get component maps for aircraft gas turbine performance calculations,
  ASME 96-GT-164, 1996.
* N. Watson, M. S. Janota, Turbocharging the Internal Combustion Engine, Macmillan, 1982.
* F. N. Fritsch, R. E. Carlson, Monotone piecewise cubic interpolation, SIAM J. Numer. Anal. 17(2),
  1980.
* Modelica Standard Library, Modelica.Fluid.Utilities.regRoot.

Size (about 1,250 lines): three map kinds (compressor, turbine, mechanical losses), each an SAE-
format reader, a validated data class and a C1 CasADi interpolant built on the same spline
helper and unit conventions; a reader and its interpolant change together.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np
from scipy.interpolate import CubicSpline, PchipInterpolator
from scipy.optimize import brentq

__all__ = [
    "RPM",
    "T_REF",
    "P_REF",
    "MapFormatError",
    "CompressorMapData",
    "TurbineMapData",
    "MechanicalLossData",
    "read_compressor_map",
    "read_turbine_map",
    "read_mechanical_losses",
    "CompressorMap",
    "TurbineMap",
    "MechanicalLosses",
    "smooth_clip",
    "reg_root",
]

#: One revolution per minute in rad/s: ``N[rad/s] = N[rev/min] * RPM``.
RPM = 2.0 * math.pi / 60.0
#: Default reference temperature of corrected compressor quantities [K].
T_REF = 298.0
#: Default reference pressure of corrected compressor quantities [Pa].
P_REF = 1.0e5

# --------------------------------------------------------------------------------------------------
# Parsing
# --------------------------------------------------------------------------------------------------

#: A plain decimal number (Fortran ``D`` exponent accepted); nothing else is ever converted.
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eEdD][+-]?\d+)?")


class MapFormatError(ValueError):
    """A map file does not have the expected layout or content.

    Attributes: ``path`` (file), ``line`` (1-based line number), ``expected`` (what was expected and
    what was found). ``str(err)`` is ``"<path>, line <n>: <expected>"``.
    """

    def __init__(self, path: str | Path, line: int, expected: str):
        self.path = str(path)
        self.line = int(line)
        self.expected = expected
        super().__init__(f"{self.path}, line {self.line}: {expected}")

    def __reduce__(self):  # picklable (e.g. raised in a dask worker)
        return (type(self), (self.path, self.line, self.expected))


def _is_number(token: str) -> bool:
    return _NUMBER.fullmatch(token) is not None


def _read_lines(path: str | Path) -> list[str]:
    with open(path, encoding="utf-8", errors="replace") as fh:
        return fh.read().splitlines()


def _numbers(path, lineno: int, tokens: list[str], ncols: int, what: str) -> list[float]:
    """Convert exactly ``ncols`` numeric tokens, else raise naming the line."""
    if len(tokens) != ncols:
        raise MapFormatError(
            path, lineno, f"expected {ncols} numeric values ({what}), found {len(tokens)} value(s)"
        )
    values = []
    for tok in tokens:
        if not _is_number(tok):
            raise MapFormatError(
                path, lineno, f"expected {ncols} numeric values ({what}), found token {tok!r}"
            )
        val = float(tok.replace("d", "e").replace("D", "E"))
        if not math.isfinite(val):
            raise MapFormatError(path, lineno, f"expected finite numbers ({what}), found {tok!r}")
        values.append(val)
    return values


def _check(path, lineno: int, ok: bool, expected: str) -> None:
    if not ok:
        raise MapFormatError(path, lineno, expected)


def _group_speed_lines(path, rows, what: str, min_points: int = 3):
    """Group consecutive rows of equal first column into speed lines.

    ``rows`` is a list of ``(lineno, values)``. Returns a list of lists of rows, sorted by speed.
    """
    groups: list[list[tuple[int, list[float]]]] = []
    closed: dict[float, int] = {}
    for lineno, vals in rows:
        if groups and groups[-1][0][1][0] == vals[0]:
            groups[-1].append((lineno, vals))
            continue
        if vals[0] in closed:
            raise MapFormatError(
                path,
                lineno,
                f"the rows of each {what} must be contiguous; {what} {vals[0]:g} already ended at "
                f"line {closed[vals[0]]}",
            )
        if groups:
            closed[groups[-1][0][1][0]] = groups[-1][-1][0]
        groups.append([(lineno, vals)])
    first = rows[0][0]
    if len(groups) < 2:
        raise MapFormatError(
            path,
            first,
            f"expected at least 2 {what}s in the data block starting here, found {len(groups)}",
        )
    for grp in groups:
        if len(grp) < min_points:
            raise MapFormatError(
                path,
                grp[0][0],
                f"expected at least {min_points} points on each {what}; {what} {grp[0][1][0]:g} "
                f"starting here has {len(grp)}",
            )
    groups.sort(key=lambda g: g[0][1][0])
    return groups


def _frozen(a) -> np.ndarray:
    arr = np.array(a, dtype=float)
    arr.setflags(write=False)
    return arr


def _split_header_and_data(path, lines: list[str], ncols: int, what: str):
    """Header = everything up to the last line starting with a non-numeric token; then data rows.

    Returns ``(header_lines, header_numbers, rows)`` with ``rows = [(lineno, values)]``.
    """
    last_text = -1
    for i, text in enumerate(lines):
        toks = text.split()
        if toks and not _is_number(toks[0]):
            last_text = i
    header_numbers: list[float] = []
    for i in range(last_text + 1):
        toks = lines[i].split()
        if toks and _is_number(toks[0]):
            if len(toks) >= ncols and all(_is_number(t) for t in toks):
                # A data row before a text line: the text line sits inside the data block.
                raise MapFormatError(
                    path,
                    last_text + 1,
                    f"expected {ncols} numeric values ({what}) inside the data block that starts "
                    f"at line {i + 1}, found {lines[last_text].strip()!r}",
                )
            if all(_is_number(t) for t in toks):
                header_numbers.extend(float(t.replace("d", "e").replace("D", "E")) for t in toks)
    rows = []
    for i in range(last_text + 1, len(lines)):
        toks = lines[i].split()
        if toks:
            rows.append((i + 1, _numbers(path, i + 1, toks, ncols, what)))
    if not rows:
        raise MapFormatError(
            path,
            max(len(lines), 1),
            f"expected data rows of {ncols} numeric values ({what}) after the header, found none",
        )
    header = [ln.rstrip() for ln in lines[: last_text + 1]]
    return header, tuple(header_numbers), rows


@dataclass(frozen=True, eq=False)
class CompressorMapData:
    """Compressor map as read from the file, converted to SI. Points are in file order.

    Fields (per map point unless stated):

    - ``path``: source file; ``title``: first line of the file.
    - ``geometry``: the two geometric constants of line 2 of the source, unit not stated in the
      file (probably wheel diameters in m); kept for reference, not used.
    - ``speed`` [rad/s]: corrected shaft speed of the speed line of the point.
    - ``mass_flow`` [kg/s]: corrected mass flow.
    - ``pressure_ratio`` [-]: total-to-total pressure ratio.
    - ``efficiency`` [-]: total-to-total isentropic efficiency.
    - ``source_line`` [-]: line number of the point in the file.
    - ``line_offsets`` [-]: speed line ``j`` is ``slice(line_offsets[j], line_offsets[j+1])``;
      speed lines are sorted by increasing speed.
    - ``surge_speed`` [rad/s], ``surge_mass_flow`` [kg/s], ``surge_pressure_ratio`` [-]: the surge
      line section, by increasing flow.
    """

    path: str
    title: str
    geometry: tuple[float, float]
    speed: np.ndarray
    mass_flow: np.ndarray
    pressure_ratio: np.ndarray
    efficiency: np.ndarray
    source_line: np.ndarray
    line_offsets: np.ndarray
    surge_speed: np.ndarray
    surge_mass_flow: np.ndarray
    surge_pressure_ratio: np.ndarray

    @property
    def n_lines(self) -> int:
        """Number of speed lines."""
        return len(self.line_offsets) - 1

    @property
    def line_speeds(self) -> np.ndarray:
        """Corrected speed of each speed line [rad/s], increasing."""
        return self.speed[self.line_offsets[:-1]]

    def line(self, j: int) -> slice:
        """Index slice of the points of speed line ``j`` (0 = lowest speed)."""
        return slice(int(self.line_offsets[j]), int(self.line_offsets[j + 1]))


@dataclass(frozen=True, eq=False)
class TurbineMapData:
    """Turbine map as read from the file, converted to SI. Points sorted by PR on each line.

    Fields (per map point unless stated):

    - ``path``; ``title`` (first line); ``header`` (all header lines);
      ``header_values``: numbers found on purely numeric header lines (meaning not stated in the
      file; not used).
    - ``speed_parameter`` [rad/s/sqrt(K)]: N/sqrt(T_in,total) of the speed line of the point.
    - ``flow_parameter`` [kg/s*sqrt(K)/Pa]: m sqrt(T_in,total)/p_in,total.
    - ``pressure_ratio`` [-]: total-to-static, p_in,total / p_out,static.
    - ``efficiency`` [-]: total-to-static isentropic efficiency (mechanical losses not included).
    - ``source_line``, ``line_offsets``: as in :class:`CompressorMapData`.
    """

    path: str
    title: str
    header: tuple[str, ...]
    header_values: tuple[float, ...]
    speed_parameter: np.ndarray
    flow_parameter: np.ndarray
    pressure_ratio: np.ndarray
    efficiency: np.ndarray
    source_line: np.ndarray
    line_offsets: np.ndarray

    @property
    def n_lines(self) -> int:
        """Number of speed lines."""
        return len(self.line_offsets) - 1

    @property
    def line_speeds(self) -> np.ndarray:
        """Speed parameter of each speed line [rad/s/sqrt(K)], increasing."""
        return self.speed_parameter[self.line_offsets[:-1]]

    def line(self, j: int) -> slice:
        """Index slice of the points of speed line ``j`` (0 = lowest speed)."""
        return slice(int(self.line_offsets[j]), int(self.line_offsets[j + 1]))


@dataclass(frozen=True, eq=False)
class MechanicalLossData:
    """Mechanical (bearing) loss table, SI.

    - ``path``, ``title`` (first line), ``header`` (all header lines);
    - ``speed`` [rad/s]: shaft speed (the file's "1/s" column is revolutions per second; the unit
      is confirmed from the power column, see :func:`read_mechanical_losses`);
    - ``power`` [W]: loss power; ``torque`` [N m]: loss torque; ``source_line``.
    """

    path: str
    title: str
    header: tuple[str, ...]
    speed: np.ndarray
    power: np.ndarray
    torque: np.ndarray
    source_line: np.ndarray


def read_compressor_map(path: str | Path) -> CompressorMapData:
    """Read a compressor map in SAE format.

    Layout: line 1 a title; line 2 two numbers (geometric constants of the source); then data rows
    ``speed [rev/min]  mass_flow [kg/s]  pressure_ratio [-]  efficiency [-]`` (corrected speed and
    flow, total-to-total PR and isentropic efficiency), grouped in contiguous constant-speed lines
    (at least 2 lines of at least 3 points, each line ordered along the line); blank lines are
    ignored; then a section header line containing the word ``surge`` (e.g. ``Surge Line``) followed
    by rows ``speed [rev/min]  mass_flow [kg/s]  pressure_ratio [-]`` of the surge line (at least 2,
    increasing flow).

    Speeds are converted to rad/s. Raises :class:`MapFormatError` (file, line, expectation) for any
    other content, and :class:`OSError` if the file cannot be read.
    """
    lines = _read_lines(path)
    if len(lines) < 2:
        raise MapFormatError(
            path, len(lines) + 1, "expected a title line and a line with two geometric constants"
        )
    title = lines[0].strip()
    geometry = _numbers(path, 2, lines[1].split(), 2, "the two geometric constants of the source")
    data_what = "speed [rev/min], mass flow [kg/s], pressure ratio, efficiency"
    surge_what = "speed [rev/min], mass flow [kg/s], pressure ratio of the surge line"
    rows: list[tuple[int, list[float]]] = []
    surge_rows: list[tuple[int, list[float]]] = []
    surge_header = None
    for lineno, text in enumerate(lines[2:], start=3):
        toks = text.split()
        if not toks:
            continue
        if not _is_number(toks[0]):
            if surge_header is None and "surge" in text.lower():
                surge_header = lineno
                continue
            expected = (
                f"4 numeric values ({data_what}) or the 'Surge Line' section header"
                if surge_header is None
                else f"3 numeric values ({surge_what})"
            )
            raise MapFormatError(path, lineno, f"expected {expected}, found {text.strip()!r}")
        if surge_header is None:
            vals = _numbers(path, lineno, toks, 4, data_what)
            _check(
                path,
                lineno,
                vals[0] > 0 and vals[1] > 0 and vals[2] > 0,
                "expected positive speed, mass flow and pressure ratio",
            )
            _check(path, lineno, 0.0 < vals[3] <= 1.0, "expected an efficiency in (0, 1]")
            rows.append((lineno, vals))
        else:
            vals = _numbers(path, lineno, toks, 3, surge_what)
            _check(
                path,
                lineno,
                vals[0] > 0 and vals[1] > 0 and vals[2] > 0,
                "expected positive speed, mass flow and pressure ratio on the surge line",
            )
            if surge_rows:
                _check(
                    path,
                    lineno,
                    vals[1] > surge_rows[-1][1][1],
                    "expected the surge-line mass flow to increase from row to row",
                )
            surge_rows.append((lineno, vals))
    if not rows:
        raise MapFormatError(path, min(3, len(lines)), f"expected speed-line rows ({data_what})")
    if surge_header is None:
        raise MapFormatError(
            path,
            len(lines),
            "expected a 'Surge Line' section after the speed-line data, reached the end of file",
        )
    if len(surge_rows) < 2:
        raise MapFormatError(
            path,
            surge_header,
            f"expected at least 2 surge-line rows ({surge_what}) after this line",
        )
    groups = _group_speed_lines(path, rows, "speed line")
    flat = [r for g in groups for r in g]
    offsets = np.cumsum([0] + [len(g) for g in groups])
    offsets.setflags(write=False)
    surge = np.array([v for _, v in surge_rows])
    return CompressorMapData(
        path=str(path),
        title=title,
        geometry=(geometry[0], geometry[1]),
        speed=_frozen([v[0] * RPM for _, v in flat]),
        mass_flow=_frozen([v[1] for _, v in flat]),
        pressure_ratio=_frozen([v[2] for _, v in flat]),
        efficiency=_frozen([v[3] for _, v in flat]),
        source_line=_frozen([ln for ln, _ in flat]).astype(int),
        line_offsets=offsets,
        surge_speed=_frozen(surge[:, 0] * RPM),
        surge_mass_flow=_frozen(surge[:, 1]),
        surge_pressure_ratio=_frozen(surge[:, 2]),
    )


def read_turbine_map(path: str | Path) -> TurbineMapData:
    """Read a turbine map in SAE format.

    Layout: header lines (title, comments, column names; purely numeric header lines are kept in
    ``header_values``), ending with the last line that starts with a non-numeric token; then data
    rows ``speed_parameter [rev/min/sqrt(K)]  flow_parameter [kg/s*sqrt(K)/kPa]  PR_ts [-]
    eta_ts [-]`` grouped in contiguous constant-speed lines (at least 2 lines of at least 3 points
    with distinct PR > 1). Blank lines are ignored.

    Converted to SI: speed parameter in rad/s/sqrt(K), flow parameter in kg/s*sqrt(K)/Pa; the
    points of each line are sorted by pressure ratio. Raises :class:`MapFormatError`.
    """
    lines = _read_lines(path)
    what = "speed parameter [rev/min/sqrt(K)], flow parameter [kg/s sqrt(K)/kPa], PR, efficiency"
    header, header_values, rows = _split_header_and_data(path, lines, 4, what)
    for lineno, vals in rows:
        _check(
            path,
            lineno,
            vals[0] > 0 and vals[1] > 0,
            "expected a positive speed parameter and flow parameter",
        )
        _check(path, lineno, vals[2] > 1.0, "expected a turbine pressure ratio above 1")
        _check(path, lineno, 0.0 < vals[3] <= 1.0, "expected an efficiency in (0, 1]")
    groups = _group_speed_lines(path, rows, "speed line")
    flat = []
    for g in groups:
        g = sorted(g, key=lambda r: r[1][2])
        for a, b in zip(g[:-1], g[1:], strict=True):
            _check(
                path,
                b[0],
                b[1][2] > a[1][2],
                f"expected distinct pressure ratios on a speed line (same as line {a[0]})",
            )
        flat.extend(g)
    offsets = np.cumsum([0] + [len(g) for g in groups])
    offsets.setflags(write=False)
    return TurbineMapData(
        path=str(path),
        title=header[0].strip() if header else "",
        header=tuple(header),
        header_values=header_values,
        speed_parameter=_frozen([v[0] * RPM for _, v in flat]),
        flow_parameter=_frozen([v[1] * 1.0e-3 for _, v in flat]),
        pressure_ratio=_frozen([v[2] for _, v in flat]),
        efficiency=_frozen([v[3] for _, v in flat]),
        source_line=_frozen([ln for ln, _ in flat]).astype(int),
        line_offsets=offsets,
    )


def read_mechanical_losses(path: str | Path) -> MechanicalLossData:
    """Read a mechanical-loss table: header lines, then rows ``speed  power [W]  torque [N m]``.

    The speed unit is taken from the power column, which must equal torque times angular speed:
    if ``P = 2 pi n T`` (within 1 %) the speed column is rev/s (the ABB file's "1/s"), if
    ``P = n T`` it is rad/s. Speeds must increase strictly and torques be positive. Speeds are
    returned in rad/s. Raises :class:`MapFormatError`.
    """
    lines = _read_lines(path)
    what = "shaft speed [1/s], loss power [W], loss torque [N m]"
    header, _, rows = _split_header_and_data(path, lines, 3, what)
    _check(path, rows[0][0], len(rows) >= 2, "expected at least 2 rows in the loss table")
    for (_, a), (lineno, b) in zip(rows[:-1], rows[1:], strict=True):
        _check(path, lineno, b[0] > a[0], "expected strictly increasing shaft speeds")
    for lineno, v in rows:
        _check(
            path,
            lineno,
            v[0] > 0 and v[1] > 0 and v[2] > 0,
            "expected positive speed, loss power and loss torque",
        )
    ratio = np.array([v[1] / (v[0] * v[2]) for _, v in rows])
    if np.all(np.abs(ratio / (2.0 * math.pi) - 1.0) < 0.01):
        factor = 2.0 * math.pi
    elif np.all(np.abs(ratio - 1.0) < 0.01):
        factor = 1.0
    else:
        bad = int(np.argmax(np.minimum(np.abs(ratio / (2 * math.pi) - 1), np.abs(ratio - 1))))
        raise MapFormatError(
            path,
            rows[bad][0],
            "expected loss power = loss torque x angular speed (speed in rev/s or rad/s), "
            f"found power / (speed x torque) = {ratio[bad]:.4g}",
        )
    arr = np.array([v for _, v in rows])
    return MechanicalLossData(
        path=str(path),
        title=header[0].strip() if header else "",
        header=tuple(header),
        speed=_frozen(arr[:, 0] * factor),
        power=_frozen(arr[:, 1]),
        torque=_frozen(arr[:, 2]),
        source_line=_frozen([ln for ln, _ in rows]).astype(int),
    )


# --------------------------------------------------------------------------------------------------
# Smooth building blocks (work on floats, numpy arrays and CasADi expressions)
# --------------------------------------------------------------------------------------------------


def reg_root(x, delta):
    """Regularised signed square root ``x / (x^2 + delta^2)^(1/4)`` (Modelica ``regRoot``).

    Equals ``sign(x) sqrt(|x|)`` for ``|x| >> delta``, is smooth (C-infinity) with slope
    ``1/sqrt(delta)`` at 0. Works on floats, numpy arrays and CasADi expressions.
    """
    return x / (x * x + delta * delta) ** 0.25


def _softplus(x, width):
    # width * log(1 + exp(x / width)), written overflow-free; C-infinity despite fmax/fabs.
    return ca.fmax(x, 0) + width * ca.log1p(ca.exp(-ca.fabs(x) / width))


def smooth_clip(x, lower, upper, width):
    """Smoothly bound ``x`` to ``[lower, upper]`` (CasADi expression or number).

    ``y = lower + softplus(x - lower)``, then ``upper - softplus(upper - y)``, with
    ``softplus(v) = width * log(1 + exp(v / width))``. The deviation from ``x`` is below
    ``width * exp(-d / width)`` at distance ``d`` from a bound.
    """
    y = lower + _softplus(x - lower, width)
    return upper - _softplus(upper - y, width)


class _Cubic1D:
    """C1 piecewise cubic Hermite functions sharing knots, in truncated-power form.

    Given knots ``x`` (K), values ``y`` (K, m) and slopes ``d`` (K, m) of m functions, every
    function is ``f(x) = P0(u) + sum_k [a_k (u - u_k)_+^2 + b_k (u - u_k)_+^3]`` in the normalised
    coordinate ``u = (x - x_0)/(x_K - x_0)``, where ``P0`` is the cubic of the first interval and
    ``a_k``, ``b_k`` the jumps of the second and third Taylor coefficients at inner knot ``u_k``.
    This form needs no interval search (only ``fmax``), so it is a plain SX expression. Its terms
    cancel partly: values are rounded to ~1e-12 relative for ~20 knots (harmless for solvers, but
    finite-difference checks must use steps >~1e-5 of the range).
    """

    def __init__(self, x, y, d):
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        d = np.asarray(d, dtype=float)
        if y.ndim == 1:
            y, d = y[:, None], d[:, None]
        if x.size < 2 or np.any(np.diff(x) <= 0):
            raise ValueError("knots must be strictly increasing")
        self.x_first, self.x_last = float(x[0]), float(x[-1])
        self.length = self.x_last - self.x_first
        u = (x - x[0]) / self.length
        du = d * self.length
        h = np.diff(u)[:, None]
        delta = np.diff(y, axis=0) / h
        c2 = (3.0 * delta - 2.0 * du[:-1] - du[1:]) / h
        c3 = (du[:-1] + du[1:] - 2.0 * delta) / h**2
        rows = [y[0], du[0], c2[0], c3[0]]
        for k in range(1, x.size - 1):
            rows.append(c2[k] - (c2[k - 1] + 3.0 * c3[k - 1] * h[k - 1]))
            rows.append(c3[k] - c3[k - 1])
        self.coef = ca.DM(np.array(rows).T)  # (m, nb)
        self.inner = u[1:-1]

    def split(self, x):
        """``(x_c, d_lo, d_hi)``: x clamped to the knot range and the (signed) excess below/above.

        ``x = x_c + d_lo + d_hi`` with ``d_lo <= 0``, ``d_hi >= 0``; written so that the
        derivatives of the parts add up to 1 even exactly at an end knot.
        """
        d_lo = ca.fmin(x - self.x_first, 0)
        d_hi = ca.fmax(x - self.x_last, 0)
        return x - d_lo - d_hi, d_lo, d_hi

    def basis(self, xc):
        """Basis column vector at ``xc`` (inside the knot range) and its derivative w.r.t. x."""
        u = (xc - self.x_first) / self.length
        terms = [1, u, u**2, u**3]
        dterms = [0, 1, 2 * u, 3 * u**2]
        for uk in self.inner:
            p = ca.fmax(u - uk, 0)
            terms += [p**2, p**3]
            dterms += [2 * p, 3 * p**2]
        return ca.vertcat(*terms), ca.vertcat(*dterms) / self.length

    def value_slope(self, xc):
        """Values and slopes (m x 1 each) at ``xc`` inside the knot range."""
        b, db = self.basis(xc)
        return ca.mtimes(self.coef, b), ca.mtimes(self.coef, db)


def _cardinal_spline(x, left=None, right=None) -> _Cubic1D:
    """Cardinal functions ``w_j`` of the cubic spline on knots ``x``: ``s(x) = sum_j w_j(x) y_j``.

    ``left``/``right``: ``None`` for a natural end (s'' = 0), or a vector ``c`` for a clamped end
    with ``s'(end) = c . y`` (the spline stays linear in the data ``y``).
    """
    x = np.asarray(x, dtype=float)
    n = x.size
    slopes = np.zeros((n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = 1.0
        bc_l = (2, 0.0) if left is None else (1, float(left[j]))
        bc_r = (2, 0.0) if right is None else (1, float(right[j]))
        slopes[:, j] = CubicSpline(x, e, bc_type=(bc_l, bc_r))(x, 1)
    return _Cubic1D(x, np.eye(n), slopes)


def _spline_slopes(x, y, bc="not-a-knot"):
    """Knot slopes of the C2 cubic spline through (x, y) (y may be (K, m))."""
    if len(x) < 4 and bc == "not-a-knot":
        bc = "natural"
    return CubicSpline(x, y, bc_type=bc, axis=0)(x, 1)


def _is_symbolic(args) -> bool:
    return any(isinstance(a, (ca.SX, ca.MX, ca.DM)) for a in args)


def _call(fun: ca.Function, args):
    """Evaluate ``fun`` (scalar inputs and outputs) on floats, numpy arrays or CasADi objects.

    CasADi arguments (SX/MX/DM, 1x1 or 1xn rows) are passed through and CasADi objects returned.
    Otherwise the numeric arguments are broadcast, evaluated in one mapped call and returned as
    floats (scalar inputs) or numpy arrays of the broadcast shape.
    """
    if _is_symbolic(args):
        out = fun(*args)
        return out if isinstance(out, tuple) else (out,)
    arrays = np.broadcast_arrays(*[np.asarray(a, dtype=float) for a in args])
    shape = arrays[0].shape
    rows = [a.reshape(1, -1) for a in arrays]
    if rows[0].size == 0:
        return tuple(np.zeros(shape) for _ in range(fun.n_out()))
    out = fun(*rows)
    out = out if isinstance(out, tuple) else (out,)
    res = tuple(np.asarray(o.full()).reshape(shape) for o in out)
    if shape == ():
        return tuple(float(r) for r in res)
    return res


# --------------------------------------------------------------------------------------------------
# Compressor
# --------------------------------------------------------------------------------------------------


class CompressorMap:
    """Smooth compressor map on beta lines (Kurzke 1996), see the module docstring for equations.

    Parameters: ``data`` from :func:`read_compressor_map` (or use :meth:`from_file`);
    ``n_beta`` number of common beta values (uniform in [0, 1]); ``T_ref`` [K] and ``p_ref`` [Pa]
    reference state of the corrected quantities; ``eta_min``, ``eta_max`` [-] smooth bounds of the
    map efficiency and ``eta_width`` [-] their smoothing width.

    Attributes: ``data``; ``speed_lines`` [rad/s]; ``beta_grid`` [-];
    ``table_mass_flow`` [kg/s], ``table_pressure_ratio`` [-], ``table_efficiency`` [-]
    (shape ``(n_lines, n_beta)``, the resampled map); ``point_beta`` [-] the beta of every data
    point (aligned with ``data`` arrays); ``function`` the :class:`casadi.Function`
    ``(N_corr, beta, flow_scale, pr_scale, eff_scale, speed_scale) -> (m_corr, PR, eta)``;
    ``surge_function`` ``(m_corr, flow_scale, pr_scale) -> PR_surge``.
    """

    def __init__(
        self,
        data: CompressorMapData,
        *,
        n_beta: int = 21,
        T_ref: float = T_REF,
        p_ref: float = P_REF,
        eta_min: float = 0.3,
        eta_max: float = 0.95,
        eta_width: float = 0.01,
    ):
        if n_beta < 4:
            raise ValueError("n_beta must be at least 4")
        self.data = data
        self.T_ref = float(T_ref)
        self.p_ref = float(p_ref)
        self.eta_min, self.eta_max, self.eta_width = float(eta_min), float(eta_max), eta_width
        self.speed_lines = np.array(data.line_speeds)
        self.beta_grid = np.linspace(0.0, 1.0, n_beta)
        nl = data.n_lines
        point_beta = np.zeros(data.speed.size)
        tables = np.zeros((3, nl, n_beta))
        for j in range(nl):
            sl = data.line(j)
            idx = np.arange(sl.start, sl.stop)
            m, pr, eta = data.mass_flow[sl], data.pressure_ratio[sl], data.efficiency[sl]
            if m[0] > m[-1]:  # orient from the surge (low-flow) end to the choke end
                idx, m, pr, eta = idx[::-1], m[::-1], pr[::-1], eta[::-1]
            dm = np.diff(m) / max(np.ptp(m), 1e-12)
            dp = np.diff(pr) / max(np.ptp(pr), 1e-12)
            ds = np.hypot(dm, dp)
            if np.any(ds <= 1e-9):
                k = int(np.argmax(ds <= 1e-9))
                raise MapFormatError(
                    data.path,
                    int(data.source_line[idx[k + 1]]),
                    "expected distinct consecutive points on a speed line (repeated point)",
                )
            beta = np.concatenate([[0.0], np.cumsum(ds)]) / ds.sum()
            point_beta[idx] = beta
            for q, vals in enumerate((m, pr - 1.0, eta)):
                tables[q, j] = PchipInterpolator(beta, vals)(self.beta_grid)
        self.point_beta = point_beta
        self.point_beta.setflags(write=False)
        self.table_mass_flow = tables[0]
        self.table_pressure_ratio = tables[1] + 1.0
        self.table_efficiency = tables[2]
        # beta direction: monotone (Fritsch-Carlson) cubic through the common-beta samples of every
        # line, so m(beta) and PR(beta) keep the monotonicity of the speed lines (a C2 spline here
        # rings near the vertical choke end)
        self._beta = [
            _Cubic1D(
                self.beta_grid,
                t.T,
                PchipInterpolator(self.beta_grid, t.T, axis=0)(self.beta_grid, 1),
            )
            for t in tables
        ]
        # speed direction: cardinal spline weights, clamped at N_1 to the fan-law slope k/N_1
        n1 = self.speed_lines[0]
        e0 = np.zeros(nl)
        e0[0] = 1.0
        self._fan_exponent = (1, 2, 0)  # m ~ N, PR - 1 ~ N^2, eta held
        # (efficiency: zero slope at both ends, i.e. held constant below and above the map)
        self._speed = [
            _cardinal_spline(self.speed_lines, left=k / n1 * e0, right=None if k else np.zeros(nl))
            for k in self._fan_exponent
        ]
        self.function = self._build_function()
        self.surge_function = self._build_surge()

    @classmethod
    def from_file(cls, path: str | Path, **kwargs) -> CompressorMap:
        """Read ``path`` with :func:`read_compressor_map` and build the map (``kwargs`` as init)."""
        return cls(read_compressor_map(path), **kwargs)

    # -- expressions ------------------------------------------------------------------------------
    def _raw(self, n_map, beta):
        """Unscaled map values (m, PR - 1, eta_unbounded) as SX at map speed ``n_map``."""
        nl = self.data.n_lines
        n1 = float(self.speed_lines[0])
        spl = self._speed[0]
        nc, n_lo, n_hi = spl.split(n_map)
        bn, dbn = spl.basis(nc)
        bn_ext = bn + dbn * n_hi  # linear continuation above the top speed line
        bc, b_lo, b_hi = self._beta[0].split(beta)
        bb, dbb = self._beta[0].basis(bc)
        bb_ext = bb + dbb * (b_lo + b_hi)  # linear continuation in beta
        e0 = ca.DM.zeros(nl)
        e0[0] = 1.0
        out = []
        for q in range(3):
            line_vals = ca.mtimes(self._beta[q].coef, bb_ext)
            w = ca.mtimes(self._speed[q].coef, bn_ext)
            k = self._fan_exponent[q]
            if k:  # fan law below the lowest speed line (zero correction above it)
                ratio = (n1 + n_lo) / n1
                w = w + e0 * (ratio**k - 1.0)
            out.append(ca.dot(w, line_vals))
        return out

    def _build_function(self) -> ca.Function:
        n, beta, fs, ps, es, ss = (
            ca.SX.sym(s)
            for s in ("N_corr", "beta", "flow_scale", "pr_scale", "eff_scale", "speed_scale")
        )
        m, q, eta = self._raw(n / ss, beta)
        eta = smooth_clip(eta, self.eta_min, self.eta_max, self.eta_width)
        return ca.Function(
            "compressor_map",
            [n, beta, fs, ps, es, ss],
            [fs * m, 1.0 + ps * q, es * eta],
            ["N_corr", "beta", "flow_scale", "pr_scale", "eff_scale", "speed_scale"],
            ["m_corr", "PR", "eta"],
        )

    def _build_surge(self) -> ca.Function:
        d = self.data
        m, q = np.array(d.surge_mass_flow), np.array(d.surge_pressure_ratio) - 1.0
        # clamped at the first point to the fan-law slope of (PR-1) ~ m^2, natural at the top
        cs = CubicSpline(m, q, bc_type=((1, 2.0 * q[0] / m[0]), (2, 0.0)))
        spl = _Cubic1D(m, q, cs(m, 1))
        mc, fs, ps = ca.SX.sym("m_corr"), ca.SX.sym("flow_scale"), ca.SX.sym("pr_scale")
        x = mc / fs
        xc, d_lo, d_hi = spl.split(x)
        b, db = spl.basis(xc)
        val = ca.mtimes(spl.coef, b + db * d_hi)[0]  # linear above the last point
        val = val + q[0] * (((m[0] + d_lo) / m[0]) ** 2 - 1.0)  # (PR-1) ~ m^2 below the first
        return ca.Function(
            "compressor_surge_line",
            [mc, fs, ps],
            [1.0 + ps * val],
            ["m_corr", "flow_scale", "pr_scale"],
            ["PR_surge"],
        )

    # -- public evaluation -------------------------------------------------------------------------
    def evaluate(self, N_corr, beta, flow_scale=1.0, pr_scale=1.0, eff_scale=1.0, speed_scale=1.0):
        """Corrected mass flow, pressure ratio and efficiency at ``(N_corr, beta)``.

        ``N_corr`` [rad/s] corrected speed, ``beta`` [-] (0 surge end, 1 choke end of the map;
        values outside [0, 1] extrapolate linearly). Multipliers as in the module docstring::

            m_corr = flow_scale * m_map(N_corr/speed_scale, beta)             [kg/s]
            PR     = 1 + pr_scale * (PR_map(N_corr/speed_scale, beta) - 1)    [-]
            eta    = eff_scale * eta_map(N_corr/speed_scale, beta)             [-]

        Returns ``(m_corr, PR, eta)`` as floats, numpy arrays (broadcast shape) or CasADi
        expressions (if any argument is SX/MX/DM; those must be scalars or 1xn rows).
        """
        return _call(self.function, (N_corr, beta, flow_scale, pr_scale, eff_scale, speed_scale))

    def surge_pressure_ratio(self, m_corr, flow_scale=1.0, pr_scale=1.0):
        """Surge-line pressure ratio [-] at corrected mass flow ``m_corr`` [kg/s].

        ``PR_surge = 1 + pr_scale * (S(m_corr/flow_scale) - 1)`` where ``S`` is a C2 cubic spline
        of the file's surge line, continued as ``S - 1 ∝ m^2`` (fan laws) below the first point and
        linearly above the last. Same input types as :meth:`evaluate`.
        """
        return _call(self.surge_function, (m_corr, flow_scale, pr_scale))[0]

    def corrected_speed(self, N, T_in):
        """``N_corr = N / sqrt(T_in/T_ref)`` [rad/s] from shaft speed N [rad/s], T_in [K]."""
        return N / (T_in / self.T_ref) ** 0.5

    def corrected_mass_flow(self, m, T_in, p_in):
        """``m_corr = m sqrt(T_in/T_ref) / (p_in/p_ref)`` [kg/s]; m [kg/s], T_in [K], p_in [Pa]."""
        return m * (T_in / self.T_ref) ** 0.5 / (p_in / self.p_ref)

    def mass_flow(self, m_corr, T_in, p_in):
        """Actual mass flow [kg/s] from corrected flow ``m_corr`` [kg/s], T_in [K], p_in [Pa]."""
        return m_corr * (p_in / self.p_ref) / (T_in / self.T_ref) ** 0.5


# --------------------------------------------------------------------------------------------------
# Turbine
# --------------------------------------------------------------------------------------------------


class TurbineMap:
    """Smooth turbine map in (speed parameter, pressure ratio); equations in the module docstring.

    Parameters: ``data`` from :func:`read_turbine_map` (or :meth:`from_file`); ``kappa`` [-]
    isentropic exponent used only in the velocity-ratio coordinate of the efficiency (1.35,
    exhaust gas); ``eta_min``, ``eta_max``, ``eta_width`` [-] smooth efficiency bounds;
    ``choke_exponent`` [-] exponent ``p`` of the choking continuation of the flow parameter;
    ``pr_delta`` [-] regularisation of the square root of the ellipse law near PR = 1 (see
    :func:`reg_root`).

    Attributes: ``data``; ``speed_lines`` [rad/s/sqrt(K)]; ``choke_flow_parameters``
    [kg/s*sqrt(K)/Pa] the limit of the flow parameter of each speed line for PR -> infinity;
    ``function`` the :class:`casadi.Function`
    ``(speed_param, PR, flow_scale, eff_scale, speed_scale) -> (flow_param, eta)``.
    """

    def __init__(
        self,
        data: TurbineMapData,
        *,
        kappa: float = 1.35,
        eta_min: float = 0.1,
        eta_max: float = 0.95,
        eta_width: float = 0.01,
        choke_exponent: float = 4.0,
        pr_delta: float = 0.01,
    ):
        self.data = data
        self.kappa = float(kappa)
        self.eta_min, self.eta_max, self.eta_width = float(eta_min), float(eta_max), eta_width
        self.pr_delta = float(pr_delta)
        self.speed_lines = np.array(data.line_speeds)
        self.n_ref = float(np.mean(self.speed_lines))
        self.choke_exponent = float(choke_exponent)
        self._flow_lines = []
        self._eta_lines = []
        for j in range(data.n_lines):
            sl = data.line(j)
            pr, phi, eta = data.pressure_ratio[sl], data.flow_parameter[sl], data.efficiency[sl]
            self._flow_lines.append(self._flow_line(pr, phi))
            x = self._speed_ratio(float(self.speed_lines[j]), pr)
            self._eta_lines.append((x[::-1], eta[::-1]))  # increasing blade speed ratio
        self.choke_flow_parameters = np.array([ln["phi_n"] + ln["tail"] for ln in self._flow_lines])
        # efficiency lines: cubic spline in x, parabolic continuation with the line's curvature
        curv = []
        for x, eta in self._eta_lines:
            c = 2.0 * np.polyfit(x, eta, 2)[0] if len(x) >= 3 else 0.0
            curv.append(c)
        curv = np.array(curv)
        good = curv < 0
        fallback = float(np.mean(curv[good])) if np.any(good) else -1.0
        self._eta_lines = [
            (_Cubic1D(x, eta, _spline_slopes(x, eta)), c if c < 0 else fallback)
            for (x, eta), c in zip(self._eta_lines, curv, strict=True)
        ]
        zero = np.zeros(data.n_lines)
        self._weights = _cardinal_spline(self.speed_lines, left=zero, right=zero)
        self.function = self._build_function()

    @classmethod
    def from_file(cls, path: str | Path, **kwargs) -> TurbineMap:
        """Read ``path`` with :func:`read_turbine_map` and build the map (``kwargs`` as init)."""
        return cls(read_turbine_map(path), **kwargs)

    # -- helpers ----------------------------------------------------------------------------------
    def _ellipse_root(self, pr):
        """Regularised sqrt(1 - PR^-2) (numbers or CasADi)."""
        return reg_root(1.0 - pr**-2, self.pr_delta)

    def _speed_ratio(self, n, pr):
        """Blade speed ratio proxy x = (N/N_ref) / sqrt(1 - PR^-((kappa-1)/kappa)), regularised.

        ``u/c_s = (D/2) (N/sqrt(T_in)) / sqrt(2 cp (1 - PR^-((kappa-1)/kappa)))``, so x is the blade
        speed ratio up to a constant factor. The root is ``(v^2 + delta^2)^(1/4)`` with
        ``delta = 1e-4``, finite at PR = 1 (numbers or CasADi).
        """
        v = 1.0 - pr ** (-(self.kappa - 1.0) / self.kappa)
        return (n / self.n_ref) / (v * v + 1e-8) ** 0.25

    def _flow_line(self, pr, phi):
        """Per-line flow data: Hermite pieces and the two continuation laws."""
        d = self.pr_delta
        slopes = PchipInterpolator(pr, phi)(pr, 1)
        z = 1.0 - pr**-2
        r = reg_root(z, d)
        dr = (0.5 * z**2 + d**2) * (z**2 + d**2) ** -1.25 * 2.0 * pr**-3  # d r / d PR
        psi = phi / r
        # ellipse-law blend below PR_1: psi linear with the slope of the first two points,
        # limited so that psi(PR=1) stays above psi_1/2 and phi stays monotone (Fritsch-Carlson)
        a = (psi[1] - psi[0]) / (pr[1] - pr[0])
        a = min(a, 0.5 * psi[0] / (pr[0] - 1.0))
        secant = (phi[1] - phi[0]) / (pr[1] - pr[0])
        s1 = float(np.clip(a * r[0] + psi[0] * dr[0], 0.0, 3.0 * max(secant, 0.0)))
        a = (s1 - psi[0] * dr[0]) / r[0]
        slopes[0] = s1
        slopes[-1] = self._end_slope(pr, phi, float(slopes[-1]))
        return {
            "spline": _Cubic1D(pr, phi, slopes),
            "pr1": float(pr[0]),
            "psi1": float(psi[0]),
            "a": float(a),
            "phi1": float(phi[0]),
            "pr_n": float(pr[-1]),
            "phi_n": float(phi[-1]),
            # phi_inf - phi_n of the choking continuation (slope s_n at PR_n)
            "tail": float(slopes[-1] * pr[-1] / self.choke_exponent),
        }

    @staticmethod
    def _end_slope(pr, phi, pchip_slope):
        """Slope of the flow parameter at the highest-PR point of a speed line.

        The last three points are matched exactly by a saturating (choking) law
        ``phi = A - B exp(-PR/L)``; its slope at the last point is returned. The three-point end
        formula of monotone cubic interpolation would give 0 for these strongly concave ends (a
        line that stops abruptly). If the end is not concave, the larger of that formula and the
        last secant is used.
        """
        x0, x1, x2 = (float(v) for v in pr[-3:])
        d2 = (phi[-2] - phi[-3]) / (x1 - x0)
        d1 = (phi[-1] - phi[-2]) / (x2 - x1)
        if not 0.0 < d1 < d2:
            return max(pchip_slope, d1, 0.0)
        h1, h2 = x2 - x1, x1 - x0

        def ratio(lam):  # ratio of the last two secants of the exponential law, rate lam = 1/L
            return (
                math.exp(-lam * h2) * (-math.expm1(-lam * h1) / h1) / (-math.expm1(-lam * h2) / h2)
            )

        lam = brentq(lambda v: ratio(v) - d1 / d2, 1e-9, 1e3 / h1, xtol=1e-14, rtol=1e-12)
        # secant d1 = B exp(-lam x1) (1 - exp(-lam h1)) / h1; slope at x2 = B lam exp(-lam x2)
        return d1 * lam * h1 * math.exp(-lam * h1) / (-math.expm1(-lam * h1))

    def _line_flow(self, line, pr):
        spl = line["spline"]
        prc, d_lo, d_hi = spl.split(pr)
        val = spl.value_slope(prc)[0][0]
        pr_lo = line["pr1"] + d_lo
        below = (line["psi1"] + line["a"] * d_lo) * self._ellipse_root(pr_lo) - line["phi1"]
        # choking: phi_n + tail (1 - (PR/PR_n)^-p), slope s_n at PR_n, limit phi_n + tail
        above = line["tail"] * (
            1.0 - ((line["pr_n"] + d_hi) / line["pr_n"]) ** -self.choke_exponent
        )
        return val + below + above

    @staticmethod
    def _line_eta(line, x):
        spl, curv = line
        xc, d_lo, d_hi = spl.split(x)
        v, s = spl.value_slope(xc)
        dx = d_lo + d_hi
        return v[0] + s[0] * dx + 0.5 * curv * dx**2

    def _build_function(self) -> ca.Function:
        ns, pr, fs, es, ss = (
            ca.SX.sym(s) for s in ("speed_param", "PR", "flow_scale", "eff_scale", "speed_scale")
        )
        n_map = ns / ss
        nc, _, _ = self._weights.split(n_map)  # nearest line held outside (zero end slopes)
        b, _ = self._weights.basis(nc)
        w = ca.mtimes(self._weights.coef, b)
        phi = ca.vertcat(*[self._line_flow(line, pr) for line in self._flow_lines])
        x = self._speed_ratio(n_map, pr)
        eta = ca.vertcat(*[self._line_eta(line, x) for line in self._eta_lines])
        eta_map = smooth_clip(ca.dot(w, eta), self.eta_min, self.eta_max, self.eta_width)
        return ca.Function(
            "turbine_map",
            [ns, pr, fs, es, ss],
            [fs * ca.dot(w, phi), es * eta_map],
            ["speed_param", "PR", "flow_scale", "eff_scale", "speed_scale"],
            ["flow_param", "eta"],
        )

    # -- public evaluation -------------------------------------------------------------------------
    def evaluate(self, speed_param, PR, flow_scale=1.0, eff_scale=1.0, speed_scale=1.0):
        """Flow parameter and total-to-static efficiency.

        ``speed_param`` [rad/s/sqrt(K)] = N/sqrt(T_in,total), ``PR`` [-] total-to-static pressure
        ratio (> 0)::

            flow_param = flow_scale * phi_map(speed_param/speed_scale, PR)   [kg/s*sqrt(K)/Pa]
            eta        = eff_scale * eta_map(speed_param/speed_scale, PR)    [-]

        Returns ``(flow_param, eta)``; input/output types as :meth:`CompressorMap.evaluate`.
        """
        return _call(self.function, (speed_param, PR, flow_scale, eff_scale, speed_scale))

    @staticmethod
    def speed_parameter(N, T_in):
        """``N / sqrt(T_in)`` [rad/s/sqrt(K)]; N [rad/s], T_in [K] (turbine inlet, total)."""
        return N / T_in**0.5

    @staticmethod
    def flow_parameter(m, T_in, p_in):
        """``m sqrt(T_in) / p_in`` [kg/s*sqrt(K)/Pa]; m [kg/s], T_in [K], p_in [Pa]."""
        return m * T_in**0.5 / p_in

    @staticmethod
    def mass_flow(flow_param, T_in, p_in):
        """Mass flow [kg/s] from flow parameter [kg/s*sqrt(K)/Pa], T_in [K], p_in [Pa]."""
        return flow_param * p_in / T_in**0.5


# --------------------------------------------------------------------------------------------------
# Mechanical losses
# --------------------------------------------------------------------------------------------------


class MechanicalLosses:
    """Smooth shaft loss torque versus speed.

    Inside the table: C1 piecewise cubic Hermite through the points (Fritsch-Carlson slopes inside,
    the quadratic-law slopes ``2 T/omega`` at both ends). Outside: ``T = T_1 omega |omega| /
    omega_1^2`` below the first point (odd, so the torque opposes reverse rotation) and
    ``T = T_n (omega/omega_n)^2`` above the last.

    Attributes: ``data``; ``function`` the :class:`casadi.Function` ``(omega, scale) -> torque``.
    """

    def __init__(self, data: MechanicalLossData):
        self.data = data
        w, t = np.array(data.speed), np.array(data.torque)
        slopes = PchipInterpolator(w, t)(w, 1)
        slopes[0], slopes[-1] = 2.0 * t[0] / w[0], 2.0 * t[-1] / w[-1]
        spl = _Cubic1D(w, t, slopes)
        omega, scale = ca.SX.sym("omega"), ca.SX.sym("scale")
        wc, d_lo, d_hi = spl.split(omega)
        val = spl.value_slope(wc)[0][0]
        w_lo, w_hi = w[0] + d_lo, w[-1] + d_hi
        val = val + t[0] * (w_lo * ca.fabs(w_lo) / w[0] ** 2 - 1.0)
        val = val + t[-1] * (w_hi**2 / w[-1] ** 2 - 1.0)
        self.function = ca.Function(
            "mechanical_losses", [omega, scale], [scale * val], ["omega", "scale"], ["torque"]
        )

    @classmethod
    def from_file(cls, path: str | Path) -> MechanicalLosses:
        """Read ``path`` with :func:`read_mechanical_losses` and build the interpolant."""
        return cls(read_mechanical_losses(path))

    def torque(self, omega, scale=1.0):
        """Loss torque [N m] at shaft speed ``omega`` [rad/s], times the multiplier ``scale``."""
        return _call(self.function, (omega, scale))[0]

    def power(self, omega, scale=1.0):
        """Loss power [W] = torque x omega at shaft speed ``omega`` [rad/s]."""
        return self.torque(omega, scale) * omega
