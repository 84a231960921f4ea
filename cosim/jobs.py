"""The jobs behind the command line: run, resume and static analysis of a scenario.

Each is a few lines from Python::

    from cosim.config import load_builtin
    from cosim.jobs import run_scenario
    summary = run_scenario(load_builtin("demo"), "demo-results")
"""

from __future__ import annotations

import json
import logging
import math
import os
import time as _time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim.build import Simulation, build_simulation, static_solver
from cosim.config import Scenario, ScenarioError, load_scenario, save_resolved, scenario_fingerprint
from cosim.runner import RunSummary, simulate

logger = logging.getLogger(__name__)

__all__ = ["run_scenario", "resume_run", "static_analysis", "StaticReport"]

ENERGY_NAMES = ("kinetic", "strain", "external_work", "damping", "absorbed", "balance_error")
RESULTS = "results.nc"
SCENARIO = "scenario.toml"
CHECKPOINTS = "checkpoints"
SUMMARY = "summary.json"


def _plane_samplers(sim: Simulation) -> dict:
    from cosim.build import PlaneSampler

    return {p: PlaneSampler(sim.mesh, sim.layers, z, layer, formulation=sim.formulation)
            for p, (z, layer) in sim.output.planes.items()}


def _open_writer(sim: Simulation, path: Path):
    from cosim.results import ResultsWriter

    o = sim.output
    planes = {p: (np.asarray(sim.mesh.x, float), np.asarray(sim.mesh.y, float), z) for p, (z, _) in o.planes.items()}
    return ResultsWriter(
        path,
        contact_names=list(sim.vehicle.contact_names),
        vehicle_outputs=list(sim.vehicle.outputs().keys()),
        probes=list(o.probes),
        energies=list(sim.pavement.energies().keys()),
        contact_series=["surface_z"],
        series=["pavement_load"],
        planes=planes,
        snapshot_fields=list(o.snapshot_fields),
        attrs={"scenario_fingerprint": o.fingerprint, "dt": sim.dt, "n_elements": sim.mesh.n_elements},
        title=o.title,
        scenario_toml=o.scenario_toml,
        flush_seconds=o.flush_seconds,
    )


def _callbacks(sim: Simulation, writer, out_dir: Path, ident=None):
    samplers = _plane_samplers(sim) if sim.plan.snapshot_steps else {}

    def snapshot(coupling, n):
        ve = coupling.pavement.viscoelastic
        for plane, ps in samplers.items():
            for f, arr in ps.fields(coupling.pavement.u, coupling.pavement.v, sim.output.snapshot_fields,
                                    None if ve is None else ve.Q).items():
                writer.write_snapshot(plane, coupling.time, f, arr)
        if sim.output.vtk:
            from cosim.vtk import write_vtk

            write_vtk(out_dir / f"field_{n:09d}.vtu", sim.mesh, coupling.pavement.u, coupling.pavement.v)

    def checkpoint(coupling, n):
        from cosim.checkpoint import save_checkpoint

        state = _run_state(sim, coupling, n)
        state["vehicle"] = coupling.vehicle.get_state()
        save_checkpoint(out_dir / CHECKPOINTS, n, state, keep=sim.output.checkpoint_keep,
                        run_id=getattr(ident, "run_id", None), key=getattr(ident, "key", None))

    return snapshot, checkpoint


def _run_state(sim: Simulation, coupling, n: int) -> dict:
    """Pavement and coupling state with the checkpoint metadata (the vehicle's state is added by the caller)."""
    return {
        "pavement": coupling.pavement.get_state(),
        "coupling": coupling.get_state(),
        "meta": {"fingerprint": sim.output.fingerprint, "time": coupling.time, "step": n},
    }


def _simulate_into(sim: Simulation, out: Path, writer, n_end: int, progress: bool, ident=None) -> RunSummary:
    """Step the coupled model to step ``n_end`` recording into ``writer`` (closed afterwards), guarded."""
    snapshot, checkpoint = _callbacks(sim, writer, out, ident)
    from cosim.runner import close_after_failure

    try:
        summary = _guarded(sim, out, lambda: simulate(sim.coupling, n_end, writer=writer, probes=sim.probes,
                                                      plan=sim.plan, snapshot=snapshot,
                                                      checkpoint=checkpoint if sim.plan.checkpoint_every else None,
                                                      progress=progress))
    except BaseException:
        close_after_failure(writer)  # the run's own error goes up, not a second one from the closing
        raise
    writer.close()
    return summary


def _finish(sim: Simulation, summary: RunSummary, out_dir: Path, static_info: dict | None) -> RunSummary:
    steps = summary.steps
    pav = summary.timers.get("pavement", 0.0)
    info = {
        "status": summary.status,
        "steps": steps,
        "time": summary.time,
        "wall_s": summary.wall,
        "dt": sim.dt,
        "elements": sim.mesh.n_elements,
        "timers_s": summary.timers,
        "element_steps_per_s": (sim.mesh.n_elements * steps / pav) if pav > 0 else None,
        "static": static_info,
    }
    (out_dir / SUMMARY).write_text(json.dumps(info, indent=2, default=float))
    logger.info("run %s: %d steps to t = %.5f s in %.1f s wall", summary.status, steps, summary.time, summary.wall)
    return summary


