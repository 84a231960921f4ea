"""Run a coupled simulation: recording, progress, health checks, checkpoints, interruption.

:func:`simulate` drives a :class:`~cosim.master.Coupling` for a number of steps
and writes everything it records through a results writer as it goes, so a
crash or Ctrl-C keeps everything up to the last flush.
"""

from __future__ import annotations

import logging
import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

logger = logging.getLogger(__name__)

__all__ = ["RecordPlan", "RunSummary", "simulate", "record_row", "estimate_wall_seconds", "check_wall_time",
           "checkpoint_validator", "check_run_budget", "check_static_memory", "load_run_checkpoint", "close_after_failure", "NOMINAL_ELEMENT_STEPS_PER_S", "NOMINAL_STEP_OVERHEAD_S"]

#: Nominal pavement speed per thread [element-steps/s] for the wall-time estimate: the explicit
#: solver measured 45 M (1 thread) and 93.5 M (2 threads) on a quiet 2-core EPYC and about half on a
#: loaded one (docs PERFORMANCE.md); 30 M per thread sits between the two.
NOMINAL_ELEMENT_STEPS_PER_S = 30e6
#: Nominal cost per step besides the pavement's element work [s]: the Python step loop, exchange,
#: probes and recording, the vehicle (Exudyn 5-14 us; an FMU 30-50 us more per doStep). Measured on
#: the 6480-element test mesh (2-core machine, loaded): 3.6 ms per step in total, of which 1.5 ms in
#: the pavement; 1 ms is taken as nominal (on large meshes the element work dominates anyway).
NOMINAL_STEP_OVERHEAD_S = {"fmu": 1.06e-3}
_DEFAULT_OVERHEAD_S = 1.0e-3


@dataclass(frozen=True)
class RecordPlan:
    """What to record and how often (in steps).

    Attributes
    ----------
    sample_every : int
        Time-history sampling interval [steps].
    energy_every : int
        Energy sampling interval [steps] (0: never).
    health_every : int
        NaN/runaway check interval [steps] (0: never).
    snapshot_steps : tuple of int
        Steps at which plane snapshots are written.
    checkpoint_every : int
        Checkpoint interval [steps] (0: never).
    """

    sample_every: int = 10
    energy_every: int = 100
    health_every: int = 100
    snapshot_steps: tuple[int, ...] = ()
    checkpoint_every: int = 0


@dataclass
class RunSummary:
    steps: int
    time: float
    wall: float
    status: str  # "finished", "interrupted", "stopped" (step_callback or stop_after_steps)
    timers: dict[str, float] = field(default_factory=dict)


def record_row(coupling, probes=None) -> dict[str, object]:
    """Values of one time-history sample (vehicle outputs, contact forces, probes)."""
    row: dict[str, object] = {}
    for k, v in coupling.vehicle.outputs().items():
        row[k] = float(v)
    row["contact_force"] = np.asarray(coupling.f_now, float).copy()
    row["contact_force_x"] = np.asarray(coupling.f_x, float).copy()
    row["contact_x"] = np.asarray(coupling.xy[:, 0], float).copy()
    row["contact_y"] = np.asarray(coupling.xy[:, 1], float).copy()
    row["surface_z"] = np.asarray(coupling.surface_z, float).copy()
    row["road_z"] = np.asarray(coupling.road_z, float).copy()
    row["pavement_load"] = coupling.pavement_load_total()
    if probes is not None:
        for name, value in probes.values(coupling.pavement).items():
            row[f"probe_{name}"] = float(value)
    return row


