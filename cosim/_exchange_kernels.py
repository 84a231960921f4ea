"""Numba kernels of the per-step contact exchange of :class:`cosim.master.Coupling`.

One explicit step of the coupling does three kernel calls (arrays and scalars
only, results written into preallocated arrays):

1. :func:`patch_layout` - the predicted patch force, the patch geometry of every
   contact (:func:`patch_dimensions`, the rules of :class:`cosim.tyre.PatchModel`),
   which patches lie on the finite-element pavement, and their consistent surface
   weights (:func:`pavement.contact._weights_layout` / ``_weights_fill``, the same
   code as :func:`pavement.contact.patch_weights`).
2. :func:`sample_motion` - the pressure-weighted mean surface displacement under
   each patch and its second-order backward-difference rate (total derivative
   along the moving patch), advancing the two-level history.
3. :func:`forces_and_spread` - the tyre forces (penalty spring-dashpot that
   cannot pull, as :func:`cosim.tyre.tyre_force`) or the vehicle's, the force
   history, ``-F`` spread over the pavement surface, and the force handed to the
   vehicle (midpoint extrapolation or hold).

The arithmetic is that of the NumPy formulation in :mod:`cosim.master`
operation by operation (the tests compare both paths).
"""

from __future__ import annotations

import math

from numba import njit

from pavement.contact import _weights_fill, _weights_layout

__all__ = ["RULES", "patch_dimensions", "patch_layout", "sample_motion", "forces_and_spread", "exchange_linear"]

#: codes of :attr:`cosim.tyre.PatchModel.length_rule` (index in this tuple)
RULES = ("ratio", "width", "paper", "paper_sqrt")


@njit(cache=True)
def patch_dimensions(fz, pressure, tread, rule, aspect, shape_factor, paper_width, sqrt_ratio, length, width):
    """Patch length and width of contact forces ``fz`` (see :meth:`cosim.tyre.PatchModel.dimensions`).

    Parameters
    ----------
    fz, pressure, tread : ndarray (n,)
        Contact force [N] (negative counts as 0), inflation pressure [Pa], tread width [m].
    rule : int
        Index of the length rule in :data:`RULES`.
    aspect : float
        Length/width of rule ``"ratio"`` [-].
    shape_factor : float
        Area / (length * width): 1 (rectangle) or pi/4 (ellipse) [-].
    paper_width, sqrt_ratio : float
        Width of rule ``"paper"`` [m]; width/length of rule ``"paper_sqrt"`` [-].
    length, width : ndarray (n,)
        Output: extents along x and along y [m]; ``shape_factor * length * width = fz / pressure``.
    """
    for i in range(fz.size):
        f = fz[i]
        if f < 0.0:
            f = 0.0
        a = f / pressure[i] / shape_factor
        if rule == 0:
            w = math.sqrt(a / aspect)
            length[i] = aspect * w
            width[i] = w
        elif rule == 3:
            ln = math.sqrt(a / sqrt_ratio)
            length[i] = ln
            width[i] = sqrt_ratio * ln
        else:
            w = paper_width if rule == 2 else tread[i]
            length[i] = a / w
            width[i] = w


