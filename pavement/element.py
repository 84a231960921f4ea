"""Reference (NumPy) formulation of our 8-node brick element.

This module is the specification that the fast kernels in
:mod:`pavement.kernels` implement and are tested against; it is also what the
static solver assembles.

Local node numbering (x fastest), natural coordinates ``xi, eta, zeta`` in
[-1, 1] along x, y, z; node ``n = i + 2 j + 4 k`` sits at
``(2i-1, 2j-1, 2k-1)``::

          6 ---------- 7
         /|           /|        z (zeta)
        4 ---------- 5 |        |  y (eta)
        | |          | |        | /
        | 2 ---------|-3        |/
        |/           |/         +---- x (xi)
        0 ---------- 1

The 24 element degrees of freedom are node-major: ``[u0x, u0y, u0z, u1x, ...]``.

Formulation
-----------
For a brick of half sizes ``a, b, c`` the strain of the trilinear field is a
sum over seven monomials ``1, xi, eta, zeta, eta*zeta, xi*zeta, xi*eta`` that
are orthogonal over the element, so the strain energy splits exactly::

    U = 1/2 sum_m  w_m  e_m^T D_m e_m,     e_m = S_m u_e,    w_m = V <m^2>

with ``<m^2> = 1, 1/3, 1/3, 1/3, 1/9, 1/9, 1/9``. The constant monomial is the
one-point (centroid) element; the other six carry the hourglass modes.

``formulation="incompatible"`` (default) adds Wilson's nine incompatible
bubble modes ``(1 - xi^2)``, ``(1 - eta^2)``, ``(1 - zeta^2)`` per component
and condenses them statically. Their strains live only in the linear
monomials, where they free three strain components each (for ``xi``:
``e_xx, g_xy, g_xz``); condensing them is a Schur complement of ``D`` per
monomial. The result is the stiffness of the incompatible-mode hexahedron
(ABAQUS C3D8I, equal to Belytschko–Bindeman's assumed-strain stabilisation on
bricks): exact in pure bending, free of shear and volumetric-bending locking in
thin layers, and passing the patch test on bricks. It is applied as physical
hourglass stabilisation of the one-point element, so no user hourglass
parameter exists.

``formulation="full"`` is the fully integrated (2x2x2 Gauss) trilinear brick,
which locks in bending; kept for the accuracy comparison.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "NODE_SIGNS",
    "MONOMIALS",
    "MONOMIAL_WEIGHTS",
    "constitutive_matrix",
    "strain_operators",
    "monomial_constitutive",
    "brick_stiffness",
    "brick_strain",
]

#: (8, 3) natural coordinates of the local nodes
NODE_SIGNS = np.array([[2 * i - 1, 2 * j - 1, 2 * k - 1] for k in (0, 1) for j in (0, 1) for i in (0, 1)], dtype=float)
#: monomial exponents (p_xi, p_eta, p_zeta)
MONOMIALS = ((0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1), (0, 1, 1), (1, 0, 1), (1, 1, 0))
#: element mean of each monomial squared
MONOMIAL_WEIGHTS = np.array([1.0, 1 / 3, 1 / 3, 1 / 3, 1 / 9, 1 / 9, 1 / 9])
# Voigt order: xx, yy, zz, yz, xz, xy (engineering shear strains)
RELAXED = {1: (0, 4, 5), 2: (1, 3, 5), 3: (2, 3, 4)}  # monomial -> components freed by bubbles


def constitutive_matrix(lam: float, mu: float) -> NDArray[np.float64]:
    """Isotropic 6x6 ``D`` [Pa] in Voigt order (xx, yy, zz, yz, xz, xy), engineering shear."""
    D = np.zeros((6, 6))
    D[:3, :3] = lam
    D[range(3), range(3)] += 2 * mu
    D[range(3, 6), range(3, 6)] = mu
    return D


def strain_operators(hx: float, hy: float, hz: float) -> NDArray[np.float64]:
    """Strain operators ``S`` of shape (7, 6, 24): strain coefficient of each monomial.

    Parameters
    ----------
    hx, hy, hz : float
        Brick edge lengths [m].
    """
    a, b, c = 0.5 * hx, 0.5 * hy, 0.5 * hz
    S = np.zeros((7, 6, 24))
    for n, (sx, sy, sz) in enumerate(NODE_SIGNS):
        # dN/dx = sx/(8a) (1 + eta sy)(1 + zeta sz), etc.: coefficients per monomial
        dNdx = {(0, 0, 0): 1, (0, 1, 0): sy, (0, 0, 1): sz, (0, 1, 1): sy * sz}
        dNdy = {(0, 0, 0): 1, (1, 0, 0): sx, (0, 0, 1): sz, (1, 0, 1): sx * sz}
        dNdz = {(0, 0, 0): 1, (1, 0, 0): sx, (0, 1, 0): sy, (1, 1, 0): sx * sy}
        for m, mono in enumerate(MONOMIALS):
            gx = sx / (8 * a) * dNdx.get(mono, 0.0)
            gy = sy / (8 * b) * dNdy.get(mono, 0.0)
            gz = sz / (8 * c) * dNdz.get(mono, 0.0)
            ix, iy, iz = 3 * n, 3 * n + 1, 3 * n + 2
            S[m, 0, ix] = gx
            S[m, 1, iy] = gy
            S[m, 2, iz] = gz
            S[m, 3, iy] = gz  # g_yz = du_y/dz + du_z/dy
            S[m, 3, iz] = gy
            S[m, 4, ix] = gz  # g_xz
            S[m, 4, iz] = gx
            S[m, 5, ix] = gy  # g_xy
            S[m, 5, iy] = gx
    return S


def monomial_constitutive(lam: float, mu: float, formulation: str = "incompatible") -> NDArray[np.float64]:
    """The 7 per-monomial constitutive matrices (7, 6, 6) [Pa] (condensed for ``incompatible``)."""
    if formulation not in ("incompatible", "full"):
        raise ValueError(f"formulation={formulation!r} must be 'incompatible' or 'full'")
    D = constitutive_matrix(lam, mu)
    Dm = np.repeat(D[None], 7, axis=0)
    if formulation == "incompatible":
        for m, rel in RELAXED.items():
            keep = [i for i in range(6) if i not in rel]
            rel = list(rel)
            Dc = np.zeros((6, 6))
            Dkk = D[np.ix_(keep, keep)]
            Dkr = D[np.ix_(keep, rel)]
            Drr = D[np.ix_(rel, rel)]
            Dc[np.ix_(keep, keep)] = Dkk - Dkr @ np.linalg.solve(Drr, Dkr.T)
            Dm[m] = Dc
    return Dm


def brick_stiffness(hx: float, hy: float, hz: float, lam: float, mu: float, formulation: str = "incompatible") -> NDArray[np.float64]:
    """24x24 stiffness matrix [N/m] of a brick with edges ``hx, hy, hz`` [m]."""
    S = strain_operators(hx, hy, hz)
    Dm = monomial_constitutive(lam, mu, formulation)
    V = hx * hy * hz
    K = np.zeros((24, 24))
    for m in range(7):
        K += V * MONOMIAL_WEIGHTS[m] * S[m].T @ Dm[m] @ S[m]
    return 0.5 * (K + K.T)


def brick_strain(
    hx: float, hy: float, hz: float, lam: float, mu: float, ue: NDArray, xi: float, eta: float, zeta: float,
    formulation: str = "incompatible",
) -> NDArray[np.float64]:
    """Strain (6,) at natural coordinates in a brick, Voigt order with ENGINEERING shear.

    For ``incompatible`` the condensed bubble strains are included (they
    minimise the energy: ``e_r = -D_rr^-1 D_rk e_k`` per linear monomial).
    """
    S = strain_operators(hx, hy, hz)
    D = constitutive_matrix(lam, mu)
    vals = {(0, 0, 0): 1.0, (1, 0, 0): xi, (0, 1, 0): eta, (0, 0, 1): zeta, (0, 1, 1): eta * zeta, (1, 0, 1): xi * zeta, (1, 1, 0): xi * eta}
    eps = np.zeros(6)
    for m, mono in enumerate(MONOMIALS):
        em = S[m] @ ue
        if formulation == "incompatible" and m in RELAXED:
            rel = list(RELAXED[m])
            keep = [i for i in range(6) if i not in rel]
            em = em.copy()
            em[rel] = -np.linalg.solve(D[np.ix_(rel, rel)], D[np.ix_(rel, keep)] @ em[keep])
        eps += vals[mono] * em
    return eps
