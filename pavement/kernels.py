"""numba kernels of the explicit solver on structured layered brick meshes.

Element
-------
These kernels implement exactly the brick of :mod:`pavement.element`
(``formulation="incompatible"``: one-point constant strain plus the statically
condensed Wilson incompatible modes, i.e. C3D8I on bricks; or ``"full"``, 2x2x2
Gauss) without connectivity arrays and without stored element matrices.

Local node ``n = i + 2j + 4k`` of a brick sits at signs ``(sx, sy, sz)`` in
``{-1, +1}^3``::

          6 ---------- 7
         /|           /|        z (zeta)
        4 ---------- 5 |        |  y (eta)
        | |          | |        | /
        | 2 ---------|-3        |/
        |/           |/         +---- x (xi)
        0 ---------- 1

For each displacement component ``c`` the 8 nodal values are transformed by
an unnormalised fast Walsh-Hadamard transform (24 additions) into the sign
projections ``W_p(u_c) = sum_n p_n u_{n,c}`` for the patterns
``p = sx, sy, sz`` (the constant-strain gradients, ``du_c/dx_d = W_{s_d}/(4 h_d)``)
and ``sy sz, sx sz, sx sy, sx sy sz``: the four hourglass vectors of a brick,
which gives 12 generalised hourglass coordinates per element. The element
energy splits over the seven orthogonal monomials of :mod:`pavement.element`
(``V``: volume, ``r_d = 1/(4 h_d)``, ``A_d = V r_d``):

* constant: ``1/2 V e^T D e`` with the gradients above;
* ``xi`` (weight ``V/3``): strains ``e_yy = W_xy(u_y) r_y``,
  ``e_zz = W_xz(u_z) r_z``, ``g_yz = W_xz(u_y) r_z + W_xy(u_z) r_y``; with
  ``"incompatible"`` the bubbles relax ``e_xx, g_xy, g_xz`` and the condensed
  ``D`` is the plane-stress-like matrix ``[[E', L'], [L', E']]`` on the two
  normal strains (``E' = 4 mu (lam + mu)/(lam + 2 mu)``,
  ``L' = 2 mu lam/(lam + 2 mu)``) plus ``mu`` on ``g_yz``; with ``"full"`` it
  is ``[[lam + 2mu, lam], [lam, lam + 2mu]]`` plus ``mu`` on all three shears,
  i.e. the extra terms ``mu W_xz(u_x) r_z`` and ``mu W_xy(u_x) r_y``;
* ``eta``, ``zeta``: the same with the axes permuted;
* ``eta zeta``, ``xi zeta``, ``xi eta`` (weight ``V/9``): only three strain
  components each, all driven by ``W_xyz``; summed they are diagonal:
  ``F_xyz(u_c) = k_c W_xyz(u_c)`` with
  ``k_c = (mu (P + Q + R) + (lam + mu) P_c)/9``, ``P = A_x r_x``,
  ``Q = A_y r_y``, ``R = A_z r_z``.

The generalised forces ``F_p = dU/dW_p`` go back to the nodes with the same
butterfly. About 280 flops per element (one-third of a stored 24x24 ``Ke``
product).

Loops and parallelism
---------------------
Nodal fields are ``(3, nnz, nny, nnx)``, x fastest (see :mod:`pavement.mesh`).
A slab of elements ``k`` is processed as flat loops over the plane position
``e = j * nnx + i`` (the column ``i = nx`` holds a dummy element with zero
size factors, so it adds exactly zero), in chunks of whole element rows
(~4096 elements), with all per-element work in registers: LLVM vectorises
across elements (AVX2 here). Forces go to four plane buffers (bottom/top
plane x lower/upper row) that are only written, never read, in that loop; the
x-neighbour sum is carried in registers (first-order recurrences). The node
rows of plane ``k`` that a chunk completes (slab ``k - 1`` having been done
before) get their central-difference update right away, while their data are
in cache: no global force array, one pass over the state per step. With
``beta = 0`` the velocity is not read by the force loop.

Threads own contiguous blocks of slabs; a plane shared by two blocks is
finished after the parallel region. Every nodal force is summed in the same
order whatever the number of threads, so results are bit-identical for any
thread count.

Argument groups
---------------
The step kernels take their arrays in a few tuples with a fixed meaning
(numba passes a tuple's members as separate arguments, so grouping costs
nothing; :class:`pavement.explicit.ExplicitSolver` builds them once). Shapes:
``nz`` slabs, ``nnz = nz + 1`` node planes, ``npl = nny * nnx`` plane positions.

``plane = (ex_r, ex_h, ey_r, ey_h)``
    Plane-position size factors (npl,): ``1/(4 dx_i)`` [1/m], ``dx_i`` [m],
    ``1/(4 dy_j)``, ``dy_j``, zero in the dummy column and row.
``slabs = (rz, hz, lam, mu, c1, c2, muf)``
    Slab constants (nz,): ``1/(4 dz)`` [1/m], ``dz`` [m], Lame parameters and the
    formulation constants of :func:`formulation_constants` [Pa].
``kdamp = (beta, use_w, w)``
    The stiffness-proportional term ``K_k (u + beta[k] x)``: ``beta`` (nz,) [s],
    ``x = w`` where ``use_w[k]`` (bool (nz,)), else ``v``.
``upd = (qa, qb, mz, cz, dt)``
    Plane update factors (nnz,) (see :func:`plane_update`) and the step [s].
``loads = (fzs, fc, has_fc, zero_plane)``
    Surface nodal forces (3, npl) [N], optional constant nodal forces
    (3, nnz, nny, nnx) [N] and whether they are given, zeros (3, npl).
``trib = (inv_mxy, mxy, emxy, emask)``
    Tributary areas (npl,): ``1/(Lx Ly)`` [1/m^2], ``Lx Ly``, ``emask Lx Ly`` [m^2], interior mask.
``bc = (bot_coef, yrow_coef, xend_coef)``
    Boundary coefficients of the bottom plane, the y-face rows and the x-face nodes (:func:`coef_update`).
``parts = (t0, t1, b0, b1)``
    The four force parts (3, npl) [N] of one node plane (top pair of the slab below, bottom pair of the slab above).
``work = (chunk_rows, bufs, scratch)``
    Element rows per chunk and the per-thread-block buffers (:func:`explicit_steps`).
``energy = (track, eacc)``
    Whether energy increments are accumulated, into ``eacc`` (nnz, 4) [J].
``hist = (has, hq, ha, hb, hg, hka, hbeta, hc, w)``
    The fused viscoelastic branch histories (:func:`history_rows`).
``rates``
    The rate groups of :func:`subcycled_steps`.

LLVM refuses to vectorise these loops with its default limits on runtime
alias checks (numba cannot mark arrays non-aliasing). Importing this module
calls :func:`pavement.runtime.configure` (process-wide settings, documented
there: the LLVM alias-check thresholds, set before anything here compiles, and
``OMP_WAIT_POLICY=PASSIVE`` unless the environment defines it). ``cache=True``
code compiled without them is not vectorised; the cache is keyed on source, so
clear ``__pycache__`` if in doubt (the benchmark reports the speed).
"""

from __future__ import annotations

from pavement import runtime

# Must run before any function of this module is compiled (see pavement.runtime).
runtime.configure()

import numpy as np  # noqa: E402
from numba import njit, prange  # noqa: E402

__all__ = [
    "fwht8",
    "ifwht8",
    "brick_generalized_forces",
    "formulation_constants",
    "internal_forces_numpy",
    "element_plane_forces",
    "internal_forces",
    "explicit_steps",
    "coef_update",
    "xend_update",
    "plane_update",
    "history_rows",
    "subcycled_steps",
    "interface_planes",
]

