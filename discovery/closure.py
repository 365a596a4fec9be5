"""Beyond the library: a sparse closure term at the best location, with inclusion probabilities.

When no single constant-strength hypothesis explains the residual to noise, the best one's
strength is let vary from point to point: at each training point i, with the whitened residual
``r_i`` (channels) of the adopted constant-strength version and the whitened sensitivity ``g_i``
of its strength there,

    s_i = s_const + g_i^T r_i / g_i^T g_i,        u(s_i) = 1 / |g_i|

(one Gauss-Newton step per point). The per-point strengths are regressed on dimensionally
consistent candidate features of the location's state: with the mass flow ``m`` [kg/s] through
the location and its temperature difference to the environment ``dT`` [K], both made
dimensionless by their means over the points (``m^ = m / mean(m)``, ``dT^ = dT / mean(dT)``),

    s = xi_0 + xi_1 m^ + xi_2 dT^ + xi_3 m^ dT^ + xi_4 m^^2 + xi_5 dT^^2

so every coefficient carries the strength's unit. Sparse regression is thresholded weighted
least squares, refit after each drop until nothing changes (as STLSQ, Brunton, Proctor & Kutz
2016; the threshold here is on significance, ``|xi_k| < 2 u(xi_k)``, one term at a time:
:func:`sparse_t`; :func:`stlsq` is the magnitude-threshold form). Stability is judged by the
bootstrap (points resampled with replacement, ``n_boot`` times; Meinshausen & Buehlmann 2010):
a term's inclusion
probability is the fraction of resamples that keep it, and the recovered form keeps the terms
included in at least ``keep`` of them, refit by weighted least squares with their covariance.

Why not PySINDy: its STLSQ is :func:`stlsq` here (the same coefficients in every trial of
``python benchmarks/bench_closure_regression.py``), and it thresholds on magnitude. The closure
needs a threshold on significance with the known measurement uncertainties. On closure-shaped
data (the true form 0.3 - 0.1 m^ among the six features), :func:`sparse_t` kept exactly the true
terms in 24 % of 200 trials with 9 points and 58 % with 36; the magnitude threshold did so in
0 % and 4 %. The bootstrap above then keeps the stable terms.
"""

from __future__ import annotations

import numpy as np

FEATURES = ("1", "m^", "dT^", "m^ dT^", "m^^2", "dT^^2")


def _features(m, dT):
    mh, th = m / np.mean(m), dT / np.mean(dT)
    return np.column_stack([np.ones_like(mh), mh, th, mh * th, mh**2, th**2])


def stlsq(X, y, w, threshold, iterations=10):
    """Sequentially thresholded weighted least squares: coefficients (zeros where dropped)."""
    Xw, yw = X * w[:, None], y * w
    keep = np.ones(X.shape[1], bool)
    xi = np.zeros(X.shape[1])
    for _ in range(iterations):
        xi = np.zeros(X.shape[1])
        if not keep.any():
            break
        xi[keep] = np.linalg.lstsq(Xw[:, keep], yw, rcond=None)[0]
        new = np.abs(xi) >= threshold
        if np.array_equal(new, keep):
            break
        keep = new
    xi[~keep] = 0.0
    return xi


def sparse_t(X, y, w, t_min=2.0):
    """Sparse weighted least squares by thresholding on significance: the term with the
    smallest ``|xi_k| / u(xi_k)`` below ``t_min`` is dropped and the rest refit, until every kept
    term is significant (u from the weights, known measurement uncertainty). Coefficients, zeros
    where dropped."""
    keep = np.ones(X.shape[1], bool)
    Xw, yw = X * w[:, None], y * w
    xi = np.zeros(X.shape[1])
    while keep.any():
        A = Xw[:, keep]
        c = np.linalg.lstsq(A, yw, rcond=None)[0]
        u = np.sqrt(np.maximum(np.diag(np.linalg.pinv(A.T @ A)), 1e-300))
        t = np.abs(c) / u
        xi = np.zeros(X.shape[1])
        xi[keep] = c
        if t.min() >= t_min:
            break
        keep[np.flatnonzero(keep)[int(np.argmin(t))]] = False
    xi[~keep] = 0.0
    return xi


