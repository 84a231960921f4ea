"""The AMG-CG machinery of the static solver: pyamg's smoothed-aggregation hierarchy with our numba
V-cycle (symmetric block Gauss-Seidel, 8-colour parity order on the fine level) and a preconditioned
CG whose vector operations are numba kernels (:mod:`pavement.static_kernels`).

Settings (module attributes, read when a :class:`VCycle` is set up):

* :data:`FINE_SMOOTHER` - fine-level Gauss-Seidel order, ``"colour"`` (default, the same iterates for
  any thread count), ``"lexicographic"`` or ``"auto"`` (timed at setup; not reproducible between
  processes);
* :data:`AMG_OPTIONS` - extra keyword arguments for ``pyamg.smoothed_aggregation_solver``.
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from pavement.static_kernels import (bsr_matvec_kernel, bsr_residual_kernel, cg_direction_kernel, cg_update_kernel,
                                     dot_kernel, gs_colour_pass, gs_symmetric_kernel)

__all__ = ["AMG_OPTIONS", "FINE_SMOOTHER", "AmgLevel", "VCycle", "colour_classes", "pcg"]

logger = logging.getLogger(__name__)

#: extra keyword arguments for pyamg.smoothed_aggregation_solver (tuning experiments)
AMG_OPTIONS: dict = {}
#: fine-level Gauss-Seidel order: "colour" (default: the same iterates for any thread count),
#: "lexicographic", or "auto" (time both at setup and keep the faster: quicker on a loaded
#: machine, but two processes may then pick differently and their solutions differ at ~1e-9,
#: which broke bit-for-bit reproducibility between runs; opt-in only)
FINE_SMOOTHER = "colour"


def colour_classes(node_shape) -> list[NDArray[np.int64]]:
    """The 8 parity classes ``(i % 2, j % 2, k % 2)`` of a structured grid (27-point stencil colouring)."""
    nnz_, nny, nnx = node_shape
    K, J, I = np.meshgrid(np.arange(nnz_), np.arange(nny), np.arange(nnx), indexing="ij")
    col = ((K % 2) * 4 + (J % 2) * 2 + (I % 2)).ravel()
    return [np.nonzero(col == c)[0].astype(np.int64) for c in range(8)]


# --------------------------------------------------------------------------------------------------
# multigrid preconditioner: pyamg's smoothed-aggregation hierarchy, our numba cycle
# --------------------------------------------------------------------------------------------------
class AmgLevel:
    def __init__(self, A, P=None, R=None, colours=None):
        A = A.tobsr() if not sp.issparse(A) or A.format != "bsr" else A
        if A.blocksize[0] != A.blocksize[1]:
            A = A.tobsr(blocksize=(1, 1))
        A.sort_indices()
        self.A = A
        self.nb = A.shape[0] // A.blocksize[0]
        self.bs = A.blocksize[0]
        self.indptr = A.indptr.astype(np.int64)
        self.indices = A.indices.astype(np.int64)
        self.data = np.ascontiguousarray(A.data)
        diag = np.zeros((self.nb, self.bs, self.bs))
        rows = np.repeat(np.arange(self.nb), np.diff(self.indptr))
        on = rows == self.indices
        diag[rows[on]] = self.data[on]
        try:
            self.dinv = np.linalg.inv(diag)
        except np.linalg.LinAlgError:  # rank-deficient coarse blocks
            self.dinv = np.linalg.pinv(diag, hermitian=True)
        self.P = None if P is None else P.tocsr()
        self.R = None if R is None else R.tocsr()
        self.colours = colours

    def smooth(self, x, b):
        X = x.reshape(self.nb, self.bs)
        Bv = b.reshape(self.nb, self.bs)
        if self.colours is None:
            gs_symmetric_kernel(self.indptr, self.indices, self.data, self.dinv, X, Bv)
        else:
            for c in self.colours:
                gs_colour_pass(c, self.indptr, self.indices, self.data, self.dinv, X, Bv)
            for c in self.colours[::-1]:
                gs_colour_pass(c, self.indptr, self.indices, self.data, self.dinv, X, Bv)

    def residual(self, x, b):
        out = np.empty_like(b)
        bsr_residual_kernel(self.indptr, self.indices, self.data, x.reshape(self.nb, self.bs), b.reshape(self.nb, self.bs), out.reshape(self.nb, self.bs))
        return out

    def matvec(self, x):
        out = np.empty(self.A.shape[0])
        bsr_matvec_kernel(self.indptr, self.indices, self.data, x.reshape(self.nb, self.bs), out.reshape(self.nb, self.bs))
        return out


class VCycle:
    """Symmetric V(1,1) cycle (symmetric block Gauss-Seidel pre/post, exact coarsest solve).

    The fine level uses the 8-colour parity ordering of the structured grid (parallel, race
    free) when that measures faster than a sequential sweep at setup; coarser levels
    (unstructured aggregates) use lexicographic sweeps.
    """

    def __init__(self, ml, node_shape):
        lv = ml.levels
        self.levels = [
            AmgLevel(lv[i].A, lv[i].P, lv[i].R, colour_classes(node_shape) if i == 0 else None) for i in range(len(lv) - 1)
        ]
        if self.levels:
            if FINE_SMOOTHER == "auto":
                self._pick_fine_smoother(self.levels[0])
            elif FINE_SMOOTHER == "lexicographic":
                self.levels[0].colours = None
            elif FINE_SMOOTHER != "colour":
                raise ValueError(f"pavement.amg.FINE_SMOOTHER={FINE_SMOOTHER!r} must be 'auto', 'colour' or 'lexicographic'")
        Ac = lv[-1].A.tocsc()
        try:
            lu = spla.splu(Ac)
            self._coarse = lu.solve
        except RuntimeError:  # singular coarsest operator (rank-deficient aggregates): pseudo-inverse
            import scipy.linalg

            Pinv = scipy.linalg.pinvh(Ac.toarray())
            self._coarse = lambda r: Pinv @ r
        self.n = lv[0].A.shape[0]

    @staticmethod
    def _pick_fine_smoother(L):
        """Keep the parallel colour sweep only if it is faster here and now: on a loaded 2-core
        machine its 16 barriers per smoothing made it 2.6x slower than the sequential sweep
        (quiet: 1.8x faster)."""
        rng = np.random.default_rng(0)
        b = rng.standard_normal(L.A.shape[0])
        times = {}
        cols = L.colours
        for name, c in (("colour", cols), ("lexicographic", None)):
            L.colours = c
            best = np.inf
            for _ in range(2):
                x = np.zeros_like(b)
                t = time.perf_counter()
                L.smooth(x, b)
                best = min(best, time.perf_counter() - t)
            times[name] = best
        L.colours = cols if times["colour"] < times["lexicographic"] else None
        logger.info("fine-level Gauss-Seidel: %s (colour %.3f s, lexicographic %.3f s per smoothing)",
                    "colour" if L.colours is not None else "lexicographic", times["colour"], times["lexicographic"])

    def _cycle(self, lvl, b):
        L = self.levels[lvl]
        x = np.zeros_like(b)
        L.smooth(x, b)
        r = L.residual(x, b)
        rc = L.R @ r
        if lvl + 1 == len(self.levels):
            ec = self._coarse(rc)
        else:
            ec = self._cycle(lvl + 1, rc)
        x += L.P @ ec
        L.smooth(x, b)
        return x

    def apply(self, b):
        if not self.levels:
            return self._coarse(b)
        return self._cycle(0, np.ascontiguousarray(b, dtype=float))

    def operator(self):
        return spla.LinearOperator((self.n, self.n), matvec=self.apply, dtype=float)


def pcg(matvec, precond, b, rtol, maxiter, x0=None):
    """Preconditioned conjugate gradients with numba vector kernels (no BLAS threads in the loop,
    which on 2 cores fight numba's threads). Starts from ``x0`` (zero if None; not modified) and
    stops at ``|r| <= rtol |b|``; returns (x, iterations, converged)."""
    bnorm = math.sqrt(dot_kernel(b, b))
    if x0 is None:
        x = np.zeros_like(b)
        r = b.copy()
    else:
        x = np.array(x0, dtype=float)
        r = b - matvec(x)
        if math.sqrt(dot_kernel(r, r)) <= rtol * bnorm:
            return x, 0, True
    z = precond(r)
    p = z.copy()
    rz = dot_kernel(r, z)
    for it in range(1, maxiter + 1):
        q = matvec(p)
        alpha = rz / dot_kernel(p, q)
        rr = cg_update_kernel(alpha, p, q, x, r)
        if math.sqrt(rr) <= rtol * bnorm:
            return x, it, True
        z = precond(r)
        rz_new = dot_kernel(r, z)
        cg_direction_kernel(rz_new / rz, z, p)
        rz = rz_new
    return x, maxiter, False