# Safe fast-math: contraction to FMA, no signed zeros, reciprocal allowed.
# No 'nnan'/'ninf' (instability detection needs NaN/inf) and no 'reassoc'
# (not needed for the element loops; reductions use their own flag set).
_FM = {"contract", "nsz", "arcp"}
_FM_RED = {"contract", "nsz", "arcp", "reassoc"}

_THIRD = 1.0 / 3.0
_NINTH = 1.0 / 9.0


# ---------------------------------------------------------------------------
# element arithmetic: plain functions, usable on NumPy arrays and inlined by numba
# ---------------------------------------------------------------------------
def fwht8(w000, w100, w010, w110, w001, w101, w011, w111):
    """Sign projections of 8 nodal values (node ``abc`` at signs ``2a-1, 2b-1, 2c-1``).

    Returns ``(W_x, W_y, W_z, W_yz, W_xz, W_xy, W_xyz)`` with
    ``W_p = sum_n p_n w_n`` (the constant projection is not needed).
    """
    a00 = w100 + w000
    d00 = w100 - w000
    a10 = w110 + w010
    d10 = w110 - w010
    a01 = w101 + w001
    d01 = w101 - w001
    a11 = w111 + w011
    d11 = w111 - w011
    aa0 = a10 + a00
    ad0 = a10 - a00
    da0 = d10 + d00
    dd0 = d10 - d00
    aa1 = a11 + a01
    ad1 = a11 - a01
    da1 = d11 + d01
    dd1 = d11 - d01
    return (da1 + da0, ad1 + ad0, aa1 - aa0, ad1 - ad0, da1 - da0, dd1 + dd0, dd1 - dd0)


def ifwht8(F):
    """Transpose of :func:`fwht8`: nodal values ``f_n = sum_p p_n F_p`` (order 000, 100, 010, ..., 111)."""
    Fx, Fy, Fz, Fyz, Fxz, Fxy, Fxyz = F
    ad1 = Fy + Fyz
    ad0 = Fy - Fyz
    da1 = Fx + Fxz
    da0 = Fx - Fxz
    dd1 = Fxy + Fxyz
    dd0 = Fxy - Fxyz
    a00 = -Fz - ad0
    a10 = ad0 - Fz
    d00 = da0 - dd0
    d10 = da0 + dd0
    a01 = Fz - ad1
    a11 = Fz + ad1
    d01 = da1 - dd1
    d11 = da1 + dd1
    return (a00 - d00, a00 + d00, a10 - d10, a10 + d10, a01 - d01, a01 + d01, a11 - d11, a11 + d11)


def brick_generalized_forces(Wa, Wb, Wc, rx, ry, rz, Ax, Ay, Az, lam, mu, c1, c2, muf):
    """Generalised forces ``F_p(u_c) = dU/dW_p(u_c)`` of one brick (or arrays of bricks).

    Parameters
    ----------
    Wa, Wb, Wc : 7-tuples
        :func:`fwht8` projections of ``u_x``, ``u_y``, ``u_z`` [m].
    rx, ry, rz : float
        ``1/(4 h)`` per axis [1/m].
    Ax, Ay, Az : float
        ``V/(4 h_x) = h_y h_z/4`` etc. [m^2].
    lam, mu : float
        Lame parameters [Pa].
    c1, c2 : float
        Normal-strain ``D`` of the linear monomials [Pa]: ``E', L'``
        (incompatible) or ``lam + 2 mu, lam`` (full).
    muf : float
        ``0`` (incompatible) or ``mu`` (full): shear of the relaxed components.

    Returns
    -------
    three 7-tuples
        ``F`` for ``u_x``, ``u_y``, ``u_z`` [N], same pattern order as the input.
    """
    Xx, Yx, Zx, YZx, XZx, XYx, XYZx = Wa
    Xy, Yy, Zy, YZy, XZy, XYy, XYZy = Wb
    Xz, Yz, Zz, YZz, XZz, XYz, XYZz = Wc
    # constant strain (one-point element)
    exx = Xx * rx
    eyy = Yy * ry
    ezz = Zz * rz
    ltr = lam * (exx + eyy + ezz)
    m2 = 2.0 * mu
    sxx = ltr + m2 * exx
    syy = ltr + m2 * eyy
    szz = ltr + m2 * ezz
    tyz = mu * (Zy * rz + Yz * ry)
    txz = mu * (Zx * rz + Xz * rx)
    txy = mu * (Yx * ry + Xy * rx)
    FXx = Ax * sxx
    FYy = Ay * syy
    FZz = Az * szz
    FZy = Az * tyz
    FYz = Ay * tyz
    FZx = Az * txz
    FXz = Ax * txz
    FYx = Ay * txy
    FXy = Ax * txy
    Ax3 = Ax * _THIRD
    Ay3 = Ay * _THIRD
    Az3 = Az * _THIRD
    # monomial xi: e_yy, e_zz, g_yz
    e1 = XYy * ry
    e2 = XZz * rz
    t = mu * (XZy * rz + XYz * ry)
    FXYy = Ay3 * (c1 * e1 + c2 * e2)
    FXZz = Az3 * (c2 * e1 + c1 * e2)
    FXZy = Az3 * t
    FXYz = Ay3 * t
    # monomial eta: e_xx, e_zz, g_xz
    e1 = XYx * rx
    e2 = YZz * rz
    t = mu * (YZx * rz + XYz * rx)
    FXYx = Ax3 * (c1 * e1 + c2 * e2)
    FYZz = Az3 * (c2 * e1 + c1 * e2)
    FYZx = Az3 * t
    FXYz = FXYz + Ax3 * t
    # monomial zeta: e_xx, e_yy, g_xy
    e1 = XZx * rx
    e2 = YZy * ry
    t = mu * (XZy * rx + YZx * ry)
    FXZx = Ax3 * (c1 * e1 + c2 * e2)
    FYZy = Ay3 * (c2 * e1 + c1 * e2)
    FXZy = FXZy + Ax3 * t
    FYZx = FYZx + Ay3 * t
    P = Ax * rx
    Q = Ay * ry
    R = Az * rz
    # full integration only: shear of the components the bubbles would relax
    m3 = muf * _THIRD
    FXZx = FXZx + (m3 * R) * XZx
    FXYx = FXYx + (m3 * Q) * XYx
    FYZy = FYZy + (m3 * R) * YZy
    FXYy = FXYy + (m3 * P) * XYy
    FYZz = FYZz + (m3 * Q) * YZz
    FXZz = FXZz + (m3 * P) * XZz
    # bilinear monomials: diagonal in W_xyz
    S = mu * (P + Q + R)
    lm = lam + mu
    FXYZx = ((S + lm * P) * _NINTH) * XYZx
    FXYZy = ((S + lm * Q) * _NINTH) * XYZy
    FXYZz = ((S + lm * R) * _NINTH) * XYZz
    return (
        (FXx, FYx, FZx, FYZx, FXZx, FXYx, FXYZx),
        (FXy, FYy, FZy, FYZy, FXZy, FXYy, FXYZy),
        (FXz, FYz, FZz, FYZz, FXZz, FXYz, FXYZz),
    )


def formulation_constants(lam, mu, formulation: str = "incompatible"):
    """Per-layer ``(c1, c2, muf)`` of :func:`brick_generalized_forces` [Pa].

    Parameters
    ----------
    lam, mu : array_like
        Lame parameters per layer [Pa].
    formulation : {"incompatible", "full"}
    """
    lam = np.asarray(lam, dtype=float)
    mu = np.asarray(mu, dtype=float)
    if formulation == "incompatible":
        l2m = lam + 2.0 * mu
        return 4.0 * mu * (lam + mu) / l2m, 2.0 * mu * lam / l2m, np.zeros_like(mu)
    if formulation == "full":
        return lam + 2.0 * mu, lam.copy(), mu.copy()
    raise ValueError(f"formulation={formulation!r} must be 'incompatible' or 'full'")