def simulate(
    coupling,
    n_steps: int,
    *,
    writer=None,
    probes=None,
    plan: RecordPlan = RecordPlan(),
    snapshot: Callable[[object, int], None] | None = None,
    checkpoint: Callable[[object, int], None] | None = None,
    progress: bool = True,
    step_callback: Callable[[object], bool | None] | None = None,
) -> RunSummary:
    """Advance ``coupling`` until its step counter reaches ``n_steps``.

    Parameters
    ----------
    coupling : cosim.master.Coupling
        Initialised coupling (static state set, or restored from a checkpoint).
    n_steps : int
        Absolute step count at which to stop (a resumed run continues to it).
    writer : cosim.results.ResultsWriter, optional
        Receives ``append(t, row)`` every ``plan.sample_every`` steps and
        ``append_energy(t, energies)`` every ``plan.energy_every`` steps.
    probes : object with ``values(pavement) -> dict``, optional
    snapshot : callable ``(coupling, step)``, optional
        Called at the steps in ``plan.snapshot_steps``.
    checkpoint : callable ``(coupling, step)``, optional
        Called every ``plan.checkpoint_every`` steps (after the writer flushed).
    progress : bool
        Show the progress in simulated time (:class:`cosim.progress.SimProgress`): a bar with elapsed
        time and ETA when stderr is a terminal, an INFO log line every 10 % otherwise.
    step_callback : callable, optional
        Called after every sample with the coupling; returning ``False`` stops the run.
    """
    from cosim.progress import SimProgress

    wall0 = _time.perf_counter()
    start = coupling.n
    snaps = set(int(s) for s in plan.snapshot_steps)
    bar = SimProgress(coupling.t0 + n_steps * coupling.dt, coupling.time, enabled=progress)
    status = "finished"
    last_sampled = [start - 1]  # a resumed run's results were cut back to before step `start`

    def sample() -> None:
        n = coupling.n
        if n == last_sampled[0]:
            return
        last_sampled[0] = n
        if writer is not None and plan.sample_every and n % plan.sample_every == 0:
            writer.append(coupling.time, record_row(coupling, probes))
        if writer is not None and plan.energy_every and n % plan.energy_every == 0:
            writer.append_energy(coupling.time, coupling.pavement.energies())
        if snapshot is not None and n in snaps:
            snapshot(coupling, n)

    try:
        while True:
            coupling.exchange()  # forces and outputs at t_n
            n = coupling.n
            sample()
            if n >= n_steps:
                break
            if step_callback is not None and plan.sample_every and n % plan.sample_every == 0 and n > start:
                if step_callback(coupling) is False:
                    status = "stopped"
                    break
            coupling.advance()
            n = coupling.n
            if plan.health_every and n % plan.health_every == 0:
                coupling.pavement.check_health()
            if checkpoint is not None and plan.checkpoint_every and n % plan.checkpoint_every == 0 and n < n_steps:
                if writer is not None:
                    writer.flush()
                checkpoint(coupling, n)
            if n % 200 == 0:
                bar.update(coupling.time, n)
    except KeyboardInterrupt:
        status = "interrupted"
        logger.warning("interrupted at step %d (t = %.6f s); results are kept up to this step", coupling.n, coupling.time)
    except BaseException:
        if writer is not None:  # keep what can be kept, but let the original error through
            try:
                writer.flush()
            except Exception as exc:  # noqa: BLE001 - e.g. the disk that made the run fail is still full
                logger.error("results not flushed after the failure: %s", exc)
        raise
    finally:
        bar.update(coupling.time, coupling.n)
        bar.close()
    if writer is not None:
        writer.flush()
    wall = _time.perf_counter() - wall0
    return RunSummary(steps=coupling.n, time=coupling.time, wall=wall, status=status, timers=dict(coupling.timers))


def close_after_failure(writer) -> None:
    """Close a results writer after the run failed; a failure to close is logged, not raised."""
    try:
        writer.close()
    except Exception as exc:  # noqa: BLE001 - e.g. the disk that made the run fail is still full
        logger.error("results file not completed: %s; what was flushed stays readable", exc)


def estimate_wall_seconds(n_steps: int, n_elements: int, threads: int, vehicle_kind: str = "exudyn",
                          vehicle_every: int = 1) -> float:
    """Nominal wall time of a run [s]: ``n_steps * (n_elements / (rate * threads) + overhead / vehicle_every)``.

    ``rate`` is :data:`NOMINAL_ELEMENT_STEPS_PER_S` per thread, ``overhead`` the
    per-step vehicle and coupling cost (:data:`NOMINAL_STEP_OVERHEAD_S`).
    """
    overhead = NOMINAL_STEP_OVERHEAD_S.get(vehicle_kind, _DEFAULT_OVERHEAD_S) / max(1, int(vehicle_every))
    return float(n_steps) * (n_elements / (NOMINAL_ELEMENT_STEPS_PER_S * max(1, int(threads))) + overhead)


def _hours(seconds: float) -> str:
    h = seconds / 3600.0
    if h < 1e4:
        return f"{h:.3g} h"
    return f"{h:.3g} h ({h / 8766.0:.3g} years)"


