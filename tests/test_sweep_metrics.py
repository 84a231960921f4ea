"""Per-case metrics of a study: the ISO 2631-1 W_k weighting against the standard's table, RMS of
weighted sines, axle-pass overlap and dynamic load coefficient on signals with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import sosfreqz

from cosim.iso2631 import crest_factor, weighted_rms, wk_filter, wk_gain, wk_sos
from cosim.study_metrics import axle_crossing_times, case_metrics, dynamic_load_coefficient, pass_overlap

# ISO 2631-1:1997 Table 3, weighting W_k (vertical, seated/standing/recumbent), factor x 1000,
# at the nominal one-third-octave mid-frequencies [Hz]
WK_TABLE = {
    0.1: 31.2, 0.125: 48.6, 0.16: 79.0, 0.2: 121, 0.25: 182, 0.315: 263, 0.4: 352, 0.5: 418, 0.63: 459,
    0.8: 477, 1.0: 482, 1.25: 484, 1.6: 494, 2.0: 531, 2.5: 631, 3.15: 804, 4.0: 967, 5.0: 1039, 6.3: 1054,
    8.0: 1036, 10.0: 988, 12.5: 902, 16.0: 768, 20.0: 636, 25.0: 513, 31.5: 405, 40.0: 314, 50.0: 246,
    63.0: 186, 80.0: 132, 100.0: 88.7, 125.0: 54.0, 160.0: 28.5, 200.0: 15.2, 250.0: 7.90, 315.0: 3.98, 400.0: 1.95,
}


def _printed_tolerance(v: float) -> float:
    """Half a unit in the last printed digit of a 3-significant-digit table entry, plus 0.3 % for the
    table being computed at exact band frequencies while we evaluate at the nominal ones."""
    digits = 3 - int(math.floor(math.log10(abs(v)))) - 1
    return 0.5 * 10.0 ** (-digits) + 3e-3 * v


def test_wk_gain_reproduces_the_iso_table():
    f = np.array(list(WK_TABLE))
    ref = np.array(list(WK_TABLE.values()))
    got = 1000.0 * wk_gain(f)
    for fi, g, r in zip(f, got, ref):
        assert abs(g - r) <= _printed_tolerance(r), (fi, g, r)


@pytest.mark.parametrize("fs, rtol_hi", [(10000.0, 5e-4), (2000.0, 1e-2)])
def test_digital_filter_matches_the_analogue_weighting(fs, rtol_hi):
    """The bilinear sections (pre-warped) against |H(j w)| from 0.1 Hz to 100 Hz; the bound is the
    bilinear warping ~(pi f / fs)^2 / 3 at 100 Hz (3.3e-4 at 10 kHz, 8e-3 at 2 kHz)."""
    f = np.array([k for k in WK_TABLE if k <= 100.0])
    _, h = sosfreqz(wk_sos(fs), worN=f, fs=fs)
    rel = np.abs(np.abs(h) / wk_gain(f) - 1.0)
    assert rel.max() < rtol_hi, rel
    assert rel[f <= 10.0].max() < 1e-4  # low frequencies: exact to 1e-4


@pytest.mark.parametrize("f0", [1.0, 4.0, 8.0, 31.5])
def test_weighted_rms_of_a_sine(f0):
    """A unit sine after the start transient: a_w = W_k(f0) / sqrt(2) (1e-3: the transient of the
    0.4 Hz high-pass decays over the first 20 s, the last 20 s are measured)."""
    fs = 2000.0
    t = np.arange(0.0, 40.0, 1.0 / fs)
    aw = wk_filter(np.sin(2 * np.pi * f0 * t), fs)
    tail = aw[t >= 20.0]
    rms = float(np.sqrt(np.mean(tail ** 2)))
    assert abs(rms - float(wk_gain(f0)) / math.sqrt(2.0)) < 1e-3 * float(wk_gain(f0))
    assert abs(crest_factor(tail) - math.sqrt(2.0)) < 2e-3  # a sine's crest factor
    assert weighted_rms(np.zeros(100), fs) == 0.0


def test_wk_filter_refuses_a_coarse_sample_rate():
    with pytest.raises(ValueError, match="fs: .*above 200 Hz"):
        wk_sos(150.0)


def test_pass_overlap_of_two_triangular_pulses():
    """Two triangular pulses of half-width 0.8 s peaking (value 1) at t = 1 and 2 s: between them the
    sum is 2 - 1/0.8 = 0.75 on [1.2, 1.8] and falls to it elsewhere, so the overlap is 0.75 exactly
    (to round-off)."""
    t = np.linspace(0.0, 3.0, 3001)
    tri = lambda c: np.maximum(0.0, 1.0 - np.abs(t - c) / 0.8)  # noqa: E731
    assert abs(pass_overlap(t, tri(1.0) + tri(2.0), 1.0, 2.0) - 0.75) < 1e-12
    assert abs(pass_overlap(t, 2 * tri(1.0) + 2 * tri(2.0), 1.0, 2.0) - 0.75) < 1e-12  # scale-free
    assert math.isnan(pass_overlap(t, tri(1.0), 1.0, math.nan))


def test_axle_crossing_times_group_tyres_into_axles():
    """Six tyres on two axles (x0 = 6 and 0.4 m) moving at 10 m/s: the probe at x = 6.5 is crossed
    by the front axle at 0.05 s and by the rear axle at 0.61 s; a probe no axle reaches gives NaN."""
    t = np.linspace(0.0, 1.0, 101)
    x0 = np.array([6.0, 6.0, 0.4, 0.4, 0.4, 0.4])
    cx = x0[None, :] + 10.0 * t[:, None]
    tf, tr = axle_crossing_times(t, cx, 6.5)
    assert abs(tf - 0.05) < 1e-12 and abs(tr - 0.61) < 1e-12
    assert all(math.isnan(v) for v in axle_crossing_times(t, cx, 100.0))


def test_dynamic_load_coefficient():
    """F = F0 (1 + a sin): std/mean = a / sqrt(2) over whole periods."""
    t = np.linspace(0.0, 1.0, 10000, endpoint=False)
    assert abs(dynamic_load_coefficient(26e3 * (1 + 0.1 * np.sin(2 * np.pi * 5 * t))) - 0.1 / math.sqrt(2)) < 1e-12
    assert math.isnan(dynamic_load_coefficient(np.zeros(4)))


def test_case_metrics_on_a_synthetic_results_dataset():
    """A results-like dataset with a two-axle pass over a deflection probe, a strain probe, body motion
    and tyre forces: each metric equals its definition computed by hand."""
    import xarray as xr

    fs = 2000.0
    t = np.arange(0.0, 1.0, 1.0 / fs)
    x0 = np.array([6.0, 6.0, 0.4, 0.4])
    cx = x0[None, :] + 10.0 * t[:, None]
    tf, tr = 0.05, 0.61
    s = 0.05
    defl = 1e-4 * (np.exp(-((t - tf) ** 2) / (2 * s * s)) + 2 * np.exp(-((t - tr) ** 2) / (2 * s * s)))
    exx = 50e-6 * np.sin(2 * np.pi * 3 * t) - 80e-6 * np.exp(-((t - tr) ** 2) / (2 * s * s))
    ezz = -60e-6 * np.exp(-((t - tr) ** 2) / (2 * s * s)) + 10e-6 * np.sin(2 * np.pi * 2 * t)
    sxz = 1e4 * np.sin(2 * np.pi * t) - 3e4 * np.exp(-((t - tf) ** 2) / (2 * s * s))
    az = 0.2 * np.sin(2 * np.pi * 4 * t)
    forces = np.stack([26e3 * (1 + 0.05 * np.sin(2 * np.pi * (j + 1) * t)) for j in range(4)], axis=1)
    ds = xr.Dataset(
        {"probe_d": ("time", -defl, {"quantity": "uz", "x": 6.5}), "probe_e": ("time", exx, {"quantity": "exx", "x": 6.5}),
         "probe_z": ("time", ezz, {"quantity": "ezz"}), "probe_s": ("time", sxz, {"quantity": "sxz"}),
         "cg_z": ("time", 1e-3 * np.cos(t)), "cg_az": ("time", az), "contact_force": (("time", "contact"), forces),
         "contact_x": (("time", "contact"), cx),
         "energy_balance_error_rel": ("energy_time", np.array([1e-12, -3e-12, np.nan]))},
        coords={"time": t, "contact": ["fl", "fr", "rl", "rr"], "energy_time": [0.0, 0.5, 1.0]})
    m = case_metrics(ds)
    assert m["deflection_d"] == defl.max()
    assert m["overlap_d"] == pass_overlap(t, defl, tf, tr) and 0 < m["overlap_d"] < 0.5
    assert m["peak_e"] == exx.max() and m["peak_e"] > 0  # horizontal strain: its largest tension
    assert m["peak_z"] == ezz.min() and m["peak_z"] < 0  # vertical strain: its largest compression
    assert m["peak_s"] == sxz[np.argmax(np.abs(sxz))] and m["peak_s"] < 0  # others: the signed extreme
    assert m["cg_z_range"] == np.ptp(1e-3 * np.cos(t))
    assert m["cg_az_rms"] == float(np.sqrt(np.mean(az * az)))
    aw = wk_filter(az, 1.0 / float(np.median(np.diff(t))))  # the sample rate as case_metrics estimates it
    assert m["cg_az_wk_rms"] == float(np.sqrt(np.mean(aw * aw))) and m["cg_az_wk_crest"] == crest_factor(aw)
    assert [m[f"dlc_{c}"] for c in ("fl", "fr", "rl", "rr")] == [dynamic_load_coefficient(forces[:, j]) for j in range(4)]
    assert m["energy_balance_error"] == 3e-12
