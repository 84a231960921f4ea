"""Run a study's cases on Dask and summarise them: ``cosim sweep STUDY.toml --out DIR``.

>>> from cosim.sweep import run_study                         # doctest: +SKIP
>>> summary = run_study("speed.toml", "speed-results")        # doctest: +SKIP
>>> summary["deflection_defl"].sel(load="overload").plot()    # doctest: +SKIP

Layout of ``DIR``
-----------------
::

    DIR/study.json               the cases (id, axis values, scenario fingerprint)
    DIR/cases/<case-id>/         a normal run folder: results.nc, scenario.toml, summary.json,
                                 checkpoints/ (when the scenario has [checkpoint] every > 0), and
                                 case.json (status, metrics, SHA-256 of results.nc, error if failed)
    DIR/summary.nc               xarray Dataset: the axes as dimensions (zip mode: one "case"
                                 dimension with the axes as coordinates), one variable per metric
                                 (cosim.study_metrics), status, error, wall_time
    DIR/summary.csv              the same, one row per case
    DIR/figures/                 ``cosim plot-sweep DIR``

Nothing lost, nothing done twice
--------------------------------
* A case whose ``case.json`` says finished, for the same scenario fingerprint,
  with ``results.nc`` matching its recorded SHA-256, is skipped. A rerun of a
  finished study starts no cluster at all.
* A case whose folder holds checkpoints of the same scenario (a killed sweep,
  or a worker that died) resumes from its newest valid checkpoint
  (:func:`cosim.jobs.resume_run`): the finished results equal an uninterrupted
  run's bit for bit. Without a checkpoint it starts again.
* A worker process that dies mid-case (SIGKILL, OOM, a node lost) makes the
  scheduler run the case again on another worker, which resumes it from the
  checkpoints the dead one wrote (``distributed.scheduler.allowed-failures``,
  default 3, bounds the retries).
* A case that fails (invalid for the built model, unstable, an FMU error) is
  recorded as failed with its error in ``case.json`` and the summary; the
  other cases go on. A rerun keeps the failure (no work) unless
  ``retry_failed`` / ``--retry-failed``.

Where it runs
-------------
Without a scheduler address a :class:`distributed.LocalCluster` of worker
*processes* starts on this machine, one case per worker at a time (one Dask
thread per worker), each case using ``threads`` numba threads (set through
``NUMBA_NUM_THREADS``, ``OMP_NUM_THREADS`` and ``OPENBLAS_NUM_THREADS`` in the
worker environment), with ``workers x threads <= cores``. The default gives
each case two numba threads and starts ``cores // 2`` workers (fewer when there
are fewer cases; their threads then fill the cores): on the 2-core
development machine, shared and loaded, one 2-thread worker finished a study
sooner than two 1-thread workers (``benchmarks/bench_sweep.py``; the explicit
kernel scales ~2x on two threads, and one process holds one copy of the
model and the static solver).

With ``scheduler="tcp://host:8786"`` (or a :class:`distributed.Client`) the
cases run on an existing cluster, e.g. a ``dask-jobqueue`` ``SLURMCluster``.
There the workers' environment sets the threads: start them with one Dask
thread each (``--nthreads 1``; ``SLURMCluster(cores=k, processes=1)`` with
``job_script_prologue=["export NUMBA_NUM_THREADS=k"]``) and with a
file system shared with the driver: each worker writes its case folder under
``DIR`` directly.
"""

from __future__ import annotations

import contextlib
import csv
import datetime as _dt
import fcntl
import hashlib
import json
import logging
import math
import os
import shutil
import socket
import time as _time
import traceback
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cosim.study import Case, Study, StudyError, load_study
from cosim.study_metrics import METRICS_VERSION, metric_units

logger = logging.getLogger(__name__)

