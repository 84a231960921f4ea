"""numba kernel of the viscoelastic (Maxwell branch) update, see :mod:`pavement.viscoelastic`.

Kept apart from the driver: arrays and scalars in, preallocated arrays out.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

__all__ = ["branch_update"]


@njit(cache=True, parallel=True)
def branch_update(Q, a, b, gamma, v, vold, ka, dt, f, H, acc, fused, W, beta_w, c_w):
    """Advance the branch histories over one step and accumulate the branch work.

    For every node of the viscoelastic region and every relaxation time ``j``::

        du      = dt v_{n+1/2}                     (= u_{n+1} - u_n)
        acc[0] += f_n . dt (v_{n-1/2} + v_{n+1/2})/2   (work on the branches, paired
                                                    as the solver pairs its work integrals)
        Q_j     = a_j Q_j + b_j du                 (exact for u linear in the step)
        H_p     = sum_j gamma[p, j] Q_j            (fields the force passes act on)

    Parameters
    ----------
    Q : ndarray (m, 3, npr, nny, nnx)
        Branch histories ``q_j`` [m] of the region's node planes, updated in place.
    a, b : ndarray (m,)
        ``exp(-dt/tau_j)`` and ``tau_j/dt (1 - exp(-dt/tau_j))``.
    gamma : ndarray (P, m)
        Combination weights of the force passes.
    v : ndarray (3, nnz, nny, nnx)
        Mid-step velocity ``v_{n+1/2}`` of the whole mesh [m/s]; planes ``ka .. ka + npr - 1`` are read.
    vold : ndarray (3, npr, nny, nnx)
        ``v_{n-1/2}`` of the region's planes [m/s].
    ka : int
        First node plane of the region.
    dt : float
        Time step [s].
    f : ndarray (3, npr, nny, nnx)
        Branch forces ``f_n`` of the step [N] (as applied: ``K_ve H`` at ``t_n``).
    H : ndarray (P, 3, npr, nny, nnx)
        Output: the combined histories at ``t_{n+1}``.
    acc : ndarray (1,)
        Running sum of the branch work [J] (not accumulated when ``fused``).
    fused : int
        1: the branch forces are part of the main kernel's element pass
        (``K_inf (u + W)``); write ``W = beta_w v_{n+1/2} + c_w H_0`` on the
        region's planes for the next step instead of accumulating ``f`` work.
    W : ndarray (3, nnz, nny, nnx)
        Output field of the fused form (planes ``ka .. ka + npr - 1``).
    beta_w, c_w : float
        Rayleigh ``beta`` of the viscoelastic slabs [s] and ``g / g_inf`` of their branch field.
    """
    m = Q.shape[0]
    npass = H.shape[0]
    n = Q.shape[2] * Q.shape[3] * Q.shape[4]
    wpart = np.zeros(3)
    for c in prange(3):  # components in parallel; the work sum is combined in a fixed order below
        # contiguous flat views: the region's planes are consecutive in each component block
        vn = v[c, ka:ka + Q.shape[2]].ravel()
        vo = vold[c].ravel()
        fc = f[c].ravel()
        if fused == 0:
            wc = 0.0
            for p in range(n):
                wc += fc[p] * (vo[p] + vn[p])
            wpart[c] = 0.5 * dt * wc
        for j in range(m):
            qj = Q[j, c].ravel()
            aj = a[j]
            bj = b[j] * dt
            for p in range(n):
                qj[p] = aj * qj[p] + bj * vn[p]
        for k in range(npass):
            hk = H[k, c].ravel()
            g0 = gamma[k, 0]
            q0 = Q[0, c].ravel()
            for p in range(n):
                hk[p] = g0 * q0[p]
            for j in range(1, m):
                gj = gamma[k, j]
                qj = Q[j, c].ravel()
                for p in range(n):
                    hk[p] += gj * qj[p]
        if fused == 1:
            # explicit indices: a ravel() of this slice could be a copy
            h0 = H[0, c]
            for k in range(Q.shape[2]):
                for jy in range(Q.shape[3]):
                    for ix in range(Q.shape[4]):
                        W[c, ka + k, jy, ix] = beta_w * v[c, ka + k, jy, ix] + c_w * h0[k, jy, ix]
    acc[0] += (wpart[0] + wpart[1]) + wpart[2]
