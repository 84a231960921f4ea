"""One-way (indirect) coupling: the vehicle on a rigid road, its tyre forces replayed on the pavement.

The paper argues against this method; ``[coupling] mode = "one_way"`` runs it so
that a study can *measure* the coupling effect (``coupling.mode = ["direct",
"one_way"]`` as an axis) instead of asserting it.

Phase 1 (:func:`record_rigid_road`)
    The vehicle runs through the normal :class:`cosim.master.Coupling` on a
    :class:`RigidSurface`: the same mesh lines, patches, tyre law, road
    roughness and force extrapolation, but a surface that never moves. Every
    step's contact forces ``F_n`` (N), contact points and vehicle outputs are
    recorded (:class:`RigidRoadRecord`).
Phase 2 (the run)
    :class:`ReplayVehicle` stands in for the vehicle: a motion-causality
    vehicle whose ``contact_forces`` are the recorded ``F_n`` whatever the
    pavement does, so the coupling master is unchanged and the pavement
    receives ``-F_n`` spread over the patches. Its ``outputs`` are the
    recorded ones (``cg_z`` etc. of the rigid-road run), so the study metrics
    of a one-way run describe the vehicle as the indirect method sees it.

Phase 1 runs lazily, on the first call that needs the record (the static start
or the first exchange), so building a simulation stays cheap.
"""

from __future__ import annotations

import logging
import time as _time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

logger = logging.getLogger(__name__)

__all__ = ["RigidSurface", "RigidRoadRecord", "record_rigid_road", "ReplayVehicle"]


class RigidSurface:
    """A pavement stand-in that never moves (``u_z = 0`` on the whole surface).

    Parameters
    ----------
    mesh : pavement.mesh.LayeredMesh
        Gives the surface node lines ``x`` (nnx,), ``y`` (nny,) [m] on which the patches are laid out.
    dt : float
        Time step [s] (the one of the pavement the forces will be replayed on).
    """

    def __init__(self, mesh, dt: float) -> None:
        if not dt > 0.0:
            raise ValueError(f"dt={dt!r} must be > 0 s")
        self.mesh = mesh
        self._dt = float(dt)
        shape = (np.asarray(mesh.y).size, np.asarray(mesh.x).size)
        self._uz = np.zeros(shape)
        #: nodal loads the coupling spreads (nny, nnx) [N]; they move nothing
        self.f_surface = np.zeros(shape)

    @property
    def dt(self) -> float:
        """Time step [s]."""
        return self._dt

    def surface_uz(self) -> NDArray[np.float64]:
        """Surface displacement (nny, nnx) [m]: zeros."""
        return self._uz

    def step(self, n: int = 1) -> None:
        """Nothing moves."""

    def energies(self) -> dict[str, float]:
        return {}


@dataclass(frozen=True)
class RigidRoadRecord:
    """Time histories of the vehicle on the rigid road, at the steps ``t_n = t0 + n dt``, ``n = 0..n_steps``.

    Attributes
    ----------
    t0, dt : float
        Start time and step [s].
    forces : ndarray (n_steps + 1, n_contacts)
        Contact force ``F_n`` of each tyre [N], positive up (what the pavement receives, negated).
    xy : ndarray (n_steps + 1, n_contacts, 2)
        Contact points [m].
    output_names : tuple of str
        Names of the vehicle outputs.
    outputs : ndarray (n_steps + 1, n_outputs)
        Vehicle outputs after each exchange [SI].
    """

    t0: float
    dt: float
    forces: NDArray[np.float64]
    xy: NDArray[np.float64]
    output_names: tuple[str, ...]
    outputs: NDArray[np.float64]

    @property
    def n_steps(self) -> int:
        return self.forces.shape[0] - 1


def record_rigid_road(vehicle, contact, patch_model, road, mesh, dt: float, n_steps: int, *,
                      vehicle_every: int = 1, static_start: bool = True) -> RigidRoadRecord:
    """Phase 1: run ``vehicle`` on a rigid road for ``n_steps`` steps of ``dt`` and record its tyre forces.

    Parameters
    ----------
    vehicle : vehicle_models.interfaces.VehicleModel
        The real vehicle (either causality); it is left at the end of the run.
    contact : pavement.contact.SurfaceContact
    patch_model : cosim.tyre.PatchModel
    road : cosim.road.TabulatedRoad or None
        Roughness on the rigid surface.
    mesh : pavement.mesh.LayeredMesh
        The pavement mesh (surface node lines; the finite-element x-range).
    dt : float
        Step [s], > 0.
    n_steps : int
        Steps recorded after ``t0 = 0`` (>= 0).
    vehicle_every : int
        Multi-rate exchange of the vehicle (FMU ``step_multiple``), as in the direct run.
    static_start : bool
        Start from the vehicle's static equilibrium on the (rough) rigid road, as ``[static] enabled``
        does on the pavement; ``False``: the equilibrium on a flat surface (the run without a static start).

    Returns
    -------
    RigidRoadRecord
    """
    from cosim.master import Coupling, CouplingOptions

    if not (isinstance(n_steps, (int, np.integer)) and n_steps >= 0):
        raise ValueError(f"n_steps={n_steps!r} must be an integer >= 0")
    wall0 = _time.perf_counter()
    rigid = RigidSurface(mesh, dt)
    c = Coupling(rigid, contact, vehicle, patch_model, road,
                 CouplingOptions(fe_x_range=(float(mesh.x[0]), float(mesh.x[-1])), vehicle_every=vehicle_every))
    n = c.n_contacts
    zs = np.zeros(n)
    if static_start and road is not None:
        zs += road.height(np.asarray(vehicle.contact_xy(c.time), float)[:, 0])
    f0 = np.asarray(vehicle.static_equilibrium(zs), float)
    c.f_now[:] = f0
    c.f_prev[:] = f0
    names = tuple(vehicle.outputs().keys())
    forces = np.empty((n_steps + 1, n))
    xy = np.empty((n_steps + 1, n, 2))
    outs = np.empty((n_steps + 1, len(names)))
    for k in range(n_steps + 1):
        c.exchange()
        forces[k] = c.f_now
        xy[k] = c.xy
        o = vehicle.outputs()
        outs[k] = [float(o[name]) for name in names]
        if k < n_steps:
            c.advance()
    logger.info("one-way phase 1: the vehicle on a rigid road, %d steps in %.2f s; contact forces %.1f to %.1f N",
                n_steps, _time.perf_counter() - wall0, float(forces.min()), float(forces.max()))
    return RigidRoadRecord(t0=0.0, dt=float(dt), forces=forces, xy=xy, output_names=names, outputs=outs)