__all__ = ["StudyError", "StudyBusyError", "run_study", "run_case", "case_state", "plan_local_cluster", "start_local_cluster", "build_summary", "write_summary",
           "read_summary", "plot_sweep", "file_sha256", "CASES", "CASE_RECORD", "SUMMARY_NC", "SUMMARY_CSV"]

CASES = "cases"
CASE_RECORD = "case.json"
RUNNING = "running.json"
STUDY_JSON = "study.json"
LOCK = "sweep.lock"
SUMMARY_NC = "summary.nc"
SUMMARY_CSV = "summary.csv"
_RESULTS = "results.nc"
_SCENARIO = "scenario.toml"
_CHECKPOINTS = "checkpoints"
#: numba threads per case of the default local cluster (benchmarks/bench_sweep.py, see plan_local_cluster)
DEFAULT_THREADS_PER_CASE = 2


# --------------------------------------------------------------------------- small helpers
class StudyBusyError(ValueError):
    """Another ``cosim sweep`` holds the study folder (two sweeps on one folder would run cases twice)."""


@contextlib.contextmanager
def study_lock(out: Path):
    """Hold ``out/sweep.lock`` (an exclusive ``flock``) for the sweep's lifetime.

    The lock dies with its process (a killed sweep leaves no stale lock); the file keeps the holder's
    host and pid for the message a second sweep gets.
    """
    path = out / LOCK
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 200, 0).decode("utf-8", "replace").strip() or "another process"
            raise StudyBusyError(f"{out}: another sweep is running on this folder ({holder}); wait for it to "
                                 "finish or use another --out") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"host {socket.gethostname()}, pid {os.getpid()}\n".encode(), 0)
        yield
    finally:
        os.close(fd)  # releases the lock


def file_sha256(path: str | os.PathLike) -> str:
    """SHA-256 (hex) of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _write_json(path: Path, obj: Mapping[str, Any]) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(obj, indent=2, default=_json_default))
    os.replace(tmp, path)


def _json_default(o: Any) -> Any:
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, os.PathLike):
        return os.fspath(o)
    return str(o)


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


# --------------------------------------------------------------------------- one case (runs on a worker)
def case_state(case_dir: str | os.PathLike, fingerprint: str) -> tuple[str, dict | None]:
    """What a case folder holds for a scenario fingerprint.

    Returns
    -------
    (state, record)
        ``"finished"`` (record verified: same fingerprint, results checksum matches), ``"failed"``
        (a recorded failure of the same scenario), ``"damaged"`` (recorded as finished but the
        results file is missing or its checksum differs), ``"resumable"`` (checkpoints of the same
        scenario, no finished record) or ``"new"``; the ``case.json`` record where there is one.
    """
    d = Path(case_dir)
    rec = _read_json(d / CASE_RECORD)
    if rec is not None and rec.get("fingerprint") == fingerprint:
        if rec.get("status") == "finished":
            res = d / _RESULTS
            ok = res.is_file() and rec.get("results_sha256") == file_sha256(res)
            return ("finished" if ok else "damaged"), rec
        if rec.get("status") == "failed":
            return "failed", rec
    if _same_scenario(d, fingerprint):
        from cosim.checkpoint import list_checkpoints

        if list_checkpoints(d / _CHECKPOINTS):
            return "resumable", rec
    return "new", rec


def _same_scenario(d: Path, fingerprint: str) -> bool:
    from cosim.config import ScenarioError, load_scenario, scenario_fingerprint

    p = d / _SCENARIO
    if not p.is_file():
        return False
    try:
        return scenario_fingerprint(load_scenario(p)) == fingerprint
    except ScenarioError:
        return False


def _clear_case_dir(d: Path) -> None:
    """Remove what an earlier, different or damaged run left (results and their pending parts, checkpoints,
    records, the run identity), so that the folder is a new run's (:mod:`cosim.outdir`)."""
    from cosim.outdir import IDENTITY, KEY, SCENARIO_RESOLVED

    for name in (_RESULTS, CASE_RECORD, "summary.json", _SCENARIO, SCENARIO_RESOLVED, IDENTITY, KEY):
        (d / name).unlink(missing_ok=True)
    for name in (_CHECKPOINTS, "unstable", _RESULTS + ".parts"):
        if (d / name).is_dir():
            shutil.rmtree(d / name)


