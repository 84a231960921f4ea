"""Pure-NumPy two-mass quarter car: the reference (test double) vehicle.

Causality ``"force"``: the tyre lives in the coupling, the model receives the
vertical contact force on its single tyre and reports the motion of the
undeformed tyre's lowest point (= the unsprung-mass displacement, the
reference configuration having the tyre just touching ``z = 0``).

Equations (coordinates from the reference configuration, springs unstressed)::

    m_s z_s'' = -k_s (z_s - z_u) - c_s (z_s' - z_u') - m_s g
    m_u z_u'' =  k_s (z_s - z_u) + c_s (z_s' - z_u') - m_u g + F

with the contact force ``F`` held constant over a step and the classical
fourth-order Runge-Kutta scheme (the same as Exudyn's ``RK44``, so the two
implementations agree to round-off under the same force history).

Analytic helpers: :meth:`QuarterCar.natural_frequencies` (undamped 2-DOF
eigenfrequencies, tyre on rigid ground or on a Winkler spring in series) and
:meth:`QuarterCar.static_sag`.
"""

from __future__ import annotations

import logging
import math

import numpy as np
from numpy.typing import NDArray

from .interfaces import CausalityError, TyreSet

from .params import QuarterCarParams, quarter_car_default
from .travel import SpeedProfile

__all__ = ["QuarterCar"]

logger = logging.getLogger(__name__)


