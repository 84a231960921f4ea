"""The far field (pavement.farfield): mapped infinite elements below and beside the box.

References: an independent isoparametric integration of the mapped element (generic 3-D Jacobian,
Gauss-Legendre in 1/t), Boussinesq/Love (uniform circular load on a homogeneous half-space), our
Burmister solver (pavement.layered_elastic, itself checked against closed forms in
test_layered_elastic.py), and energy conservation of the explicit scheme.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pavement import farfield as F
from pavement.contact import Patches, patch_weights, spread
from pavement.explicit import ExplicitSolver
from pavement.layered_elastic import CircularLoad, halfspace_circular_load
from pavement.materials import Layer, table1_layers
from pavement.mesh import LayeredMesh, graded_axis, preset_mesh
from pavement.response import ProbeSet
from pavement.static import solve_static


def _isoparametric_face_stiffness(X, pole, lam, mu, nxi=4, ns=12):
    """Stiffness of one mapped infinite element by brute force: the map x = P + (X(xi, eta) - P) t,
    u = sum N_q u_q / t, integrated with the generic 3-D Jacobian (no use of the closed form of
    pavement.farfield), Gauss-Legendre in xi, eta and in s = 1/t on (0, 1) (dt = ds / s^2).
    X: (4, 3) face corners in the order (A0 B0, A1 B0, A0 B1, A1 B1)."""
    gx, gw = np.polynomial.legendre.leggauss(nxi)
    gs, gws = np.polynomial.legendre.leggauss(ns)
    gs, gws = 0.5 * (gs + 1.0), 0.5 * gws
    sxi = np.array([-1.0, 1.0, -1.0, 1.0])
    seta = np.array([-1.0, -1.0, 1.0, 1.0])
    D = np.zeros((6, 6))
    D[:3, :3] = lam
    D[np.arange(3), np.arange(3)] += 2 * mu
    D[3:, 3:] = np.eye(3) * mu
    K = np.zeros((12, 12))
    for xi, wx in zip(gx, gw):
        for eta, we in zip(gx, gw):
            N = 0.25 * (1 + sxi * xi) * (1 + seta * eta)
            dN = np.stack([0.25 * sxi * (1 + seta * eta), 0.25 * seta * (1 + sxi * xi)])  # (2, 4)
            Xp = N @ X
            dX = dN @ X  # (2, 3): dX/dxi, dX/deta
            for s, ws in zip(gs, gws):
                t = 1.0 / s
                J = np.stack([dX[0] * t, dX[1] * t, Xp - pole])  # rows: dx/dxi, dx/deta, dx/dt
                Jinv = np.linalg.inv(J)
                # du/d(xi, eta, t) of node q: (dN/dxi / t, dN/deta / t, -N / t^2)
                dref = np.stack([dN[0] / t, dN[1] / t, -N / t**2])  # (3, 4)
                g = Jinv @ dref  # (3 global, 4 nodes): d(N_q / t)/dx
                B = np.zeros((6, 12))
                for q in range(4):
                    B[0, 3 * q] = g[0, q]
                    B[1, 3 * q + 1] = g[1, q]
                    B[2, 3 * q + 2] = g[2, q]
                    B[3, 3 * q + 1], B[3, 3 * q + 2] = g[2, q], g[1, q]
                    B[4, 3 * q], B[4, 3 * q + 2] = g[2, q], g[0, q]
                    B[5, 3 * q], B[5, 3 * q + 1] = g[1, q], g[0, q]
                K += wx * we * ws / s**2 * abs(np.linalg.det(J)) * B.T @ D @ B
    return K


def _one_face_mesh():
    x = np.array([0.0, 0.7, 1.5, 3.0])
    y = np.array([-1.0, -0.2, 0.4, 1.2])
    z = np.array([-2.0, -0.9, -0.3, 0.0])
    return LayeredMesh(x, y, z, np.array([1, 0, 0]), ("a", "b"))


def test_element_matches_isoparametric_integration():
    """The closed form K_F = |d| int G^T D G (2 x 2 Gauss) against a generic isoparametric
    integration of the same mapped element, for a bottom, a y- and an x-face with the pole off
    their centres: equal to 1e-6 (the brute force converges like its 1/t quadrature; 12 points)."""
    m = _one_face_mesh()
    layers = [Layer("a", 1.0, E=80e6, E_static=80e6, nu=0.4, rho=1900.0),
              Layer("b", 1.0, E=3e9, E_static=3e9, nu=0.35, rho=2400.0)]
    pole = (1.1, 0.1)
    ff = F.far_field(m, layers, "static", pole=pole)
    K = F.face_stiffness(ff)
    X3 = np.stack(np.meshgrid(m.z, m.y, m.x, indexing="ij")[::-1], axis=-1).reshape(-1, 3)  # node -> (x, y, z)
    P = np.array([pole[0], pole[1], 0.0])
    for f in (0, ff.nodes.shape[0] // 2, ff.nodes.shape[0] - 1):
        lam, mu = ff.lame[f]
        ref = _isoparametric_face_stiffness(X3[ff.nodes[f]], P, lam, mu)
        assert np.abs(K[f] - ref).max() <= 1e-6 * np.abs(ref).max(), f
        ev = np.linalg.eigvalsh(K[f])
        assert ev.min() > 1e-8 * ev.max()  # positive definite: the far field alone supports the box


def test_matrix_free_forces_equal_the_matrix():
    """add_forces (numba, used by tests and the static checks) = -K u with the assembled matrix,
    and the BSR addition puts the same matrix into the static stiffness."""
    from pavement.static import assemble_bsr, to_component_major, to_node_major

    m = preset_mesh("tiny")
    layers = table1_layers()
    ff = F.far_field(m, layers, "static")
    u = np.random.default_rng(3).standard_normal((3, m.n_nodes))
    out = np.zeros_like(u)
    F.add_forces(u, ff.nodes, ff.axes, ff.geom, ff.lame, out)
    Kf = F.stiffness_matrix(ff)
    ref = -(Kf @ u.ravel()).reshape(3, -1)
    assert np.abs(out - ref).max() <= 1e-12 * np.abs(ref).max()
    A0 = assemble_bsr(m, layers)
    A1 = A0.copy()
    F.add_to_bsr(A1, ff)
    un = to_node_major(u.reshape((3,) + m.node_shape))
    diff = to_component_major(A1 @ un - A0 @ un, m.node_shape).reshape(3, -1)
    assert np.abs(diff + ref).max() <= 1e-9 * np.abs(ref).max()


def _bous(n, D, hmax, boundary):
    E, nu, p, a = 100e6, 0.3, 0.7e6, 1.0
    layer = [Layer("soil", 1.0, E=E, E_static=E, nu=nu, rho=2000.0)]
    x = graded_axis(0.0, D * a, a / n, hmax * a, 1.3, fine=[(0.0, 1.05 * a)])
    z = graded_axis(-D * a, 0.0, a / n, hmax * a, 1.3, fine=[(-1.0 * a, 0.0)])
    m = LayeredMesh(x, x.copy(), z, np.zeros(z.size - 1, dtype=np.int64), ("soil",))
    w = patch_weights(m, Patches(0.0, 0.0, 2 * a, 2 * a, "ellipse"), outside="clip")
    f = np.zeros(m.node_shape[1:])
    spread(w, [-p * math.pi * a * a], f)
    # quarter model: rollers on the symmetry planes x = 0 and y = 0, the far field on the rest
    mask = np.zeros((3,) + m.node_shape, bool)
    mask[0, :, :, 0] = mask[1, :, 0, :] = True
    if boundary == "farfield":
        ff = F.far_field(m, layer, "static", pole=(0.0, 0.0), sets=("bottom", "x1", "y1"))
        res = solve_static(m, layer, f, boundary=mask, far_field=ff)
    else:
        mask[:, 0] = True
        mask[0, :, :, -1] = mask[1, :, -1, :] = True
        res = solve_static(m, layer, f, boundary=mask)
    pts = np.array([[0.0, 0, 0], [5 * a, 0, 0], [10 * a * 0.999, 0, 0]])
    fe = ProbeSet(m, layer, pts).displacement(res.u)[:, 2]
    ex = halfspace_circular_load(E, nu, CircularLoad(0, 0, a, p), pts).displacement[:, 2]
    return fe / ex, res


def test_boussinesq_box_of_20_radii_with_far_field():
    """Uniform circular load (p = 0.7 MPa, a = 1 m) on a homogeneous half-space (E = 100 MPa,
    nu = 0.3), quarter model of a box 10 a deep and 20 a wide (h = a/2, 729 elements) with infinite
    elements on the bottom and the far sides: centre deflection within 1.5 % of Boussinesq
    2 (1 - nu^2) p a / E (measured -0.9 %; the FE discretisation is most of it), surface deflection
    at 5 a and 10 a within 3 % of the exact half-space solution (measured +0.6 % and -0.8 %). The same
    box with fixed supports: -8 % at the centre and -63 % at 5 a (asserted < -5 % and < -50 %, to
    show what the far field fixes); reactions balance the load."""
    r, res = _bous(2, 10.0, 2.0, "farfield")
    assert abs(r[0] - 1) < 0.015, r
    assert abs(r[1] - 1) < 0.03 and abs(r[2] - 1) < 0.03, r
    assert abs(res.reactions[2].sum() - 0.7e6 * math.pi / 4) < 1e-6 * 0.7e6
    r_fixed, _ = _bous(2, 10.0, 2.0, "fixed")
    assert r_fixed[0] - 1 < -0.05 and r_fixed[1] - 1 < -0.5, r_fixed


def test_explicit_far_field_energy_balance_and_equilibrium():
    """Explicit solver with boundary="farfield" (coarse far field + dashpots): the static state of
    the far-field model is an equilibrium (no motion after 200 steps: velocities 1e-9 of the
    deflection rate scale), and under a step load the energy balance (kinetic + strain + absorbed +
    far-field work = external work) holds to 1e-12 of the total; the time step stays within 10 %
    of the dashpot-only one on the small preset (measured 0.93)."""
    m = preset_mesh("tiny")
    layers = table1_layers()[:4]
    s = ExplicitSolver(m, layers, boundary="farfield")
    s.f_surface[2, 8] = -1e4
    s.step(2000)
    e = s.energies()
    assert e["balance_error_rel"] < 1e-12, e
    assert s.surface_uz()[2, 8] < 0
    # the far-field static state handed over: an equilibrium of the dynamic model
    f = np.zeros(m.node_shape[1:])
    f[2, 8] = -1e4
    st = solve_static(m, layers, f, boundary="farfield", analysis="dynamic", pole=s.far_field.pole[:2])
    s2 = ExplicitSolver(m, layers, boundary="farfield")
    s2.f_surface[...] = f
    s2.set_initial_state(st.u)
    s2.step(200)
    assert np.abs(s2.v).max() < 1e-9 * np.abs(st.u).max() / s2.dt
    small = preset_mesh("small")
    a = ExplicitSolver(small, layers, boundary="absorbing", springs=False)
    b = ExplicitSolver(small, layers, boundary="farfield")
    assert b.stable_dt > 0.9 * a.stable_dt
