"""Tyre force law, contact patches and the ISO 8608 road profile (cosim.tyre, cosim.road)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate
from scipy.signal import welch

from cosim.road import ISO8608_CLASSES, RoadProfile, iso8608_gd0, iso8608_psd
from cosim.tyre import PAPER_PATCH_WIDTH, PCA_ASPECT, PatchModel, bowl_shape, contact_area, tyre_force

G = 9.81


# --------------------------------------------------------------------------- force law
def test_tyre_force_no_tension():
    """fz = max(0, k d + c d') for d > 0 and 0 for d <= 0 (exact)."""
    k, c = 1.0e6, 2.0e3
    delta = np.array([-0.01, 0.0, 0.01, 0.01, 1e-4])
    ddot = np.array([0.0, -1.0, 0.0, -10.0, -0.1])
    f = tyre_force(delta, ddot, k, c)
    expected = np.array([0.0, 0.0, 1.0e4, 0.0, max(0.0, 100.0 - 200.0)])
    np.testing.assert_array_equal(f, expected)
    # dashpot pushing a tyre that is still in contact
    assert tyre_force(np.array([0.01]), np.array([1.0]), k, c)[0] == pytest.approx(1.0e4 + 2.0e3, rel=1e-15)
    # scalars and out=
    assert float(tyre_force(0.02, 0.0, k, c)) == pytest.approx(2.0e4)
    out = np.empty(5)
    assert tyre_force(delta, ddot, k, c, out=out) is out
    np.testing.assert_array_equal(out, expected)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(-0.1, 0.1), st.floats(-50.0, 50.0)), min_size=1, max_size=8),
       st.floats(1e4, 1e8), st.floats(0.0, 1e5))
def test_tyre_force_never_pulls(pairs, k, c):
    """Property: fz >= 0 always, fz = 0 out of contact, fz <= k d + |c d'| (no energy from nowhere)."""
    d = np.array([p[0] for p in pairs])
    dd = np.array([p[1] for p in pairs])
    f = tyre_force(d, dd, k, c)
    assert np.all(f >= 0.0)
    assert np.all(f[d <= 0.0] == 0.0)
    assert np.all(f <= np.maximum(k * d + c * dd, 0.0) + 1e-9)


# --------------------------------------------------------------------------- patch geometry
RULES = ["ratio", "width", "paper", "paper_sqrt"]


