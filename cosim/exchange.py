"""The per-step contact exchange of :class:`cosim.master.Coupling`, compiled (the one implementation).

One explicit coupled step calls :func:`exchange` once (arrays and scalars only,
results written into the caller's arrays). It composes four kernels, also
called on their own by the static initial state:

1. :func:`patch_layout` - the patch force (``f_now``, or the linear prediction
   ``max(2 f_now - f_prev, 0)``), the patch geometry of every contact
   (:func:`cosim.tyre.patch_dimensions`, the rules of
   :class:`cosim.tyre.PatchModel`), which patches lie on the finite-element
   pavement, and their consistent surface weights
   (:func:`pavement.kernels_contact.weights_layout` / ``weights_fill``, the code
   behind :func:`pavement.contact.patch_weights`).
2. :func:`sample_motion` - the pressure-weighted mean surface displacement under
   each patch (:func:`pavement.kernels_contact.sample_patch`, i.e. ``P @ u``) and
   its second-order backward-difference rate (total derivative along the moving
   patch), advancing the two-level history; then the road roughness
   (:func:`cosim.road.hermite_lookup`) of each contact's wheel track.
3. :func:`forces_and_spread` - the tyre forces
   (:func:`vehicle_models.tyre_law.tyre_law`) or the vehicle's own, the force
   history, ``-F`` spread over the pavement surface
   (:func:`pavement.kernels_contact.spread_patch`, i.e. ``P^T F``), and the force
   handed to the vehicle (midpoint extrapolation or hold).
4. :func:`sample_field` - ``P @ field`` of any surface field (static iteration).

State layout
------------
The arguments are grouped into a few arrays whose rows are named by the
integer constants of this module (pyro-style indices), so no kernel takes more
than a dozen arguments:

``pf`` float64 (N_PF,)
    Scalars: ``P_T`` time of the exchange, ``P_DT`` step, ``P_FE_LO``/``P_FE_HI``
    x-range of the FE pavement, ``P_ASPECT``, ``P_SHAPE_FACTOR``,
    ``P_PAPER_WIDTH``, ``P_SQRT_RATIO`` (patch rule), ``P_ROAD_X0``,
    ``P_ROAD_DX`` (road table), ``P_SPEED`` (travel speed at ``P_T``, for the roughness rate),
    ``P_X0``, ``P_Y0`` (reference point at ``t = 0``), ``P_DIST`` (distance travelled at ``P_T``, with
    ``I_PROFILE``), ``P_MA`` (mass times prescribed acceleration [N]) and ``P_FR`` (rolling-resistance
    coefficient in force, 0 at rest), the longitudinal forces' inputs (:func:`set_travel`).
``pi`` int64 (N_PI,)
    Switches and counters: ``I_RULE``, ``I_NSUB_ELL``, ``I_NSUB_BOWL``,
    ``I_CLIP``, ``I_ROAD`` (1: tabulated road), ``I_TYRE_LAW`` (1: coupling-side
    tyres, 0: the vehicle's forces in ``F_IN``), ``I_PREDICT`` (0: ``f_now``,
    1: prediction, 2: ``F_SIZE`` as given), ``I_SHIFT`` (1: ``f_prev <- f_now``),
    ``I_MODE`` (vehicle force: 0 keep, 1 ``F``, 2 extrapolated), ``I_PHASE`` (0:
    the whole exchange; 1: up to the surface motion; 2: from the forces on),
    ``I_N_HIST``, ``I_N_CLR``, ``I_M`` (patches on the pavement), ``I_KINEMATIC`` (1: the
    contact points are ``OFF_X, OFF_Y + (x0 + speed t, y0)``, computed by :func:`exchange`;
    0: the caller writes ``X``, ``Y``), ``I_PROFILE`` (1: ``x0 + P_DIST`` instead of
    ``x0 + speed t``), ``I_SHEAR`` (0: no longitudinal forces; 1: the longitudinal tyre forces
    ``FX`` only (a pavement without tangential loads, e.g. a rigid road); 2: ``FX`` and their
    traction on the pavement).
``fc`` float64 (N_FC, n)
    Per contact: forces ``F_NOW``, ``F_PREV``, ``F_SIZE``, ``F_VEH``, ``F_IN``
    [N]; patch ``LENGTH``, ``WIDTH`` [m]; surface ``Z_SURF`` [m], ``VZ_SURF``
    [m/s]; undeformed tyre ``Z_TYRE``, ``VZ_TYRE``; history ``HIST0``, ``HIST1``
    [m]; contact point ``X``, ``Y`` [m]; tyre ``STIFF`` [N/m], ``DAMP`` [N s/m],
    ``PRESSURE`` [Pa], ``TREAD`` [m]; bowl ``BOWL_C0``, ``BOWL_C1``, ``BOWL_R0``;
    ``OFF_X``, ``OFF_Y`` the vehicle's contact offsets [m]; ``ROAD_Z`` the road height under the
    contact [m] (part of ``Z_SURF``; 0 without a road); ``FX`` the longitudinal force of the pavement
    on the tyre [N] (positive along the travel; :func:`cosim.tyre.longitudinal_forces`).
``ic`` int64 (N_IC, n + 1)
    Per contact: ``SHAPE``, ``PROF``, ``NGAUSS`` codes, ``ON_FE`` (0/1); the
    patches on the pavement, compacted (first ``m`` columns): ``IDX`` their
    contact, ``PSHAPE``, ``PPROF``, ``PNG``, weight blocks ``IX0``, ``IY0``,
    ``NX``, ``NY``, ``STATUS`` (1: beyond the mesh) and ``OFFSET`` (``m + 1``);
    ``CLR_I0``, ``CLR_J0``, ``CLR_NX``, ``CLR_NY``: the surface boxes the last
    spread wrote (``I_N_CLR`` of them; negative: clear everything); ``TRACK`` the wheel track
    (row of the road table) each contact reads.
``cp`` float64 (N_CP, n)
    The compacted patches: ``PX``, ``PY``, ``PL``, ``PW``, ``PB0``, ``PB1``,
    ``PBR``, ``COVER`` (coverage).
``w`` float64 (k,)
    Weights of the patches (``ic[OFFSET, m]`` entries used).
``grid = (xn, yn)``; ``gauss = (glx, glw)``; ``road = (road_h, road_s)``
    Surface node coordinates [m], the Gauss-Legendre table of
    :mod:`pavement.kernels_contact`, the road table (n_tracks, m): heights [m], slopes [-], one
    row per wheel track (:meth:`cosim.road.TabulatedRoad.tables`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from cosim.road import hermite_lookup
from cosim.tyre import patch_dimensions
from pavement.kernels_contact import sample_patch, spread_patch, weights_fill, weights_layout
from vehicle_models.tyre_law import tyre_law

__all__ = ["patch_layout", "sample_motion", "sample_field", "forces_and_spread", "exchange", "new_state",
           "set_travel"]

# pf: float scalars
P_T, P_DT, P_FE_LO, P_FE_HI, P_ASPECT, P_SHAPE_FACTOR, P_PAPER_WIDTH, P_SQRT_RATIO, P_ROAD_X0, P_ROAD_DX, \
    P_SPEED, P_X0, P_Y0, P_DIST, P_MA, P_FR = range(16)
N_PF = 16
# pi: int switches and counters
I_RULE, I_NSUB_ELL, I_NSUB_BOWL, I_CLIP, I_ROAD, I_TYRE_LAW, I_PREDICT, I_SHIFT, I_MODE, I_PHASE, I_N_HIST, \
    I_N_CLR, I_M, I_KINEMATIC, I_PROFILE, I_SHEAR = range(16)
N_PI = 16
# fc: float rows per contact
F_NOW, F_PREV, F_SIZE, F_VEH, F_IN, LENGTH, WIDTH, Z_SURF, VZ_SURF, Z_TYRE, VZ_TYRE, HIST0, HIST1, X, Y, STIFF, \
    DAMP, PRESSURE, TREAD, BOWL_C0, BOWL_C1, BOWL_R0, OFF_X, OFF_Y, ROAD_Z, FX = range(26)
N_FC = 26
# ic: int rows (n + 1 columns)
SHAPE, PROF, NGAUSS, ON_FE, IDX, PSHAPE, PPROF, PNG, IX0, IY0, NX, NY, STATUS, OFFSET, CLR_I0, CLR_J0, CLR_NX, \
    CLR_NY, TRACK = range(19)
N_IC = 19
# cp: compacted patches
PX, PY, PL, PW, PB0, PB1, PBR, COVER = range(8)
N_CP = 8


def new_state(n: int, n_scratch: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Zeroed ``(pf, pi, fc, ic, cp, scratch)`` for ``n`` contacts (``scratch``: ``(5, n_scratch)``)."""
    return (np.zeros(N_PF), np.zeros(N_PI, dtype=np.int64), np.zeros((N_FC, n)), np.zeros((N_IC, n + 1), dtype=np.int64),
            np.zeros((N_CP, n)), np.zeros((5, n_scratch)))


