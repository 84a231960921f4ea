"""One-way (indirect) coupling, ``[coupling] mode = "one_way"``, against the direct coupling.

Tiny cases: EQ1168G1 on the coarse 13 m box of tests/test_sweep.py, its front axle 0.5 m before the
probe line, 0.01-0.03 s of the crossing at 60 km/h, sampled every step. The references:

* physics: on the stiff Table 1 pavement and a smooth road the tyres hardly feel the pavement
  (0.1 mm deflection under 26 kN wheels whose tyres deflect ~25 mm), so the direct run must give the
  rigid-road forces to about the ratio of the two deflections (< 1 %); on a soft pavement (Table 1
  moduli / 20) with a class D road the two must differ by far more than that;
* action = reaction: the one-way pavement load is minus the replayed (recorded) forces, to round-off;
* the rigid-road phase: a vehicle at rest in equilibrium on a smooth rigid road stays at rest.
"""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

from cosim.config import ScenarioError, load_builtin, override

pytestmark = pytest.mark.integration

# the cheap coarse box these tests were measured on (4 m wide: they check consistency, not the half-space)
MESH = {"preset": "demo", "width": 4.0, "x_range": [0.0, 13.0], "h_fine": 0.25, "h_max": 1.0, "h_surface": 0.15,
        "h_max_z": 1.0, "growth": 1.5, "fine_x": [[5.5, 7.5]]}
PROBES = [{"name": "defl", "x": 6.5, "y": -1.095, "quantity": "uz"},
          {"name": "ezz_base", "x": 6.5, "y": -1.095, "z": -0.15, "quantity": "ezz", "layer": "base"}]
#: the paper's Table 1 with every modulus divided by 20 (a soft pavement: 20x the deflection)
SOFT_LAYERS = [
    {"name": "asphalt", "thickness": 0.15, "E": 3.0e9 / 20, "E_static": 1.2e9 / 20, "nu": 0.35, "rho": 2400.0},
    {"name": "base", "thickness": 0.34, "E": 5.0e9 / 20, "E_static": 2.0e9 / 20, "nu": 0.2, "rho": 2200.0},
    {"name": "subbase", "thickness": 0.2, "E": 2.5e9 / 20, "E_static": 1.0e9 / 20, "nu": 0.3, "rho": 2100.0},
    {"name": "subgrade", "thickness": 2.0, "E": 8.0e7 / 20, "nu": 0.4, "rho": 1900.0},
    {"name": "natural_soil", "E": 8.0e7 / 20, "nu": 0.4, "rho": 1900.0},
]


def case(mode: str, duration: float = 0.01, **extra):
    sets = {"pavement.mesh": MESH, "pavement.damping_ratio": 0.0, "run.duration": duration, "run.x_start": 6.0,
            "output.snapshot_times": [], "output.snapshot_planes": [], "output.sample_every": 1, "probes": PROBES,
            "coupling.mode": mode, **extra}
    return override(load_builtin("demo"), sets)


def run_pair(tmp_path, duration, **extra):
    from cosim.jobs import run_scenario

    out = {}
    for mode in ("direct", "one_way"):
        run_scenario(case(mode, duration, **extra), tmp_path / mode, progress=False)
        with xr.open_dataset(tmp_path / mode / "results.nc") as ds:
            out[mode] = ds.load()
    return out["direct"], out["one_way"]


def rel_diff(a, b, name):
    x, y = np.asarray(a[name].values, float), np.asarray(b[name].values, float)
    return float(np.max(np.abs(x - y)) / np.max(np.abs(x)))


@pytest.fixture(scope="module")
def stiff_smooth(tmp_path_factory):
    return run_pair(tmp_path_factory.mktemp("stiff"), 0.01)


@pytest.fixture(scope="module")
def soft_rough(tmp_path_factory):
    return run_pair(tmp_path_factory.mktemp("soft"), 0.03, **{
        "pavement.layers_preset": None, "pavement.layers": SOFT_LAYERS, "road.roughness": "D", "road.seed": 1})


