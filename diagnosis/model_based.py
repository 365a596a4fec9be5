"""Model-based fault diagnosis: residuals against the healthy model, signatures from exact
sensitivities, detection by a chi-square test, isolation and severity by fitting each fault
hypothesis.

Nothing here names a machine: a :class:`FaultModel` supplies the predictions, sensitivities,
fault hypotheses and recording schema (the reference engine's is
:class:`seatwin.diagnosis.engine_faults.EngineFaultModel`).

For one recorded steady point with conditions ``c`` (load, ambient temperature), measured
values ``y`` and uncertainties ``sigma`` over the recorded channels:

1. **Residual.** ``r = (y - f(c, 0)) / sigma``: measurement minus the healthy model at the same
   conditions, scaled by each sensor's standard uncertainty. Under the healthy hypothesis with
   a correct model, ``r`` is standard normal and ``chi2_0 = |r|^2`` follows chi-square with m
   (the number of channels) degrees of freedom: ``p_value`` in the result.
2. **Signatures.** A hypothesis h moves the parameters ``p = p0 + A_h s`` with severity
   ``s`` (k_h components, in the hypothesis' unit; ``A_h`` = ``scale``). Its signature is
   ``S_h = diag(1/sigma) (df/dp) A_h`` at the healthy point, from the model's exact
   sensitivities (channels the model cannot differentiate get their column from the first
   nonlinear evaluation, below).
3. **Fit.** Each hypothesis is fitted first linearly (``min |r - S_h s|^2`` within the
   severity bounds), then the most likely ones nonlinearly: ``min_s |(y - f(c, s)) / sigma|^2``
   by Gauss-Newton steps with the signature as the first Jacobian and Broyden updates from the
   model evaluations (a secant in one dimension: no further derivatives are needed). A
   nonlinear fit starts from the linear one's severity, or, when a hypothesis fitted
   nonlinearly before moves a superset or a subset of its parameters (a combined fault and
   its part), from that fit's parameter changes: the same minimum from a closer start (the
   linear estimate of a strongly nonlinear response can be twice the true severity). A model
   may offer a nearer start from what it has solved already (``FaultModel.nonlinear_start``:
   the engine's leak ladders), with the Jacobian there in place of the signature.
4. **Detection and isolation.** The generalised likelihood ratio of the best hypothesis
   against the healthy engine, ``chi2_0 - chi2_h``, is chi-square with k_h degrees of freedom
   under the healthy hypothesis; the row is anomalous when it exceeds ``c_detect`` =
   chi2.ppf(1 - alpha / N, 1) (level ``alpha``, Bonferroni over the N hypotheses). Each
   further severity component costs ``c_extra`` = chi2.ppf(1 - alpha, 1) (a nested
   likelihood-ratio test: a combined fault must explain the data better than either part).
   With the scores ``q_0 = chi2_0`` (healthy) and ``q_h = chi2_h + c_detect + (k_h - 1)
   c_extra``, the probabilities are ``exp(-q/2)`` normalised: the chosen hypothesis has the
   lowest score, its probability is the confidence, the others are the alternatives.
5. **Severity uncertainty.** ``cov(s) = (J^T J)^-1`` with J the scaled Jacobian at the fit
   (Gauss-Newton, unit-variance scaled residuals): ``severity_sigma = sqrt(diag(cov))``.

:func:`isolability` tabulates from the signatures which hypotheses the channels can tell apart
at a given severity and which extra channel would separate those they cannot.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import pandas as pd
from scipy import stats
from scipy.optimize import lsq_linear
from seatwin.models.recordings import Recordings, RecordingSchema


@dataclass(frozen=True)
class FaultHypothesis:
    """One fault hypothesis: a failure mode at a location with its severity components.

    ``parameters``: the model parameters the fault moves; ``scale`` [parameter SI unit per
    severity unit]: ``p = p_healthy + scale * severity`` for each parameter; ``components``:
    which severity component moves each parameter (default: one each, in order); ``bounds``:
    admissible range of every severity component [severity unit].
    """

    fault: str
    location: int | None
    parameters: tuple[str, ...]
    scale: tuple[float, ...]
    bounds: tuple[float, float] = (0.0, math.inf)
    unit: str = ""
    components: tuple[int, ...] | None = None
    names: tuple[str, ...] = ()

    @property
    def id(self) -> str:
        return self.fault if self.location is None else f"{self.fault}@{self.location}"

    @property
    def n_components(self) -> int:
        comp = self.components or tuple(range(len(self.parameters)))
        return max(comp) + 1

    def matrix(self) -> np.ndarray:
        """A_h (n_parameters x n_components): parameter change per unit of each component."""
        comp = self.components or tuple(range(len(self.parameters)))
        a = np.zeros((len(self.parameters), self.n_components))
        for i, (c, s) in enumerate(zip(comp, self.scale, strict=True)):
            a[i, c] = s
        return a

    def parameter_values(self, severity: Sequence[float]) -> dict[str, float]:
        """The parameter changes [SI] of ``severity`` (one value per component)."""
        dp = self.matrix() @ np.asarray(severity, float).reshape(-1)
        return dict(zip(self.parameters, map(float, dp), strict=True))


class FaultModel(Protocol):
    """What a model supplies to model-based diagnosis.

    ``predict(conditions, changes)``: the channels {name: value [channel unit]} at conditions
    {condition: value} with the parameter changes {parameter: SI change from the healthy
    value}; ``sensitivity(conditions, changes, parameters)``: exact derivatives {channel:
    {parameter: d channel / d parameter}} there (channels the model cannot differentiate
    left out); ``hypotheses``: the fault hypotheses; ``schema``: the recording schema;
    ``location_name``: what a location is called (``cylinder``).

    Optional: ``nonlinear_start(hypothesis, conditions, channels, r, sigma)`` -> ``(severity,
    S)`` or None: a start of the hypothesis' nonlinear fit nearer than its linear estimate
    (the severity and the scaled Jacobian there, m x k_h) from what the model has solved
    already, for a residual ``r`` scaled by ``sigma`` over ``channels``.
    """

    schema: RecordingSchema
    hypotheses: Sequence[FaultHypothesis]
    location_name: str

    def predict(self, conditions: Mapping[str, float], changes: Mapping[str, float]) -> dict: ...

    def sensitivity(
        self,
        conditions: Mapping[str, float],
        changes: Mapping[str, float],
        parameters: Sequence[str],
    ) -> dict: ...


@dataclass
class HypothesisFit:
    """A fitted hypothesis: severity [hypothesis unit] with its standard uncertainty, the
    scaled residual sum of squares ``chi2`` and the score (see the module docstring)."""

    hypothesis: FaultHypothesis | None
    severity: np.ndarray
    severity_sigma: np.ndarray
    chi2: float
    score: float
    nonlinear: bool = False
    evaluations: int = 0
    probability: float = 0.0
    #: the scaled Jacobian at the fit (m x k_h; the last Broyden update of a nonlinear fit)
    jacobian: np.ndarray | None = None


@dataclass
class RowDiagnosis:
    """The diagnosis of one recorded point."""

    id: object
    condition: str  # "healthy" | "anomalous"
    best: HypothesisFit
    fits: list[HypothesisFit]
    chi2_healthy: float
    dof: int
    p_value: float
    glr: float
    threshold: float
    residual: pd.Series = field(default_factory=pd.Series)
    seconds: float = 0.0

    @property
    def confidence(self) -> float:
        return self.best.probability

    def as_dict(self, location_name: str = "location", unit: str = "", n_alternatives=3) -> dict:
        """The JSON record of docs/diagnosis.md (``severity_<unit>``: one number, or one per
        severity component for a combined fault)."""
        h = self.best.hypothesis
        suffix = f"_{unit}" if unit else ""

        def value(a):
            a = [float(v) for v in np.asarray(a, float).reshape(-1)]
            return None if not a else (a[0] if len(a) == 1 else a)

        alts = sorted((f for f in self.fits if f is not self.best), key=lambda f: -f.probability)[
            :n_alternatives
        ]
        return {
            "id": self.id.item() if hasattr(self.id, "item") else self.id,
            "condition": self.condition,
            "fault": h.fault if h else None,
            location_name: h.location if h else None,
            f"severity{suffix}": value(self.best.severity) if h else None,
            f"severity_sigma{suffix}": value(self.best.severity_sigma) if h else None,
            "confidence": float(self.confidence),
            "alternatives": [
                {
                    "fault": f.hypothesis.fault if f.hypothesis else None,
                    location_name: f.hypothesis.location if f.hypothesis else None,
                    "probability": float(f.probability),
                }
                for f in alts
            ],
            "chi2": float(self.chi2_healthy),
            "dof": int(self.dof),
            "p_value": float(self.p_value),
        }


def _bounded_lsq(S: np.ndarray, r: np.ndarray, bounds) -> np.ndarray:
    """argmin |r - S s|^2 with every component of s inside ``bounds``."""
    lo, hi = bounds
    if S.shape[1] == 0 or not np.any(S):
        return np.zeros(S.shape[1])
    if S.shape[1] == 1:  # one component: the unconstrained optimum clipped (convex in s)
        s = float(S[:, 0] @ r) / float(S[:, 0] @ S[:, 0])
        return np.clip(np.array([s]), lo, hi)
    res = lsq_linear(S, r, bounds=(lo, hi), method="bvls")
    return res.x


def _nested_start(
    h: FaultHypothesis, refined: Sequence[HypothesisFit], S: np.ndarray
) -> tuple[np.ndarray, np.ndarray] | None:
    """Start of ``h`` from the best nonlinear fit so far whose parameters contain or are
    contained in h's (a combined fault and its part): the severity that makes that fit's
    parameter changes (the parameters h does not move are left out, those the fit does not
    move are 0), within h's bounds, and the scaled Jacobian there (:func:`_shared_columns`).
    None when there is none."""
    mine = set(h.parameters)
    for f in sorted(refined, key=lambda f: f.chi2):
        g = f.hypothesis
        if mine <= set(g.parameters) or set(g.parameters) <= mine:
            dp = g.parameter_values(f.severity)
            target = np.array([dp.get(p, 0.0) for p in h.parameters])
            s = np.linalg.lstsq(h.matrix(), target, rcond=None)[0]
            J = S if f.jacobian is None else _shared_columns(h, g, f.jacobian, S)
            return np.clip(s, *h.bounds), J
    return None


def _shared_columns(
    h: FaultHypothesis, g: FaultHypothesis, Jg: np.ndarray, S: np.ndarray
) -> np.ndarray:
    """The scaled Jacobian of ``h`` at a fit of ``g``: the fit's column ``Jg[:, k]`` (times the
    scale ratio) for each component of h that moves the same parameters as g's component k in
    proportion (the fit's secant is at this very point, the signature ``S`` is the tangent at
    zero), the signature's column for the others."""
    J = np.array(S, float, copy=True)
    Ah, Ag = h.matrix(), g.matrix()  # (parameters, components)
    row = {p: i for i, p in enumerate(g.parameters)}
    for c in range(h.n_components):
        moved = np.flatnonzero(Ah[:, c])
        if not len(moved) or any(h.parameters[i] not in row for i in moved):
            continue
        a_g = Ag[[row[h.parameters[i]] for i in moved]]
        cols = np.flatnonzero(np.any(a_g, axis=0))
        if len(cols) == 1:
            ratio = Ah[moved, c] / a_g[:, cols[0]]
            if np.allclose(ratio, ratio[0]):
                J[:, c] = Jg[:, cols[0]] * ratio[0]
    return J