@njit(cache=True)
def patch_layout(pf, pi, fc, ic, cp, w, scratch, grid, gauss):
    """Patch force, geometry and surface weights of all contacts at one time level.

    Reads ``fc[X, Y]``, the forces (``pi[I_PREDICT]``), the tyre and patch parameters; writes
    ``fc[F_SIZE, LENGTH, WIDTH]``, ``ic[ON_FE]``, the compacted patches (``ic[IDX..OFFSET]``,
    ``cp``), ``w`` and ``pi[I_M]``. ``grid = (xn, yn)``: the surface nodes [m]; ``gauss = (glx, glw)``:
    the Gauss-Legendre table of :mod:`pavement.kernels_contact`.

    Returns
    -------
    m : int
        Number of patches on the pavement (``>= 0``), or ``-size`` when ``w`` holds fewer than the
        ``size`` weights needed (then no weights are written; call again with a larger ``w``).
        Without ``clip``, a patch beyond the mesh is flagged in ``ic[STATUS]`` and no weights are
        written (the caller raises).
    """
    n = fc.shape[1]
    predict = pi[I_PREDICT]
    f_size = fc[F_SIZE]
    for i in range(n):
        if predict == 1:
            v = 2.0 * fc[F_NOW, i] - fc[F_PREV, i]
            f_size[i] = 0.0 if v < 0.0 else v
        elif predict == 0:
            f_size[i] = fc[F_NOW, i]
    length = fc[LENGTH]
    width = fc[WIDTH]
    patch_dimensions(f_size, fc[PRESSURE], fc[TREAD], pi[I_RULE], pf[P_ASPECT], pf[P_SHAPE_FACTOR],
                     pf[P_PAPER_WIDTH], pf[P_SQRT_RATIO], length, width)
    m = 0
    lo = pf[P_FE_LO]
    hi = pf[P_FE_HI]
    for i in range(n):
        x = fc[X, i]
        inside = x >= lo and x <= hi and f_size[i] > 0.0
        ic[ON_FE, i] = 1 if inside else 0
        if inside:
            ic[IDX, m] = i
            m += 1
    pi[I_M] = m
    if m == 0:
        ic[OFFSET, 0] = 0
        return 0
    for p in range(m):
        i = ic[IDX, p]
        cp[PX, p] = fc[X, i]
        cp[PY, p] = fc[Y, i]
        cp[PL, p] = length[i]
        cp[PW, p] = width[i]
        cp[PB0, p] = fc[BOWL_C0, i]
        cp[PB1, p] = fc[BOWL_C1, i]
        cp[PBR, p] = fc[BOWL_R0, i]
        ic[PSHAPE, p] = ic[SHAPE, i]
        ic[PPROF, p] = ic[PROF, i]
        ic[PNG, p] = ic[NGAUSS, i]
    px = cp[PX, :m]
    py = cp[PY, :m]
    pl = cp[PL, :m]
    pw = cp[PW, :m]
    ix0 = ic[IX0, :m]
    iy0 = ic[IY0, :m]
    nxs = ic[NX, :m]
    nys = ic[NY, :m]
    status = ic[STATUS, :m]
    offset = ic[OFFSET, :m + 1]
    layout = (ix0, iy0, nxs, nys, offset)
    size = weights_layout(grid, (px, py, pl, pw), layout, status)
    if pi[I_CLIP] == 0:
        for p in range(m):
            if status[p] != 0:
                return m
    if size > w.size:
        return -size
    weights_fill(grid, (px, py, pl, pw), (ic[PSHAPE, :m], ic[PPROF, :m], cp[PB0, :m], cp[PB1, :m], cp[PBR, :m],
                 ic[PNG, :m]), (pi[I_NSUB_ELL], pi[I_NSUB_BOWL], gauss[0], gauss[1]), layout, w, cp[COVER, :m],
                 scratch)
    return m


