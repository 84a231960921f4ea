"""Exudyn vehicles for the coupling (the only module that speaks Exudyn).

All classes implement :class:`vehicle_models.interfaces.VehicleModel` with causality
``"force"``: the coupling master computes the tyre forces from
:meth:`contact_motion` and hands them back with :meth:`set_contact_forces`;
the vehicle applies them as loads at the contact points and advances one
coupling step with :meth:`step`.

Models
------
:class:`ExudynQuarterCar`
    Two ``Mass1D`` bodies joined by an Exudyn ``CoordinateSpringDamper``
    (independent of our matrix assembly: the NumPy :class:`QuarterCar` and the
    :class:`LinearSystem` matrices are checked against it), or, with
    ``formulation="generic"``, the same matrix model as the trucks.
:class:`ExudynHalfTruck`
    Pitch-plane left half of a two-axle truck: body bounce + pitch, two
    unsprung masses; contacts ``("front", "rear_outer", "rear_inner")``.
:class:`ExudynTruck`
    Full two-axle truck: body bounce, pitch and roll on two rigid beam axles
    (bounce + roll each), one spring-dashpot at each axle end; single front
    tyres and dual rear tyres give six contacts ``("front_left",
    "front_right", "rear_left_outer", "rear_left_inner", "rear_right_inner",
    "rear_right_outer")``.

The half truck and the truck are one Exudyn ``ObjectGenericODE2`` on one
``NodeGenericODE2`` carrying the small-angle linear model of
:mod:`vehicle_models.params` (``M``, ``C``, ``K``): longitudinal motion is
kinematic, so the only rigid-body rotations are milliradian pitch and roll,
and a rigid body with joints would add constraint equations and
trigonometric kinematics for a change of order ``1e-6`` of the sag. The
static equilibrium computed by :meth:`LinearSystem.static_equilibrium` is then
the exact equilibrium of the Exudyn model. The contact forces mapped to the
axle coordinates (``B^T fz``) enter as the object's
``forceVector``, one ``SetObjectParameter`` call per coupling step (measured
cheaper than one ``LoadCoordinate`` per axle coordinate); gravity is a set of
constant ``LoadCoordinate`` loads.

Longitudinal motion and braking
-------------------------------
The travel is kinematic: ``x0 + speed t``, or ``x0 + distance(t)`` of a
:class:`vehicle_models.travel.SpeedProfile`. With a profile, the prescribed
acceleration ``a`` of each step (at its midpoint; constant per profile
segment) loads the body pitch with the couple ``-m a h`` of the ground forces
``m a`` and the d'Alembert force at the mass centre (``cg_height`` ``h``;
:meth:`LinearSystem.longitudinal_load`), added to the object's force vector:
braking pitches the nose down and moves ``m |a| h / L`` of load to the front
axle. The static equilibrium includes the couple of the start's acceleration.

Time stepping
-------------
One ``MainSolverExplicit`` is initialised once; each :meth:`step` sets the
solver's ``currentTime``/``endTime`` (and the step size when ``dt`` changes)
and calls ``SolveSteps``, which takes exactly one step. The default
integrator is classical Runge-Kutta ``RK44`` (4th order): the vehicle
frequencies are 1-15 Hz, so at coupling steps of 1e-5-5e-5 s any scheme is
accurate; RK44 costs about 1 us more per step than ``ExplicitMidpoint`` and is
exact enough that the coupling lag, not the vehicle integrator, sets the
error. The contact forces are held constant over the step (the master may
extrapolate them). Explicit Runge-Kutta keeps no history, so the state
``(q, q', fz, t)`` restores a run bit for bit.

Outputs (:meth:`outputs`)
-------------------------
``cg_z`` vertical displacement of the body mass centre from its static
equilibrium (set by :meth:`static_equilibrium`; before that, from the
reference configuration) [m]; ``cg_vz`` [m/s]; ``cg_az`` [m/s^2] from the
equations of motion with the current state and the forces of the last step;
``pitch`` [rad] (positive nose down) and ``roll`` [rad] (positive left side
up), like ``cg_z`` changes from the static equilibrium (e.g. the EQ1168G1's
static pitch of about 1.85 mrad on the compliant pavement is not in them),
both 0 for planar models; and the unsprung displacements from their
static positions: ``unsprung_z`` (quarter car), ``front_axle_z``,
``rear_axle_z`` (half truck, truck), ``front_axle_roll``,
``rear_axle_roll`` (truck).
"""

