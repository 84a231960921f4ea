"""Validation of the multilayer linear-elastic (Burmister) solver ``pavement.layered_elastic``.

Sign conventions under test: z up (points at z <= 0), u_z < 0 for downward
deflection, stresses/strains tension-positive, Voigt order (xx, yy, zz, yz, xz,
xy), tensor shear strains.

References used:
* Homogeneous half-space under a uniform circular load: Boussinesq/Love closed
  forms on the axis (Timoshenko & Goodier, *Theory of Elasticity*, 3rd ed.;
  Foster & Ahlvin 1954; Ahlvin & Ulery 1962) and on the surface (Timoshenko &
  Goodier, surface deflection with complete elliptic integrals).
* Burmister two-layer theory: the deflection factor F2 = 1 for E1/E2 = 1 and
  the limits of thin / thick top layers.
* The equations of elasticity themselves: finite-difference checks of
  kinematics (strain = sym grad u) and equilibrium (div sigma = 0) inside every
  layer, plus interface continuity and surface traction conditions; together
  with the decay at infinity these determine the solution uniquely, so this is
  an independent check of the layered (contrasting-moduli) solution.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy import special

from pavement.layered_elastic import (
    CircularLoad,
    ElasticLayer,
    LayeredResult,
    deflection,
    halfspace_circular_load,
    layered_response,
    main,
)

# ----------------------------------------------------------------------------------
# fixtures / helpers
# ----------------------------------------------------------------------------------
E0, NU0, A0, P0 = 100e6, 0.35, 0.1, 0.7e6
TIRE_FORCE = 2.0 / 3.0 * 16000 * 9.81 / 4  # one rear tyre of the 16 t EQ1168G1 [N]


def table1() -> list[ElasticLayer]:
    """Cao et al. Table 1 with static (compressive) moduli; natural-soil nu = 0.4 assumed."""
    return [
        ElasticLayer(1200e6, 0.35, 0.15),
        ElasticLayer(2000e6, 0.20, 0.34),
        ElasticLayer(1000e6, 0.30, 0.20),
        ElasticLayer(80e6, 0.40, 2.0),
        ElasticLayer(80e6, 0.40, None),
    ]


def dual_loads() -> list[CircularLoad]:
    return [
        CircularLoad.from_force(-0.16, 0.0, TIRE_FORCE, 0.7e6),
        CircularLoad.from_force(+0.16, 0.0, TIRE_FORCE, 0.7e6),
    ]


def split_layer(layers: list[ElasticLayer], k: int, n: int) -> list[ElasticLayer]:
    ly = layers[k]
    return layers[:k] + [ElasticLayer(ly.E, ly.nu, ly.thickness / n)] * n + layers[k + 1 :]


def identical_stack(E: float, nu: float) -> list[ElasticLayer]:
    return [ElasticLayer(E, nu, 0.05), ElasticLayer(E, nu, 0.25), ElasticLayer(E, nu, 1.0), ElasticLayer(E, nu, None)]


def table1_points() -> np.ndarray:
    rng = np.random.default_rng(1234)
    n = 100
    x = rng.uniform(-0.6, 0.6, n)
    y = rng.uniform(-0.4, 0.4, n)
    z = -rng.choice([0.0, 0.02, 0.1, 0.15, 0.3, 0.49, 0.6, 0.69, 1.2, 2.69, 3.5], n)
    pts = np.c_[x, y, z]
    a = dual_loads()[0].radius
    pts[:6] = [[-0.16, 0, 0], [-0.16 + a, 0, 0], [0, 0, 0], [0, 0, -0.15], [-0.16, 0, -0.69], [0.16, 0, -2.69]]
    return pts


def max_rel(a: np.ndarray, b: np.ndarray) -> float:
    """Max abs difference relative to the max magnitude of the reference field."""
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def tensor(v: np.ndarray) -> np.ndarray:
    return np.array([[v[0], v[5], v[4]], [v[5], v[1], v[3]], [v[4], v[3], v[2]]])


def axis_closed_forms(depth: np.ndarray, E: float, nu: float, a: float, p: float):
    """Uniform circular load on a half-space, on the axis, depth >= 0 (compression negative)."""
    rho = np.sqrt(a * a + depth * depth)
    w = p * (1 + nu) * a / E * (a / rho + (1 - 2 * nu) * (rho - depth) / a)  # downward
    s_zz = -p * (1 - depth**3 / rho**3)
    s_rr = -0.5 * p * ((1 + 2 * nu) - 2 * (1 + nu) * depth / rho + depth**3 / rho**3)
    return w, s_zz, s_rr


# ----------------------------------------------------------------------------------
# 1. homogeneous half-space
# ----------------------------------------------------------------------------------
@pytest.mark.parametrize("stack", ["single", "identical_layers"])
def test_halfspace_centre_deflection(stack):
    """Centre surface deflection 2 (1 - nu^2) p a / E (Boussinesq; Timoshenko & Goodier).

    Tolerance 1e-8 relative (brief asks 0.1 %; measured ~1e-14), for one
    half-space and for four identical layers (solved as a layered system).
    """
    layers = [ElasticLayer(E0, NU0, None)] if stack == "single" else identical_stack(E0, NU0)
    w = deflection(layers, [CircularLoad(0.3, -0.2, A0, P0)], [[0.3, -0.2, 0.0]])
    expected = 2 * (1 - NU0**2) * P0 * A0 / E0
    assert w[0] == pytest.approx(expected, rel=1e-8)


@pytest.mark.parametrize("stack", ["single", "identical_layers"])
@pytest.mark.parametrize("nu", [0.2, 0.35, 0.5])
def test_halfspace_axis_closed_forms(stack, nu):
    """Axis solution of a uniform circular load on a half-space (Foster & Ahlvin / Ahlvin & Ulery).

    sigma_z = -p [1 - z^3/(a^2+z^2)^1.5],
    sigma_r = sigma_theta = -p/2 [(1+2nu) - 2(1+nu) z/R + z^3/R^3],
    w = p (1+nu) a / E [a/R + (1-2nu)(R - z)/a], R = sqrt(a^2+z^2), z = depth.
    Tolerance 1e-8 relative to p (stresses) / to w (brief asks 0.1 %). With
    identical layers the points below 0.05 m are computed by the numerical Hankel
    integration (no closed-form part), so this also validates the quadrature.
    """
    layers = [ElasticLayer(E0, nu, None)] if stack == "single" else identical_stack(E0, nu)
    depth = np.array([0.0, 0.01, 0.05, 0.1, 0.2, 0.3, 0.7, 1.3, 3.0])
    pts = np.c_[np.zeros_like(depth), np.zeros_like(depth), -depth]
    res = layered_response(layers, [CircularLoad(0.0, 0.0, A0, P0)], pts)
    w, s_zz, s_rr = axis_closed_forms(depth, E0, nu, A0, P0)
    np.testing.assert_allclose(-res.displacement[:, 2], w, rtol=1e-8)
    np.testing.assert_allclose(res.stress[:, 2], s_zz, rtol=0, atol=1e-8 * P0)
    np.testing.assert_allclose(res.stress[:, 0], s_rr, rtol=0, atol=1e-8 * P0)
    np.testing.assert_allclose(res.stress[:, 1], s_rr, rtol=0, atol=1e-8 * P0)
    np.testing.assert_allclose(res.stress[:, 3:], 0.0, atol=1e-8 * P0)
    np.testing.assert_allclose(res.displacement[:, :2], 0.0, atol=1e-12)


@pytest.mark.parametrize("stack", ["single", "identical_layers"])
def test_halfspace_surface_profile(stack):
    """Surface deflection profile (Timoshenko & Goodier, uniform circular load).

    w(r) = 4(1-nu^2) p a E(r/a) / (pi E) for r <= a (edge: 4(1-nu^2) p a/(pi E)),
    w(r) = 4(1-nu^2) p r [E(a/r) - (1 - a^2/r^2) K(a/r)] / (pi E) for r > a
    (moduli k; scipy's parameter m = k^2), and the surface stresses
    s_rr = s_tt = -p(1+2nu)/2, s_zz = -p inside; s_rr = -s_tt = p(1-2nu)a^2/(2r^2),
    s_zz = 0 outside; radial displacement -(1-2nu)(1+nu) p a^2/(2 E r) outside.
    Tolerance 1e-8 relative.
    """
    layers = [ElasticLayer(E0, NU0, None)] if stack == "single" else identical_stack(E0, NU0)
    r = np.array([0.0, 0.03, 0.07, 0.1, 0.13, 0.25, 0.8])
    pts = np.c_[r, np.zeros_like(r), np.zeros_like(r)]
    res = layered_response(layers, [CircularLoad(0.0, 0.0, A0, P0)], pts)
    c = 4 * (1 - NU0**2) * P0 / (math.pi * E0)
    inside = r <= A0
    w = np.empty_like(r)
    w[inside] = c * A0 * special.ellipe((r[inside] / A0) ** 2)
    ko = A0 / r[~inside]
    w[~inside] = c * r[~inside] * (special.ellipe(ko**2) - (1 - ko**2) * special.ellipk(ko**2))
    np.testing.assert_allclose(-res.displacement[:, 2], w, rtol=1e-8)
    strict_in, strict_out = r < A0, r > A0
    sr_out = P0 * (1 - 2 * NU0) * A0**2 / (2 * r[strict_out] ** 2)
    np.testing.assert_allclose(res.stress[strict_in, 0], -P0 * (1 + 2 * NU0) / 2, rtol=1e-8)
    np.testing.assert_allclose(res.stress[strict_in, 1], -P0 * (1 + 2 * NU0) / 2, rtol=1e-8)
    np.testing.assert_allclose(res.stress[strict_in, 2], -P0, rtol=1e-10)
    np.testing.assert_allclose(res.stress[strict_out, 0], sr_out, rtol=1e-8)
    np.testing.assert_allclose(res.stress[strict_out, 1], -sr_out, rtol=1e-8)
    np.testing.assert_allclose(res.stress[strict_out, 2], 0.0, atol=1e-8 * P0)
    ur_out = -(1 - 2 * NU0) * (1 + NU0) * P0 * A0**2 / (2 * E0 * r[strict_out])
    np.testing.assert_allclose(res.displacement[strict_out, 0], ur_out, rtol=1e-8)
    # load edge: mean of the one-sided limits of the vertical stress
    assert res.stress[3, 2] == pytest.approx(-P0 / 2, rel=1e-10)
    np.testing.assert_allclose(res.stress[:, 3:5], 0.0, atol=1e-8 * P0)


def _direct_hankel_halfspace(r: float, depth: float, E: float, nu: float, a: float, p: float) -> np.ndarray:
    """Brute-force Hankel integrals of the half-space kernels (depth >= 0.2 a so they converge)."""
    m_max = 60.0 / depth
    edges = np.linspace(0.0, m_max, int(m_max * (a + r) / 1.0) + 50)
    x, wq = np.polynomial.legendre.leggauss(20)
    m = (0.5 * (edges[1:] + edges[:-1])[:, None] + 0.5 * np.diff(edges)[:, None] * x).ravel()
    wt = (0.5 * np.diff(edges)[:, None] * wq).ravel()
    g = wt * p * a * special.j1(m * a) * np.exp(-m * depth)
    s = m * depth
    k = (1 + nu) / E
    J0, J1 = special.j0(m * r), special.j1(m * r)
    ur = np.sum(g * J1 * k * (2 * nu - 1 + s) / m)
    w = np.sum(g * J0 * k * (2 * (1 - nu) + s) / m)
    szz = np.sum(g * J0 * -(1 + s))
    trz = np.sum(g * J1 * -s)
    Fp = s - 1 + 2 * nu
    srr = np.sum(g * ((s - 1) * J0 - Fp * J1 / (m * r)))
    stt = np.sum(g * (-2 * nu * J0 + Fp * J1 / (m * r)))
    return np.array([ur, w, srr, stt, szz, trz])


@pytest.mark.parametrize("r_over_a,z_over_a", [(0.5, 0.2), (1.0, 0.3), (1.6, 0.5), (3.0, 1.0), (0.999, 0.25)])
def test_halfspace_offaxis_closed_form_vs_direct_quadrature(r_over_a, z_over_a):
    """Elliptic-integral (Lipschitz-Hankel) closed forms vs brute-force Hankel quadrature.

    Reference: direct numerical integration of the Love-function kernels.
    Tolerance 1e-9 relative to the largest component of each kind.
    """
    r, depth = r_over_a * A0, z_over_a * A0
    ref = _direct_hankel_halfspace(r, depth, E0, NU0, A0, P0)
    res = halfspace_circular_load(E0, NU0, CircularLoad(0.0, 0.0, A0, P0), [[r, 0.0, -depth]])
    ur, uz = res.displacement[0, 0], res.displacement[0, 2]
    sxx, syy, szz, _, sxz, _ = res.stress[0]
    got = np.array([ur, -uz, sxx, syy, szz, -sxz])
    np.testing.assert_allclose(got[:2], ref[:2], rtol=0, atol=1e-9 * np.max(np.abs(ref[:2])))
    np.testing.assert_allclose(got[2:], ref[2:], rtol=0, atol=1e-9 * P0)


# ----------------------------------------------------------------------------------
# 2. two-layer (Burmister) checks
# ----------------------------------------------------------------------------------
def test_burmister_two_layer_limits():
    """Burmister two-layer deflection factor F2 = w E2 / (1.5 p a) (nu = 0.5).

    Published: F2 = 1 for E1/E2 = 1 (Burmister 1943) -- tolerance 1e-9.
    Limits: F2 -> 1 for a vanishing top layer (h1 = 0.01 a: within 0.2 %),
    F2 decreases with E1/E2 and with h1/a and stays in (E2/E1, 1].
    """
    E2, a, p = 50e6, A0, P0
    ld = [CircularLoad(0.0, 0.0, a, p)]

    def F2(ratio, h_over_a):
        L = [ElasticLayer(ratio * E2, 0.5, h_over_a * a), ElasticLayer(E2, 0.5, None)]
        return deflection(L, ld, [[0.0, 0.0, 0.0]])[0] * E2 / (1.5 * p * a)

    assert F2(1.0, 1.0) == pytest.approx(1.0, rel=1e-9)
    assert F2(10.0, 0.01) == pytest.approx(1.0, rel=2e-3)
    ratios = [2.0, 5.0, 10.0, 100.0]
    for ha in (0.5, 1.0, 2.0):
        vals = [F2(q, ha) for q in ratios]
        assert all(v1 > v2 for v1, v2 in zip(vals, vals[1:]))
        assert all(1.0 / q < v < 1.0 for q, v in zip(ratios, vals))
    vals = [F2(10.0, ha) for ha in (0.5, 1.0, 2.0, 4.0)]
    assert all(v1 > v2 for v1, v2 in zip(vals, vals[1:]))


def test_thick_top_layer_tends_to_halfspace_of_top_material():
    """A very thick top layer (h1 = 10 a .. 160 a) over a soft half-space: the near-load field equals the half-space
    of the top material (reference: homogeneous closed form). Stress tolerance 1e-3 p for h1 >= 40 a; the
    deflection excess due to the soft half-space decays like a/h1 (ratio 3-5 per 4x thickness).
    """
    E1, E2 = 500e6, 50e6
    ld = [CircularLoad(0.0, 0.0, A0, P0)]
    pts = np.array([[0.0, 0.0, 0.0], [0.05, 0.0, -0.05], [0.1, 0.0, -0.1], [0.0, 0.0, -0.2]])
    ref = halfspace_circular_load(E1, 0.3, ld[0], pts)
    excess = []
    for h in (1.0, 4.0, 16.0):
        res = layered_response([ElasticLayer(E1, 0.3, h), ElasticLayer(E2, 0.3, None)], ld, pts)
        excess.append(np.max(np.abs(res.displacement[:, 2] / ref.displacement[:, 2] - 1)))
        if h >= 4.0:
            np.testing.assert_allclose(res.stress, ref.stress, atol=1e-3 * P0)
    # deflection excess from the soft half-space ~ (a / h1) (E1 / E2): quarter per 4x thickness
    assert 3.0 < excess[0] / excess[1] < 5.0 and 3.0 < excess[1] / excess[2] < 5.0
    assert excess[2] < 0.08


def test_two_layer_regression_values():
    """Regression (our own converged values, NOT a published reference): interface vertical stress
    under the centre, nu = 0.5, E1/E2 = 10, h1/a = 1 -> sigma_c/p = 0.29141 (compare Huang's
    two-layer chart, ~0.29); E1/E2 = 100 -> 0.08093; F2(E1/E2 = 10, h1/a = 1) = 0.4865. Tolerance 1e-4.
    """
    ld = [CircularLoad(0.0, 0.0, 0.1, 1.0)]
    for ratio, expected in ((10.0, 0.2914094), (100.0, 0.0809257)):
        r = layered_response([ElasticLayer(ratio, 0.5, 0.1), ElasticLayer(1.0, 0.5, None)], ld, [[0, 0, -0.1]])
        assert -r.stress[0, 2] == pytest.approx(expected, rel=1e-4)
    w = deflection([ElasticLayer(10.0, 0.5, 0.1), ElasticLayer(1.0, 0.5, None)], ld, [[0, 0, 0]])[0]
    assert w / (1.5 * 0.1) == pytest.approx(0.4865, abs=1e-4)


# ----------------------------------------------------------------------------------
# 3. robustness on the Table 1 pavement
# ----------------------------------------------------------------------------------
def test_table1_sublayer_split_identity():
    """Splitting a layer into sublayers of the same material is an exact identity.

    The 2 m subgrade split into 2 and 4 sublayers (and additionally the asphalt
    into 3): displacements, stresses and strains agree to 1e-6 relative to the
    field maximum (brief); measured ~1e-15. All components finite.
    """
    L, loads, pts = table1(), dual_loads(), table1_points()
    ref = layered_response(L, loads, pts)
    for arr in (ref.displacement, ref.stress, ref.strain):
        assert np.all(np.isfinite(arr))
    for layers in (split_layer(L, 3, 2), split_layer(L, 3, 4), split_layer(split_layer(L, 3, 4), 0, 3)):
        res = layered_response(layers, loads, pts)
        assert max_rel(res.displacement, ref.displacement) < 1e-6
        assert max_rel(res.stress, ref.stress) < 1e-6
        assert max_rel(res.strain, ref.strain) < 1e-6
        np.testing.assert_allclose(res.displacement[:, 2], ref.displacement[:, 2], rtol=1e-6)


def test_table1_quadrature_convergence():
    """Doubling the Gauss points per panel, halving the panel width and extending the truncation
    (tail 40 -> 60) changes the Table 1 results by < 1e-5 relative (brief); measured ~1e-14.
    """
    L, loads, pts = table1(), dual_loads(), table1_points()
    ref = layered_response(L, loads, pts)
    fine = layered_response(L, loads, pts, n_gauss=24, panel_fraction=0.5, tail=60.0)
    assert max_rel(fine.displacement, ref.displacement) < 1e-5
    assert max_rel(fine.stress, ref.stress) < 1e-5
    assert max_rel(fine.strain, ref.strain) < 1e-5
    np.testing.assert_allclose(fine.displacement[:, 2], ref.displacement[:, 2], rtol=1e-5)


@pytest.mark.parametrize(
    "layers",
    [
        [ElasticLayer(1e10, 0.3, 0.1), ElasticLayer(1e6, 0.45, 1.0), ElasticLayer(1e8, 0.3, None)],
        [ElasticLayer(1e6, 0.49, 0.2), ElasticLayer(1e10, 0.2, 5.0), ElasticLayer(1e7, 0.5, None)],
        [ElasticLayer(3e9, 0.35, 0.2), ElasticLayer(5e7, 0.3, 20.0), ElasticLayer(5e9, 0.25, None)],
    ],
    ids=["contrast_1e4", "soft_over_stiff_incompressible", "20m_layer"],
)
def test_extreme_structures_stable(layers):
    """Extreme contrasts (1e4), nu = 0.5, a 20 m layer, points to 50 m deep and 2 m away: finite results,
    sublayer-split identity (middle layer in 5) to 1e-6 and quadrature convergence to 1e-5.
    """
    ld = [CircularLoad(0.0, 0.0, 0.1, 0.7e6)]
    pts = np.array([[0, 0, 0], [0.1, 0, 0], [0.05, 0.02, -0.005], [0.3, 0.1, -0.1], [0, 0, -0.2],
                    [2, 0, -1], [0, 0, -19], [0.5, 0, -30], [0, 0, -50]])
    ref = layered_response(layers, ld, pts)
    assert np.all(np.isfinite(ref.stress)) and np.all(np.isfinite(ref.displacement))
    res = layered_response(split_layer(layers, 1, 5), ld, pts)
    assert max_rel(res.displacement, ref.displacement) < 1e-6
    assert max_rel(res.stress, ref.stress) < 1e-6
    fine = layered_response(layers, ld, pts, n_gauss=20, panel_fraction=0.5, tail=60.0)
    assert max_rel(fine.displacement, ref.displacement) < 1e-5
    assert max_rel(fine.stress, ref.stress) < 1e-5


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    E=st.lists(st.floats(1e7, 1e10), min_size=3, max_size=3),
    nu=st.lists(st.floats(0.0, 0.5), min_size=3, max_size=3),
    h=st.lists(st.floats(0.03, 1.0), min_size=2, max_size=2),
    nsplit=st.integers(2, 4),
)
def test_property_split_identity_random_structures(E, nu, h, nsplit):
    """Property: for random 3-layer structures, splitting layer 2 into 2-4 sublayers leaves the
    response unchanged (exact identity; tolerance 1e-6 relative to the field maximum)."""
    layers = [ElasticLayer(E[0], nu[0], h[0]), ElasticLayer(E[1], nu[1], h[1]), ElasticLayer(E[2], nu[2], None)]
    ld = [CircularLoad(0.0, 0.0, 0.1, 0.7e6), CircularLoad(0.3, 0.1, 0.12, 0.5e6)]
    pts = np.array([[0, 0, 0], [0.1, 0, 0], [0.2, 0.05, -h[0]], [0.0, 0.1, -h[0] - 0.5 * h[1]], [0.4, 0, -2.0]])
    ref = layered_response(layers, ld, pts)
    res = layered_response(split_layer(layers, 1, nsplit), ld, pts)
    assert np.all(np.isfinite(ref.stress))
    assert max_rel(res.displacement, ref.displacement) < 1e-6
    assert max_rel(res.stress, ref.stress) < 1e-6


# ----------------------------------------------------------------------------------
# independent check against the equations of elasticity
# ----------------------------------------------------------------------------------
@pytest.mark.parametrize("bonded", [True, False])
def test_field_satisfies_elasticity_equations(bonded):
    """Finite-difference check (step 1e-4 m, central) in every Table 1 layer, off-axis, two loads:
    strain from the solver (Hooke's law) equals sym(grad u), and div(sigma) = 0.
    Tolerance 1e-4 relative to the strain / stress-gradient magnitude (FD error O(h^2); measured ~1e-6).
    """
    L, loads = table1(), dual_loads()
    h = 1e-4
    for p in ([0.02, 0.0, -0.01], [0.05, 0.07, -0.08], [0.21, -0.03, -0.3], [0.3, 0.2, -0.6], [0.1, 0.1, -1.5],
              [0.4, -0.1, -3.2]):
        p = np.asarray(p, dtype=float)
        offs = [p]
        for ax in range(3):
            for sg in (1, -1):
                q = p.copy()
                q[ax] += sg * h
                offs.append(q)
        res = layered_response(L, loads, np.vstack(offs), bonded=bonded)
        u, s = res.displacement, res.stress
        grad = np.array([(u[1 + 2 * ax] - u[2 + 2 * ax]) / (2 * h) for ax in range(3)]).T
        eps = 0.5 * (grad + grad.T)
        et = tensor(res.strain[0])
        assert np.max(np.abs(eps - et)) < 1e-4 * np.max(np.abs(et))
        dS = [(tensor(s[1 + 2 * ax]) - tensor(s[2 + 2 * ax])) / (2 * h) for ax in range(3)]
        div = sum(dS[ax][:, ax] for ax in range(3))
        assert np.max(np.abs(div)) < 1e-4 * max(np.max(np.abs(d)) for d in dS)


def test_bonded_interface_continuity_and_interface_side():
    """Bonded interfaces (Table 1): u, traction (s_zz, s_xz, s_yz) and in-plane strains (e_xx, e_yy,
    e_xy) are continuous (tolerance 1e-9 relative), while s_xx jumps with the modulus;
    ``interface_side`` selects the layer (index and material) used at interface points.
    """
    L, loads = table1(), dual_loads()
    pts = np.array([[x, 0.03, -d] for d in (0.15, 0.49, 0.69, 2.69) for x in (0.0, 0.16, 0.3)])
    below = layered_response(L, loads, pts)
    above = layered_response(L, loads, pts, interface_side="above")
    np.testing.assert_array_equal(below.layer_index, np.repeat([1, 2, 3, 4], 3))
    np.testing.assert_array_equal(above.layer_index, np.repeat([0, 1, 2, 3], 3))
    np.testing.assert_allclose(below.displacement, above.displacement, rtol=0,
                               atol=1e-9 * np.abs(below.displacement).max())
    sc = np.abs(below.stress).max()
    np.testing.assert_allclose(below.stress[:, 2:5], above.stress[:, 2:5], rtol=0, atol=1e-9 * sc)
    ec = np.abs(below.strain).max()
    np.testing.assert_allclose(below.strain[:, [0, 1, 5]], above.strain[:, [0, 1, 5]], rtol=0, atol=1e-9 * ec)
    # asphalt (1200 MPa) over base (2000 MPa): horizontal stress differs across the interface
    assert np.max(np.abs(below.stress[:3, 0] - above.stress[:3, 0])) > 1e-2 * sc
    # a point a hair (< 1e-9 m) off the interface snaps to it
    near = layered_response(L, loads, [[0.0, 0.03, -0.15 - 1e-12]])
    assert near.layer_index[0] == 1


def test_surface_tractions_layered():
    """Surface boundary condition on Table 1: s_zz = -p inside each loaded circle, 0 outside (mean -p/2
    on the edge), s_xz = s_yz = 0 everywhere on the surface. Tolerance 1e-9 p.
    """
    L, loads = table1(), dual_loads()
    a = loads[0].radius
    x = np.array([-0.16, -0.16 + 0.5 * a, -0.16 + a, 0.0, 0.16 + 0.99 * a, 0.16 + 1.01 * a, 0.5])
    pts = np.c_[x, np.full_like(x, 0.0), np.zeros_like(x)]
    pts = np.vstack([pts, [[0.16, 0.5 * a, 0.0], [0.1, 0.3, 0.0]]])
    res = layered_response(L, loads, pts)
    expected = np.array([-1, -1, -0.5, 0, -1, 0, 0, -1, 0]) * 0.7e6
    np.testing.assert_allclose(res.stress[:, 2], expected, rtol=0, atol=1e-9 * 0.7e6)
    np.testing.assert_allclose(res.stress[:, 3:5], 0.0, atol=1e-9 * 0.7e6)


# ----------------------------------------------------------------------------------
# 4. superposition, symmetry, equilibrium
# ----------------------------------------------------------------------------------
def test_symmetry_superposition_translation_rotation():
    """Exact identities (tolerance 1e-10 relative to the field maximum):
    two identical loads at x = +-0.16 give a field symmetric about x = 0; the two-load result equals
    the sum of single-load results; translating loads and points together changes nothing; a point
    rotated about a single load gives the rotated stress tensor.
    """
    L, loads = table1(), dual_loads()
    pts = np.array([[0.05, 0.1, 0.0], [0.2, -0.05, -0.1], [0.33, 0.02, -0.6], [0.1, 0.3, -1.0]])
    mirror = pts * np.array([-1, 1, 1])
    r1 = layered_response(L, loads, pts)
    r2 = layered_response(L, loads, mirror)
    du = np.abs(r1.displacement).max()
    ds = np.abs(r1.stress).max()
    np.testing.assert_allclose(r2.displacement * [-1, 1, 1], r1.displacement, atol=1e-10 * du, rtol=0)
    # under x -> -x, components with one x index (xy, xz) change sign
    np.testing.assert_allclose(r2.stress * [1, 1, 1, 1, -1, -1], r1.stress, atol=1e-10 * ds, rtol=0)

    sep = [layered_response(L, [ld], pts) for ld in loads]
    np.testing.assert_allclose(sep[0].stress + sep[1].stress, r1.stress, atol=1e-10 * ds, rtol=0)
    np.testing.assert_allclose(sep[0].displacement + sep[1].displacement, r1.displacement, atol=1e-10 * du, rtol=0)

    shift = np.array([1.3, -0.7, 0.0])
    moved = [CircularLoad(ld.x + shift[0], ld.y + shift[1], ld.radius, ld.pressure) for ld in loads]
    r3 = layered_response(L, moved, pts + shift)
    np.testing.assert_allclose(r3.stress, r1.stress, atol=1e-10 * ds, rtol=0)
    np.testing.assert_allclose(r3.displacement, r1.displacement, atol=1e-10 * du, rtol=0)

    ld = [CircularLoad(0.0, 0.0, 0.11, 0.7e6)]
    th = 0.7
    rot = np.array([[math.cos(th), -math.sin(th), 0], [math.sin(th), math.cos(th), 0], [0, 0, 1]])
    p0 = np.array([0.25, 0.0, -0.3])
    ra = layered_response(L, ld, [p0])
    rb = layered_response(L, ld, [rot @ p0])
    np.testing.assert_allclose(tensor(rb.stress[0]), rot @ tensor(ra.stress[0]) @ rot.T,
                               atol=1e-10 * np.abs(ra.stress).max(), rtol=0)
    np.testing.assert_allclose(rb.displacement[0], rot @ ra.displacement[0], atol=1e-10 * du, rtol=0)


def test_vertical_equilibrium_of_a_horizontal_plane():
    """Global equilibrium: the integral of s_zz over the horizontal plane at 1.0 m depth (in the Table 1
    subgrade) equals minus the applied force pi a^2 p. Tolerance 2 % (brief); the part beyond r = 40 m
    is neglected (~1e-4).
    """
    L = table1()
    ld = CircularLoad.from_force(0.0, 0.0, TIRE_FORCE, 0.7e6)
    edges = np.concatenate([[0.0], np.geomspace(0.02, 40.0, 40)])
    x, wq = np.polynomial.legendre.leggauss(6)
    r = (0.5 * (edges[1:] + edges[:-1])[:, None] + 0.5 * np.diff(edges)[:, None] * x).ravel()
    wr = (0.5 * np.diff(edges)[:, None] * wq).ravel()
    res = layered_response(L, [ld], np.c_[r, np.zeros_like(r), np.full_like(r, -1.0)])
    total = np.sum(2 * math.pi * r * wr * res.stress[:, 2])
    assert total == pytest.approx(-ld.force, rel=0.02)


# ----------------------------------------------------------------------------------
# 6. frictionless interfaces
# ----------------------------------------------------------------------------------
def test_frictionless_interfaces():
    """bonded=False (frictionless, Burmister's 'unbonded' case): with identical layers the result
    differs from the (half-space) bonded one; interface shear is zero on both faces and the surface
    shear is zero (tolerance 1e-9 p); u_z and s_zz are continuous, u_x jumps; a per-interface list
    reproduces the all-True / all-False cases.
    """
    layers = [ElasticLayer(E0, NU0, 0.1), ElasticLayer(E0, NU0, 0.3), ElasticLayer(E0, NU0, None)]
    ld = [CircularLoad(0.0, 0.0, A0, P0)]
    pts = np.array([[0.08, 0.0, -0.1], [0.15, 0.05, -0.1], [0.08, 0.0, -0.4], [0.05, 0.0, 0.0], [0.0, 0.0, 0.0]])
    b = layered_response(layers, ld, pts, bonded=True)
    fb = layered_response(layers, ld, pts, bonded=False)
    fa = layered_response(layers, ld, pts, bonded=False, interface_side="above")
    ref = halfspace_circular_load(E0, NU0, ld[0], pts)
    np.testing.assert_allclose(b.stress, ref.stress, atol=1e-8 * P0, rtol=0)
    assert np.max(np.abs(fb.displacement[:, 2] / b.displacement[:, 2] - 1)) > 1e-3
    for r in (fb, fa):
        np.testing.assert_allclose(r.stress[:, 3:5], 0.0, atol=1e-9 * P0)
    np.testing.assert_allclose(fa.displacement[:3, 2], fb.displacement[:3, 2], rtol=1e-9)
    np.testing.assert_allclose(fa.stress[:3, 2], fb.stress[:3, 2], rtol=1e-9)
    assert abs(fa.displacement[0, 0] - fb.displacement[0, 0]) > 1e-2 * abs(fb.displacement[0, 0])
    same = layered_response(layers, ld, pts, bonded=[False, False])
    np.testing.assert_allclose(same.stress, fb.stress, rtol=0, atol=1e-12 * P0)
    mixed = layered_response(layers, ld, pts, bonded=[True, False])
    assert np.all(np.isfinite(mixed.stress))


# ----------------------------------------------------------------------------------
# 5. input validation, API, CLI
# ----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "factory,match",
    [
        (lambda: ElasticLayer(0.0, 0.3, 0.1), "E="),
        (lambda: ElasticLayer(-1e6, 0.3, 0.1), "E="),
        (lambda: ElasticLayer(1e6, 0.6, 0.1), "nu="),
        (lambda: ElasticLayer(1e6, -1.0, 0.1), "nu="),
        (lambda: ElasticLayer(1e6, 0.3, 0.0), "thickness="),
        (lambda: ElasticLayer(1e6, 0.3, -0.2), "thickness="),
        (lambda: CircularLoad(0.0, 0.0, 0.0, 1e5), "radius="),
        (lambda: CircularLoad(0.0, 0.0, -0.1, 1e5), "radius="),
        (lambda: CircularLoad(math.nan, 0.0, 0.1, 1e5), "x="),
        (lambda: CircularLoad.from_force(0, 0, -5.0, 1e5), "force="),
        (lambda: CircularLoad.from_force(0, 0, 5.0, 0.0), "pressure="),
    ],
)
def test_input_validation_types(factory, match):
    """Invalid layer / load parameters raise ValueError naming the field (E>0, -1<nu<=0.5, h>0, a>0)."""
    with pytest.raises(ValueError, match=match):
        factory()


def test_input_validation_response():
    """layered_response rejects: finite last layer, half-space not last, empty inputs, z > 0,
    bad point shapes, bad bonded list and bad keywords -- each with a ValueError naming the field."""
    good = [ElasticLayer(1e8, 0.3, 0.2), ElasticLayer(5e7, 0.4, None)]
    ld = [CircularLoad(0.0, 0.0, 0.1, 1e5)]
    cases = [
        (dict(layers=[ElasticLayer(1e8, 0.3, 0.2)]), "last layer"),
        (dict(layers=[ElasticLayer(1e8, 0.3, None), ElasticLayer(5e7, 0.4, None)]), "only the last layer"),
        (dict(layers=[]), "layers"),
        (dict(loads=[]), "loads"),
        (dict(points=[[0.0, 0.0, 0.01]]), "z"),
        (dict(points=[[0.0, 0.0]]), "shape"),
        (dict(points=[[0.0, 0.0, math.nan]]), "finite"),
        (dict(bonded=[True, False]), "bonded"),
        (dict(interface_side="middle"), "interface_side"),
        (dict(n_gauss=1), "n_gauss"),
    ]
    for kw, match in cases:
        args = dict(layers=good, loads=ld, points=[[0.0, 0.0, -0.1]])
        args.update(kw)
        with pytest.raises(ValueError, match=match):
            layered_response(**args)


def test_api_conventions():
    """API: from_force radius = sqrt(F/(pi p)); result arrays read-only with the documented shapes;
    deflection() = -u_z; a single (3,) point is accepted; tensor shear strain = shear stress / (2G)."""
    ld = CircularLoad.from_force(0.1, 0.2, TIRE_FORCE, 0.7e6)
    assert ld.radius == pytest.approx(math.sqrt(TIRE_FORCE / (math.pi * 0.7e6)))
    assert ld.radius == pytest.approx(0.109, abs=1e-3)
    assert ld.force == pytest.approx(TIRE_FORCE)
    L = table1()
    res = layered_response(L, [ld], [[0.2, 0.25, -0.1], [0.0, 0.0, -0.3]])
    assert isinstance(res, LayeredResult)
    assert res.displacement.shape == (2, 3) and res.stress.shape == (2, 6) and res.strain.shape == (2, 6)
    with pytest.raises(ValueError):
        res.stress[0, 0] = 1.0
    np.testing.assert_allclose(deflection(L, [ld], [[0.2, 0.25, -0.1], [0.0, 0.0, -0.3]]), -res.displacement[:, 2])
    single = layered_response(L, [ld], [0.2, 0.25, -0.1])
    np.testing.assert_allclose(single.stress[0], res.stress[0])
    G = L[0].E / (2 * (1 + L[0].nu))
    np.testing.assert_allclose(res.strain[0, 3:], res.stress[0, 3:] / (2 * G), rtol=1e-12)
    assert res.displacement[0, 2] < 0 and res.stress[1, 2] < 0 and res.strain[1, 2] < 0


def test_library_does_not_print(capsys):
    """Library code logs, never prints."""
    layered_response(table1(), dual_loads(), [[0.0, 0.0, -0.1]])
    assert capsys.readouterr().out == ""


def test_cli(capsys):
    """CLI: ``python -m pavement.layered_elastic --layers ... --load ... --points ...`` prints one row
    per point whose u_z matches the library call (relative 1e-5, print precision)."""
    layers = "1200e6,0.35,0.15;2000e6,0.2,0.34;1000e6,0.3,0.2;80e6,0.4,2.0;80e6,0.4"
    rc = main(["--layers", layers, f"--load=-0.16,0,{TIRE_FORCE},0.7e6", f"--load=0.16,0,{TIRE_FORCE},0.7e6",
               "--points", "0,0,0;0.16,0,-0.15"])
    assert rc == 0
    out = capsys.readouterr().out
    rows = [ln.split() for ln in out.splitlines() if ln and not ln.startswith("#") and not ln.lstrip().startswith("x")]
    assert len(rows) == 2
    ref = layered_response(table1(), dual_loads(), [[0, 0, 0], [0.16, 0, -0.15]])
    np.testing.assert_allclose([float(r[5]) for r in rows], ref.displacement[:, 2], rtol=1e-5)
    with pytest.raises(SystemExit):
        main(["--layers", "1e6,0.7,0.1;1e6,0.3", "--load", "0,0,1000,1e5", "--points", "0,0,0"])