@njit(cache=True)
def patch_layout(xn, yn, xy, f_now, f_prev, predict, fe_lo, fe_hi, pressure, tread, rule, aspect, shape_factor,
                 paper_width, sqrt_ratio, shape, prof, bowl, ngauss, nsub_ell, nsub_bowl, clip, glx, glw,
                 f_size, geom, on_fe, idx, cpat, ipat, lay, w, coverage, scratch):
    """Patch geometry and surface weights of all contacts at one time level.

    Parameters
    ----------
    xn, yn : ndarray
        Surface node coordinates along x (nnx,) and y (nny,) [m].
    xy : ndarray (n, 2)
        Contact-point positions [m].
    f_now, f_prev : ndarray (n,)
        Contact forces at the last two exchanges [N].
    predict : int
        1: the patch force is the linear prediction ``max(2 f_now - f_prev, 0)``; 0: ``f_now``.
    fe_lo, fe_hi : float
        x-range of the finite-element pavement [m].
    pressure, tread : ndarray (n,)
        Inflation pressures [Pa] and tread widths [m].
    rule, aspect, shape_factor, paper_width, sqrt_ratio
        Patch size rule (see :func:`patch_dimensions`).
    shape, prof, ngauss : ndarray of int64 (n,)
        Patch shape and profile codes (:data:`pavement.contact.SHAPES`, ``PROFILES``) and Gauss
        points of the ellipse rule.
    bowl : ndarray (3, n)
        Bowl parameters ``(c0, c1, r0)`` per contact (:func:`pavement.contact.bowl_parameters`).
    nsub_ell, nsub_bowl, clip : int
        Minimum ellipse cells (uniform / bowl); 1: drop the parts of patches beyond the mesh.
    glx, glw : ndarray (17, 16)
        Gauss-Legendre table of :mod:`pavement.contact`.
    f_size : ndarray (n,)
        Output: the force the patch sizes come from [N].
    geom : ndarray (2, n)
        Output: patch length and width [m] (zero for ``f_size <= 0``).
    on_fe : ndarray of bool (n,)
        Output: patch centre on the finite-element pavement and ``f_size > 0``.
    idx : ndarray of int64 (n,)
        Output: ``idx[:m]`` are the contacts on the pavement, in order.
    cpat : ndarray (7, n), ipat : ndarray of int64 (3, n)
        Output: the first ``m`` columns hold the patches on the pavement (centre x, y, length,
        width, bowl c0, c1, r0; shape, profile, Gauss points).
    lay : ndarray of int64 (6, n + 1)
        Output: rows ``ix0, iy0, nx, ny, status`` (first ``m`` entries) and ``offset`` (``m + 1``)
        of the weight blocks (see :class:`pavement.contact.PatchWeights`).
    w, coverage : ndarray
        Output: weights (at least ``offset[m]`` entries) and coverage (``m``,) of the patches on the
        pavement.
    scratch : ndarray (5, k)
        Work space of :func:`pavement.contact.weights_scratch_size`.

    Returns
    -------
    m : int
        Number of patches on the pavement (``>= 0``), or ``-size`` when ``w`` holds fewer than the
        ``size`` weights needed (then no weights are written; call again with a larger ``w``).
        Without ``clip``, a patch beyond the mesh is flagged in ``lay[4]`` and no weights are
        written (the caller raises).
    """
    n = f_now.size
    for i in range(n):
        if predict == 1:
            v = 2.0 * f_now[i] - f_prev[i]
            f_size[i] = 0.0 if v < 0.0 else v
        else:
            f_size[i] = f_now[i]
    length = geom[0]
    width = geom[1]
    patch_dimensions(f_size, pressure, tread, rule, aspect, shape_factor, paper_width, sqrt_ratio, length, width)
    m = 0
    for i in range(n):
        x = xy[i, 0]
        inside = x >= fe_lo and x <= fe_hi and f_size[i] > 0.0
        on_fe[i] = inside
        if inside:
            idx[m] = i
            m += 1
    if m == 0:
        lay[5, 0] = 0
        return 0
    # the patches on the pavement, compacted
    px = cpat[0, :m]
    py = cpat[1, :m]
    pl = cpat[2, :m]
    pw = cpat[3, :m]
    b0 = cpat[4, :m]
    b1 = cpat[5, :m]
    br = cpat[6, :m]
    pshape = ipat[0, :m]
    pprof = ipat[1, :m]
    png = ipat[2, :m]
    for p in range(m):
        i = idx[p]
        px[p] = xy[i, 0]
        py[p] = xy[i, 1]
        pl[p] = length[i]
        pw[p] = width[i]
        b0[p] = bowl[0, i]
        b1[p] = bowl[1, i]
        br[p] = bowl[2, i]
        pshape[p] = shape[i]
        pprof[p] = prof[i]
        png[p] = ngauss[i]
    ix0 = lay[0, :m]
    iy0 = lay[1, :m]
    nxs = lay[2, :m]
    nys = lay[3, :m]
    status = lay[4, :m]
    offset = lay[5, :m + 1]
    size = _weights_layout(xn, yn, px, py, pl, pw, ix0, iy0, nxs, nys, offset, status)
    if clip == 0:
        for p in range(m):
            if status[p] != 0:
                return m
    if size > w.size:
        return -size
    _weights_fill(xn, yn, px, py, pl, pw, pshape, pprof, b0, b1, br, png, nsub_ell, nsub_bowl, glx, glw,
                  ix0, iy0, nxs, nys, offset, w, coverage[:m], scratch)
    return m