def _covariance(J: np.ndarray) -> np.ndarray:
    """(J^T J)^-1, by the pseudo-inverse when J is rank-deficient (unidentifiable components
    get an infinite uncertainty)."""
    JtJ = J.T @ J
    try:
        cov = np.linalg.inv(JtJ)
        if np.all(np.isfinite(cov)) and np.all(np.diag(cov) >= 0):
            return cov
    except np.linalg.LinAlgError:
        pass
    cov = np.linalg.pinv(JtJ)
    bad = np.abs(np.diag(JtJ)) < 1e-12
    cov[bad, bad] = np.inf
    return cov


class ModelDiagnoser:
    """Model-based diagnosis of recordings with a :class:`FaultModel` (module docstring).

    ``alpha``: false-alarm probability of the detection test per row; ``refine``: how many
    hypotheses (the best by their linear fit) are fitted nonlinearly, and only those within
    ``refine_margin`` of the best score; ``max_iterations``, ``tol`` [severity unit] and
    ``chi2_tol`` [-]: the Gauss-Newton/Broyden fit stops when a step would move every severity
    component by less than ``tol`` or lower chi2 by less than ``chi2_tol`` on its linear
    model (0.05: the probabilities exp(-chi2/2) then within 2.5 % of the minimum's; the
    engine's solves differ by up to 0.16 standard uncertainties on the peak pressures with the
    start, docs/diagnosis.md, so a weakly seen component, the intake leak of a combined fault,
    would otherwise wander by a few thousandths of a mm until ``max_iterations``).
    ``reuse_signatures``: {condition: largest difference} within which the signatures of an
    earlier row are reused (the healthy prediction is always solved
    at the row's own conditions; a signature only starts the fits and ranks the hypotheses, the
    nonlinear fits evaluate the model itself); None computes them for every row.
    ``model_starts``: start the nonlinear fits where the model's ``nonlinear_start`` says
    (when it has one; the module docstring), else from the linear fits.
    """

    def __init__(
        self,
        model: FaultModel,
        alpha: float = 0.01,
        refine: int = 2,
        refine_margin: float = 25.0,
        max_iterations: int = 8,
        tol: float = 1e-3,
        chi2_tol: float = 0.05,
        reuse_signatures: Mapping[str, float] | None = None,
        model_starts: bool = True,
    ):
        self.model = model
        self.hypotheses = list(model.hypotheses)
        if not self.hypotheses:
            raise ValueError("model-based diagnosis needs at least one fault hypothesis")
        ids = [h.id for h in self.hypotheses]
        if len(set(ids)) != len(ids):
            raise ValueError(
                f"fault hypotheses named twice: {sorted({i for i in ids if ids.count(i) > 1})}"
            )
        self.alpha = float(alpha)
        self.c_detect = float(stats.chi2.ppf(1.0 - alpha / len(self.hypotheses), 1))
        self.c_extra = float(stats.chi2.ppf(1.0 - alpha, 1))
        self.refine = int(refine)
        self.refine_margin = float(refine_margin)
        self.max_iterations = int(max_iterations)
        self.tol = float(tol)
        self.chi2_tol = float(chi2_tol)
        self.parameters = list(dict.fromkeys(p for h in self.hypotheses for p in h.parameters))
        self.reuse_signatures = dict(reuse_signatures) if reuse_signatures else None
        self._signature_cache: list[tuple[dict, tuple, dict]] = []
        self._model_start = getattr(model, "nonlinear_start", None) if model_starts else None

    # ------------------------------------------------------------------ signatures
    def signatures(
        self, conditions: Mapping[str, float], channels: Sequence[str], sigma: np.ndarray
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Healthy prediction over ``channels`` and the scaled signature ``S_h`` (m x k_h) of
        every hypothesis (NaN rows: channels without an exact sensitivity)."""
        y0 = self.model.predict(conditions, {})
        missing = [c for c in channels if c not in y0]
        if missing:
            raise KeyError(f"the model does not predict the recorded channel(s) {missing}")
        sens = None
        if self.reuse_signatures is not None:
            for cond, _, cached in self._signature_cache:
                if all(
                    abs(float(conditions[k]) - float(cond[k])) <= self.reuse_signatures.get(k, 0.0)
                    for k in conditions
                ):
                    sens = cached
                    break
        if sens is None:
            sens = self.model.sensitivity(conditions, {}, self.parameters)
            if self.reuse_signatures is not None:
                self._signature_cache.append((dict(conditions), tuple(channels), sens))
                del self._signature_cache[:-32]
        D = np.full((len(channels), len(self.parameters)), np.nan)
        for i, c in enumerate(channels):
            row = sens.get(c)
            if row is not None:
                D[i] = [row[p] for p in self.parameters]
        col = {p: j for j, p in enumerate(self.parameters)}
        sig = {}
        for h in self.hypotheses:
            Dh = D[:, [col[p] for p in h.parameters]]
            sig[h.id] = (Dh @ h.matrix()) / sigma[:, None]
        return np.array([y0[c] for c in channels], float), sig

    # ------------------------------------------------------------------ one row
    def _nonlinear(self, h, conditions, channels, y, sigma, s0, S0) -> HypothesisFit:
        """Gauss-Newton with Broyden updates from ``s0`` with the first Jacobian ``S0``
        (scaled, NaN rows filled by the first secant)."""
        lo, hi = h.bounds
        J = np.where(np.isfinite(S0), S0, 0.0)
        unknown_rows = ~np.all(np.isfinite(S0), axis=1)

        def resid(s):
            pred = self.model.predict(conditions, h.parameter_values(s))
            return (y - np.array([pred[c] for c in channels], float)) / sigma

        s = np.clip(np.asarray(s0, float), lo, hi)
        if not np.any(s > 0):  # evaluate away from the healthy point (a secant needs a step)
            s = np.full_like(s, min(hi, 0.1) if math.isfinite(hi) else 0.1)
        r = resid(s)
        evals = 1
        r_healthy = None
        best = (float(r @ r), s.copy(), r.copy())
        for _ in range(self.max_iterations):
            if unknown_rows.any() and r_healthy is None:
                # secant from the healthy point for the channels without a sensitivity:
                # r(s) - r(0) = -J s  (scaled residuals fall as the prediction rises)
                r_healthy = (y - self._y0) / sigma
                ds = s
                if np.any(ds):
                    dr = r - r_healthy
                    J[unknown_rows] = -np.outer(dr[unknown_rows], ds) / (ds @ ds)
            step = _bounded_lsq(J, r, (lo - s, hi - s))
            s_new = np.clip(s + step, lo, hi)
            e = r - J @ (s_new - s)
            if np.max(np.abs(s_new - s)) < self.tol or float(r @ r - e @ e) < self.chi2_tol:
                break
            r_new = resid(s_new)
            evals += 1
            ds, dr = s_new - s, r_new - r
            # Broyden's update of the Jacobian of the prediction (-dr/ds, scaled)
            J += np.outer(-dr - J @ ds, ds) / (ds @ ds)
            s, r = s_new, r_new
            if float(r @ r) < best[0]:
                best = (float(r @ r), s.copy(), r.copy())
        chi2, s, r = best
        cov = _covariance(J)
        k = h.n_components
        return HypothesisFit(
            h,
            s,
            np.sqrt(np.diag(cov)),
            chi2,
            chi2 + self.c_detect + (k - 1) * self.c_extra,
            nonlinear=True,
            evaluations=evals,
            jacobian=J.copy(),
        )

    def diagnose_row(
        self, conditions: Mapping[str, float], values: pd.Series, sigma: pd.Series, row_id=None
    ) -> RowDiagnosis:
        """Diagnose one recorded point (``values`` and ``sigma`` indexed by channel)."""
        import time

        t0 = time.perf_counter()
        channels = list(values.index)
        y = values.to_numpy(float)
        sg = sigma.loc[channels].to_numpy(float)
        y0, sig = self.signatures(conditions, channels, sg)
        self._y0 = y0
        r = (y - y0) / sg
        chi2_0 = float(r @ r)
        fits = []
        for h in self.hypotheses:
            S = sig[h.id]
            ok = np.all(np.isfinite(S), axis=1)
            s = _bounded_lsq(S[ok], r[ok], h.bounds)
            e = r - np.where(np.isfinite(S), S, 0.0) @ s
            chi2 = float(e @ e)
            Sok = S[ok]
            cov = _covariance(Sok)
            fits.append(
                HypothesisFit(
                    h,
                    s,
                    np.sqrt(np.diag(cov)),
                    chi2,
                    chi2 + self.c_detect + (h.n_components - 1) * self.c_extra,
                )
            )
        order = sorted(range(len(fits)), key=lambda i: fits[i].score)
        best_lin = fits[order[0]].score
        refined: list[HypothesisFit] = []
        for i in order[: self.refine]:
            # only hypotheses that could beat the healthy engine and the best linear fit
            if fits[i].score > min(best_lin, chi2_0) + self.refine_margin:
                break
            h = fits[i].hypothesis
            s0, S0 = fits[i].severity, sig[h.id]
            start = _nested_start(h, refined, S0)
            if start is None and self._model_start is not None:
                start = self._model_start(h, conditions, channels, r, sg)
            if start is not None:
                s0, S0 = start
            fits[i] = self._nonlinear(h, conditions, channels, y, sg, s0, S0)
            refined.append(fits[i])
        healthy = HypothesisFit(None, np.zeros(0), np.zeros(0), chi2_0, chi2_0)
        every = [healthy, *fits]
        q = np.array([f.score for f in every])
        w = np.exp(-0.5 * (q - q.min()))
        for f, p in zip(every, w / w.sum(), strict=True):
            f.probability = float(p)
        best = min(every, key=lambda f: f.score)
        glr = chi2_0 - min(f.chi2 for f in fits if f.hypothesis.n_components == 1)
        m = len(channels)
        return RowDiagnosis(
            row_id,
            "healthy" if best is healthy else "anomalous",
            best,
            every,
            chi2_0,
            m,
            float(stats.chi2.sf(chi2_0, m)),
            float(glr),
            self.c_detect,
            pd.Series(r, index=channels),
            time.perf_counter() - t0,
        )

    def diagnose(self, recordings: Recordings, progress: bool = False) -> list[RowDiagnosis]:
        """Diagnose every row of validated recordings (in the order of the rows)."""
        from tqdm.auto import tqdm

        out = []
        rows = range(len(recordings))
        for i in tqdm(rows, desc="diagnosis", disable=not progress):
            idx = recordings.ids[i]
            cond = {k: float(v) for k, v in recordings.conditions.iloc[i].items()}
            out.append(
                self.diagnose_row(cond, recordings.values.iloc[i], recordings.sigma.iloc[i], idx)
            )
        return out


# ---------------------------------------------------------------------- isolability
def _distance(Si: np.ndarray, si: np.ndarray, Sj: np.ndarray) -> float:
    """min over t >= 0 of |S_i s_i - S_j t|: how far hypothesis i at severity s_i lies from
    anything hypothesis j can explain (the scaled residual left after fitting j)."""
    target = Si @ si
    t = _bounded_lsq(Sj, target, (0.0, np.inf))
    e = target - Sj @ t
    return float(np.sqrt(e @ e))


def isolability(
    signatures: Mapping[str, np.ndarray],
    channels: Sequence[str],
    severity: float,
    threshold: float,
    candidates: Mapping[str, Mapping[str, np.ndarray]] | None = None,
) -> pd.DataFrame:
    """Which hypotheses the channels tell apart at ``severity`` [hypothesis unit].

    ``signatures``: {hypothesis id: scaled signature (m x k) over ``channels``}; ``threshold``:
    the scaled distance that counts as separable (e.g. sqrt of the detection threshold plus a
    margin for the test's power). For each ordered pair (i, j) the distance is the residual of
    fitting j to i's response at ``severity`` (:func:`_distance`), and the pair is isolable
    when both directions exceed the threshold. ``candidates``: {channel: {hypothesis id: the
    channel's scaled signature row (k,)}} of channels not recorded; for a pair that is not
    isolable the table names the candidate that separates it most.

    Returns one row per unordered pair: ``a``, ``b``, ``cos`` (the angle between the
    signatures, components summed; 1 = parallel), ``distance_a_by_b`` (a's response left
    unexplained by b) and ``distance_b_by_a``, ``distance`` (the smaller, or for ``nested``
    pairs, where one hypothesis contains the other and explains it exactly, the other
    direction), ``isolable``, ``extra_channel`` and ``distance_with_extra``.
    """
    ids = list(signatures)
    rows = []
    for ai, a in enumerate(ids):
        for b in ids[ai + 1 :]:
            Sa, Sb = np.asarray(signatures[a], float), np.asarray(signatures[b], float)

            def directions(Sa, Sb):
                sa = np.full(Sa.shape[1], severity)
                sb = np.full(Sb.shape[1], severity)
                return _distance(Sa, sa, Sb), _distance(Sb, sb, Sa)

            def dist(Sa, Sb):
                # one direction zero to rounding and the other not: one hypothesis contains
                # the other (a combined fault and its part); the part is the combined fault
                # with a component at zero, so only the other direction can be told apart
                d_ab, d_ba = directions(Sa, Sb)
                small, big = min(d_ab, d_ba), max(d_ab, d_ba)
                return big if small <= 1e-9 * max(big, 1.0) and big > 1e-9 else small

            d_ab, d_ba = directions(Sa, Sb)
            nested = min(d_ab, d_ba) <= 1e-9 * max(d_ab, d_ba, 1.0) and max(d_ab, d_ba) > 1e-9
            d = dist(Sa, Sb)
            va, vb = Sa.sum(axis=1), Sb.sum(axis=1)
            na, nb = np.linalg.norm(va), np.linalg.norm(vb)
            cos = float(va @ vb / (na * nb)) if na > 0 and nb > 0 else float("nan")
            extra, d_extra = None, None
            if d < threshold and candidates:
                best = (d, None)
                for ch, rows_by_h in candidates.items():
                    if a not in rows_by_h or b not in rows_by_h:
                        continue
                    ra = np.asarray(rows_by_h[a], float).reshape(1, -1)
                    rb = np.asarray(rows_by_h[b], float).reshape(1, -1)
                    if not (np.all(np.isfinite(ra)) and np.all(np.isfinite(rb))):
                        continue
                    dd = dist(np.vstack([Sa, ra]), np.vstack([Sb, rb]))
                    if dd > best[0]:
                        best = (dd, ch)
                if best[1] is not None:
                    extra, d_extra = best[1], best[0]
            rows.append(
                {
                    "a": a,
                    "b": b,
                    "cos": cos,
                    "distance": d,
                    "distance_a_by_b": d_ab,
                    "distance_b_by_a": d_ba,
                    "nested": bool(nested),
                    "isolable": bool(d >= threshold),
                    "extra_channel": extra,
                    "distance_with_extra": d_extra,
                }
            )
    return pd.DataFrame(rows)


def isolability_table(
    diagnoser: ModelDiagnoser,
    conditions: Mapping[str, float],
    channels: Sequence[str],
    candidates: Sequence[str] = (),
    severity: float = 0.3,
    threshold: float = 3.0,
    secant: bool = False,
) -> pd.DataFrame:
    """:func:`isolability` of the diagnoser's hypotheses at ``conditions`` for the recorded
    ``channels`` (each channel's declared uncertainty), naming for each pair that is not
    isolable the channel of ``candidates`` that separates it most. A channel without an exact
    sensitivity gets its signature from the model at ``severity`` (a secant, one solve per
    hypothesis) when ``secant``, else it is left out (and listed in ``attrs["left_out"]``)."""
    schema = diagnoser.model.schema
    cond_frame = pd.DataFrame({k: [v] for k, v in conditions.items()})
    every = list(dict.fromkeys([*channels, *candidates]))
    sigma = np.array([schema.channel(c).sigma_for(cond_frame)[0] for c in every])
    y0, sig = diagnoser.signatures(conditions, every, sigma)
    unknown = [i for i, c in enumerate(every) if not np.all(np.isfinite(sig[next(iter(sig))][i]))]
    left_out = []
    if unknown and secant:
        for h in diagnoser.hypotheses:
            s = np.full(h.n_components, severity)
            pred = diagnoser.model.predict(conditions, h.parameter_values(s))
            dy = np.array([pred[every[i]] for i in unknown]) - y0[unknown]
            # one secant for all components alike (exact for one component)
            sig[h.id][unknown] = np.outer(dy / sigma[unknown], s) / (s @ s)
    elif unknown:
        left_out = [every[i] for i in unknown]
    keep = [i for i, c in enumerate(every) if c not in left_out]
    rec_idx = [i for i in keep if every[i] in channels]
    cand_idx = [i for i in keep if every[i] not in channels]
    table = isolability(
        {h: S[rec_idx] for h, S in sig.items()},
        [every[i] for i in rec_idx],
        severity,
        threshold,
        {every[i]: {h: S[i] for h, S in sig.items()} for i in cand_idx},
    )
    table.attrs["left_out"] = left_out
    return table