@pytest.mark.parametrize("shape", ["rectangle", "ellipse"])
@pytest.mark.parametrize("rule", RULES)
def test_patch_area_times_pressure_is_force(shape, rule):
    """area(length, width) * p == fz for every rule and shape (1e-12 relative)."""
    fz = np.array([0.0, 5.0e3, 26.16e3, 40.9e3])
    p = np.array([0.7e6, 0.7e6, 0.7e6, 0.9e6])
    width = np.full(4, 0.22)
    pm = PatchModel(shape=shape, length_rule=rule)
    length, w = pm.dimensions(fz, p, width)
    factor = 1.0 if shape == "rectangle" else math.pi / 4
    np.testing.assert_allclose(factor * length * w * p, fz, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(pm.area(fz, p), contact_area(fz, p), rtol=0)
    assert np.all(length >= 0) and np.all(w >= 0)


def test_patch_rules():
    """Each rule's defining relation, exactly as documented in cosim.tyre."""
    fz, p, width = np.array([26.16e3]), 0.7e6, np.array([0.22])
    area = fz / p
    length, w = PatchModel(length_rule="ratio").dimensions(fz, p, width)
    assert length[0] / w[0] == pytest.approx(PCA_ASPECT, rel=1e-14)
    assert PCA_ASPECT == pytest.approx(1.452, abs=1e-3)
    length, w = PatchModel(length_rule="width").dimensions(fz, p, width)
    assert w[0] == 0.22 and length[0] == pytest.approx(area[0] / 0.22, rel=1e-14)
    # paper eq. (1), our reading: L = W g / (P * 0.216 m), width 0.216 m
    mass = fz[0] / G
    length, w = PatchModel(length_rule="paper").dimensions(fz, p, width)
    assert w[0] == PAPER_PATCH_WIDTH
    assert length[0] == pytest.approx(mass * G / (p * 0.216), rel=1e-14)
    assert length[0] == pytest.approx(0.173, abs=1e-3)
    # the alternative reading: L^2 = W g / (2.16 P), width = 2.16 L
    length, w = PatchModel(length_rule="paper_sqrt").dimensions(fz, p, width)
    assert length[0] ** 2 == pytest.approx(mass * G / (2.16 * p), rel=1e-14)
    assert w[0] / length[0] == pytest.approx(2.16, rel=1e-14)


@pytest.mark.parametrize("field,value", [("shape", "circle"), ("length_rule", "x"), ("profile", "cone"),
                                         ("aspect", -1.0), ("bowl_radius", 1.5), ("bowl_peak_ratio", 0.5)])
def test_patch_validation(field, value):
    with pytest.raises(ValueError, match=field):
        PatchModel(**{field: value})


def _integrate_patch(pm: PatchModel, fz: float, p: float, width: float) -> float:
    """Integral of the pressure over the patch, adaptive quadrature on the normalised domain."""
    length, w = pm.dimensions(np.array([fz]), p, np.array([width]))
    jac = length[0] * w[0] / 4.0

    def f(eta, xi):
        return pm.pressure(np.array([xi]), np.array([eta]), np.array([fz]), p)[0, 0]

    if pm.shape == "rectangle":
        val, _ = integrate.dblquad(f, -1.0, 1.0, -1.0, 1.0, epsabs=1e-4, epsrel=1e-8)
    else:
        val, _ = integrate.dblquad(f, -1.0, 1.0, lambda xi: -math.sqrt(max(1 - xi**2, 0.0)),
                                   lambda xi: math.sqrt(max(1 - xi**2, 0.0)), epsabs=1e-4, epsrel=1e-8)
    return jac * val


@pytest.mark.parametrize("shape", ["rectangle", "ellipse"])
@pytest.mark.parametrize("profile", ["uniform", "bowl"])
def test_pressure_profile_integrates_to_force(shape, profile):
    """Integral of p over the patch equals fz within 1e-6 relative (adaptive quadrature over
    the whole normalised patch, requested to 1e-8; the dome's kink at r0 is handled by
    the adaptive subdivision)."""
    pm = PatchModel(shape=shape, profile=profile)
    fz, p = 26.16e3, 0.7e6
    if profile == "uniform":
        length, w = pm.dimensions(np.array([fz]), p, np.array([0.22]))
        area = (1.0 if shape == "rectangle" else math.pi / 4) * length[0] * w[0]
        assert pm.pressure(np.array([0.0]), np.array([0.0]), np.array([fz]), p)[0, 0] * area == pytest.approx(fz)
        return
    assert _integrate_patch(pm, fz, p, 0.22) == pytest.approx(fz, rel=1e-6)


@pytest.mark.parametrize("shape", ["rectangle", "ellipse"])
def test_bowl_profile_levels(shape):
    """At 0.7 MPa inflation: centre 2 MPa (exact by construction), plateau within 5 % of 0.7 MPa
    (the plateau is a little lower than 0.7 MPa so that the total force stays fz), zero outside."""
    pm = PatchModel(shape=shape, profile="bowl")
    fz = np.array([26.16e3, 0.0])
    p = pm.pressure(np.array([0.0, 0.8, 0.0, 1.2]), np.array([0.0, 0.3, 0.6, 0.0]), fz, 0.7e6)
    assert p[0, 0] == pytest.approx(2.0e6, rel=1e-12)
    assert p[0, 1] == pytest.approx(0.7e6, rel=0.05)
    assert p[0, 2] == pytest.approx(0.7e6, rel=0.05)
    assert p[0, 3] == 0.0
    np.testing.assert_array_equal(p[1], 0.0)  # no force, no pressure
    # mean 1 of the dimensionless shape on a fine grid (midpoint rule, loose check)
    n = 801
    xi = (np.arange(n) + 0.5) / n * 2 - 1
    X, Y = np.meshgrid(xi, xi)
    mean = bowl_shape(X, Y, shape).sum() * (2.0 / n) ** 2 / (4.0 if shape == "rectangle" else math.pi)
    assert mean == pytest.approx(1.0, rel=1e-3)


def test_pressure_xy_maps_to_normalised():
    """pressure_xy at world points equals pressure() at the normalised coordinates."""
    pm = PatchModel(profile="bowl")
    fz, p, w = np.array([20e3, 30e3]), 0.7e6, np.array([0.22, 0.22])
    xc, yc = np.array([1.0, 5.0]), np.array([0.9, -0.9])
    length, width = pm.dimensions(fz, p, w)
    xi, eta = np.array([0.1, -0.5, 0.95]), np.array([0.0, 0.4, -0.99])
    for i in range(2):
        x = xc[i] + 0.5 * length[i] * xi
        y = yc[i] + 0.5 * width[i] * eta
        pxy = pm.pressure_xy(x, y, xc, yc, fz, p, w)
        np.testing.assert_allclose(pxy[i], pm.pressure(xi, eta, fz, p)[i], rtol=1e-12)
        assert np.all(pxy[1 - i] == 0.0)  # the other patch is far away


# --------------------------------------------------------------------------- ISO 8608
def test_iso8608_class_values():
    """G_d(n0) = 16e-6 * 4^k m^3 (geometric means of ISO 8608 classes A..H)."""
    assert iso8608_gd0("A") == 16e-6
    assert iso8608_gd0("H") == pytest.approx(262144e-6)
    assert iso8608_psd(0.2, "C") == pytest.approx(256e-6 / 4)
    with pytest.raises(ValueError, match="iso_class"):
        RoadProfile("Z")
    with pytest.raises(ValueError, match="n_min"):
        RoadProfile("A", n_min=3.0)


def test_smooth_road_is_zero():
    r = RoadProfile()
    x = np.linspace(0, 100, 11)
    np.testing.assert_array_equal(r.height(x), 0.0)
    np.testing.assert_array_equal(r.slope(x), 0.0)
    assert r.rms() == 0.0


def test_road_reproducible_with_seed():
    """Same parameters -> identical heights (bit for bit); another seed -> another road."""
    x = np.linspace(0.0, 200.0, 1001)
    h1 = RoadProfile("C", seed=7).height(x)
    h2 = RoadProfile("C", seed=7).height(x)
    np.testing.assert_array_equal(h1, h2)
    assert not np.allclose(h1, RoadProfile("C", seed=8).height(x))


def test_class_ordering_exact_factor_two():
    """Each class doubles every line amplitude, so B = 2 A bit for bit and rms(B)/rms(A) = 2 exactly."""
    x = np.linspace(0.0, 500.0, 1001)
    profiles = [RoadProfile(c, seed=3, n_lines=512) for c in ISO8608_CLASSES]
    heights = [r.height(x) for r in profiles]
    for k in range(1, len(profiles)):
        np.testing.assert_array_equal(heights[k], 2.0 * heights[k - 1])
        assert profiles[k].rms() == 2.0 * profiles[k - 1].rms()
    assert np.std(heights[1]) / np.std(heights[0]) == 2.0


def test_rms_matches_psd_integral():
    """Variance = sum G_d(n_k) dn -> integral of G_d over the band, G0 n0^2 (1/n_min - 1/n_max);
    the midpoint rule on n^-2 is within 0.5 % with the default 2048 lines."""
    r = RoadProfile("D")
    var = iso8608_gd0("D") * 0.1**2 * (1 / r.n_min - 1 / r.n_max)
    assert r.rms() ** 2 == pytest.approx(var, rel=5e-3)
    h, _ = r.sample_grid(0.0, 0.1, 20000)
    assert np.std(h) == pytest.approx(r.rms(), rel=0.05)


def test_grid_sampling_and_tabulation_match_direct_sum():
    """sample_grid == height/slope to round-off (1e-12 of the rms); the cubic-Hermite table is
    within 1e-6 of the rms in height (error ~ (2 pi n_max dx)^4/384 of the short waves)."""
    r = RoadProfile("C", seed=5, x_start=-3.0, n_lines=512)
    h, s = r.sample_grid(10.0, 0.05, 3000)
    x = 10.0 + 0.05 * np.arange(3000)
    np.testing.assert_allclose(h, r.height(x), rtol=0, atol=1e-12 * r.rms())
    np.testing.assert_allclose(s, r.slope(x), rtol=0, atol=1e-12 * r.rms() * 2 * np.pi * r.n_max)
    tab = r.tabulated(10.0, 150.0, dx=0.01)
    xq = np.random.default_rng(0).uniform(10.0, 150.0, 2000)
    np.testing.assert_allclose(tab.height(xq), r.height(xq), rtol=0, atol=1e-6 * r.rms())
    np.testing.assert_allclose(tab.slope(xq), r.slope(xq), rtol=0, atol=1e-4 * r.rms() * 2 * np.pi * r.n_max)
    # slope is the derivative of height
    e = 1e-5
    np.testing.assert_allclose((r.height(xq + e) - r.height(xq - e)) / (2 * e), r.slope(xq), rtol=0, atol=1e-7)


def test_welch_psd_matches_class():
    """Welch PSD of a 4 km class-C profile, integrated over octave bands from 0.044 to 2.82
    cycles/m, matches the integral of G_d within 10 %.

    Tolerance: the profile's lines are deterministic, so the band power differs from the target
    only by (i) Hann-window leakage across band edges, about one 2-bin main lobe (0.0024
    cycles/m) against >= 36 bins per band: <= ~5 % on the steep n^-2 spectrum, and (ii) beating of
    neighbouring random-phase lines within a segment, averaged over ~36 bins and 38 segments: ~2 %.
    The lowest octaves (below 0.044 cycles/m) have too few bins for this bound and are left out.
    """
    r = RoadProfile("C", seed=11)
    dx = 0.1
    h, _ = r.sample_grid(0.0, dx, 40000)
    f, P = welch(h, fs=1 / dx, nperseg=8192, noverlap=4096, window="hann", detrend=False)
    edges = 0.011 * 2.0 ** np.arange(2, 9)
    for a, b in zip(edges[:-1], edges[1:]):
        m = (f >= a) & (f < b)
        est = np.trapezoid(P[m], f[m])
        nn = f[m]
        target = np.trapezoid(iso8608_psd(nn, "C"), nn)
        assert est == pytest.approx(target, rel=0.10), (a, b, est / target)
