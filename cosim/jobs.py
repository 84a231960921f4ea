"""The jobs behind the command line: run, resume and static analysis of a scenario.

Each is a few lines from Python::

    from cosim.config import load_builtin
    from cosim.jobs import run_scenario
    summary = run_scenario(load_builtin("demo"), "demo-results")
"""

from __future__ import annotations

import json
import logging
import os
import time as _time
from pathlib import Path

import numpy as np

from cosim.build import Simulation, build_simulation, pavement_fields, static_solver
from cosim.config import Scenario, ScenarioError, load_scenario, save_resolved, scenario_fingerprint
from cosim.runner import RunSummary, simulate
from cosim.static_report import StaticReport, static_analysis  # noqa: F401 - re-exported (cosim static)

logger = logging.getLogger(__name__)

__all__ = ["run_scenario", "resume_run", "static_analysis", "StaticReport", "static_solver", "plane_layer"]

ENERGY_NAMES = ("kinetic", "strain", "external_work", "damping", "absorbed", "balance_error")
RESULTS = "results.nc"
SCENARIO = "scenario.toml"
CHECKPOINTS = "checkpoints"
SUMMARY = "summary.json"


def plane_layer(sim: Simulation, plane: str) -> str | None:
    """The layer whose side of an interface a plane samples (``base_top`` -> the base): :func:`cosim.build.plane_layer`."""
    from cosim.build import plane_layer as layer_of

    return layer_of(sim.mesh, plane)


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
        contact_series=["surface_z", "road_z"],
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
    series = None
    if sim.output.vtk:
        from cosim.vtk import VtkSeries

        series = VtkSeries(out_dir, sim.mesh, sim.layers)

    def snapshot(coupling, n):
        # every node at the current time (subcycled coarse planes run ahead mid-cycle; a moving window's
        # background outside it)
        u_now, v_now, q_now = pavement_fields(coupling.pavement)
        for plane, ps in samplers.items():
            for f, arr in ps.fields(u_now, v_now, sim.output.snapshot_fields, q_now).items():
                writer.write_snapshot(plane, coupling.time, f, arr)
        if series is not None:
            series.write(n, coupling.time, u_now, v_now, q_now)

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
                 stop_after_steps: int | None = None, overwrite: bool = False,
                 scenario_path: str | os.PathLike | None = None) -> RunSummary:
    """Run a coupled simulation and write ``results.nc``, ``scenario.toml`` and ``summary.json`` in ``out_dir``.

    Parameters
    ----------
    scn : Scenario or path
        The scenario (validated) or its TOML file.
    out_dir : path
        Output folder (refused when not empty, see :mod:`cosim.outdir`), created once the scenario has
        passed every check of :func:`cosim.build.build_simulation` (a refused run creates nothing).
    progress : bool
        Progress bar on stderr.
    stop_after_steps : int, optional
        Stop early after this many steps (tests of interruption/resume).
    overwrite : bool
        Move the old contents of a non-empty ``out_dir`` aside instead of refusing it.
    scenario_path : path, optional
        The user's scenario file ``scn`` came from when ``scn`` is a :class:`Scenario` (e.g. with
        ``--set`` overrides): it is never overwritten (the resolved copy is written beside it).
    """
    from cosim.outdir import check_out_dir, start_run_dir
    from cosim.placement import edge_warnings
    from cosim.ranges import check_physical_ranges
    from cosim.runner import check_run_budget  # before the static solve: endless runs are refused at once

    source = scenario_path if isinstance(scn, Scenario) else scn
    if not isinstance(scn, Scenario):
        scn = load_scenario(scn)
    check_physical_ranges(scn)
    check_out_dir(out_dir, overwrite=overwrite, scenario_path=source)
    sim = build_simulation(scn)  # every check before the output folder exists: a refused run leaves nothing behind
    check_run_budget(sim)
    edge_warnings(sim)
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
        logger.info("coupled static state: %d iterations, contact forces %.1f to %.1f N (sum %.1f N)", res.iterations,
                    float(np.min(res.forces)), float(np.max(res.forces)), float(np.sum(res.forces)))
    else:
        forces = np.asarray(sim.vehicle.static_equilibrium(np.zeros(len(sim.vehicle.contact_names))), float)
        sim.coupling.f_now[:] = forces
        sim.coupling.f_prev[:] = forces
    writer = _open_writer(sim, out / RESULTS)
    n_end = sim.n_steps if stop_after_steps is None else min(sim.n_steps, int(stop_after_steps))
    summary = _simulate_into(sim, out, writer, n_end, progress, ident)
    if summary.status == "finished" and summary.steps < sim.n_steps:
        summary.status = "stopped"  # stop_after_steps: not the end of the scenario (cosim resume continues it)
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


def _finished_summary(out: Path) -> RunSummary | None:
    """The summary of a run in ``out`` that reached its end (``summary.json`` with status "finished"), else None."""
    path = out / SUMMARY
    if not path.exists():
        return None
    try:
        info = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if info.get("status") != "finished":
        return None
    return RunSummary(steps=int(info["steps"]), time=float(info["time"]), wall=0.0, status="finished",
                      timers=dict(info.get("timers_s") or {}))


def resume_run(out_dir: str | os.PathLike, *, progress: bool = True) -> RunSummary:
    """Continue a killed or interrupted run from its newest valid checkpoint.

    The results file is cut back to the checkpoint's time and continued, so
    the finished file equals that of an uninterrupted run.
    """
    from cosim.results import ResultsWriter
    from cosim.runner import load_run_checkpoint

    out = Path(out_dir)
    done = _finished_summary(out)
    if done is not None:
        logger.info("%s: the run already finished (%d steps to t = %.6f s); nothing to resume", out, done.steps, done.time)
        return done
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

