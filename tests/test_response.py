"""Response recovery (pavement.response): probes and plane snapshots."""

import numpy as np
import pytest

from pavement.element import brick_strain
from pavement.materials import material_arrays, table1_layers
from pavement.mesh import layered_mesh, preset_mesh
from pavement.response import ProbeSet, plane_field, plane_probes
from pavement.static import solve_static


@pytest.fixture(scope="module")
def mesh():
    return preset_mesh("tiny")


def _linear_field(mesh, G, c):
    Z, Y, X = np.meshgrid(mesh.z, mesh.y, mesh.x, indexing="ij")
    XYZ = np.stack([X, Y, Z])
    return np.einsum("ab,bkji->akji", G, XYZ) + c[:, None, None, None]


@pytest.mark.parametrize("formulation", ["incompatible", "full"])
def test_linear_field_exact_strain_stress_displacement(mesh, formulation):
    """Patch test: u = c + G x gives the uniform strain sym(G) (tensor shear = (G_ij + G_ji)/2) and
    Hooke's stress of each layer at every probe, and the exact displacement (trilinear interpolation
    reproduces linear fields). Exact: tolerance 1e-12 relative."""
    G = np.array([[1e-4, 2e-5, -3e-5], [5e-5, -2e-4, 1e-5], [0.0, 7e-5, 4e-5]])
    c = np.array([1e-3, -2e-3, 5e-4])
    u = _linear_field(mesh, G, c)
    rng = np.random.default_rng(0)
    pts = np.stack([rng.uniform(0, 4, 60), rng.uniform(-1.5, 1.5, 60), rng.uniform(-2.69, 0, 60)], axis=1)
    layers = table1_layers()
    pr = ProbeSet(mesh, layers, pts, formulation=formulation)
    eps = 0.5 * (G + G.T)
    exact = np.array([eps[0, 0], eps[1, 1], eps[2, 2], eps[1, 2], eps[0, 2], eps[0, 1]])
    assert np.allclose(pr.strain(u), exact, rtol=0, atol=1e-12 * np.abs(G).max())
    mat = material_arrays(layers, "static")
    tr = np.trace(G)
    for q in range(len(pr)):
        L = pr.layer[q]
        lam, mu = mat.lam[L], mat.mu[L]
        s_exact = np.concatenate([lam * tr + 2 * mu * exact[:3], 2 * mu * exact[3:]])
        assert np.allclose(pr.stress(u)[q], s_exact, rtol=1e-12, atol=1e-12 * np.abs(s_exact).max())
    disp = pts @ G.T + c
    assert np.allclose(pr.displacement(u), disp, rtol=0, atol=1e-15)