def run_scenario(scn: Scenario | str | os.PathLike, out_dir: str | os.PathLike, *, progress: bool = True,
                 stop_after_steps: int | None = None, overwrite: bool = False) -> RunSummary:
    """Run a coupled simulation and write ``results.nc``, ``scenario.toml`` and ``summary.json`` in ``out_dir``.

    Parameters
    ----------
    scn : Scenario or path
        The scenario (validated) or its TOML file.
    out_dir : path
        Output folder (created; refused when not empty, see :mod:`cosim.outdir`).
    progress : bool
        Progress bar on stderr.
    stop_after_steps : int, optional
        Stop early after this many steps (tests of interruption/resume).
    overwrite : bool
        Move the old contents of a non-empty ``out_dir`` aside instead of refusing it.
    """
    from cosim.outdir import check_out_dir, start_run_dir
    from cosim.runner import check_run_budget  # before the static solve: endless runs are refused at once

    source = None if isinstance(scn, Scenario) else scn
    from cosim.ranges import check_physical_ranges

    if not isinstance(scn, Scenario):
        scn = load_scenario(scn)
    check_physical_ranges(scn)
    check_out_dir(out_dir, overwrite=overwrite, scenario_path=source, create=True)
    sim = build_simulation(scn)
    check_run_budget(sim)
    out = Path(out_dir)
    ident = start_run_dir(out, fingerprint=scenario_fingerprint(scn), overwrite=overwrite, scenario_path=source)
    save_resolved(scn, out / ident.scenario_file)
    static_info = None
    if sim.static.enabled:
        t0 = _time.perf_counter()
        res = sim.coupling.static_equilibrium(static_solver(sim, "dynamic"), tol=sim.static.tolerance,
                                              max_iterations=sim.static.max_iterations)
        static_info = {"iterations": res.iterations, "change": res.change, "forces": res.forces.tolist(),
                       "wall_s": _time.perf_counter() - t0}
        logger.info("coupled static state: %d iterations, contact forces %s N", res.iterations, np.round(res.forces, 1))
    else:
        forces = np.asarray(sim.vehicle.static_equilibrium(np.zeros(len(sim.vehicle.contact_names))), float)
        sim.coupling.f_now[:] = forces
        sim.coupling.f_prev[:] = forces
    writer = _open_writer(sim, out / RESULTS)
    n_end = sim.n_steps if stop_after_steps is None else min(sim.n_steps, int(stop_after_steps))
    summary = _simulate_into(sim, out, writer, n_end, progress, ident)
    return _finish(sim, summary, out, static_info)


def _guarded(sim: Simulation, out: Path, fn):
    """Run ``fn``; on an instability save the state for inspection (``unstable_state.npz``) and re-raise."""
    from pavement.explicit import InstabilityError

    try:
        return fn()
    except InstabilityError:
        from cosim.checkpoint import save_checkpoint

        c = sim.coupling
        state = _run_state(sim, c, c.n)
        try:
            state["vehicle"] = c.vehicle.get_state()
        except Exception:  # noqa: BLE001 - an FMU that cannot be checkpointed must not hide the instability
            logger.warning("vehicle state not saved (its get_state failed)")
        path = save_checkpoint(out / "unstable", c.n, state, keep=1)
        logger.error("unstable run: state saved for inspection in %s", path)
        raise


def resume_run(out_dir: str | os.PathLike, *, progress: bool = True) -> RunSummary:
    """Continue a killed or interrupted run from its newest valid checkpoint.

    The results file is cut back to the checkpoint's time and continued, so
    the finished file equals that of an uninterrupted run.
    """
    from cosim.results import ResultsWriter
    from cosim.runner import load_run_checkpoint

    out = Path(out_dir)
    sim, ident, step, state = load_run_checkpoint(out, lambda sim, c: _run_state(sim, c, 0))
    sim.pavement.set_state(state["pavement"])
    sim.vehicle.set_state(state["vehicle"])
    sim.coupling.set_state(state["coupling"])
    t_ckpt = float(state["meta"]["time"])
    logger.info("resuming %s from step %d (t = %.6f s)", out, step, t_ckpt)
    # keep what was recorded strictly before the checkpoint; the resumed run records step `step` again
    writer = ResultsWriter.reopen(out / RESULTS, truncate_after=t_ckpt - 0.5 * sim.dt,
                                  flush_seconds=sim.output.flush_seconds)
    summary = _simulate_into(sim, out, writer, sim.n_steps, progress, ident)
    return _finish(sim, summary, out, None)