def test_config_key_and_its_errors():
    """``coupling.mode`` defaults to direct, round-trips, and a bad value or key is named with the choices."""
    from cosim.config import dump_toml, scenario_from_dict
    import tomllib

    s = case("one_way")
    assert load_builtin("demo").coupling.mode == "direct" and s.coupling.mode == "one_way"
    assert scenario_from_dict(tomllib.loads(dump_toml(s))) == s
    with pytest.raises(ScenarioError) as ei:
        case("oneway")
    assert ei.value.errors == ["coupling.mode = 'oneway': must be one of ['direct', 'one_way'] (did you mean 'one_way'?)"]
    with pytest.raises(ScenarioError) as ei:
        override(load_builtin("demo"), {"coupling.mod": "one_way"})
    assert len(ei.value.errors) == 1 and "coupling.mod: unknown key" in ei.value.errors[0]


def test_stiff_smooth_one_way_matches_direct(stiff_smooth):
    """Stiff pavement, smooth road: the coupling effect is small and the one-way run reproduces the direct one.

    Measured (125 steps of 8e-5 s): contact forces 0.098 %, deflection 0.010 %, base-top vertical strain
    0.031 % of their peaks; cg_z 4.9e-8 m (direct) vs 0 (one-way). Tolerances: 3x the measured
    differences, still 10x below the soft-pavement effect of the next test; the cg_z bound 1e-6 m is
    1/100 of the 0.1 mm pavement deflection that would be its whole size if the vehicle followed the basin.
    """
    d, o = stiff_smooth
    assert d.sizes["time"] == o.sizes["time"] > 100
    assert np.array_equal(d["contact_x"].values, o["contact_x"].values)
    assert rel_diff(d, o, "contact_force") < 3e-3
    assert rel_diff(d, o, "probe_defl") < 3e-4
    assert rel_diff(d, o, "probe_ezz_base") < 1e-3
    assert np.max(np.abs(d["cg_z"].values - o["cg_z"].values)) < 1e-6


def test_one_way_vehicle_outputs_are_the_rigid_road_run(stiff_smooth):
    """The one-way run's vehicle outputs are those of the vehicle on the rigid road: at rest in its static
    equilibrium on a smooth rigid road nothing moves (cg_z, cg_az zero to round-off of the equilibrium,
    1e-12 m and 1e-9 m/s^2), and the contact forces stay the static ones to 1e-9 relative; the direct run
    does move (its tyres feel the moving basin)."""
    d, o = stiff_smooth
    assert np.max(np.abs(o["cg_z"].values)) < 1e-12 and np.max(np.abs(o["cg_az"].values)) < 1e-9
    f = o["contact_force"].values
    assert np.max(np.abs(f - f[0])) < 1e-9 * np.max(f)
    assert np.ptp(d["cg_z"].values) > 1e-9


def test_action_equals_reaction_every_step(stiff_smooth, soft_rough):
    """The pavement load of a one-way run is minus the replayed forces at every step (all tyres on the
    mesh): round-off of summing ~3e5 N over the patch nodes, 1e-9 relative."""
    for _, o in (stiff_smooth, soft_rough):
        load = o["pavement_load"].values
        total = o["contact_force"].values.sum(axis=-1)
        # every patch (half-length < 0.2 m) inside the finite-element pavement, which starts at x = 0
        assert np.all(o["contact_x"].values > 0.3)
        assert np.max(np.abs(load + total)) < 1e-9 * np.max(total)