def check_wall_time(n_steps: int, n_elements: int, threads: int, max_hours: float, dt: float, *,
                    vehicle_kind: str = "exudyn", vehicle_every: int = 1) -> float:
    """Refuse a run whose estimated wall time exceeds ``max_hours``; warn above one hour.

    Returns
    -------
    float
        The estimate [s].

    Raises
    ------
    cosim.config.ScenarioError
        Naming ``run.max_hours`` and the estimate, with the number of steps, the
        step and the nominal speed it rests on.
    """
    from cosim.config import ScenarioError

    est = estimate_wall_seconds(n_steps, n_elements, threads, vehicle_kind, vehicle_every)
    basis = (f"{float(n_steps):.4g} steps of dt = {dt:.4g} s on {n_elements} elements and {threads} thread(s), at a"
             f" nominal {NOMINAL_ELEMENT_STEPS_PER_S / 1e6:.0f} M element-steps/s per thread")
    if est > max_hours * 3600.0:
        raise ScenarioError([f"run.max_hours: the run would take about {_hours(est)} ({basis}), more than"
                             f" run.max_hours = {max_hours:g} h; shorten run.duration, raise solver.dt (0: the stable"
                             " step) or coarsen the mesh, or raise run.max_hours if you mean it"], "scenario")
    if est > 3600.0:
        logger.warning("this run will take about %s (%s)", _hours(est), basis)
    else:
        logger.info("estimated wall time %.0f s (%s)", est, basis)
    return est


def check_run_budget(sim, available: int | None = None) -> float:
    """:func:`check_wall_time` and :func:`check_static_memory` for a built :class:`cosim.build.Simulation`."""
    scn = sim.scenario
    every = scn.vehicle.fmu.step_multiple if scn.vehicle.kind == "fmu" else 1
    from pavement.window import MovingWindow

    # a moving window steps only its own elements (the rest of the mesh is a background field)
    stepped = sim.pavement.mesh.n_elements if isinstance(sim.pavement, MovingWindow) else sim.mesh.n_elements
    est = check_wall_time(sim.n_steps, stepped, sim.pavement.threads, scn.run.max_hours, sim.dt,
                          vehicle_kind=scn.vehicle.kind, vehicle_every=every)
    if scn.static.enabled:
        check_static_memory(sim.mesh, available)
    return est


def check_static_memory(mesh, available: int | None = None) -> int:
    """Refuse a mesh whose static solve (the coupled static start) would not fit in the memory left.

    Called after the build, so ``available`` (default: MemAvailable now) is what is left beside the
    explicit solver's arrays. The estimate is :func:`pavement.static.estimate_memory` of the method
    the static solver will use (direct up to ``DIRECT_MAX_DOFS`` dofs, AMG-CG with its hierarchy
    above; the anisotropic direct choice is only made when it fits, so AMG-CG bounds it).

    Returns
    -------
    int
        The estimate [bytes].

    Raises
    ------
    cosim.config.ScenarioError
        Naming ``pavement.mesh`` (and ``static.enabled``) with the estimate and the memory available,
        when the estimate exceeds 90 % of it (the static solver's own threshold).
    """
    from cosim.build import available_memory
    from cosim.config import ScenarioError
    from pavement.static import DIRECT_MAX_DOFS, estimate_memory

    n = 3 * mesh.n_nodes
    method = "direct" if n <= DIRECT_MAX_DOFS else "amg-cg"
    need = estimate_memory(mesh, method)
    have = available_memory() if available is None else int(available)
    if need > 0.9 * have:
        raise ScenarioError([f"pavement.mesh: the static solve of the {mesh.n_elements} elements ({n} dofs, {method}"
                             f" with its {'factors' if method == 'direct' else 'AMG hierarchy'}) needs about"
                             f" {need / 2**30:.2f} GiB, more than 90 % of the {have / 2**30:.2f} GiB left beside the"
                             " explicit solver; coarsen the mesh (h_fine, h_max, growth) or set static.enabled ="
                             " false"], "scenario")
    logger.info("static solve memory estimate %.2f GiB of %.2f GiB available", need / 2**30, have / 2**30)
    return need


