"""Interfaces between the coupling master, the vehicles and the pavement.

This module sits below both model packages: :mod:`vehicle_models` and
:mod:`cosim` import it, it imports neither (nor :mod:`pavement`), so there is
no package cycle. ``cosim.interfaces`` re-exports it for existing code.

Conventions used everywhere in vpcosim
--------------------------------------
* SI units: m, N, Pa, s, kg.
* World frame: ``x`` longitudinal (direction of travel), ``y`` lateral, ``z`` up.
  The undeformed pavement surface is ``z = 0``; the pavement occupies ``z < 0``.
* Displacements and velocities are positive along the axes (a downward
  deflection has ``u_z < 0``). "Deflection" in tables and plots is the
  downward displacement ``-u_z`` (positive down).
* Stresses and strains are positive in tension (continuum/ABAQUS convention),
  so vertical compression under a wheel gives ``e_zz < 0`` and ``s_zz < 0``.
* A contact force ``fz`` is the vertical force the pavement exerts on a tyre,
  positive up (compression of the tyre, never negative: tyres cannot pull).
  The pavement receives ``-fz`` (downward) spread over the contact patch.

Two causalities of vehicles
---------------------------
``"force"``  (tyres live in the coupling; our Exudyn vehicles, FMU causality b)
    The vehicle reports, for every contact point, the vertical position and
    velocity of the *undeformed tyre's lowest point* (``contact_motion``). The
    coupling computes the tyre compression ``delta = z_surface - z_tyre``, the
    tyre force from the tyre law (:func:`vehicle_models.tyre_law.tyre_force`) and hands it back with
    ``set_contact_forces``.
``"motion"`` (tyres inside the vehicle; FMU causality a)
    The coupling hands the surface height and vertical velocity under every
    contact point to the vehicle (``set_surface_motion``) and reads the
    contact forces back (``contact_forces``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

__all__ = ["Causality", "CausalityError", "TyreSet", "VehicleModel", "PavementModel"]

Causality = Literal["force", "motion"]


class CausalityError(NotImplementedError):
    """A method of the other causality was called (e.g. ``set_surface_motion`` on a ``"force"`` vehicle)."""

    @classmethod
    def for_force_vehicle(cls, vehicle: object) -> "CausalityError":
        return cls(f"{type(vehicle).__name__} has causality 'force': use contact_motion/set_contact_forces")


@dataclass(frozen=True)
class TyreSet:
    """Tyre parameters of all contact points of a vehicle, shape ``(n_contacts,)`` each.

    Attributes
    ----------
    stiffness : ndarray
        Vertical tyre stiffness [N/m].
    damping : ndarray
        Vertical tyre damping [N s/m].
    pressure : ndarray
        Inflation pressure [Pa]; the contact area is ``fz / pressure``.
    width : ndarray
        Nominal tread width [m] (used by patch shapes that need it).
    """

    stiffness: NDArray[np.float64]
    damping: NDArray[np.float64]
    pressure: NDArray[np.float64]
    width: NDArray[np.float64]


@runtime_checkable
class VehicleModel(Protocol):
    """What the coupling master needs from a vehicle (Exudyn, FMU or NumPy).

    Every array is indexed by contact point, in the order of ``contact_names``.
    The coupling's compiled exchange sees a vehicle only through these methods:
    contact positions (``contact_xy``), the undeformed tyres' motion
    (``contact_motion``) and the force input (``set_contact_forces``) for
    causality ``"force"``; ``set_surface_motion`` / ``contact_forces`` for ``"motion"``.
    A vehicle whose contact points travel kinematically may also offer
    ``contact_offsets() -> (n, 2)`` (constant) with attributes ``x0``, ``y0``:
    then ``contact_xy(t) == contact_offsets() + (x0 + speed t, y0)`` and the
    exchange computes the points itself (all vpcosim vehicles do).
    With a prescribed speed profile the vehicle has ``speed_profile``
    (:class:`vehicle_models.travel.SpeedProfile`; ``x0 + speed_profile.distance(t)``
    replaces ``x0 + speed t``) and ``total_mass`` [kg] (the coupling's braking/traction
    force is ``total_mass`` times the acceleration, shared among the tyres).
    """

    contact_names: tuple[str, ...]
    causality: Causality
    #: travel speed along x [m/s] (the one copy of the speed: the coupling reads it for the road's rate)
    speed: float

    def initialize(self, start_time: float) -> None:
        """Prepare for time stepping from ``start_time`` [s]."""

    def contact_xy(self, t: float) -> NDArray[np.float64]:
        """Contact-point positions in the world frame at time ``t``, shape ``(n, 2)`` [m]."""

    def tyres(self) -> TyreSet:
        """Tyre parameters (causality ``"force"``; also used for patch sizes)."""

    def contact_motion(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(z, vz) of each undeformed tyre's lowest point [m], [m/s] (causality ``"force"``)."""

    def set_contact_forces(self, fz: NDArray[np.float64]) -> None:
        """Vertical contact forces on the tyres, ``(n,)`` [N], positive up (causality ``"force"``)."""

    def set_surface_motion(self, z: NDArray[np.float64], vz: NDArray[np.float64]) -> None:
        """Surface height and vertical velocity under each contact (causality ``"motion"``)."""

    def contact_forces(self) -> NDArray[np.float64]:
        """Contact forces the vehicle computed, ``(n,)`` [N] (causality ``"motion"``)."""

    def static_equilibrium(self, surface_z: NDArray[np.float64]) -> NDArray[np.float64]:
        """Put the vehicle at rest in static equilibrium on a surface.

        Parameters
        ----------
        surface_z : ndarray (n,)
            Surface height under each contact point [m] (held fixed).

        Returns
        -------
        ndarray (n,)
            Static contact forces [N], positive up; they sum to ``m g``.
        """

    def step(self, t: float, dt: float) -> None:
        """Advance from ``t`` to ``t + dt`` [s] with the inputs last set."""

    def outputs(self) -> dict[str, float]:
        """Named scalar outputs (e.g. ``cg_z``, ``cg_az``, ``pitch``, ``roll``) [SI]."""

    def get_state(self) -> dict[str, NDArray[np.float64]]:
        """A copy of the full dynamic state (for checkpoints)."""

    def set_state(self, state: dict[str, NDArray[np.float64]]) -> None:
        """Restore a state returned by :meth:`get_state`."""

    def terminate(self) -> None:
        """Release resources."""