def _location_state(ev, key, row, params, comps, setup):
    """Mass flow [kg/s] through and temperature difference [K] to the environment of the
    location's first component that has them (the evaluator's :meth:`state` of the point: a
    steady value, or an engine's cycle average); None where no component has them."""
    m = dT = None
    T_env = setup.environment_value("temperature", row)
    for c in comps:
        names = [f"{c}.m_flow", f"{c}.T_a", f"{c}.T", f"{c}.port_1.m_flow"]
        vals = ev.state(key, row, params, names)
        for n in names:
            if n not in vals:
                continue
            v = vals[n]
            if n.endswith("m_flow") and m is None:
                m = abs(v)
            elif dT is None and (n.endswith(".T") or n.endswith(".T_a")):
                dT = v - T_env
    return m, dT


def sparse_closure(setup, ev, rec, hyp, value, params, n_boot=200, keep=0.6, seed=0):
    """The sparse closure of ``hyp``'s strength (see the module docstring) from the evaluator
    ``ev`` of the adopted version at ``params`` (with the constant strength ``value``)."""
    channels = rec.channels
    Y, D = ev.predict(rec.conditions, channels, params, [hyp.strength])
    sig = rec.sigma[channels].to_numpy()
    r = (rec.values[channels].to_numpy() - Y.to_numpy()) / sig
    g = D[:, :, 0] / sig
    gg = np.sum(g * g, axis=1)
    if np.any(gg <= 0):
        return {"location": hyp.location, "error": "the strength does not act at every point"}
    s = value + np.sum(g * r, axis=1) / gg
    u = 1.0 / np.sqrt(gg)
    ms, dts = [], []
    for key, row in rec.conditions.iterrows():
        comps = hyp.components or (hyp.location,)
        m, dT = _location_state(ev, key, row.to_dict(), params, comps, setup)
        ms.append(np.nan if m is None else m)
        dts.append(np.nan if dT is None else dT)
    m, dT = np.asarray(ms, float), np.asarray(dts, float)
    names = list(FEATURES)
    if np.any(~np.isfinite(m)):
        m = np.ones_like(s)
        names = [n for n in names if "m^" not in n]
    if np.any(~np.isfinite(dT)) or np.allclose(dT, dT.mean()):
        dT = np.ones_like(s)
        names = [n for n in names if "dT^" not in n]
    X_all = _features(m, dT)
    X = X_all[:, [FEATURES.index(n) for n in names]]
    w = 1.0 / u
    thr = 2.0  # significance threshold of sparse_t [standard uncertainties]
    rng = np.random.default_rng(seed)
    counts = np.zeros(len(names))
    for _ in range(n_boot):
        idx = rng.integers(0, len(s), len(s))
        counts += sparse_t(X[idx], s[idx], w[idx]) != 0
    incl = counts / n_boot
    sel = incl >= keep
    if not sel.any():
        sel = incl == incl.max()
    Xw = X[:, sel] * w[:, None]
    xi_sel = np.linalg.lstsq(Xw, s * w, rcond=None)[0]
    cov = np.linalg.pinv(Xw.T @ Xw)
    xi = np.zeros(len(names))
    xi[sel] = xi_sel
    unc = np.zeros(len(names))
    unc[sel] = np.sqrt(np.maximum(np.diag(cov), 0.0))
    resid = (s - X[:, sel] @ xi_sel) / u
    terms = [
        f"{xi[k]:.4g} {n}" if n != "1" else f"{xi[k]:.4g}" for k, n in enumerate(names) if sel[k]
    ]
    return {
        "location": hyp.location,
        "hypothesis": hyp.kind,
        "strength": hyp.strength,
        "unit": hyp.unit,
        "form": f"{hyp.strength} = " + " + ".join(terms),
        "features": names,
        "coefficients": dict(zip(names, map(float, xi), strict=True)),
        "uncertainties": dict(zip(names, map(float, unc), strict=True)),
        "inclusion": dict(zip(names, map(float, incl), strict=True)),
        "m_ref": float(np.mean(m)),
        "dT_ref": float(np.mean(dT)),
        "per_point": {"strength": s.tolist(), "uncertainty": u.tolist()},
        "chi2_closure": float(np.sum(resid**2)),
        "dof_closure": int(len(s) - sel.sum()),
        "n_boot": n_boot,
        "threshold": thr,
    }
