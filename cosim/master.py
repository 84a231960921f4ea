"""The coupling master: vehicle and pavement exchanged every explicit step.

One coupled step ``t_n -> t_{n+1} = t_0 + (n+1) dt`` (integer-counted, no drift):

1. Contact points ``(x_i, y_i)`` at ``t_n`` from the vehicle (kinematic travel).
2. Patch of each tyre: area ``F/p`` from the last contact force (lagged one step;
   at rest: the static force), shape and pressure profile from the
   :class:`~cosim.tyre.PatchModel`.
3. Surface motion under each patch: the pressure-weighted mean ``w_n`` of the
   pavement surface ``u_z`` at ``t_n`` through the *same* weights that spread
   the load (:mod:`pavement.contact`), plus the road roughness ``r(x)``.
   The surface velocity seen by the tyre is the total derivative along the
   moving patch, ``dw/dt = w_t + speed * w_x`` (a basin travelling with the
   truck gives no damper force), from the second-order backward difference
   ``(3 w_n - 4 w_{n-1} + w_{n-2}) / (2 dt)``, plus ``speed * r'(x)``. (The
   material velocity ``v_z`` of the central-difference scheme lives at
   ``t_{n-1/2}`` and misses the convective term; using it made the contact
   force first order.) Outside the finite-element region the road is rigid.
4. Contact force ``F_n``: from the tyre law for causality ``"force"``
   (compression ``delta = z_surface - z_tyre``), or read from the vehicle for
   causality ``"motion"``.
5. The pavement receives ``-F_n`` spread over each patch and takes one
   central-difference step (which uses the force at ``t_n``: second order).
   The vehicle receives the midpoint extrapolation
   ``F_{n+1/2} = 1.5 F_n - 0.5 F_{n-1}`` held over its step, which removes the
   first-order lag (and the slight negative damping) of a zero-order hold; the
   observed order is measured in ``tests/test_coupling.py``.

Action and reaction: at every step the pavement's total nodal load equals
``-sum(F_n)`` to round-off; the vehicle's impulse over the run differs from the
pavement's only by the telescoping extrapolation term ``0.5 dt (F_N - F_0)``.
"""

from __future__ import annotations

import logging
import math
import time as _time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from cosim import _exchange_kernels as _k
from cosim.interfaces import VehicleModel
from cosim.tyre import PAPER_PATCH_WIDTH, PAPER_SQRT_RATIO, PatchModel, tyre_force
from pavement import contact as _contact
from pavement.farfield import centroid_x as _centroid_x

logger = logging.getLogger(__name__)

__all__ = ["CouplingOptions", "Coupling", "StaticCouplingResult"]


@dataclass(frozen=True)
class CouplingOptions:
    """Options of the coupling loop.

    Attributes
    ----------
    extrapolate : bool
        Midpoint force extrapolation for the vehicle (second order); ``False``
        holds ``F_n`` over the step (first order, for comparison).
    fe_x_range : (float, float) or None
        x-range of the finite-element pavement [m]; contacts whose patch centre
        is outside sit on a rigid road. ``None``: the mesh's x-range.
    speed : float
        Travel speed [m/s] (for the roughness velocity ``speed * r'(x)``).
    vehicle_every : int
        Multi-rate exchange: the vehicle is stepped (and its inputs updated)
        every ``k`` pavement steps with ``k dt`` (0: the vehicle's
        ``step_multiple`` hint, else 1). Between communication points the
        vehicle's inputs are held (zero-order hold, first order in ``k dt``);
        the pavement still gets the contact forces every step. Measured in
        ``tests/test_coupling.py``.
    """

    extrapolate: bool = True
    fe_x_range: tuple[float, float] | None = None
    speed: float = 0.0
    vehicle_every: int = 0

    def __post_init__(self) -> None:
        if not (isinstance(self.vehicle_every, int) and self.vehicle_every >= 0):
            raise ValueError(f"vehicle_every={self.vehicle_every!r} must be an integer >= 0 (0: the vehicle's hint)")


@dataclass
class StaticCouplingResult:
    """Outcome of the coupled static equilibrium (initial state)."""

    forces: NDArray[np.float64]
    surface_z: NDArray[np.float64]
    iterations: int
    change: float
    u: NDArray[np.float64] | None = None
    reactions: NDArray[np.float64] | None = None
    history: list[float] = field(default_factory=list)


