"""Model-exchange-only FMUs as vehicles: CVODE between communication points (vehicle_models.fmu_me).

Reference: the co-simulation build of the same quarter-car equations (PythonFMU, RK4 in 0.25 ms
sub-steps: its own error is ~(omega h)^4 ~ 1e-7 of the wheel-hop motion, below what is asserted) and
the closed-form static force (m_s + m_u) g.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fmu_helpers import CAR_A, build_test_fmu, quarter_car_me_source, quarter_car_source
from vehicle_models.fmu_vehicle import ContactMap, FmuVehicle

pytestmark = pytest.mark.integration
pytest.importorskip("pythonfmu3")

G = 9.81
A, F_ROAD = 5e-3, 3.0  # road amplitude [m] and frequency [Hz]


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    d = tmp_path_factory.mktemp("me")
    me = build_test_fmu(quarter_car_me_source("QcMeOnly"), "qc_me_only", d, fmi=3)
    cs = build_test_fmu(quarter_car_source("QcCsForMe", "motion", **CAR_A), "qc_cs_for_me", d)
    return me, cs


def static_start() -> dict[str, float]:
    """The closed-form rest state (series springs) as start values: the FMUs start at rest."""
    m = CAR_A["ms"] + CAR_A["mu"]
    zu = -m * G / CAR_A["kt"]
    return {"zs0": zu - CAR_A["ms"] * G / CAR_A["ks"], "zu0": zu}


def road_run(path, n=1000, dt=1e-3, **kw):
    v = FmuVehicle(path, causality="motion", contacts=[ContactMap("tyre", input_z="tyre.z", input_vz="tyre.vz",
                                                                   output_force="tyre.fz")],
                   outputs={"cg_z": "cg_z"}, equilibrium="initial", start_values=static_start(), **kw)
    try:
        f0 = v.static_equilibrium(np.zeros(1))
        out = np.empty(n)
        w = 2 * math.pi * F_ROAD
        for k in range(n):
            t = k * dt
            v.set_surface_motion(np.array([A * math.sin(w * t)]), np.array([A * w * math.cos(w * t)]))
            v.step(t, dt)
            out[k] = v.outputs()["cg_z"]
        return float(f0[0]), out, v
    finally:
        v.terminate()


def test_model_exchange_fmu_matches_the_co_simulation_build(pair):
    """An ME-only FMU runs as a vehicle (started at rest, equilibrium = "initial"; 1 s of road) and
    matches the CS build.

    Tolerances (measured values in vehicle_models.fmu_me): static force 1e-9 relative (closed form
    and CS); body displacement within 1e-6 of its amplitude at the default me_rtol = 1e-10 (measured
    1.3e-7), and the error follows the tolerance: at me_rtol = 1e-8 it is more than 10x larger.
    """
    me, cs = pair
    f_cs, z_cs, _ = road_run(cs)
    f_me, z_me, v = road_run(me)
    assert v.model_exchange and v.fmi3 and v._fmu is None  # ran through CVODE, then freed
    assert f_me == pytest.approx((CAR_A["ms"] + CAR_A["mu"]) * G, rel=1e-9)
    assert f_me == pytest.approx(f_cs, rel=1e-9)
    amp = np.max(np.abs(z_cs))
    err = np.max(np.abs(z_me - z_cs)) / amp
    _, z_loose, _ = road_run(me, me_rtol=1e-8)
    err_loose = np.max(np.abs(z_loose - z_cs)) / amp
    print(f"\nME vs CS: rel. error {err:.2e} (me_rtol 1e-10), {err_loose:.2e} (1e-8)")
    assert amp > 1e-3  # the road really moves the body
    assert err < 1e-6
    assert err_loose > 10 * err


def test_model_exchange_checkpoint_restarts_the_solver(pair):
    """get_state/set_state of an ME FMU: the solver restarts from the restored states (bitwise repeat)."""
    me, _ = pair
    v = FmuVehicle(me, causality="motion", contacts=[ContactMap("tyre", input_z="tyre.z", output_force="tyre.fz")],
                   outputs={"cg_z": "cg_z"}, start_values={"zs0": -0.05, "zu0": -0.03})
    v.initialize(0.0)

    def run(k0):
        out = []
        for k in range(k0, k0 + 50):
            v.set_surface_motion(np.array([1e-3 * math.sin(0.3 * k)]), np.zeros(1))
            v.step(k * 1e-3, 1e-3)
            out.append(v.outputs()["cg_z"])
        return np.array(out)

    try:
        run(0)
        state = v.get_state()
        a = run(50)
        v.set_state(state)
        np.testing.assert_array_equal(run(50), a)
    finally:
        v.terminate()
