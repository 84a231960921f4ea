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
   observed order is measured in ``tests/test_coupling.py``. With rolling
   resistance or a speed profile (:mod:`cosim.tyre`), each tyre's longitudinal
   force ``fx`` (:attr:`Coupling.f_x`) is spread as ``-fx`` over the same patch
   into ``pavement.f_surface_xy``; the travel ``x(t)`` and speed ``v(t)`` come
   from the vehicle's ``speed_profile``.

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

from cosim import chatter as ch
from cosim import exchange as kx
from cosim.road import TabulatedRoad, track_of
from cosim.tyre import PAPER_PATCH_WIDTH, PAPER_SQRT_RATIO, RULES, PatchModel
from pavement import contact as pc
from pavement import kernels_contact as kc
from pavement.farfield import centroid_x
from vehicle_models.interfaces import VehicleModel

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
    speed : float or None
        Travel speed [m/s] for the roughness rate ``speed * r'(x)``. ``None``
        (default): the vehicle's own ``speed`` (the one copy of the speed); a
        number overrides it.
    vehicle_every : int
        Multi-rate exchange: the vehicle is stepped (and its inputs updated)
        every ``k`` pavement steps with ``k dt`` (0: the vehicle's
        ``step_multiple`` hint, else 1). Between communication points the
        vehicle's inputs are held (zero-order hold, first order in ``k dt``);
        the pavement still gets the contact forces every step. Measured in
        ``tests/test_coupling.py``.
    chatter_guard : bool
        Stop with :class:`cosim.chatter.ChatterError` when a tyre force
        oscillates at the communication-step frequency (:mod:`cosim.chatter`).
    """

    extrapolate: bool = True
    fe_x_range: tuple[float, float] | None = None
    speed: float | None = None
    vehicle_every: int = 0
    chatter_guard: bool = True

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
    """Direct vehicle-pavement coupling.

    Parameters
    ----------
    pavement : vehicle_models.interfaces.PavementModel
        The explicit pavement solver (its ``dt`` is the coupling step), e.g.
        :class:`pavement.explicit.ExplicitSolver`; its ``mesh`` gives the
        surface node lines ``x``, ``y``.
    contact : pavement.contact.SurfaceContact
        Load/sample operator options on the pavement surface (``outside``,
        ``n_gauss``); the weights are computed by the compiled exchange.
    vehicle : vehicle_models.interfaces.VehicleModel
        Any vehicle of either causality, through its public interface
        (``contact_xy``, ``contact_motion`` + ``set_contact_forces``, or
        ``set_surface_motion`` + ``contact_forces``).
    patch_model : cosim.tyre.PatchModel
        Patch size/shape/profile rule.
    road : cosim.road.TabulatedRoad or None
        Roughness added on top of the pavement surface (``None``: smooth);
        tabulate a :class:`cosim.road.RoadProfile` with its ``tabulated``, or
        both wheel tracks with :func:`cosim.road.two_track_table`; each contact
        reads the track of its lateral offset (``track``: left for ``y >= 0``).
    options : CouplingOptions

    Notes
    -----
    The exchange is one compiled call (:func:`cosim.exchange.exchange`) per
    step; its state lives in a few arrays whose rows the attributes
    ``f_now``, ``f_prev``, ``f_vehicle``, ``surface_z``, ``surface_vz``,
    ``road_z``, ``patch_length``, ``patch_width``, ``xy`` are views of (write into them
    in place; copy them to keep a value).

    The coupling owns ``pavement.f_surface`` during a run: each exchange
    clears only the nodes its previous exchange loaded, then spreads the new
    forces. Code that writes ``f_surface`` between steps must call
    :meth:`reset_surface_load` (``set_state`` and the static iteration do).
    """

    def __init__(self, pavement, contact, vehicle: VehicleModel, patch_model, road=None,
                 options: CouplingOptions | None = None):
        if not isinstance(contact, pc.SurfaceContact):
            raise TypeError(f"contact must be a pavement.contact.SurfaceContact, got {type(contact).__name__}")
        if not isinstance(patch_model, PatchModel):
            raise TypeError(f"patch_model must be a cosim.tyre.PatchModel, got {type(patch_model).__name__}")
        if road is not None and not isinstance(road, TabulatedRoad):
            raise TypeError(f"road must be None or a cosim.road.TabulatedRoad (RoadProfile.tabulated(x_min, x_max)),"
                            f" got {type(road).__name__}")
        self.pavement = pavement
        self.contact = contact
        self.vehicle = vehicle
        self.patch_model = patch_model
        self.road = road
        self.options = options or CouplingOptions()
        mesh = pavement.mesh
        self.fe_x_range = self.options.fe_x_range or (float(mesh.x[0]), float(mesh.x[-1]))
        self.n_contacts = n = len(vehicle.contact_names)
        k = self.options.vehicle_every or int(getattr(vehicle, "step_multiple", 1) or 1)
        self.k = max(1, int(k))
        speed = self.options.speed if self.options.speed is not None else getattr(vehicle, "speed", 0.0)
        self.speed = float(speed)
        self.tyre = vehicle.tyres()
        self.t0 = 0.0
        self.n = 0
        self.dt = float(pavement.dt)
        self.timers = {"pavement": 0.0, "vehicle": 0.0, "coupling": 0.0}
        #: the pavement's far field follows the load (boundary="farfield"): its pole is set every step
        self._moving_pole = getattr(pavement, "far_field_pole", None) is not None
        #: a moving window (pavement.window.MovingWindow): shifted between steps with the contacts
        self._window = callable(getattr(pavement, "shift_to", None))
        self._exchanged: int | None = None
        self._force_causality = vehicle.causality == "force"
        self._grid = (np.ascontiguousarray(mesh.x, dtype=float), np.ascontiguousarray(mesh.y, dtype=float))
        self._road = tuple(road.tables()) if road is not None else (np.zeros((1, 2)), np.zeros((1, 2)))
        nscr = kc.weights_scratch_size(self._grid[0].size, self._grid[1].size)[1]
        self._pf, self._pi, self._fc, self._ic, self._cp, self._scratch = kx.new_state(n, nscr)
        self._w = np.zeros(64 * max(n, 1))
        self._chatter = ch.new_guard(n)  # the contact-chatter guard's state (cosim.chatter)
        self._chatter_primed = False
        self._init_state()

    def _init_state(self) -> None:
        """Constants of the exchange state and the named views of its rows."""
        pf, pi, fc, ic = self._pf, self._pi, self._fc, self._ic
        pm, tyre, n = self.patch_model, self.tyre, self.n_contacts

        def vec(a):
            return np.broadcast_to(np.asarray(a, dtype=float), (n,))

        pf[kx.P_DT] = self.dt
        pf[kx.P_FE_LO], pf[kx.P_FE_HI] = self.fe_x_range
        pf[kx.P_ASPECT] = pm.aspect
        pf[kx.P_SHAPE_FACTOR] = pm.shape_factor
        pf[kx.P_PAPER_WIDTH] = PAPER_PATCH_WIDTH
        pf[kx.P_SQRT_RATIO] = PAPER_SQRT_RATIO
        pf[kx.P_SPEED] = self.speed
        self._init_travel()
        if self.road is not None:
            pf[kx.P_ROAD_X0], pf[kx.P_ROAD_DX] = float(self.road.x_min), float(self.road.dx)
        pi[kx.I_RULE] = RULES.index(pm.length_rule)
        pi[kx.I_NSUB_ELL], pi[kx.I_NSUB_BOWL] = kc.ELLIPSE_CELLS, kc.BOWL_CELLS
        pi[kx.I_CLIP] = 1 if self.contact.outside == "clip" else 0
        pi[kx.I_ROAD] = 0 if self.road is None else 1
        pi[kx.I_TYRE_LAW] = 1 if self._force_causality else 0
        pi[kx.I_N_CLR] = -1
        fc[kx.STIFF], fc[kx.DAMP] = vec(self.tyre.stiffness), vec(tyre.damping)
        fc[kx.PRESSURE], fc[kx.TREAD] = vec(tyre.pressure), vec(tyre.width)
        fc[kx.BOWL_C0] = 1.0
        if pm.profile == "bowl":
            c0, c1, r0 = pc.bowl_parameters(pm.shape, pm.bowl_peak_ratio, pm.bowl_radius)
            fc[kx.BOWL_C0], fc[kx.BOWL_C1], fc[kx.BOWL_R0] = c0, c1, r0
        ic[kx.SHAPE, :n] = pc.SHAPES.index(pm.shape)
        ic[kx.PROF, :n] = pc.PROFILES.index(pm.profile)
        ic[kx.NGAUSS, :n] = self.contact.n_gauss or 4
        # contact points: from the vehicle's constant offsets inside the kernel, or contact_xy(t) each step
        offsets = getattr(self.vehicle, "contact_offsets", None)
        if callable(offsets):
            off = np.asarray(offsets(), dtype=float)
            if off.shape != (n, 2):
                raise ValueError(f"vehicle.contact_offsets() has shape {off.shape}, expected ({n}, 2)")
            fc[kx.OFF_X], fc[kx.OFF_Y] = off[:, 0], off[:, 1]
            pf[kx.P_X0], pf[kx.P_Y0] = float(self.vehicle.x0), float(self.vehicle.y0)
            pi[kx.I_KINEMATIC] = 1
            lateral = off[:, 1]
        else:
            lateral = np.asarray(self.vehicle.contact_xy(0.0), dtype=float)[:, 1] - float(getattr(self.vehicle, "y0", 0.0))
        #: wheel track (row of the road table) of each contact: left (1) for a lateral offset >= 0
        self.track = track_of(lateral) if self._road[0].shape[0] > 1 else np.zeros(n, dtype=np.int64)
        ic[kx.TRACK, :n] = self.track
        #: road height under each contact at the last exchange [m] (part of ``surface_z``)
        self.road_z = fc[kx.ROAD_Z]
        self.f_now, self.f_prev, self.f_vehicle = fc[kx.F_NOW], fc[kx.F_PREV], fc[kx.F_VEH]
        self.surface_z, self.surface_vz = fc[kx.Z_SURF], fc[kx.VZ_SURF]
        self.patch_length, self.patch_width = fc[kx.LENGTH], fc[kx.WIDTH]
        self.xy = fc[kx.X:kx.Y + 1].T  # (n, 2) view of the contact points of the last exchange
        #: longitudinal force of the pavement on each tyre at the last exchange [N] (+x: along the travel)
        self.f_x = fc[kx.FX]
        self._args = None  # the kernel's arguments, built on first use (rebuilt when w grows)

    def _init_travel(self) -> None:
        """Speed profile and longitudinal tyre forces (:mod:`cosim.tyre`): switches of the exchange."""
        self._profile = getattr(self.vehicle, "speed_profile", None)
        self._rolling = float(self.patch_model.rolling_resistance)
        accel = self._profile is not None and any(a != 0.0 for a in self._profile.accelerations)
        mass = getattr(self.vehicle, "total_mass", None)
        if accel and mass is None:
            raise ValueError(f"{type(self.vehicle).__name__} has a speed profile with accelerations but no total_mass"
                             f" [kg]: the braking/traction force m a cannot be shared among its tyres")
        self._mass = float(mass) if mass is not None else 0.0
        self._longitudinal = self._rolling > 0.0 or accel
        fsx = getattr(self.pavement, "f_surface_xy", None)
        # a pavement without tangential loads (a rigid road) gets none; the tyres still get fx
        self._shear = self._longitudinal and fsx is not None
        self._fsx = fsx[0] if fsx is not None else np.zeros((1, 1))
        self._pi[kx.I_PROFILE] = 0 if self._profile is None else 1
        self._pi[kx.I_SHEAR] = 2 if self._shear else (1 if self._longitudinal else 0)
        self._travel(self.t0)

    def _travel(self, t: float) -> None:
        """The exchange's travel inputs at ``t`` (distance, speed, ``m a``, rolling) when they vary."""
        if self._longitudinal or self._profile is not None:
            kx.set_travel(self._pf, self._profile, t, self._mass, self._rolling)

    def _static_load(self) -> NDArray[np.float64]:
        """The pavement load for the static solve: ``f_surface``, or all components with tyre shear."""
        p = self.pavement
        if not self._shear or not np.any(p.f_surface_xy):  # at rest: no rolling resistance, no braking
            return p.f_surface.copy()
        f = np.zeros((3,) + tuple(p.mesh.node_shape))
        f[:2, -1] = p.f_surface_xy
        f[2, -1] = p.f_surface
        return f

    # -- geometry and exchange ---------------------------------------------
    @property
    def time(self) -> float:
        return self.t0 + self.n * self.dt

    @property
    def on_fe(self) -> NDArray[np.bool_]:
        """Whether each contact's patch (of the last exchange) lies on the finite-element pavement."""
        return self._ic[kx.ON_FE, :self.n_contacts].astype(bool)

    @property
    def n_hist(self) -> int:
        """Valid levels (0-2) of the surface-height history behind the BDF2 rate."""
        return int(self._pi[kx.I_N_HIST])

    def _kernel_args(self) -> tuple:
        if self._args is None:
            p = self.pavement
            self._args = (self._pf, self._pi, self._fc, self._ic, self._cp, self._w, self._scratch, self._grid,
                          (kc.GL_X, kc.GL_W), p.surface_uz(), p.f_surface, self._fsx, self._road)
        return self._args

    def _set_points(self, t: float) -> None:
        """Contact points at ``t`` from the vehicle's ``contact_xy`` into ``xy`` (the exchange state)."""
        self.xy[...] = self.vehicle.contact_xy(t)

    def _run(self, phase: int, predict: int) -> int:
        """One call of :func:`cosim.exchange.exchange` (growing the weight storage when needed)."""
        pi = self._pi
        pi[kx.I_PHASE] = phase
        pi[kx.I_PREDICT] = predict
        while True:
            m = kx.exchange(*self._kernel_args())
            if m >= 0:
                break
            self._w = np.zeros(2 * -m)  # more weights than room: grow and redo
            self._args = None
        if phase != 2:
            self._check_unclipped(m)
        return m

    def _check_unclipped(self, m: int) -> None:
        """With ``outside="raise"``, a patch the kernel found off the mesh: let the validating path raise its error."""
        ic, cp = self._ic, self._cp
        if not self._pi[kx.I_CLIP] and m > 0 and ic[kx.STATUS, :m].any():
            self.contact.weights(pc.Patches(cp[kx.PX, :m], cp[kx.PY, :m], cp[kx.PL, :m], cp[kx.PW, :m],
                                            shape=self.patch_model.shape, profile=self.patch_model.profile))

    def patches(self, t: float, fz: NDArray[np.float64]):
        """Patch geometry of all contacts at ``t`` for contact forces ``fz`` (the exchange's rules, in NumPy).

        Returns
        -------
        xy : ndarray (n, 2)
            Patch centres [m].
        length, width : ndarray (n,)
            Patch extents along x and y [m] (zero where ``fz <= 0``).
        on_fe : ndarray of bool (n,)
            Whether the patch centre lies on the finite-element pavement.
        """
        fz = np.asarray(fz, dtype=float)
        xy = np.asarray(self.vehicle.contact_xy(t), dtype=float)
        length, width = self.patch_model.dimensions(np.maximum(fz, 0.0), self.tyre.pressure, self.tyre.width)
        lo, hi = self.fe_x_range
        on_fe = (xy[:, 0] >= lo) & (xy[:, 0] <= hi) & (fz > 0)
        return xy, np.asarray(length, float), np.asarray(width, float), on_fe

    def weights(self) -> pc.PatchWeights | None:
        """The weights ``P`` of the last exchange as :class:`pavement.contact.PatchWeights` (copies)."""
        m = int(self._pi[kx.I_M])
        if m == 0:
            return None
        ic = self._ic
        offset = ic[kx.OFFSET, :m + 1].copy()
        mesh = self.pavement.mesh
        return pc.PatchWeights(ic[kx.IX0, :m].copy(), ic[kx.IY0, :m].copy(), ic[kx.NX, :m].copy(),
                               ic[kx.NY, :m].copy(), offset, self._w[:offset[-1]].copy(),
                               self._cp[kx.COVER, :m].copy(), (mesh.y.size, mesh.x.size))

    fast_weights = weights  # the name before the exchange had one implementation

    def _layout(self, t: float, fz_for_size: NDArray[np.float64]) -> int:
        """Contact points at ``t`` and the patches of the forces ``fz_for_size`` (static iteration)."""
        self._set_points(t)
        self._fc[kx.F_SIZE] = fz_for_size
        self._pi[kx.I_PHASE] = 0
        self._pi[kx.I_PREDICT] = 2
        while True:
            m = kx.patch_layout(*self._kernel_args()[:9])
            if m >= 0:
                break
            self._w = np.zeros(2 * -m)
            self._args = None
        self._check_unclipped(m)
        return m

    def _sample_surface(self, field: NDArray[np.float64]) -> NDArray[np.float64]:
        """Pressure-weighted mean of a surface field (nny, nnx) under each patch (0 off the pavement)."""
        out = np.zeros(self.n_contacts)
        kx.sample_field(self._ic, int(self._pi[kx.I_M]), self._w, np.ascontiguousarray(field, dtype=float), out)
        return out

    def _window_part(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        """A full-mesh field's columns of a moving window (the static solve is the full mesh's), else itself."""
        return self.pavement.columns_of(u) if self._window else u

    def _apply_pavement_load(self, fz: NDArray[np.float64]) -> None:
        """``-fz`` spread over the current patches into ``pavement.f_surface`` (static iteration)."""
        pi, fc = self._pi, self._fc
        saved = fc[kx.F_NOW].copy(), fc[kx.F_PREV].copy()
        fc[kx.F_IN] = fz
        pi[kx.I_TYRE_LAW], pi[kx.I_SHIFT], pi[kx.I_MODE] = 0, 0, 0
        kx.forces_and_spread(self._pf, pi, fc, self._ic, self._w, self.pavement.f_surface, self._fsx)
        pi[kx.I_TYRE_LAW] = 1 if self._force_causality else 0
        fc[kx.F_NOW], fc[kx.F_PREV] = saved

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
            ``static_solve(f_surface (nny, nnx)) -> (u (3, nnz, nny, nnx), reactions)``; with tyre
            shear (rolling resistance, braking) it gets all nodal forces (3, nnz, nny, nnx) instead
            using the *dynamic* model's moduli (the hand-over must be an
            equilibrium of the dynamic model).
        """
        t = self.time
        self._travel(t)  # the start's rolling resistance and braking (the vehicle rolls at v(t) > 0)
        zs = np.zeros(self.n_contacts)
        if self.road is not None:
            zs += self.road.height(np.asarray(self.vehicle.contact_xy(t))[:, 0], self.track)
        forces = np.asarray(self.vehicle.static_equilibrium(zs), dtype=float)
        history: list[float] = []
        u = reactions = None
        change = math.inf
        it = 0
        for it in range(1, max_iterations + 1):
            self._layout(t, forces)
            self._apply_pavement_load(forces)
            u, reactions = static_solve(self._static_load())
            zs = self._sample_surface(self._window_part(u)[2, -1])
            if self.road is not None:
                self.road_z[:] = self.road.height(self.xy[:, 0], self.track)
                zs += self.road_z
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
        self._layout(t, forces)
        self._apply_pavement_load(forces)
        u, reactions = static_solve(self._static_load())
        # the explicit solver derives the boundary reactions of u itself (absorbing) or has the supports (fixed)
        self.pavement.set_initial_state(u, None)
        self.reset_chatter_guard()
        self.f_now[:] = forces
        self.f_prev[:] = forces
        self.surface_z[:] = zs
        return StaticCouplingResult(forces=forces.copy(), surface_z=zs.copy(), iterations=it, change=change, u=u, reactions=reactions, history=history)

    # -- time stepping -------------------------------------------------------
    def _vehicle_mode(self, n: int, on_step: bool) -> int:
        """Force handed to a force-causality vehicle: 0 keep, 1 ``F_n``, 2 the midpoint extrapolation."""
        if not on_step:
            return 0
        if self.options.extrapolate and n > 0 and self.k == 1:
            return 2
        return 1

    def exchange(self) -> None:
        """Contact exchange at the current time ``t_n`` (idempotent within a step).

        Computes the patches, the surface motion, the contact forces ``F_n``,
        applies ``-F_n`` to the pavement and the (extrapolated) force to the
        vehicle, in one compiled call (:func:`cosim.exchange.exchange`; two for
        a motion-causality vehicle, which computes its forces in between).
        After it, :attr:`f_now` and the vehicle outputs describe ``t_n``.
        """
        n = self.n
        if self._exchanged == n:
            return
        tc = _time.perf_counter()
        veh, fc, pi = self.vehicle, self._fc, self._pi
        t = self.t0 + n * self.dt
        on_step = n % self.k == 0
        self._pf[kx.P_T] = t
        self._travel(t)
        if not pi[kx.I_KINEMATIC]:
            self._set_points(t)
        pi[kx.I_SHIFT] = 1 if (n > 0 or self._exchanged is not None) else 0
        # patch size from the force predicted at t_n (linear extrapolation: second order)
        predict = 1 if n > 1 else 0
        if self._force_causality:
            z, vz = veh.contact_motion()
            fc[kx.Z_TYRE] = z
            fc[kx.VZ_TYRE] = vz
            pi[kx.I_MODE] = self._vehicle_mode(n, on_step)
            self._run(0, predict)
            if on_step:
                veh.set_contact_forces(self.f_vehicle)
        else:
            self._run(1, predict)
            if on_step:
                veh.set_surface_motion(self.surface_z.copy(), self.surface_vz.copy())
            fc[kx.F_IN] = veh.contact_forces()
            pi[kx.I_MODE] = 1
            self._run(2, predict)
        self._exchanged = n
        if on_step and self.options.chatter_guard:
            self._check_chatter(t)
        self.timers["coupling"] += _time.perf_counter() - tc

    def _check_chatter(self, t: float) -> None:
        """The contact-chatter guard at a communication point (:mod:`cosim.chatter`); raises ChatterError."""
        if not self._chatter_primed:
            ch.prime(self._chatter, self.f_now)
            self._chatter_primed = True
            return
        i = ch.chatter_update(self.f_now, self._chatter, ch.N_GROWING, ch.N_TOGGLING, ch.N_RUNAWAY)
        if i >= 0:
            check = getattr(self.pavement, "check_health", None)
            if callable(check):  # a pavement that blew up is the cause: its own diagnosis (InstabilityError) first
                check()
            err = ch.diagnosis(i, self._chatter, name=self.vehicle.contact_names[i], time=t, h=self.k * self.dt,
                               dt=self.dt, k=self.k, stiffness=float(np.asarray(self.tyre.stiffness)[i]),
                               causality=self.vehicle.causality)
            logger.error("%s", err)
            raise err

    def reset_chatter_guard(self) -> None:
        """Forget the force history of the chatter guard (after a restored state or a new initial state)."""
        self._chatter[...] = 0.0
        self._chatter_primed = False

    def advance(self) -> None:
        """Advance vehicle and pavement ``t_n -> t_{n+1}`` with the forces of :meth:`exchange`."""
        self.exchange()
        t1 = _time.perf_counter()
        if self.n % self.k == 0:
            self.vehicle.step(self.time, self.k * self.dt)
        t2 = _time.perf_counter()
        if self._moving_pole:
            self.pavement.far_field_pole = centroid_x(self.xy, self.f_now, self.pavement.far_field_pole)
        self.pavement.step(1)
        if self._window:
            self._shift_window()
        t3 = _time.perf_counter()
        self.n += 1
        self.timers["vehicle"] += t2 - t1
        self.timers["pavement"] += t3 - t2

    def _shift_window(self) -> None:
        """Move a moving window with the contacts of the last exchange (hysteresis in the window).

        The window moves the surface loads with the nodes; its grid changes, so the exchange's grid
        and its list of loaded nodes are renewed (the next exchange clears the whole surface load).
        """
        xs = self.xy[:, 0]
        if self.pavement.shift_to(float(xs.max()), float(xs.min())):
            self._refresh_grid()

    def _refresh_grid(self) -> None:
        mesh = self.pavement.mesh
        self._grid = (np.ascontiguousarray(mesh.x, dtype=float), np.ascontiguousarray(mesh.y, dtype=float))
        self._args = None
        self.reset_surface_load()

    def step(self) -> None:
        """One coupled explicit step ``t_n -> t_{n+1}`` (:meth:`exchange` then :meth:`advance`)."""
        self.exchange()
        self.advance()

    def reset_surface_load(self) -> None:
        """Forget which surface nodes were loaded: the next exchange clears the whole ``f_surface``."""
        self._pi[kx.I_N_CLR] = -1

    def pavement_load_total(self) -> float:
        """Sum of the vertical nodal loads currently applied to the pavement [N]."""
        return float(self.pavement.f_surface.sum())

    # -- checkpoint state -----------------------------------------------------
    def get_state(self) -> dict[str, np.ndarray]:
        fc = self._fc
        return {
            "n": np.array(self.n),
            "t0": np.array(self.t0),
            "dt": np.array(self.dt),
            "f_now": self.f_now.copy(),
            "f_prev": self.f_prev.copy(),
            "f_vehicle": self.f_vehicle.copy(),
            "w_hist": np.stack([fc[kx.HIST0], fc[kx.HIST1]]),
            "n_hist": np.array(self.n_hist),
        }

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        if float(state["dt"]) != self.dt:
            raise ValueError(f"checkpoint dt={float(state['dt'])!r} differs from the solver's dt={self.dt!r}")
        self.n = int(state["n"])
        self.t0 = float(state["t0"])
        self.reset_surface_load()  # the restored surface load was not written by this object
        self.reset_chatter_guard()
        self._args = None  # the pavement's arrays may have been replaced
        if self._window:
            self._refresh_grid()  # the restored window may stand elsewhere
        fc = self._fc
        self.f_now[:] = state["f_now"]
        self.f_prev[:] = state["f_prev"]
        self.f_vehicle[:] = state["f_vehicle"]
        fc[kx.HIST0], fc[kx.HIST1] = np.asarray(state["w_hist"], float)
        self._pi[kx.I_N_HIST] = int(state["n_hist"])