from __future__ import annotations

import logging

import exudyn as exu
import numpy as np
from exudyn.itemInterface import (
    CoordinateSpringDamper,
    LoadCoordinate,
    MarkerNodeCoordinate,
    Mass1D,
    Node1D,
    NodeGenericODE2,
    ObjectGenericODE2,
)
from numpy.typing import NDArray

from .interfaces import CausalityError, TyreSet
from .travel import SpeedProfile

from .params import (
    HalfTruckParams,
    LinearSystem,
    QuarterCarParams,
    TruckParams,
    eq1168g1,
    half_truck,
    quarter_car_default,
)

__all__ = ["ExudynQuarterCar", "ExudynHalfTruck", "ExudynTruck", "EXPLICIT_INTEGRATORS"]

logger = logging.getLogger(__name__)

EXPLICIT_INTEGRATORS = ("RK44", "ExplicitMidpoint", "RK33", "ExplicitEuler")
"""Exudyn explicit integrators accepted by ``integrator=`` (fixed step, no history)."""

_INITIAL_DT = 2.0e-5  # placeholder step size until the first step() call


def _simulation_settings(integrator: str, dt: float) -> exu.SimulationSettings:
    """Settings for one-step-per-call driving: no files, no sensors, no output."""
    ss = exu.SimulationSettings()
    ti = ss.timeIntegration
    ti.solverType = getattr(exu.DynamicSolverType, integrator)
    ti.numberOfSteps = 1
    ti.startTime = 0.0
    ti.endTime = dt
    ti.automaticStepSize = False
    ti.verboseMode = 0
    ti.explicit.computeEndOfStepAccelerations = False
    ss.solution.file.write = False
    ss.solution.file.writeInitialValues = False
    ss.solution.sensors.active = False
    ss.show.globalTimers = False
    ss.show.computationTime = False
    return ss


