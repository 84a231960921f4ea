"""FMUs from other tools as vehicles, from a scenario file alone (tests/data/third_party/README.md).

``Mass_Damper.fmu`` (OpenModelica 1.19.3: the FMU of issue 13, with its cosmetic validation problem)
mapped with causality "force": the coupling's tyre spring ``k_t``, damper ``c_t`` act on the FMU's
mass ``m`` = 1 kg, which hangs on the FMU's spring ``c`` = 1e4 N/m and damper ``d`` = 10 N s/m, rest at
``y = -0.5 + f / c``. With ``z_offset = 0.49`` the undeformed tyre reaches 1 cm below the surface
``s``, so at rest (series springs)::

    F = k_t (s + 0.01 - F / c)   =>   F = k_t c (s + 0.01) / (c + k_t)          (50 N for s = 0)

and about that state the mass vibrates with ``omega_0^2 = (c + k_t) / m``, decay rate
``delta = (d + c_t) / (2 m)`` and damped frequency ``sqrt(omega_0^2 - delta^2) / (2 pi)``.
``add.fmu`` (OpenModelica 1.20.0, ``y = k1 u1 + k2 u2``) mapped with causality "motion" is a
massless linear tyre with a preload: ``F = u2 - 1e6 s`` for ``k1 = -1e6``.
"""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from scenario_text import coarse_pavement
from vehicle_models.tyre_law import tyre_force

pytestmark = pytest.mark.integration

DATA = Path(__file__).parent / "data" / "third_party"
KT, CT, C, D, M = 1.0e4, 20.0, 1.0e4, 10.0, 1.0

SCENARIO = """
title = "OpenModelica mass-damper FMU as a vehicle (no Python code)"
""" + coarse_pavement("absorbing") + """[vehicle]
kind = "fmu"
[vehicle.fmu]
path = "Mass_Damper.fmu"
causality = "force"
{extra}
[vehicle.fmu.outputs]
cg_z = "y"
[[vehicle.fmu.contacts]]
name = "tyre"
x_offset = 0.0
y_offset = 0.0
input_force = "f"
output_z = "y"
z_offset = 0.49
stiffness = 1.0e4
damping = 20.0
[run]
speed_kmh = 36.0
duration = 0.002
x_start = 4.5
[output]
sample_every = 5
"""


def f_rest(s: float) -> float:
    """The analytic contact force at rest on a surface at height ``s`` [N]."""
    return KT * C * (s + 0.01) / (C + KT)


def scenario(tmp_path, extra=""):
    shutil.copy2(DATA / "Mass_Damper.fmu", tmp_path / "Mass_Damper.fmu")
    p = tmp_path / "mass_damper.toml"
    p.write_text(SCENARIO.format(extra=extra))
    return p


def test_openmodelica_fmu_with_a_cosmetic_validation_problem_runs_from_a_scenario_file(tmp_path):
    """`cosim run` of the scenario: accepted with one validation warning (listed once), the coupled
    static start settles the FMU (its own solver is forward Euler, unstable at the old fixed 1 ms
    settling step), and the contact force at t = 0 is the series-spring equilibrium on the surface
    height the coupling found, to 1e-6 relative (settle_tol 1e-9, the static iteration's 1e-6)."""
    import xarray as xr

    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "cosim", "run", str(scenario(tmp_path)), "--out", str(out)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stderr.count("FMPy's validation reports 1 problem(s)") == 1, r.stderr[-3000:]
    assert "der(der(mass.flange_b.s))" in r.stderr and "validate=False" not in r.stderr
    with xr.open_dataset(out / "results.nc") as ds:
        s0 = float(ds.surface_z.isel(time=0).values[0])
        f0 = float(ds.contact_force.isel(time=0).values[0])
        cg0 = float(ds.cg_z.isel(time=0))
    assert -1e-4 < s0 < 0.0  # the pavement under 50 N: deflected, a little
    assert f0 == pytest.approx(f_rest(s0), rel=1e-6)
    assert cg0 == 0.0  # reported from the coupled static state


