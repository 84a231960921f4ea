"""Round trip through the pavement coupling: our Exudyn truck exported as an FMU and swapped into a
scenario in place of the in-process truck gives the same run."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pythonfmu")


@pytest.mark.integration
def test_exported_truck_fmu_matches_in_process_truck_on_the_fe_pavement(tmp_path):
    """Same scenario (EQ1168G1 at 60 km/h on a small Table 1 mesh, coupled static start, 400 explicit
    steps), once with the in-process Exudyn truck (causality "force": tyres in the coupling) and once
    with the same truck exported by `cosim export-fmu` and loaded through FmuVehicle (causality
    "motion": tyres inside the FMU). The tyre law and the force extrapolation are the same on both
    sides, so contact forces and the mass-centre displacement agree to round-off (asserted 1e-9
    relative / 1e-12 m)."""
    from cosim.build import build_simulation
    from cosim.config import load_scenario
    from cosim.fmu_export import export_vehicle_fmu, exported_fmu_vehicle
    from cosim.master import Coupling
    from pavement.static import solve_static
    from test_coupling import write_scenario

    scn = load_scenario(write_scenario(tmp_path, duration=0.05))
    fmu = export_vehicle_fmu(vehicle="eq1168g1", out=tmp_path / "truck.fmu", load="standard")

    def run(swap):
        sim = build_simulation(scn)
        vehicle = sim.vehicle
        if swap:
            vehicle = exported_fmu_vehicle(fmu, speed=scn.speed_ms, x0=scn.run.x_start, y0=scn.run.lateral_offset)
            vehicle.initialize(0.0)
        c = Coupling(sim.pavement, sim.contact, vehicle, sim.patch_model, sim.road, sim.coupling.options)

        def static(f):
            r = solve_static(sim.mesh, sim.layers, f, analysis="dynamic")
            return r.u, r.reactions

        c.static_equilibrium(static, tol=1e-10)
        forces, cg = [], []
        for _ in range(400):
            c.exchange()
            forces.append(c.f_now.copy())
            cg.append(vehicle.outputs()["cg_z"])
            c.advance()
        vehicle.terminate()
        return np.array(forces), np.array(cg)

    f_ref, cg_ref = run(False)
    f_fmu, cg_fmu = run(True)
    assert np.max(np.abs(f_fmu - f_ref)) <= 1e-9 * np.max(np.abs(f_ref))
    assert np.max(np.abs(cg_fmu - cg_ref)) <= 1e-12
    assert np.ptp(cg_ref) > 0  # the run does move
