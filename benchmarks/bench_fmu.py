"""Cost of one coupled vehicle step: FMU vehicles vs the in-process Exudyn vehicles vs NumPy.

One "coupled step" is what the master does per explicit step for the vehicle:

* causality "force" (in-process Exudyn, NumPy quarter car): ``contact_motion``,
  ``tyre_force``, ``set_contact_forces``, ``step``;
* causality "motion" (FMUs through :class:`FmuVehicle`): ``set_surface_motion``,
  ``contact_forces``, ``step`` (= setReal, getReal, doStep);
* "raw fmpy": the same three FMI calls on the exported FMU without the adapter;
* the FMI 3.0 export, a model-exchange FMU through CVODE (the surface is fixed: no solver
  restarts) and OpenModelica's ``Mass_Damper.fmu`` (tests/data/third_party) through its
  co-simulation and its model-exchange interface (force causality: the held force changes
  every step, so CVODE restarts every step).

Usage::

    python benchmarks/bench_fmu.py [--steps 20000] [--dt 2e-5] [--outputs]
    python benchmarks/bench_fmu.py --isolation [--steps 2000] [--repeat 3]

``--isolation`` measures the cost of ``[vehicle.fmu] isolate = true`` (the FMU in a
worker process, :mod:`vehicle_models.fmu_worker`) against the same FMU in process,
side by side in one run (rounds interleaved): the vehicle calls alone (no
pavement: nothing overlaps the worker's ``doStep``, the worst case) and whole
coupled steps of the exported truck FMU on the 6 480-element test mesh of
``tests/test_coupling.py`` (the worker's ``doStep`` runs while the parent steps
the pavement).

``--outputs`` adds one ``outputs()`` call per step (recording every step).
Prints microseconds per step and the ratios to the NumPy quarter car and to
the in-process Exudyn vehicle of the same kind. The machines are shared and
noisy (+-10-30 %); the best of ``--repeat`` runs is reported.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run from a checkout without installing
    sys.path.insert(0, str(ROOT))


def _time_force(veh, n: int, dt: float, outputs: bool) -> float:
    from cosim.tyre import tyre_force

    t = veh.tyres()
    k, c = np.asarray(t.stiffness), np.asarray(t.damping)
    nc = len(veh.contact_names)
    zs, vs = np.zeros(nc), np.zeros(nc)
    t0 = time.perf_counter()
    for i in range(n):
        z, vz = veh.contact_motion()
        veh.set_contact_forces(tyre_force(zs - z, vs - vz, k, c))
        veh.step(i * dt, dt)
        if outputs:
            veh.outputs()
    return (time.perf_counter() - t0) / n * 1e6


def _time_motion(veh, n: int, dt: float, outputs: bool) -> float:
    nc = len(veh.contact_names)
    zs, vs = np.zeros(nc), np.zeros(nc)
    t0 = time.perf_counter()
    for i in range(n):
        veh.set_surface_motion(zs, vs)
        veh.contact_forces()
        veh.step(i * dt, dt)
        if outputs:
            veh.outputs()
    return (time.perf_counter() - t0) / n * 1e6


def _time_raw_fmpy(path: Path, n: int, dt: float) -> float:
    """setReal / getReal / doStep straight on fmpy's FMU2Slave (lists built per call, as fmpy does)."""
    import fmpy
    from fmpy.fmi2 import FMU2Slave

    md = fmpy.read_model_description(str(path))
    d = fmpy.extract(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="raw")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    zin = [vr[n_] for n_ in inputs if n_.endswith(".z")]
    vin = [vr[n_] for n_ in inputs if n_.endswith(".vz")]
    fout = [vr[v.name] for v in md.modelVariables if v.causality == "output" and v.name.endswith(".fz")]
    zeros = [0.0] * len(zin)
    t0 = time.perf_counter()
    for i in range(n):
        fmu.setReal(zin, zeros)
        fmu.setReal(vin, zeros)
        fmu.getReal(fout)
        fmu.doStep(i * dt, dt)
    us = (time.perf_counter() - t0) / n * 1e6
    fmu.terminate()
    fmu.freeInstance()
    return us


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--dt", type=float, default=2e-5)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--outputs", action="store_true", help="also call outputs() every step")
    ap.add_argument("--isolation", action="store_true", help="isolated (worker process) vs in-process FMU")
    args = ap.parse_args(argv)
    n, dt = args.steps, args.dt
    if args.isolation:
        isolation(n, dt, args.repeat)
        return

    from cosim.fmu_export import export_vehicle_fmu, exported_fmu_vehicle
    from vehicle_models import QuarterCar
    from vehicle_models.exudyn_vehicle import ExudynQuarterCar, ExudynTruck

    sys.path.insert(0, str(ROOT / "tests"))
    from fmu_helpers import build_test_fmu, quarter_car_me_source, quarter_car_source
    from vehicle_models.fmu_vehicle import ContactMap, FmuVehicle

    rows: list[tuple[str, str, float]] = []
    with tempfile.TemporaryDirectory(prefix="bench_fmu_") as tmp:
        tmp = Path(tmp)
        qc_fmu = export_vehicle_fmu("quarter_car", out=tmp / "qc.fmu")
        truck_fmu = export_vehicle_fmu("eq1168g1", out=tmp / "truck.fmu")
        qc3_fmu = export_vehicle_fmu("quarter_car", out=tmp / "qc3.fmu", fmi=3)
        py_fmu = build_test_fmu(quarter_car_source("BenchQcMotion", "motion"), "bench_qc_motion", tmp)
        me_fmu = build_test_fmu(quarter_car_me_source("BenchQcMe"), "bench_qc_me", tmp, fmi=3)
        om_fmu = ROOT / "tests" / "data" / "third_party" / "Mass_Damper.fmu"
        tyre = [ContactMap("tyre", input_z="tyre.z", input_vz="tyre.vz", output_force="tyre.fz")]
        om_tyre = [ContactMap("tyre", input_force="f", output_z="y", z_offset=0.49, stiffness=1e4, damping=20.0)]

        def best(make, timer, *a):
            res = []
            for _ in range(args.repeat):
                veh = make()
                veh.initialize(0.0)
                veh.static_equilibrium(np.zeros(len(veh.contact_names)))
                res.append(timer(veh, n, dt, args.outputs, *a))
                veh.terminate()
            return min(res)

        rows.append(("NumPy QuarterCar (force)", "qc", best(QuarterCar, _time_force)))
        rows.append(("Exudyn QuarterCar in-process (force)", "qc", best(ExudynQuarterCar, _time_force)))
        rows.append(
            (
                "FMU: exported Exudyn quarter car (motion)",
                "qc",
                best(lambda: exported_fmu_vehicle(qc_fmu), _time_motion),
            )
        )
        rows.append(
            (
                "FMU: pure-Python quarter car, RK4 (motion)",
                "qc",
                best(
                    lambda: FmuVehicle(
                        py_fmu,
                        causality="motion",
                        contacts=[ContactMap("tyre", input_z="tyre.z", input_vz="tyre.vz", output_force="tyre.fz")],
                    ),
                    _time_motion,
                ),
            )
        )
        rows.append(
            (
                "raw fmpy calls: exported quarter car",
                "qc",
                min(_time_raw_fmpy(qc_fmu, n, dt) for _ in range(args.repeat)),
            )
        )
        rows.append(("FMU: exported quarter car, FMI 3 (motion)", "qc",
                     best(lambda: exported_fmu_vehicle(qc3_fmu), _time_motion)))
        rows.append(("FMU: pure-Python quarter car, ME + CVODE (motion)", "qc",
                     best(lambda: FmuVehicle(me_fmu, causality="motion", contacts=tyre), _time_motion)))
        for iface in ("co-simulation", "model-exchange"):
            rows.append((f"FMU: OpenModelica Mass_Damper, {iface} (force)", "qc",
                         best(lambda iface=iface: FmuVehicle(om_fmu, causality="force", contacts=om_tyre,
                                                             interface=iface), _time_force)))
        rows.append(("Exudyn truck in-process (force, 6 contacts)", "truck", best(ExudynTruck, _time_force)))
        rows.append(
            (
                "FMU: exported Exudyn truck (motion, 6 contacts)",
                "truck",
                best(lambda: exported_fmu_vehicle(truck_fmu), _time_motion),
            )
        )

    numpy_us = rows[0][2]
    exu = {"qc": rows[1][2], "truck": next(us for name, _k, us in rows if name.startswith("Exudyn truck"))}
    print(
        f"coupled vehicle step, dt = {dt:g} s, {n} steps, best of {args.repeat}"
        f"{', outputs() every step' if args.outputs else ''}"
    )
    print(f"{'vehicle':50s} {'us/step':>9s} {'x NumPy QC':>11s} {'x in-process Exudyn':>20s}")
    for name, kind, us in rows:
        print(f"{name:50s} {us:9.2f} {us / numpy_us:11.2f} {us / exu[kind]:20.2f}")