def ar2_frequency(y: np.ndarray, h: float) -> tuple[float, float]:
    """Damped frequency [Hz] and decay rate [1/s] of a sampled 1-DOF response (exact AR(2) recurrence)."""
    X = np.column_stack([y[1:-1], y[:-2], np.ones(len(y) - 2)])
    coef, *_ = np.linalg.lstsq(X, y[2:], rcond=None)
    lam = np.roots([1.0, -coef[0], -coef[1]]).astype(complex)
    s = np.log(lam) / h
    s = s[s.imag > 0][0]
    return abs(s.imag) / (2 * math.pi), -s.real


def free_vibration(tmp_path, interface: str, dt: float = 5e-5, n: int = 3000):
    """The scenario's vehicle (its [vehicle.fmu] table, nothing else) on a rigid surface that drops
    1 mm at t = 0 from the static state: the free response about the new rest state."""
    from cosim.build import build_vehicle
    from cosim.config import load_scenario

    extra = f'interface = "{interface}"\noutputs_from = "fmu"'
    if interface == "model-exchange":
        extra += "\nsettle_step = 1e-3"  # CVODE has no step limit: settle in 1 ms steps, 20x fewer
    v = build_vehicle(load_scenario(scenario(tmp_path, extra)))
    try:
        v.set_communication_step(dt)  # as cosim.build does for a run
        f0 = float(v.static_equilibrium(np.zeros(1))[0])
        zs = np.full(1, -1e-3)
        y = np.empty(n)
        for k in range(n):
            z, vz = v.contact_motion()
            v.set_contact_forces(tyre_force(zs - z, -vz, KT, CT))
            v.step(k * dt, dt)
            y[k] = v.outputs()["cg_z"]
        return f0, y, v
    finally:
        v.terminate()


def test_openmodelica_fmu_free_vibration_and_model_exchange(tmp_path):
    """Free vibration of the scenario's FMU vehicle: the damped frequency matches the analytic one
    within 0.5 % (the issue's bound), through its co-simulation interface and through its
    model-exchange interface (CVODE) alike; the static force is the analytic 50 N to 1e-6 (both).

    Measured at dt = 5e-5 s (printed with -s): +0.059 % through model exchange (the held-force
    exchange), +0.12 % through co-simulation (OpenModelica's forward-Euler solver adds as much again
    and lowers the decay rate by about dt omega_0^2 / 2 = 0.5 1/s); analytic 22.381 Hz.
    """
    fd = math.sqrt((C + KT) / M - ((D + CT) / (2 * M)) ** 2) / (2 * math.pi)
    dt = 5e-5
    res = {}
    for interface in ("co-simulation", "model-exchange"):
        (tmp_path / interface).mkdir()
        f0, y, v = free_vibration(tmp_path / interface, interface, dt)
        assert v.model_exchange == (interface == "model-exchange")
        assert f0 == pytest.approx(f_rest(0.0), rel=1e-6)
        res[interface] = ar2_frequency(y, dt)
    print(f"\nanalytic {fd:.5f} Hz; " + "; ".join(f"{k}: {f:.5f} Hz ({f / fd - 1:+.2e}), decay {dk:.3f} 1/s"
                                                   for k, (f, dk) in res.items()))
    for f, _ in res.values():
        assert abs(f / fd - 1.0) < 5e-3
    # the model-exchange run has no Euler anti-damping: its decay rate is the analytic one within 2 %
    assert res["model-exchange"][1] == pytest.approx((D + CT) / (2 * M), rel=2e-2)


def test_openmodelica_feedthrough_fmu_as_a_motion_vehicle():
    """add.fmu (y = k1 u1 + k2 u2) mapped as a "motion" vehicle with start values: a massless linear
    tyre with preload. Reference: F = u2 - 1e6 s exactly (1e-12 relative) on two surface heights, and
    the same FMU through model exchange."""
    from vehicle_models.fmu_vehicle import fmu_vehicle_from_config

    for interface in ("co-simulation", "model-exchange"):
        v = fmu_vehicle_from_config({
            "path": str(DATA / "add.fmu"), "causality": "motion", "interface": interface,
            "start_values": {"u2": 2.0e4, "add.k1": -1.0e6},
            "contacts": [{"name": "tyre", "input_z": "u1", "output_force": "y"}],
        })
        try:
            for s in (0.0, -1.0e-4):
                f = v.static_equilibrium(np.full(1, s))
                assert f[0] == pytest.approx(2.0e4 - 1.0e6 * s, rel=1e-12)
            assert v.validation_problems == ()
        finally:
            v.terminate()
