"""Consistent guesses: algebraic unknowns completed from the others by least squares.

Used where a trajectory is known for most unknowns of a model and not for a few, e.g. a model
edited from another (:meth:`seatwin.assembly.operating_points.OperatingPointService.
mapped_guess`): the shared unknowns come from the old model's solved cycle and the new ones are
made consistent with them.
"""

from __future__ import annotations

import casadi as ca
import numpy as np


def complete_algebraic(
    model, t, X, Z, p, u, free, iterations: int = 20
) -> tuple[np.ndarray, float]:
    """Algebraic unknowns ``free`` (indices into z) at every time ``t[k]`` that best satisfy the
    model's algebraic equations with the states ``X[k]`` and the other unknowns ``Z[k]`` held:
    damped Gauss-Newton (Levenberg-Marquardt) on the equations that involve them,
    min ||g(t, x, z, u, p)||^2 over z[free], all times at once. Returns (the completed copy of
    ``Z``, the final root-mean-square residual of those equations).

    Used to start a model edited from another (:meth:`OperatingPointService.mapped_guess`):
    the unknowns both share come from the solved old point, and the new ones (an inserted
    element's temperatures, a re-formed connection's pressure) are made consistent with them
    instead of starting from constant guesses.
    """
    free = np.asarray(free, int)
    Z = np.array(Z, dtype=float, copy=True)
    if free.size == 0 or model.n_unknowns == 0:
        return Z, 0.0
    # the unknowns as two inputs: the held ones (a full-length vector whose free entries are
    # unused) and the free ones
    z_free = ca.SX.sym("z_free", free.size)
    held = ca.SX.sym("z_held", model.n_unknowns)
    slot = {int(i): j for j, i in enumerate(free)}
    z = ca.vertcat(*[z_free[slot[i]] if i in slot else held[i] for i in range(model.n_unknowns)])
    g = ca.substitute(model.alg, model.z, z)
    rows = sorted({r for r in ca.jacobian_sparsity(g, z_free).get_triplet()[0]})
    if not rows:
        return Z, 0.0
    g = g[rows]
    f = ca.Function(
        "complete", [model.t, model.x, held, z_free, model.u, model.p], [g, ca.jacobian(g, z_free)]
    )
    n = len(t)
    fm = f.map(n)
    T = np.asarray(t, float).reshape(1, n)
    Xt, Zt = np.asarray(X, float).T, Z.T
    P = np.repeat(np.asarray(p, float).reshape(-1, 1), n, axis=1)
    U = np.repeat(np.asarray(u, float).reshape(-1, 1), n, axis=1)
    zf = Z[:, free].copy()
    m_rows = len(rows)

    def evaluate(zf):
        r, J = fm(T, Xt, Zt, zf.T, U, P)
        r = np.asarray(r).T  # (n, rows)
        # the mapped Jacobian is (rows x n free): time k's block of columns at k free
        J = np.asarray(J).reshape(m_rows, n, free.size).transpose(1, 0, 2)
        return r, J

    r, J = evaluate(zf)
    cost = np.sum(r**2, axis=1)
    lam = np.full(n, 1e-3)
    eye = np.eye(free.size)
    for _ in range(iterations):
        JT = J.transpose(0, 2, 1)
        A = JT @ J
        scale = np.maximum(np.einsum("kii->ki", A), 1e-300)
        A = A + lam[:, None, None] * scale[:, :, None] * eye
        step = -np.linalg.solve(A, (JT @ r[:, :, None]))[:, :, 0]
        r_new, J_new = evaluate(zf + step)
        cost_new = np.sum(r_new**2, axis=1)
        better = np.isfinite(cost_new) & (cost_new < cost)
        zf[better] += step[better]
        r[better], J[better], cost[better] = r_new[better], J_new[better], cost_new[better]
        lam = np.where(better, lam / 10.0, lam * 10.0)
        if np.all(cost < 1e-24) or not np.any(better):
            break
    Z[:, free] = zf
    return Z, float(np.sqrt(np.mean(cost) / m_rows))
