"""Multilayer linear-elastic (Burmister) solution for uniform circular surface loads.

A horizontally layered, linear-elastic, isotropic system (finite layers over an
elastic half-space) loaded on its surface by one or more uniform circular
vertical pressures. Each load is solved in its own axisymmetric frame
``(r, theta, z)`` by the Hankel-transform method of Burmister (1943), and the
fields are rotated into global ``x, y, z`` and superposed.

Conventions (project-wide)
--------------------------
* SI units: m, N, Pa.
* ``z`` points **up**; the pavement surface is ``z = 0``; points inside the
  pavement have ``z <= 0`` (depth ``= -z``).
* Displacements are positive along the axes: a downward deflection has
  ``u_z < 0``.
* Stresses and strains are **positive in tension**: vertical compression
  under a load gives ``s_zz < 0`` and ``e_zz < 0``.
* Stress and strain are returned in Voigt order ``(xx, yy, zz, yz, xz, xy)``.
  Shear strains are **tensor** components, ``e_xy = gamma_xy / 2`` (engineering
  shear strain ``gamma = 2 e``), so that ``e = (1+nu)/E s - nu/E tr(s) I``.

Method
------
For one Hankel parameter ``m`` the axisymmetric field in layer ``i`` is a
Love-function solution ``phi = J0(m r) f(z)`` with four coefficients. To keep
the per-``m`` linear system bounded for any ``m h`` (the classical ``exp(+m h)``
overflow / ill-conditioning of naive Burmister implementations), the two
growing solutions are written as decaying exponentials referenced to the
layer's *bottom* and the two decaying ones to its *top*::

    f ~ (c1 + c2 s) e^{-s} + (c3 + c4 t) e^{t},  s = m (d - d_top) >= 0,
                                                 t = m (d - d_bot) <= 0,

(``d`` = depth). Every matrix entry is then ``O(1)`` (``|x e^{-x}| <= 1/e``),
and the global ``(4 n - 2)`` square system (2 surface conditions, 4 continuity
conditions per interface, the half-space keeping only its decaying pair) is
solved for all quadrature nodes at once. Displacement rows are scaled by the
top layer's modulus so all entries are dimensionless.

The inverse Hankel integrals over ``m`` contain ``J1(m a)`` from the load and
``J0(m r)`` / ``J1(m r)`` from the field point. For points in the top layer the
exact half-space (Boussinesq) solution of the *top layer's material* is
subtracted from the integrand and added back in closed form (Lipschitz-Hankel
integrals in terms of complete and incomplete elliptic integrals; solid angle
of a disc, Paxton 1959; ring potential; current-loop vector potential and
field). After this subtraction every integrand decays at least like
``exp(-m h1)`` (``h1`` = top-layer thickness), also for points *on* the
surface and under the load edge, so the integral is truncated where
``m d_eff = tail`` (default 40, ``exp(-40) ~ 4e-18``), ``d_eff`` being the
smallest decay length over the requested points (``2 h1 - depth`` in the top
layer, the depth itself below it). The truncated range is split into panels no
wider than ``pi / (a_max + r_max)`` (so each panel covers at most half an
oscillation of the Bessel products), graded geometrically near ``m = 0`` to
resolve the slow ``exp(-2 m H)`` variation of deep interfaces, and each panel
is integrated with Gauss-Legendre.

Accuracy (measured, see ``tests/test_layered_elastic.py``): half-space
closed forms to ~1e-13; layered integrals converged to ~1e-12 relative at the
default settings on the Table 1 pavement (~1e-10 for 1e4 modulus contrasts);
results are invariant (to ~1e-15 on Table 1, ~1e-10 at 1e4 contrast) under
splitting a layer into sublayers of the same material, including the 2 m
subgrade of the Table 1 pavement.

Cost: one batched ``(4n-2)``-square solve per quadrature node plus
``O(nodes x points x loads)`` Bessel evaluations; the node count scales like
``tail (a_max + r_max) / (pi d_eff)`` -- about 1000 nodes, ~30 ms for 100
points and two loads on Table 1. Very thin top layers combined with far
points (e.g. ``h1 = 1 cm`` and ``r = 10 m``) need ~1e5 nodes (~0.5 s).

Points exactly on the surface at the load edge (``r = a``) get the mean of the
one-sided limits of the discontinuous surface stresses.

Interfaces are fully bonded by default; ``bonded=False`` (or a per-interface
sequence of booleans) makes interfaces frictionless (continuous normal
displacement and normal stress, zero shear stress on both faces).

Example
-------
One rear tyre of the 16 t EQ1168G1 truck (rear axle 2/3 of 16000 * 9.81 N over
four tyres, about 26.2 kN per tyre at 0.7 MPa, radius ~0.109 m), dual tyres at
0.32 m centre-to-centre, on the Table 1 pavement (static/compressive moduli)::

    >>> from pavement.layered_elastic import ElasticLayer, CircularLoad, layered_response
    >>> layers = [ElasticLayer(1200e6, 0.35, 0.15), ElasticLayer(2000e6, 0.20, 0.34),
    ...           ElasticLayer(1000e6, 0.30, 0.20), ElasticLayer(80e6, 0.40, 2.0),
    ...           ElasticLayer(80e6, 0.40, None)]
    >>> F = 2.0 / 3.0 * 16000 * 9.81 / 4
    >>> loads = [CircularLoad.from_force(-0.16, 0.0, F, 0.7e6),
    ...          CircularLoad.from_force(+0.16, 0.0, F, 0.7e6)]
    >>> res = layered_response(layers, loads, [[0.0, 0.0, 0.0], [0.16, 0.0, -0.15]])
    >>> res.displacement.shape, res.stress.shape
    ((2, 3), (2, 6))

Command line::

    python -m pavement.layered_elastic \\
        --layers "1200e6,0.35,0.15;2000e6,0.2,0.34;1000e6,0.3,0.2;80e6,0.4,2.0;80e6,0.4" \\
        --load=-0.16,0,26160,0.7e6 --load=0.16,0,26160,0.7e6 --points "0,0,0;0.16,0,-0.15;0,0,-0.69"

References
----------
* D. M. Burmister, "The theory of stresses and displacements in layered
  systems and applications to the design of airport runways", Proc. HRB 23
  (1943); J. Appl. Phys. 16 (1945) 89-94, 126-127, 296-302.
* S. Timoshenko, J. N. Goodier, *Theory of Elasticity*, 3rd ed. (Love's
  stress function, Boussinesq problem).
* R. G. Ahlvin, H. H. Ulery, "Tabulated values for determining the complete
  pattern of stresses, strains and deflections beneath a uniform circular load
  on a homogeneous half space", HRB Bull. 342 (1962).
* G. Eason, B. Noble, I. N. Sneddon, "On certain integrals of Lipschitz-Hankel
  type involving products of Bessel functions", Phil. Trans. R. Soc. A 247
  (1955) 529-551.
* F. Paxton, "Solid angle calculation for a circular disk", Rev. Sci. Instrum.
  30 (1959) 254.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import special

logger = logging.getLogger(__name__)

__all__ = [
    "ElasticLayer",
    "CircularLoad",
    "LayeredResult",
    "layered_response",
    "deflection",
    "halfspace_circular_load",
    "elastic_layers_from",
    "main",
]

#: Depth tolerance [m] within which a point is treated as lying on an interface.
INTERFACE_TOL = 1e-9


# --------------------------------------------------------------------------------------
# Input types
# --------------------------------------------------------------------------------------
def _num(x: object) -> str:
    """A value for an error message: plain Python repr for numbers (``3.0``, not ``np.float64(3.0)``)."""
    if isinstance(x, (np.integer, np.floating)):
        return repr(x.item())
    return repr(x)


def _is_real(x: object) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool)


@dataclass(frozen=True)
class ElasticLayer:
    """One horizontal linear-elastic layer (structures are listed top to bottom).

    Attributes
    ----------
    E : float
        Young's modulus [Pa], ``E > 0``.
    nu : float
        Poisson's ratio [-], ``-1 < nu <= 0.5`` (0.5 = incompressible is allowed).
    thickness : float or None
        Layer thickness [m], ``> 0``; ``None`` (or ``inf``) for the bottom
        half-space. Only the last layer of a structure may be a half-space.
    """

    E: float
    nu: float
    thickness: float | None

    def __post_init__(self) -> None:
        if not _is_real(self.E) or not (math.isfinite(self.E) and self.E > 0):
            raise ValueError(f"ElasticLayer.E={_num(self.E)} must be a finite modulus > 0 Pa")
        if not _is_real(self.nu) or not (-1.0 < self.nu <= 0.5):
            raise ValueError(f"ElasticLayer.nu={_num(self.nu)} must satisfy -1 < nu <= 0.5")
        t = self.thickness
        if t is not None:
            if not _is_real(t) or math.isnan(t) or not t > 0:
                raise ValueError(
                    f"ElasticLayer.thickness={_num(t)} must be > 0 m (or None / inf for the bottom half-space)"
                )

    @property
    def is_halfspace(self) -> bool:
        """True when ``thickness`` is ``None`` or infinite."""
        return self.thickness is None or math.isinf(self.thickness)


@dataclass(frozen=True)
class CircularLoad:
    """Uniform vertical pressure on a circular area of the surface.

    Attributes
    ----------
    x, y : float
        Centre of the loaded circle [m].
    radius : float
        Radius ``a`` [m], ``> 0``.
    pressure : float
        Contact pressure [Pa]; positive = downward (compressive). Total force
        ``pi a^2 p`` [N].
    """

    x: float
    y: float
    radius: float
    pressure: float

    def __post_init__(self) -> None:
        for name in ("x", "y"):
            v = getattr(self, name)
            if not _is_real(v) or not math.isfinite(v):
                raise ValueError(f"CircularLoad.{name}={_num(v)} must be a finite coordinate [m]")
        if not _is_real(self.radius) or not (math.isfinite(self.radius) and self.radius > 0):
            raise ValueError(f"CircularLoad.radius={_num(self.radius)} must be a finite radius > 0 m")
        if not _is_real(self.pressure) or not math.isfinite(self.pressure):
            raise ValueError(f"CircularLoad.pressure={_num(self.pressure)} must be a finite pressure [Pa] (> 0 downward)")

    @classmethod
    def from_force(cls, x: float, y: float, force: float, pressure: float) -> "CircularLoad":
        """Load of total ``force`` [N] > 0 at ``pressure`` [Pa] > 0; ``radius = sqrt(F / (pi p))``."""
        if not _is_real(force) or not (math.isfinite(force) and force > 0):
            raise ValueError(f"force={_num(force)} must be a finite force > 0 N")
        if not _is_real(pressure) or not (math.isfinite(pressure) and pressure > 0):
            raise ValueError(f"pressure={_num(pressure)} must be a finite pressure > 0 Pa")
        return cls(float(x), float(y), math.sqrt(force / (math.pi * pressure)), float(pressure))

    @property
    def force(self) -> float:
        """Total vertical force ``pi a^2 p`` [N]."""
        return math.pi * self.radius**2 * self.pressure


@dataclass(frozen=True)
class LayeredResult:
    """Response at the requested points (arrays are read-only).

    Attributes
    ----------
    points : ndarray, shape (n, 3)
        The evaluation points ``[x, y, z]`` [m] (``z <= 0``).
    displacement : ndarray, shape (n, 3)
        ``[u_x, u_y, u_z]`` [m]; downward deflection is ``u_z < 0``.
    stress : ndarray, shape (n, 6)
        Cauchy stress [Pa], Voigt order ``(xx, yy, zz, yz, xz, xy)``, tension
        positive, global axes.
    strain : ndarray, shape (n, 6)
        Small strain [-], same order and axes; **tensor** shear components
        (``e_xy = gamma_xy / 2``), tension positive.
    layer_index : ndarray of int, shape (n,)
        Index (0 = top) of the layer whose material was used at each point
        (points on an interface: the layer below unless ``interface_side="above"``).
    """

    points: NDArray[np.float64]
    displacement: NDArray[np.float64]
    stress: NDArray[np.float64]
    strain: NDArray[np.float64]
    layer_index: NDArray[np.int64]

    def __post_init__(self) -> None:
        for name in ("points", "displacement", "stress", "strain", "layer_index"):
            getattr(self, name).flags.writeable = False

    @property
    def deflection(self) -> NDArray[np.float64]:
        """Downward deflection ``-u_z`` [m], shape (n,)."""
        return -self.displacement[:, 2]


def elastic_layers_from(layers: Sequence[object], analysis: str = "static") -> list[ElasticLayer]:
    """Convert :class:`pavement.materials.Layer`-like objects to :class:`ElasticLayer`.

    Parameters
    ----------
    layers : sequence
        Objects with ``thickness``, ``nu`` and ``E`` / ``E_static`` attributes
        (or a ``modulus(analysis)`` method), top to bottom.
    analysis : {"static", "dynamic"}
        Which modulus to use; ``"static"`` uses the compressive modulus.
    """
    out = []
    for ly in layers:
        if hasattr(ly, "modulus"):
            E = ly.modulus(analysis)
        else:
            E = ly.E_static if analysis == "static" else ly.E
        out.append(ElasticLayer(float(E), float(ly.nu), ly.thickness))
    return out


# --------------------------------------------------------------------------------------
# Half-space (Boussinesq) closed forms for a uniform circular load
# --------------------------------------------------------------------------------------
def _ellip_series_coeffs(nterms: int = 30) -> tuple[NDArray, NDArray]:
    """Power-series coefficients (in the parameter m) of (2-m)K-2E and (1-m/2)E-(1-m)K, over pi/2."""
    c = np.empty(nterms + 1)
    c[0] = 1.0
    for n in range(1, nterms + 1):
        c[n] = c[n - 1] * ((2 * n - 1) / (2 * n)) ** 2
    e = -c / (2 * np.arange(nterms + 1) - 1.0)
    cm1 = np.concatenate([[0.0], c[:-1]])
    em1 = np.concatenate([[0.0], e[:-1]])
    h1 = 2 * c - cm1 - 2 * e
    h2 = e - 0.5 * em1 - c + cm1
    return h1, h2


_H1C, _H2C = _ellip_series_coeffs()
_SERIES_M = 0.05


def _poly(coef: NDArray, x: NDArray) -> NDArray:
    out = np.zeros_like(x)
    for cc in coef[::-1]:
        out = out * x + cc
    return out


def _h1h2(m: NDArray, K: NDArray, E: NDArray) -> tuple[NDArray, NDArray]:
    """``(2-m)K - 2E`` and ``(1-m/2)E - (1-m)K`` without cancellation for small ``m``."""
    h1 = (2 - m) * K - 2 * E
    h2 = (1 - 0.5 * m) * E - (1 - m) * K
    small = m < _SERIES_M
    if np.any(small):
        ms = m[small]
        h1[small] = 0.5 * np.pi * _poly(_H1C, ms)
        h2[small] = 0.5 * np.pi * _poly(_H2C, ms)
    return h1, h2


def _halfspace_integrals(R: NDArray, Z: NDArray) -> dict[str, NDArray]:
    """Dimensionless Lipschitz-Hankel integrals for a unit-radius disc.

    With ``a = 1``, ``R = r / a >= 0`` and ``Z = depth / a >= 0``; ``Ipq^l = int_0^inf
    k^l J_p(k) J_q(k R) e^{-k Z} dk``. Returns ``I100``, ``ZI101`` (= Z I10^1),
    ``ZI110``, ``ZI111``, ``P`` (= I10^-1), ``Q`` (= I11^-1), ``QoR`` (= Q/R) and
    ``ZI110oR`` (= Z I11^0 / R), all finite on the axis, on the surface and at
    the load edge (R = 1, Z = 0), where the mean of the one-sided limits is used.
    """
    R = np.asarray(R, dtype=float)
    Z = np.asarray(Z, dtype=float)
    out = {k: np.zeros_like(R) for k in ("I100", "ZI101", "ZI110", "ZI111", "P", "Q", "QoR", "ZI110oR")}

    rho2 = 1.0 + Z * Z
    rho = np.sqrt(rho2)
    axis = R < 2e-3 * rho
    edge = (~axis) & (Z == 0) & (R == 1.0)
    gen = ~(axis | edge)

    # --- near the axis: Taylor series in R (error O(R^4)) ---
    if np.any(axis):
        Ra, Za, ra = R[axis], Z[axis], rho[axis]
        Lm1 = ra - Za
        L0 = 1.0 - Za / ra
        L1 = 1.0 / ra**3
        L2 = 3.0 * Za / ra**5
        L3 = 3.0 * (4.0 * Za**2 - 1.0) / ra**7
        L4 = 15.0 * Za * (4.0 * Za**2 - 3.0) / ra**9
        R2 = Ra * Ra
        out["I100"][axis] = L0 - R2 / 4 * L2
        out["ZI101"][axis] = Za * (L1 - R2 / 4 * L3)
        out["ZI110"][axis] = Za * Ra * (L1 / 2 - R2 / 16 * L3)
        out["ZI111"][axis] = Za * Ra * (L2 / 2 - R2 / 16 * L4)
        out["P"][axis] = Lm1 - R2 / 4 * L1
        out["Q"][axis] = Ra * (L0 / 2 - R2 / 16 * L2)
        out["QoR"][axis] = L0 / 2 - R2 / 16 * L2
        out["ZI110oR"][axis] = Za * (L1 / 2 - R2 / 16 * L3)

    # --- exactly at the load edge on the surface ---
    if np.any(edge):
        out["I100"][edge] = 0.5
        out["P"][edge] = 2.0 / np.pi
        out["Q"][edge] = 0.5
        out["QoR"][edge] = 0.5
        # Z * (...) terms vanish (Z = 0)

    if np.any(gen):
        Rg, Zg = R[gen], Z[gen]
        b2 = (1.0 + Rg) ** 2 + Zg**2
        a2 = (1.0 - Rg) ** 2 + Zg**2
        b = np.sqrt(b2)
        m = 4.0 * Rg / b2
        m1 = a2 / b2  # complementary parameter 1 - m, computed without cancellation
        K = special.ellipkm1(m1)
        E = special.ellipe(m)
        xi = np.arctan2(Zg, np.abs(1.0 - Rg))
        Fi = special.ellipkinc(xi, m1)
        Ei = special.ellipeinc(xi, m1)
        zpos = Zg > 0
        # Heuman's Lambda0(xi, k); at Z = 0, xi = 0 and Lambda0 = 0.
        lam0 = np.where(zpos, (2.0 / np.pi) * (E * Fi + K * (Ei - Fi)), 0.0)
        zk = np.where(zpos, Zg * K / b, 0.0)
        inside = Rg <= 1.0
        omega = np.where(inside, 2 * np.pi - 2 * zk - np.pi * lam0, -2 * zk + np.pi * lam0)
        omega_swap = 2 * np.pi - 4 * zk - omega  # disc of radius R seen from radial position 1
        h1, h2 = _h1h2(m, K, E)
        I100 = omega / (2 * np.pi)
        I010 = omega_swap / (2 * np.pi * Rg)
        I110 = b * h1 / (2 * np.pi * Rg)
        with np.errstate(divide="ignore", invalid="ignore"):
            ZI101 = np.where(zpos, Zg * ((1 - Rg**2 - Zg**2) * E + a2 * K) / (np.pi * a2 * b), 0.0)
            ZI111 = np.where(zpos, Zg * Zg * b * h2 / (np.pi * a2 * Rg), 0.0)
        kcoef = 1.0 - Rg**2 - Zg**2
        P = np.where(kcoef != 0.0, kcoef * K, 0.0) / (np.pi * b) + b * E / np.pi - Zg * I100
        ZI110 = Zg * I110
        Q = 0.5 * (Rg * I100 + I010 - ZI110)
        out["I100"][gen] = I100
        out["ZI101"][gen] = ZI101
        out["ZI110"][gen] = ZI110
        out["ZI111"][gen] = ZI111
        out["P"][gen] = P
        out["Q"][gen] = Q
        out["QoR"][gen] = Q / Rg
        out["ZI110oR"][gen] = ZI110 / Rg
    return out


def _halfspace_cyl(
    r: NDArray, depth: NDArray, radius: float, pressure: float, E: float, nu: float
) -> tuple[NDArray, ...]:
    """Half-space cylindrical response ``(u_r, w, s_rr, s_tt, s_zz, t_rz)`` with depth-down ``w``, ``t_rz``."""
    I = _halfspace_integrals(r / radius, depth / radius)
    k = (1.0 + nu) / E
    pa = pressure * radius
    u_r = pa * k * ((2 * nu - 1) * I["Q"] + I["ZI110"])
    w = pa * k * (2 * (1 - nu) * I["P"] + depth / radius * I["I100"])
    s_zz = -pressure * (I["I100"] + I["ZI101"])
    t_rz = -pressure * I["ZI111"]
    hoop = (2 * nu - 1) * I["QoR"] + I["ZI110oR"]
    s_rr = pressure * (-I["I100"] + I["ZI101"] - hoop)
    s_tt = pressure * (-2 * nu * I["I100"] + hoop)
    return u_r, w, s_rr, s_tt, s_zz, t_rz


def halfspace_circular_load(
    E: float, nu: float, load: CircularLoad, points: ArrayLike
) -> LayeredResult:
    """Closed-form response of a homogeneous half-space to one uniform circular load.

    Exact (elliptic-integral) Boussinesq/Love solution, valid everywhere
    including the surface, the axis and the load edge.

    Parameters
    ----------
    E : float
        Young's modulus [Pa].
    nu : float
        Poisson's ratio [-].
    load : CircularLoad
        The load.
    points : array_like, shape (n, 3)
        ``[x, y, z]`` [m] with ``z <= 0``.

    Returns
    -------
    LayeredResult
        Same conventions as :func:`layered_response`.
    """
    return layered_response([ElasticLayer(E, nu, None)], [load], points)


# --------------------------------------------------------------------------------------
# Layered system in the Hankel domain
# --------------------------------------------------------------------------------------
def _basis(nu: float, kap: float, s: NDArray, t: NDArray, halfspace: bool) -> NDArray:
    """Basis state vectors ``(..., 4 quantities [U, W, S, T], 4 coefficients)``.

    ``U = E_ref m u_r^``, ``W = E_ref m w^`` (depth-down), ``S = s_zz^``,
    ``T = t_rz^`` (depth-down), for a unit coefficient; ``kap = (1+nu) E_ref / E``.
    """
    es = np.exp(-s)
    B = np.zeros(s.shape + (4, 4))
    q = 1.0 - 2.0 * nu
    B[..., 0, 0] = -kap * es
    B[..., 1, 0] = -kap * es
    B[..., 2, 0] = es
    B[..., 3, 0] = es
    B[..., 0, 1] = kap * (1.0 - s) * es
    B[..., 1, 1] = -kap * (s + 2.0 * q) * es
    B[..., 2, 1] = (q + s) * es
    B[..., 3, 1] = (s - 2.0 * nu) * es
    if not halfspace:
        et = np.exp(t)
        B[..., 0, 2] = kap * et
        B[..., 1, 2] = -kap * et
        B[..., 2, 2] = -et
        B[..., 3, 2] = et
        B[..., 0, 3] = kap * (1.0 + t) * et
        B[..., 1, 3] = kap * (2.0 * q - t) * et
        B[..., 2, 3] = (q - t) * et
        B[..., 3, 3] = (2.0 * nu + t) * et
    return B


def _solve_coefficients(
    E: NDArray, nu: NDArray, h: NDArray, bonded: NDArray, m: NDArray
) -> NDArray:
    """Layer coefficients ``(Nm, n_layers, 4)`` for a unit surface pressure amplitude.

    Surface conditions: ``S(0) = -1`` (compressive unit amplitude), ``T(0) = 0``.
    """
    n = len(E)
    Nm = m.size
    Eref = E[0]
    kap = (1.0 + nu) * Eref / E
    N = 4 * (n - 1) + 2
    A = np.zeros((Nm, N, N))
    rhs = np.zeros((Nm, N, 1))
    rhs[:, 0, 0] = -1.0
    zero = np.zeros(Nm)

    def cols(i: int) -> slice:
        return slice(4 * i, 4 * i + (2 if i == n - 1 else 4))

    def top(i: int) -> NDArray:
        hs = i == n - 1
        B = _basis(nu[i], kap[i], zero, zero if hs else -m * h[i], hs)
        return B[..., : (2 if hs else 4)]

    def bottom(i: int) -> NDArray:
        return _basis(nu[i], kap[i], m * h[i], zero, False)

    Bt0 = top(0)
    A[:, 0, cols(0)] = Bt0[:, 2, :]
    A[:, 1, cols(0)] = Bt0[:, 3, :]
    for i in range(n - 1):
        r0 = 2 + 4 * i
        Bb = bottom(i)
        Bt = top(i + 1)
        if bonded[i]:
            A[:, r0 : r0 + 4, cols(i)] = Bb
            A[:, r0 : r0 + 4, cols(i + 1)] = -Bt
        else:
            A[:, r0, cols(i)] = Bb[:, 1, :]
            A[:, r0, cols(i + 1)] = -Bt[:, 1, :]
            A[:, r0 + 1, cols(i)] = Bb[:, 2, :]
            A[:, r0 + 1, cols(i + 1)] = -Bt[:, 2, :]
            A[:, r0 + 2, cols(i)] = Bb[:, 3, :]
            A[:, r0 + 3, cols(i + 1)] = Bt[:, 3, :]
    x = np.linalg.solve(A, rhs)[..., 0]
    C = np.zeros((Nm, n, 4))
    for i in range(n):
        c = cols(i)
        C[:, i, : c.stop - c.start] = x[:, c]
    return C


def _m_grid(
    m_max: float, w_osc: float, length: float, n_gauss: int
) -> tuple[NDArray, NDArray]:
    """Gauss-Legendre nodes and weights on ``[0, m_max]``.

    Panels grow geometrically (ratio 1.5) from ``0.5 / length`` up to the
    oscillation width ``w_osc`` and are uniform beyond.
    """
    first = min(w_osc, 0.5 / length, m_max)
    edges = [0.0, first]
    while edges[-1] < m_max:
        edges.append(min(m_max, edges[-1] + min(w_osc, 0.5 * edges[-1])))
    edges_a = np.asarray(edges)
    lo, hi = edges_a[:-1], edges_a[1:]
    x, wq = np.polynomial.legendre.leggauss(n_gauss)
    half = 0.5 * (hi - lo)
    mid = 0.5 * (hi + lo)
    nodes = (mid[:, None] + half[:, None] * x[None, :]).ravel()
    weights = (half[:, None] * wq[None, :]).ravel()
    return nodes, weights


def _j1_over_x(x: NDArray, j1x: NDArray) -> NDArray:
    """``J1(x)/x`` given ``j1x = J1(x)``, with the series ``1/2 - x^2/16`` near ``x = 0``."""
    small = np.abs(x) < 1e-4
    out = np.divide(j1x, x, out=np.empty_like(x), where=~small)
    xs = x[small]
    out[small] = 0.5 - xs * xs / 16.0
    return out


def _validate_layers(layers: Sequence[ElasticLayer]) -> None:
    if isinstance(layers, ElasticLayer) or len(layers) == 0:
        raise ValueError("layers must be a non-empty sequence of ElasticLayer (top to bottom)")
    for i, ly in enumerate(layers):
        if not isinstance(ly, ElasticLayer):
            raise ValueError(f"layers[{i}] must be an ElasticLayer, got {type(ly).__name__}")
        last = i == len(layers) - 1
        if last and not ly.is_halfspace:
            raise ValueError(
                f"layers[{i}].thickness={_num(ly.thickness)}: the last layer must be the half-space (thickness None)"
            )
        if not last and ly.is_halfspace:
            raise ValueError(
                f"layers[{i}].thickness={_num(ly.thickness)}: only the last layer may be a half-space; "
                "upper layers need a finite thickness > 0 m"
            )


def layered_response(
    layers: Sequence[ElasticLayer],
    loads: Sequence[CircularLoad],
    points: ArrayLike,
    bonded: bool | Sequence[bool] = True,
    *,
    interface_side: Literal["below", "above"] = "below",
    n_gauss: int = 12,
    panel_fraction: float = 1.0,
    tail: float = 40.0,
    chunk_size: int = 500_000,
) -> LayeredResult:
    """Displacements, stresses and strains of a layered elastic system under circular loads.

    Parameters
    ----------
    layers : sequence of ElasticLayer
        Layers from the surface down; the last one is the half-space
        (``thickness=None``).
    loads : sequence of CircularLoad
        Uniform circular surface pressures (superposed).
    points : array_like, shape (n, 3) or (3,)
        Evaluation points ``[x, y, z]`` [m], ``z <= 0`` (depth ``-z``).
    bonded : bool or sequence of bool, optional
        ``True`` (default): all interfaces fully bonded. ``False``: all
        frictionless. A sequence of ``len(layers) - 1`` flags sets each
        interface (top first).
    interface_side : {"below", "above"}, keyword-only
        For points within ``INTERFACE_TOL`` (1e-9 m) of an interface, take the
        material (and the strain / horizontal stresses, which jump there) of
        the layer below (default) or above.
    n_gauss : int, keyword-only
        Gauss-Legendre nodes per panel (default 12).
    panel_fraction : float, keyword-only
        Panel width as a fraction of ``pi / (a_max + r_max)`` (default 1).
    tail : float, keyword-only
        Truncation ``m_max = tail / d_eff`` of the Hankel integral (default 40).
    chunk_size : int, keyword-only
        Maximum number of (node, point) pairs processed at once (memory bound).

    Returns
    -------
    LayeredResult
        ``displacement`` (n, 3) [m], ``stress`` (n, 6) [Pa], ``strain`` (n, 6)
        [-] in global axes, Voigt order ``(xx, yy, zz, yz, xz, xy)``, tension
        positive, tensor shear strains.

    Raises
    ------
    ValueError
        For invalid layers, loads, points, ``bonded`` or keyword values.
    """
    _validate_layers(layers)
    if isinstance(loads, CircularLoad):
        loads = [loads]
    loads = list(loads)
    if len(loads) == 0:
        raise ValueError("loads must be a non-empty sequence of CircularLoad")
    for i, ld in enumerate(loads):
        if not isinstance(ld, CircularLoad):
            raise ValueError(f"loads[{i}] must be a CircularLoad, got {type(ld).__name__}")
    pts = np.array(points, dtype=float)
    if pts.ndim == 1 and pts.shape == (3,):
        pts = pts[None, :]
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (n, 3) [x, y, z], got shape {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError("points must be finite [m]")
    if np.any(pts[:, 2] > 0):
        bad = int(np.argmax(pts[:, 2] > 0))
        raise ValueError(f"points[:, 2] (z) must be <= 0 (z up, surface at 0); points[{bad}] has z={_num(pts[bad, 2])}")
    if interface_side not in ("below", "above"):
        raise ValueError(f"interface_side={interface_side!r} must be 'below' or 'above'")
    if not (isinstance(n_gauss, (int, np.integer)) and 2 <= n_gauss <= 200):
        raise ValueError(f"n_gauss={_num(n_gauss)} must be an integer in [2, 200]")
    if not (math.isfinite(panel_fraction) and 0 < panel_fraction <= 4):
        raise ValueError(f"panel_fraction={_num(panel_fraction)} must be in (0, 4]")
    if not (math.isfinite(tail) and 5 <= tail <= 200):
        raise ValueError(f"tail={_num(tail)} must be in [5, 200]")

    n_layers = len(layers)
    if isinstance(bonded, (bool, np.bool_)):
        bonded_arr = np.full(max(n_layers - 1, 0), bool(bonded))
    else:
        bonded_list = list(bonded)
        if len(bonded_list) != n_layers - 1 or not all(isinstance(b, (bool, np.bool_)) for b in bonded_list):
            raise ValueError(
                f"bonded must be a bool or a sequence of {n_layers - 1} bools (one per interface), got {bonded!r}"
            )
        bonded_arr = np.asarray(bonded_list, dtype=bool)

    E = np.array([ly.E for ly in layers], dtype=float)
    nu = np.array([ly.nu for ly in layers], dtype=float)
    h = np.array([ly.thickness if not ly.is_halfspace else np.inf for ly in layers], dtype=float)
    d_if = np.cumsum(h[:-1])  # interface depths
    d_top = np.concatenate([[0.0], d_if])

    npts = pts.shape[0]
    depth = -pts[:, 2]
    # Snap to interfaces.
    for d in d_if:
        near = np.abs(depth - d) <= INTERFACE_TOL
        depth[near] = d
    side = "right" if interface_side == "below" else "left"
    lay = np.searchsorted(d_if, depth, side=side).astype(np.int64)
    lay = np.minimum(lay, n_layers - 1)

    # Cylindrical results per load, accumulated in global axes.
    disp = np.zeros((npts, 3))
    stress = np.zeros((npts, 6))

    r_all = [np.hypot(pts[:, 0] - ld.x, pts[:, 1] - ld.y) for ld in loads]

    in_top = lay == 0
    # ---- numerical (residual) part ----
    need_numeric = n_layers > 1 and npts > 0
    cyl_num = [None] * len(loads)
    if need_numeric:
        d_eff = np.where(in_top, 2.0 * h[0] - depth, depth)
        d_min = float(np.min(d_eff))
        a_max = max(ld.radius for ld in loads)
        r_max = max(float(np.max(r)) for r in r_all)
        m_max = tail / d_min
        w_osc = panel_fraction * np.pi / (a_max + r_max)
        length = max(float(d_if[-1]), float(np.max(depth)), a_max)
        m, wts = _m_grid(m_max, w_osc, length, n_gauss)
        logger.debug(
            "layered_response: %d layers, %d loads, %d points, %d m-nodes (m_max=%.4g 1/m)",
            n_layers, len(loads), npts, m.size, m_max,
        )
        C = _solve_coefficients(E, nu, h, bonded_arr, m)
        Eref = E[0]
        kap_l = (1.0 + nu) * Eref / E
        cyl_num = [np.zeros((6, npts)) for _ in loads]
        step = max(1, int(chunk_size // max(m.size, 1)))
        for p0 in range(0, npts, step):
            sl = slice(p0, min(npts, p0 + step))
            lj = lay[sl]
            dj = depth[sl]
            Cp = C[:, lj, :]  # (Nm, np, 4), a copy (fancy indexing)
            top_mask = lj == 0
            # subtract the top-material half-space: its coefficients are (-2 nu1, -1, 0, 0)
            Cp[:, top_mask, 0] += 2.0 * nu[0]
            Cp[:, top_mask, 1] += 1.0
            hs_mask = lj == n_layers - 1
            dtop = d_top[lj]
            dbot = np.where(hs_mask, dj, d_top[lj] + h[np.minimum(lj, n_layers - 1)])
            s = m[:, None] * (dj - dtop)[None, :]
            t = m[:, None] * (dj - dbot)[None, :]
            es = np.exp(-s)
            et = np.exp(t)
            A1 = Cp[..., 0] * es
            A2 = Cp[..., 1] * es
            A3 = Cp[..., 2] * et
            A4 = Cp[..., 3] * et
            nup = nu[lj][None, :]
            kp = kap_l[lj][None, :]
            q = 1.0 - 2.0 * nup
            Fp = -A1 + (1.0 - s) * A2 + A3 + (1.0 + t) * A4  # = U / kap
            Wq = kp * (-A1 - (s + 2.0 * q) * A2 - A3 + (2.0 * q - t) * A4)
            Sq = A1 + (q + s) * A2 - A3 + (q - t) * A4
            Tq = A1 + (s - 2.0 * nup) * A2 + A3 + (2.0 * nup + t) * A4
            Q0 = 2.0 * nup * (A2 + A4)
            R0 = Fp + Q0
            Uq = kp * Fp
            inv_m = 1.0 / m
            for il, ld in enumerate(loads):
                rr = r_all[il][sl]
                g = wts * ld.pressure * ld.radius * special.j1(m * ld.radius)  # (Nm,)
                mr = m[:, None] * rr[None, :]
                J0 = special.j0(mr)
                J1 = special.j1(mr)
                J1x = _j1_over_x(mr, J1)
                gd = (g * inv_m / Eref)[:, None]
                gs = g[:, None]
                out = cyl_num[il]
                out[0, sl] = np.sum(gd * J1 * Uq, axis=0)  # u_r
                out[1, sl] = np.sum(gd * J0 * Wq, axis=0)  # w (down)
                out[2, sl] = np.sum(gs * (R0 * J0 - Fp * J1x), axis=0)  # s_rr
                out[3, sl] = np.sum(gs * (Q0 * J0 + Fp * J1x), axis=0)  # s_tt
                out[4, sl] = np.sum(gs * J0 * Sq, axis=0)  # s_zz
                out[5, sl] = np.sum(gs * J1 * Tq, axis=0)  # t_rz (depth-down)

    # ---- closed-form half-space part for top-layer points, rotate and superpose ----
    for il, ld in enumerate(loads):
        r = r_all[il]
        cyl = np.zeros((6, npts)) if cyl_num[il] is None else cyl_num[il]
        if np.any(in_top):
            hs = _halfspace_cyl(r[in_top], depth[in_top], ld.radius, ld.pressure, E[0], nu[0])
            for k in range(6):
                cyl[k, in_top] += hs[k]
        u_r, w, s_rr, s_tt, s_zz, t_rz = cyl
        dx = pts[:, 0] - ld.x
        dy = pts[:, 1] - ld.y
        with np.errstate(invalid="ignore", divide="ignore"):
            c = np.where(r > 0, dx / r, 1.0)
            sn = np.where(r > 0, dy / r, 0.0)
        t_rz_up = -t_rz  # z up
        disp[:, 0] += u_r * c
        disp[:, 1] += u_r * sn
        disp[:, 2] += -w
        stress[:, 0] += s_rr * c * c + s_tt * sn * sn
        stress[:, 1] += s_rr * sn * sn + s_tt * c * c
        stress[:, 2] += s_zz
        stress[:, 3] += t_rz_up * sn
        stress[:, 4] += t_rz_up * c
        stress[:, 5] += (s_rr - s_tt) * c * sn

    Ep = E[lay]
    nup = nu[lay]
    tr = stress[:, 0] + stress[:, 1] + stress[:, 2]
    strain = (1.0 + nup)[:, None] / Ep[:, None] * stress
    strain[:, :3] -= (nup / Ep * tr)[:, None]

    if not (np.all(np.isfinite(disp)) and np.all(np.isfinite(stress))):
        logger.warning("layered_response: non-finite values in the result")
    return LayeredResult(points=pts, displacement=disp, stress=stress, strain=strain, layer_index=lay)


def deflection(
    layers: Sequence[ElasticLayer],
    loads: Sequence[CircularLoad],
    points: ArrayLike,
    bonded: bool | Sequence[bool] = True,
    **kwargs: object,
) -> NDArray[np.float64]:
    """Downward deflection ``-u_z`` [m], shape (n,); arguments as :func:`layered_response`."""
    return layered_response(layers, loads, points, bonded, **kwargs).deflection.copy()


# --------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------
def _parse_floats(text: str, what: str, counts: tuple[int, ...]) -> list[float]:
    parts = [p.strip() for p in text.split(",")]
    if len(parts) not in counts:
        raise ValueError(f"{what}: expected {' or '.join(map(str, counts))} comma-separated values, got {text!r}")
    try:
        return [float(p) if p.lower() not in ("none", "") else math.inf for p in parts]
    except ValueError as exc:
        raise ValueError(f"{what}: could not parse {text!r} as numbers") from exc


def _parse_layers(text: str) -> list[ElasticLayer]:
    items = [s for s in text.split(";") if s.strip()]
    out = []
    for i, item in enumerate(items):
        v = _parse_floats(item, f"--layers item {i}", (2, 3))
        th = v[2] if len(v) == 3 and math.isfinite(v[2]) else None
        out.append(ElasticLayer(v[0], v[1], th))
    return out


LAYERED_COLUMNS = ("x", "y", "z", "ux", "uy", "uz", "sxx", "syy", "szz", "syz", "sxz", "sxy",
                   "exx", "eyy", "ezz", "eyz", "exz", "exy")
"""Columns of the command-line output: point [m], displacement [m], stress [Pa], tensor strain [-]."""

_EPILOG = """\
units and signs: SI (m, N, Pa); z up, the surface is z = 0, points below it have z < 0;
stresses and strains positive in tension; tensor shear strains (e_xz = gamma_xz / 2).