class _ExudynVehicle:
    """Common machinery: one Exudyn system driven one coupling step per call.

    Subclasses build the Exudyn items in :meth:`_build` and map the contact
    forces to loads in :meth:`_apply_forces`; everything else works on the
    :class:`LinearSystem` that describes the same model.
    """

    causality = "force"
    _output_map: tuple[tuple[str, int], ...] = ()

    def __init__(self, system: LinearSystem, *, speed: float, x0: float, y0: float,
                 integrator: str, speed_profile: SpeedProfile | None = None) -> None:
        if integrator not in EXPLICIT_INTEGRATORS:
            raise ValueError(f"integrator = {integrator!r} is not one of {list(EXPLICIT_INTEGRATORS)}")
        if speed_profile is not None and not isinstance(speed_profile, SpeedProfile):
            raise TypeError(f"speed_profile must be a vehicle_models.travel.SpeedProfile or None, "
                            f"got {type(speed_profile).__name__}")
        self.system = system
        #: prescribed travel v(t) (None: constant ``speed``); ``speed`` is then v(0)
        self.speed_profile = speed_profile
        self.speed = float(speed) if speed_profile is None else speed_profile.speed(0.0)
        #: total mass [kg] (the coupling's braking/traction force is this mass times the acceleration)
        self.total_mass = float(system.total_mass)
        self.x0 = float(x0)
        self.y0 = float(y0)
        self.integrator = integrator
        self.contact_names: tuple[str, ...] = system.contact_names
        n, nc = system.n_dofs, system.n_contacts
        self._n, self._nc = n, nc
        self._B = np.ascontiguousarray(system.contact_matrix)
        self._offsets = np.ascontiguousarray(system.contact_offsets, dtype=float)
        self._shift = np.zeros(2)
        self._Bt = np.ascontiguousarray(system.contact_matrix.T)
        self._fz = np.zeros(nc)
        self._q_ref = np.zeros(n)
        # generalised force of the prescribed longitudinal acceleration (LinearSystem.longitudinal_load)
        self._accel = 0.0
        self._q_long = np.zeros(n)
        # cg acceleration row: a_b = r.(f_g + B^T fz - K q - C v), r = row of M^-1
        minv_row = np.linalg.inv(system.mass)[system.body_index]
        self._acc_g = float(minv_row @ system.gravity_force)
        self._acc_f = minv_row @ system.contact_matrix.T
        self._acc_q = minv_row @ system.stiffness
        self._acc_v = minv_row @ system.damping
        self._acc_long = minv_row

        self._sc = exu.SystemContainer()
        self._mbs = self._sc.AddSystem()
        self._build()
        self._mbs.Assemble()
        self._ss = _simulation_settings(integrator, _INITIAL_DT)
        self._solver = exu.MainSolverExplicit()
        self._solver.InitializeSolver(self._mbs, self._ss)
        self._it = self._solver.it
        self._dt = _INITIAL_DT
        self._t = 0.0
        sd = self._mbs.systemData
        # views into Exudyn's current state (valid while the solver is not re-initialised)
        self._q = sd.GetODE2Coordinates(configuration=exu.ConfigurationType.Current, copy=False)
        self._v = sd.GetODE2Coordinates_t(configuration=exu.ConfigurationType.Current, copy=False)
        if self._q.shape != (n,):
            raise RuntimeError(f"Exudyn system has {self._q.shape} ODE2 coordinates, the model {n}")
        self._apply_forces(self._fz)

    # ------------------------------------------------------------------ hooks
    def _build(self) -> None:
        """Default: one GenericODE2 object with the model matrices.

        Gravity: constant ``LoadCoordinate`` per loaded coordinate; contact
        forces: the object's ``forceVector = B^T fz``, set once per step.
        """
        s, mbs = self.system, self._mbs
        n = s.n_dofs
        self._node = mbs.AddNode(NodeGenericODE2(
            referenceCoordinates=[0.0] * n, initialCoordinates=[0.0] * n,
            initialCoordinates_t=[0.0] * n, numberOfODE2Coordinates=n))
        self._fvec = np.zeros(n)
        self._obj = mbs.AddObject(ObjectGenericODE2(
            nodeNumbers=[self._node], massMatrix=np.array(s.mass), stiffnessMatrix=np.array(s.stiffness),
            dampingMatrix=np.array(s.damping), forceVector=self._fvec.tolist()))
        for i, fg in enumerate(s.gravity_force):
            if fg != 0.0:
                marker = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=self._node, coordinate=i))
                mbs.AddLoad(LoadCoordinate(markerNumber=marker, load=float(fg)))

    def _apply_forces(self, fz: NDArray[np.float64]) -> None:
        np.dot(self._Bt, fz, out=self._fvec)
        if self.speed_profile is not None:
            self._fvec += self._q_long
        self._push_forces()

    def _set_acceleration(self, a: float) -> bool:
        """Set the prescribed longitudinal acceleration [m/s^2]; True if it changed."""
        if a == self._accel:
            return False
        self._accel = a
        self._q_long[:] = self.system.longitudinal_load(a)
        return True

    @property
    def acceleration(self) -> float:
        """The longitudinal acceleration the vehicle's pitch load currently uses [m/s^2]."""
        return self._accel

    def _push_forces(self) -> None:
        """Hand ``fvec`` (already ``B^T fz``) to Exudyn."""
        self._mbs.SetObjectParameter(self._obj, "forceVector", self._fvec)

    # ------------------------------------------------------------------ VehicleModel protocol
    def initialize(self, start_time: float) -> None:
        """Set the solver clock to ``start_time`` [s] (the solver itself is ready at construction)."""
        self._t = float(start_time)
        self._it.currentTime = self._t
        self._it.endTime = self._t

    def contact_offsets(self) -> NDArray[np.float64]:
        """Contact points relative to the reference point ``(x0 + speed t, y0)``, ``(n, 2)`` [m] (a copy).

        ``contact_xy(t)`` is ``offsets + (x0 + speed t, y0)``: the coupling's compiled exchange
        computes the points itself from these constants.
        """
        return self._offsets.copy()

    def contact_xy(self, t: float) -> NDArray[np.float64]:
        # one array operation: this runs every step on cold caches (after the pavement step)
        sh = self._shift
        sh[0] = self.x0 + (self.speed * t if self.speed_profile is None else self.speed_profile.distance(t))
        sh[1] = self.y0
        return self._offsets + sh

    def tyres(self) -> TyreSet:
        return self.system.tyres

    def contact_motion(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return self._B @ self._q, self._B @ self._v

    def set_contact_forces(self, fz: NDArray[np.float64]) -> None:
        fz = np.asarray(fz, dtype=float)
        if fz.shape != (self._nc,):
            raise ValueError(f"fz has shape {fz.shape}, expected ({self._nc},)")
        self._fz[:] = fz
        self._apply_forces(self._fz)

    def set_surface_motion(self, z: NDArray[np.float64], vz: NDArray[np.float64]) -> None:
        raise CausalityError.for_force_vehicle(self)

    def contact_forces(self) -> NDArray[np.float64]:
        """The contact forces last set [N] (the tyre law lives in the coupling)."""
        return self._fz.copy()

    def static_equilibrium(self, surface_z: NDArray[np.float64]) -> NDArray[np.float64]:
        """Rest on ``surface_z``; with a speed profile, under the pitch load of ``a`` at the current time.

        The steady state of the vehicle at its start: a braking start (``a(t_0) < 0``) is in
        equilibrium with its nose-down pitch and the front axle carrying ``m |a| h / L`` more.
        """
        extra = None
        if self.speed_profile is not None:
            self._set_acceleration(self.speed_profile.acceleration(self._t))
            extra = self._q_long
        q, fz = self.system.static_equilibrium(surface_z, extra_force=extra)
        self._write_state(q, np.zeros(self._n))
        self._q_ref[:] = q
        self.set_contact_forces(fz)
        logger.debug("%s static equilibrium: fz = %s N", type(self).__name__, fz)
        return fz.copy()

    def set_initial_state(self, q: NDArray[np.float64], v: NDArray[np.float64] | None = None) -> None:
        """Put the model at coordinates ``q`` (order of ``system.dof_names``) and velocities ``v``."""
        q = np.asarray(q, dtype=float)
        v = np.zeros(self._n) if v is None else np.asarray(v, dtype=float)
        self._write_state(q, v)

    def _write_state(self, q: NDArray[np.float64], v: NDArray[np.float64]) -> None:
        if q.shape != (self._n,) or v.shape != (self._n,):
            raise ValueError(f"state shapes {q.shape}, {v.shape}; expected ({self._n},)")
        sd = self._mbs.systemData
        for cfg in (exu.ConfigurationType.Initial, exu.ConfigurationType.Current):
            sd.SetODE2Coordinates(q.tolist(), configuration=cfg)
            sd.SetODE2Coordinates_t(v.tolist(), configuration=cfg)

    def step(self, t: float, dt: float) -> None:
        it = self._it
        if dt != self._dt:
            if not dt > 0.0:
                raise ValueError(f"dt = {dt!r} must be > 0")
            it.maxStepSize = dt
            it.currentStepSize = dt
            it.initialStepSize = dt
            self._dt = dt
        if t != self._t:  # the solver's clock is already at t after an uninterrupted step
            it.currentTime = t
        if self.speed_profile is not None and self._set_acceleration(self.speed_profile.acceleration(t + 0.5 * dt)):
            self._apply_forces(self._fz)  # the pitch load of this step's acceleration (constant per segment)
        self._t = t + dt
        it.endTime = self._t
        self._solver.SolveSteps(self._mbs, self._ss)

    def outputs(self) -> dict[str, float]:
        s, q, v = self.system, self._q, self._v
        ib = s.body_index
        a = self._acc_g + self._acc_f @ self._fz - self._acc_q @ q - self._acc_v @ v
        if self.speed_profile is not None:
            a += self._acc_long @ self._q_long
        out = {
            "cg_z": float(q[ib] - self._q_ref[ib]),
            "cg_vz": float(v[ib]),
            "cg_az": float(a),
            "pitch": 0.0 if s.pitch_index is None else float(q[s.pitch_index] - self._q_ref[s.pitch_index]),
            "roll": 0.0 if s.roll_index is None else float(q[s.roll_index] - self._q_ref[s.roll_index]),
        }
        for name, i in self._output_map:
            out[name] = float(q[i] - self._q_ref[i])
        return out

    def coordinates(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Copies of the coordinates and velocities (order of ``system.dof_names``)."""
        return self._q.copy(), self._v.copy()

    def get_state(self) -> dict[str, NDArray[np.float64]]:
        return {"q": self._q.copy(), "v": self._v.copy(), "fz": self._fz.copy(),
                "q_ref": self._q_ref.copy(), "t": np.array([self._t])}

    def set_state(self, state: dict[str, NDArray[np.float64]]) -> None:
        self._write_state(np.asarray(state["q"], dtype=float), np.asarray(state["v"], dtype=float))
        self._q_ref[:] = state["q_ref"]
        self.set_contact_forces(np.asarray(state["fz"], dtype=float))
        self._t = float(state["t"][0])
        self._it.currentTime = self._t
        self._it.endTime = self._t

    def terminate(self) -> None:
        """Release the Exudyn system (the object is unusable afterwards)."""
        if self._sc is not None:
            self._q = self._v = None  # drop the views before the memory goes
            self._sc.Reset()
            self._sc = None


class ExudynQuarterCar(_ExudynVehicle):
    """Exudyn two-mass quarter car (coordinates ``(z_s, z_u)``).

    Parameters
    ----------
    params : QuarterCarParams, optional
        Default :func:`~vehicle_models.params.quarter_car_default`.
    speed : float
        Forward speed [m/s].
    x0, y0 : float
        Contact-point position at ``t = 0`` [m].
    integrator : str
        One of :data:`EXPLICIT_INTEGRATORS` (default ``"RK44"``).
    formulation : {"mass1d", "generic"}
        ``Mass1D`` + ``CoordinateSpringDamper`` + ``LoadCoordinate`` items
        (default), or one ``GenericODE2`` object with the matrices.
    speed_profile : SpeedProfile, optional
        Prescribed ``v(t)`` (contact at ``x0 + distance(t)``); a quarter car has no pitch, so the
        acceleration loads nothing on it (the coupling still gives its tyre the longitudinal force).
    """

    _output_map = (("unsprung_z", 1),)

    def __init__(self, params: QuarterCarParams | None = None, *, speed: float = 0.0, x0: float = 0.0,
                 y0: float = 0.0, integrator: str = "RK44", formulation: str = "mass1d",
                 speed_profile: SpeedProfile | None = None) -> None:
        if formulation not in ("mass1d", "generic"):
            raise ValueError(f"formulation = {formulation!r} is not one of ['generic', 'mass1d']")
        self.params = params if params is not None else quarter_car_default()
        self.formulation = formulation
        super().__init__(self.params.linear_system(), speed=speed, x0=x0, y0=y0, integrator=integrator,
                         speed_profile=speed_profile)

    def _build(self) -> None:
        if self.formulation == "generic":
            super()._build()
            return
        p, mbs = self.params, self._mbs
        g = p.gravity
        ns = mbs.AddNode(Node1D(referenceCoordinates=[0.0], initialCoordinates=[0.0], initialVelocities=[0.0]))
        nu = mbs.AddNode(Node1D(referenceCoordinates=[0.0], initialCoordinates=[0.0], initialVelocities=[0.0]))
        mbs.AddObject(Mass1D(mass=p.sprung_mass, nodeNumber=ns))
        mbs.AddObject(Mass1D(mass=p.unsprung_mass, nodeNumber=nu))
        ms_ = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=ns, coordinate=0))
        mu_ = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=nu, coordinate=0))
        mbs.AddObject(CoordinateSpringDamper(markerNumbers=[mu_, ms_], stiffness=p.suspension_stiffness,
                                             damping=p.suspension_damping, offset=0.0))
        mbs.AddLoad(LoadCoordinate(markerNumber=ms_, load=-p.sprung_mass * g))
        mbs.AddLoad(LoadCoordinate(markerNumber=mu_, load=-p.unsprung_mass * g))
        self._tyre_load = mbs.AddLoad(LoadCoordinate(markerNumber=mu_, load=0.0))

    def _apply_forces(self, fz: NDArray[np.float64]) -> None:
        if self.formulation == "generic":
            super()._apply_forces(fz)
        else:
            self._mbs.SetLoadParameter(self._tyre_load, "load", float(fz[0]))

    def natural_frequencies(self, ground_stiffness: float | None = None) -> NDArray[np.float64]:
        """Undamped eigenfrequencies [Hz] of the linear model, tyre in contact."""
        return self.system.natural_frequencies(ground_stiffness)[0]


class ExudynHalfTruck(_ExudynVehicle):
    """Pitch-plane half truck (coordinates ``(z_b, theta_b, z_f, z_r)``).

    Parameters
    ----------
    params : HalfTruckParams, optional
        Default :func:`~vehicle_models.params.half_truck` ``("standard")``.
    speed : float
        Forward speed [m/s].
    x0 : float
        Front-axle position at ``t = 0`` [m].
    y0 : float
        Lateral position of the vehicle centreline [m]; the contacts sit at
        the left wheel positions ``y0 + front_y`` and ``y0 + rear_y +- dual/2``.
    integrator : str
        One of :data:`EXPLICIT_INTEGRATORS`.
    speed_profile : SpeedProfile, optional
        Prescribed ``v(t)`` instead of the constant ``speed`` (contacts at ``x0 + distance(t)``;
        the acceleration loads the body pitch, :meth:`LinearSystem.longitudinal_load`).
    """

    _output_map = (("front_axle_z", 2), ("rear_axle_z", 3))

    def __init__(self, params: HalfTruckParams | None = None, *, speed: float = 0.0, x0: float = 0.0,
                 y0: float = 0.0, integrator: str = "RK44", speed_profile: SpeedProfile | None = None) -> None:
        self.params = params if params is not None else half_truck("standard")
        super().__init__(self.params.linear_system(), speed=speed, x0=x0, y0=y0, integrator=integrator,
                         speed_profile=speed_profile)


class ExudynTruck(_ExudynVehicle):
    """Full two-axle truck (coordinates ``(z_b, theta_b, phi_b, z_f, phi_f, z_r, phi_r)``).

    Unsprung masses are two rigid beam axles with bounce and roll (the
    EQ1168G1 has beam axles on leaf springs): the springs sit at the spring
    seats (``spring_track``), the tyres at the wheel positions, so axle roll
    couples the two sides as on the real truck.

    Parameters
    ----------
    params : TruckParams, optional
        Default :func:`~vehicle_models.params.eq1168g1` ``("standard")``.
    speed : float
        Forward speed [m/s].
    x0 : float
        Front-axle position at ``t = 0`` [m].
    y0 : float
        Lateral position of the vehicle centreline [m].
    integrator : str
        One of :data:`EXPLICIT_INTEGRATORS`.
    speed_profile : SpeedProfile, optional
        Prescribed ``v(t)`` instead of the constant ``speed`` (contacts at ``x0 + distance(t)``;
        the acceleration loads the body pitch, :meth:`LinearSystem.longitudinal_load`).
    """

    _output_map = (("front_axle_z", 3), ("front_axle_roll", 4), ("rear_axle_z", 5), ("rear_axle_roll", 6))

    def __init__(self, params: TruckParams | None = None, *, speed: float = 0.0, x0: float = 0.0,
                 y0: float = 0.0, integrator: str = "RK44", speed_profile: SpeedProfile | None = None) -> None:
        self.params = params if params is not None else eq1168g1("standard")
        super().__init__(self.params.linear_system(), speed=speed, x0=x0, y0=y0, integrator=integrator,
                         speed_profile=speed_profile)
