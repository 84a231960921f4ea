"""Tests of the structured-grid brick kernels against the element specification.

The reference is :mod:`pavement.element` (``brick_stiffness``), assembled
element by element; the kernels must reproduce it to round-off.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spl

from pavement import kernels as K
from pavement.element import MONOMIAL_WEIGHTS, brick_stiffness, constitutive_matrix, strain_operators
from pavement.explicit import ExplicitSolver, element_omega_max
from pavement.materials import Layer, lame_parameters
from pavement.mesh import LayeredMesh


# ---------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------
def _graded_mesh(rng, nx=5, ny=4, nz=6, n_layers=3) -> LayeredMesh:
    x = np.concatenate([[0.0], np.cumsum(rng.uniform(0.05, 0.3, nx))])
    y = np.concatenate([[0.0], np.cumsum(rng.uniform(0.05, 0.3, ny))])
    z = -np.concatenate([[0.0], np.cumsum(rng.uniform(0.03, 0.4, nz))])[::-1]
    z = z - z[-1]
    slab = np.sort(rng.integers(0, n_layers, nz))[::-1].astype(np.int64)  # bottom slabs = deeper layers
    return LayeredMesh(x=x, y=y, z=z, slab_layer=slab, layer_names=tuple(f"L{i}" for i in range(n_layers)))


def _layers(rng, n):
    out = []
    for i in range(n):
        E = float(rng.uniform(50e6, 5e9))
        out.append(Layer(f"L{i}", 0.1, E=E, E_static=E, nu=float(rng.uniform(0.15, 0.45)), rho=float(rng.uniform(1800, 2500)),
                         alpha=0.0, beta=float(rng.uniform(0, 1e-4))))
    return out


def _element_dofs(mesh, i, j, k):
    nnz, nny, nnx = mesh.node_shape
    dofs = []
    for n in range(8):
        a, b, c = n & 1, (n >> 1) & 1, (n >> 2) & 1
        node = ((k + c) * nny + (j + b)) * nnx + (i + a)
        dofs.append((node, a, b, c))
    return dofs


def assemble_stiffness(mesh: LayeredMesh, lam, mu, formulation="incompatible", scale=None) -> sp.csr_matrix:
    """Global K (component-major dofs ``c * n_nodes + node``) from ``brick_stiffness``; ``scale`` per slab."""
    nz, ny, nx = mesh.shape
    nn = mesh.n_nodes
    rows, cols, vals = [], [], []
    for k in range(nz):
        for j in range(ny):
            for i in range(nx):
                Ke = brick_stiffness(mesh.dx[i], mesh.dy[j], mesh.dz[k], lam[k], mu[k], formulation)
                if scale is not None:
                    Ke = Ke * scale[k]
                nodes = [d[0] for d in _element_dofs(mesh, i, j, k)]
                g = np.array([c * nn + node for node in nodes for c in range(3)])
                rows.append(np.repeat(g, 24))
                cols.append(np.tile(g, 24))
                vals.append(Ke.ravel())
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(3 * nn, 3 * nn))


# ---------------------------------------------------------------------------
# element arithmetic
# ---------------------------------------------------------------------------
def test_fwht_is_sign_projection():
    """fwht8/ifwht8 are the sign projections and their transpose (exact integer arithmetic)."""
    signs = np.array([[2 * a - 1, 2 * b - 1, 2 * c - 1] for c in (0, 1) for b in (0, 1) for a in (0, 1)])
    sx, sy, sz = signs.T
    pats = np.array([sx, sy, sz, sy * sz, sx * sz, sx * sy, sx * sy * sz], dtype=float)
    w = np.arange(1.0, 9.0) ** 2
    assert np.array_equal(np.array(K.fwht8(*w)), pats @ w)
    F = np.arange(1.0, 8.0)
    assert np.array_equal(np.array(K.ifwht8(tuple(F))), pats.T @ F)


@pytest.mark.parametrize("formulation", ["incompatible", "full"])
def test_single_brick_matches_element_stiffness(formulation):
    """One brick: the closed form equals brick_stiffness(...) @ u_e to 1e-13 (pure round-off)."""
    rng = np.random.default_rng(3)
    for _ in range(5):
        hx, hy, hz = rng.uniform(0.02, 1.0, 3)
        lam, mu = lame_parameters(rng.uniform(1e7, 1e10), rng.uniform(0.0, 0.49))
        ue = rng.standard_normal(24)
        f_ref = brick_stiffness(hx, hy, hz, float(lam), float(mu), formulation) @ ue
        c1, c2, muf = K.formulation_constants(lam, mu, formulation)
        W = [K.fwht8(*ue[c::3]) for c in range(3)]
        F = K.brick_generalized_forces(W[0], W[1], W[2], 0.25 / hx, 0.25 / hy, 0.25 / hz, 0.25 * hy * hz, 0.25 * hx * hz,
                                       0.25 * hx * hy, float(lam), float(mu), float(c1), float(c2), float(muf))
        f = np.empty(24)
        for c in range(3):
            f[c::3] = K.ifwht8(F[c])
        assert np.abs(f - f_ref).max() <= 1e-13 * np.abs(f_ref).max()


@pytest.mark.parametrize("formulation", ["incompatible", "full"])
def test_kernel_matches_assembled_brick_stiffness(formulation):
    """Random u (and v, with per-layer beta) on a graded 3-layer mesh: kernel K(u + beta v) equals the
    assembled sum of brick_stiffness(...) @ u_e to 1e-12 relative (the closed form is exact; only round-off)."""
    rng = np.random.default_rng(11)
    mesh = _graded_mesh(rng)
    layers = _layers(rng, 3)
    s = ExplicitSolver(mesh, layers, formulation=formulation, threads=1, track_energy=False)
    u = rng.standard_normal(s.u.shape)
    v = rng.standard_normal(s.u.shape)
    Kg = assemble_stiffness(mesh, s._lam, s._mu, formulation)
    f_ref = (Kg @ u.ravel()).reshape(u.shape)
    f = s.internal_forces(u)
    assert np.abs(f - f_ref).max() <= 1e-12 * np.abs(f_ref).max()
    # with stiffness-proportional damping: K (u + beta_k v) element slab by slab
    Kb = assemble_stiffness(mesh, s._lam, s._mu, formulation, scale=s._beta)
    f_ref2 = f_ref + (Kb @ v.ravel()).reshape(u.shape)
    f2 = s.internal_forces(u, v)
    assert np.abs(f2 - f_ref2).max() <= 1e-12 * np.abs(f_ref2).max()
    # the NumPy reference implementation of the same closed form
    f_np = K.internal_forces_numpy(u, mesh.dx, mesh.dy, mesh.dz, s._lam, s._mu, formulation)
    assert np.abs(f_np - f_ref).max() <= 1e-12 * np.abs(f_ref).max()


def test_rigid_body_motions_give_zero_force():
    """Translations and infinitesimal rotations are in K's null space: |K u| <= 1e-13 |K| |u| (round-off)."""
    rng = np.random.default_rng(5)
    mesh = _graded_mesh(rng)
    s = ExplicitSolver(mesh, _layers(rng, 3), threads=1, track_energy=False)
    Z, Y, X = np.meshgrid(mesh.z, mesh.y, mesh.x, indexing="ij")
    # force scale: K applied to a random field of the same amplitude
    scale = np.abs(s.internal_forces(rng.standard_normal(s.u.shape))).max()
    fields = []
    for c in range(3):
        t = np.zeros(s.u.shape)
        t[c] = 1.0
        fields.append(t)
    for w in np.eye(3):  # u = w x r
        fields.append(np.stack([w[1] * Z - w[2] * Y, w[2] * X - w[0] * Z, w[0] * Y - w[1] * X]))
    for u in fields:
        f = s.internal_forces(u)
        assert np.abs(f).max() <= 1e-13 * scale * np.abs(u).max()