class Coupling:
    """Direct vehicle–pavement coupling.

    Parameters
    ----------
    pavement : pavement.explicit.ExplicitSolver
        The explicit pavement solver (its ``dt`` is the coupling step).
    contact : pavement.contact.SurfaceContact
        Load/sample operators on the pavement surface.
    vehicle : VehicleModel
        Any vehicle of either causality.
    patch_model : cosim.tyre.PatchModel
        Patch size/shape/profile rule.
    road : cosim.road.RoadProfile or None
        Roughness added on top of the pavement surface (``None``: smooth).
    options : CouplingOptions

    Notes
    -----
    The coupling owns ``pavement.f_surface`` during a run: each exchange
    clears only the nodes its previous exchange loaded, then spreads the new
    forces. Code that writes ``f_surface`` between steps must call
    :meth:`reset_surface_load` (``set_state`` and the static iteration do).

    A force-causality vehicle offering ``linear_contact_view()``
    (:class:`cosim.interfaces.LinearContactView`, our Exudyn truck models) on
    a smooth road or a :class:`cosim.road.TabulatedRoad` is exchanged in one compiled call; ``xy``, ``surface_z``
    and ``surface_vz`` are then buffers overwritten by each exchange (copy
    them to keep them).
    """

    def __init__(self, pavement, contact, vehicle: VehicleModel, patch_model, road=None, options: CouplingOptions | None = None):
        self.pavement = pavement
        self.contact = contact
        self.vehicle = vehicle
        self.patch_model = patch_model
        self.road = road
        self.options = options or CouplingOptions()
        mesh = pavement.mesh
        self.fe_x_range = self.options.fe_x_range or (float(mesh.x[0]), float(mesh.x[-1]))
        self.n_contacts = len(vehicle.contact_names)
        k = self.options.vehicle_every or int(getattr(vehicle, "step_multiple", 1) or 1)
        self.k = max(1, int(k))
        self.tyre = vehicle.tyres()
        self.t0 = 0.0
        self.n = 0
        self.dt = float(pavement.dt)
        self.f_now = np.zeros(self.n_contacts)
        self.f_prev = np.zeros(self.n_contacts)
        self.f_vehicle = np.zeros(self.n_contacts)
        self.surface_z = np.zeros(self.n_contacts)
        self.surface_vz = np.zeros(self.n_contacts)
        self.on_fe = np.zeros(self.n_contacts, dtype=bool)
        self.w_hist = np.zeros((2, self.n_contacts))  # FE surface heights under the patches at t_{n-1}, t_{n-2}
        self.n_hist = 0
        self.timers = {"pavement": 0.0, "vehicle": 0.0, "coupling": 0.0}
        #: the pavement's far field follows the load (boundary="farfield"): its pole is set every step
        self._moving_pole = getattr(pavement, "far_field_pole", None) is not None
        self._weights = None
        self._exchanged: int | None = None
        self._force_causality = vehicle.causality == "force"
        # the exchange in three numba kernels (cosim._exchange_kernels) for the package's own surface
        # operators and patch model; any other load/sample operator or patch model takes the NumPy path
        self._fast = (isinstance(contact, _contact.SurfaceContact) and type(patch_model) is PatchModel
                      and hasattr(mesh, "y") and hasattr(pavement, "surface_uz"))
        self._lin = None
        if self._fast:
            self._init_fast()

    def _init_fast(self) -> None:
        """Per-contact constants and preallocated work arrays of the kernel exchange."""
        C = _contact
        n = self.n_contacts
        pm = self.patch_model
        mesh = self.pavement.mesh
        tyre = self.tyre

        def vec(a):
            return np.ascontiguousarray(np.broadcast_to(np.asarray(a, dtype=float), (n,)))

        self._xn = np.ascontiguousarray(mesh.x, dtype=float)
        self._yn = np.ascontiguousarray(mesh.y, dtype=float)
        self._pressure, self._tread = vec(tyre.pressure), vec(tyre.width)
        self._kt, self._ct = vec(tyre.stiffness), vec(tyre.damping)
        self._rule = _k.RULES.index(pm.length_rule)
        self._shape_factor = 1.0 if pm.shape == "rectangle" else math.pi / 4.0
        self._shape = np.full(n, C.SHAPES.index(pm.shape), dtype=np.int64)
        self._prof = np.full(n, C.PROFILES.index(pm.profile), dtype=np.int64)
        self._ngauss = np.full(n, self.contact.n_gauss or 4, dtype=np.int64)
        self._bowl = np.zeros((3, n))
        self._bowl[0] = 1.0
        if pm.profile == "bowl":
            self._bowl[:, :] = np.array(C.bowl_parameters(pm.shape, pm.bowl_peak_ratio, pm.bowl_radius))[:, None]
        self._clip = 1 if self.contact.outside == "clip" else 0
        self._f_size = np.zeros(n)
        self._geom = np.zeros((2, n))
        self.patch_length, self.patch_width = self._geom[0], self._geom[1]
        self.on_fe = np.zeros(n, dtype=bool)
        self._idx = np.zeros(n, dtype=np.int64)
        self._cpat = np.zeros((7, n))
        self._ipat = np.zeros((3, n), dtype=np.int64)
        self._lay = np.zeros((6, n + 1), dtype=np.int64)
        self._w = np.zeros(64 * max(n, 1))
        self._cov = np.zeros(n)
        self._scratch = np.zeros(C.weights_scratch_size(self._xn.size, self._yn.size))
        self._m = 0
        self.f_vehicle = np.zeros(n)
        # surface boxes written by the last spread (-1: unknown, clear everything)
        self._clr = np.zeros((4, n + 1), dtype=np.int64)
        self._n_clr = -1
        # one-call exchange for force-causality vehicles with linear contacts (smooth or tabulated road)
        from cosim.road import TabulatedRoad

        self._lin = None
        view = getattr(self.vehicle, "linear_contact_view", None)
        if self._force_causality and (self.road is None or type(self.road) is TabulatedRoad) and callable(view):
            self._lin = view()
        if self._lin is not None:
            self._f_surface_view = self.pavement.f_surface  # a view of the solver's own array (kept)
            self._xy = np.zeros((n, 2))
            self._zs, self._vzs, self._zt, self._vzt = (np.zeros(n) for _ in range(4))
            self._ints = np.zeros(3, dtype=np.int64)
        self._lin_args = None  # built on first use; rebuilt when an array it holds is replaced (set_state)

    # -- geometry and exchange ---------------------------------------------
    @property
    def time(self) -> float:
        return self.t0 + self.n * self.dt

    def patches(self, t: float, fz: NDArray[np.float64]):
        """Patch geometry of all contacts at ``t`` for contact forces ``fz``.

        Returns
        -------
        xy : ndarray (n, 2)
            Patch centres [m].
        length, width : ndarray (n,)
            Patch extents along x and y [m] (zero where ``fz <= 0``).
        on_fe : ndarray of bool (n,)
            Whether the patch centre lies on the finite-element pavement.
        """
        xy = np.asarray(self.vehicle.contact_xy(t), dtype=float)
        length, width = self.patch_model.dimensions(np.maximum(fz, 0.0), self.tyre.pressure, self.tyre.width)
        lo, hi = self.fe_x_range
        on_fe = (xy[:, 0] >= lo) & (xy[:, 0] <= hi) & (fz > 0)
        return xy, np.asarray(length, float), np.asarray(width, float), on_fe

    def _layout_fast(self, xy: NDArray[np.float64], f_now: NDArray[np.float64], f_prev: NDArray[np.float64],
                     predict: bool) -> None:
        """Patch geometry and weights at the contact points ``xy`` from ``f_now`` (``predict``: from
        ``max(2 f_now - f_prev, 0)``) through :func:`cosim._exchange_kernels.patch_layout`."""
        while True:
            m = _k.patch_layout(self._xn, self._yn, xy, f_now, f_prev, 1 if predict else 0, self.fe_x_range[0],
                                self.fe_x_range[1], self._pressure, self._tread, self._rule, self.patch_model.aspect,
                                self._shape_factor, PAPER_PATCH_WIDTH, PAPER_SQRT_RATIO, self._shape, self._prof,
                                self._bowl, self._ngauss, _contact.ELLIPSE_CELLS, _contact.BOWL_CELLS, self._clip,
                                _contact._GL_X, _contact._GL_W, self._f_size, self._geom, self.on_fe, self._idx,
                                self._cpat, self._ipat, self._lay, self._w, self._cov, self._scratch)
            if m >= 0:
                break
            self._w = np.zeros(2 * -m)  # more weights than room: grow and redo
        self._check_unclipped(m)
        self._m = m

    def _check_unclipped(self, m: int) -> None:
        """With ``outside="raise"``, a patch the kernel found off the mesh: let the validating path raise its error."""
        if not self._clip and m > 0 and self._lay[4, :m].any():
            c = self._cpat
            self.contact.weights(_contact.Patches(c[0, :m], c[1, :m], c[2, :m], c[3, :m], shape=self.patch_model.shape,
                                                  profile=self.patch_model.profile))

    def fast_weights(self) -> _contact.PatchWeights | None:
        """The weights of the last exchange as :class:`pavement.contact.PatchWeights` (copies; kernel path)."""
        m = self._m
        if m == 0:
            return None
        lay = self._lay
        offset = lay[5, :m + 1].copy()
        mesh = self.pavement.mesh
        return _contact.PatchWeights(lay[0, :m].copy(), lay[1, :m].copy(), lay[2, :m].copy(), lay[3, :m].copy(), offset,
                                     self._w[:offset[-1]].copy(), self._cov[:m].copy(), (mesh.y.size, mesh.x.size))

    def _prepare_weights(self, t: float, fz_for_size: NDArray[np.float64]):
        if self._fast:
            xy = np.ascontiguousarray(self.vehicle.contact_xy(t), dtype=float)
            self.xy = xy
            self._layout_fast(xy, np.ascontiguousarray(fz_for_size, dtype=float), self.f_prev, predict=False)
            return xy
        xy, length, width, on_fe = self.patches(t, fz_for_size)
        self.on_fe = on_fe
        self.xy = xy
        self.patch_length = length
        self.patch_width = width
        if np.any(on_fe):
            pm = self.patch_model
            self._weights = self.contact.weights(_contact.Patches(xy[on_fe, 0], xy[on_fe, 1], length[on_fe], width[on_fe],
                                                                  shape=pm.shape, profile=pm.profile))
        else:
            self._weights = None
        return xy

    def _surface_height(self) -> NDArray[np.float64]:
        w = np.zeros(self.n_contacts)
        if self._weights is not None:
            w[self.on_fe] = self.contact.sample(self._weights, self.pavement.surface_uz())
        return w

    def _surface_motion(self, xy, advance: bool = False) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        w = self._surface_height()
        h = self.w_hist
        if self.n_hist >= 2:
            vz = (3.0 * w - 4.0 * h[0] + h[1]) / (2.0 * self.dt)
        elif self.n_hist == 1:
            vz = (w - h[0]) / self.dt
        else:
            vz = np.zeros(self.n_contacts)
        if advance:
            h[1] = h[0]
            h[0] = w
            self.n_hist = min(self.n_hist + 1, 2)
        z = w.copy()
        if self.road is not None:
            z += self.road.height(xy[:, 0])
            vz += self.options.speed * self.road.slope(xy[:, 0])
        return z, vz

    def _contact_forces(self, zs, vzs) -> NDArray[np.float64]:
        if self.vehicle.causality == "force":
            z, vz = self.vehicle.contact_motion()
            return tyre_force(zs - np.asarray(z), vzs - np.asarray(vz), self.tyre.stiffness, self.tyre.damping)
        if self.n % self.k == 0:
            self.vehicle.set_surface_motion(zs, vzs)
        return np.asarray(self.vehicle.contact_forces(), dtype=float)

    def _sample_surface(self, field: NDArray[np.float64]) -> NDArray[np.float64]:
        """Pressure-weighted mean of a surface field (nny, nnx) under each patch (0 off the pavement)."""
        zs = np.zeros(self.n_contacts)
        if self._fast:
            _k.sample_motion(self._m, self._idx, self._lay, self._w, np.ascontiguousarray(field, dtype=float),
                             np.zeros((2, self.n_contacts)), 0, self.dt, 0, zs, np.zeros(self.n_contacts))
        elif self._weights is not None:
            zs[self.on_fe] = self.contact.sample(self._weights, field)
        return zs

    def _apply_pavement_load(self, fz) -> None:
        if self._fast:
            fz = np.ascontiguousarray(fz, dtype=float)
            self._n_clr = _k.forces_and_spread(0, fz, fz, fz, fz, self._kt, self._ct, fz, 0, fz.copy(), self.f_prev,
                                               self._m, self._idx, self._lay, self._w, self.pavement.f_surface, 0,
                                               self.f_vehicle, self._clr, -1)
            return
        f = self.pavement.f_surface
        f[...] = 0.0
        if self._weights is not None:
            self.contact.spread(self._weights, -fz[self.on_fe], f)

    # -- initial state -------------------------------------------------------
    def static_equilibrium(self, static_solve: Callable, *, tol: float = 1e-6, max_iterations: int = 20) -> StaticCouplingResult:
        """Coupled static equilibrium of the vehicle at rest on the pavement.

        Fixed-point iteration: vehicle equilibrium on the current surface ->
        contact forces -> static pavement solve under those patches -> surface
        deflection under each patch -> ... until the relative change of the
        contact forces is below ``tol``. The final pavement state and boundary
        reactions become the explicit solver's initial state, and the vehicle
        is left at rest in its equilibrium, so a smooth-road run starts
        without a drop transient.

        Parameters
        ----------
        static_solve : callable
            ``static_solve(f_surface (nny, nnx)) -> (u (3, nnz, nny, nnx), reactions)``
            using the *dynamic* model's moduli (the hand-over must be an
            equilibrium of the dynamic model).
        """
        t = self.time
        zs = np.zeros(self.n_contacts)
        if self.road is not None:
            zs += self.road.height(np.asarray(self.vehicle.contact_xy(t))[:, 0])
        forces = np.asarray(self.vehicle.static_equilibrium(zs), dtype=float)
        history: list[float] = []
        u = reactions = None
        change = math.inf
        it = 0
        for it in range(1, max_iterations + 1):
            xy = self._prepare_weights(t, forces)
            self._apply_pavement_load(forces)
            u, reactions = static_solve(self.pavement.f_surface.copy())
            zs = self._sample_surface(u[2, -1])
            if self.road is not None:
                zs += self.road.height(xy[:, 0])
            new = np.asarray(self.vehicle.static_equilibrium(zs), dtype=float)
            change = float(np.max(np.abs(new - forces)) / max(np.max(np.abs(new)), 1e-30))
            history.append(change)
            logger.info("static coupling iteration %d: max relative contact-force change %.3e", it, change)
            forces = new
            if change < tol:
                break
        else:
            logger.warning("static coupling did not reach tol=%g in %d iterations (change %.3e)", tol, max_iterations, change)
        # final pavement state for exactly these forces
        self._prepare_weights(t, forces)
        self._apply_pavement_load(forces)
        u, reactions = static_solve(self.pavement.f_surface.copy())
        # the explicit solver derives the boundary reactions of u itself (absorbing) or has the supports (fixed)
        self.pavement.set_initial_state(u, None)
        self.f_now[:] = forces
        self.f_prev[:] = forces
        self.surface_z[:] = zs
        return StaticCouplingResult(forces=forces.copy(), surface_z=zs.copy(), iterations=it, change=change, u=u, reactions=reactions, history=history)

    # -- time stepping -------------------------------------------------------
    def exchange(self) -> None:
        """Contact exchange at the current time ``t_n`` (idempotent within a step).

        Computes the patches, the surface motion, the contact forces ``F_n``,
        applies ``-F_n`` to the pavement and the (extrapolated) force to the
        vehicle. After it, :attr:`f_now` and the vehicle outputs describe ``t_n``.
        """
        if self._exchanged == self.n:
            return
        if self._fast:
            self._exchange_fast()
            return
        tc = _time.perf_counter()
        t = self.time
        # patch size from the force predicted at t_n (linear extrapolation: second order)
        f_size = np.maximum(2.0 * self.f_now - self.f_prev, 0.0) if self.n > 1 else self.f_now
        xy = self._prepare_weights(t, f_size)
        zs, vzs = self._surface_motion(xy, advance=True)
        f = self._contact_forces(zs, vzs)
        if self.n > 0 or self._exchanged is not None:
            self.f_prev = self.f_now
        self.f_now = f
        self.surface_z, self.surface_vz = zs, vzs
        self._apply_pavement_load(f)
        if self.vehicle.causality == "force":
            if self.n % self.k == 0:
                if self.options.extrapolate and self.n > 0 and self.k == 1:
                    self.f_vehicle = np.maximum(1.5 * f - 0.5 * self.f_prev, 0.0)
                else:
                    self.f_vehicle = f
                self.vehicle.set_contact_forces(self.f_vehicle)
        else:
            self.f_vehicle = f
        self._exchanged = self.n
        self.timers["coupling"] += _time.perf_counter() - tc

    def _linear_args(self) -> tuple:
        """The arguments of :func:`cosim._exchange_kernels.exchange_linear` after ``w`` (arrays kept by reference)."""
        L = self._lin
        return (L.offsets, L.x0, L.y0, L.speed, self._xy, self._xn, self._yn, self.f_now, self.f_prev,
                self.fe_x_range[0], self.fe_x_range[1], self._pressure, self._tread, self._rule, self.patch_model.aspect,
                self._shape_factor, PAPER_PATCH_WIDTH, PAPER_SQRT_RATIO, self._shape, self._prof, self._bowl,
                self._ngauss, _contact.ELLIPSE_CELLS, _contact.BOWL_CELLS, self._clip, _contact._GL_X, _contact._GL_W,
                self._f_size, self._geom, self.on_fe, self._idx, self._cpat, self._ipat, self._lay, self._cov,
                self._scratch, self.pavement.surface_uz(), self.w_hist, self._ints, self.dt, self._zs, self._vzs,
                self._zt, self._vzt, L.B, L.q, L.v, self._kt, self._ct, self._f_surface_view, self.f_vehicle,
                self._clr, L.Bt, L.fvec, L.fz) + self._road_args()

    def _road_args(self) -> tuple:
        r = self.road
        if r is None:
            return (0, 0.0, 1.0, np.zeros(2), np.zeros(2), 0.0)
        return (1, float(r.x_min), float(r.dx), np.ascontiguousarray(r.h, dtype=float),
                np.ascontiguousarray(r.s, dtype=float), float(self.options.speed))

    def _vehicle_mode(self, n: int, on_step: bool) -> int:
        """Force handed to a force-causality vehicle: 0 keep, 1 ``F_n``, 2 the midpoint extrapolation."""
        if not on_step:
            return 0
        if self.options.extrapolate and n > 0 and self.k == 1:
            return 2
        return 1

    def _exchange_linear(self) -> None:
        """:meth:`exchange` in one compiled call (:func:`cosim._exchange_kernels.exchange_linear`)."""
        tc = _time.perf_counter()
        n, k, L = self.n, self.k, self._lin
        on_step = n % k == 0
        mode = self._vehicle_mode(n, on_step)
        shift = 1 if (n > 0 or self._exchanged is not None) else 0
        st = self._ints
        st[0], st[1] = self.n_hist, self._n_clr
        if self._lin_args is None:
            self._lin_args = self._linear_args()
        while True:
            m = _k.exchange_linear(self.t0 + n * self.dt, 1 if n > 1 else 0, shift, mode, 1 if on_step else 0, self._w,
                                   *self._lin_args)
            if m >= 0:
                break
            self._w = np.zeros(2 * -m)  # more weights than room: grow and redo
        self._m = m
        self.n_hist, self._n_clr = int(st[0]), int(st[1])
        self._check_unclipped(m)
        self.xy, self.surface_z, self.surface_vz = self._xy, self._zs, self._vzs
        if on_step:
            L.push()
        self._exchanged = n
        self.timers["coupling"] += _time.perf_counter() - tc

    def _exchange_fast(self) -> None:
        """:meth:`exchange` through the kernels of :mod:`cosim._exchange_kernels` (same arithmetic)."""
        if self._lin is not None:
            self._exchange_linear()
            return
        tc = _time.perf_counter()
        n, k, veh = self.n, self.k, self.vehicle
        t = self.t0 + n * self.dt
        xy = np.ascontiguousarray(veh.contact_xy(t), dtype=float)
        self.xy = xy
        # patch size from the force predicted at t_n (linear extrapolation: second order)
        self._layout_fast(xy, self.f_now, self.f_prev, predict=n > 1)
        m = self._m
        zs, vzs = np.empty(self.n_contacts), np.empty(self.n_contacts)
        self.n_hist = _k.sample_motion(m, self._idx, self._lay, self._w, self.pavement.surface_uz(), self.w_hist,
                                       self.n_hist, self.dt, 1, zs, vzs)
        if self.road is not None:
            zs += self.road.height(xy[:, 0])
            vzs += self.options.speed * self.road.slope(xy[:, 0])
        on_step = n % k == 0
        if self._force_causality:
            z, vz = veh.contact_motion()
            zt = np.ascontiguousarray(z, dtype=float)
            vzt = np.ascontiguousarray(vz, dtype=float)
            f_in, tyre_law = zs, 1
            mode = self._vehicle_mode(n, on_step)
        else:
            if on_step:
                veh.set_surface_motion(zs.copy(), vzs.copy())
            f_in = np.ascontiguousarray(veh.contact_forces(), dtype=float)
            zt = vzt = f_in
            tyre_law, mode = 0, 1
        shift = 1 if (n > 0 or self._exchanged is not None) else 0
        self._n_clr = _k.forces_and_spread(tyre_law, zs, vzs, zt, vzt, self._kt, self._ct, f_in, shift, self.f_now,
                                           self.f_prev, m, self._idx, self._lay, self._w, self.pavement.f_surface, mode,
                                           self.f_vehicle, self._clr, self._n_clr)
        self.surface_z, self.surface_vz = zs, vzs
        if self._force_causality and on_step:
            veh.set_contact_forces(self.f_vehicle)
        self._exchanged = n
        self.timers["coupling"] += _time.perf_counter() - tc

    def advance(self) -> None:
        """Advance vehicle and pavement ``t_n -> t_{n+1}`` with the forces of :meth:`exchange`."""
        self.exchange()
        t1 = _time.perf_counter()
        if self.n % self.k == 0:
            self.vehicle.step(self.time, self.k * self.dt)
        t2 = _time.perf_counter()
        if self._moving_pole:
            self.pavement.far_field_pole = _centroid_x(self.xy, self.f_now, self.pavement.far_field_pole)
        self.pavement.step(1)
        t3 = _time.perf_counter()
        self.n += 1
        self.timers["vehicle"] += t2 - t1
        self.timers["pavement"] += t3 - t2

    def step(self) -> None:
        """One coupled explicit step ``t_n -> t_{n+1}`` (:meth:`exchange` then :meth:`advance`)."""
        self.exchange()
        self.advance()

    def reset_surface_load(self) -> None:
        """Forget which surface nodes were loaded: the next exchange clears the whole ``f_surface``."""
        self._n_clr = -1

    def pavement_load_total(self) -> float:
        """Sum of the vertical nodal loads currently applied to the pavement [N]."""
        return float(self.pavement.f_surface.sum())

    # -- checkpoint state -----------------------------------------------------
    def get_state(self) -> dict[str, np.ndarray]:
        return {
            "n": np.array(self.n),
            "t0": np.array(self.t0),
            "dt": np.array(self.dt),
            "f_now": self.f_now.copy(),
            "f_prev": self.f_prev.copy(),
            "f_vehicle": np.asarray(self.f_vehicle, float).copy(),
            "w_hist": self.w_hist.copy(),
            "n_hist": np.array(self.n_hist),
        }

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        if float(state["dt"]) != self.dt:
            raise ValueError(f"checkpoint dt={float(state['dt'])!r} differs from the solver's dt={self.dt!r}")
        self.n = int(state["n"])
        self.t0 = float(state["t0"])
        self._n_clr = -1  # the restored surface load was not written by this object
        if self._lin is not None:
            self._lin = self.vehicle.linear_contact_view()  # fresh views of the restored vehicle
            self._lin_args = None
        self.f_now = np.array(state["f_now"], float)
        self.f_prev = np.array(state["f_prev"], float)
        self.f_vehicle = np.array(state["f_vehicle"], float)
        self.w_hist = np.array(state["w_hist"], float)
        self.n_hist = int(state["n_hist"])