def _isolated_twin(veh):
    """An IsolatedFmuVehicle with the mapping of an in-process exported-FMU vehicle (identity outputs)."""
    from vehicle_models.fmu_worker import IsolatedFmuVehicle

    veh.initialize(0.0)
    outputs = {k: k for k in veh.outputs()}
    return IsolatedFmuVehicle(veh.path, causality=veh.causality, contacts=veh.contacts, outputs=outputs,
                              speed=veh.speed, x0=veh.x0, y0=veh.y0, equilibrium="initial")


def _coupled_us(sim, vehicle, n: int) -> float:
    """Wall time per coupled step [us] of ``n`` steps (outputs every 10th, as a run records them)."""
    from cosim.master import Coupling

    vehicle.initialize(0.0)
    c = Coupling(sim.pavement, sim.contact, vehicle, sim.patch_model, sim.road, sim.coupling.options)
    f = np.asarray(vehicle.static_equilibrium(np.zeros(len(vehicle.contact_names))), float)
    c.f_now[:] = f
    c.f_prev[:] = f
    sim.pavement.set_initial_state(np.zeros_like(sim.pavement.u), None)
    for _ in range(20):  # warm
        c.step()
    t0 = time.perf_counter()
    for i in range(n):
        c.exchange()
        if i % 10 == 0:
            vehicle.outputs()
        c.advance()
    us = (time.perf_counter() - t0) / n * 1e6
    vehicle.terminate()
    return us


