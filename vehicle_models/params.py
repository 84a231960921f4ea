"""Vehicle parameters, presets and the small linear models built from them.

Everything here is pure NumPy (no Exudyn), so the coupling, the tests and the
NumPy reference models can use it without the multibody code.

Presets
-------
``eq1168g1(load="standard" | "overload")``
    Dongfeng EQ1168G1 two-axle truck of Cao et al. (section 4.1): single tyres
    on the front axle, dual tyres on the rear axle, 16 000 kg (standard) or
    25 000 kg (overload) total mass, wheelbase 5.6 m, mass centre at 1/3 of
    the wheelbase from the rear axle, tyre inflation pressure 0.7 MPa.
``half_truck(preset)``
    The left half of that truck in the pitch plane (body bounce + pitch, two
    unsprung masses; one front tyre, two rear dual tyres).
``quarter_car_default()``
    The front-left corner of the standard-load EQ1168G1.

Where the paper is silent (it says only "four spring-damping systems (2 MPa,
Ns/m)") the values are representative of a 16 t leaf-sprung 4x2 truck on
10.00-20 / 10.00R20 tyres; each choice is argued in the docstring of
:func:`eq1168g1`.

Linear models
-------------
Every parameter set builds a :class:`LinearSystem` (``M q'' + C q' + K q =
f_gravity + B^T fz``) with small-angle kinematics: pitch and roll angles of a
loaded truck are milliradians, so the linear model is exact to the accuracy of
the vehicle model itself, and the static equilibrium computed in NumPy is the
exact equilibrium of the Exudyn model built from the same matrices.

Sign conventions (all models)
-----------------------------
* Coordinates are displacements from the *reference configuration*: every
  spring at its free length, every undeformed tyre's lowest point at ``z = 0``.
* ``x`` forward, ``y`` left, ``z`` up. Pitch ``theta`` is a right-handed
  rotation about ``+y`` (positive = nose down), roll ``phi`` right-handed about
  ``+x`` (positive = left side up). A body point at ``(x, y)`` from the body
  mass centre moves by ``z_b - x theta + y phi``.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from .interfaces import TyreSet

__all__ = [
    "GRAVITY",
    "TyreParams",
    "QuarterCarParams",
    "AxleParams",
    "TruckParams",
    "HalfTruckParams",
    "LinearSystem",
    "quarter_car_default",
    "eq1168g1",
    "half_truck",
]

logger = logging.getLogger(__name__)

GRAVITY = 9.81
"""Acceleration of gravity used by all presets [m/s^2]."""


# --------------------------------------------------------------------------- validation
def _check(cls: str, name: str, value: float, lo: float, hi: float, *, lo_open: bool = False) -> None:
    """Raise ``ValueError`` naming the field unless ``lo <= value <= hi`` (``lo < value`` if open)."""
    ok = math.isfinite(value) and (value > lo if lo_open else value >= lo) and value <= hi
    if not ok:
        lb = "(" if lo_open else "["
        raise ValueError(f"{cls}.{name} = {value!r} is outside the allowed range {lb}{lo}, {hi}]")


# --------------------------------------------------------------------------- tyres
@dataclass(frozen=True)
class TyreParams:
    """One tyre (vertical behaviour only).

    Attributes
    ----------
    stiffness : float
        Vertical stiffness [N/m]. Default 1.0 MN/m: radial truck tyres of the
        10.00R20 / 11R22.5 class measure 0.8-1.2 MN/m at 0.7-0.8 MPa; at the
        EQ1168G1 standard wheel load (26.2 kN) it gives a 26 mm deflection,
        10 % of the 10.00-20 section height, the usual rated-load deflection.
    damping : float
        Vertical damping [N s/m]. Default 2 kN s/m (rolling truck tyres:
        1-3 kN s/m; tyre damping is small next to the suspension's).
    pressure : float
        Inflation pressure [Pa]; 0.7 MPa is the paper's (and China's standard)
        value. The contact area is ``fz / pressure``.
    width : float
        Tread (contact) width [m]; 0.22 m for a 10.00-20 tyre (section width
        0.278 m).
    """

    stiffness: float = 1.0e6
    damping: float = 2.0e3
    pressure: float = 0.7e6
    width: float = 0.22

    def __post_init__(self) -> None:
        _check("TyreParams", "stiffness", self.stiffness, 0.0, 1e9, lo_open=True)
        _check("TyreParams", "damping", self.damping, 0.0, 1e7)
        _check("TyreParams", "pressure", self.pressure, 0.0, 1e8, lo_open=True)
        _check("TyreParams", "width", self.width, 0.0, 2.0, lo_open=True)


def _tyre_set(tyres: list[TyreParams]) -> TyreSet:
    return TyreSet(
        stiffness=np.array([t.stiffness for t in tyres]),
        damping=np.array([t.damping for t in tyres]),
        pressure=np.array([t.pressure for t in tyres]),
        width=np.array([t.width for t in tyres]),
    )


# --------------------------------------------------------------------------- linear system
@dataclass(frozen=True, eq=False)
class LinearSystem:
    """Linear vehicle model ``M q'' + C q' + K q = f_g + B^T fz`` (tyres excluded).

    Attributes
    ----------
    dof_names : tuple of str
        Names of the ``n`` coordinates.
    mass, damping, stiffness : ndarray (n, n)
        Mass [kg, kg m^2], damping [N s/m ...] and stiffness [N/m ...] matrices
        of the vehicle alone (suspension only; ``stiffness`` is singular).
    gravity_force : ndarray (n,)
        Generalised weight [N, N m].
    contact_matrix : ndarray (n_c, n)
        ``B``: vertical displacement of each undeformed tyre's lowest point is
        ``B q``; a vertical contact force vector ``fz`` acts as ``B^T fz``.
    contact_names : tuple of str
    contact_offsets : ndarray (n_c, 2)
        Contact-point position relative to the vehicle reference point
        (front axle, lateral centreline) [m].
    tyres : TyreSet
    total_mass : float
        [kg]; the static contact forces sum to ``total_mass * gravity``.
    gravity : float
        [m/s^2].
    body_index : int
        Coordinate of the body (sprung mass) mass-centre vertical displacement.
    pitch_index, roll_index : int or None
        Body pitch / roll coordinates, ``None`` when the model has none.
    cg_height : float
        Height of the total mass centre above the ground [m], the lever arm of
        the longitudinal tyre forces (:meth:`longitudinal_load`); 0 for models
        without pitch.
    """

    dof_names: tuple[str, ...]
    mass: NDArray[np.float64]
    damping: NDArray[np.float64]
    stiffness: NDArray[np.float64]
    gravity_force: NDArray[np.float64]
    contact_matrix: NDArray[np.float64]
    contact_names: tuple[str, ...]
    contact_offsets: NDArray[np.float64]
    tyres: TyreSet
    total_mass: float
    gravity: float
    body_index: int = 0
    pitch_index: int | None = None
    roll_index: int | None = None
    cg_height: float = 0.0

    def __post_init__(self) -> None:
        n = len(self.dof_names)
        nc = len(self.contact_names)
        for name in ("mass", "damping", "stiffness"):
            a = getattr(self, name)
            if a.shape != (n, n):
                raise ValueError(f"LinearSystem.{name} has shape {a.shape}, expected {(n, n)}")
        if self.gravity_force.shape != (n,):
            raise ValueError(f"LinearSystem.gravity_force has shape {self.gravity_force.shape}, expected {(n,)}")
        if self.contact_matrix.shape != (nc, n):
            raise ValueError(
                f"LinearSystem.contact_matrix has shape {self.contact_matrix.shape}, expected {(nc, n)}"
            )
        for a in (self.mass, self.damping, self.stiffness, self.gravity_force, self.contact_matrix,
                  self.contact_offsets):
            a.setflags(write=False)

    @property
    def n_dofs(self) -> int:
        return len(self.dof_names)

    @property
    def n_contacts(self) -> int:
        return len(self.contact_names)

    def tyre_stiffness_matrix(self, active: NDArray[np.bool_] | None = None,
                              ground_stiffness: float | NDArray[np.float64] | None = None
                              ) -> NDArray[np.float64]:
        """``B^T K_t B`` [N/m ...] of the tyres on a rigid (or Winkler) ground.

        Parameters
        ----------
        active : ndarray of bool (n_c,), optional
            Tyres in contact (default: all).
        ground_stiffness : float or ndarray (n_c,), optional
            A Winkler spring [N/m] under each tyre, in series with it
            (``k_t k_p / (k_t + k_p)``); ``None`` = rigid ground.
        """
        k = np.array(self.tyres.stiffness, dtype=float)
        if ground_stiffness is not None:
            kp = np.broadcast_to(np.asarray(ground_stiffness, dtype=float), k.shape)
            k = k * kp / (k + kp)
        if active is not None:
            k = np.where(active, k, 0.0)
        B = self.contact_matrix
        return B.T @ (k[:, None] * B)

    def longitudinal_load(self, acceleration: float) -> NDArray[np.float64]:
        """Generalised force (n,) of a prescribed longitudinal acceleration ``a`` [m/s^2].

        The longitudinal motion is kinematic, so the road must push the vehicle
        with ``sum F_x = m a`` at the contact points (ground level) while the
        d'Alembert force ``-m a`` acts at the mass centre, ``cg_height`` above
        them (rolling resistance and the drive force that balances it both act
        at ground level: no moment). The pair is the couple ``M_y = -m a h``
        about ``+y``, carried by the body pitch coordinate: braking (``a < 0``)
        pitches the nose down and moves ``m |a| h / wheelbase`` of load to the
        front axle. Zero for models without a pitch coordinate (the quarter car).
        """
        q = np.zeros(self.n_dofs)
        if self.pitch_index is not None:
            q[self.pitch_index] = -self.total_mass * float(acceleration) * self.cg_height
        return q

    def static_equilibrium(self, surface_z: NDArray[np.float64], max_iter: int = 50,
                           extra_force: NDArray[np.float64] | None = None
                           ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Exact static equilibrium on linear no-tension tyre springs.

        Solves ``(K + B_A^T K_t B_A) q = f_g + f_e + B_A^T K_t s_A`` on the active
        set ``A`` of tyres in compression and iterates the active set (tyres
        pulling are released, released tyres that penetrate are re-engaged).

        Parameters
        ----------
        surface_z : ndarray (n_c,)
            Surface height under each contact [m].
        max_iter : int
            Active-set iterations.
        extra_force : ndarray (n,), optional
            Further constant generalised force ``f_e`` [N, N m], e.g.
            :meth:`longitudinal_load` of a steady braking.

        Returns
        -------
        q : ndarray (n,)
            Static displacements [m, rad].
        fz : ndarray (n_c,)
            Static tyre forces [N] (positive up, zero for lifted tyres).

        Raises
        ------
        ValueError
            If the vehicle cannot rest on the tyres left in contact.
        """
        s = np.asarray(surface_z, dtype=float).reshape(-1)
        if s.shape != (self.n_contacts,):
            raise ValueError(f"surface_z has shape {s.shape}, expected ({self.n_contacts},)")
        kt = np.asarray(self.tyres.stiffness, dtype=float)
        B = self.contact_matrix
        active = np.ones(self.n_contacts, dtype=bool)
        for _ in range(max_iter):
            ka = np.where(active, kt, 0.0)
            A = self.stiffness + B.T @ (ka[:, None] * B)
            rhs = self.gravity_force + B.T @ (ka * s)
            if extra_force is not None:
                rhs = rhs + extra_force
            try:
                q = np.linalg.solve(A, rhs)
            except np.linalg.LinAlgError as exc:
                raise ValueError(
                    f"no static equilibrium: tyres in contact {active.tolist()} cannot carry the vehicle"
                ) from exc
            if np.linalg.cond(A) > 1e12:
                raise ValueError(
                    f"no static equilibrium: tyres in contact {active.tolist()} cannot carry the vehicle"
                )
            delta = s - B @ q
            new_active = delta > 0.0
            if np.array_equal(new_active, active):
                fz = np.where(active, kt * delta, 0.0)
                return q, fz
            active = new_active
            if not active.any():
                raise ValueError("no static equilibrium: every tyre lifts off")
        raise ValueError(f"static equilibrium: active set did not settle in {max_iter} iterations")

    def natural_frequencies(self, ground_stiffness: float | NDArray[np.float64] | None = None
                            ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Undamped eigenfrequencies and mode shapes with all tyres in contact.

        Parameters
        ----------
        ground_stiffness : float or ndarray (n_c,), optional
            Winkler spring under each tyre, in series [N/m]; ``None`` = rigid.

        Returns
        -------
        f : ndarray (n,)
            Frequencies [Hz], ascending.
        modes : ndarray (n, n)
            Mass-normalised mode shapes in columns (``modes.T @ M @ modes = I``).
        """
        from scipy.linalg import eigh

        Kt = self.stiffness + self.tyre_stiffness_matrix(ground_stiffness=ground_stiffness)
        w2, modes = eigh(Kt, self.mass)
        return np.sqrt(np.maximum(w2, 0.0)) / (2.0 * np.pi), modes


# --------------------------------------------------------------------------- quarter car
@dataclass(frozen=True)
class QuarterCarParams:
    """Two-mass quarter car: sprung mass on a suspension spring-dashpot on an
    unsprung mass on one tyre.

    Attributes
    ----------
    sprung_mass, unsprung_mass : float
        [kg].
    suspension_stiffness : float
        [N/m].
    suspension_damping : float
        [N s/m].
    tyre : TyreParams
    gravity : float
        [m/s^2].
    """

    sprung_mass: float = 2341.6666666666665
    unsprung_mass: float = 325.0
    suspension_stiffness: float = 4.0e5
    suspension_damping: float = 15.0e3
    tyre: TyreParams = field(default_factory=TyreParams)
    gravity: float = GRAVITY

    def __post_init__(self) -> None:
        c = "QuarterCarParams"
        _check(c, "sprung_mass", self.sprung_mass, 0.0, 1e6, lo_open=True)
        _check(c, "unsprung_mass", self.unsprung_mass, 0.0, 1e5, lo_open=True)
        _check(c, "suspension_stiffness", self.suspension_stiffness, 0.0, 1e9, lo_open=True)
        _check(c, "suspension_damping", self.suspension_damping, 0.0, 1e8)
        _check(c, "gravity", self.gravity, 0.0, 100.0)

    @property
    def total_mass(self) -> float:
        return self.sprung_mass + self.unsprung_mass

    def linear_system(self) -> LinearSystem:
        """Coordinates ``(z_s, z_u)``: sprung and unsprung vertical displacements [m]."""
        ms, mu = self.sprung_mass, self.unsprung_mass
        k, c = self.suspension_stiffness, self.suspension_damping
        g = self.gravity
        S = np.array([[1.0, -1.0], [-1.0, 1.0]])
        return LinearSystem(
            dof_names=("z_s", "z_u"),
            mass=np.diag([ms, mu]),
            damping=c * S,
            stiffness=k * S,
            gravity_force=np.array([-ms * g, -mu * g]),
            contact_matrix=np.array([[0.0, 1.0]]),
            contact_names=("tyre",),
            contact_offsets=np.zeros((1, 2)),
            tyres=_tyre_set([self.tyre]),
            total_mass=ms + mu,
            gravity=g,
            body_index=0,
        )


# --------------------------------------------------------------------------- truck
@dataclass(frozen=True)
class AxleParams:
    """A rigid beam axle with its suspension and tyres (both sides).

    Attributes
    ----------
    unsprung_mass : float
        Whole axle with wheels, tyres, hubs and brakes [kg].
    roll_inertia : float
        About the axle's longitudinal axis through its centre [kg m^2].
    track : float
        Lateral distance between the wheel centres (dual-pair centres for
        dual tyres) [m].
    dual_spacing : float
        Lateral distance between the two tyres of a dual pair [m]; 0 for single
        tyres.
    spring_track : float
        Lateral distance between the two suspension (leaf-spring) seats [m].
    spring_stiffness, spring_damping : float
        Per side [N/m], [N s/m].
    tyre : TyreParams
        Each tyre of the axle.
    """

    unsprung_mass: float
    roll_inertia: float
    track: float
    dual_spacing: float
    spring_track: float
    spring_stiffness: float
    spring_damping: float
    tyre: TyreParams = field(default_factory=TyreParams)

    def __post_init__(self) -> None:
        c = "AxleParams"
        _check(c, "unsprung_mass", self.unsprung_mass, 0.0, 1e5, lo_open=True)
        _check(c, "roll_inertia", self.roll_inertia, 0.0, 1e6, lo_open=True)
        _check(c, "track", self.track, 0.0, 5.0, lo_open=True)
        _check(c, "dual_spacing", self.dual_spacing, 0.0, self.track)
        _check(c, "spring_track", self.spring_track, 0.0, 5.0, lo_open=True)
        _check(c, "spring_stiffness", self.spring_stiffness, 0.0, 1e9, lo_open=True)
        _check(c, "spring_damping", self.spring_damping, 0.0, 1e8)

    @property
    def dual(self) -> bool:
        return self.dual_spacing > 0.0

    def tyre_y(self) -> list[float]:
        """Lateral positions of the tyres, left to right [m] (left = +y)."""
        h = 0.5 * self.track
        if not self.dual:
            return [h, -h]
        d = 0.5 * self.dual_spacing
        return [h + d, h - d, -(h - d), -(h + d)]


@dataclass(frozen=True)
class TruckParams:
    """Two-axle truck: rigid body (bounce, pitch, roll) on two rigid beam axles.

    Attributes
    ----------
    total_mass : float
        Vehicle total mass, body plus both axles [kg].
    wheelbase : float
        [m].
    cg_from_rear : float
        Distance of the *total* mass centre ahead of the rear axle [m]; the
        static axle loads are ``M g cg_from_rear / wheelbase`` (front) and the
        rest (rear) whatever the suspension stiffnesses.
    front, rear : AxleParams
    pitch_gyration, roll_gyration : float
        Radii of gyration of the body (sprung mass) about its mass centre [m];
        the inertias are ``m_b r^2``.
    gravity : float
        [m/s^2].
    name : str
    cg_height : float
        Height of the total mass centre above the ground [m], (0, 4]: the
        lever arm of the longitudinal tyre forces (braking pitch, load
        transfer ``m a h / wheelbase``). Default 1.2 m: a laden medium two-axle
        truck (measured laden heights of such trucks are about 1.0-1.6 m; e.g.
        Gillespie, *Fundamentals of Vehicle Dynamics*, 1992, ch. 2, and the
        UMTRI heavy-truck parameter surveys); the paper gives none.
    """

    total_mass: float
    wheelbase: float
    cg_from_rear: float
    front: AxleParams
    rear: AxleParams
    pitch_gyration: float
    roll_gyration: float
    gravity: float = GRAVITY
    name: str = "truck"
    cg_height: float = 1.2

    def __post_init__(self) -> None:
        c = "TruckParams"
        _check(c, "cg_height", self.cg_height, 0.0, 4.0, lo_open=True)
        _check(c, "total_mass", self.total_mass, 0.0, 1e6, lo_open=True)
        _check(c, "wheelbase", self.wheelbase, 0.0, 30.0, lo_open=True)
        _check(c, "cg_from_rear", self.cg_from_rear, 0.0, self.wheelbase, lo_open=True)
        _check(c, "pitch_gyration", self.pitch_gyration, 0.0, 30.0, lo_open=True)
        _check(c, "roll_gyration", self.roll_gyration, 0.0, 10.0, lo_open=True)
        _check(c, "gravity", self.gravity, 0.0, 100.0)
        unsprung = self.front.unsprung_mass + self.rear.unsprung_mass
        if unsprung >= self.total_mass:
            raise ValueError(
                f"TruckParams.total_mass = {self.total_mass!r} must exceed the unsprung masses ({unsprung!r})"
            )
        xb = self.body_cg_from_rear
        if not 0.0 < xb < self.wheelbase:
            raise ValueError(
                f"TruckParams.cg_from_rear = {self.cg_from_rear!r} puts the body mass centre at {xb!r} m "
                f"from the rear axle, outside the allowed range (0, {self.wheelbase}) m"
            )

    @property
    def body_mass(self) -> float:
        """Sprung mass = total - unsprung [kg]."""
        return self.total_mass - self.front.unsprung_mass - self.rear.unsprung_mass

    @property
    def body_cg_from_rear(self) -> float:
        """Body mass-centre distance ahead of the rear axle [m].

        The unsprung masses sit on the axles, so
        ``m_b x_b + m_f L = M x_cg`` gives ``x_b = (M x_cg - m_f L) / m_b``.
        """
        return (self.total_mass * self.cg_from_rear - self.front.unsprung_mass * self.wheelbase) / self.body_mass

    @property
    def pitch_inertia(self) -> float:
        return self.body_mass * self.pitch_gyration**2

    @property
    def roll_inertia(self) -> float:
        return self.body_mass * self.roll_gyration**2

    def static_axle_loads(self) -> tuple[float, float]:
        """Front and rear static axle loads [N] (statically determinate)."""
        W = self.total_mass * self.gravity
        f = W * self.cg_from_rear / self.wheelbase
        return f, W - f

    def contact_names(self) -> tuple[str, ...]:
        names = ["front_left", "front_right"] if not self.front.dual else [
            "front_left_outer", "front_left_inner", "front_right_inner", "front_right_outer"]
        names += ["rear_left", "rear_right"] if not self.rear.dual else [
            "rear_left_outer", "rear_left_inner", "rear_right_inner", "rear_right_outer"]
        return tuple(names)

    def linear_system(self) -> LinearSystem:
        """Seven coordinates ``(z_b, theta_b, phi_b, z_f, phi_f, z_r, phi_r)``.

        Body: vertical displacement of its mass centre, pitch, roll. Axles:
        vertical displacement of the axle centre and axle roll. One vertical
        spring-dashpot per axle end, at ``+-spring_track/2``; tyres at their
        lateral positions on the axle. Reference point for ``contact_offsets``:
        front axle, vehicle centreline.
        """
        L, g = self.wheelbase, self.gravity
        mb = self.body_mass
        xb = self.body_cg_from_rear
        n = 7
        M = np.diag([mb, self.pitch_inertia, self.roll_inertia,
                     self.front.unsprung_mass, self.front.roll_inertia,
                     self.rear.unsprung_mass, self.rear.roll_inertia])
        K = np.zeros((n, n))
        C = np.zeros((n, n))
        # axle: (x of the axle relative to body cg, index of z, index of roll)
        axles = [(self.front, L - xb, 3, 4), (self.rear, -xb, 5, 6)]
        for ax, xa, iz, ir in axles:
            for side in (+1.0, -1.0):
                y = side * 0.5 * ax.spring_track
                # relative compression coordinate: z_body_point - z_axle_point
                r = np.zeros(n)
                r[0], r[1], r[2] = 1.0, -xa, y
                r[iz], r[ir] = -1.0, -y
                K += ax.spring_stiffness * np.outer(r, r)
                C += ax.spring_damping * np.outer(r, r)
        rows, offsets, tyres = [], [], []
        for ax, x_off, iz, ir in ((self.front, 0.0, 3, 4), (self.rear, -L, 5, 6)):
            for y in ax.tyre_y():
                r = np.zeros(n)
                r[iz], r[ir] = 1.0, y
                rows.append(r)
                offsets.append((x_off, y))
                tyres.append(ax.tyre)
        fg = np.zeros(n)
        fg[0] = -mb * g
        fg[3] = -self.front.unsprung_mass * g
        fg[5] = -self.rear.unsprung_mass * g
        return LinearSystem(
            dof_names=("z_b", "theta_b", "phi_b", "z_f", "phi_f", "z_r", "phi_r"),
            mass=M, damping=C, stiffness=K, gravity_force=fg,
            contact_matrix=np.array(rows), contact_names=self.contact_names(),
            contact_offsets=np.array(offsets), tyres=_tyre_set(tyres),
            total_mass=self.total_mass, gravity=g,
            body_index=0, pitch_index=1, roll_index=2, cg_height=self.cg_height,
        )


@dataclass(frozen=True)
class HalfTruckParams:
    """One side (the left) of a two-axle truck in the pitch plane.

    Body bounce and pitch plus the vertical motion of the two (half) axles;
    front single tyre, rear dual tyres (same vertical motion, two contacts).
    Every mass, inertia and spring is half of the full truck's, so the static
    contact forces sum to ``total_mass * g`` of this half.

    Attributes
    ----------
    body_mass : float
        Half the sprung mass [kg].
    pitch_inertia : float
        Half the body pitch inertia [kg m^2].
    wheelbase, body_cg_from_rear : float
        [m].
    front_unsprung_mass, rear_unsprung_mass : float
        Half of each axle [kg].
    front_spring_stiffness, front_spring_damping, rear_spring_stiffness, rear_spring_damping : float
        One side [N/m], [N s/m].
    front_y, rear_y : float
        Lateral position of the front wheel and of the rear dual-pair centre [m].
    rear_dual_spacing : float
        [m]; 0 gives one rear contact.
    front_tyre, rear_tyre : TyreParams
    gravity : float
    cg_height : float
        Mass-centre height above the ground [m], (0, 4], default 1.2 m: see
        :attr:`TruckParams.cg_height` (:func:`half_truck` copies the truck's).
    """

    body_mass: float
    pitch_inertia: float
    wheelbase: float
    body_cg_from_rear: float
    front_unsprung_mass: float
    rear_unsprung_mass: float
    front_spring_stiffness: float
    front_spring_damping: float
    rear_spring_stiffness: float
    rear_spring_damping: float
    front_y: float = 0.97
    rear_y: float = 0.93
    rear_dual_spacing: float = 0.33
    front_tyre: TyreParams = field(default_factory=TyreParams)
    rear_tyre: TyreParams = field(default_factory=TyreParams)
    gravity: float = GRAVITY
    cg_height: float = 1.2

    def __post_init__(self) -> None:
        c = "HalfTruckParams"
        _check(c, "cg_height", self.cg_height, 0.0, 4.0, lo_open=True)
        _check(c, "body_mass", self.body_mass, 0.0, 1e6, lo_open=True)
        _check(c, "pitch_inertia", self.pitch_inertia, 0.0, 1e8, lo_open=True)
        _check(c, "wheelbase", self.wheelbase, 0.0, 30.0, lo_open=True)
        _check(c, "body_cg_from_rear", self.body_cg_from_rear, 0.0, self.wheelbase, lo_open=True)
        _check(c, "front_unsprung_mass", self.front_unsprung_mass, 0.0, 1e5, lo_open=True)
        _check(c, "rear_unsprung_mass", self.rear_unsprung_mass, 0.0, 1e5, lo_open=True)
        _check(c, "front_spring_stiffness", self.front_spring_stiffness, 0.0, 1e9, lo_open=True)
        _check(c, "rear_spring_stiffness", self.rear_spring_stiffness, 0.0, 1e9, lo_open=True)
        _check(c, "front_spring_damping", self.front_spring_damping, 0.0, 1e8)
        _check(c, "rear_spring_damping", self.rear_spring_damping, 0.0, 1e8)
        _check(c, "rear_dual_spacing", self.rear_dual_spacing, 0.0, 2.0)
        _check(c, "gravity", self.gravity, 0.0, 100.0)

    @property
    def total_mass(self) -> float:
        return self.body_mass + self.front_unsprung_mass + self.rear_unsprung_mass

    def linear_system(self) -> LinearSystem:
        """Four coordinates ``(z_b, theta_b, z_f, z_r)``; reference point: front axle."""
        L, g = self.wheelbase, self.gravity
        xb = self.body_cg_from_rear
        n = 4
        M = np.diag([self.body_mass, self.pitch_inertia, self.front_unsprung_mass, self.rear_unsprung_mass])
        K = np.zeros((n, n))
        C = np.zeros((n, n))
        for xa, iz, k, c in ((L - xb, 2, self.front_spring_stiffness, self.front_spring_damping),
                             (-xb, 3, self.rear_spring_stiffness, self.rear_spring_damping)):
            r = np.zeros(n)
            r[0], r[1], r[iz] = 1.0, -xa, -1.0
            K += k * np.outer(r, r)
            C += c * np.outer(r, r)
        rows = [np.array([0.0, 0.0, 1.0, 0.0])]
        offsets = [(0.0, self.front_y)]
        tyres = [self.front_tyre]
        if self.rear_dual_spacing > 0.0:
            names = ("front", "rear_outer", "rear_inner")
            d = 0.5 * self.rear_dual_spacing
            sgn = 1.0 if self.rear_y >= 0 else -1.0
            for y in (self.rear_y + sgn * d, self.rear_y - sgn * d):
                rows.append(np.array([0.0, 0.0, 0.0, 1.0]))
                offsets.append((-L, y))
                tyres.append(self.rear_tyre)
        else:
            names = ("front", "rear")
            rows.append(np.array([0.0, 0.0, 0.0, 1.0]))
            offsets.append((-L, self.rear_y))
            tyres.append(self.rear_tyre)
        fg = np.array([-self.body_mass * g, 0.0, -self.front_unsprung_mass * g, -self.rear_unsprung_mass * g])
        return LinearSystem(
            dof_names=("z_b", "theta_b", "z_f", "z_r"),
            mass=M, damping=C, stiffness=K, gravity_force=fg,
            contact_matrix=np.array(rows), contact_names=names,
            contact_offsets=np.array(offsets), tyres=_tyre_set(tyres),
            total_mass=self.total_mass, gravity=g,
            body_index=0, pitch_index=1, cg_height=self.cg_height,
        )


# --------------------------------------------------------------------------- presets
Load = Literal["standard", "overload"]
_EQ1168G1_MASS = {"standard": 16000.0, "overload": 25000.0}


def eq1168g1(load: Load = "standard", suspension: Literal["realistic", "paper"] = "realistic") -> TruckParams:
    """Dongfeng EQ1168G1 two-axle truck (Cao et al., section 4.1).

    From the paper: total mass 16 000 kg (standard) or 25 000 kg (overload),
    wheelbase 5.6 m, mass centre 1/3 of the wheelbase ahead of the rear axle,
    single front tyres, dual rear tyres, 0.7 MPa inflation. We place the
    *total* mass centre there, so the static axle loads are exactly 1/3 (front)
    and 2/3 (rear) of the weight; the body mass centre then sits at
    ``(M L/3 - m_f L)/m_b`` = 1.840 m (standard) ahead of the rear axle.

    Our choices, where the paper gives nothing usable:

    * Unsprung masses: front beam axle with hubs, drums, two wheels and tyres
      650 kg; rear drive axle (housing, final drive, half shafts, four wheels
      and tyres) 1100 kg. Axle roll inertias from radii of gyration 0.75 m and
      0.71 m (wheel assemblies at the ends dominate): 366 and 555 kg m^2.
    * Suspension (multi-leaf springs): front 400 kN/m per side, rear 1.0 MN/m
      per side (main + helper leaf engaged under load). At standard load the
      static spring deflections are 57 mm (front) and 47 mm (rear), the
      body-bounce corner frequencies 1.76 Hz and 1.88 Hz; the full model's
      modes are roll 1.14 Hz, bounce 1.81 Hz, pitch 2.11 Hz and axle hop/roll
      10.5-13.6 Hz (overload: 0.89, 1.42, 1.66 Hz): the usual ranges for a
      laden heavy truck.
      The paper's "four spring-damping systems (2 MPa, Ns/m)" reads as a unit
      slip for a stiffness of 2 MN/m per spring (a spring in MPa would need an
      area the paper does not give); its damping value is missing. Because the
      paper's tyre was a 200 MPa elastic FE body in series with those springs,
      2 MN/m is not a suspension rate for our lumped tyre;
      ``suspension="paper"`` reproduces it (all four springs 2 MN/m, our
      damping) for comparisons.
    * Suspension damping (leaf friction + shock absorbers): front 15 kN s/m,
      rear 30 kN s/m per side, about 0.25 and 0.22 of critical for the sprung
      corner on its spring.
    * Tyres 10.00-20 class: 1.0 MN/m, 2 kN s/m, 0.22 m tread width, 0.7 MPa
      (see :class:`TyreParams`).
    * Geometry: front track 1.94 m, rear track 1.86 m (between dual-pair
      centres), dual spacing 0.33 m (tyre centres; 10.00-20 duals on 7.5"
      rims), leaf-spring seats 0.90 m (front, under the frame rails) and
      1.00 m (rear, outboard of the rails) apart.
    * Body inertia: pitch radius of gyration 0.4 x wheelbase = 2.24 m (a
      uniform load over about 7.8 m of cab plus cargo box), roll radius of
      gyration 0.9 m (a uniform 2.4 m x 2 m box cross-section). The inertias
      scale with the body mass (the overload is carried in the same box).

    Parameters
    ----------
    load : {"standard", "overload"}
        16 000 kg or 25 000 kg total mass.
    suspension : {"realistic", "paper"}
        Leaf-spring rates above, or the paper's 2 MN/m on all four springs.
    """
    if load not in _EQ1168G1_MASS:
        raise ValueError(f"eq1168g1 load = {load!r} is not one of {sorted(_EQ1168G1_MASS)}")
    if suspension not in ("realistic", "paper"):
        raise ValueError(f"eq1168g1 suspension = {suspension!r} is not one of ['paper', 'realistic']")
    kf, kr = (4.0e5, 1.0e6) if suspension == "realistic" else (2.0e6, 2.0e6)
    tyre = TyreParams()
    L = 5.6
    front = AxleParams(unsprung_mass=650.0, roll_inertia=650.0 * 0.75**2, track=1.94, dual_spacing=0.0,
                       spring_track=0.90, spring_stiffness=kf, spring_damping=15.0e3, tyre=tyre)
    rear = AxleParams(unsprung_mass=1100.0, roll_inertia=1100.0 * 0.71**2, track=1.86, dual_spacing=0.33,
                      spring_track=1.00, spring_stiffness=kr, spring_damping=30.0e3, tyre=tyre)
    return TruckParams(total_mass=_EQ1168G1_MASS[load], wheelbase=L, cg_from_rear=L / 3.0,
                       front=front, rear=rear, pitch_gyration=0.4 * L, roll_gyration=0.9,
                       name=f"EQ1168G1-{load}")


def half_truck(preset: Load | TruckParams = "standard") -> HalfTruckParams:
    """Left half of a two-axle truck in the pitch plane.

    Parameters
    ----------
    preset : {"standard", "overload"} or TruckParams
        Load case of :func:`eq1168g1`, or any two-axle truck with single front
        tyres.

    Notes
    -----
    Halving masses, pitch inertia and per-side springs keeps the bounce and
    pitch frequencies of the full truck and its left wheel loads. The
    lateral positions are those of the full truck's left wheels.
    """
    t = eq1168g1(preset) if isinstance(preset, str) else preset
    if t.front.dual:
        raise ValueError("half_truck preset must have single front tyres (front.dual_spacing = 0)")
    return HalfTruckParams(
        body_mass=0.5 * t.body_mass,
        pitch_inertia=0.5 * t.pitch_inertia,
        wheelbase=t.wheelbase,
        body_cg_from_rear=t.body_cg_from_rear,
        front_unsprung_mass=0.5 * t.front.unsprung_mass,
        rear_unsprung_mass=0.5 * t.rear.unsprung_mass,
        front_spring_stiffness=t.front.spring_stiffness,
        front_spring_damping=t.front.spring_damping,
        rear_spring_stiffness=t.rear.spring_stiffness,
        rear_spring_damping=t.rear.spring_damping,
        front_y=0.5 * t.front.track,
        rear_y=0.5 * t.rear.track,
        rear_dual_spacing=t.rear.dual_spacing,
        front_tyre=t.front.tyre,
        rear_tyre=t.rear.tyre,
        gravity=t.gravity,
        cg_height=t.cg_height,
    )


def quarter_car_default() -> QuarterCarParams:
    """Front-left corner of the standard-load EQ1168G1.

    Sprung mass = (M/3 - m_f)/2 = (16000/3 - 650)/2 = 2341.7 kg (the sprung
    share of the front axle load on one side), unsprung 325 kg (half the front
    axle), spring 400 kN/m, damper 15 kN s/m, one 1.0 MN/m tyre. Undamped
    frequencies on a rigid road: 1.75 Hz (body) and 10.5 Hz (wheel hop).
    """
    t = eq1168g1("standard")
    front_load_mass = t.total_mass * t.cg_from_rear / t.wheelbase
    return QuarterCarParams(
        sprung_mass=0.5 * (front_load_mass - t.front.unsprung_mass),
        unsprung_mass=0.5 * t.front.unsprung_mass,
        suspension_stiffness=t.front.spring_stiffness,
        suspension_damping=t.front.spring_damping,
        tyre=t.front.tyre,
        gravity=t.gravity,
    )
