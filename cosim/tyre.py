"""Tyre contact: the vertical force law and the contact-patch geometry.

Force law
---------
A point-contact penalty spring-dashpot that cannot pull::

    delta = z_surface - z_tyre          (compression of the undeformed tyre, > 0 in contact)
    fz    = max(0, k delta + c delta')  if delta > 0, else 0

:func:`tyre_force` evaluates it for all contacts at once; the one definition is the numba
function :func:`vehicle_models.tyre_law.tyre_law` (re-exported here as :func:`tyre_law`), which the
compiled exchange calls too.

Contact patch
-------------
The patch area follows from the inflation pressure, ``A = fz / p`` (the
paper's basis, section 3.3). :class:`PatchModel` turns the area into a
rectangle or an ellipse with one of these rules (``length`` along ``x``, the
direction of travel; ``width`` along ``y``):

``"ratio"`` (default)
    Fixed length/width ratio ``aspect``. Default 0.8712/0.6 = 1.452: the
    equivalent rectangle of the Portland Cement Association (PCA, 1966;
    Huang, *Pavement Analysis and Design*, section 1.2.3), ``0.8712 L`` long
    and ``0.6 L`` wide for the tyre-print length ``L``.
``"width"``
    Fixed width = the tyre's tread width, ``length = A / width``.
``"paper"``
    Eq. (1) of Cao et al., ``L_x = W g / (2.16 P)`` (``W`` wheel load in kg,
    ``g`` in m/s^2, ``P`` in Pa). As printed it is dimensionally an *area*
    (``W g / P`` is the contact area in m^2), so it cannot be a length as it
    stands. We read it as the area divided by a fixed contact width of
    0.216 m (the constant "2.16" in decimetres; 0.216 m is the tread width of
    the 10.00-20 / 11.00-20 tyres of the EQ1168G1): ``L_x = W g / (P *
    0.216 m)``, width 0.216 m. This keeps ``A = W g / P`` exactly and gives
    the standard 26.2 kN wheel load at 0.7 MPa a 0.173 m x 0.216 m patch.
``"paper_sqrt"``
    The other dimensionally consistent reading, ``L_x^2 = W g / (2.16 P)``
    with width ``2.16 L_x`` (a print 2.16 times wider than long, 0.131 m x
    0.284 m for the same load), which fits a wide-base single tyre (the
    paper's Fig. 3). Offered for comparison.

Longitudinal force
------------------
Each tyre also gets a longitudinal force ``fx`` (the force of the pavement on
the tyre along ``x``, positive in the direction of travel; the pavement
receives ``-fx``), see :func:`longitudinal_forces`::

    fx_i = fz_i (m a / sum_j fz_j - f_r [v > 0])

* rolling resistance: ``f_r fz_i`` against the motion while the vehicle rolls
  (``v > 0``; zero at rest), ``f_r`` = :attr:`PatchModel.rolling_resistance`;
* braking / traction: the force ``m a`` that the prescribed acceleration ``a``
  of the vehicle's mass ``m`` needs (:class:`vehicle_models.travel.SpeedProfile`),
  shared among the tyres in proportion to their normal loads (the same
  adhesion used on every tyre, the usual assumption of a braking
  distribution matched to the axle loads); it includes the contacts on the
  rigid approach road.

The drive force that balances rolling resistance at constant speed is not
resolved per tyre (it acts at ground level under the drive axle, so it moves no
load between the axles); the pavement sees each tyre's rolling resistance.
The tangential traction has the patch's pressure profile (``tau = fx / fz * p``,
a uniform friction ratio over the patch), so it is spread by the same
consistent weights as the vertical force.

Pressure profile
----------------
On the normalised patch ``xi = 2 (x - x_c)/length``, ``eta = 2 (y -
y_c)/width`` in ``[-1, 1]^2`` (rectangle) or the unit disc (ellipse):

``"uniform"``
    ``p = fz / A``.
``"bowl"``
    The "upside-down bowl" of the paper's Fig. 9 (about 0.7 MPa over most of
    the patch, 2 MPa at the centre at 0.7 MPa inflation, same total force):
    a plateau plus a compact central dome, ``p = (fz/A) (c0 + c1 (1 -
    rho^2/r0^2)^2)`` for ``rho = sqrt(xi^2 + eta^2) < r0`` and ``(fz/A) c0``
    elsewhere, ``c0 + c1 = bowl_peak_ratio`` (centre / mean, default 2/0.7),
    ``c0, c1`` such that the profile integrates exactly to ``fz``. With ``r0 =
    0.25`` the plateau is 0.678 MPa (rectangle) or 0.672 MPa (ellipse) at
    0.7 MPa. The one definition is :func:`pavement.contact.bowl_profile`
    (:func:`bowl_shape` is the same function); the pavement's load weights
    integrate the same profile.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from pavement.contact import bowl_profile
from vehicle_models.tyre_law import tyre_force, tyre_law

__all__ = [
    "tyre_force",
    "tyre_law",
    "RULES",
    "patch_dimensions",
    "contact_area",
    "PCA_ASPECT",
    "PAPER_PATCH_WIDTH",
    "PatchModel",
    "bowl_shape",
    "longitudinal_forces",
    "ROLLING_RESISTANCE_TRUCK",
]

ROLLING_RESISTANCE_TRUCK = 0.008
"""Rolling-resistance coefficient of a radial truck tyre on asphalt at highway speeds [-]: the
scenario default (measured 0.006-0.010 for truck tyres on smooth asphalt/concrete; Wong, *Theory
of Ground Vehicles*, 4th ed., 2008, Table 1.1 and Fig. 1.10; Gillespie, *Fundamentals of Vehicle
Dynamics*, 1992, ch. 10)."""

PCA_ASPECT = 0.8712 / 0.6
"""Length/width of the PCA equivalent rectangle (0.8712 L x 0.6 L) [-]."""

PAPER_PATCH_WIDTH = 0.216
"""Contact width [m] implied by our reading of eq. (1) of Cao et al. (see module docstring)."""

PAPER_SQRT_RATIO = 2.16
"""Width/length of the patch under the alternative reading ``L_x^2 = W g / (2.16 P)`` [-]."""


#: codes of :attr:`PatchModel.length_rule` (index in this tuple)
RULES = ("ratio", "width", "paper", "paper_sqrt")


@njit(cache=True)
def patch_dimensions(fz, pressure, tread, rule, aspect, shape_factor, paper_width, sqrt_ratio, length, width):
    """Patch length and width of contact forces ``fz`` (the numba kernel behind :meth:`PatchModel.dimensions`).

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