@dataclass
class StaticReport:
    """The truck at rest: FE deflections at each tyre centre against layered elastic theory."""

    contact_names: tuple[str, ...]
    forces: np.ndarray
    fe_deflection: np.ndarray
    let_deflection: np.ndarray
    let_rigid_deflection: np.ndarray
    max_deflection: float
    iterations: int
    depth: float

    def table(self) -> str:
        lines = [f"{'tyre':<18}{'force [kN]':>11}{'FE [mm]':>10}{'LET rigid [mm]':>16}{'diff [%]':>9}"
                 f"{'LET half-space [mm]':>21}{'diff [%]':>9}"]
        for i, n in enumerate(self.contact_names):
            fe, lr, le = self.fe_deflection[i] * 1e3, self.let_rigid_deflection[i] * 1e3, self.let_deflection[i] * 1e3
            d1 = 100 * (fe - lr) / lr if lr else math.nan
            d2 = 100 * (fe - le) / le if le else math.nan
            lines.append(f"{n:<18}{self.forces[i] / 1e3:>11.2f}{fe:>10.4f}{lr:>16.4f}{d1:>9.2f}{le:>21.4f}{d2:>9.2f}")
        lines.append(f"maximum surface deflection (FE): {self.max_deflection * 1e3:.4f} mm")
        lines.append(f"LET rigid: the same layers on a (1000x stiffer) base at the mesh depth {self.depth:g} m, like the FE's"
                     " fixed bottom; LET half-space: the bottom layer continues to infinite depth")
        return "\n".join(lines)


def static_analysis(scn: Scenario | str | os.PathLike, out_dir: str | os.PathLike) -> StaticReport:
    """The vehicle at rest on the pavement (implicit static, Table 1 compressive moduli).

    Writes ``static.nc`` (surface deflection basin and plane fields) and
    ``static_table.txt`` (FE vs layered elastic theory at each tyre centre,
    the same six loads as equal-area circles on the same layers over a
    half-space of the bottom layer's material) in ``out_dir``.
    """
    import xarray as xr

    from pavement.layered_elastic import CircularLoad, ElasticLayer, layered_response
    from pavement.response import ProbeSet

    from cosim.outdir import check_out_dir, resolved_scenario_name

    source = None if isinstance(scn, Scenario) else scn
    from cosim.ranges import check_physical_ranges

    if not isinstance(scn, Scenario):
        scn = load_scenario(scn)
    check_physical_ranges(scn)
    out = check_out_dir(out_dir, overwrite=True)  # names and files checked; static results are replaced
    out.mkdir(parents=True, exist_ok=True)
    save_resolved(scn, out / resolved_scenario_name(out, source))
    sim = build_simulation(scn)
    res = sim.coupling.static_equilibrium(static_solver(sim, "static"), tol=sim.static.tolerance,
                                          max_iterations=sim.static.max_iterations)
    u = sim.pavement.u
    xy = np.asarray(sim.vehicle.contact_xy(0.0), float)
    pts = np.column_stack([xy, np.zeros(len(xy))])
    fe = -ProbeSet(sim.mesh, sim.layers, pts, analysis="static").displacement(u)[:, 2]
    tyres = sim.vehicle.tyres()
    layers = [ElasticLayer(ly.E_static, ly.nu, ly.thickness) for ly in sim.layers[:-1]]
    bottom = sim.layers[-1]
    layers.append(ElasticLayer(bottom.E_static, bottom.nu, None))
    loads = [CircularLoad.from_force(x, y, f, p) for (x, y), f, p in zip(xy, res.forces, tyres.pressure) if f > 0]
    let = -layered_response(layers, loads, pts).displacement[:, 2]
    rigid = [ElasticLayer(ly.E_static, ly.nu, ly.thickness) for ly in sim.layers]
    rigid.append(ElasticLayer(1000 * bottom.E_static, bottom.nu, None))
    let_rigid = -layered_response(rigid, loads, pts).displacement[:, 2]
    report = StaticReport(tuple(sim.vehicle.contact_names), res.forces, fe, let, let_rigid, float(-u[2, -1].min()),
                          res.iterations, float(sim.mesh.depth))
    ds = xr.Dataset(
        {
            "deflection": (("y", "x"), -u[2, -1], {"units": "m", "long_name": "surface deflection (positive down)"}),
            "contact_force": (("contact",), res.forces, {"units": "N", "long_name": "static contact force"}),
            "fe_deflection": (("contact",), fe, {"units": "m", "long_name": "FE deflection at the tyre centre"}),
            "let_deflection": (("contact",), let, {"units": "m", "long_name": "layered elastic deflection at the tyre centre (half-space)"}),
            "let_rigid_deflection": (("contact",), let_rigid, {"units": "m", "long_name": "layered elastic deflection, rigid base at the mesh depth"}),
        },
        coords={"x": ("x", sim.mesh.x, {"units": "m"}), "y": ("y", sim.mesh.y, {"units": "m"}),
                "contact": ("contact", list(sim.vehicle.contact_names))},
        attrs={"title": sim.output.title, "analysis": "static (Table 1 compressive moduli)", "iterations": res.iterations},
    )
    ds.to_netcdf(out / "static.nc")
    (out / "static_table.txt").write_text(report.table() + "\n")
    return report