negative numbers: an option value that starts with "-" must be attached with "=",
e.g. --load=-0.16,0,26160,0.7e6 or --points="-0.16,0,-0.15" (otherwise it reads as an option).

example (Table 1 asphalt on a 80 MPa half-space, one 26.16 kN tyre at 0.7 MPa):
  %(prog)s --layers "3e9,0.35,0.15;80e6,0.4" --load 0,0,26160,0.7e6 --points "0,0,0;0,0,-0.15" --format csv
"""


def main(argv: Sequence[str] | None = None, prog: str = "python -m pavement.layered_elastic") -> int:
    """Command-line entry: print the response at the points as a table, CSV or JSON.

    ``PROG --layers "E,nu,h;...;E,nu" --load x,y,force,pressure [--load ...] --points "x,y,z;..."
    [--format table|csv|json]`` (use ``--load=-0.16,0,...`` for negative x).

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments (default ``sys.argv[1:]``).
    prog : str
        Program name shown in the usage line (``cosim layered`` from the cosim CLI).
    """
    ap = argparse.ArgumentParser(
        prog=prog,
        description="Multilayer linear-elastic (Burmister) response to uniform circular loads.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--layers", required=True, help='"E,nu,h;E,nu,h;...;E,nu" [Pa, -, m], top first; the last layer'
                    " has no thickness (half-space)")
    ap.add_argument("--load", action="append", required=True,
                    help="x,y,force,pressure [m, m, N, Pa] of one circular load (radius from force/pressure); repeatable")
    ap.add_argument("--points", required=True, help='"x,y,z;x,y,z;..." evaluation points [m], z <= 0')
    ap.add_argument("--unbonded", action="store_true", help="frictionless interfaces (default: fully bonded)")
    ap.add_argument("--interface-side", choices=("below", "above"), default="below",
                    help="for a point on a layer interface: take the material (strains, horizontal stresses) of the"
                    " layer below (default) or above")
    ap.add_argument("--format", choices=("table", "csv", "json"), default="table",
                    help="output format: aligned table (default), CSV with a header row, or JSON records")
    args = ap.parse_args(argv)
    try:
        layers = _parse_layers(args.layers)
        loads = []
        for i, s in enumerate(args.load):
            x, y, f, p = _parse_floats(s, f"--load {i}", (4,))
            loads.append(CircularLoad.from_force(x, y, f, p))
        pts = [_parse_floats(s, "--points", (3,)) for s in args.points.split(";") if s.strip()]
        res = layered_response(layers, loads, pts, bonded=not args.unbonded, interface_side=args.interface_side)
    except ValueError as exc:
        ap.error(str(exc))
        return 2  # pragma: no cover
    rows = [np.concatenate([res.points[i], res.displacement[i], res.stress[i], res.strain[i]])
            for i in range(res.points.shape[0])]
    if args.format == "csv":
        print(",".join(LAYERED_COLUMNS) + ",layer")
        for i, row in enumerate(rows):
            print(",".join(f"{v:.10g}" for v in row) + f",{int(res.layer_index[i])}")
    elif args.format == "json":
        import json

        recs = [{**{c: float(v) for c, v in zip(LAYERED_COLUMNS, row)}, "layer": int(res.layer_index[i])}
                for i, row in enumerate(rows)]
        print(json.dumps({"units": {"x,y,z,u*": "m", "s*": "Pa", "e*": "1 (tensor, tension positive)"},
                          "points": recs}, indent=1))
    else:
        print("# displacement [m], stress [Pa] (tension +), tensor strain [-]; layer index = material used")
        print(" ".join(f"{c:>13s}" for c in LAYERED_COLUMNS) + "  layer")
        for i, row in enumerate(rows):
            print(" ".join(f"{v:13.5e}" for v in row) + f"  {int(res.layer_index[i]):5d}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