def run_case(case_dir: str, case_id: str, scenario_toml: str, fingerprint: str, *, fresh: bool = False) -> dict:
    """Run (or resume, or skip) one case in ``case_dir`` and record it in ``case.json``; the Dask task.

    Safe to run again after any interruption: a finished, verified case is returned as it is; a
    case with checkpoints of the same scenario resumes; anything else starts afresh.

    Parameters
    ----------
    case_dir : str
        The case folder (created).
    case_id : str
    scenario_toml : str
        The case's resolved scenario (:func:`cosim.config.dump_toml`).
    fingerprint : str
        Its :func:`cosim.config.scenario_fingerprint` (checked against ``scenario_toml``).
    fresh : bool
        Ignore checkpoints and start again (a damaged results file).

    Returns
    -------
    dict
        The ``case.json`` record: ``status`` ("finished" | "failed"), ``metrics``, ``quantities``,
        ``results_sha256``, ``wall_s`` (this attempt), ``run_s`` (of it, the run or resume itself),
        ``resumed_from_step``, ``worker``, ``error``.
    """
    import tomllib

    from cosim.config import scenario_fingerprint, scenario_from_dict

    d = Path(case_dir)
    d.mkdir(parents=True, exist_ok=True)
    state, rec = case_state(d, fingerprint)
    if state in ("finished", "failed") and not fresh:
        return rec
    worker = f"{socket.gethostname()}:{os.getpid()}"
    _write_json(d / RUNNING, {"case_id": case_id, "worker": worker, "pid": os.getpid(), "host": socket.gethostname(),
                              "started": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")})
    t0 = _time.perf_counter()
    rec = {"case_id": case_id, "fingerprint": fingerprint, "worker": worker, "resumed_from_step": None}
    try:
        scn = scenario_from_dict(tomllib.loads(scenario_toml), source=f"case {case_id}")
        if scenario_fingerprint(scn) != fingerprint:
            raise RuntimeError("the scenario text does not match its fingerprint")
        summary = None
        if state == "resumable" and not fresh:
            summary = _try_resume(d, rec)
        if summary is None:
            from cosim.jobs import run_scenario

            _clear_case_dir(d)
            summary = run_scenario(scn, d, progress=False)
        if summary.status != "finished":
            raise RuntimeError(f"the run stopped early ({summary.status}) at t = {summary.time:.6g} s")
        rec["run_s"] = _time.perf_counter() - t0
        rec.update(_finished_record(d))
    except Exception as exc:  # noqa: BLE001 - a failing case is recorded and the others go on
        msg = str(exc).strip().replace("\n", " ") or type(exc).__name__
        rec.update(status="failed", error=f"{type(exc).__name__}: {msg}", traceback=traceback.format_exc())
        logger.warning("case %s failed: %s", case_id, rec["error"])
    rec["wall_s"] = _time.perf_counter() - t0
    rec["finished_at"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    _write_json(d / CASE_RECORD, rec)
    (d / RUNNING).unlink(missing_ok=True)
    return rec


def _try_resume(d: Path, rec: dict):
    from cosim.checkpoint import CheckpointError, list_checkpoints
    from cosim.jobs import resume_run

    try:
        step = list_checkpoints(d / _CHECKPOINTS)[0][0]
        summary = resume_run(d, progress=False)
    except CheckpointError as exc:  # every checkpoint damaged: start again
        logger.warning("%s: cannot resume (%s); running the case again", d, exc)
        return None
    rec["resumed_from_step"] = int(step)
    logger.info("%s: resumed from a checkpoint", d)
    return summary


def _finished_record(d: Path) -> dict:
    from cosim.results import read_results
    from cosim.study_metrics import case_metrics, probe_quantities

    ds = read_results(d / _RESULTS)
    info = _read_json(d / "summary.json") or {}
    return {"status": "finished", "metrics": case_metrics(ds), "metrics_version": METRICS_VERSION,
            "quantities": dict(probe_quantities(ds)),
            "contacts": [str(c) for c in ds["contact"].values] if "contact" in ds else [],
            "results_sha256": file_sha256(d / _RESULTS), "steps": info.get("steps"), "elements": info.get("elements"),
            "run_wall_s": info.get("wall_s"), "error": None}


def _refresh_metrics(d: Path, rec: dict) -> dict:
    """A finished case recorded with older metric definitions: recompute them from its verified results."""
    new = dict(rec, **_finished_record(d))
    _write_json(d / CASE_RECORD, new)
    logger.info("%s: metrics recomputed (metrics version %s -> %s)", d.name, rec.get("metrics_version"), METRICS_VERSION)
    return new


# --------------------------------------------------------------------------- cluster
def plan_local_cluster(n_cases: int, workers: int | None = None, threads: int | None = None,
                       cores: int | None = None) -> tuple[int, int]:
    """Workers and numba threads per worker of a local cluster (``workers x threads <= cores``).

    Default: two numba threads per case, ``workers = max(1, min(n_cases, cores // 2))``, and the
    threads fill the cores, ``threads = cores // workers`` (on 2 cores: 1 worker x 2 threads, which
    finished a study sooner than 2 workers x 1 thread in ``benchmarks/bench_sweep.py``).

    Raises
    ------
    ValueError
        Naming ``--workers`` / ``--threads`` when they are not positive or exceed the cores.
    """
    cores = cores or _cores()
    for name, v in (("workers", workers), ("threads", threads)):
        if v is not None and (not isinstance(v, int) or isinstance(v, bool) or v < 1):
            raise ValueError(f"--{name}: must be an integer >= 1, got {v!r}")
    if workers is None:
        workers = max(1, min(n_cases, cores // (threads or DEFAULT_THREADS_PER_CASE)))
    if threads is None:
        threads = max(1, cores // workers)
    if workers * threads > cores:
        raise ValueError(f"--workers {workers} x --threads {threads} = {workers * threads} exceeds the {cores} cores"
                         f" of this machine; use workers x threads <= {cores}")
    return workers, threads


def start_local_cluster(workers: int, threads: int, dashboard_address: str | None = ":8787"):
    """A :class:`distributed.LocalCluster` of ``workers`` processes, one Dask thread and ``threads`` numba threads each.

    Returns ``(client, cluster)``; close both when done. No memory limit per worker (the run checks
    its own memory need before it starts).
    """
    from distributed import Client, LocalCluster

    import dask

    env = {k: str(threads) for k in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
    # the workers' statistical profiler samples every task's stack every 10 ms, holding the GIL: our
    # tasks are long Python loops, so it costs time and tells little (the workers inherit this config)
    with dask.config.set({"distributed.worker.profile.enabled": False}):
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, env=env,
                               dashboard_address=dashboard_address, memory_limit=0,
                               silence_logs=logging.WARNING)
    return Client(cluster), cluster


def _quiet_worker(driver_level: int) -> None:
    """In a worker process of our own local cluster: the run's INFO chatter stays out of the driver's terminal."""
    for name in ("cosim", "pavement", "vehicle_models"):
        logging.getLogger(name).setLevel(max(driver_level, logging.WARNING))


# --------------------------------------------------------------------------- the study
def run_study(study: Study | str | os.PathLike, out_dir: str | os.PathLike, *, scheduler: str | None = None,
              client=None, workers: int | None = None, threads: int | None = None, retry_failed: bool = False,
              progress: bool = True, dashboard_address: str | None = ":8787",
              on_dashboard=None):
    """Run every case of a study on Dask and return its summary.

    Parameters
    ----------
    study : Study or path
        A validated study, or a study TOML file / built-in study name (validated first: every case).
    out_dir : path
        Output folder (created); layout in the module docstring.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``); default: a local cluster.
    client : distributed.Client, optional
        Use this client instead (overrides ``scheduler``).
    workers, threads : int, optional
        Local cluster only: worker processes and numba threads per worker (``workers x threads <=
        cores``; defaults in :func:`plan_local_cluster`).
    retry_failed : bool
        Run cases recorded as failed again.
    progress : bool
        Progress bar over cases on stderr.
    dashboard_address : str or None
        Local cluster's dashboard (``None``: none).
    on_dashboard : callable, optional
        Called with the dashboard link once the cluster is up (the CLI prints it).

    Returns
    -------
    xarray.Dataset
        The summary (also written to ``summary.nc`` / ``summary.csv``); attributes ``cases_run``,
        ``cases_skipped``, ``cases_failed``.
    """
    if not isinstance(study, Study):
        study = load_study(study)
    out = Path(out_dir)
    (out / CASES).mkdir(parents=True, exist_ok=True)
    with study_lock(out):
        return _run_study_locked(study, out, scheduler=scheduler, client=client, workers=workers, threads=threads,
                                 retry_failed=retry_failed, progress=progress, dashboard_address=dashboard_address,
                                 on_dashboard=on_dashboard)


def _run_study_locked(study: Study, out: Path, *, scheduler, client, workers, threads, retry_failed, progress,
                      dashboard_address, on_dashboard):
    _write_json(out / STUDY_JSON, {
        "title": study.title, "mode": study.mode, "source": study.source,
        "axes": [{"key": a.key, "dim": a.dim, "values": list(a.values)} for a in study.axes],
        "cases": [{"case_id": c.case_id, "index": list(c.index), "changes": dict(c.changes),
                   "fingerprint": c.fingerprint} for c in study.cases]})
    records: dict[str, dict] = {}
    todo: list[tuple[Case, bool]] = []
    for c in study.cases:
        state, rec = case_state(out / CASES / c.case_id, c.fingerprint)
        if state == "finished" and rec.get("metrics_version") != METRICS_VERSION:
            rec = _refresh_metrics(out / CASES / c.case_id, rec)
        if state == "finished" or (state == "failed" and not retry_failed):
            records[c.case_id] = rec
        else:
            if state == "damaged":
                logger.warning("case %s: results file missing or changed since it finished; running it again", c.case_id)
            if state == "failed":
                _clear_case_dir(out / CASES / c.case_id)
            todo.append((c, state == "damaged"))
    n_skip = len(records)
    logger.info("study %s: %d cases, %d done or recorded failed, %d to run", study.source, len(study.cases), n_skip, len(todo))
    if todo:
        _run_cases(study, out, todo, records, scheduler=scheduler, client=client, workers=workers, threads=threads,
                   progress=progress, dashboard_address=dashboard_address, on_dashboard=on_dashboard)
    ds = build_summary(study, records)
    ds.attrs.update(cases_run=len(todo), cases_skipped=n_skip,
                    cases_failed=sum(1 for r in records.values() if r.get("status") != "finished"))
    write_summary(ds, out)
    return ds


def _run_cases(study: Study, out: Path, todo, records, *, scheduler, client, workers, threads, progress,
               dashboard_address, on_dashboard) -> None:
    from distributed import Client, as_completed
    from tqdm import tqdm

    from cosim.config import dump_toml

    own = []
    if client is None:
        if scheduler is not None:
            client = Client(scheduler)
            own.append(client)
            nt = {w: info.get("nthreads", 1) for w, info in client.scheduler_info()["workers"].items()}
            if any(n > 1 for n in nt.values()):
                logger.warning("workers with several Dask threads run several cases at once on the same cores: %s;"
                               " start workers with --nthreads 1 and set NUMBA_NUM_THREADS instead", nt)
        else:
            w, t = plan_local_cluster(len(todo), workers, threads)
            logger.info("local cluster: %d worker processes x %d numba threads", w, t)
            client, cluster = start_local_cluster(w, t, dashboard_address)
            own.extend([client, cluster])
            client.run(_quiet_worker, logging.getLogger("cosim").getEffectiveLevel())
    try:
        link = getattr(client, "dashboard_link", None)
        if link and (dashboard_address is not None or not own):
            logger.info("Dask dashboard: %s", link)
            if on_dashboard is not None and link:
                on_dashboard(link)
        futures = {}
        for c, fresh in todo:
            f = client.submit(run_case, str((out / CASES / c.case_id).resolve()), c.case_id, dump_toml(c.scenario),
                              c.fingerprint, fresh=fresh, key=f"case-{c.case_id}-{c.fingerprint[:12]}", pure=False)
            futures[f] = c
        total = len(study.cases)
        with tqdm(total=total, initial=total - len(todo), unit="case", disable=not progress, dynamic_ncols=True,
                  desc="cases") as bar:
            for f in as_completed(futures):
                c = futures[f]
                try:
                    rec = f.result()
                except Exception as exc:  # noqa: BLE001 - KilledWorker after repeated deaths, lost scheduler, ...
                    rec = {"case_id": c.case_id, "fingerprint": c.fingerprint, "status": "failed",
                           "error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()}
                    _write_json(out / CASES / c.case_id / CASE_RECORD, rec)
                records[c.case_id] = rec
                if rec.get("status") != "finished":
                    logger.warning("case %s failed: %s", c.case_id, rec.get("error"))
                bar.update(1)
    finally:
        for o in own:
            try:
                o.close()
            except Exception:  # noqa: BLE001 - closing a cluster must not hide the study's outcome
                logger.debug("closing %r failed", o, exc_info=True)


# --------------------------------------------------------------------------- summary
def _coord_values(values: Sequence[Any]) -> np.ndarray:
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return np.asarray(values, np.int64)  # seeds, counts
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return np.asarray(values, float)
    return np.asarray([v if isinstance(v, str) else json.dumps(v, sort_keys=True) for v in values], dtype=object)


def _axis_units(key: str) -> str:
    return {"run.speed_kmh": "km/h", "run.speed": "m s-1", "run.duration": "s", "run.distance": "m",
            "solver.dt": "s", "pavement.damping_ratio": "1", "run.lateral_offset": "m"}.get(key, "")


def build_summary(study: Study, records: Mapping[str, Mapping[str, Any]]):
    """The summary dataset of a study from its cases' records (``case.json``).

    Product mode: dimensions are the axes (``study.dims``) with the axis values as coordinates;
    zip mode: one dimension ``case`` with every axis as a coordinate along it. Variables: every
    metric of :mod:`cosim.study_metrics` found in any case (NaN where a case lacks it or failed),
    ``wall_time`` [s], ``status``, ``error`` and ``case_id``.
    """
    import xarray as xr

    shape, dims = study.shape, study.dims
    pos = {c.case_id: (c.index if study.mode == "product" else (i,)) for i, c in enumerate(study.cases)}
    names: dict[str, str | None] = {}
    for r in records.values():
        q = r.get("quantities") or {}
        for m in (r.get("metrics") or {}):
            names.setdefault(m, q.get(m[5:]) if m.startswith("peak_") else None)
    data = {m: np.full(shape, np.nan) for m in names}
    wall = np.full(shape, np.nan)
    status = np.full(shape, "missing", dtype=object)
    error = np.full(shape, "", dtype=object)
    ids = np.full(shape, "", dtype=object)
    for c in study.cases:
        ids[pos[c.case_id]] = c.case_id
    for cid, r in records.items():
        if cid not in pos:
            continue
        p = pos[cid]
        status[p] = str(r.get("status", "missing"))
        error[p] = str(r.get("error") or "")
        if r.get("wall_s") is not None:
            wall[p] = float(r["wall_s"])
        for m, v in (r.get("metrics") or {}).items():
            data[m][p] = np.nan if v is None else float(v)
    var = {}
    for m, q in sorted(names.items()):
        var[m] = (dims, data[m], {"units": metric_units(m, q), "long_name": _long_name(m, q)})
    var["wall_time"] = (dims, wall, {"units": "s", "long_name": "wall time of the case's last attempt"})
    var["status"] = (dims, status, {"long_name": "finished | failed | missing"})
    var["error"] = (dims, error, {"long_name": "error of a failed case"})
    coords: dict[str, Any] = {}
    if study.mode == "product":
        for a in study.axes:
            coords[a.dim] = (a.dim, _coord_values(a.values), {"key": a.key, "units": _axis_units(a.key)})
        var["case_id"] = (dims, ids, {"long_name": "case folder under cases/"})
    else:
        coords["case"] = ("case", ids, {"long_name": "case folder under cases/"})
        for a in study.axes:
            coords[a.dim] = ("case", _coord_values(a.values), {"key": a.key, "units": _axis_units(a.key)})
    from cosim import __version__

    attrs = {"title": study.title or "vpcosim study", "mode": study.mode, "study": study.source,
             "axes": json.dumps([a.key for a in study.axes]), "software": f"vpcosim {__version__}",
             "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")}
    return xr.Dataset(var, coords=coords, attrs=attrs)


def _long_name(m: str, q: str | None) -> str:
    fixed = {"cg_z_range": "mass-centre vertical displacement range",
             "cg_az_rms": "RMS mass-centre vertical acceleration",
             "cg_az_wk_rms": "ISO 2631-1 W_k-weighted RMS mass-centre vertical acceleration",
             "cg_az_wk_crest": "crest factor of the W_k-weighted acceleration",
             "energy_balance_error": "largest relative energy balance error"}
    if m in fixed:
        return fixed[m]
    kind, _, name = m.partition("_")
    return {"deflection": f"peak deflection (positive down) at probe {name}",
            "overlap": f"deflection between the axle passes / rear peak at probe {name}",
            "peak": f"peak {q or ''} (signed, largest magnitude) at probe {name}",
            "dlc": f"dynamic load coefficient (std/mean of the force) of tyre {name}"}.get(kind, m)


def write_summary(ds, out_dir: str | os.PathLike) -> tuple[Path, Path]:
    """Write ``summary.nc`` and ``summary.csv`` (one row per case) into ``out_dir`` atomically; returns both paths."""
    out = Path(out_dir)
    nc, csvp = out / SUMMARY_NC, out / SUMMARY_CSV
    tmp = nc.with_name(f".{nc.name}.{os.getpid()}.tmp")
    ds.to_netcdf(tmp, engine="netcdf4")
    os.replace(tmp, nc)
    axis_keys = json.loads(ds.attrs.get("axes", "[]"))
    axis_coords = [str(k) for k in ds.coords if ds[k].attrs.get("key") in axis_keys]
    skip = {"status", "error", "wall_time", "case_id"}
    metrics = [str(v) for v in ds.data_vars if v not in skip]
    ids = ds["case_id"] if "case_id" in ds else ds["case"]
    shape = ids.shape
    tmp = csvp.with_name(f".{csvp.name}.{os.getpid()}.tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["case_id"] + [ds[k].attrs["key"] for k in axis_coords] + ["status"] + metrics + ["wall_time", "error"])
        for idx in np.ndindex(*shape):
            def at(name):
                da = ds[name]
                return da.values[tuple(idx[ids.dims.index(dm)] for dm in da.dims)]
            cells = [at(ids.name)] + [at(k) for k in axis_coords] + [at("status")]
            cells += [at(m) for m in metrics] + [at("wall_time"), at("error")]
            w.writerow([_csv_cell(v) for v in cells])
    os.replace(tmp, csvp)
    return nc, csvp


def _csv_cell(v: Any) -> str:
    if isinstance(v, (float, np.floating)):
        return repr(float(v)) if math.isfinite(v) else ""
    return str(v)


def read_summary(out_dir: str | os.PathLike):
    """The summary dataset of a study folder (``DIR/summary.nc``), loaded and closed."""
    import xarray as xr

    p = Path(out_dir)
    p = p / SUMMARY_NC if p.is_dir() else p
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no study summary here; run 'cosim sweep STUDY --out DIR' first")
    with xr.open_dataset(p, engine="netcdf4") as ds:
        return ds.load()


# --------------------------------------------------------------------------- figures
def plot_sweep(out_dir: str | os.PathLike, fig_dir: str | os.PathLike | None = None,
               metrics: Sequence[str] | None = None) -> list[Path]:
    """Figures of a study: each metric against the first float axis (else the first axis), one line per value of the others.

    Parameters
    ----------
    out_dir : path
        The study folder (or its ``summary.nc``).
    fig_dir : path, optional
        Where the PNGs go (default ``DIR/figures``).
    metrics : sequence of str, optional
        Metric variables to draw (default: every float metric but ``wall_time``).

    Returns
    -------
    list of Path
        One PNG per metric, ``<metric>.png``.
    """
    import itertools

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ds = read_summary(out_dir)
    base = Path(out_dir) if Path(out_dir).is_dir() else Path(out_dir).parent
    figs = Path(fig_dir) if fig_dir is not None else base / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    names = list(metrics) if metrics else [str(v) for v in ds.data_vars
                                           if ds[v].dtype.kind == "f" and v != "wall_time"]
    if ds.attrs.get("mode") == "zip":
        axes = [str(c) for c in ds.coords if c != "case"]
        xname = next((a for a in axes if ds[a].dtype.kind in "fi"), None)
        groups = [a for a in axes if a != xname]
    else:
        dims = list(ds[names[0]].dims) if names else []
        xname = next((d for d in dims if ds[d].dtype.kind == "f"), dims[0] if dims else None)
        groups = [d for d in dims if d != xname]
    out = []
    for m in names:
        fig, ax = plt.subplots(figsize=(6.0, 4.0))
        da = ds[m]
        if ds.attrs.get("mode") == "zip":
            x = ds[xname].values if xname else np.arange(da.size)
            keys = [tuple(str(ds[g].values[i]) for g in groups) for i in range(da.size)]
            for k in sorted(set(keys)):
                sel = np.array([kk == k for kk in keys])
                order = np.argsort(x[sel], kind="stable")
                ax.plot(x[sel][order], da.values[sel][order], "o-",
                        label=", ".join(f"{g}={v}" for g, v in zip(groups, k)) or None)
        else:
            x = ds[xname].values
            for combo in itertools.product(*[range(ds.sizes[g]) for g in groups]):
                line = da.isel({g: i for g, i in zip(groups, combo)})
                label = ", ".join(f"{g}={ds[g].values[i]}" for g, i in zip(groups, combo)) or None
                ax.plot(np.arange(len(x)) if x.dtype.kind not in "fi" else x, line.values, "o-", label=label)
            if x.dtype.kind not in "fi":
                ax.set_xticks(np.arange(len(x)), [str(v) for v in x])
        xl = ds[xname].attrs.get("key", xname) if xname else "case"
        xu = ds[xname].attrs.get("units", "") if xname else ""
        ax.set_xlabel(f"{xl} [{xu}]" if xu else xl)
        u = da.attrs.get("units", "")
        ax.set_ylabel(f"{m} [{u}]" if u else m)
        ax.set_title(da.attrs.get("long_name", m), fontsize=9)
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[1]:
            ax.legend(fontsize=8)
        fig.tight_layout()
        p = figs / f"{m}.png"
        fig.savefig(p, dpi=120)
        plt.close(fig)
        out.append(p)
    return out