def test_linear_field_patch_test():
    """Patch test: an arbitrary affine displacement gives zero force at interior nodes (uniform stress
    is in equilibrium), to round-off. Interfaces between layers are excluded (stress jumps there)."""
    rng = np.random.default_rng(8)
    mesh = _graded_mesh(rng, n_layers=1)
    s = ExplicitSolver(mesh, _layers(rng, 1), threads=1, track_energy=False)
    Z, Y, X = np.meshgrid(mesh.z, mesh.y, mesh.x, indexing="ij")
    G = rng.standard_normal((3, 3))
    u = np.stack([G[c, 0] * X + G[c, 1] * Y + G[c, 2] * Z for c in range(3)])
    f = s.internal_forces(u)
    interior = f[:, 1:-1, 1:-1, 1:-1]
    assert np.abs(interior).max() <= 1e-12 * np.abs(f).max()


def test_lumped_mass_sums_to_rho_V_per_layer():
    """Lumped mass rho V/8 per corner: the nodal masses sum to sum(rho V), and each slab's share to its rho V."""
    rng = np.random.default_rng(2)
    mesh = _graded_mesh(rng)
    layers = _layers(rng, 3)
    s = ExplicitSolver(mesh, layers, threads=1, track_energy=False)
    m = s._mz[:, None] * s._mxy[None, :]
    V = np.outer(mesh.dz, np.outer(mesh.dy, mesh.dx).ravel())
    rho = np.array([ly.rho for ly in layers])[mesh.slab_layer]
    assert np.isclose(m.sum(), (rho[:, None] * V).sum(), rtol=1e-13)
    # per layer: the mass of a constant velocity field restricted to one layer's slabs
    for li in range(3):
        sl = mesh.slab_layer == li
        if not sl.any():
            continue
        # node-plane share of the layer's slabs: half the slab mass to each bounding plane
        share = np.zeros(mesh.node_shape[0])
        for k in np.nonzero(sl)[0]:
            share[k] += 0.5 * rho[k] * mesh.dz[k]
            share[k + 1] += 0.5 * rho[k] * mesh.dz[k]
        assert np.isclose(share.sum() * s._mxy.sum(), (rho[sl, None] * V[sl]).sum(), rtol=1e-13)
    # kinetic energy of a uniform velocity = 1/2 M_total v^2
    s.v[0] = 2.0
    assert np.isclose(s._kinetic(), 0.5 * (rho[:, None] * V).sum() * 4.0, rtol=1e-13)


