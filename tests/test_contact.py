"""Surface load spreading / sampling operators (pavement.contact)."""

import math

import numpy as np
import pytest

from pavement.contact import (
    BOWL_PEAK_RATIO,
    Patches,
    SurfaceContact,
    bowl_parameters,
    patch_weights,
    pressure_profile,
    sample,
    spread,
)
from pavement.mesh import layered_mesh


@pytest.fixture(scope="module")
def graded_mesh():
    """Strongly graded, non-uniform surface grid (elements from 0.03 m to 0.4 m)."""
    return layered_mesh((0.0, 4.0), (-1.5, 1.5), [0.15, 0.5], h_fine=0.03, h_max=0.4, growth=1.4,
                        fine_x=[(1.2, 1.6)], fine_y=[(0.1, 0.4)])


def _random_patches(rng, n, shape, profile):
    return Patches(rng.uniform(0.5, 3.5, n), rng.uniform(-1.0, 1.0, n), rng.uniform(0.02, 0.5, n),
                   rng.uniform(0.02, 0.5, n), shape=shape, profile=profile)


@pytest.mark.parametrize("shape", ["rectangle", "ellipse"])
@pytest.mark.parametrize("profile", ["uniform", "bowl"])
def test_force_and_moments_exact(graded_mesh, shape, profile):
    """Conservation: the nodal forces of a patch sum to its force and their moments about the y and x
    axes equal F * x_c and F * y_c, at random positions and sizes (patches smaller and larger than
    elements, covering elements partly) on a graded mesh. Exact (partition of unity, linear
    reproduction of the bilinear shape functions, symmetric quadrature): tolerance 1e-12 relative."""
    rng = np.random.default_rng(1)
    m = graded_mesh
    P = _random_patches(rng, 40, shape, profile)
    F = -rng.uniform(5e3, 40e3, len(P))
    X, Y = np.meshgrid(m.x, m.y)
    w = patch_weights(m, P)
    for p in range(len(P)):
        f = np.zeros(m.node_shape[1:])
        one = patch_weights(m, Patches(P.x[p], P.y[p], P.length[p], P.width[p],
                                       shape=shape, profile=profile))
        spread(one, [F[p]], f)
        assert abs(f.sum() - F[p]) <= 1e-12 * abs(F[p])
        assert abs((f * X).sum() - F[p] * P.x[p]) <= 1e-12 * abs(F[p]) * 4.0
        assert abs((f * Y).sum() - F[p] * P.y[p]) <= 1e-12 * abs(F[p]) * 4.0
        assert np.array_equal(one.w, w.block(p).ravel())
    # all patches at once
    f = np.zeros(m.node_shape[1:])
    spread(w, F, f)
    assert abs(f.sum() - F.sum()) <= 1e-12 * abs(F).sum()


@pytest.mark.parametrize("shape", ["rectangle", "ellipse"])
@pytest.mark.parametrize("profile", ["uniform", "bowl"])
def test_linear_field_sampled_at_centroid(graded_mesh, shape, profile):
    """Sampling a linear field a + b x + c y returns its value at the patch centre (the centroid;
    the bowl is symmetric, so also its pressure-weighted centroid). Exact: tolerance 1e-12."""
    rng = np.random.default_rng(2)
    m = graded_mesh
    P = _random_patches(rng, 30, shape, profile)
    X, Y = np.meshgrid(m.x, m.y)
    field = 1e-3 + 2e-4 * X - 3e-4 * Y
    s = SurfaceContact(m).sample(patch_weights(m, P), field)
    assert np.allclose(s, 1e-3 + 2e-4 * P.x - 3e-4 * P.y, rtol=0, atol=1e-15)


def test_sample_is_transpose_of_spread(graded_mesh):
    """<a, spread(F)> == F . sample(a) for random fields and forces (same weights): 1e-14 relative."""
    rng = np.random.default_rng(3)
    m = graded_mesh
    P = Patches(rng.uniform(0.5, 3.5, 12), rng.uniform(-1, 1, 12), rng.uniform(0.05, 0.4, 12), rng.uniform(0.05, 0.4, 12),
                shape=["rectangle", "ellipse"] * 6, profile=["uniform"] * 6 + ["bowl"] * 6)
    w = patch_weights(m, P)
    F = rng.standard_normal(len(P))
    a = rng.standard_normal(m.node_shape[1:])
    f = np.zeros(m.node_shape[1:])
    spread(w, F, f)
    lhs = float((a * f).sum())
    rhs = float(F @ sample(w, a))
    assert abs(lhs - rhs) <= 1e-14 * np.abs(a).sum() * np.abs(F).sum() / len(P)
    # and P as a matrix
    Pm = w.as_matrix()
    assert np.allclose(Pm @ a.ravel(), sample(w, a), rtol=1e-14, atol=0)