@njit(cache=True)
def sample_motion(m, idx, lay, w, uz, hist, n_hist, dt, advance, w_now, vz):
    """Surface height under each patch and its rate; advances the history.

    Parameters
    ----------
    m : int
        Number of patches on the pavement (:func:`patch_layout`).
    idx, lay, w : ndarray
        Their contacts and weights (:func:`patch_layout`).
    uz : ndarray (nny, nnx)
        Vertical surface displacement at ``t_n`` [m].
    hist : ndarray (2, n)
        ``w`` at ``t_{n-1}``, ``t_{n-2}`` [m]; shifted in place when ``advance``.
    n_hist : int
        Valid history levels (0, 1, 2).
    dt : float
        Time step [s].
    advance : int
        1: push ``w_n`` onto the history.
    w_now : ndarray (n,)
        Output: pressure-weighted mean ``u_z`` under each patch (0 off the pavement) [m].
    vz : ndarray (n,)
        Output: ``(3 w_n - 4 w_{n-1} + w_{n-2}) / (2 dt)`` (two levels), ``(w_n - w_{n-1}) / dt``
        (one), 0 (none) [m/s].

    Returns
    -------
    int
        The new number of valid history levels.
    """
    n = w_now.size
    for i in range(n):
        w_now[i] = 0.0
    for p in range(m):
        o = lay[5, p]
        nx = lay[2, p]
        j0 = lay[1, p]
        i0 = lay[0, p]
        s = 0.0
        for j in range(lay[3, p]):
            for i in range(nx):
                s += w[o + j * nx + i] * uz[j0 + j, i0 + i]
        w_now[idx[p]] = s
    for i in range(n):
        if n_hist >= 2:
            vz[i] = (3.0 * w_now[i] - 4.0 * hist[0, i] + hist[1, i]) / (2.0 * dt)
        elif n_hist == 1:
            vz[i] = (w_now[i] - hist[0, i]) / dt
        else:
            vz[i] = 0.0
    if advance == 1:
        for i in range(n):
            hist[1, i] = hist[0, i]
            hist[0, i] = w_now[i]
        return min(n_hist + 1, 2)
    return n_hist


@njit(cache=True)
def forces_and_spread(tyre_law, zs, vzs, zt, vzt, k, c, f_in, shift, f_now, f_prev, m, idx, lay, w, f_surface,
                      vehicle_mode, f_vehicle, clr, n_clr):
    """Contact forces at ``t_n``, the pavement load and the vehicle's force.

    Parameters
    ----------
    tyre_law : int
        1: ``F = max(0, k delta + c delta') [delta > 0]`` with ``delta = zs - zt``,
        ``delta' = vzs - vzt``; 0: ``F = f_in`` (the vehicle's own tyres).
    zs, vzs, zt, vzt : ndarray (n,)
        Surface and undeformed-tyre height [m] and vertical velocity [m/s] (used when ``tyre_law``).
    k, c : ndarray (n,)
        Tyre stiffness [N/m] and damping [N s/m].
    f_in : ndarray (n,)
        The vehicle's contact forces [N] (used when not ``tyre_law``).
    shift : int
        1: ``f_prev <- f_now`` before ``f_now <- F``.
    f_now, f_prev : ndarray (n,)
        Force history [N], updated in place.
    m, idx, lay, w
        Patches on the pavement and their weights (:func:`patch_layout`).
    f_surface : ndarray (nny, nnx)
        Pavement surface nodal forces [N]: cleared (see ``clr``), then ``-F`` of every patch spread over it.
    vehicle_mode : int
        0: leave ``f_vehicle``; 1: ``f_vehicle = F``; 2: ``f_vehicle = max(1.5 F - 0.5 f_prev, 0)``.
    f_vehicle : ndarray (n,)
        Force on the vehicle's tyres [N].
    clr : ndarray of int (4, n + 1)
        Node boxes ``i0, j0, nx, ny`` that the previous call wrote (the only
        non-zero entries of ``f_surface`` if nothing else wrote it); replaced
        by this call's boxes. Clearing those instead of the whole surface keeps
        the cost independent of the mesh size.
    n_clr : int
        Number of boxes in ``clr``; negative: zero the whole ``f_surface``.

    Returns
    -------
    int
        The number of boxes now in ``clr`` (pass it to the next call).
    """
    n = f_now.size
    if shift == 1:
        for i in range(n):
            f_prev[i] = f_now[i]
    for i in range(n):
        if tyre_law == 1:
            d = zs[i] - zt[i]
            f = k[i] * d
            f += c[i] * (vzs[i] - vzt[i])
            if f < 0.0:
                f = 0.0
            f = f * (1.0 if d > 0.0 else 0.0)
        else:
            f = f_in[i]
        f_now[i] = f
    if n_clr < 0:
        f_surface[:, :] = 0.0
    else:
        for p in range(n_clr):
            for j in range(clr[3, p]):
                for i in range(clr[2, p]):
                    f_surface[clr[1, p] + j, clr[0, p] + i] = 0.0
    for p in range(m):
        clr[0, p] = lay[0, p]
        clr[1, p] = lay[1, p]
        clr[2, p] = lay[2, p]
        clr[3, p] = lay[3, p]
    for p in range(m):
        F = -f_now[idx[p]]
        o = lay[5, p]
        nx = lay[2, p]
        j0 = lay[1, p]
        i0 = lay[0, p]
        for j in range(lay[3, p]):
            for i in range(nx):
                f_surface[j0 + j, i0 + i] += F * w[o + j * nx + i]
    if vehicle_mode == 1:
        for i in range(n):
            f_vehicle[i] = f_now[i]
    elif vehicle_mode == 2:
        for i in range(n):
            v = 1.5 * f_now[i] - 0.5 * f_prev[i]
            f_vehicle[i] = 0.0 if v < 0.0 else v
    return m