def test_one_point_without_stabilisation_is_singular():
    """The constant-strain (one-point) brick alone has rank 6: 18 zero eigenvalues = 6 rigid + 12 hourglass
    modes; the incompatible brick has exactly the 6 rigid ones (reference: eigenvalues of the 24x24 matrices)."""
    hx, hy, hz = 0.2, 0.1, 0.05
    lam, mu = (float(a) for a in lame_parameters(3e9, 0.35))
    S = strain_operators(hx, hy, hz)
    K0 = hx * hy * hz * MONOMIAL_WEIGHTS[0] * S[0].T @ constitutive_matrix(lam, mu) @ S[0]
    ev0 = np.linalg.eigvalsh(K0)
    evi = np.linalg.eigvalsh(brick_stiffness(hx, hy, hz, lam, mu))
    tol = 1e-10 * evi[-1]
    assert np.sum(np.abs(ev0) < tol) == 18
    assert np.sum(np.abs(evi) < tol) == 6


def test_element_omega_monotone_in_size():
    """stable_dt uses each slab's element with the smallest dx, dy; that is valid because omega_max of a
    brick grows monotonically with 1/h along every axis (proof sketch in docs/element.md). Checked here on
    random bricks and random shrinkings (exact eigenvalues, tolerance 1e-9 relative)."""
    rng = np.random.default_rng(4)
    for form in ("incompatible", "full"):
        for _ in range(40):
            h = rng.uniform(0.02, 1.0, 3)
            E, nu = rng.uniform(1e7, 1e10), rng.uniform(0.0, 0.49)
            lam, mu = (float(a) for a in lame_parameters(E, nu))
            w = element_omega_max(*h, lam, mu, 2000.0, form)
            h2 = h * rng.uniform(0.3, 1.0, 3) ** rng.integers(0, 2, 3)
            w2 = element_omega_max(*h2, lam, mu, 2000.0, form)
            assert w2 >= w * (1 - 1e-9)


# ---------------------------------------------------------------------------
# element accuracy (docs/element.md)
# ---------------------------------------------------------------------------
def _assemble_box(x, y, z, lam, mu, form):
    mesh = LayeredMesh(x=x, y=y, z=z, slab_layer=np.zeros(z.size - 1, dtype=np.int64))
    nz = mesh.shape[0]
    return mesh, assemble_stiffness(mesh, np.full(nz, lam), np.full(nz, mu), form)


def _solve(Kg, f, fixed):
    free = np.setdiff1d(np.arange(Kg.shape[0]), fixed)
    u = np.zeros(Kg.shape[0])
    u[free] = spl.spsolve(Kg[free][:, free].tocsc(), f[free])
    return u