@njit(cache=True)
def sample_field(ic, m, w, field, out):
    """``out[c] = (P @ field)`` under the patch of contact ``c`` (0 off the pavement).

    Parameters
    ----------
    ic : ndarray of int64 (N_IC, n + 1)
        Patches of :func:`patch_layout`.
    m : int
        Number of patches on the pavement.
    w : ndarray
        Their weights.
    field : ndarray (nny, nnx)
        Surface field (e.g. ``u_z`` [m]).
    out : ndarray (n,)
        Output.
    """
    for i in range(out.size):
        out[i] = 0.0
    for p in range(m):
        out[ic[IDX, p]] = sample_patch(ic[IX0, p], ic[IY0, p], ic[NX, p], ic[NY, p], ic[OFFSET, p], w, field)


@njit(cache=True)
def sample_motion(pf, pi, fc, ic, w, uz, road):
    """Surface height under each patch and its rate into ``fc[Z_SURF]``, ``fc[VZ_SURF]``; advances the history.

    ``Z_SURF``: the pressure-weighted mean of ``uz`` (nny, nnx) [m] (0 off the pavement) plus the
    road height; ``VZ_SURF``: ``(3 w_n - 4 w_{n-1} + w_{n-2}) / (2 dt)`` (two history levels),
    ``(w_n - w_{n-1}) / dt`` (one), 0 (none) [m/s], plus ``speed * dh/dx`` of the road
    (``pi[I_ROAD]``: :func:`cosim.road.hermite_lookup` of the row ``ic[TRACK, i]`` of the table
    ``road = (road_h, road_s)`` (n_tracks, m)); the road height alone into ``fc[ROAD_Z]``.
    """
    road_h, road_s = road
    n = fc.shape[1]
    w_now = fc[Z_SURF]
    vz = fc[VZ_SURF]
    sample_field(ic, pi[I_M], w, uz, w_now)
    n_hist = pi[I_N_HIST]
    dt = pf[P_DT]
    for i in range(n):
        if n_hist >= 2:
            vz[i] = (3.0 * w_now[i] - 4.0 * fc[HIST0, i] + fc[HIST1, i]) / (2.0 * dt)
        elif n_hist == 1:
            vz[i] = (w_now[i] - fc[HIST0, i]) / dt
        else:
            vz[i] = 0.0
    for i in range(n):
        fc[HIST1, i] = fc[HIST0, i]
        fc[HIST0, i] = w_now[i]
    pi[I_N_HIST] = min(n_hist + 1, 2)
    road_z = fc[ROAD_Z]
    if pi[I_ROAD] == 1:
        for i in range(n):
            tr = ic[TRACK, i]
            rh, rs = hermite_lookup(fc[X, i], pf[P_ROAD_X0], pf[P_ROAD_DX], road_h[tr], road_s[tr])
            road_z[i] = rh
            w_now[i] += rh
            vz[i] += pf[P_SPEED] * rs