class QuarterCar:
    """Two-DOF quarter car in NumPy (pure Python floats inside the step).

    Parameters
    ----------
    params : QuarterCarParams, optional
        Default :func:`~vehicle_models.params.quarter_car_default`.
    speed : float
        Constant forward speed [m/s].
    x0, y0 : float
        Contact-point position at ``t = 0`` [m].
    speed_profile : SpeedProfile, optional
        Prescribed ``v(t)`` instead of ``speed`` (contact at ``x0 + distance(t)``). A quarter car
        has no pitch: the acceleration loads nothing on it.

    Notes
    -----
    Outputs: ``cg_z`` (sprung-mass displacement from its static equilibrium,
    or from the initial state if :meth:`static_equilibrium` was never called)
    [m], ``cg_vz`` [m/s], ``cg_az`` [m/s^2] (from the equations of motion with
    the force of the last step), ``pitch`` = ``roll`` = 0, ``unsprung_z`` [m]
    (from its static position).
    """

    causality = "force"

    def __init__(self, params: QuarterCarParams | None = None, *, speed: float = 0.0,
                 x0: float = 0.0, y0: float = 0.0, speed_profile: SpeedProfile | None = None) -> None:
        self.params = params if params is not None else quarter_car_default()
        if speed_profile is not None and not isinstance(speed_profile, SpeedProfile):
            raise TypeError(f"speed_profile must be a vehicle_models.travel.SpeedProfile or None, "
                            f"got {type(speed_profile).__name__}")
        #: prescribed travel v(t) (None: constant ``speed``); ``speed`` is then v(0)
        self.speed_profile = speed_profile
        self.speed = float(speed) if speed_profile is None else speed_profile.speed(0.0)
        self.total_mass = float(self.params.total_mass)
        self.x0 = float(x0)
        self.y0 = float(y0)
        self.contact_names: tuple[str, ...] = ("tyre",)
        p = self.params
        self._tyres = TyreSet(
            stiffness=np.array([p.tyre.stiffness]), damping=np.array([p.tyre.damping]),
            pressure=np.array([p.tyre.pressure]), width=np.array([p.tyre.width]),
        )
        # state: z_s, z_u, v_s, v_u
        self._x = [0.0, 0.0, 0.0, 0.0]
        self._ref = [0.0, 0.0]
        self._f = 0.0
        self._t = 0.0

    # ------------------------------------------------------------------ analytic helpers
    def natural_frequencies(self, ground_stiffness: float | None = None) -> tuple[float, float]:
        """Undamped eigenfrequencies [Hz] (low, high) with the tyre in contact.

        Roots of ``m_s m_u w^4 - (m_s (k_s + k) + m_u k_s) w^2 + k_s k = 0`` with
        ``k = k_t`` on a rigid ground, or ``k = k_t k_p / (k_t + k_p)`` on a
        Winkler spring ``k_p`` in series.
        """
        p = self.params
        ms, mu, ks = p.sprung_mass, p.unsprung_mass, p.suspension_stiffness
        k = p.tyre.stiffness
        if ground_stiffness is not None:
            k = k * ground_stiffness / (k + ground_stiffness)
        a = ms * mu
        b = ms * (ks + k) + mu * ks
        c = ks * k
        disc = math.sqrt(b * b - 4.0 * a * c)
        w2_lo = 2.0 * c / (b + disc)          # stable form of (b - disc) / 2a
        w2_hi = (b + disc) / (2.0 * a)
        return math.sqrt(w2_lo) / (2 * math.pi), math.sqrt(w2_hi) / (2 * math.pi)

    def static_sag(self, ground_stiffness: float | None = None) -> dict[str, float]:
        """Static compressions [m] (positive) of the series springs.

        Returns
        -------
        dict
            ``suspension`` = m_s g / k_s, ``tyre`` = (m_s + m_u) g / k_t,
            ``ground`` = (m_s + m_u) g / k_p (0 on a rigid ground),
            ``unsprung`` = tyre + ground (drop of the unsprung mass) and
            ``sprung`` = suspension + tyre + ground (drop of the sprung mass).
        """
        p = self.params
        g = p.gravity
        s = p.sprung_mass * g / p.suspension_stiffness
        t = p.total_mass * g / p.tyre.stiffness
        gr = 0.0 if ground_stiffness is None else p.total_mass * g / ground_stiffness
        return {"suspension": s, "tyre": t, "ground": gr, "unsprung": t + gr, "sprung": s + t + gr}

    # ------------------------------------------------------------------ VehicleModel protocol
    def initialize(self, start_time: float) -> None:
        self._t = float(start_time)

    def contact_offsets(self) -> NDArray[np.float64]:
        """Contact points relative to the reference point ``(x0 + speed t, y0)``, ``(n, 2)`` [m] (a copy).

        ``contact_xy(t)`` is ``offsets + (x0 + speed t, y0)``: the coupling's compiled exchange
        computes the points itself from these constants.
        """
        return np.zeros((1, 2))

    def contact_xy(self, t: float) -> NDArray[np.float64]:
        if self.speed_profile is not None:
            return np.array([[self.x0 + self.speed_profile.distance(t), self.y0]])
        return np.array([[self.x0 + self.speed * t, self.y0]])

    def tyres(self) -> TyreSet:
        return self._tyres

    def contact_motion(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return np.array([self._x[1]]), np.array([self._x[3]])

    def set_contact_forces(self, fz: NDArray[np.float64]) -> None:
        self._f = float(np.asarray(fz, dtype=float).reshape(-1)[0])

    def set_surface_motion(self, z: NDArray[np.float64], vz: NDArray[np.float64]) -> None:
        raise CausalityError.for_force_vehicle(self)

    def contact_forces(self) -> NDArray[np.float64]:
        """The contact force last set [N] (the tyre law lives in the coupling)."""
        return np.array([self._f])

    def static_equilibrium(self, surface_z: NDArray[np.float64]) -> NDArray[np.float64]:
        p = self.params
        g = p.gravity
        s = float(np.asarray(surface_z, dtype=float).reshape(-1)[0])
        zu = s - p.total_mass * g / p.tyre.stiffness
        zs = zu - p.sprung_mass * g / p.suspension_stiffness
        self._x = [zs, zu, 0.0, 0.0]
        self._ref = [zs, zu]
        self._f = p.total_mass * g
        return np.array([self._f])

    def set_initial_state(self, z: tuple[float, float], v: tuple[float, float] = (0.0, 0.0)) -> None:
        """Displacements ``(z_s, z_u)`` [m] and velocities [m/s] from the reference configuration."""
        self._x = [float(z[0]), float(z[1]), float(v[0]), float(v[1])]

    def _acc(self, zs: float, zu: float, vs: float, vu: float, f: float) -> tuple[float, float]:
        p = self.params
        fs = p.suspension_stiffness * (zs - zu) + p.suspension_damping * (vs - vu)
        return (-fs - p.sprung_mass * p.gravity) / p.sprung_mass, \
               (fs - p.unsprung_mass * p.gravity + f) / p.unsprung_mass

    def step(self, t: float, dt: float) -> None:
        zs, zu, vs, vu = self._x
        f, h = self._f, dt
        a1s, a1u = self._acc(zs, zu, vs, vu, f)
        z2s, z2u, v2s, v2u = zs + 0.5 * h * vs, zu + 0.5 * h * vu, vs + 0.5 * h * a1s, vu + 0.5 * h * a1u
        a2s, a2u = self._acc(z2s, z2u, v2s, v2u, f)
        z3s, z3u, v3s, v3u = zs + 0.5 * h * v2s, zu + 0.5 * h * v2u, vs + 0.5 * h * a2s, vu + 0.5 * h * a2u
        a3s, a3u = self._acc(z3s, z3u, v3s, v3u, f)
        z4s, z4u, v4s, v4u = zs + h * v3s, zu + h * v3u, vs + h * a3s, vu + h * a3u
        a4s, a4u = self._acc(z4s, z4u, v4s, v4u, f)
        h6 = h / 6.0
        self._x = [
            zs + h6 * (vs + 2.0 * v2s + 2.0 * v3s + v4s),
            zu + h6 * (vu + 2.0 * v2u + 2.0 * v3u + v4u),
            vs + h6 * (a1s + 2.0 * a2s + 2.0 * a3s + a4s),
            vu + h6 * (a1u + 2.0 * a2u + 2.0 * a3u + a4u),
        ]
        self._t = t + dt

    def outputs(self) -> dict[str, float]:
        zs, zu, vs, vu = self._x
        a_s, _ = self._acc(zs, zu, vs, vu, self._f)
        return {"cg_z": zs - self._ref[0], "cg_vz": vs, "cg_az": a_s, "pitch": 0.0, "roll": 0.0,
                "unsprung_z": zu - self._ref[1]}

    def get_state(self) -> dict[str, NDArray[np.float64]]:
        return {"x": np.array(self._x), "ref": np.array(self._ref), "fz": np.array([self._f]),
                "t": np.array([self._t])}

    def set_state(self, state: dict[str, NDArray[np.float64]]) -> None:
        self._x = [float(v) for v in state["x"]]
        self._ref = [float(v) for v in state["ref"]]
        self._f = float(state["fz"][0])
        self._t = float(state["t"][0])

    def terminate(self) -> None:
        pass
