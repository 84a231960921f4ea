"""Numba kernels of the static solver (:mod:`pavement.static`): BSR assembly of the 27-point stencil,
matrix-vector products, block Gauss-Seidel sweeps and the CG vector operations.

Arrays and scalars only; outputs preallocated by the caller. Reductions use fixed blocks of
:data:`RBLOCK` entries, so sums are independent of the thread count and scheduling (bit-reproducible).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

@njit(cache=True)
def node_row(i, j, k, x, y, z, slab_layer, A6, blocks, cols):
    """3x3 block row of node ``(i, j, k)`` of the global stiffness (no boundary conditions).

    Writes the blocks of the existing stencil neighbours, in increasing global node order, into
    ``blocks`` (27, 3, 3) (zeroed here) and their global node indices into ``cols`` (27,);
    returns their number.

    Local brick node numbering ``n = bx + 2 by + 4 bz`` (x fastest)::

          6 ---- 7
         /|     /|     z
        4 ---- 5 |     | y
        | 2 ---|-3     |/
        0 ---- 1       +-- x
    """
    nnx = x.size
    nny = y.size
    nnz = z.size
    ilo = -1 if i > 0 else 0
    ihi = 1 if i < nnx - 1 else 0
    jlo = -1 if j > 0 else 0
    jhi = 1 if j < nny - 1 else 0
    klo = -1 if k > 0 else 0
    khi = 1 if k < nnz - 1 else 0
    ni = ihi - ilo + 1
    nj = jhi - jlo + 1
    nk = khi - klo + 1
    cnt = ni * nj * nk
    for p in range(cnt):
        for r in range(3):
            for s in range(3):
                blocks[p, r, s] = 0.0
    p = 0
    for dk in range(klo, khi + 1):
        for dj in range(jlo, jhi + 1):
            for di in range(ilo, ihi + 1):
                cols[p] = ((k + dk) * nny + (j + dj)) * nnx + (i + di)
                p += 1
    c = np.empty(6)
    for ez in range(k + klo, k + khi):
        hz = z[ez + 1] - z[ez]
        L = slab_layer[ez]
        az = k - ez
        for ey in range(j + jlo, j + jhi):
            hy = y[ey + 1] - y[ey]
            ay = j - ey
            for ex in range(i + ilo, i + ihi):
                hx = x[ex + 1] - x[ex]
                ax = i - ex
                c[0] = hy * hz / hx
                c[1] = hx * hz / hy
                c[2] = hx * hy / hz
                c[3] = hz
                c[4] = hy
                c[5] = hx
                a = ax + 2 * ay + 4 * az
                for bz in range(2):
                    dk = ez + bz - k
                    for by in range(2):
                        dj = ey + by - j
                        for bx in range(2):
                            di = ex + bx - i
                            b = bx + 2 * by + 4 * bz
                            q = ((dk - klo) * nj + (dj - jlo)) * ni + (di - ilo)
                            for r in range(3):
                                for s in range(3):
                                    acc = 0.0
                                    for t in range(6):
                                        acc += c[t] * A6[L, t, 3 * a + r, 3 * b + s]
                                    blocks[q, r, s] += acc
    return cnt


@njit(cache=True, parallel=True)
def assemble_bsr_kernel(x, y, z, slab_layer, A6, fixed, indptr, indices, data):
    """Fill BSR ``indices`` (nnzb,) and ``data`` (nnzb, 3, 3) row by row; ``indptr`` given.

    ``fixed`` (n_nodes, 3) uint8, node-major: constrained rows and columns are zeroed and their
    diagonal kept (symmetric elimination of homogeneous Dirichlet conditions).
    """
    nnx = x.size
    nny = y.size
    nnz = z.size
    for kj in prange(nnz * nny):
        k = kj // nny
        j = kj - k * nny
        blocks = np.empty((27, 3, 3))
        cols = np.empty(27, dtype=np.int64)
        for i in range(nnx):
            n = (k * nny + j) * nnx + i
            cnt = node_row(i, j, k, x, y, z, slab_layer, A6, blocks, cols)
            base = indptr[n]
            for p in range(cnt):
                m = cols[p]
                indices[base + p] = m
                for r in range(3):
                    for s in range(3):
                        v = blocks[p, r, s]
                        if fixed[n, r] != 0 or fixed[m, s] != 0:
                            v = 0.0
                            if m == n and r == s:
                                v = blocks[p, r, s]
                        data[base + p, r, s] = v


@njit(cache=True, parallel=True)
def row_products_kernel(nodes, x, y, z, slab_layer, A6, u_nm, out):
    """``out[q] = (K u)`` at node ``nodes[q]`` (3,), full stiffness without boundary conditions.

    ``u_nm`` is the node-major displacement (n_nodes, 3).
    """
    nnx = x.size
    nny = y.size
    for q in prange(nodes.size):
        n = nodes[q]
        i = n % nnx
        j = (n // nnx) % nny
        k = n // (nnx * nny)
        blocks = np.empty((27, 3, 3))
        cols = np.empty(27, dtype=np.int64)
        cnt = node_row(i, j, k, x, y, z, slab_layer, A6, blocks, cols)
        for r in range(3):
            acc = 0.0
            for p in range(cnt):
                m = cols[p]
                for s in range(3):
                    acc += blocks[p, r, s] * u_nm[m, s]
            out[q, r] = acc


@njit(cache=True, parallel=True)
def bsr_to_cm_csr_kernel(bindptr, bindices, bdata, n_nodes, indptr, indices, data):
    """Node-major BSR (3x3 blocks) -> component-major CSR arrays (``indptr`` given)."""
    nnzb = bindptr[n_nodes]
    for n in prange(n_nodes):
        b0 = bindptr[n]
        deg = bindptr[n + 1] - b0
        for r in range(3):
            row = r * n_nodes + n
            base = indptr[row]
            q = 0
            for s in range(3):
                for p in range(deg):
                    indices[base + q] = s * n_nodes + bindices[b0 + p]
                    data[base + q] = bdata[b0 + p, r, s]
                    q += 1
    return nnzb


@njit(cache=True, parallel=True)
def bsr_matvec_kernel(indptr, indices, data, x, out):
    """``out = A x`` for BSR arrays; ``x`` (n_block_cols, C), ``out`` (n_block_rows, R)."""
    R = data.shape[1]
    C = data.shape[2]
    for i in prange(indptr.size - 1):
        acc = np.zeros(R)
        for p in range(indptr[i], indptr[i + 1]):
            jj = indices[p]
            for r in range(R):
                s = 0.0
                for c in range(C):
                    s += data[p, r, c] * x[jj, c]
                acc[r] += s
        for r in range(R):
            out[i, r] = acc[r]


@njit(cache=True, parallel=True)
def bsr_residual_kernel(indptr, indices, data, x, b, out):
    """``out = b - A x`` for BSR arrays (square blocks, shapes as :func:`bsr_matvec_kernel`)."""
    R = data.shape[1]
    for i in prange(indptr.size - 1):
        acc = np.zeros(R)
        for p in range(indptr[i], indptr[i + 1]):
            jj = indices[p]
            for r in range(R):
                s = 0.0
                for c in range(R):
                    s += data[p, r, c] * x[jj, c]
                acc[r] += s
        for r in range(R):
            out[i, r] = b[i, r] - acc[r]


@njit(cache=True)
def gs_row(i, indptr, indices, data, dinv, x, b, tmp):
    R = data.shape[1]
    for r in range(R):
        tmp[r] = b[i, r]
    for p in range(indptr[i], indptr[i + 1]):
        jj = indices[p]
        for r in range(R):
            s = 0.0
            for c in range(R):
                s += data[p, r, c] * x[jj, c]
            tmp[r] -= s
    for r in range(R):
        s = 0.0
        for c in range(R):
            s += dinv[i, r, c] * tmp[c]
        x[i, r] += s


@njit(cache=True)
def gs_symmetric_kernel(indptr, indices, data, dinv, x, b):
    """One symmetric (forward then backward) block Gauss-Seidel sweep, in place on ``x``."""
    n = indptr.size - 1
    tmp = np.empty(data.shape[1])
    for i in range(n):
        gs_row(i, indptr, indices, data, dinv, x, b, tmp)
    for i in range(n - 1, -1, -1):
        gs_row(i, indptr, indices, data, dinv, x, b, tmp)


@njit(cache=True, parallel=True)
def gs_colour_pass(nodes, indptr, indices, data, dinv, x, b):
    """Block Gauss-Seidel update of one colour class (independent rows), in parallel."""
    R = data.shape[1]
    for q in prange(nodes.size):
        tmp = np.empty(R)
        gs_row(nodes[q], indptr, indices, data, dinv, x, b, tmp)


RBLOCK = 8192  # fixed reduction blocks: sums independent of thread count and scheduling (bit-reproducible)


@njit(cache=True, parallel=True)
def dot_kernel(a, b):
    nb = (a.size + RBLOCK - 1) // RBLOCK
    part = np.zeros(nb)
    for blk in prange(nb):
        s = 0.0
        for i in range(blk * RBLOCK, min(a.size, (blk + 1) * RBLOCK)):
            s += a[i] * b[i]
        part[blk] = s
    s = 0.0
    for blk in range(nb):
        s += part[blk]
    return s


@njit(cache=True, parallel=True)
def cg_update_kernel(alpha, p, q, x, r):
    """``x += alpha p``, ``r -= alpha q``; returns ``r . r`` (fixed-block reduction, reproducible)."""
    nb = (x.size + RBLOCK - 1) // RBLOCK
    part = np.zeros(nb)
    for blk in prange(nb):
        s = 0.0
        for i in range(blk * RBLOCK, min(x.size, (blk + 1) * RBLOCK)):
            x[i] += alpha * p[i]
            ri = r[i] - alpha * q[i]
            r[i] = ri
            s += ri * ri
        part[blk] = s
    s = 0.0
    for blk in range(nb):
        s += part[blk]
    return s


@njit(cache=True, parallel=True)
def cg_direction_kernel(beta, z, p):
    """``p = z + beta p``."""
    for i in prange(p.size):
        p[i] = z[i] + beta * p[i]
