"""The seed paper's data-generation designs DG1-DG3 (Tables 7-8, Section 7.2) as tables.

Every case is evaluated at the four loads 25 / 50 / 75 / 100 % with the ambient temperature
sampled by Latin hypercube over 25-35 degC (298.15-308.15 K) within each group of equal
settings (one stratum per sample: the ambient temperatures of a group cover the range evenly),
plus the healthy class:

- **DG1** (detection): healthy, an exhaust-valve (EV) leak, an intake-valve (IV) leak, on
  cylinder 1 ("1 location"), at the three anomaly steps of the FMECA table (0.1, 0.3, 0.5 mm:
  acceptable, slight, severe). Classes ``healthy``, ``ev_leak``, ``iv_leak``.
- **DG2** (identification): EV, IV and both on cylinder 1 at 42 severity combinations: the
  grid EV 0-0.6 mm x IV 0-0.5 mm in 0.1 mm steps (7 x 6 = 42 including no leak, which is the
  healthy class; the paper gives the number 42, not the grid: this grid is the one that has 42
  combinations inside the FMECA input ranges, IV 0-0.75 mm and EV 0-1.0 mm). Classes
  ``healthy``, ``ev_leak``, ``iv_leak``, ``ev_iv_leak``.
- **DG3** (isolation): EV or IV leak on each of the 8 cylinders at the two leaking steps of the
  FMECA table (0.3, 0.5 mm). Classes ``healthy``, ``ev_leak_cyl1`` ... ``ev_leak_cyl8``,
  ``iv_leak_cyl1`` ...

The counts (:data:`COUNTS`, per load) add up to 79,980 samples as in the paper (Section 7.2;
the paper gives the total and its test-set sizes, not the split by case, so the split is ours):
DG1 19,980 (4 x 4,995: each class 1,665 per load, a leak class 555 per severity), DG2 29,400
(42 combinations x 4 loads x 175), DG3 30,600 (4 x 7,650: each of the 16 leak classes and the
healthy class 450 per load, a leak class 225 per severity).

A design is one table per case, ordered by load, group and ambient temperature, with the
columns of :data:`DESIGN_COLUMNS`; ``--samples N`` scales the design to N samples: the cases
in proportion to their full sizes, then the groups of each case in proportion to theirs, both
rounded by largest remainders (so the counts add up to N; a group may get none when a case's
share is below its number of groups).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from .fmeca import FailureMode

CASES = ("DG1", "DG2", "DG3")
LOADS = (25.0, 50.0, 75.0, 100.0)
#: ambient temperature range of the data generation [K] (25-35 degC, Table 8)
AMBIENT = (298.15, 308.15)
#: DG2's severity grid [mm]: EV 0..0.6, IV 0..0.5 in 0.1 mm steps (42 combinations)
DG2_EV_MM = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6)
DG2_IV_MM = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5)
#: samples per load of each group (see the module docstring)
COUNTS = {
    "DG1": {"healthy": 1665, "leak_per_severity": 555},
    "DG2": {"per_combination": 175},
    "DG3": {"healthy": 450, "leak_per_severity": 225},
}
#: the fault label of (EV leak, IV leak) present, as in docs/recordings.md (``none``: healthy;
#: the dataset writes it empty)
FAULTS = {(0, 0): "none", (1, 0): "ev_leak", (0, 1): "iv_leak", (1, 1): "ev_iv_leak"}
#: the columns of a design table (point ids are the index)
DESIGN_COLUMNS = (
    "case",
    "class",
    "condition",
    "fault",
    "cylinder",
    "ev_leak_mm",
    "iv_leak_mm",
    "severity",
    "load_pct",
    "ambient_T",
)


@dataclass(frozen=True)
class Group:
    """Samples of equal settings (all but the ambient temperature) in one case."""

    case: str
    cls: str
    fault: str  # none, ev_leak, iv_leak, ev_iv_leak
    cylinder: int  # 0: none
    ev_mm: float
    iv_mm: float
    load: float
    count: int


def severity_label(ev_mm: float, iv_mm: float, steps_mm, labels) -> str:
    """The FMECA step label of the larger leak: the label of the first step at or above it
    (``none`` for no leak); steps and labels from the valve rows of the FMECA table."""
    x = max(ev_mm, iv_mm)
    for s, lab in zip(steps_mm, labels, strict=True):
        if x <= s + 1e-12:
            return lab
    return labels[-1]


def _valve_steps(modes: list[FailureMode]) -> tuple[list[float], list[str]]:
    by_id = {m.id: m for m in modes}
    for need in ("EV_LEAK", "IV_LEAK"):
        if need not in by_id:
            raise ValueError(
                f"the FMECA table has no {need} row: the DG1-DG3 designs are valve-leak designs"
            )
    ev, iv = by_id["EV_LEAK"], by_id["IV_LEAK"]
    if ev.steps != iv.steps or ev.step_labels != iv.step_labels:
        raise ValueError("the EV_LEAK and IV_LEAK rows must have the same steps (Table 9)")
    return [s * 1e3 for s in ev.steps], list(ev.step_labels)


def groups(case: str, modes: list[FailureMode], cylinders: int = 8, loads=LOADS) -> list[Group]:
    """The full-size groups of a case (counts of :data:`COUNTS`) at ``loads`` [%] (default the
    four of Table 7), in design order."""
    steps, _ = _valve_steps(modes)
    leaks = [s for s in steps if s > 0]  # 0.1, 0.3, 0.5 mm
    out: list[Group] = []
    for load in loads:
        load = float(load)
        if case == "DG1":
            c = COUNTS["DG1"]
            out.append(Group(case, "healthy", "none", 0, 0.0, 0.0, load, c["healthy"]))
            for fault in ("ev_leak", "iv_leak"):
                for s in leaks:
                    ev, iv = (s, 0.0) if fault == "ev_leak" else (0.0, s)
                    out.append(Group(case, fault, fault, 1, ev, iv, load, c["leak_per_severity"]))
        elif case == "DG2":
            n = COUNTS["DG2"]["per_combination"]
            for ev in DG2_EV_MM:
                for iv in DG2_IV_MM:
                    fault = FAULTS[(int(ev > 0), int(iv > 0))]
                    cls = "healthy" if fault == "none" else fault
                    out.append(
                        Group(case, cls, fault, 0 if fault == "none" else 1, ev, iv, load, n)
                    )
        elif case == "DG3":
            c = COUNTS["DG3"]
            out.append(Group(case, "healthy", "none", 0, 0.0, 0.0, load, c["healthy"]))
            for fault in ("ev_leak", "iv_leak"):
                for s in leaks[1:]:  # slight and severe
                    for cyl in range(1, cylinders + 1):  # one first-cylinder point, rotated
                        ev, iv = (s, 0.0) if fault == "ev_leak" else (0.0, s)
                        out.append(
                            Group(
                                case,
                                f"{fault}_cyl{cyl}",
                                fault,
                                cyl,
                                ev,
                                iv,
                                load,
                                c["leak_per_severity"],
                            )  # fmt: skip
                        )
        else:
            raise ValueError(f"unknown case {case!r}; the cases are {', '.join(CASES)}")
    return out


def _largest_remainder(weights: np.ndarray, total: int) -> np.ndarray:
    """Integers proportional to ``weights`` that add up to ``total`` (Hamilton's method; ties
    to the earlier group)."""
    w = np.asarray(weights, float)
    exact = w * total / w.sum()
    base = np.floor(exact).astype(int)
    left = total - int(base.sum())
    order = np.lexsort((np.arange(len(w)), -(exact - base)))
    base[order[:left]] += 1
    return base


def scaled_groups(
    cases, modes, samples: int | None = None, cylinders: int = 8, loads=LOADS
) -> list[Group]:
    """The groups of ``cases``, every count scaled so that they add up to ``samples``
    (None: the full design)."""
    gs = [g for case in cases for g in groups(case, modes, cylinders, loads)]
    if samples is None:
        return gs
    if int(samples) < 1:
        raise ValueError(f"--samples must be at least 1, got {samples}")
    # first the cases in proportion to their full sizes, then the groups within each case
    per_case = _largest_remainder(
        np.array([sum(g.count for g in gs if g.case == c) for c in cases]), int(samples)
    )
    out = []
    for case, n_case in zip(cases, per_case, strict=True):
        mine = [g for g in gs if g.case == case]
        counts = _largest_remainder(np.array([g.count for g in mine]), int(n_case))
        out += [
            Group(g.case, g.cls, g.fault, g.cylinder, g.ev_mm, g.iv_mm, g.load, int(n))
            for g, n in zip(mine, counts, strict=True)
        ]
    return out


def lhs_1d(n: int, low: float, high: float, rng: np.random.Generator) -> np.ndarray:
    """A one-dimensional Latin hypercube of n points in [low, high]: one uniform point in each
    of n equal strata, in random order."""
    u = (rng.permutation(n) + rng.random(n)) / n
    return low + u * (high - low)


def build_design(
    modes: list[FailureMode],
    cases=CASES,
    samples: int | None = None,
    seed: int = 0,
    cylinders: int = 8,
    loads=LOADS,
) -> dict[str, pd.DataFrame]:
    """The design tables of ``cases`` ({case: table}, point ids 0.. per case) at ``loads``
    (default the four of Table 7; fewer for quick runs).

    Each group's ambient temperatures are a 1-D Latin hypercube over :data:`AMBIENT` from
    ``numpy.random.SeedSequence(seed, spawn_key=(case number, group number))``, sorted within
    the group (neighbours in ambient temperature follow each other).
    """
    steps, labels = _valve_steps(modes)
    out = {}
    gs = scaled_groups(cases, modes, samples, cylinders, loads)
    for ci, case in enumerate(CASES):
        if case not in cases:
            continue
        mine = [g for g in gs if g.case == case]
        amb = []
        for gi, g in enumerate(mine):
            rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(ci, gi)))
            amb.append(np.sort(lhs_1d(g.count, *AMBIENT, rng)))
        counts = [g.count for g in mine]

        def col(values, counts=counts):
            return np.repeat(np.asarray(values, dtype=object), counts)

        df = pd.DataFrame(
            {
                "case": col([g.case for g in mine]),
                "class": col([g.cls for g in mine]),
                "condition": col(["healthy" if g.fault == "none" else "anomalous" for g in mine]),
                "fault": col([g.fault for g in mine]),
                "cylinder": np.repeat([g.cylinder for g in mine], counts),
                "ev_leak_mm": np.repeat([g.ev_mm for g in mine], counts).astype(float),
                "iv_leak_mm": np.repeat([g.iv_mm for g in mine], counts).astype(float),
                "severity": col([severity_label(g.ev_mm, g.iv_mm, steps, labels) for g in mine]),
                "load_pct": np.repeat([g.load for g in mine], counts).astype(float),
                "ambient_T": np.concatenate(amb) if amb else np.zeros(0),
            }
        )
        for c in ("case", "class", "condition", "fault", "severity"):
            df[c] = df[c].astype(str)
        df["cylinder"] = df["cylinder"].astype(np.int64)
        df.index = pd.RangeIndex(len(df), name="point")
        out[case] = df
    return out


def composition(designs: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """The composition table: samples per case and class (columns ``case``, ``class``,
    ``count``) with a ``total`` row per case and one for everything."""
    rows = []
    for case, d in designs.items():
        for cls, n in d.groupby("class", sort=False).size().items():
            rows.append((case, cls, int(n)))
        rows.append((case, "total", int(len(d))))
    rows.append(("all", "total", int(sum(len(d) for d in designs.values()))))
    return pd.DataFrame(rows, columns=["case", "class", "count"])


def full_counts(modes, cylinders: int = 8) -> dict[str, int]:
    """Samples per case of the full design (without building it)."""
    return {c: sum(g.count for g in groups(c, modes, cylinders)) for c in CASES}


def write_design(designs: dict[str, pd.DataFrame], folder: str | Path) -> list[Path]:
    """Write each case's design as ``<folder>/<case>.csv`` (point ids in column ``point``) and
    the composition table as ``<folder>/composition.csv``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for case, d in designs.items():
        p = folder / f"{case}.csv"
        d.reset_index().to_csv(p, index=False, float_format="%.17g")
        paths.append(p)
    p = folder / "composition.csv"
    composition(designs).to_csv(p, index=False)
    paths.append(p)
    return paths


def read_design(path: str | Path) -> pd.DataFrame:
    """Read a design written by :func:`write_design` (the study runner's checked CSV reader)."""
    from seatwin.studies import read_design_csv

    d = read_design_csv(path)
    missing = [c for c in DESIGN_COLUMNS if c not in d.columns]
    if missing:
        raise ValueError(f"design file {path}: missing column(s) {missing}")
    return d[list(DESIGN_COLUMNS)]