def internal_forces_numpy(u, dx, dy, dz, lam, mu, formulation: str = "incompatible"):
    """Reference internal forces ``K u`` [N], NumPy vectorised over all elements.

    The same closed form as the numba kernels, one NumPy expression per
    monomial over the whole mesh (used for tests and as the benchmark's
    baseline).

    Parameters
    ----------
    u : ndarray (3, nnz, nny, nnx)
        Nodal displacements [m].
    dx, dy, dz : ndarray (nx,), (ny,), (nz,)
        Element sizes [m].
    lam, mu : ndarray (nz,)
        Lame parameters of each element slab [Pa].
    formulation : {"incompatible", "full"}

    Returns
    -------
    ndarray (3, nnz, nny, nnx)
    """
    dx = np.asarray(dx, float)
    dy = np.asarray(dy, float)[:, None]
    dz = np.asarray(dz, float)[:, None, None]
    lamk = np.asarray(lam, float)[:, None, None]
    muk = np.asarray(mu, float)[:, None, None]
    c1, c2, muf = formulation_constants(lamk, muk, formulation)
    rx, ry, rz = 0.25 / dx, 0.25 / dy, 0.25 / dz
    Ax, Ay, Az = 0.25 * dy * dz, 0.25 * dx * dz, 0.25 * dx * dy
    nz, ny, nx = dz.shape[0], dy.shape[0], dx.shape[0]

    def corner(c, a, b, d):
        return u[c, d:d + nz, b:b + ny, a:a + nx]

    W = [fwht8(*(corner(c, a, b, d) for d in (0, 1) for b in (0, 1) for a in (0, 1))) for c in range(3)]
    F = brick_generalized_forces(W[0], W[1], W[2], rx, ry, rz, Ax, Ay, Az, lamk, muk, c1, c2, muf)
    out = np.zeros_like(u)
    for c in range(3):
        fn = ifwht8(F[c])
        n = 0
        for d in (0, 1):
            for b in (0, 1):
                for a in (0, 1):
                    out[c, d:d + nz, b:b + ny, a:a + nx] += fn[n]
                    n += 1
    return out


_fwht_nb = njit(inline="always")(fwht8)
_ifwht_nb = njit(inline="always")(ifwht8)
_gforces_nb = njit(inline="always")(brick_generalized_forces)


@njit(inline="always")
def _w4(a, an, b, bn, e, beta, use_v):
    """Nodal values at ``(e, e + 1)`` of a row and of the next row: ``u + beta v`` or just ``u``."""
    if use_v:
        return (a[e] + beta * b[e], a[e + 1] + beta * b[e + 1], an[e] + beta * bn[e], an[e + 1] + beta * bn[e + 1])
    return (a[e], a[e + 1], an[e], an[e + 1])


@njit(inline="always")
def _element_at(e, rows, beta, use_v, size, mat):
    """Nodal forces of one element (8 per component, order of :func:`ifwht8`).

    ``rows``: the 3 x 4 row views ``(U0, U0n, U1, U1n, V0, V0n, V1, V1n)`` of
    :func:`element_plane_forces` (each a 3-tuple of components); ``size``:
    ``(rx, ry, rz, Ax, Ay, Az)`` of this element; ``mat``: ``(lam, mu, c1, c2, muf)``
    (see :func:`brick_generalized_forces`).
    """
    u0, u0n, u1, u1n, v0, v0n, v1, v1n = rows
    rx, ry, rz, Ax, Ay, Az = size
    lam, mu, c1, c2, muf = mat
    xa = _w4(u0[0], u0n[0], v0[0], v0n[0], e, beta, use_v)
    xb = _w4(u1[0], u1n[0], v1[0], v1n[0], e, beta, use_v)
    ya = _w4(u0[1], u0n[1], v0[1], v0n[1], e, beta, use_v)
    yb = _w4(u1[1], u1n[1], v1[1], v1n[1], e, beta, use_v)
    za = _w4(u0[2], u0n[2], v0[2], v0n[2], e, beta, use_v)
    zb = _w4(u1[2], u1n[2], v1[2], v1n[2], e, beta, use_v)
    Wa = _fwht_nb(xa[0], xa[1], xa[2], xa[3], xb[0], xb[1], xb[2], xb[3])
    Wb = _fwht_nb(ya[0], ya[1], ya[2], ya[3], yb[0], yb[1], yb[2], yb[3])
    Wc = _fwht_nb(za[0], za[1], za[2], za[3], zb[0], zb[1], zb[2], zb[3])
    Fa, Fb, Fc = _gforces_nb(Wa, Wb, Wc, rx, ry, rz, Ax, Ay, Az, lam, mu, c1, c2, muf)
    return _ifwht_nb(Fa), _ifwht_nb(Fb), _ifwht_nb(Fc)


