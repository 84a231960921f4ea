"""Two wheel tracks of the ISO 8608 road (cosim.road), each tyre on its own track, and road_z in the results."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import coherence, welch
from scipy.special import k1

from cosim.road import (TRACK_MODES, RoadProfile, TabulatedRoad, isotropic_coherence, iso8608_psd, track_of,
                        two_track_table)

DX = 0.1
N_POINTS = 40000  # 4 km


def _tracks(mode: str, seed: int = 11, width: float = 1.8, iso_class: str = "C"):
    """Right and left heights [m] of a 4 km road sampled every 0.1 m."""
    left = RoadProfile(iso_class, seed=seed, tracks=mode, track_width=width)
    right = RoadProfile(iso_class, seed=seed, side="right", tracks=mode, track_width=width)
    return right.sample_grid(0.0, DX, N_POINTS)[0], left.sample_grid(0.0, DX, N_POINTS)[0]


def test_isotropic_coherence_closed_form():
    """For waviness 2 the isotropic coherence is rho K_1(rho), rho = 2 pi n B (Kamash & Robson), to 1e-13;
    it is 1 at n = 0, and for w = 4 (nu = 2) it is rho^2 K_2(rho) / 2 (the general formula's other
    closed case: 2^(1-nu) / Gamma(nu) = 1/2)."""
    from scipy.special import kv

    n = np.array([0.0, 0.011, 0.05, 0.1, 0.3, 1.0, 2.83])
    rho = 2 * np.pi * n * 1.8
    expect = np.where(rho > 0, rho * k1(np.where(rho > 0, rho, 1.0)), 1.0)
    np.testing.assert_allclose(isotropic_coherence(n, 1.8), expect, rtol=1e-13, atol=0)
    r = rho[1:]
    np.testing.assert_allclose(isotropic_coherence(n[1:], 1.8, 4.0), 0.5 * r**2 * kv(2, r), rtol=1e-13)
    g = isotropic_coherence(n, 1.8)
    assert g[0] == 1.0 and np.all(np.diff(g) < 0) and g[-1] < 1e-12
    with pytest.raises(ValueError, match="track_width"):
        isotropic_coherence(n, -1.0)
    with pytest.raises(ValueError, match="waviness"):
        isotropic_coherence(n, 1.8, 0.0)


@pytest.mark.parametrize("mode", ["independent", "coherent"])
def test_both_tracks_follow_the_iso_class(mode):
    """Welch PSD of each 4 km class-C track integrated over octaves 0.044-2.82 cycles/m is the class
    integral within 10 % (the bound of test_tyre_road.test_welch_psd_matches_class: both tracks keep the
    deterministic line amplitudes, only the phases differ), and each track's exact variance is the
    single-track one bit for bit."""
    hr, hl = _tracks(mode)
    for h in (hr, hl):
        f, P = welch(h, fs=1 / DX, nperseg=8192, noverlap=4096, window="hann", detrend=False)
        edges = 0.011 * 2.0 ** np.arange(2, 9)
        for a, b in zip(edges[:-1], edges[1:]):
            m = (f >= a) & (f < b)
            target = np.trapezoid(iso8608_psd(f[m], "C"), f[m])
            assert np.trapezoid(P[m], f[m]) == pytest.approx(target, rel=0.10), (mode, a, b)
    left = RoadProfile("C", seed=11)
    right = RoadProfile("C", seed=11, side="right", tracks=mode, track_width=1.8)
    assert right.rms() == left.rms()
    np.testing.assert_array_equal(right.amplitudes, left.amplitudes)


def _coherence(hr, hl):
    """Welch magnitude-squared coherence: 512-point (51.2 m) Hann segments, half overlap (~155 of them)."""
    return coherence(hr, hl, fs=1 / DX, nperseg=512, noverlap=256, window="hann", detrend=False)


BANDS = [(0.03, 0.1), (0.1, 0.3), (0.3, 2.8)]


@pytest.mark.parametrize("seed", [11, 12])
def test_coherence_follows_the_isotropic_model(seed):
    """Magnitude-squared Welch coherence of the two 4 km class-C tracks (B = 1.8 m) averaged over the
    bands 0.03-0.1, 0.1-0.3, 0.3-2.8 cycles/m equals the band mean of gamma(n)^2 within 0.08, and the
    bands span the model's fall (gamma^2 > 0.4 in the first, < 0.01 in the last).

    Tolerance: the estimator's positive bias is its floor for unrelated tracks, measured 0.02-0.05 for
    independent tracks (test below: < 0.06); the finitely many deterministic lines in one 0.0195
    cycles/m bin (~14) leave a quadrature part of about (1 - gamma^2) / 14 <= 0.07 (measured
    deviations 0.03-0.06 for seeds 11, 12). A fall like exp(-rho) instead of rho K_1 misses the
    first band by 0.3. By construction every line's co-spectrum is exactly gamma
    times its auto-spectrum (checked to 1e-12)."""
    hr, hl = _tracks("coherent", seed=seed)
    f, C = _coherence(hr, hl)
    g2 = isotropic_coherence(f, 1.8) ** 2
    model = []
    for a, b in BANDS:
        m = (f >= a) & (f < b)
        model.append(g2[m].mean())
        assert abs(C[m].mean() - g2[m].mean()) < 0.08, (a, b, C[m].mean(), g2[m].mean())
    assert model[0] > 0.4 and model[-1] < 0.01
    left = RoadProfile("C", seed=seed)
    right = RoadProfile("C", seed=seed, side="right", tracks="coherent", track_width=1.8)
    np.testing.assert_allclose(np.cos(right.phases - left.phases), isotropic_coherence(left.frequencies, 1.8),
                               rtol=0, atol=1e-12)


def test_independent_tracks_have_no_coherence():
    """Independent phases: the Welch coherence is the estimator's floor in every band (< 0.06, measured
    0.015-0.045), where the coherent pair has > 0.4 in the long waves."""
    for seed in (11, 12):
        f, C = _coherence(*_tracks("independent", seed=seed))
        for a, b in BANDS:
            m = (f >= a) & (f < b)
            assert C[m].mean() < 0.06, (seed, a, b, C[m].mean())
    f, C = _coherence(*_tracks("coherent"))
    assert C[(f >= 0.03) & (f < 0.1)].mean() > 0.4


def test_same_tracks_are_the_old_single_profile_and_seeds_are_deterministic():
    """tracks = "same": both rows of the table are the single-track table bit for bit (the old road);
    the left track is that profile in every mode; the same seed gives the same tables, another seed
    another road."""
    old = RoadProfile("D", seed=3).tabulated(-5.0, 30.0)
    same = two_track_table("D", 3, "same", 1.8, -5.0, 30.0)
    np.testing.assert_array_equal(same.h, np.stack([old.h, old.h]))
    np.testing.assert_array_equal(same.s, np.stack([old.s, old.s]))
    for mode in ("independent", "coherent"):
        t = two_track_table("D", 3, mode, 1.8, -5.0, 30.0)
        np.testing.assert_array_equal(t.h[1], old.h)
        assert np.abs(t.h[0] - t.h[1]).max() > 1e-3  # the right track differs by mm
        np.testing.assert_array_equal(t.h, two_track_table("D", 3, mode, 1.8, -5.0, 30.0).h)
        assert not np.array_equal(t.h[0], two_track_table("D", 4, mode, 1.8, -5.0, 30.0).h[0])
    from cosim import config

    assert config.TRACK_MODES == TRACK_MODES == ("same", "independent", "coherent")


def test_track_lookup_and_assignment():
    """track_of: left (row 1) for lateral offsets >= 0; TabulatedRoad.lookup reads each point's row
    (equal to the one-track table of that row to the bit), rejects a row that does not exist."""
    np.testing.assert_array_equal(track_of([-1.0, -0.1, 0.0, 0.9]), [0, 0, 1, 1])
    t = two_track_table("E", 5, "independent", 2.0, 0.0, 20.0)
    x = np.linspace(0.3, 19.0, 7)
    tr = np.array([0, 1, 1, 0, 1, 0, 0])
    h, s = t.lookup(x, tr)
    for row in (0, 1):
        one = TabulatedRoad(t.x_min, t.dx, t.h[row], t.s[row])
        np.testing.assert_array_equal(h[tr == row], one.height(x[tr == row]))
        np.testing.assert_array_equal(s[tr == row], one.slope(x[tr == row]))
    with pytest.raises(ValueError, match="track must be in"):
        t.lookup(x, 2)


def test_config_rejects_bad_track_keys():
    """road.tracks and road.track_width are validated with the dotted key named; the default is coherent
    with the vehicle's own track width."""
    from cosim.config import ScenarioError, load_builtin, override

    scn = load_builtin("demo")
    assert scn.road.tracks == "coherent" and scn.road.track_width == 0.0
    with pytest.raises(ScenarioError, match="road.tracks"):
        override(scn, {"road.tracks": "both"})
    with pytest.raises(ScenarioError, match="road.track_width"):
        override(scn, {"road.track_width": -1.0})