def test_matches_reference_element_strain(mesh):
    """ProbeSet reproduces pavement.element.brick_strain (incl. condensed bubble strains) for a random
    displacement at random points (independent code path): 1e-12 relative."""
    rng = np.random.default_rng(1)
    u = rng.standard_normal((3,) + mesh.node_shape) * 1e-4
    pts = np.stack([rng.uniform(0, 4, 30), rng.uniform(-1.5, 1.5, 30), rng.uniform(-2.69, 0, 30)], axis=1)
    layers = table1_layers()
    mat = material_arrays(layers, "static")
    pr = ProbeSet(mesh, layers, pts)
    e = pr.engineering_strain(u)
    for q in range(len(pr)):
        i, j, k = pr.element[q]
        L = mesh.slab_layer[k]
        ue = np.array([u[cc, k + bz, j + by, i + bx] for bz in (0, 1) for by in (0, 1) for bx in (0, 1) for cc in range(3)])
        ref = brick_strain(mesh.dx[i], mesh.dy[j], mesh.dz[k], mat.lam[L], mat.mu[L], ue, *pr.natural[q])
        assert np.allclose(e[q], ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    assert np.allclose(pr.strain(u)[:, 3:], 0.5 * e[:, 3:])


def test_homogeneous_compression_sign_and_value():
    """Oedometer patch test solved by the static solver: fixed bottom, rollers on the sides, uniform
    pressure q on top of a homogeneous box: s_zz = -q (compression negative), e_zz = -q/(lam + 2 mu),
    lateral strains zero, lateral stresses -q nu/(1-nu), everywhere. Closed form; the linear field is
    exact in the element, tolerance 1e-7 relative (solver residual 1e-10)."""
    from pavement.materials import Layer

    ly = Layer("soil", 1.0, E=100e6, E_static=100e6, nu=0.3, rho=2000.0)
    m = layered_mesh((0.0, 1.0), (0.0, 1.0), [1.0], h_fine=0.25, h_max=0.25, growth=1.0)
    q = 1e5
    # consistent nodal forces of a uniform pressure: tributary areas
    wx = np.zeros(m.x.size)
    wx[:-1] += 0.5 * m.dx
    wx[1:] += 0.5 * m.dx
    wy = np.zeros(m.y.size)
    wy[:-1] += 0.5 * m.dy
    wy[1:] += 0.5 * m.dy
    f = -q * np.outer(wy, wx)
    res = solve_static(m, [ly], f, rtol=1e-10)
    pts = np.array([[0.3, 0.6, -0.1], [0.9, 0.1, -0.8], [0.5, 0.5, 0.0]])
    pr = ProbeSet(m, [ly], pts)
    s = pr.stress(res.u)
    e = pr.strain(res.u)
    mat = material_arrays([ly], "static")
    nu = 0.3
    assert np.allclose(s[:, 2], -q, rtol=1e-7)
    assert np.allclose(s[:, :2], -q * nu / (1 - nu), rtol=1e-7)
    assert np.allclose(e[:, 2], -q / (mat.lam[0] + 2 * mat.mu[0]), rtol=1e-7)
    assert np.allclose(e[:, [0, 1, 3, 4, 5]], 0, atol=1e-7 * abs(e[0, 2]))
    assert np.all(pr.displacement(res.u)[:, 2] <= 0)


def test_layer_side_selection():
    """A point on a layer interface takes the element of the requested layer (default: below)."""
    m = preset_mesh("tiny")
    layers = table1_layers()
    pts = [[1.0, 0.0, -0.15]] * 3
    pr = ProbeSet(m, layers, pts, layer=[None, "asphalt", "base"])
    assert list(pr.layer) == [1, 0, 1]
    assert pr.natural[1, 2] == -1.0 and pr.natural[2, 2] == 1.0  # bottom of the asphalt brick, top of the base brick
    with pytest.raises(ValueError, match="does not touch layer"):
        ProbeSet(m, layers, [[1.0, 0.0, -0.05]], layer="base")
    with pytest.raises(ValueError, match="outside the mesh"):
        ProbeSet(m, layers, [[1.0, 0.0, 0.1]])
    top = ProbeSet(m, layers, [[1.0, 0.0, 0.0]])
    assert top.element[0, 2] == m.shape[0] - 1


def test_plane_field_shapes_and_components(mesh):
    layers = table1_layers()
    G = np.zeros((3, 3))
    G[2, 2] = -1e-4
    u = _linear_field(mesh, G, np.zeros(3))
    pf = plane_field(mesh, layers, u, -0.15, "strain", layer="base")
    assert pf.values.shape == (6, mesh.shape[1], mesh.shape[2])
    assert np.allclose(pf["ezz"], -1e-4)
    pz = plane_field(mesh, layers, u, 0.0, "uz", at="nodes")
    assert pz.values.shape == (1, mesh.y.size, mesh.x.size) and pz.components == ("uz",)
    probes, xg, yg = plane_probes(mesh, layers, -1.0)
    assert len(probes) == xg.size * yg.size
    with pytest.raises(ValueError, match="quantity"):
        plane_field(mesh, layers, u, 0.0, "temperature")