# ---------------------------------------------------------------------------
# element pass over one slab
# ---------------------------------------------------------------------------
@njit(cache=True, fastmath=_FM)
def element_plane_forces(u, v, k, e0, e1, beta, plane, slabs, out):
    """Internal forces of ``K (u + beta v)`` of the elements ``e0 <= e < e1`` of slab ``k`` [N].

    Parameters
    ----------
    u, v : ndarray (3, nnz, nny, nnx)
        Displacement [m] and velocity [m/s] (``v`` is read only if ``beta != 0``;
        float64, or float32 for a single-precision branch field).
    k : int
        Element slab (between node planes ``k`` and ``k + 1``).
    e0, e1 : int
        Range of flat plane positions ``e = j nnx + i`` to compute; ``e0`` must
        start a row (``e0 % nnx == 0``) and ``e1 <= ny nnx - 1``.
    beta : float
        Stiffness-proportional Rayleigh coefficient of the slab [s].
    plane : tuple ``(ex_r, ex_h, ey_r, ey_h)`` of ndarray (nny * nnx,)
        The plane-position size factors (module docstring, *Argument groups*):
        ``1/(4 dx_i)`` [1/m], ``dx_i`` [m], ``1/(4 dy_j)``, ``dy_j``; all zero
        in the dummy column ``i = nx``, which makes the dummy element's forces
        exactly zero.
    slabs : tuple ``(rz, hz, lam, mu, c1, c2, muf)`` of ndarray (nz,)
        The slab constants; entry ``k`` is used (see :func:`brick_generalized_forces`).
    out : tuple ``(bx, by, bz, bux, buy, buz, tx, ty, tz, tux, tuy, tuz)`` of ndarray (nny * nnx,)
        Outputs (x, y, z components), overwritten (not accumulated): the
        forces on the bottom node plane from the element row below (``b*`` at
        position ``e``, i.e. node row ``j``) and above (``bu*`` at ``e + nnx``,
        node row ``j + 1``), the same for the top plane (``t*``, ``tu*``). The
        force on bottom-plane node ``p`` is ``b[p] + bu[p]``; ``b``/``t`` row
        ``ny`` and ``bu``/``tu`` row 0 are never written (keep them zero). The
        value written at ``e1`` (``e1 + nnx``) is the right-node force of
        element ``e1 - 1``: zero unless ``e1`` ends the plane. The outputs are
        twelve separate arrays on purpose (a tuple of them, unpacked here; numba
        passes a tuple's members as separate arguments): LLVM then treats them as
        distinct objects and vectorises with runtime alias checks (rows of one
        2-D array defeat its dependence analysis).
    """
    ex_r, ex_h, ey_r, ey_h = plane
    rz = slabs[0][k]
    hz = slabs[1][k]
    mat = (slabs[2][k], slabs[3][k], slabs[4][k], slabs[5][k], slabs[6][k])
    bx, by, bz, bux, buy, buz, tx, ty, tz, tux, tuy, tuz = out
    nnx = u.shape[3]
    n = e1 - e0
    # All arrays are viewed from e0 (row j + 1 from e0 + nnx), so every index
    # below is i or i + 1 with i >= 0: numba's negative-index wrap-around then
    # folds away and the accesses stay affine (vectorisable).
    f0 = e0 + nnx
    pu0x = u[0, k].ravel()
    pu0y = u[1, k].ravel()
    pu0z = u[2, k].ravel()
    pu1x = u[0, k + 1].ravel()
    pu1y = u[1, k + 1].ravel()
    pu1z = u[2, k + 1].ravel()
    # views of v are made either way (the beta = 0 loop below never reads them); v may be stored in
    # single precision (the fused branch field)
    pv0x = v[0, k].ravel()
    pv0y = v[1, k].ravel()
    pv0z = v[2, k].ravel()
    pv1x = v[0, k + 1].ravel()
    pv1y = v[1, k + 1].ravel()
    pv1z = v[2, k + 1].ravel()
    u0x = pu0x[e0:]
    u0y = pu0y[e0:]
    u0z = pu0z[e0:]
    u1x = pu1x[e0:]
    u1y = pu1y[e0:]
    u1z = pu1z[e0:]
    v0x = pv0x[e0:]
    v0y = pv0y[e0:]
    v0z = pv0z[e0:]
    v1x = pv1x[e0:]
    v1y = pv1y[e0:]
    v1z = pv1z[e0:]
    u0xn = pu0x[f0:]
    u0yn = pu0y[f0:]
    u0zn = pu0z[f0:]
    u1xn = pu1x[f0:]
    u1yn = pu1y[f0:]
    u1zn = pu1z[f0:]
    v0xn = pv0x[f0:]
    v0yn = pv0y[f0:]
    v0zn = pv0z[f0:]
    v1xn = pv1x[f0:]
    v1yn = pv1y[f0:]
    v1zn = pv1z[f0:]
    exr = ex_r[e0:]
    exh = ex_h[e0:]
    eyr = ey_r[e0:]
    eyh = ey_h[e0:]
    obx = bx[e0:]
    oby = by[e0:]
    obz = bz[e0:]
    otx = tx[e0:]
    oty = ty[e0:]
    otz = tz[e0:]
    obux = bux[f0:]
    obuy = buy[f0:]
    obuz = buz[f0:]
    otux = tux[f0:]
    otuy = tuy[f0:]
    otuz = tuz[f0:]
    hz4 = 0.25 * hz
    U0 = (u0x, u0y, u0z)
    U0n = (u0xn, u0yn, u0zn)
    U1 = (u1x, u1y, u1z)
    U1n = (u1xn, u1yn, u1zn)
    V0 = (v0x, v0y, v0z)
    V0n = (v0xn, v0yn, v0zn)
    V1 = (v1x, v1y, v1z)
    V1n = (v1xn, v1yn, v1zn)
    rows = (U0, U0n, U1, U1n, V0, V0n, V1, V1n)
    # x-neighbour carries (first-order recurrences): right-node forces of element e - 1
    # (zero at e0: the element before a row start is a dummy)
    pbx = 0.0
    pby = 0.0
    pbz = 0.0
    pbux = 0.0
    pbuy = 0.0
    pbuz = 0.0
    ptx = 0.0
    pty = 0.0
    ptz = 0.0
    ptux = 0.0
    ptuy = 0.0
    ptuz = 0.0
    # two copies of the loop: with beta = 0 the velocity is not read at all (15 % faster)
    if beta != 0.0:
        for e in range(n):
            rx = exr[e]
            hx = exh[e]
            ry = eyr[e]
            hy = eyh[e]
            fa, fb, fc = _element_at(e, rows, beta, True, (rx, ry, rz, hy * hz4, hx * hz4, 0.25 * hx * hy), mat)
            obx[e] = fa[0] + pbx
            pbx = fa[1]
            obux[e] = fa[2] + pbux
            pbux = fa[3]
            otx[e] = fa[4] + ptx
            ptx = fa[5]
            otux[e] = fa[6] + ptux
            ptux = fa[7]
            oby[e] = fb[0] + pby
            pby = fb[1]
            obuy[e] = fb[2] + pbuy
            pbuy = fb[3]
            oty[e] = fb[4] + pty
            pty = fb[5]
            otuy[e] = fb[6] + ptuy
            ptuy = fb[7]
            obz[e] = fc[0] + pbz
            pbz = fc[1]
            obuz[e] = fc[2] + pbuz
            pbuz = fc[3]
            otz[e] = fc[4] + ptz
            ptz = fc[5]
            otuz[e] = fc[6] + ptuz
            ptuz = fc[7]
    else:
        for e in range(n):
            rx = exr[e]
            hx = exh[e]
            ry = eyr[e]
            hy = eyh[e]
            fa, fb, fc = _element_at(e, rows, beta, False, (rx, ry, rz, hy * hz4, hx * hz4, 0.25 * hx * hy), mat)
            obx[e] = fa[0] + pbx
            pbx = fa[1]
            obux[e] = fa[2] + pbux
            pbux = fa[3]
            otx[e] = fa[4] + ptx
            ptx = fa[5]
            otux[e] = fa[6] + ptux
            ptux = fa[7]
            oby[e] = fb[0] + pby
            pby = fb[1]
            obuy[e] = fb[2] + pbuy
            pbuy = fb[3]
            oty[e] = fb[4] + pty
            pty = fb[5]
            otuy[e] = fb[6] + ptuy
            ptuy = fb[7]
            obz[e] = fc[0] + pbz
            pbz = fc[1]
            obuz[e] = fc[2] + pbuz
            pbuz = fc[3]
            otz[e] = fc[4] + ptz
            ptz = fc[5]
            otuz[e] = fc[6] + ptuz
            ptuz = fc[7]

    obx[n] = pbx
    oby[n] = pby
    obz[n] = pbz
    obux[n] = pbux
    obuy[n] = pbuy
    obuz[n] = pbuz
    otx[n] = ptx
    oty[n] = pty
    otz[n] = ptz
    otux[n] = ptux
    otuy[n] = ptuy
    otuz[n] = ptuz


@njit(cache=True, parallel=True, fastmath=_FM)
def internal_forces(u, v, beta, ex_r, ex_h, ey_r, ey_h, rz, hz, lam, mu, c1, c2, muf, out):
    """``out = K (u + beta v)`` [N] on the whole mesh (``beta`` per slab, [s]).

    Parallel over even slabs, then odd slabs (race-free, deterministic order).
    Arguments as :func:`element_plane_forces`, with the slab constants as
    arrays ``(nz,)``; ``out`` has the shape of ``u``.
    """
    nz = rz.size
    npl = u.shape[2] * u.shape[3]
    ne = npl - u.shape[3] - 1
    plane = (ex_r, ex_h, ey_r, ey_h)
    slabs = (rz, hz, lam, mu, c1, c2, muf)
    out[...] = 0.0
    for parity in range(2):
        nsl = (nz - parity + 1) // 2
        for s in prange(nsl):
            k = parity + 2 * s
            buf = np.zeros((4, 3, npl))
            element_plane_forces(u, v, k, 0, ne, beta[k], plane, slabs,
                                 (buf[0, 0], buf[0, 1], buf[0, 2], buf[1, 0], buf[1, 1], buf[1, 2],
                                  buf[2, 0], buf[2, 1], buf[2, 2], buf[3, 0], buf[3, 1], buf[3, 2]))
            for c in range(3):
                ob = out[c, k].ravel()
                ot = out[c, k + 1].ravel()
                b0 = buf[0, c]
                b1 = buf[1, c]
                b2 = buf[2, c]
                b3 = buf[3, c]
                for p in range(npl):
                    ob[p] += b0[p] + b1[p]
                    ot[p] += b2[p] + b3[p]