@pytest.mark.parametrize("shape", ["rectangle", "ellipse"])
def test_bowl_profile_mean_centre_and_plateau(shape):
    """The one bowl definition (module docstring, paper Fig. 9): mean 1 over the unit patch, so the
    patch force is inflation pressure x area (closed form 1e-14; midpoint rule on a 4000^2 grid
    2e-5), centre/mean BOWL_PEAK_RATIO exactly, so at 0.7 MPa the centre is 2 MPa and the plateau
    0.678 MPa (rectangle) / 0.672 MPa (ellipse); cosim.tyre uses this very function."""
    from cosim import tyre

    assert tyre.bowl_shape is pressure_profile.__globals__["bowl_profile"]
    c0, c1, r0 = bowl_parameters(shape)
    area = math.pi if shape == "ellipse" else 4.0
    assert abs(c0 + c1 * (math.pi * r0**2 / 3.0) / area - 1.0) < 1e-14  # mean: plateau + dome
    n = 4000
    u = (np.arange(n) + 0.5) / n * 2 - 1
    U, V = np.meshgrid(u, u)
    q = pressure_profile(U, V, shape, "bowl")
    assert abs(q.sum() * (2 / n) ** 2 / area - 1) < 2e-5
    p = 0.7e6
    assert abs(p * float(pressure_profile(0.0, 0.0, shape, "bowl")) - 2.0e6) < 1e-6
    assert abs(p * BOWL_PEAK_RATIO - 2.0e6) < 1e-6
    plateau = p * pressure_profile(np.array([0.5, 0.0, 0.26]), np.array([0.0, 0.9, 0.0]), shape, "bowl")
    expect = 0.678e6 if shape == "rectangle" else 0.672e6
    np.testing.assert_allclose(plateau, p * c0, rtol=1e-15)
    assert abs(p * c0 - expect) < 0.5e3
    assert float(pressure_profile(1.01, 0.0, shape, "bowl")) == 0.0


def test_bowl_patch_force_is_preserved_on_the_mesh(graded_mesh):
    """The load path: a bowl patch spread onto the surface carries exactly its force (1e-12) and its
    nodal forces concentrate under the centre (the weight density near the centre exceeds the plateau's
    by the centre/plateau pressure ratio within 10 %, on a patch much larger than the elements)."""
    m = layered_mesh((0.0, 2.0), (-1.0, 1.0), [0.3], h_fine=0.02, h_max=0.3, growth=1.3, fine_x=[(0.4, 1.6)],
                     fine_y=[(-0.6, 0.6)])
    for shape in ("rectangle", "ellipse"):
        P = Patches(1.0, 0.0, 1.0, 0.8, shape, "bowl")
        f = np.zeros(m.node_shape[1:])
        spread(patch_weights(m, P), [-30e3], f)
        assert abs(f.sum() + 30e3) < 1e-12 * 30e3
        dx = np.gradient(m.x)
        dy = np.gradient(m.y)
        dens = -f / np.outer(dy, dx)  # nodal force per tributary area ~ pressure [Pa]
        ic, jc = np.argmin(abs(m.x - 1.0)), np.argmin(abs(m.y))
        ip = np.argmin(abs(m.x - 1.3))
        c0, c1, _ = bowl_parameters(shape)
        assert abs(dens[jc, ic] / dens[jc, ip] / ((c0 + c1) / c0) - 1) < 0.1


def test_weights_match_bruteforce_integral():
    """P[p, node] against a direct midpoint-rule integral of q N over the patch (2000^2 points, error
    ~1e-6 of the largest weight); ellipse and bowl, patch covering elements partly. Tolerance 2e-5."""
    m = layered_mesh((0.0, 2.0), (-1.0, 1.0), [0.3], h_fine=0.07, h_max=0.3, growth=1.3, fine_x=[(0.8, 1.2)])
    for shape, profile in [("ellipse", "uniform"), ("ellipse", "bowl"), ("rectangle", "bowl")]:
        cx, cy, L, W = 1.013, 0.021, 0.31, 0.23
        D = patch_weights(m, Patches(cx, cy, L, W, shape, profile)).dense()[0]
        M = 2000
        u = (np.arange(M) + 0.5) / M * 2 - 1
        U, V = np.meshgrid(u, u)
        q = pressure_profile(U, V, shape, profile)
        xq, yq = cx + 0.5 * L * U, cy + 0.5 * W * V
        ref = np.zeros(m.node_shape[1:])
        ex = np.searchsorted(m.x, xq) - 1
        ey = np.searchsorted(m.y, yq) - 1
        tx = (xq - m.x[ex]) / (m.x[ex + 1] - m.x[ex])
        ty = (yq - m.y[ey]) / (m.y[ey + 1] - m.y[ey])
        for dj in (0, 1):
            for di in (0, 1):
                np.add.at(ref, (ey + dj, ex + di), q * (tx if di else 1 - tx) * (ty if dj else 1 - ty))
        ref /= q.sum()
        assert np.abs(D - ref).max() < 2e-5 * ref.max(), (shape, profile)


