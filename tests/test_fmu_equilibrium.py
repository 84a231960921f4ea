"""FMU vehicles at rest: settling of stiff, lightly damped FMUs, ``equilibrium = "initial"``, outputs
from the static state, and the one definition of the FMU options (adapter, scenario schema, template).

References: the closed-form static force ``m g`` and deflection ``m g / k`` of a one-mass FMU, the
forward-Euler stability bound ``h < 2 zeta / omega`` (it decides which settling steps must diverge), the
quarter car's series-spring sag (:mod:`test_fmu`).
"""

from __future__ import annotations

import dataclasses
import logging
import math

import numpy as np
import pytest

from fmu_helpers import CAR_A, STIFF, build_test_fmu, quarter_car_source, stiff_euler_source
from scenario_text import coarse_pavement
from vehicle_models.fmu_options import FMU_OPTIONS, OPTION_NAMES
from vehicle_models.fmu_vehicle import ContactMap, FmuError, FmuVehicle, config_keys, fmu_vehicle_from_config

pytestmark = pytest.mark.integration

G = 9.81
K_STIFF = STIFF["m"] * (2 * math.pi * STIFF["f"]) ** 2


@pytest.fixture(scope="module")
def stiff_fmu(tmp_path_factory):
    d = tmp_path_factory.mktemp("stiff")
    return build_test_fmu(stiff_euler_source("StiffEuler", **STIFF), "stiff_euler", d)


@pytest.fixture(scope="module")
def car_fmu(tmp_path_factory):
    d = tmp_path_factory.mktemp("car")
    return build_test_fmu(quarter_car_source("QcMotionEq", "motion", **CAR_A), "qc_motion_eq", d)


def contacts():
    return [ContactMap("tyre", input_z="tyre.z", input_vz="tyre.vz", output_force="tyre.fz")]


def stiff(path, **kw):
    return FmuVehicle(path, causality="motion", contacts=contacts(), outputs={"cg_z": "cg_z"}, **kw)


def test_stiff_fmu_data():
    """The test FMU is what the issue asks for: f > 100 Hz, damping ratio < 5 %, Euler-unstable at 1 ms."""
    w = 2 * math.pi * STIFF["f"]
    assert STIFF["f"] > 100.0 and STIFF["zeta"] < 0.05
    assert 2 * STIFF["zeta"] / w < 1e-3  # the old fixed 1 ms settling step is beyond the stability bound


def test_stiff_fmu_settles_with_default_settings_at_the_run_step(stiff_fmu):
    """Default options, the run's communication step set (as cosim.build does): settles.

    Reference: m g (1e-6 relative, the issue's bound; settle_tol = 1e-9
    leaves far less) and the deflection m g / k of the FMU's own output
    (1e-6 relative). The mapped output ``cg_z`` is reported from the state
    reached (0 at rest, 1e-15 m).
    """
    v = stiff(stiff_fmu)
    try:
        v.set_communication_step(2e-5)
        assert v.settle_steps() == (2e-5, False)
        f = v.static_equilibrium(np.zeros(1))
        assert f[0] == pytest.approx(STIFF["m"] * G, rel=1e-6)
        assert abs(v.outputs()["cg_z"]) < 1e-15
        assert v._io_named.get()[0] == pytest.approx(-STIFF["m"] * G / K_STIFF, rel=1e-6)
    finally:
        v.terminate()


def test_stiff_fmu_settles_adaptively_before_the_run_step_is_known(stiff_fmu, caplog):
    """No run step yet (the path check and far-field pole of cosim.build come first): the default-
    experiment step, at most 1 ms, halved on divergence: 1 ms, 0.5, 0.25, 0.125 ms diverge (beyond
    2 zeta / omega = 0.106 ms), 62.5 us settles. Reference: m g to 1e-6 relative, and the steps logged."""
    v = stiff(stiff_fmu)
    try:
        assert v.settle_steps() == (1e-3, True)
        with caplog.at_level(logging.INFO, logger="vehicle_models.fmu_vehicle"):
            f = v.static_equilibrium(np.zeros(1))
        assert f[0] == pytest.approx(STIFF["m"] * G, rel=1e-6)
        retries = [r.getMessage() for r in caplog.records if "retrying" in r.getMessage()]
        assert len(retries) == 4, retries
        assert any("at step 6.25e-05 s" in r.getMessage() for r in caplog.records if "settled" in r.getMessage())
    finally:
        v.terminate()