# ---------------------------------------------------------------------------
# central-difference update of node rows of one plane
# ---------------------------------------------------------------------------
@njit(inline="always")
def _plane_inputs(u, kp, upd, loads):
    """``(mz, cz, dt, fz, fc, has_fc, f0)`` of node plane ``kp`` from the groups ``upd`` and ``loads``
    (:func:`plane_update`): its factors ``Mz``, ``Cz``, the step, its external nodal forces ``fz``
    (3, nny * nnx) (the surface forces on the top plane, else zeros), the constant forces and the
    zero row ``f0`` that stands in for them when ``has_fc`` is False."""
    fzs, fc, has_fc, zero_plane = loads
    fz = fzs if kp == u.shape[1] - 1 else zero_plane
    return upd[2][kp], upd[3][kp], upd[4], fz, fc, has_fc, zero_plane[0]


@njit(cache=True, fastmath=_FM_RED)
def plane_update(u, v, kp, p0, p1, upd, parts, loads, trib, energy):
    """Central-difference update of node plane ``kp`` at plane positions ``p0 <= p < p1``.

    ``v <- qa v + qb / (Lx Ly) (f_ext - f_int)``, ``u <- u + dt v``, where
    ``f_int = (t0 + t1) + (b0 + b1)`` and ``qa = (Mz - dt Cz/2)/(Mz + dt Cz/2)``,
    ``qb = dt/(Mz + dt Cz/2)`` hold the plane's lumped mass ``Mz`` and
    mass-proportional damping ``Cz = alpha rho`` integrated over the tributary
    height (the damping uses the mid-step velocity, so it is exact for the
    scheme and never limits the time step). Every node in the range is
    updated; x-face nodes are put right afterwards (:func:`xend_update`).

    Parameters
    ----------
    u, v : ndarray (3, nnz, nny, nnx)
        ``u_n -> u_{n+1}`` [m], ``v_{n-1/2} -> v_{n+1/2}`` [m/s], in place.
    kp : int
        Node plane.
    p0, p1 : int
        Range of plane positions ``j nnx + i``.
    upd : tuple ``(qa, qb, mz, cz, dt)``
        Plane update factors (entry ``kp`` used): ``qa`` [-], ``qb`` [s m^2/kg]
        (see above), ``Mz`` [kg/m^2] (not used here), ``Cz`` [kg/(m^2 s)] (for the
        alpha-damping energy), each ndarray (nnz,); the time step ``dt`` [s].
    parts : tuple ``(t0, t1, b0, b1)`` of ndarray (3, nny * nnx)
        Force parts from the slab below (its top-plane buffers) and above [N].
    loads : tuple ``(fzs, fc, has_fc, zero_plane)``
        External loads: ``fzs`` (3, nny * nnx) the surface plane's nodal forces
        [N] (components x, y, z; the other planes get ``zero_plane``), ``fc``
        (3, nnz, nny, nnx) constant nodal forces [N], used if ``has_fc``, and
        ``zero_plane`` (3, nny * nnx) zeros (the stand-in for absent parts).
    trib : tuple ``(inv_mxy, mxy, emxy, emask)`` of ndarray (nny * nnx,)
        Tributary areas: ``1/(Lx Ly)`` [1/m^2], ``Lx Ly`` [m^2], ``emask Lx Ly``
        [m^2]; ``emask`` is 0 on face nodes (their energies come from
        :func:`xend_update`), else 1.
    energy : tuple ``(track, eacc)``
        Accumulate energies into ``eacc[kp]`` (``eacc`` (nnz, 4)) when ``track``:
        ``[W_int, W_ext, D_alpha, 0]`` [J].
    """
    qa = upd[0][kp]
    qb = upd[1][kp]
    _mz, cz, dt, fz, fc, has_fc, fzero = _plane_inputs(u, kp, upd, loads)
    t0, t1, b0, b1 = parts
    inv_mxy, _mxy, emxy, emask = trib
    track, eacc = energy
    n = p1 - p0
    im = inv_mxy[p0:]
    ew = emask[p0:]
    em = emxy[p0:]
    wint = 0.0
    wext = 0.0
    dal = 0.0
    for c in range(3):
        uc = u[c, kp].ravel()[p0:]
        vc = v[c, kp].ravel()[p0:]
        ta = t0[c, p0:]
        tb = t1[c, p0:]
        ba = b0[c, p0:]
        bb = b1[c, p0:]
        fe_c = fz[c, p0:]
        if has_fc:
            fcc = fc[c, kp].ravel()[p0:]
        else:
            fcc = fzero[p0:]
        if track:
            for p in range(n):
                fi = (ta[p] + tb[p]) + (ba[p] + bb[p])
                fe = fe_c[p] + fcc[p]
                vo = vc[p]
                vn = qa * vo + (qb * im[p]) * (fe - fi)
                vc[p] = vn
                uc[p] = uc[p] + dt * vn
                vm = 0.5 * (vo + vn)
                wint += ew[p] * (vm * fi)
                wext += ew[p] * (vm * fe)
                dal += em[p] * (vm * vm)
        else:
            for p in range(n):
                fi = (ta[p] + tb[p]) + (ba[p] + bb[p])
                fe = fe_c[p] + fcc[p]
                vn = qa * vc[p] + (qb * im[p]) * (fe - fi)
                vc[p] = vn
                uc[p] = uc[p] + dt * vn
    if track:
        eacc[kp, 0] += dt * wint
        eacc[kp, 1] += dt * wext
        eacc[kp, 2] += dt * cz * dal


