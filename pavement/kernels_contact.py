"""Numba kernels of the contact-patch weights ``P``, its product ``P @ field`` and ``P^T F``.

The operator and its definition are documented in :mod:`pavement.contact` (the
drivers with validation live there); these are the compiled pieces, public so
that the coupling's exchange (:mod:`cosim.exchange`) calls the very same code
inside its own kernel:

* :func:`weights_layout` - the node block of each patch on the surface grid;
* :func:`weights_fill` - the consistent weights of each block (exact for
  rectangles, Gauss-Legendre for ellipses and the bowl dome);
* :func:`spread_patch` / :func:`sample_patch` - one patch's ``P^T F`` and ``P @ field``
  (:func:`spread_kernel` / :func:`sample_kernel` loop over the patches);
* :func:`weights_kernel` - the allocating driver of the two weight kernels.

Arrays and scalars only; outputs are written into arrays the caller allocates
(except :func:`weights_kernel`, which is the one-off allocating driver).

Argument groups
---------------
The weight kernels take their inputs in tuples with a fixed meaning (``n``
patches, surface of ``nny x nnx`` nodes):

``grid = (xn, yn)``
    Surface node coordinates (nnx,), (nny,) [m], increasing.
``patches = (px, py, pl, pw)``
    Patch centres and extents along x and y (n,) [m].
``profile = (shape, prof, bowl_c0, bowl_c1, bowl_r0, ngauss)``
    Per patch: shape code (0 rectangle, else ellipse), pressure profile code
    (1: bowl, else uniform), the bowl parameters of
    :func:`pavement.contact.bowl_parameters` and the Gauss-Legendre order
    (int64 (n,) and float64 (n,)).
``quad = (nsub_ell, nsub_bowl, glx, glw)``
    Equal cells of the ellipse and dome quadratures (int) and the table of
    :func:`gauss_table` (rows = rules).
``layout = (ix0, iy0, nxs, nys, offset)``
    The node block of each patch (int64 (n,)) and the start of its weights
    (int64 (n + 1,)), written by :func:`weights_layout`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = [
    "BOWL_CELLS",
    "ELLIPSE_CELLS",
    "GL_W",
    "GL_X",
    "ellipse_add",
    "gauss_table",
    "line_weights",
    "locate",
    "moments",
    "sample_kernel",
    "sample_patch",
    "spread_kernel",
    "spread_patch",
    "weights_fill",
    "weights_kernel",
    "weights_layout",
    "weights_scratch_size",
]

#: ellipses: the outer (phi) quadrature is split into at least this many equal cells (uniform / bowl)
ELLIPSE_CELLS = 4
BOWL_CELLS = 8


def gauss_table(nmax: int = 16) -> tuple[NDArray, NDArray]:
    """Gauss-Legendre nodes/weights on [-1, 1]: row ``n`` holds the ``n``-point rule."""
    X = np.zeros((nmax + 1, nmax))
    W = np.zeros((nmax + 1, nmax))
    for n in range(1, nmax + 1):
        x, w = np.polynomial.legendre.leggauss(n)
        X[n, :n] = x
        W[n, :n] = w
    return X, W


GL_X, GL_W = gauss_table()


@njit(cache=True)
def locate(grid, v):
    """Index ``e`` of the interval ``[grid[e], grid[e+1]]`` containing ``v`` (clipped)."""
    e = np.searchsorted(grid, v) - 1
    e = max(e, 0)
    e = min(e, grid.size - 2)
    return e


@njit(cache=True)
def moments(x0, x1, c, sig, mode, h2):
    """``I0 = int f dx``, ``I1 = int f (x - c) dx`` over [x0, x1] for ``f = 1`` (``mode`` 0) or
    ``f = (h2 - ((x - c)/sig)^2)^2`` (``mode`` 2: the dome along a chord, ``h2`` its squared half
    length in units of ``sig``), in closed form."""
    if mode == 0:
        return x1 - x0, 0.5 * ((x1 - c) ** 2 - (x0 - c) ** 2)
    t0 = (x0 - c) / sig
    t1 = (x1 - c) / sig
    h4 = h2 * h2
    P1 = t1 * (h4 - t1 * t1 * (2.0 * h2 / 3.0 - t1 * t1 / 5.0))
    P0 = t0 * (h4 - t0 * t0 * (2.0 * h2 / 3.0 - t0 * t0 / 5.0))
    s1 = t1 * t1
    s0 = t0 * t0
    Q1 = s1 * (0.5 * h4 - s1 * (0.5 * h2 - s1 / 6.0))
    Q0 = s0 * (0.5 * h4 - s0 * (0.5 * h2 - s0 / 6.0))
    return sig * (P1 - P0), sig * sig * (Q1 - Q0)


@njit(cache=True)
def line_weights(grid, lo, hi, c, sig, mode, h2, i0, out):
    """Exact ``out[i - i0] = int_{[lo, hi] on the mesh} f N_i dx`` for the 1-D hat functions ``N_i``
    of ``grid`` (``f`` as in :func:`moments`); ``out`` is zeroed first. Returns ``int_lo^hi f dx``
    (the whole interval, also the part beyond the mesh)."""
    for q in range(out.size):
        out[q] = 0.0
    full, _ = moments(lo, hi, c, sig, mode, h2)
    l2 = max(lo, grid[0])
    h2_ = min(hi, grid[-1])
    if h2_ <= l2:
        return full
    e0 = locate(grid, l2)
    e1 = locate(grid, h2_)
    for e in range(e0, e1 + 1):
        x0 = max(l2, grid[e])
        x1 = min(h2_, grid[e + 1])
        if x1 <= x0:
            continue
        I0, I1 = moments(x0, x1, c, sig, mode, h2)
        right = (I1 + (c - grid[e]) * I0) / (grid[e + 1] - grid[e])
        out[e - i0] += I0 - right
        out[e + 1 - i0] += right
    return full


@njit(cache=True)
def ellipse_add(grid, ellipse, mode, scale, rule, block, w, lu, tmp):
    """Add ``scale * int_E f N dA`` over the ellipse ``E`` to a weight block and return ``scale * int_E f dA``
    (also the part beyond the mesh).

    ``grid = (xn, yn)`` the surface nodes [m]; ``ellipse = (cx, cy, a, b)`` its centre and semi-axes
    [m]; ``f = 1`` (``mode`` 0) or the dome ``(1 - rho^2)^2`` (``mode`` 2, ``rho`` the normalised
    radius); ``rule = (ng, gx, gw, nsub)``: Gauss-Legendre (``ng`` points ``gx``, weights ``gw``) in
    ``phi``, ``y = cy + b sin(phi)``, on cells split at the y mesh lines, their mirrors, the crossings
    of the boundary with the x mesh lines and ``nsub`` equal parts; chords integrated exactly.
    ``block = (ix0, iy0, nxp, o)``: the block ``w[o:]``, rows of ``nxp`` nodes from ``(iy0, ix0)``.
    ``lu`` (>= nxp,) and ``tmp`` are float scratch rows (see :func:`weights_scratch_size`)."""
    xn, yn = grid
    cx, cy, a, b = ellipse
    ng, gx, gw, nsub = rule
    ix0, iy0, nxp, o = block
    Y0 = yn[0]
    Y1 = yn[-1]
    tol = 1e-13
    nb = 0
    tmp[nb] = -0.5 * math.pi
    tmp[nb + 1] = 0.5 * math.pi
    nb += 2
    for yk in yn:
        t = (yk - cy) / b
        if -1.0 < t < 1.0:
            f = math.asin(t)
            tmp[nb] = f
            tmp[nb + 1] = -f
            nb += 2
    for xk in xn:
        t = abs(xk - cx) / a
        if t < 1.0:
            f = math.acos(t)
            tmp[nb] = f
            tmp[nb + 1] = -f
            nb += 2
    for k in range(1, nsub):
        tmp[nb] = math.pi * (k / nsub - 0.5)
        nb += 1
    ph = tmp[:nb]
    ph.sort()
    m_ = 0  # unique breakpoints, in place
    for k in range(nb):
        if m_ == 0 or ph[k] - ph[m_ - 1] > tol:
            ph[m_] = ph[k]
            m_ += 1
    ph[m_ - 1] = 0.5 * math.pi
    total = 0.0
    for jc in range(m_ - 1):
        f0 = ph[jc]
        f1 = ph[jc + 1]
        for jg in range(ng):
            fq = 0.5 * (f0 + f1) + 0.5 * (f1 - f0) * gx[jg]
            cphi = math.cos(fq)
            yq = cy + b * math.sin(fq)
            wy = 0.5 * (f1 - f0) * gw[jg] * b * cphi
            half = a * cphi
            if half <= 0.0:
                continue
            T = line_weights(xn, cx - half, cx + half, cx, a, mode, cphi * cphi, ix0, lu)
            total += scale * wy * T
            if Y0 <= yq <= Y1:
                ey = locate(yn, yq)
                ty = (yq - yn[ey]) / (yn[ey + 1] - yn[ey])
                r0 = o + (ey - iy0) * nxp
                r1 = r0 + nxp
                for ii in range(nxp):
                    val = scale * wy * lu[ii]
                    w[r0 + ii] += (1.0 - ty) * val
                    w[r1 + ii] += ty * val
    return total


def weights_scratch_size(nnx: int, nny: int) -> tuple[int, int]:
    """Shape ``(5, m)`` of the float scratch :func:`weights_fill` needs on a surface of ``nny x nnx`` nodes."""
    return 5, 2 * nnx + 2 * nny + max(ELLIPSE_CELLS, BOWL_CELLS) + 2


@njit(cache=True)
def weights_layout(grid, patches, layout, status):
    """Node blocks of the ``patches`` (n,) on the surface ``grid`` (module docstring, *Argument groups*).

    Writes ``layout = (ix0, iy0, nxs, nys, offset)`` and ``status`` (n,) in place (``status[p] = 1``
    if patch p reaches beyond the mesh, 0 otherwise) and returns ``offset[n]``, the number of weights.
    """
    xn, yn = grid
    px, py, pl, pw = patches
    ix0, iy0, nxs, nys, offset = layout
    n = px.size
    offset[0] = 0
    X0 = xn[0]
    X1 = xn[-1]
    Y0 = yn[0]
    Y1 = yn[-1]
    for p in range(n):
        status[p] = 0
        a = 0.5 * pl[p]
        b = 0.5 * pw[p]
        lo_x = max(px[p] - a, X0)
        hi_x = min(px[p] + a, X1)
        lo_y = max(py[p] - b, Y0)
        hi_y = min(py[p] + b, Y1)
        tolx = 1e-12 * max(1.0, abs(X0), abs(X1))
        toly = 1e-12 * max(1.0, abs(Y0), abs(Y1))
        if px[p] - a < X0 - tolx or px[p] + a > X1 + tolx or py[p] - b < Y0 - toly or py[p] + b > Y1 + toly:
            status[p] = 1
        if hi_x <= lo_x or hi_y <= lo_y:
            ix0[p] = 0
            iy0[p] = 0
            nxs[p] = 0
            nys[p] = 0
        else:
            ex0 = locate(xn, lo_x)
            ex1 = locate(xn, hi_x)
            ey0 = locate(yn, lo_y)
            ey1 = locate(yn, hi_y)
            ix0[p] = ex0
            iy0[p] = ey0
            nxs[p] = ex1 - ex0 + 2
            nys[p] = ey1 - ey0 + 2
        offset[p + 1] = offset[p] + nxs[p] * nys[p]
    return offset[n]


@njit(cache=True)
def weights_fill(grid, patches, profile, quad, layout, w, coverage, scratch):
    """Weights ``w[offset[p]:offset[p+1]]`` and ``coverage`` (n,) of the patches laid out by
    :func:`weights_layout`, in place (``w`` needs at least ``offset[n]`` entries; ``scratch``: float
    ``(5, m)`` of :func:`weights_scratch_size`). The groups ``grid``, ``patches``, ``profile``,
    ``quad``, ``layout`` are described in the module docstring.

    Pressure ``q = c0 + c1 (1 - rho^2/r0^2)^2`` inside the central dome ``rho < r0``, ``c0``
    elsewhere (``bowl_c0, bowl_c1, bowl_r0`` of :func:`bowl_parameters`; uniform: ``c0 = 1,
    c1 = 0``). The plateau term: rectangles exactly (outer products of 1-D hat integrals), ellipses
    by :func:`ellipse_add`; the dome (an ellipse of semi-axes ``r0 L/2, r0 W/2``) by
    :func:`ellipse_add`. The same integrals normalise (partition of unity to rounding).
    """
    xn, yn = grid
    px, py, pl, pw = patches
    shape, prof, bowl_c0, bowl_c1, bowl_r0, ngauss = profile
    nsub_ell, nsub_bowl, glx, glw = quad
    ix0, iy0, nxs, nys, offset = layout
    n = px.size
    for p in range(n):
        nxp = nxs[p]
        nyp = nys[p]
        if nxp == 0 or nyp == 0:
            # entirely off the mesh: no weights
            coverage[p] = 0.0
            continue
        a = 0.5 * pl[p]
        b = 0.5 * pw[p]
        cx = px[p]
        cy = py[p]
        c1 = bowl_c1[p] if prof[p] == 1 else 0.0
        c0 = bowl_c0[p] if prof[p] == 1 else 1.0
        o = offset[p]
        for q in range(o, o + nxp * nyp):
            w[q] = 0.0
        lu = scratch[0, :nxp]
        ng = ngauss[p]
        if shape[p] == 0:
            ru = scratch[2, :nyp]
            Tux = line_weights(xn, cx - a, cx + a, cx, a, 0, 0.0, ix0[p], lu)
            Tuy = line_weights(yn, cy - b, cy + b, cy, b, 0, 0.0, iy0[p], ru)
            total = c0 * Tux * Tuy
            for jj in range(nyp):
                for ii in range(nxp):
                    w[o + jj * nxp + ii] = c0 * ru[jj] * lu[ii]
        else:
            total = ellipse_add(grid, (cx, cy, a, b), 0, c0, (ng, glx[ng], glw[ng], nsub_ell), (ix0[p], iy0[p], nxp, o),
                                w, lu, scratch[4])
        if c1 != 0.0:
            r0 = bowl_r0[p]
            total += ellipse_add(grid, (cx, cy, r0 * a, r0 * b), 2, c1, (ng, glx[ng], glw[ng], nsub_bowl),
                                 (ix0[p], iy0[p], nxp, o), w, lu, scratch[4])
        cov = 0.0
        for q in range(o, o + nxp * nyp):
            val = w[q] / total
            w[q] = val
            cov += val
        coverage[p] = cov


@njit(cache=True)
def weights_kernel(grid, patches, profile, quad, clip):
    """Weights of all patches (allocating driver of :func:`weights_layout` and :func:`weights_fill`;
    see :func:`pavement.contact.patch_weights`; groups as in the module docstring). Returns
    ``(status, ix0, iy0, nx, ny, offset, w, coverage)``; ``status[p] = 1`` if patch p leaves the mesh
    (then, unless ``clip`` (int, 0 or 1), no weights are computed).
    """
    xn, yn = grid
    n = patches[0].size
    nsub_ell, nsub_bowl = quad[0], quad[1]
    ix0 = np.empty(n, dtype=np.int64)
    iy0 = np.empty(n, dtype=np.int64)
    nxs = np.empty(n, dtype=np.int64)
    nys = np.empty(n, dtype=np.int64)
    status = np.zeros(n, dtype=np.int64)
    offset = np.zeros(n + 1, dtype=np.int64)
    layout = (ix0, iy0, nxs, nys, offset)
    size = weights_layout(grid, patches, layout, status)
    w = np.zeros(size)
    coverage = np.zeros(n)
    if clip == 0:
        for p in range(n):
            if status[p] != 0:
                return status, ix0, iy0, nxs, nys, offset, w, coverage
    scratch = np.empty((5, 2 * xn.size + 2 * yn.size + max(nsub_ell, nsub_bowl) + 2))
    weights_fill(grid, patches, profile, quad, layout, w, coverage, scratch)
    return status, ix0, iy0, nxs, nys, offset, w, coverage


@njit(cache=True)
def spread_patch(ix0, iy0, nx, ny, o, w, F, out):
    """``out[iy0+j, ix0+i] += F * w[o + j*nx + i]`` for ``j < ny``, ``i < nx``: the force ``F`` [N] of
    one patch spread over its node block (row ``p`` of ``P^T``)."""
    for j in range(ny):
        for i in range(nx):
            out[iy0 + j, ix0 + i] += F * w[o + j * nx + i]


@njit(cache=True)
def sample_patch(ix0, iy0, nx, ny, o, w, field):
    """``sum_{j<ny, i<nx} w[o + j*nx + i] * field[iy0+j, ix0+i]``: one patch's pressure-weighted mean
    of a surface field (row ``p`` of ``P``, the transpose of :func:`spread_patch`)."""
    s = 0.0
    for j in range(ny):
        for i in range(nx):
            s += w[o + j * nx + i] * field[iy0 + j, ix0 + i]
    return s


@njit(cache=True)
def spread_kernel(ix0, iy0, nxs, nys, offset, w, forces, out):
    """:func:`spread_patch` of every patch ``p`` with force ``forces[p]`` into ``out`` (nny, nnx)."""
    for p in range(ix0.size):
        spread_patch(ix0[p], iy0[p], nxs[p], nys[p], offset[p], w, forces[p], out)


@njit(cache=True)
def sample_kernel(ix0, iy0, nxs, nys, offset, w, field, out):
    """``out[p]`` = :func:`sample_patch` of every patch (transpose of :func:`spread_kernel`)."""
    for p in range(ix0.size):
        out[p] = sample_patch(ix0[p], iy0[p], nxs[p], nys[p], offset[p], w, field)