def test_divergence_is_reported_with_the_step(stiff_fmu):
    """An explicit settle_step beyond the stability bound: an error naming the step, not a timeout."""
    v = stiff(stiff_fmu, settle_step=1e-3)
    try:
        with pytest.raises(FmuError, match=r"diverged with settle step 0\.001 s \(settle_step given\)"):
            v.static_equilibrium(np.zeros(1))
    finally:
        v.terminate()
    v = stiff(stiff_fmu)
    v.set_communication_step(2e-4)  # a run step the FMU is unstable at: the run would diverge too
    try:
        with pytest.raises(FmuError, match=r"diverged with settle step 0\.0002 s \(the run's communication step\)"):
            v.static_equilibrium(np.zeros(1))
    finally:
        v.terminate()


def test_equilibrium_initial_for_an_fmu_that_starts_at_rest(stiff_fmu):
    """``equilibrium = "initial"``: started at its static deflection the FMU is at rest without settling.

    Reference: k (m g / k) = m g to round-off (1e-12 relative); the FMU clock did not run on.
    """
    z0 = -STIFF["m"] * G / K_STIFF
    v = stiff(stiff_fmu, equilibrium="initial", start_values={"z0": z0})
    try:
        f = v.static_equilibrium(np.zeros(1))
        assert f[0] == pytest.approx(STIFF["m"] * G, rel=1e-12)
        assert v._t_fmu == 0.0
        v.set_surface_motion(np.zeros(1), np.zeros(1))
        v.step(0.0, 2e-5)
        assert v.contact_forces()[0] == pytest.approx(STIFF["m"] * G, rel=1e-12)  # and stays there
    finally:
        v.terminate()


def test_outputs_from_the_last_static_state(car_fmu):
    """outputs_from = "static" (default): changes from the last static equilibrium, as the built-in
    vehicles; "fmu": the FMU's values. Reference: the quarter car's series-spring sag on a surface 1 mm
    down: z_s = -1e-3 - (m_s + m_u) g / k_t - m_s g / k_s (1e-8 relative), and 0 (1e-12 m) from the state."""
    z_s = -1e-3 - (CAR_A["ms"] + CAR_A["mu"]) * G / CAR_A["kt"] - CAR_A["ms"] * G / CAR_A["ks"]
    vals = {}
    for how in ("static", "fmu"):
        v = FmuVehicle(car_fmu, causality="motion", contacts=contacts(), outputs={"cg_z": "cg_z"},
                       outputs_from=how, settle_tol=1e-10)
        try:
            v.static_equilibrium(np.zeros(1))
            v.static_equilibrium(np.full(1, -1e-3))  # the coupled iteration: the last one counts
            vals[how] = v.outputs()["cg_z"]
            state = v.get_state()
            v.set_surface_motion(np.full(1, -1e-3), np.zeros(1))
            v.step(0.0, 1e-3)
            v.set_state(state)
            assert v.outputs()["cg_z"] == vals[how]  # the reference travels with a checkpoint
        finally:
            v.terminate()
    assert abs(vals["static"]) < 1e-12
    assert vals["fmu"] == pytest.approx(z_s, rel=1e-8)