@njit(cache=True)
def forces_and_spread(pf, pi, fc, ic, w, f_surface, f_surface_x):
    """Contact forces at ``t_n``, the pavement load and the vehicle's force.

    ``F``: :func:`vehicle_models.tyre_law.tyre_law` of ``delta = Z_SURF - Z_TYRE``, ``delta' =
    VZ_SURF - VZ_TYRE`` (``pi[I_TYRE_LAW] == 1``) or the vehicle's ``F_IN``. With ``pi[I_SHIFT]``,
    ``F_PREV <- F_NOW`` first; then ``F_NOW <- F``. ``f_surface`` (nny, nnx) [N] is cleared (the
    boxes ``CLR_*`` the previous call wrote, or everything when ``pi[I_N_CLR] < 0``; clearing only
    those keeps the cost independent of the mesh size) and ``-F`` of every patch is spread over it.
    With ``pi[I_SHEAR] >= 1``: ``FX = F (P_MA / sum F - P_FR)`` (:func:`cosim.tyre.longitudinal_forces`);
    with ``pi[I_SHEAR] == 2`` also ``-FX`` spread over ``f_surface_x`` (nny, nnx) [N] by the same
    weights (cleared the same way); otherwise ``f_surface_x`` is not touched (pass any small array).
    ``F_VEH``: kept (``pi[I_MODE] == 0``), ``F`` (1) or ``max(1.5 F - 0.5 F_PREV, 0)`` (2).
    """
    n = fc.shape[1]
    longitudinal = pi[I_SHEAR] >= 1
    shear = pi[I_SHEAR] == 2
    if pi[I_SHIFT] == 1:
        for i in range(n):
            fc[F_PREV, i] = fc[F_NOW, i]
    for i in range(n):
        if pi[I_TYRE_LAW] == 1:
            f = tyre_law(fc[Z_SURF, i] - fc[Z_TYRE, i], fc[VZ_SURF, i] - fc[VZ_TYRE, i], fc[STIFF, i], fc[DAMP, i])
        else:
            f = fc[F_IN, i]
        fc[F_NOW, i] = f
    if longitudinal:
        total = 0.0
        for i in range(n):
            total += fc[F_NOW, i]
        for i in range(n):
            fc[FX, i] = fc[F_NOW, i] * (pf[P_MA] / total - pf[P_FR]) if total > 0.0 else 0.0
    n_clr = pi[I_N_CLR]
    if n_clr < 0:
        f_surface[:, :] = 0.0
        if shear:
            f_surface_x[:, :] = 0.0
    else:
        for p in range(n_clr):
            for j in range(ic[CLR_NY, p]):
                for i in range(ic[CLR_NX, p]):
                    f_surface[ic[CLR_J0, p] + j, ic[CLR_I0, p] + i] = 0.0
            if shear:
                for j in range(ic[CLR_NY, p]):
                    for i in range(ic[CLR_NX, p]):
                        f_surface_x[ic[CLR_J0, p] + j, ic[CLR_I0, p] + i] = 0.0
    m = pi[I_M]
    for p in range(m):
        ic[CLR_I0, p] = ic[IX0, p]
        ic[CLR_J0, p] = ic[IY0, p]
        ic[CLR_NX, p] = ic[NX, p]
        ic[CLR_NY, p] = ic[NY, p]
    pi[I_N_CLR] = m
    for p in range(m):
        spread_patch(ic[IX0, p], ic[IY0, p], ic[NX, p], ic[NY, p], ic[OFFSET, p], w, -fc[F_NOW, ic[IDX, p]],
                     f_surface)
    if shear:
        for p in range(m):
            spread_patch(ic[IX0, p], ic[IY0, p], ic[NX, p], ic[NY, p], ic[OFFSET, p], w, -fc[FX, ic[IDX, p]],
                         f_surface_x)
    mode = pi[I_MODE]
    if mode == 1:
        for i in range(n):
            fc[F_VEH, i] = fc[F_NOW, i]
    elif mode == 2:
        for i in range(n):
            v = 1.5 * fc[F_NOW, i] - 0.5 * fc[F_PREV, i]
            fc[F_VEH, i] = 0.0 if v < 0.0 else v