def test_quadrature_convergence_documented():
    """Module docstring claim: default (4-point) ellipse weights within 2e-6 of the largest weight of a
    16-point reference (measured up to 1.1e-7); uniform rectangles are exact (1e-14), bowl rectangles
    (whose dome is integrated by the ellipse rule) within 2e-9 (measured up to 4.4e-10)."""
    rng = np.random.default_rng(4)
    m = layered_mesh((0.0, 4.0), (-1.5, 1.5), [0.3], h_fine=0.05, h_max=0.3, growth=1.3)
    for shape in ("rectangle", "ellipse"):
        for profile in ("uniform", "bowl"):
            P = _random_patches(rng, 20, shape, profile)
            D4 = patch_weights(m, P).dense()
            D16 = patch_weights(m, P, n_gauss=16).dense()
            tol = (1e-14 if profile == "uniform" else 2e-9) if shape == "rectangle" else 2e-6
            assert np.abs(D4 - D16).max() <= tol * D16.max(), (shape, profile)


def test_outside_error_and_clip():
    """Patches beyond the mesh: ValueError by default; with outside='clip' the weights cover the part on
    the mesh only. A centred patch on a mesh corner (x >= 0, y >= 0) keeps exactly a quarter of its
    force (symmetric rule), the quarter-symmetry models of the validation tests rely on this."""
    m = layered_mesh((0.0, 2.0), (0.0, 2.0), [0.3], h_fine=0.05, h_max=0.3, growth=1.3, fine_x=[(0, 0.3)], fine_y=[(0, 0.3)])
    P = Patches(0.0, 0.0, 0.3, 0.3, "ellipse", "bowl")
    with pytest.raises(ValueError, match="beyond the mesh"):
        patch_weights(m, P)
    for shape in ("rectangle", "ellipse"):
        for profile in ("uniform", "bowl"):
            w = patch_weights(m, Patches(0.0, 0.0, 0.3, 0.2, shape, profile), outside="clip")
            assert abs(w.coverage[0] - 0.25) < 1e-13
    w = patch_weights(m, Patches(-5.0, 0.5, 0.3, 0.2), outside="clip")
    assert w.coverage[0] == 0.0


def test_bad_input_messages():
    with pytest.raises(ValueError, match="length"):
        Patches(0, 0, -0.1, 0.2)
    with pytest.raises(ValueError, match="shape"):
        Patches(0, 0, 0.1, 0.2, shape="circle")
    with pytest.raises(ValueError, match="profile"):
        Patches(0, 0, 0.1, 0.2, profile="flat")
    m = layered_mesh(2.0, 2.0, [0.3], h_fine=0.2, h_max=0.3)
    w = patch_weights(m, Patches(1.0, 0.0, 0.2, 0.2))
    with pytest.raises(ValueError, match="forces"):
        spread(w, [1.0, 2.0], np.zeros(m.node_shape[1:]))
    with pytest.raises(ValueError, match="outside"):
        patch_weights(m, Patches(1.0, 0.0, 0.2, 0.2), outside="wrap")


def test_per_step_cost_small():
    """The per-step work stays small (weights for 10 patches + spread + sample well under 1 ms on this
    machine; the bound here is loose because the machine is shared)."""
    import time

    m = layered_mesh((0.0, 20.0), (-2.0, 2.0), [0.3], h_fine=0.05, h_max=0.5, growth=1.3, fine_y=[(-1.3, 1.3)])
    P = Patches(np.linspace(2, 18, 10), np.tile([-0.9, 0.9], 5), 0.25, 0.2, "rectangle", "uniform")
    sc = SurfaceContact(m)
    f = np.zeros(m.node_shape[1:])
    sc.spread(sc.weights(P), np.ones(10), f)  # compile
    t = time.perf_counter()
    for _ in range(200):
        w = sc.weights(P)
        sc.spread(w, np.ones(10), f)
        sc.sample(w, f)
    assert (time.perf_counter() - t) / 200 < 2e-3
