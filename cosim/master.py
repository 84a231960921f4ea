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

from cosim.interfaces import VehicleModel
from cosim.tyre import tyre_force
from pavement import contact as _contact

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
        self._weights = None
        self._exchanged: int | None = None
        self._fast_contact = isinstance(contact, _contact.SurfaceContact)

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

    def _prepare_weights(self, t: float, fz_for_size: NDArray[np.float64]):
        xy, length, width, on_fe = self.patches(t, fz_for_size)
        self.on_fe = on_fe
        self.xy = xy
        self.patch_length = length
        self.patch_width = width
        if np.any(on_fe):
            if self._fast_contact:
                self._weights = self._fast_weights(xy[on_fe, 0], xy[on_fe, 1], length[on_fe], width[on_fe], on_fe)
            else:  # any other load/sample operator with the same interface
                pm = self.patch_model
                self._weights = self.contact.weights(_contact.Patches(xy[on_fe, 0], xy[on_fe, 1], length[on_fe], width[on_fe],
                                                             shape=pm.shape, profile=pm.profile))
        else:
            self._weights = None
        return xy

    def _fast_weights(self, x, y, length, width, on_fe):
        """Patch weights through :func:`pavement.contact.patch_weights`' kernel without re-validating
        the (already checked) per-contact constants every step."""
        C = _contact
        if not hasattr(self, "_wconst"):
            pm = self.patch_model
            n = self.n_contacts
            shape = np.full(n, C.SHAPES.index(pm.shape), dtype=np.int64)
            prof = np.full(n, C.PROFILES.index(pm.profile), dtype=np.int64)
            bA, bs, bm = np.zeros(n), np.ones(n), np.zeros(n)
            if pm.profile == "bowl":
                bA[:], bs[:], bm[:] = C.bowl_parameters(pm.shape)
            ng = np.full(n, self.contact.n_gauss or 4, dtype=np.int64)
            self._wconst = (shape, prof, bA, bs, bm, ng, 1 if self.contact.outside == "clip" else 0)
        shape, prof, bA, bs, bm, ng, clip = self._wconst
        mesh = self.pavement.mesh
        status, ix0, iy0, nxs, nys, offset, w, cov = C._weights_kernel(
            mesh.x, mesh.y, x, y, length, width, shape[on_fe], prof[on_fe], bA[on_fe], bs[on_fe], bm[on_fe], ng[on_fe],
            C.ELLIPSE_CELLS, C.BOWL_CELLS, clip, C._GL_X, C._GL_W)
        if not clip and status.any():
            # let the validating path raise its clear error
            return self.contact.weights(C.Patches(x, y, length, width, shape=self.patch_model.shape,
                                                  profile=self.patch_model.profile))
        return C.PatchWeights(ix0, iy0, nxs, nys, offset, w, cov, (mesh.y.size, mesh.x.size))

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

    def _apply_pavement_load(self, fz) -> None:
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
            zs = np.zeros(self.n_contacts)
            if self._weights is not None:
                zs[self.on_fe] = self.contact.sample(self._weights, u[2, -1])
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

    def advance(self) -> None:
        """Advance vehicle and pavement ``t_n -> t_{n+1}`` with the forces of :meth:`exchange`."""
        self.exchange()
        t1 = _time.perf_counter()
        if self.n % self.k == 0:
            self.vehicle.step(self.time, self.k * self.dt)
        t2 = _time.perf_counter()
        self.pavement.step(1)
        t3 = _time.perf_counter()
        self.n += 1
        self.timers["vehicle"] += t2 - t1
        self.timers["pavement"] += t3 - t2

    def step(self) -> None:
        """One coupled explicit step ``t_n -> t_{n+1}`` (:meth:`exchange` then :meth:`advance`)."""
        self.exchange()
        self.advance()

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
        self.f_now = np.array(state["f_now"], float)
        self.f_prev = np.array(state["f_prev"], float)
        self.f_vehicle = np.array(state["f_vehicle"], float)
        self.w_hist = np.array(state["w_hist"], float)
        self.n_hist = int(state["n_hist"])