@njit(cache=True, fastmath=_FM_RED)
def coef_update(u, v, kp, p0, n, coef, upd, parts, loads, trib, energy):
    """Boundary update of ``n`` consecutive nodes of plane ``kp`` from position ``p0`` (vectorised).

    Per node and component: ``f = f_ext + f_b - f_int - k_s (u - u_ref)``,
    ``v_new = free ((m - h) v + dt f)/(m + h)`` with ``h = dt/2 (c_alpha + c_d)``
    (viscous dashpot ``c_d`` and mass damping at the mid-step velocity),
    ``u_new = u + dt v_new``; ``free = 0`` fixes the component.

    Parameters
    ----------
    coef : ndarray (5, 3, n)
        Per component and node: ``free`` [-], dashpot ``c_d`` [N s/m], spring
        ``k_s`` [N/m], constant boundary force ``f_b`` [N], spring anchor
        ``u_ref`` [m].
    upd : tuple ``(qa, qb, mz, cz, dt)``
        As :func:`plane_update`; here ``mz[kp]``, ``cz[kp]`` (the tributary mass and
        alpha-damping factors of the plane [kg/m^2], [kg/(m^2 s)]) and ``dt``.

    Other arguments as :func:`plane_update`. Energies go to ``eacc[kp]``:
    ``W_int`` (elastic + spring + beta part), ``W_ext`` (applied + boundary
    forces), ``D_alpha``, absorbed ``A``.
    """
    mz, cz, dt, fz, fc, has_fc, fzero = _plane_inputs(u, kp, upd, loads)
    t0, t1, b0, b1 = parts
    mxy = trib[1]
    track, eacc = energy
    mx = mxy[p0:]
    wint = 0.0
    wext = 0.0
    dal = 0.0
    dab = 0.0
    for c in range(3):
        uc = u[c, kp].ravel()[p0:]
        vc = v[c, kp].ravel()[p0:]
        ta = t0[c, p0:]
        tb = t1[c, p0:]
        ba = b0[c, p0:]
        bb = b1[c, p0:]
        fe_c = fz[c, p0:]
        if has_fc:
            fcc = fc[c, kp].ravel()[p0:]
        else:
            fcc = fzero[p0:]
        fr = coef[0, c]
        cd = coef[1, c]
        ks = coef[2, c]
        fb = coef[3, c]
        ur = coef[4, c]
        for p in range(n):
            fi = (ta[p] + tb[p]) + (ba[p] + bb[p])
            fe = fe_c[p] + fcc[p]
            m = mx[p] * mz
            ca = mx[p] * cz
            uo = uc[p]
            vo = vc[p]
            fs = ks[p] * (uo - ur[p])
            h = 0.5 * dt * (ca + cd[p])
            vn = fr[p] * (((m - h) * vo + dt * ((fe + fb[p]) - (fi + fs))) / (m + h))
            uc[p] = uo + dt * vn
            vc[p] = vn
            if track:
                vm = 0.5 * (vo + vn)
                wint += vm * (fi + fs)
                wext += vm * (fe + fb[p])
                dal += ca * (vm * vm)
                dab += cd[p] * (vm * vm)
    if track:
        eacc[kp, 0] += dt * wint
        eacc[kp, 1] += dt * wext
        eacc[kp, 2] += dt * dal
        eacc[kp, 3] += dt * dab


@njit(cache=True, fastmath=_FM)
def xend_update(u, v, kp, ja, jb, coef, upd, parts, loads, trib, energy, scratch):
    """The two x-face nodes (``i = 0, nnx - 1``) of node rows ``ja <= j < jb`` of plane ``kp`` (scalar).

    Same formula and argument groups as :func:`coef_update`; ``coef`` is
    ``(nny, 2, 5, 3)``. Results go to ``scratch[j, side]`` (``u`` then ``v``;
    ``scratch`` (nny, 2, 6)) because :func:`plane_update` overwrites these nodes
    afterwards; see :func:`apply_xend_scratch`.
    """
    mz, cz, dt, fz, fc, has_fc, _f0 = _plane_inputs(u, kp, upd, loads)
    t0, t1, b0, b1 = parts
    mxy = trib[1]
    track, eacc = energy
    nnx = u.shape[3]
    wint = 0.0
    wext = 0.0
    dal = 0.0
    dab = 0.0
    for j in range(ja, jb):
        for sd in range(2):
            i = 0 if sd == 0 else nnx - 1
            p = j * nnx + i
            m = mxy[p] * mz
            ca = mxy[p] * cz
            for c in range(3):
                fi = (t0[c, p] + t1[c, p]) + (b0[c, p] + b1[c, p])
                fe = fz[c, p]
                if has_fc:
                    fe += fc[c, kp, j, i]
                cd = coef[j, sd, 1, c]
                fb = coef[j, sd, 3, c]
                uo = u[c, kp, j, i]
                vo = v[c, kp, j, i]
                fs = coef[j, sd, 2, c] * (uo - coef[j, sd, 4, c])
                h = 0.5 * dt * (ca + cd)
                vn = coef[j, sd, 0, c] * (((m - h) * vo + dt * ((fe + fb) - (fi + fs))) / (m + h))
                scratch[j, sd, c] = uo + dt * vn
                scratch[j, sd, 3 + c] = vn
                if track:
                    vm = 0.5 * (vo + vn)
                    wint += vm * (fi + fs)
                    wext += vm * (fe + fb)
                    dal += ca * (vm * vm)
                    dab += cd * (vm * vm)
    if track:
        eacc[kp, 0] += dt * wint
        eacc[kp, 1] += dt * wext
        eacc[kp, 2] += dt * dal
        eacc[kp, 3] += dt * dab


@njit(cache=True)
def apply_xend_scratch(u, v, kp, ja, jb, scratch):
    """Write the x-face node results of :func:`xend_update` into ``u``, ``v``."""
    nnx = u.shape[3]
    for j in range(ja, jb):
        for sd in range(2):
            i = 0 if sd == 0 else nnx - 1
            for c in range(3):
                u[c, kp, j, i] = scratch[j, sd, c]
                v[c, kp, j, i] = scratch[j, sd, 3 + c]


@njit(cache=True, fastmath=_FM)
def history_rows(v, kp, p0, p1, hq, ha, hb, hg, hka, hbeta, hc, w):
    """Maxwell-branch histories of node plane ``kp`` at plane positions ``p0 <= p < p1`` (fused form).

    Run right after the plane's central-difference update, with the new
    velocity ``v_{n+1/2}`` still in cache::

        q_j <- a_j q_j + (b_j dt) v_{n+1/2}          (u_{n+1} - u_n = dt v_{n+1/2})
        w   <- hbeta v_{n+1/2} + hc sum_j gamma_j q_j

    (:mod:`pavement.viscoelastic`; ``w`` is the field the element pass reads in
    the viscoelastic slabs at the next step). The histories may be stored in
    single precision; the arithmetic is double.

    Parameters
    ----------
    v : ndarray (3, nnz, nny, nnx)
        Mid-step velocity [m/s], already updated on these nodes.
    kp : int
        Node plane, ``hka <= kp < hka + hq.shape[2]``.
    p0, p1 : int
        Range of plane positions ``j nnx + i``.
    hq : ndarray (m, 3, npr, nny, nnx), float64 or float32
        Histories ``q_j`` [m] of the planes ``hka .. hka + npr - 1``, updated in place.
    ha, hb : ndarray (m,)
        ``exp(-dt/tau_j)`` and ``tau_j (1 - exp(-dt/tau_j))`` [s] (``b_j dt``).
    hg : ndarray (m,)
        Weights ``gamma_j`` of the combined history ``H = sum_j gamma_j q_j``.
    hka : int
        First node plane of the histories.
    hbeta, hc : float
        Coefficients of ``w`` [s], [-].
    w : ndarray (3, nnz, nny, nnx)
        Output field, overwritten on these nodes.
    """
    m = hq.shape[0]
    n = p1 - p0
    kr = kp - hka
    for c in range(3):
        vc = v[c, kp].ravel()[p0:]
        wc = w[c, kp].ravel()[p0:]
        if m == 3:  # the default of band damping: one vectorised pass, q read back as stored
            q0 = hq[0, c, kr].ravel()[p0:]
            q1 = hq[1, c, kr].ravel()[p0:]
            q2 = hq[2, c, kr].ravel()[p0:]
            a0, a1, a2 = ha[0], ha[1], ha[2]
            b0, b1, b2 = hb[0], hb[1], hb[2]
            g0, g1, g2 = hg[0], hg[1], hg[2]
            for p in range(n):
                vp = vc[p]
                q0[p] = a0 * q0[p] + b0 * vp
                q1[p] = a1 * q1[p] + b1 * vp
                q2[p] = a2 * q2[p] + b2 * vp
                wc[p] = hbeta * vp + hc * ((g0 * q0[p] + g1 * q1[p]) + g2 * q2[p])
            continue
        for j in range(m):
            qc = hq[j, c, kr].ravel()[p0:]
            aj = ha[j]
            bj = hb[j]
            gj = hg[j]
            # q is read back after the store: w sums the values as stored (single or double)
            if j == 0:
                for p in range(n):
                    qc[p] = aj * qc[p] + bj * vc[p]
                    wc[p] = gj * qc[p]
            else:
                for p in range(n):
                    qc[p] = aj * qc[p] + bj * vc[p]
                    wc[p] += gj * qc[p]
        for p in range(n):
            wc[p] = hbeta * vc[p] + hc * wc[p]