def load_run_checkpoint(out, run_state: Callable[[object, object], dict]):
    """Build the run of an output folder and load its newest checkpoint that belongs to it and fits it.

    Parameters
    ----------
    out : path
        Output folder of a ``cosim run``.
    run_state : callable ``(sim, coupling) -> dict``
        The run's checkpoint state without the vehicle (a template of names, dtypes and shapes).

    Returns
    -------
    sim, identity, step, state
        The built simulation (not yet restored), the folder's :class:`cosim.outdir.RunIdentity`
        (``None`` for a folder written before run identities existed), the step and the state.

    Raises
    ------
    FileNotFoundError
        ``out`` is not a run folder.
    cosim.config.ScenarioError
        The scenario file changed since the run started.
    cosim.checkpoint.CheckpointError
        No checkpoint of this run that verifies and fits.
    """
    from pathlib import Path

    from cosim.build import build_simulation
    from cosim.checkpoint import load_latest_checkpoint
    from cosim.config import ScenarioError, load_scenario, scenario_fingerprint
    from cosim.outdir import IDENTITY, SCENARIO, read_identity

    out = Path(out)
    ident = None
    if (out / IDENTITY).exists() or not (out / SCENARIO).exists():
        ident = read_identity(out)
        scn_path = out / ident.scenario_file
    else:  # a folder of an older version (no run.json): the fingerprint check only
        scn_path = out / SCENARIO
        logger.warning("%s has no %s (written by an older version): checkpoints are matched by the scenario"
                       " fingerprint only", out, IDENTITY)
    if not scn_path.exists():
        raise FileNotFoundError(f"{out}: no {scn_path.name} here; is this the output folder of a 'cosim run'?")
    scn = load_scenario(scn_path)
    fp = scenario_fingerprint(scn)
    if ident is not None and fp != ident.fingerprint:
        raise ScenarioError([f"{scn_path}: the scenario changed since the run started; cannot resume"], str(scn_path))
    sim = build_simulation(scn)
    template = run_state(sim, sim.coupling)
    try:
        template["vehicle"] = sim.vehicle.get_state()
    except Exception as exc:  # noqa: BLE001 - a vehicle without a state cannot have been checkpointed
        logger.debug("no vehicle state template (%s)", exc)
        template["vehicle"] = None
    check_template = checkpoint_validator(template, sim.n_steps, sim.dt)

    def validate(step: int, state: dict) -> None:
        if state.get("meta", {}).get("fingerprint") != fp:
            raise ValueError("written for another scenario (fingerprint differs)")
        if template["vehicle"] is None:
            state = {k: v for k, v in state.items() if k != "vehicle"}
            check = checkpoint_validator({k: v for k, v in template.items() if k != "vehicle"}, sim.n_steps, sim.dt)
            return check(step, state)
        check_template(step, state)

    step, state = load_latest_checkpoint(out / "checkpoints", run_id=None if ident is None else ident.run_id,
                                         key=(ident.key or None) if ident is not None else None, validate=validate)
    return sim, ident, step, state


def checkpoint_validator(template: dict, n_steps: int, dt: float) -> Callable[[int, dict], None]:
    """A ``validate(step, state)`` for :func:`cosim.checkpoint.load_latest_checkpoint` that checks a
    checkpoint against the run loading it.

    ``template`` is the run's own state (as a checkpoint would hold it, before
    stepping). Checked: every entry's name, dtype and shape (the vehicle's byte
    blobs may differ in length), finite numbers, the step in ``[0, n_steps]``
    and equal to the coupling's and the metadata's step counter, the time step
    equal to this run's ``dt`` and the time equal to ``t0 + step dt``.
    """
    from cosim.checkpoint import check_state_against

    def validate(step: int, state: dict) -> None:
        check_state_against(state, template, variable_length=lambda name: name.startswith("vehicle/"))
        if not 0 <= step <= n_steps:
            raise ValueError(f"step {step} is outside [0, {n_steps}], the steps of this run")
        c = state["coupling"]
        n = int(c["n"])
        if n != step or int(state["meta"]["step"]) != step:
            raise ValueError(f"step counters disagree: file {step}, coupling/n {n}, meta/step {state['meta']['step']}")
        ps = int(state["pavement"]["n_steps"])
        if not 0 <= ps <= n_steps:
            raise ValueError(f"pavement/n_steps = {ps} is outside [0, {n_steps}]")
        if float(c["dt"]) != dt:
            raise ValueError(f"coupling/dt = {float(c['dt'])!r} s differs from this run's dt = {dt!r} s")
        t = float(state["meta"]["time"])
        expect = float(c["t0"]) + step * dt
        if not abs(t - expect) <= 1e-9 * max(1.0, abs(expect)):
            raise ValueError(f"meta/time = {t!r} s differs from t0 + step dt = {expect!r} s")

    return validate


def steps_for_times(times: Sequence[float], t0: float, dt: float) -> tuple[int, ...]:
    """Nearest step numbers of the given times [s]."""
    return tuple(int(round((t - t0) / dt)) for t in times)
