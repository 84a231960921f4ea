"""The examples run and give physically sound results (quick mode: tiny mesh, seconds)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

pytestmark = pytest.mark.integration


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """Quick speed sweep (10 and 90 km/h, absorbing boundary) and a fixed-boundary 10 km/h run, one static cache."""
    from examples import speed_sweep

    out = tmp_path_factory.mktemp("sweep")
    cache = speed_sweep.StaticCache()
    absorbing = speed_sweep.run(quick=True, out_dir=out, threads=1, static_cache=cache)
    fixed = speed_sweep.run((10.0,), out_dir=out, quick=True, threads=1, boundary="fixed", static_cache=cache)
    return absorbing, fixed


def test_sweep_outputs(sweep):
    absorbing, _ = sweep
    assert absorbing["speeds_kmh"] == [10.0, 90.0]
    for r in absorbing["runs"]:
        for q in ("deflection", "ezz_base_top", "ezz_surface"):
            m = r["metrics"][q]
            assert m["front_peak"] > 0 and m["rear_peak"] > 0
        # the rear axle (2/3 of the truck) deflects the probe more than the front axle
        assert r["metrics"]["deflection"]["rear_peak"] > 1.5 * r["metrics"]["deflection"]["front_peak"]


def test_slow_fixed_boundary_run_is_the_static_solution(sweep):
    """Reference: the static solve with the same (dynamic) moduli, mesh and Table 2 supports.

    At 10 km/h (Mach 0.024 against the subgrade's Rayleigh wave, ~115 m/s) the
    run with the same fixed supports is quasi-static. Tolerance 1 %: inertia
    and the undamped ringing of the start add < 0.2 % here (measured 0.07 %
    rear, 0.2 % front on the deflection peaks, < 0.3 % on the strain peaks).
    """
    _, fixed = sweep
    st = fixed["static"]
    m = fixed["runs"][0]["metrics"]
    for q in ("deflection", "ezz_base_top", "ezz_surface"):
        assert m[q]["rear_peak"] == pytest.approx(st["rear"][q], rel=0.01), q
        assert m[q]["front_peak"] == pytest.approx(st["front"][q], rel=0.01), q


def test_slow_absorbing_run_peaks_near_static(sweep):
    """Reference: the same static solves (fixed Table 2 supports).

    The absorbing boundary (dashpots + springs GA/R anchored at the static
    start) is softer than the supports of the static solve, so even a slow run
    differs. Tolerance 10 % on the peak deflections (measured +0.5 % rear,
    +2 % front); the strain peaks under the rear axle differ more (measured
    -3.5 % base top, -5.5 % surface; tolerance 10 %).
    """
    absorbing, _ = sweep
    st = absorbing["static"]
    m = absorbing["runs"][0]["metrics"]
    assert m["deflection"]["rear_peak"] == pytest.approx(st["rear"]["deflection"], rel=0.10)
    assert m["deflection"]["front_peak"] == pytest.approx(st["front"]["deflection"], rel=0.10)
    assert m["ezz_base_top"]["rear_peak"] == pytest.approx(st["rear"]["ezz_base_top"], rel=0.10)


def test_low_mach_dynamic_amplification_is_small(sweep):
    """Reference: a load moving on an elastic half-space at Mach M (against the
    Rayleigh wave) deflects it by about 1/sqrt(1 - M^2) of the static value
    (1.024 at 90 km/h, M = 0.22 for the subgrade). Tolerance 5 % of the static
    peak (measured +1.7 % rear deflection at 90 km/h with the absorbing boundary).
    """
    absorbing, _ = sweep
    st = absorbing["static"]
    fast = absorbing["runs"][-1]["metrics"]
    assert fast["deflection"]["rear_peak"] == pytest.approx(st["rear"]["deflection"], rel=0.05)


def test_strain_overlaps_less_than_deflection(sweep):
    """Paper section 5.2: the vertical strain shows no overlap, the deflection does.

    Reference: between the axles the deflection basin (set by the soft
    subgrade) stays positive while the vertical strain at the top of the base
    and at the surface, local to each tyre, returns through zero (it even
    turns tensile beside the tyre). Strict inequality at every speed and for
    the static solution; no tolerance needed (measured deflection overlap
    0.21-0.23 absorbing, 0.08 fixed; strain overlap -0.15 / -0.11 base top,
    -0.50 / -0.42 surface).
    """
    absorbing, fixed = sweep
    for res in (absorbing, fixed):
        for r in res["runs"]:
            m = r["metrics"]
            assert m["ezz_base_top"]["overlap"] < m["deflection"]["overlap"]
            assert m["ezz_surface"]["overlap"] < m["deflection"]["overlap"]
            assert m["deflection"]["overlap"] > 0
    so = absorbing["static_overlap"]
    assert so["ezz_base_top"] < so["deflection"] and so["ezz_surface"] < so["deflection"]


def test_viscoelastic_asphalt_stiffens_with_speed(sweep, tmp_path):
    """Viscoelastic asphalt (``table1_viscoelastic``): a faster truck loads it for a shorter time, so it
    responds with a higher modulus ``E(t)``.

    Reference: the elastic sweep of the same mesh. From 10 to 90 km/h the
    surface vertical strain under the rear tyre falls by more than 15 % with
    the viscoelastic asphalt (measured -24 %; the relaxation modulus at the
    tyre's loading times, ~0.1 s and ~0.01 s, differs by ~30 %), while the
    elastic one changes by less than 5 % (measured -0.2 %; inertia only, Mach <= 0.22). The
    deflection falls too, less (measured -2.9 %, elastic +1.2 %: the asphalt carries a small part of it):
    its 90/10 ratio is below the elastic one.
    """
    from examples import speed_sweep

    absorbing, _ = sweep
    ve = speed_sweep.run(quick=True, out_dir=tmp_path, threads=1, static=False, layers="table1_viscoelastic")
    el = [r["metrics"] for r in absorbing["runs"]]
    vm = [r["metrics"] for r in ve["runs"]]
    strain_ve = vm[1]["ezz_surface"]["rear_peak"] / vm[0]["ezz_surface"]["rear_peak"]
    strain_el = el[1]["ezz_surface"]["rear_peak"] / el[0]["ezz_surface"]["rear_peak"]
    assert strain_ve < 0.85, strain_ve
    assert abs(strain_el - 1.0) < 0.05, strain_el
    defl_ve = vm[1]["deflection"]["rear_peak"] / vm[0]["deflection"]["rear_peak"]
    defl_el = el[1]["deflection"]["rear_peak"] / el[0]["deflection"]["rear_peak"]
    assert defl_ve < defl_el