def test_replayed_forces_are_the_recorded_rigid_road_forces(tmp_path):
    """The forces on the pavement are the phase-1 record, step by step (the replay is exact), and the
    phase-1 record is the vehicle on a rigid road: it does not depend on the pavement's stiffness."""
    from cosim.build import build_simulation

    sims = [build_simulation(case("one_way", 0.01, **extra)) for extra in (
        {}, {"pavement.layers_preset": None, "pavement.layers": SOFT_LAYERS})]
    for sim in sims:
        rec = sim.vehicle.record
        assert rec.forces.shape == (sim.n_steps + 1, len(sim.vehicle.contact_names))
        sim.coupling.f_now[:] = sim.vehicle.static_equilibrium(np.zeros(rec.forces.shape[1]))
        for n in range(sim.n_steps + 1):
            sim.coupling.exchange()
            assert np.array_equal(sim.coupling.f_now, rec.forces[n])
            if n < sim.n_steps:
                sim.coupling.advance()
    # a smooth rigid road: the static forces throughout, for either pavement (equal to the static solution)
    a, b = (s.vehicle.record.forces for s in sims)
    np.testing.assert_allclose(a[-1], a[0], rtol=1e-12)
    np.testing.assert_allclose(b[0], a[0], rtol=1e-12)


def test_soft_rough_the_coupling_effect_is_measurable(soft_rough):
    """Soft pavement (moduli / 20, 2.4 mm deflection) on a class D road: the two methods differ.

    Measured over 0.03 s: contact forces 2.8 %, deflection 2.9 %, base-top strain 1.3 %, cg_z 9 %,
    cg_az 12 % of their peaks. Asserted: each at least 1/3 of that, i.e. 3-100x the stiff-smooth bounds.
    """
    d, o = soft_rough
    assert rel_diff(d, o, "contact_force") > 1e-2
    assert rel_diff(d, o, "probe_defl") > 1e-2
    assert rel_diff(d, o, "probe_ezz_base") > 4e-3
    assert rel_diff(d, o, "cg_z") > 3e-2
    assert rel_diff(d, o, "cg_az") > 4e-2


def test_one_way_resume_equals_uninterrupted(tmp_path, stiff_smooth):
    """A one-way run stopped and resumed from its checkpoint gives the uninterrupted results bit for bit
    (the replay's step index is part of the checkpoint; phase 1 is rerun deterministically)."""
    from cosim.jobs import resume_run, run_scenario

    scn = case("one_way", 0.01, **{"checkpoint.every": 40})
    run_scenario(scn, tmp_path / "r", progress=False, stop_after_steps=60)
    resume_run(tmp_path / "r", progress=False)
    _, o = stiff_smooth
    with xr.open_dataset(tmp_path / "r" / "results.nc") as r:
        for v in ("contact_force", "cg_z", "probe_defl", "probe_ezz_base", "pavement_load"):
            assert np.array_equal(r[v].values, o[v].values), v


def test_coupling_mode_as_a_study_axis(tmp_path):
    """``coupling.mode = ["direct", "one_way"]`` is a study axis: two validated cases, and run through
    :func:`cosim.sweep.run_study` a summary with the ``mode`` dimension in which the one-way vehicle
    (rigid smooth road) has no mass-centre motion and the direct one has."""
    from cosim.outdir import SCHEDULER_FILES
    from cosim.study import study_from_dict
    from cosim.sweep import RUNNING, run_study

    assert RUNNING in SCHEDULER_FILES  # a case folder holding only the sweep's marker counts as empty

    sets = {"pavement.mesh": MESH, "pavement.damping_ratio": 0.0, "run.duration": 0.004, "run.x_start": 6.0,
            "output.snapshot_times": [], "output.snapshot_planes": [], "output.sample_every": 1, "probes": PROBES}
    st = study_from_dict({"base": "builtin:demo", "set": sets, "axes": {"coupling.mode": ["direct", "one_way"]}})
    assert [c.case_id for c in st.cases] == ["mode-direct", "mode-one_way"]
    assert [c.scenario.coupling.mode for c in st.cases] == ["direct", "one_way"]
    ds = run_study(st, tmp_path, workers=1, threads=1, progress=False, dashboard_address=None)
    assert dict(ds.sizes) == {"mode": 2} and list(ds["mode"].values) == ["direct", "one_way"]
    # measured: one-way 0 m exactly, direct 7.2e-11 m (its tyres follow the basin over 0.004 s)
    cg = ds["cg_z_range"].values
    assert cg[1] < 1e-13 and cg[0] > 1e-11
    assert np.all(np.isfinite(ds["peak_ezz_base"].values))