@njit(cache=True)
def exchange_linear(t, predict, shift, mode, on_step, w, offsets, x0, y0, speed, xy, xn, yn, f_now, f_prev, fe_lo, fe_hi,
                    pressure, tread, rule, aspect, shape_factor, paper_width, sqrt_ratio, shape, prof, bowl, ngauss,
                    nsub_ell, nsub_bowl, clip, glx, glw, f_size, geom, on_fe, idx, cpat, ipat, lay, coverage, scratch,
                    uz, hist, state, dt, zs, vzs, zt, vzt, B, q, v, k, c, f_surface, f_vehicle, clr, Bt, fvec, fz,
                    road, r_x0, r_dx, r_h, r_s, r_speed):
    """One whole exchange for a vehicle with a :class:`vehicle_models.interfaces.LinearContactView`.

    The steps of :meth:`cosim.master.Coupling.exchange` in one call: contact
    points ``offsets + (x0 + speed t, y0)`` into ``xy``, :func:`patch_layout`,
    :func:`sample_motion`, the road roughness (``road``: a
    :class:`cosim.road.TabulatedRoad` as ``r_x0, r_dx, r_h, r_s``, cubic
    Hermite, the same arithmetic; ``r_speed`` [m/s] turns its slope into a
    rate), the tyre's height and rate ``B q``, ``B v`` into
    ``zt``, ``vzt``, :func:`forces_and_spread`, and (``on_step``) the
    vehicle's input ``fz = f_vehicle``, ``fvec = B^T fz``.

    ``state`` (int64, 3): ``[n_hist, n_clr, m]`` in and out (``m``: patches
    on the pavement). Returns ``m``, or minus the weight storage needed when
    ``w`` is too small (nothing after the layout is done then; grow ``w`` and
    call again). The per-step scalars and ``w`` come first, so that a caller
    can pass the other arguments as one prebuilt tuple. Other arguments as in
    the kernels named above.
    """
    nc = offsets.shape[0]
    sx = x0 + speed * t
    for i in range(nc):
        xy[i, 0] = offsets[i, 0] + sx
        xy[i, 1] = offsets[i, 1] + y0
    m = patch_layout(xn, yn, xy, f_now, f_prev, predict, fe_lo, fe_hi, pressure, tread, rule, aspect, shape_factor,
                     paper_width, sqrt_ratio, shape, prof, bowl, ngauss, nsub_ell, nsub_bowl, clip, glx, glw,
                     f_size, geom, on_fe, idx, cpat, ipat, lay, w, coverage, scratch)
    if m < 0:
        return m
    state[2] = m
    state[0] = sample_motion(m, idx, lay, w, uz, hist, state[0], dt, 1, zs, vzs)
    if road == 1:
        top = r_h.size - 2
        for i in range(nc):
            u = (xy[i, 0] - r_x0) / r_dx
            inside = u >= 0.0 and u <= r_h.size - 1
            fl = math.floor(u)
            j = 0 if fl < 0.0 else (top if fl > top else int(fl))
            t = u - j
            t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
            h0 = r_h[j]
            h1 = r_h[j + 1]
            m0 = r_s[j] * r_dx
            m1 = r_s[j + 1] * r_dx
            t2 = t * t
            t3 = t * t * t
            zs[i] += (2 * t3 - 3 * t2 + 1) * h0 + (t3 - 2 * t2 + t) * m0 + (-2 * t3 + 3 * t2) * h1 + (t3 - t2) * m1
            d = (6 * t2 - 6 * t) * h0 + (3 * t2 - 4 * t + 1) * m0 + (-6 * t2 + 6 * t) * h1 + (3 * t2 - 2 * t) * m1
            vzs[i] += r_speed * (d / r_dx if inside else 0.0)
    n = q.size
    for i in range(nc):
        a = 0.0
        b = 0.0
        for j in range(n):
            a += B[i, j] * q[j]
            b += B[i, j] * v[j]
        zt[i] = a
        vzt[i] = b
    state[1] = forces_and_spread(1, zs, vzs, zt, vzt, k, c, zs, shift, f_now, f_prev, m, idx, lay, w, f_surface,
                                 mode, f_vehicle, clr, state[1])
    if on_step == 1:
        for i in range(nc):
            fz[i] = f_vehicle[i]
        for j in range(n):
            s = 0.0
            for i in range(nc):
                s += Bt[j, i] * fz[i]
            fvec[j] = s
    return m