# --------------------------------------------------------------------------- one definition of the options
def test_every_option_is_a_validated_scenario_key_with_its_range(car_fmu, tmp_path):
    """The scenario schema, the adapter and fmu_vehicle_from_config share FMU_OPTIONS: same keys, same
    defaults, and a value out of range is a ScenarioError naming the dotted key before any run."""
    import shutil

    from cosim import config

    fields = {f.name: f for f in dataclasses.fields(config.FmuConfig)}
    for o in FMU_OPTIONS:
        assert o.name in fields and fields[o.name].default == o.default, o.name
        assert o.name in config.__doc__, f"{o.name} missing from the schema docstring"
    assert set(config_keys()) >= set(OPTION_NAMES)
    # ContactMap (adapter) and FmuContactConfig (schema): the same contact keys
    assert {f.name for f in dataclasses.fields(ContactMap)} == {f.name for f in dataclasses.fields(config.FmuContactConfig)}

    fmu = shutil.copy2(car_fmu, tmp_path / "car.fmu")
    data = config.scenario_to_dict(config.load_builtin("demo"))
    data["vehicle"] = {"kind": "fmu", "fmu": {
        "path": "car.fmu", "causality": "motion", "equilibrium": "initial", "settle_time": 2.5, "settle_step": 1e-4,
        "settle_tol": 1e-8, "settle_window": 0.25, "outputs_from": "fmu", "strict": True, "instance_name": "car1",
        "fmu_logging": True, "me_rtol": 1e-6, "step_multiple": 2, "interface": "co-simulation",
        "contacts": [{"name": "tyre", "x_offset": 0.0, "y_offset": 0.0, "input_z": "tyre.z", "output_force": "tyre.fz"}],
    }}
    s = config.scenario_from_dict(data, base_dir=tmp_path)
    from cosim.build import build_vehicle

    v = build_vehicle(s)
    try:
        for name in OPTION_NAMES:
            assert v.keywords[name] == data["vehicle"]["fmu"][name], name
        assert (v.settle_time, v.settle_step, v.instance_name, v.strict) == (2.5, 1e-4, "car1", True)
    finally:
        v.terminate()
    assert str(fmu).endswith("car.fmu")
    bad = {"settle_tol": 1.0, "settle_step": 0.0, "settle_time": -1.0, "equilibrium": "rest", "strict": "yes",
           "settle_window": 0.0, "me_rtol": 0.1, "outputs_from": "raw", "step_multiple": 0, "interface": "me"}
    for key, value in bad.items():
        d = dict(data, vehicle={"kind": "fmu", "fmu": dict(data["vehicle"]["fmu"], **{key: value})})
        with pytest.raises(config.ScenarioError, match=f"vehicle.fmu.{key} = "):
            config.scenario_from_dict(d, base_dir=tmp_path)
        with pytest.raises(ValueError, match=f"FmuVehicle {key} = .* must be"):
            FmuVehicle(car_fmu, causality="motion", contacts=contacts(), **{key: value})
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['settle_dt'\]"):
        fmu_vehicle_from_config({"path": str(car_fmu), "causality": "motion", "settle_dt": 1e-3,
                                 "contacts": [dict(name="tyre", input_z="tyre.z", output_force="tyre.fz")]})


def test_inspect_template_lists_every_option(car_fmu):
    """cosim inspect-fmu's template names every option (commented, with its default and doc line)."""
    from vehicle_models.fmu_inspect import inspect_fmu

    text = inspect_fmu(car_fmu)
    for o in FMU_OPTIONS:
        assert f"# {o.name} = " in text, o.name


STIFF_SCENARIO = """
title = "stiff third-party-like FMU from a scenario file"
""" + coarse_pavement("absorbing") + """[vehicle]
kind = "fmu"
[vehicle.fmu]
path = "stiff.fmu"
causality = "motion"
[vehicle.fmu.outputs]
cg_z = "cg_z"
[[vehicle.fmu.contacts]]
name = "tyre"
x_offset = 0.0
y_offset = 0.0
input_z = "tyre.z"
input_vz = "tyre.vz"
output_force = "tyre.fz"
[run]
speed_kmh = 60.0
duration = 0.002
x_start = 4.5
[output]
sample_every = 5
"""


def test_stiff_fmu_runs_from_a_scenario_file(stiff_fmu, tmp_path):
    """`cosim run` of a scenario file that maps the stiff FMU (no Python code, default options): the
    coupled static start settles it at the run's communication step; the contact force at t = 0 is
    m g to 1e-6 (the static iteration's tolerance) and cg_z is reported from that coupled static
    state (exactly 0 at t = 0)."""
    import shutil
    import subprocess
    import sys

    import xarray as xr

    shutil.copy2(stiff_fmu, tmp_path / "stiff.fmu")
    scn = tmp_path / "stiff.toml"
    scn.write_text(STIFF_SCENARIO)
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "cosim", "run", str(scn), "--out", str(out), "-q"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    with xr.open_dataset(out / "results.nc") as ds:
        f0 = float(ds.contact_force.isel(time=0).values.sum())
        assert f0 == pytest.approx(STIFF["m"] * G, rel=1e-6)
        assert float(ds.cg_z.isel(time=0)) == 0.0