def isolation(n: int, dt: float, repeat: int) -> None:
    """Print the per-step cost of the isolated FMU against the in-process one (interleaved rounds)."""
    import os

    from cosim.build import build_simulation
    from cosim.config import load_scenario
    from cosim.fmu_export import export_vehicle_fmu, exported_fmu_vehicle

    sys.path.insert(0, str(ROOT / "tests"))
    from test_coupling import write_scenario

    rows: dict[str, list[float]] = {}
    with tempfile.TemporaryDirectory(prefix="bench_fmu_iso_") as tmp:
        tmp = Path(tmp)
        fmus = {"quarter car": export_vehicle_fmu("quarter_car", out=tmp / "qc.fmu"),
                "truck": export_vehicle_fmu("eq1168g1", out=tmp / "truck.fmu")}
        scn = load_scenario(write_scenario(tmp, duration=0.05))
        sim = build_simulation(scn)
        kw = dict(speed=scn.speed_ms, x0=scn.run.x_start, y0=scn.run.lateral_offset)
        for _ in range(repeat):
            for label, path in fmus.items():
                for iso in (False, True):
                    veh = exported_fmu_vehicle(path, **kw)
                    if iso:
                        veh = _isolated_twin(veh)
                    veh.initialize(0.0)
                    veh.static_equilibrium(np.zeros(len(veh.contact_names)))
                    us = _time_motion(veh, n, dt, True)
                    veh.terminate()
                    rows.setdefault(f"vehicle calls only, {label}, {'isolated' if iso else 'in-process'}", []).append(us)
            for iso in (False, True):
                veh = exported_fmu_vehicle(fmus["truck"], **kw)
                if iso:
                    veh = _isolated_twin(veh)
                rows.setdefault(f"coupled step, truck on {sim.mesh.n_elements} elements, "
                                f"{'isolated' if iso else 'in-process'}", []).append(_coupled_us(sim, veh, n))
    load = os.getloadavg()[0]
    print(f"FMU isolation cost: {n} steps per round, {repeat} interleaved rounds, load average {load:.1f}, "
          f"{sim.pavement.threads} pavement thread(s)")
    print(f"{'case':72s} {'best us':>9s} {'median us':>10s}")
    for name, v in rows.items():
        print(f"{name:72s} {min(v):9.1f} {float(np.median(v)):10.1f}")
    names = list(rows)
    for a, b in zip(names[0::2], names[1::2]):
        print(f"isolated - in-process, {a.rsplit(',', 1)[0]}: {min(rows[b]) - min(rows[a]):+.1f} us per step (best), "
              f"{float(np.median(rows[b]) - np.median(rows[a])):+.1f} us (median)")


if __name__ == "__main__":
    main()
