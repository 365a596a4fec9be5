"""A Jacobian solved through the factorisation of a nearby one.

A point solved by chord steps from a factorised neighbour has no factorisation of its own; its
sensitivities, by the implicit function theorem, need solves with its own Jacobian J. Instead
of factorising J (0.2-0.6 s for an eight-cylinder engine cycle), :class:`NearbyFactorisation`
solves ``J x = b`` by iterative refinement with the neighbour's factors ``M = LU_near^-1``
(preconditioned Richardson iteration, Golub and Van Loan, Matrix Computations, 3.5.3):
``x <- x + M (b - J x)`` from ``x = M b``, all right-hand sides at once. When the chord steps
from that neighbour contracted fast, ``I - M J`` is small and each step gains one to two
digits (one product with J and one back substitution of 9-15 ms). Every solve is checked on
its true residual ``|J x - b| <= rtol |b|`` column by column; when the steps contract too
slowly to reach it within :data:`MAX_ITERATIONS`, J is factorised once (``factorise``: the
periodic solver passes its :func:`~seatwin.assembly.periodic.sparse_lu`) and used from then
on: the result is a solve with J itself either way.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

#: relative residual every solve reaches, |J x - b| / |b| per right-hand side [-]: the level
#: that sparse_lu checks its factors on (a direct solve of the engine cycle reaches 1e-16, but
#: the cycle Jacobian's conditioning leaves either solution uncertain at 2e-6 relative)
RTOL = 1e-10
#: refinement steps before J is factorised instead: 12 products and back substitutions cost
#: about half a factorisation of the W8L50DF cycle
MAX_ITERATIONS = 12
#: the residual must fall by at least this factor per step (else J is factorised at once)
MIN_CONTRACTION = 3.0


class NearbyFactorisation:
    """``solve(b)`` with the Jacobian ``J`` (scipy sparse, square) by iterative refinement
    with ``near`` (an object with ``solve``: a nearby Jacobian's factors), as a SuperLU
    object's ``solve``: ``b`` a vector or a matrix of right-hand sides. ``factorised``: whether
    J had to be factorised; ``iterations``: the refinement steps taken so far. ``factorise``:
    J (CSC) -> an object with ``solve``, when refinement does not reach :data:`RTOL`
    (default: SuperLU, ``scipy.sparse.linalg.splu``)."""

    def __init__(
        self,
        J: sp.spmatrix,
        near,
        rtol: float = RTOL,
        max_iterations: int = MAX_ITERATIONS,
        factorise=None,
    ):
        self.J = sp.csr_matrix(J)
        self.near = near
        self._factorise_with = factorise if factorise is not None else spla.splu
        self.rtol = float(rtol)
        self.max_iterations = int(max_iterations)
        self._own = None
        self.iterations = 0

    @property
    def factorised(self) -> bool:
        return self._own is not None

    def _factorise(self):
        self._own = self._factorise_with(self.J.tocsc())
        self.near = None  # the nearby factors are no longer needed (memory)
        return self._own

    def solve(self, b: np.ndarray) -> np.ndarray:
        b = np.asarray(b, float)
        if self._own is not None:
            return self._own.solve(b)
        B = b.reshape(b.shape[0], -1)
        norm = np.linalg.norm(B, axis=0)
        norm = np.where(norm > 0, norm, 1.0)
        X = self.near.solve(B)
        prev = math.inf
        for k in range(self.max_iterations + 1):
            R = B - self.J @ X
            rel = float(np.max(np.linalg.norm(R, axis=0) / norm))
            if not math.isfinite(rel):
                break
            if rel <= self.rtol:
                return X.reshape(b.shape)
            # the steps still needed at the observed contraction, within the budget
            ratio = rel / prev
            if k > 0 and (
                ratio > 1.0 / MIN_CONTRACTION
                or k + math.log(self.rtol / rel) / math.log(ratio) > self.max_iterations
            ):
                break
            prev = rel
            X = X + self.near.solve(R)
            self.iterations += 1
        return self._factorise().solve(b)