@njit(cache=True)
def _finish_rows(u, v, kp, ja, jb, parts, upd, loads, trib, bc, energy, scratch, hist):
    """Update node rows ``ja <= j < jb`` of plane ``kp`` once their four force parts ``parts`` are complete.

    ``parts``, ``upd``, ``loads``, ``trib``, ``energy`` as :func:`plane_update`;
    ``bc = (bot_coef, yrow_coef, xend_coef)`` the boundary coefficients
    (:func:`explicit_steps`); ``scratch`` (nny, 2, 6) this block's x-face buffer.
    ``hist``: the fused branch histories ``(has, hq, ha, hb, hg, hka, hbeta, hc, w)``
    (see :func:`history_rows`), advanced on these rows afterwards when ``has``.
    """
    nnx = u.shape[3]
    nny = u.shape[2]
    bot_coef, yrow_coef, xend_coef = bc
    has_h, hq, ha, hb, hg, hka, hbeta, hc, hw = hist
    if has_h and hka <= kp < hka + hq.shape[2]:
        p0h = ja * nnx
        p1h = jb * nnx
    else:
        p0h = 0
        p1h = 0
    if kp == 0:  # the bottom plane: every node is a boundary node
        p0 = ja * nnx
        coef_update(u, v, 0, p0, (jb - ja) * nnx, bot_coef[:, :, p0:], upd, parts, loads, trib, energy)
        if p1h > p0h:
            history_rows(v, kp, p0h, p1h, hq, ha, hb, hg, hka, hbeta, hc, hw)
        return
    if ja == 0:  # y-face row j = 0
        coef_update(u, v, kp, 0, nnx, yrow_coef[kp, 0], upd, parts, loads, trib, energy)
        ja = 1
    if jb == nny:  # y-face row j = nny - 1
        coef_update(u, v, kp, (nny - 1) * nnx, nnx, yrow_coef[kp, 1], upd, parts, loads, trib, energy)
        jb = nny - 1
    if ja < jb:
        xc = xend_coef[kp]
        xend_update(u, v, kp, ja, jb, xc, upd, parts, loads, trib, energy, scratch)
        plane_update(u, v, kp, ja * nnx, jb * nnx, upd, parts, loads, trib, energy)
        apply_xend_scratch(u, v, kp, ja, jb, scratch)
    if p1h > p0h:
        history_rows(v, kp, p0h, p1h, hq, ha, hb, hg, hka, hbeta, hc, hw)


@njit(cache=True)
def _finish_plane(u, v, kp, chunk_rows, parts, upd, loads, trib, bc, energy, scratch, hist):
    """Update a whole plane, in the same row chunks as the fused pass (identical arithmetic and sums)."""
    ny = u.shape[2] - 1
    for ja in range(0, ny, chunk_rows):
        jb = ja + chunk_rows
        if jb >= ny:
            jb = ny + 1
        _finish_rows(u, v, kp, ja, jb, parts, upd, loads, trib, bc, energy, scratch, hist)


@njit(cache=True, parallel=True)
def explicit_steps(nsteps, u, v, kdamp, plane, slabs, upd, loads, trib, bc, kblock, work, energy, hist):
    """``nsteps`` fused central-difference steps (internal forces + update + boundaries + damping).

    Each thread block runs through its slabs; a slab is done in chunks of
    ``chunk_rows`` element rows, and the node rows of the bottom plane that a
    chunk completes are updated right away, while their data are in cache.
    The argument groups are described in the module docstring (*Argument groups*).

    Parameters
    ----------
    nsteps : int
    u, v : ndarray (3, nnz, nny, nnx)
        ``u_n`` [m] and ``v_{n-1/2}`` [m/s], advanced in place.
    kdamp : tuple ``(beta, use_w, w)``
        The stiffness-proportional term of the element pass, ``K_k (u + beta[k] x)``:
        ``beta`` ndarray (nz,) [s]; ``x = w`` in the slabs with ``use_w[k]``
        (ndarray of bool (nz,)), else ``x = v``. ``w`` (3, nnz, nny, nnx),
        float64 or float32, is the second field of the viscoelastic slabs
        (:mod:`pavement.viscoelastic`: the Rayleigh and branch terms, ``beta[k]``
        their slab factor); pass ``v`` when unused.
    plane : tuple ``(ex_r, ex_h, ey_r, ey_h)`` of ndarray (nny * nnx,)
        Plane-position size factors (see :func:`element_plane_forces`).
    slabs : tuple ``(rz, hz, lam, mu, c1, c2, muf)`` of ndarray (nz,)
        Slab constants (see :func:`element_plane_forces`).
    upd : tuple ``(qa, qb, mz, cz, dt)``
        Plane update factors (nnz,) and the time step [s] (see :func:`plane_update`).
    loads : tuple ``(fzs, fc, has_fc, zero_plane)``
        Surface nodal forces (3, nny * nnx) [N] (components x, y, z: the
        tangential rows cost nothing extra, the other planes read zeros there),
        optional constant nodal forces (3, nnz, nny, nnx) [N] and zeros (3, nny * nnx)
        (see :func:`plane_update`).
    trib : tuple ``(inv_mxy, mxy, emxy, emask)`` of ndarray (nny * nnx,)
        Tributary-area factors [1/m^2], [m^2] and the interior mask (see :func:`plane_update`).
    bc : tuple ``(bot_coef, yrow_coef, xend_coef)``
        Boundary coefficients (see :func:`coef_update`) of the bottom plane
        (5, 3, nny*nnx), of the y-face rows (nnz, 2, 5, 3, nnx) and of the
        x-face nodes (nnz, nny, 2, 5, 3).
    kblock : ndarray of int (nblocks + 1,)
        Slab ranges of the thread blocks.
    work : tuple ``(chunk_rows, bufs, scratch)``
        Element rows per chunk (int); per-block force parts ``bufs`` (nblocks, 8, 3, nny * nnx):
        bottom pair, interface bottom pair, two top pairs; per-block x-face buffers
        ``scratch`` (nblocks, nny, 2, 6).
    energy : tuple ``(track, eacc)``
        Accumulate energy increments into ``eacc`` (nnz, 4) when ``track``.
    hist : tuple ``(has, hq, ha, hb, hg, hka, hbeta, hc, w)``
        Fused branch histories, advanced node row by node row right after
        the central-difference update (:func:`history_rows`); they also
        write ``w``. ``has = False`` (and small dummies) when unused.
    """
    beta, use_w, w = kdamp
    chunk_rows, bufs, scratch = work
    zero_plane = loads[3]
    nz = slabs[0].size
    nnx = u.shape[3]
    ny = u.shape[2] - 1
    npl = plane[0].size
    ne = npl - nnx - 1
    nb = kblock.size - 1
    for _step in range(nsteps):
        for b in prange(nb):
            k0 = kblock[b]
            k1 = kblock[b + 1]
            bb = bufs[b]
            sc = scratch[b]
            for k in range(k0, k1):
                s = (k - k0) & 1  # top-pair slot written by slab k
                sp = 1 - s
                interface = k == k0 and k0 > 0  # plane k is finished after the parallel region
                if interface:
                    o0 = bb[2]
                    o1 = bb[3]
                else:
                    o0 = bb[0]
                    o1 = bb[1]
                o2 = bb[4 + 2 * s]
                o3 = bb[5 + 2 * s]
                if k == 0:
                    tlo = zero_plane
                    tlu = zero_plane
                else:
                    tlo = bb[4 + 2 * sp]
                    tlu = bb[5 + 2 * sp]
                out = (o0[0], o0[1], o0[2], o1[0], o1[1], o1[2], o2[0], o2[1], o2[2], o3[0], o3[1], o3[2])
                for ja in range(0, ny, chunk_rows):
                    jb = ja + chunk_rows
                    if jb >= ny:
                        jb = ny + 1  # the last chunk also completes node row ny
                    e0 = ja * nnx
                    e1 = min(jb * nnx, ne)
                    if use_w[k]:  # two calls: w may be stored in single precision
                        element_plane_forces(u, w, k, e0, e1, beta[k], plane, slabs, out)
                    else:
                        element_plane_forces(u, v, k, e0, e1, beta[k], plane, slabs, out)
                    if not interface:
                        _finish_rows(u, v, k, ja, jb, (tlo, tlu, o0, o1), upd, loads, trib, bc, energy, sc, hist)
            if k1 == nz:
                s = (k1 - 1 - k0) & 1
                _finish_plane(u, v, nz, chunk_rows, (bb[4 + 2 * s], bb[5 + 2 * s], zero_plane, zero_plane), upd,
                              loads, trib, bc, energy, sc, hist)
        # planes shared by two blocks
        for b in range(1, nb):
            k = kblock[b]
            kb0 = kblock[b - 1]
            s = (k - 1 - kb0) & 1
            lo = bufs[b - 1]
            hi = bufs[b]
            _finish_plane(u, v, k, chunk_rows, (lo[4 + 2 * s], lo[5 + 2 * s], hi[2], hi[3]), upd, loads, trib, bc,
                          energy, scratch[b], hist)
    return nsteps