@runtime_checkable
class PavementModel(Protocol):
    """What the coupling master needs from a pavement (:class:`pavement.explicit.ExplicitSolver`).

    The surface is the top node plane of a structured grid: node ``(j, i)`` sits at
    ``(mesh.x[i], mesh.y[j], 0)``; surface arrays have shape ``(nny, nnx)``.

    Attributes
    ----------
    mesh : object
        Has ``x`` (nnx,) and ``y`` (nny,) surface node coordinates [m] (a :class:`pavement.mesh.LayeredMesh`).
    dt : float
        The explicit time step [s]; it is the coupling step.
    f_surface : ndarray (nny, nnx)
        Vertical nodal forces on the surface nodes [N] (positive up), held over each step; the
        coupling owns it during a run.
    u, v : ndarray (3, nnz, nny, nnx)
        Nodal displacements [m] and velocities [m/s] (for recorders and probes).
    """

    mesh: Any
    f_surface: NDArray[np.float64]
    u: NDArray[np.float64]
    v: NDArray[np.float64]

    @property
    def dt(self) -> float:
        """The explicit time step [s]."""

    def surface_uz(self) -> NDArray[np.float64]:
        """View (nny, nnx) of the surface nodes' vertical displacement at ``t_n`` [m]."""

    def step(self, n: int = 1) -> None:
        """Advance ``n`` explicit steps under the current ``f_surface``."""

    def set_initial_state(self, u0: NDArray[np.float64], f_const: NDArray[np.float64] | None = None) -> None:
        """Start from the static state ``u0`` (3, nnz, nny, nnx) [m] at rest."""

    def energies(self) -> dict[str, float]:
        """Named energies of the current state [J] (kinetic, strain, work, ...)."""

    def get_state(self) -> dict[str, NDArray[np.float64]]:
        """A copy of everything needed for a bit-for-bit restart."""

    def set_state(self, state: dict[str, NDArray[np.float64]]) -> None:
        """Restore a state returned by :meth:`get_state`."""