class ReplayVehicle:
    """Phase 2: a motion-causality vehicle that reports the recorded rigid-road forces.

    Parameters
    ----------
    source : vehicle_models.interfaces.VehicleModel
        The real vehicle: its contact names, kinematic contact points, tyres and speed.
    record : RigidRoadRecord or callable returning one
        The rigid-road histories, or how to make them (called once, on first need).

    Notes
    -----
    The surface motion handed in by the coupling is ignored (that is the one-way method);
    ``static_equilibrium`` returns the rigid-road static forces ``F_0`` on any surface, so the
    coupled static iteration converges at once to the pavement under those forces.
    """

    causality = "motion"

    def __init__(self, source, record: RigidRoadRecord | Callable[[], RigidRoadRecord]) -> None:
        self.source = source
        self.contact_names = tuple(source.contact_names)
        self.speed = float(source.speed)
        self.speed_profile = getattr(source, "speed_profile", None)  # the travel is the source's
        self.total_mass = getattr(source, "total_mass", None)
        self._record = record if isinstance(record, RigidRoadRecord) else None
        self._make = None if isinstance(record, RigidRoadRecord) else record
        self.step_index = 0
        offsets = getattr(source, "contact_offsets", None)
        if callable(offsets):  # kinematic travel: the exchange computes the points itself
            self.x0, self.y0 = float(source.x0), float(source.y0)
            self.contact_offsets = offsets

    @property
    def record(self) -> RigidRoadRecord:
        """The rigid-road record (phase 1 runs on the first access)."""
        if self._record is None:
            self._record = self._make()
            if self._record.forces.shape[1] != len(self.contact_names):
                raise ValueError(f"the record has {self._record.forces.shape[1]} contacts, the vehicle"
                                 f" {len(self.contact_names)}")
        return self._record

    def _row(self) -> int:
        rec = self.record
        if not 0 <= self.step_index <= rec.n_steps:
            raise IndexError(f"one-way replay: step {self.step_index} is outside the recorded 0..{rec.n_steps}"
                             f" (t = {rec.t0 + self.step_index * rec.dt:.6g} s)")
        return self.step_index

    def initialize(self, start_time: float) -> None:
        self.step_index = int(round((start_time - self.record.t0) / self.record.dt))

    def contact_xy(self, t: float) -> NDArray[np.float64]:
        return np.asarray(self.source.contact_xy(t), float)

    def tyres(self):
        return self.source.tyres()

    def set_surface_motion(self, z: NDArray[np.float64], vz: NDArray[np.float64]) -> None:
        """Ignored: the replayed forces do not see the pavement."""

    def contact_forces(self) -> NDArray[np.float64]:
        """The recorded rigid-road force ``F_n`` of each tyre (n,) [N] at the current step."""
        return self.record.forces[self._row()].copy()

    def static_equilibrium(self, surface_z: NDArray[np.float64]) -> NDArray[np.float64]:
        """The rigid-road static forces ``F_0`` (n,) [N], whatever ``surface_z``; the replay restarts at step 0."""
        self.step_index = 0
        return self.record.forces[0].copy()

    def step(self, t: float, dt: float) -> None:
        rec = self.record
        self.step_index = int(round((t + dt - rec.t0) / rec.dt))

    def outputs(self) -> dict[str, float]:
        """The vehicle outputs of the rigid-road run at the current step (``cg_z``, ``cg_az``, ...) [SI]."""
        rec = self.record
        row = rec.outputs[self._row()]
        return {name: float(v) for name, v in zip(rec.output_names, row)}

    def get_state(self) -> dict[str, NDArray[np.float64]]:
        return {"step_index": np.array(self.step_index, dtype=np.int64)}

    def set_state(self, state: dict[str, NDArray[np.float64]]) -> None:
        self.step_index = int(state["step_index"])

    def terminate(self) -> None:
        self.source.terminate()