def bending_ratio(form: str, case: str, t: float, nt: int, hx: float, L: float, E=3e9, nu=0.35) -> float:
    """FE / closed-form deflection of a thin asphalt-like strip (0.1 m wide, one element across).

    ``case="cantilever"``: clamped at x = 0 (u_x = u_z = 0 on the root face), tip shear P; reference
    Timoshenko ``P L^3/(3 E I) + P L/(kappa G A)``. ``case="strip"``: simply supported plate strip in
    cylindrical bending (plane strain, u_y = 0), uniform pressure q on top, supports on the bottom edges;
    reference ``5 q L^4/(384 D) + q L^2/(8 kappa G t)``, ``D = E t^3/(12 (1 - nu^2))``.
    """
    lam, mu = (float(a) for a in lame_parameters(E, nu))
    G = mu
    b = 0.1
    x = np.linspace(0.0, L, int(round(L / hx)) + 1)
    y = np.array([0.0, b])
    z = np.linspace(-t, 0.0, nt + 1)
    mesh, Kg = _assemble_box(x, y, z, lam, mu, form)
    nnz, nny, nnx = mesh.node_shape
    nn = mesh.n_nodes
    node = lambda i, j, k: (k * nny + j) * nnx + i  # noqa: E731
    f = np.zeros(3 * nn)
    fixed = []
    if case == "cantilever":
        P = 1000.0
        for k in range(nnz):
            for j in range(nny):
                fixed += [0 * nn + node(0, j, k), 2 * nn + node(0, j, k)]
        fixed.append(1 * nn + node(0, 0, 0))
        tip = [(node(nnx - 1, j, k), 0.5 if k in (0, nnz - 1) else 1.0) for k in range(nnz) for j in range(nny)]
        wsum = sum(w for _, w in tip)
        for n, w in tip:
            f[2 * nn + n] -= P * w / wsum
        u = _solve(Kg, f, np.array(fixed))
        d = -np.mean([u[2 * nn + n] for n, _ in tip])
        inertia = b * t**3 / 12
        ref = P * L**3 / (3 * E * inertia) + P * L / (5 / 6 * G * b * t)
    else:
        q = 1e5
        fixed += [1 * nn + n for n in range(nn)]
        for j in range(nny):
            fixed += [2 * nn + node(0, j, 0), 2 * nn + node(nnx - 1, j, 0)]
        fixed.append(0 * nn + node(0, 0, 0))
        Lx = np.zeros(nnx)
        Lx[:-1] += 0.5 * np.diff(x)
        Lx[1:] += 0.5 * np.diff(x)
        for i in range(nnx):
            for j in range(nny):
                f[2 * nn + node(i, j, nnz - 1)] -= q * Lx[i] * b / 2
        u = _solve(Kg, f, np.array(sorted(set(fixed))))
        im = nnx // 2
        d = -np.mean([u[2 * nn + node(im, j, k)] for k in range(nnz) for j in range(nny)])
        D = E * t**3 / (12 * (1 - nu**2))
        ref = 5 * q * L**4 / (384 * D) + q * L**2 / (8 * 5 / 6 * G * t)
    return d / ref


@pytest.mark.parametrize("case", ["cantilever", "strip"])
def test_thin_layer_bending_incompatible_vs_full(case):
    """A 0.05 m asphalt-like layer meshed with ONE element through the thickness, 0.1 m and 0.2 m long
    elements (beam theory reference, see bending_ratio): "incompatible" is within 3 % (measured 0.4-1.7 %;
    the residual is the linear-moment/shear discretisation), "full" (2x2x2) locks: it is at least 2.5x too
    stiff (measured 2.8x at 0.1 m, 6.7-7.3x at 0.2 m)."""
    for hx in (0.1, 0.2):
        r_inc = bending_ratio("incompatible", case, 0.05, 1, hx, 1.0 if case == "cantilever" else 2.0)
        r_full = bending_ratio("full", case, 0.05, 1, hx, 1.0 if case == "cantilever" else 2.0)
        assert abs(r_inc - 1.0) < 0.03, (hx, r_inc)
        assert r_full < 0.4, (hx, r_full)


def test_incompatible_brick_exact_in_pure_bending():
    """Exact pure-bending field of a beam (u_x = -k x z, u_z = k x^2/2 + nu k (z^2 - y^2)/2, u_y = nu k y z)
    at the nodes of a 0.2 x 0.1 x 0.05 m brick: the incompatible element's strain energy equals the closed form
    E k^2 I hx / 2 to 1e-12 (the condensed bubbles carry the quadratic terms); full integration is 7.3x too stiff."""
    E, nu = 3e9, 0.35
    lam, mu = (float(a) for a in lame_parameters(E, nu))
    hx, hy, hz, kap = 0.2, 0.1, 0.05, 1e-3
    from pavement.element import NODE_SIGNS

    x, y, z = (NODE_SIGNS * np.array([hx, hy, hz]) / 2).T
    ue = np.stack([-kap * x * z, nu * kap * y * z, kap * x**2 / 2 + nu * kap * (z**2 - y**2) / 2], axis=1).ravel()
    U_exact = 0.5 * E * kap**2 * hz**3 / 12 * hx * hy
    U_inc = 0.5 * ue @ brick_stiffness(hx, hy, hz, lam, mu, "incompatible") @ ue
    U_full = 0.5 * ue @ brick_stiffness(hx, hy, hz, lam, mu, "full") @ ue
    assert abs(U_inc / U_exact - 1) < 1e-12
    assert U_full / U_exact > 7.0