def contact_area(fz: ArrayLike, pressure: ArrayLike) -> NDArray[np.float64]:
    """Contact area ``fz / pressure`` [m^2] (0 for ``fz <= 0``)."""
    return np.maximum(np.asarray(fz, dtype=float), 0.0) / np.asarray(pressure, dtype=float)


bowl_shape = bowl_profile
"""The bowl profile, :func:`pavement.contact.bowl_profile` (``bowl_shape(xi, eta, shape, peak_ratio, radius)``)."""


def _inside(xi: NDArray[np.float64], eta: NDArray[np.float64], shape: str) -> NDArray[np.bool_]:
    if shape == "rectangle":
        return (np.abs(xi) <= 1.0) & (np.abs(eta) <= 1.0)
    return xi * xi + eta * eta <= 1.0


@dataclass(frozen=True)
class PatchModel:
    """Contact-patch shape, size rule and pressure profile.

    Attributes
    ----------
    shape : {"rectangle", "ellipse"}
    length_rule : {"ratio", "width", "paper", "paper_sqrt"}
        How the area ``fz / p`` becomes length and width (module docstring).
    aspect : float
        Length/width for ``"ratio"`` [-]; default :data:`PCA_ASPECT`.
    profile : {"uniform", "bowl"}
    bowl_peak_ratio : float
        Centre pressure / mean pressure of the bowl [-]; default 2/0.7.
    bowl_radius : float
        Normalised radius of the bowl's central dome, in (0, 1].
    rolling_resistance : float
        Rolling-resistance coefficient ``f_r`` [-], in [0, 0.1]; the longitudinal force of a
        rolling tyre is ``-f_r fz`` (module docstring). Default 0 here (no tangential load
        unless asked); scenarios default to :data:`ROLLING_RESISTANCE_TRUCK`.
    """

    shape: Literal["rectangle", "ellipse"] = "rectangle"
    length_rule: Literal["ratio", "width", "paper", "paper_sqrt"] = "ratio"
    aspect: float = PCA_ASPECT
    profile: Literal["uniform", "bowl"] = "uniform"
    bowl_peak_ratio: float = 2.0 / 0.7
    bowl_radius: float = 0.25
    rolling_resistance: float = 0.0

    def __post_init__(self) -> None:
        allowed = {"shape": ("rectangle", "ellipse"), "length_rule": ("ratio", "width", "paper", "paper_sqrt"),
                   "profile": ("uniform", "bowl")}
        for name, values in allowed.items():
            if getattr(self, name) not in values:
                raise ValueError(f"PatchModel.{name} = {getattr(self, name)!r} is not one of {list(values)}")
        if not (math.isfinite(self.aspect) and 0.05 <= self.aspect <= 20.0):
            raise ValueError(f"PatchModel.aspect = {self.aspect!r} is outside the allowed range [0.05, 20]")
        if not (math.isfinite(self.bowl_peak_ratio) and 1.0 <= self.bowl_peak_ratio <= 20.0):
            raise ValueError(
                f"PatchModel.bowl_peak_ratio = {self.bowl_peak_ratio!r} is outside the allowed range [1, 20]")
        if not (math.isfinite(self.bowl_radius) and 0.0 < self.bowl_radius <= 1.0):
            raise ValueError(f"PatchModel.bowl_radius = {self.bowl_radius!r} is outside the allowed range (0, 1]")
        if not (math.isfinite(self.rolling_resistance) and 0.0 <= self.rolling_resistance <= 0.1):
            raise ValueError(f"PatchModel.rolling_resistance = {self.rolling_resistance!r} is outside the allowed"
                             f" range [0, 0.1]")

    @property
    def shape_factor(self) -> float:
        """Area / (length * width): 1 for the rectangle, pi/4 for the ellipse."""
        return 1.0 if self.shape == "rectangle" else math.pi / 4.0

    def dimensions(self, fz: ArrayLike, pressure: ArrayLike, width: ArrayLike
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Patch length (along x) and width (along y) [m].

        Parameters
        ----------
        fz : array_like (n,)
            Contact forces [N].
        pressure : array_like (n,) or scalar
            Inflation pressures [Pa].
        width : array_like (n,) or scalar
            Tyre tread widths [m] (used by ``length_rule="width"``).

        Returns
        -------
        length, width : ndarray (n,)
            With ``area = shape_factor * length * width = fz / pressure``
            (zero length for zero force).
        """
        fz_arr, p_arr, w_arr = np.broadcast_arrays(np.asarray(fz, dtype=float), np.asarray(pressure, dtype=float),
                                                   np.asarray(width, dtype=float))
        shape = fz_arr.shape
        length = np.empty(shape)
        w = np.empty(shape)
        # the coupling's compiled exchange calls the same kernel
        patch_dimensions(np.ascontiguousarray(fz_arr).ravel(), np.ascontiguousarray(p_arr).ravel(),
                         np.ascontiguousarray(w_arr).ravel(), RULES.index(self.length_rule), float(self.aspect),
                         self.shape_factor, PAPER_PATCH_WIDTH, PAPER_SQRT_RATIO, length.reshape(-1), w.reshape(-1))
        return length, w

    def area(self, fz: ArrayLike, pressure: ArrayLike) -> NDArray[np.float64]:
        """Patch area ``fz / pressure`` [m^2]."""
        return contact_area(fz, pressure)

    def pressure(self, xi: ArrayLike, eta: ArrayLike, fz: ArrayLike, pressure: ArrayLike) -> NDArray[np.float64]:
        """Contact pressure [Pa] on the normalised patch.

        Parameters
        ----------
        xi, eta : array_like (m,)
            Normalised coordinates of the evaluation points.
        fz : array_like (n,)
            Contact forces [N].
        pressure : array_like (n,) or scalar
            Inflation pressures [Pa].

        Returns
        -------
        ndarray (n, m)
            Pressure (compressive, positive) of contact ``i`` at point ``j``;
            ``integral p dA = fz`` with ``dA = (length width / 4) dxi deta``,
            zero outside the patch.
        """
        fz_arr = np.atleast_1d(np.asarray(fz, dtype=float))
        p_mean = np.broadcast_to(np.asarray(pressure, dtype=float), fz_arr.shape)
        p_mean = np.where(fz_arr > 0.0, p_mean, 0.0)
        xi = np.atleast_1d(np.asarray(xi, dtype=float))
        eta = np.atleast_1d(np.asarray(eta, dtype=float))
        if self.profile == "uniform":
            s = np.where(_inside(xi, eta, self.shape), 1.0, 0.0)
        else:
            s = bowl_shape(xi, eta, self.shape, self.bowl_peak_ratio, self.bowl_radius)
        return p_mean[:, None] * s[None, :]

    def pressure_xy(self, x: ArrayLike, y: ArrayLike, xc: ArrayLike, yc: ArrayLike, fz: ArrayLike,
                    pressure: ArrayLike, width: ArrayLike) -> NDArray[np.float64]:
        """Contact pressure [Pa] at world points ``(x, y)`` (m,) from patches centred at ``(xc, yc)`` (n,).

        Returns
        -------
        ndarray (n, m)
            Pressure of patch ``i`` at point ``j`` (0 outside the patch).
        """
        fz_arr = np.atleast_1d(np.asarray(fz, dtype=float))
        length, w = self.dimensions(fz_arr, pressure, width)
        x = np.atleast_1d(np.asarray(x, dtype=float))
        y = np.atleast_1d(np.asarray(y, dtype=float))
        xc = np.broadcast_to(np.asarray(xc, dtype=float), fz_arr.shape)
        yc = np.broadcast_to(np.asarray(yc, dtype=float), fz_arr.shape)
        with np.errstate(divide="ignore", invalid="ignore"):
            xi = 2.0 * (x[None, :] - xc[:, None]) / length[:, None]
            eta = 2.0 * (y[None, :] - yc[:, None]) / w[:, None]
        xi = np.where(np.isfinite(xi), xi, 2.0)
        eta = np.where(np.isfinite(eta), eta, 2.0)
        p_mean = np.where(fz_arr > 0.0, np.broadcast_to(np.asarray(pressure, dtype=float), fz_arr.shape), 0.0)
        if self.profile == "uniform":
            s = np.where(_inside(xi, eta, self.shape), 1.0, 0.0)
        else:
            s = bowl_shape(xi, eta, self.shape, self.bowl_peak_ratio, self.bowl_radius)
        return p_mean[:, None] * s


def longitudinal_forces(fz: ArrayLike, mass_times_acceleration: float, rolling: float) -> NDArray[np.float64]:
    """Longitudinal force of the pavement on each tyre ``fx`` (n,) [N], positive along the travel.

    ``fx_i = fz_i (m a / sum fz - f_r)`` (0 for all when ``sum fz <= 0``); see the module docstring.

    Parameters
    ----------
    fz : array_like (n,)
        Vertical contact forces [N] (>= 0).
    mass_times_acceleration : float
        ``m a`` [N]: the vehicle's mass times its prescribed acceleration (negative braking).
    rolling : float
        Rolling-resistance coefficient in force now [-] (0 at rest).
    """
    fz = np.asarray(fz, dtype=float)
    total = 0.0
    for f in fz:  # in order, as the compiled exchange sums
        total += float(f)
    if not total > 0.0:
        return np.zeros_like(fz)
    return fz * (mass_times_acceleration / total - rolling)