MESH = {"length": 9.0, "width": 4.0, "h_fine": 0.2, "h_max": 0.6, "growth": 1.4, "fine_y": [[-1.4, 1.4]]}


def _truck(tracks: str, roughness: str = "D", duration: float = 0.06):
    from cosim.build import build_simulation
    from cosim.config import load_builtin, override

    scn = override(load_builtin("demo"), {"pavement.mesh": MESH, "run.x_start": 6.5, "run.duration": duration,
                                          "static.enabled": False, "probes": [], "output.snapshot_times": [],
                                          "road.roughness": roughness, "road.seed": 3, "road.tracks": tracks})
    return build_simulation(scn)


@pytest.mark.integration
def test_two_tracks_excite_roll_and_road_z_splits_surface_z():
    """The Exudyn truck on a class D road: each tyre reads its own track (left tyres y > 0 row 1); with
    two coherent tracks the body rolls (RMS roll over 0.06 s > 1e-5 rad; measured 9.1e-4 rad, 1.3e-3
    with independent tracks), with tracks = "same" the truck is symmetric and the roll stays near zero
    (< 1e-4 of the two-track RMS; measured 7e-9 rad, the drop from an unbalanced start on a mesh whose
    nodes are symmetric only to round-off). Every step,
    road_z is the track's profile under the tyre (the table lookup, to the bit) and surface_z -
    road_z is the pavement displacement sampled under the patch, to round-off (4 ulp of surface_z)."""
    rolls = {}
    for tracks in ("coherent", "same"):
        sim = _truck(tracks)
        c = sim.coupling
        lateral = np.asarray(sim.vehicle.contact_offsets())[:, 1]
        np.testing.assert_array_equal(c.track, (lateral >= 0).astype(int))
        assert 0 < c.track.sum() < c.track.size
        assert sim.road.n_tracks == 2
        f = np.asarray(sim.vehicle.static_equilibrium(np.zeros(len(sim.vehicle.contact_names))), float)
        c.f_now[:] = f
        c.f_prev[:] = f
        roll = []
        for _ in range(sim.n_steps):
            c.exchange()
            np.testing.assert_array_equal(c.road_z, sim.road.height(c.xy[:, 0], c.track))
            defl = np.zeros(c.n_contacts)
            if c.on_fe.any():
                defl[c.on_fe] = sim.contact.sample(c.weights(), sim.pavement.surface_uz())
            assert np.all(np.abs(c.surface_z - c.road_z - defl) <= 4 * np.spacing(np.abs(c.surface_z)) + 1e-300)
            c.advance()
            roll.append(sim.vehicle.outputs()["roll"])
        rolls[tracks] = float(np.sqrt(np.mean(np.square(roll))))
        assert np.ptp(c.road_z) > 0
    assert rolls["coherent"] > 1e-5, rolls
    assert rolls["same"] < 1e-4 * rolls["coherent"], rolls