@njit(cache=True)
def interface_planes(u, v, phase, ratio, iplane, iu0, iu1, dtf):
    """Set each rate interface's coarse-side plane to its value at fine step ``phase`` of the cycle.

    Group ``g`` (coarsest first) steps every ``ratio[g]`` fine steps; the top
    node plane ``iplane[g]`` of group ``g`` is read, not updated, by group
    ``g + 1`` above. Between its own steps it moves linearly in time
    (Belytschko-Yen-Mullen): ``u0 + off dtf v`` with ``off = phase mod
    ratio[g]``, ``u0 = iu0[g]`` its displacement at the start of the group's
    step and ``v`` its mid-step velocity; at ``off = 0`` it is the group's own
    ``u_{n+1}`` (``iu1[g]``, exactly).

    Parameters
    ----------
    u, v : ndarray (3, nnz, nny, nnx)
        Displacement [m] (interface planes overwritten) and velocity [m/s].
    phase : int
        Fine steps since the start of the coarsest group's step.
    ratio : ndarray of int (G,)
        Step ratios of the groups to the fine step, coarsest first.
    iplane : ndarray of int (G - 1,)
    iu0, iu1 : ndarray (G - 1, 3, nny, nnx)
        Interface plane displacement at the start and the end of the coarse group's step [m].
    dtf : float
        Fine time step [s].
    """
    nny = u.shape[2]
    nnx = u.shape[3]
    for g in range(iplane.size):
        c = iplane[g]
        off = phase % ratio[g]
        s = off * dtf
        for d in range(3):
            for j in range(nny):
                for i in range(nnx):
                    if off == 0:
                        u[d, c, j, i] = iu1[g, d, j, i]
                    else:
                        u[d, c, j, i] = iu0[g, d, j, i] + s * v[d, c, j, i]


@njit(cache=True)
def _plane_to(u, c, dst):
    """``dst[:] = u[:, c]`` (one node plane, (3, nny, nnx))."""
    for d in range(3):
        for j in range(u.shape[2]):
            for i in range(u.shape[3]):
                dst[d, j, i] = u[d, c, j, i]


@njit(cache=True)
def _plane_from(u, c, src):
    """``u[:, c] = src`` (one node plane, (3, nny, nnx))."""
    for d in range(3):
        for j in range(u.shape[2]):
            for i in range(u.shape[3]):
                u[d, c, j, i] = src[d, j, i]


@njit(cache=True)
def subcycled_steps(nsteps, phase, rates, u, v, kdamp, plane, slabs, upd, loads, trib, bc, work, energy, hist):
    """``nsteps`` fine steps of multi-time-step (subcycled) central differences; returns the new phase.

    The element slabs form ``G`` groups of contiguous slab ranges, coarsest
    (bottom) first; group ``g`` advances its node planes with step
    ``ratio[g] dtf`` (integer ratios, each a multiple of the next). Nodal
    partition (Belytschko, Yen & Mullen 1979): every node plane belongs to one
    group; a group computes every element slab touching its planes, so the
    slab below its lowest plane (the interface slab) is computed by both
    groups. A coarse group steps first, from a state where all groups are
    synchronised; the finer group above then takes its substeps with the
    coarse interface plane moving linearly in time between the coarse
    group's ``u_n`` and ``u_{n+1}`` (:func:`interface_planes`). The whole
    cycle runs here (no Python per substep); each group step is one
    :func:`explicit_steps` step on the group's slab range with its own
    update factors and branch-history coefficients, so damping, boundaries,
    energy increments and thread-count independence are those of the
    single-rate step.

    Parameters
    ----------
    nsteps : int
        Fine steps to take.
    phase : int
        Fine steps already taken in the current cycle (``0 <= phase < ratio[0]``).
    rates : tuple ``(ratio, kbf, kbo, iplane, iu0, iu1, qa_all, qb_all, ha_all, hb_all)``
        The rate groups: ``ratio`` ndarray of int (G,); ``kbf``, ``kbo`` the
        thread-block slab boundaries of all groups, concatenated (group ``g``'s
        are ``kbf[kbo[g]:kbo[g + 1]]``, the ``kblock`` of :func:`explicit_steps`);
        ``iplane``, ``iu0``, ``iu1`` the rate interfaces (see :func:`interface_planes`);
        ``qa_all``, ``qb_all`` (G, nnz) the plane update factors of each group's
        step (see :func:`plane_update`); ``ha_all``, ``hb_all`` (G, m) its
        branch-history factors (see :func:`history_rows`).
    upd : tuple ``(qa, qb, mz, cz, dtf)``
        As :func:`explicit_steps`, with the fine time step ``dtf`` [s]; ``qa``,
        ``qb`` are replaced by each group's rows of ``qa_all``, ``qb_all``.
    others
        As :func:`explicit_steps` (``hist``: its ``ha``, ``hb`` are replaced per group).
    """
    ratio, kbf, kbo, iplane, iu0, iu1, qa_all, qb_all, ha_all, hb_all = rates
    _qa, _qb, mz, cz, dtf = upd
    G = ratio.size
    has_h, hq, ha0, hb0, hg, hka, hbeta, hc, hw = hist
    for _n in range(nsteps):
        for g in range(G):
            R = ratio[g]
            if phase % R != 0:
                continue
            top = g < G - 1
            if top:
                _plane_to(u, iplane[g], iu0[g])
            explicit_steps(1, u, v, kdamp, plane, slabs, (qa_all[g], qb_all[g], mz, cz, R * dtf), loads, trib, bc,
                           kbf[kbo[g]:kbo[g + 1]], work, energy,
                           (has_h, hq, ha_all[g], hb_all[g], hg, hka, hbeta, hc, hw))
            if top:
                _plane_to(u, iplane[g], iu1[g])
                _plane_from(u, iplane[g], iu0[g])
        phase += 1
        if phase == ratio[0]:
            phase = 0
        interface_planes(u, v, phase, ratio, iplane, iu0, iu1, dtf)
    return phase
