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

__all__ = ["RecordPlan", "RunSummary", "simulate", "record_row"]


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
    row["contact_x"] = np.asarray(coupling.xy[:, 0], float).copy()
    row["contact_y"] = np.asarray(coupling.xy[:, 1], float).copy()
    row["surface_z"] = np.asarray(coupling.surface_z, float).copy()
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
    finally:
        bar.update(coupling.time, coupling.n)
        bar.close()
        if writer is not None:
            writer.flush()
    wall = _time.perf_counter() - wall0
    return RunSummary(steps=coupling.n, time=coupling.time, wall=wall, status=status, timers=dict(coupling.timers))


def steps_for_times(times: Sequence[float], t0: float, dt: float) -> tuple[int, ...]:
    """Nearest step numbers of the given times [s]."""
    return tuple(int(round((t - t0) / dt)) for t in times)