@njit(cache=True)
def exchange(pf, pi, fc, ic, cp, w, scratch, grid, gauss, uz, f_surface, f_surface_x, road):
    """One contact exchange (``pi[I_PHASE]``: 0 all of it; 1 the layout and the surface motion; 2 the rest).

    The contact points at ``pf[P_T]`` (``pi[I_KINEMATIC]``), :func:`patch_layout`,
    :func:`sample_motion` (phase 0, 1), then :func:`forces_and_spread` (phase 0, 2). A
    motion-causality vehicle computes its forces between phase 1 and phase 2. ``grid``, ``gauss`` as
    :func:`patch_layout`; ``uz`` (nny, nnx) the surface displacement [m]; ``f_surface``,
    ``f_surface_x`` as :func:`forces_and_spread`; ``road`` as :func:`sample_motion`.

    Returns
    -------
    int
        ``m`` (patches on the pavement), or minus the weight storage needed when ``w`` is too
        small (nothing after the layout is done then; grow ``w`` and call again).
    """
    phase = pi[I_PHASE]
    if phase != 2:
        if pi[I_KINEMATIC] == 1:
            if pi[I_PROFILE] == 1:
                sx = pf[P_X0] + pf[P_DIST]
            else:
                sx = pf[P_X0] + pf[P_SPEED] * pf[P_T]
            for i in range(fc.shape[1]):
                fc[X, i] = fc[OFF_X, i] + sx
                fc[Y, i] = fc[OFF_Y, i] + pf[P_Y0]
        m = patch_layout(pf, pi, fc, ic, cp, w, scratch, grid, gauss)
        if m < 0:
            return m
        sample_motion(pf, pi, fc, ic, w, uz, road)
        if phase == 1:
            return m
    forces_and_spread(pf, pi, fc, ic, w, f_surface, f_surface_x)
    return pi[I_M]


def set_travel(pf, profile, t: float, mass: float, rolling: float) -> None:
    """The travel inputs of the exchange at ``t`` [s] from a speed profile (Python, once per exchange).

    Writes ``pf[P_DIST]`` (``profile.distance(t)``), ``pf[P_SPEED]`` (``v(t)``), ``pf[P_MA]``
    (``mass * a(t)``) and ``pf[P_FR]`` (``rolling`` while ``v(t) > 0``, else 0). ``profile``
    ``None``: constant speed ``pf[P_SPEED]`` (kept), ``P_MA = 0``, ``P_FR = rolling`` if the speed
    is > 0.
    """
    if profile is None:
        pf[P_MA] = 0.0
        pf[P_FR] = rolling if pf[P_SPEED] > 0.0 else 0.0
        return
    v = profile.speed(t)
    pf[P_DIST] = profile.distance(t)
    pf[P_SPEED] = v
    pf[P_MA] = mass * profile.acceleration(t)
    pf[P_FR] = rolling if v > 0.0 else 0.0
