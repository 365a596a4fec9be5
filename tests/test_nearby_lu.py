"""Solves with a Jacobian through a nearby one's factors (seatwin.assembly.nearby_lu): the
result is a solve with the Jacobian itself, by refinement when the neighbour is close and by
its own factorisation when it is not."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from seatwin.assembly.nearby_lu import RTOL, NearbyFactorisation


def _matrix(n: int, seed: int) -> sp.csc_matrix:
    rng = np.random.default_rng(seed)
    A = sp.random(n, n, density=0.02, random_state=rng, format="csc")
    return (A + sp.diags(1.0 + A.multiply(A).sum(axis=1).A1 ** 0.5 * 3)).tocsc()


def test_close_neighbour_refines_to_the_own_solve():
    J = _matrix(300, 0)
    near = spla.splu((J + 0.01 * _matrix(300, 1)).tocsc())  # 1 % away: contracts fast
    lu = NearbyFactorisation(J, near)
    b = np.random.default_rng(2).normal(size=(300, 3))
    x = lu.solve(b)
    assert x.shape == (300, 3) and not lu.factorised and lu.iterations > 0
    # the true residual of every column within RTOL (what solve guarantees) and the solution
    # within 1e-8 of the direct one in norm (the error is at most cond(J) times the residual,
    # cond(J) about 10 for this diagonally dominant matrix)
    res = np.linalg.norm(J @ x - b, axis=0) / np.linalg.norm(b, axis=0)
    assert np.all(res <= RTOL)
    direct = spla.spsolve(J, b)
    assert np.linalg.norm(x - direct) <= 1e-8 * np.linalg.norm(direct)
    v = lu.solve(b[:, 0])  # a vector right-hand side keeps its shape
    assert v.shape == (300,)


def test_far_neighbour_factorises_and_stays_exact():
    J = _matrix(300, 0)
    far = spla.splu(sp.identity(300, format="csc"))  # refinement would not contract
    lu = NearbyFactorisation(J, far)
    b = np.random.default_rng(3).normal(size=300)
    x = lu.solve(b)
    assert lu.factorised
    np.testing.assert_allclose(x, spla.spsolve(J, b), rtol=1e-10, atol=1e-12)
    # from then on its own factors
    np.testing.assert_allclose(lu.solve(2 * b), 2 * x, rtol=1e-12)
