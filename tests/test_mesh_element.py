"""Mesh generation, materials and the reference brick element."""

import numpy as np
import pytest

from pavement.element import NODE_SIGNS, brick_stiffness, brick_strain
from pavement.materials import Layer, lame_parameters, rayleigh_coefficients, table1_layers
from pavement.mesh import graded_axis, layered_mesh, preset_mesh


def test_graded_axis_bounded_growth_and_breakpoints():
    """Spacing is h_min in the fine region, grows by at most ~growth, and hits breakpoints exactly."""
    x = graded_axis(0.0, 10.0, 0.05, 1.0, 1.25, fine=[(4.0, 5.0)], breakpoints=[2.5, 7.3])
    h = np.diff(x)
    assert x[0] == 0.0 and x[-1] == 10.0
    assert np.any(np.isclose(x, 2.5, atol=0, rtol=0)) and np.any(x == 7.3)
    inside = (x[:-1] >= 4.0) & (x[1:] <= 5.0)
    assert np.all(h[inside] <= 0.05 + 1e-12)
    ratio = np.maximum(h[1:] / h[:-1], h[:-1] / h[1:])
    # rounding to whole elements per segment adds a little to the continuous ratio
    assert ratio.max() < 1.25 * 1.15
    assert h.max() <= 1.0 + 1e-9


def test_layer_interfaces_on_element_faces():
    m = layered_mesh(6.0, 4.0, [0.15, 0.34, 0.2, 2.0], ["a", "b", "c", "d"], h_fine=0.1, h_max=0.8)
    for zi in (-0.15, -0.49, -0.69, -2.69):
        assert np.min(np.abs(m.z - zi)) < 1e-12
    zc = 0.5 * (m.z[1:] + m.z[:-1])
    expected = np.select([zc > -0.15, zc > -0.49, zc > -0.69], [0, 1, 2], 3)
    assert np.array_equal(m.slab_layer, expected)
    assert sum(m.elements_per_layer().values()) == m.n_elements


@pytest.mark.parametrize("name", ["tiny", "small", "demo", "model1"])
def test_presets_build(name):
    m = preset_mesh(name)
    assert m.z[-1] == 0.0 and abs(m.depth - 2.69) < 1e-12
    assert m.n_elements > 0


def test_layer_validation_messages():
    with pytest.raises(ValueError, match="nu=0.5 .*explicit"):
        Layer("x", 0.1, 1e9, 1e9, 0.5, 2000.0)
    with pytest.raises(ValueError, match="thickness"):
        Layer("x", -0.1, 1e9, 1e9, 0.3, 2000.0)
    with pytest.raises(ValueError, match="rho"):
        Layer("x", 0.1, 1e9, 1e9, 0.3, 0.0)


def test_rayleigh_ratio_at_band_ends():
    a, b = rayleigh_coefficients(0.05, 2.0, 50.0)
    for f in (2.0, 50.0):
        w = 2 * np.pi * f
        assert abs(a / (2 * w) + b * w / 2 - 0.05) < 1e-12


def test_table1():
    t = table1_layers()
    assert [ly.thickness for ly in t[:4]] == [0.15, 0.34, 0.20, 2.00]
    assert t[0].E == 3000e6 and t[0].E_static == 1200e6 and t[1].nu == 0.2


@pytest.mark.parametrize("formulation", ["incompatible", "full"])
def test_brick_rigid_modes_and_patch(formulation):
    """Exactly six zero-energy modes (rigid body); a linear field gives uniform exact strain."""
    hx, hy, hz = 0.1, 0.2, 0.05
    lam, mu = lame_parameters(3e9, 0.35)
    K = brick_stiffness(hx, hy, hz, lam, mu, formulation)
    w = np.linalg.eigvalsh(K)
    assert np.sum(w < 1e-9 * w.max()) == 6
    X = NODE_SIGNS * np.array([hx, hy, hz]) / 2
    G = np.array([[1e-3, 2e-4, -3e-4], [5e-4, -2e-3, 1e-4], [0.0, 7e-4, 4e-4]])
    ue = (X @ G.T).ravel()
    eps = brick_strain(hx, hy, hz, lam, mu, ue, 0.3, -0.7, 0.9, formulation)
    exact = [G[0, 0], G[1, 1], G[2, 2], G[1, 2] + G[2, 1], G[0, 2] + G[2, 0], G[0, 1] + G[1, 0]]
    assert np.allclose(eps, exact, rtol=0, atol=1e-15)


def test_incompatible_element_exact_in_pure_bending():
    """Pure bending u_x = k x z, u_z = -k x^2/2 - nu k z^2/2 ... sampled at nodes: the incompatible
    brick's strain energy equals the exact beam-bending energy (M^2 L / 2EI per unit, plane stress in y
    free), while the fully integrated brick is too stiff (shear locking)."""
    E, nu = 3e9, 0.0  # nu = 0 keeps the exact 3-D field simple
    lam, mu = lame_parameters(E, nu)
    hx, hy, hz = 0.2, 0.1, 0.05
    X = NODE_SIGNS * np.array([hx, hy, hz]) / 2
    kap = 1e-2
    u = np.zeros((8, 3))
    u[:, 0] = kap * X[:, 0] * X[:, 2]
    u[:, 2] = -0.5 * kap * X[:, 0] ** 2
    ue = u.ravel()
    exact = 0.5 * E * kap**2 * (hy * hz**3 / 12) * hx  # 1/2 E I kappa^2 L
    Ui = 0.5 * ue @ brick_stiffness(hx, hy, hz, lam, mu, "incompatible") @ ue
    Uf = 0.5 * ue @ brick_stiffness(hx, hy, hz, lam, mu, "full") @ ue
    assert abs(Ui / exact - 1) < 1e-12
    assert Uf / exact > 1.5  # parasitic shear: (1 + 2(1+nu)/... (hx/hz)^2 ...) much stiffer