@pytest.mark.integration
def test_road_z_in_results(tmp_path):
    """`cosim run` of the coarse truck on a class D road with coherent tracks writes road_z (time x contact,
    m): every sample is the two-track table's height at the recorded contact_x on the track of the
    contact's side (contact_y >= 0: left), to the bit; surface_z - road_z is the pavement's own
    displacement: downward under the loaded tyres, between -2 mm and -10 um (Table 1 pavement under a
    16 t truck deflects ~0.3-0.5 mm)."""
    import subprocess
    import sys

    import xarray as xr
    from scenario_text import coarse_truck

    from cosim.build import build_simulation
    from cosim.config import load_scenario

    scn_file = tmp_path / "rough.toml"
    scn_file.write_text('title = "two tracks"\n' + coarse_truck("absorbing") + """[run]
speed_kmh = 60.0
duration = 0.004
x_start = 7.0
[road]
roughness = "D"
seed = 5
tracks = "coherent"
[output]
sample_every = 5
""")
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "cosim", "-q", "run", str(scn_file), "--out", str(out)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    road = build_simulation(load_scenario(scn_file)).road
    with xr.open_dataset(out / "results.nc", decode_times=False) as ds:
        assert ds.road_z.dims == ("time", "contact") and ds.road_z.attrs["units"] == "m"
        rz, x, y, sz = (ds[v].values for v in ("road_z", "contact_x", "contact_y", "surface_z"))
    assert rz.shape[0] >= 2 and np.ptp(rz) > 1e-4
    np.testing.assert_array_equal(rz, road.height(x, track_of(y)))
    defl = sz - rz
    assert np.all(defl < -1e-5) and np.all(defl > -2e-3), defl
