"""Studies on a Dask LocalCluster of worker processes: the summary, bit-for-bit equality with each
case run alone, reruns that do no work, a worker killed mid-case, a failing case, resumption.

Tiny cases: ~2 300 elements, 0.01-0.1 s of the truck crossing (125-1 250 explicit steps). The
reference of every equality is the same scenario run alone by :func:`cosim.jobs.run_scenario` in
this process (same numba thread count, 1), compared exactly (``np.array_equal``).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from cosim.study import study_from_dict

pytestmark = pytest.mark.integration

# the cheap coarse box these tests were measured on (4 m wide: they check consistency, not the half-space)
MESH = {"preset": "demo", "width": 4.0, "x_range": [0.0, 13.0], "h_fine": 0.25, "h_max": 1.0, "h_surface": 0.15,
        "h_max_z": 1.0, "growth": 1.5, "fine_x": [[5.5, 7.5]]}
PROBES = [{"name": "defl", "x": 6.5, "y": -1.095, "quantity": "uz"},
          {"name": "ezz_base", "x": 6.5, "y": -1.095, "z": -0.15, "quantity": "ezz", "layer": "base"}]


def tiny_study(axes: dict, mode: str = "product", duration: float = 0.01, checkpoint_every: int = 50, **extra):
    """A study of tiny cases: EQ1168G1 on a coarse 13 m box, front axle 0.5 m before the probe line."""
    sets = {"pavement.mesh": MESH, "pavement.damping_ratio": 0.0, "run.duration": duration, "run.x_start": 6.0,
            "output.snapshot_times": [], "output.sample_every": 5, "checkpoint.every": checkpoint_every,
            "probes": PROBES, **extra}
    return study_from_dict({"base": "builtin:demo", "mode": mode, "set": sets, "axes": axes})


def same_results(a_dir, b_dir):
    """Every recorded variable of two results files is identical (wall-clock variables excepted)."""
    import xarray as xr

    with xr.open_dataset(a_dir / "results.nc") as a, xr.open_dataset(b_dir / "results.nc") as b:
        assert set(a.data_vars) == set(b.data_vars)
        for v in a.data_vars:
            if "wall" in v:
                continue
            assert a[v].shape == b[v].shape and np.array_equal(a[v].values, b[v].values, equal_nan=True), v
        assert a.sizes["time"] > 1


@pytest.fixture(scope="module")
def warm_cache(tmp_path_factory):
    """Compile the numba kernels into the on-disk cache in a separate process first, so the workers and
    this process run the same cached machine code (see tests/test_coupling.py on JIT vs cache)."""
    from cosim.config import save_resolved

    d = tmp_path_factory.mktemp("warm")
    save_resolved(tiny_study({"run.speed_kmh": [60.0]}).cases[0].scenario, d / "s.toml")
    r = subprocess.run([sys.executable, "-m", "cosim", "run", str(d / "s.toml"), "--out", str(d / "o"), "-q"],
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr


@pytest.fixture(scope="module")
def client(warm_cache):
    """One LocalCluster of 2 worker processes x 1 numba thread for the module (two workers, so a case
    can move to another one): each cluster start and each worker's first case (imports, kernel
    cache) costs seconds."""
    from cosim.sweep import start_local_cluster

    c, cluster = start_local_cluster(2, 1, None)
    yield c
    c.close()
    cluster.close()


@pytest.fixture(scope="module")
def four_case_run(client, tmp_path_factory):
    """2 speeds x 2 loads on the LocalCluster of 2 processes x 1 thread."""
    from cosim.sweep import run_study

    st = tiny_study({"run.speed_kmh": [30.0, 60.0], "vehicle.load": ["standard", "overload"]})
    out = tmp_path_factory.mktemp("study4")
    t0 = time.perf_counter()
    ds = run_study(st, out, client=client, progress=False)
    return st, out, ds, time.perf_counter() - t0


def test_summary_dims_and_values_equal_each_case_alone(four_case_run, tmp_path):
    """The summary has the axes as dimensions with their values; every case's results file equals the
    same scenario run alone, bit for bit, and so does every metric in the summary."""
    from cosim.jobs import run_scenario
    from cosim.results import read_results
    from cosim.study_metrics import case_metrics

    st, out, ds, _ = four_case_run
    assert dict(ds.sizes) == {"speed_kmh": 2, "load": 2}
    assert list(ds["speed_kmh"].values) == [30.0, 60.0] and list(ds["load"].values) == ["standard", "overload"]
    assert ds["speed_kmh"].attrs["key"] == "run.speed_kmh" and ds["speed_kmh"].attrs["units"] == "km/h"
    assert (ds["status"].values == "finished").all(), ds["error"].values
    assert ds.attrs["cases_run"] == 4 and ds.attrs["cases_skipped"] == 0
    for name in ("deflection_defl", "overlap_defl", "peak_ezz_base", "cg_z_range", "cg_az_rms", "cg_az_wk_rms",
                 "cg_az_wk_crest", "dlc_rear_right_outer", "energy_balance_error", "wall_time"):
        assert ds[name].dims == ("speed_kmh", "load") and "units" in ds[name].attrs, name
    for c in st.cases:
        alone = tmp_path / c.case_id
        run_scenario(c.scenario, alone, progress=False)
        same_results(alone, out / "cases" / c.case_id)
        sel = {"speed_kmh": c.scenario.run.speed_kmh, "load": c.scenario.vehicle.load}
        for k, v in case_metrics(read_results(alone / "results.nc")).items():
            got = float(ds[k].sel(sel))
            assert got == v or (np.isnan(got) and np.isnan(v)), (c.case_id, k, got, v)
    # heavier truck, deeper deflection at both speeds (a physical sanity check of the table)
    d = ds["deflection_defl"]
    assert (d.sel(load="overload") > d.sel(load="standard")).all()
    # the files: summary.nc reads back equal, the CSV has a row per case with the dotted axis keys
    from cosim.sweep import read_summary

    back = read_summary(out)
    assert np.array_equal(back["deflection_defl"].values, ds["deflection_defl"].values)
    rows = (out / "summary.csv").read_text().splitlines()
    assert rows[0].startswith("case_id,run.speed_kmh,vehicle.load,status,") and len(rows) == 5


def test_rerun_does_no_work(four_case_run, monkeypatch):
    """A rerun of a finished study verifies each case (fingerprint + results checksum) and starts no
    cluster: the local-cluster factory is replaced by one that fails, and no results file changes."""
    import cosim.sweep as sw

    st, out, ds, _ = four_case_run
    stamps = {c.case_id: (out / "cases" / c.case_id / "results.nc").stat().st_mtime_ns for c in st.cases}

    def no_cluster(*a, **k):
        raise AssertionError("a cluster was started for a finished study")

    monkeypatch.setattr(sw, "start_local_cluster", no_cluster)
    again = sw.run_study(st, out, progress=False, dashboard_address=None)  # no client given: it would start one
    assert again.attrs["cases_run"] == 0 and again.attrs["cases_skipped"] == 4
    assert np.array_equal(again["deflection_defl"].values, ds["deflection_defl"].values)
    assert stamps == {c.case_id: (out / "cases" / c.case_id / "results.nc").stat().st_mtime_ns for c in st.cases}
    # a case recorded with older metric definitions gets them recomputed from its results, still no run
    import json

    p = out / "cases" / st.cases[0].case_id / "case.json"
    rec = json.loads(p.read_text())
    rec["metrics_version"] = 1
    rec["metrics"]["deflection_defl"] = -1.0
    p.write_text(json.dumps(rec))
    again = sw.run_study(st, out, progress=False, dashboard_address=None)
    assert again.attrs["cases_run"] == 0
    assert np.array_equal(again["deflection_defl"].values, ds["deflection_defl"].values)


def test_damaged_results_file_is_rerun(four_case_run, tmp_path):
    """A finished case whose results file no longer matches its recorded checksum is 'damaged' (the
    driver then submits it with fresh=True): it runs again from scratch, not from its checkpoints, and
    ends identical to the undamaged one."""
    import shutil

    from cosim.config import dump_toml
    from cosim.sweep import case_state, run_case

    st, out, ds, _ = four_case_run
    case = st.cases[1]
    work = tmp_path / case.case_id
    shutil.copytree(out / "cases" / case.case_id, work)
    assert case_state(work, case.fingerprint)[0] == "finished"
    with open(work / "results.nc", "r+b") as f:
        f.seek(-100, os.SEEK_END)
        f.write(b"\0" * 10)
    assert case_state(work, case.fingerprint)[0] == "damaged"
    assert case_state(work, "0" * 64)[0] == "new"  # another scenario: its files are not this case's
    rec = run_case(str(work), case.case_id, dump_toml(case.scenario), case.fingerprint, fresh=True)
    assert rec["status"] == "finished" and rec["resumed_from_step"] is None
    same_results(out / "cases" / case.case_id, work)


def test_plot_sweep(four_case_run, tmp_path):
    from cosim.sweep import plot_sweep

    _, out, ds, _ = four_case_run
    want = ["deflection_defl", "peak_ezz_base", "cg_az_wk_rms", "dlc_rear_right_outer"]
    files = plot_sweep(out, tmp_path / "figs", metrics=want)
    assert [f.stem for f in files] == want
    assert all(f.stat().st_size > 5000 for f in files)


def test_failing_case_is_reported_and_the_others_finish(client, tmp_path):
    """Zip study: case 2 asks for a time step above the stable one (valid as a scenario, refused when
    the model is built on the worker). It is recorded as failed naming solver.dt; the others finish.
    A rerun keeps the failure without work; --retry-failed runs it again (and it fails again)."""
    from cosim.sweep import run_study

    st = tiny_study({"run.speed_kmh": [30.0, 45.0, 60.0], "solver.dt": [0.0, 1.0, 0.0]}, mode="zip")
    ds = run_study(st, tmp_path, client=client, progress=False)
    assert list(ds["status"].values) == ["finished", "failed", "finished"]
    err = str(ds["error"].values[1])
    assert "solver.dt" in err and "stable time step" in err
    assert np.isnan(ds["deflection_defl"].values[1]) and np.isfinite(ds["deflection_defl"].values[[0, 2]]).all()
    assert ds.attrs["cases_failed"] == 1
    again = run_study(st, tmp_path, client=client, progress=False)
    assert again.attrs["cases_run"] == 0 and list(again["status"].values) == ["finished", "failed", "finished"]
    # by scheduler address (how a dask-jobqueue or any remote cluster is used)
    retried = run_study(st, tmp_path, scheduler=client.scheduler.address, retry_failed=True, progress=False)
    assert retried.attrs["cases_run"] == 1 and str(retried["status"].values[1]) == "failed"


def test_worker_killed_mid_case_reruns_elsewhere_identical(client, tmp_path):
    """SIGKILL the worker process running the only case once it has written a checkpoint: the
    scheduler runs the case again on the restarted worker, which resumes it from the dead worker's
    checkpoint, and the results equal an uninterrupted run bit for bit."""
    import json

    from cosim.jobs import run_scenario
    from cosim.sweep import run_study

    st = tiny_study({"run.speed_kmh": [60.0]}, duration=0.1, checkpoint_every=200)
    case = st.cases[0]
    cdir = tmp_path / "study" / "cases" / case.case_id
    killed: list[int] = []

    def killer():
        deadline = time.time() + 600
        while time.time() < deadline and not killed:
            ck = list((cdir / "checkpoints").glob("ckpt_*.npz")) if (cdir / "checkpoints").is_dir() else []
            try:
                pid = json.loads((cdir / "running.json").read_text())["pid"]
            except (OSError, ValueError, KeyError):
                pid = None
            if ck and pid:
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
                return
            time.sleep(0.005)

    th = threading.Thread(target=killer, daemon=True)
    th.start()
    ds = run_study(st, tmp_path / "study", client=client, progress=False)
    th.join(timeout=5)
    assert killed, "the worker was never killed"
    rec = json.loads((cdir / "case.json").read_text())
    assert rec["status"] == "finished" and rec["resumed_from_step"] is not None, rec
    assert int(rec["worker"].split(":")[1]) != killed[0]
    assert str(ds["status"].values.ravel()[0]) == "finished"
    run_scenario(case.scenario, tmp_path / "alone", progress=False)
    same_results(tmp_path / "alone", cdir)


def test_interrupted_case_resumes_on_rerun(warm_cache, tmp_path):
    """A case left mid-run (checkpoints and a partial results file, no record: a killed sweep) is
    resumed by the next run of its task, not restarted, and ends identical to an uninterrupted run."""
    from cosim.config import dump_toml
    from cosim.jobs import run_scenario
    from cosim.sweep import run_case

    case = tiny_study({"run.speed_kmh": [60.0]}, duration=0.03, checkpoint_every=100).cases[0]
    d = tmp_path / "case"
    run_scenario(case.scenario, d, progress=False, stop_after_steps=250)
    rec = run_case(str(d), case.case_id, dump_toml(case.scenario), case.fingerprint)
    assert rec["status"] == "finished" and rec["resumed_from_step"] == 200
    run_scenario(case.scenario, tmp_path / "alone", progress=False)
    same_results(tmp_path / "alone", d)
    # and the finished case is then returned as it is
    again = run_case(str(d), case.case_id, dump_toml(case.scenario), case.fingerprint)
    assert again["status"] == "finished" and again["results_sha256"] == rec["results_sha256"]
    assert again["finished_at"] == rec["finished_at"]  # the record on disk, not a new run


@pytest.mark.slow
def test_cli_sweep_on_its_own_local_cluster(warm_cache, tmp_path):
    """``cosim sweep`` end to end with its own LocalCluster (--workers 2 --threads 1): exit code 0,
    the summary files, and ``cosim plot-sweep`` figures; a rerun prints that nothing ran."""
    import tomllib

    from cosim.config import dump_toml

    st = tiny_study({"run.speed_kmh": [30.0, 60.0]})
    (tmp_path / "base.toml").write_text(dump_toml(st.base))
    fixed = "\n".join(f"{json_key(k)} = {toml_value(v)}" for k, v in st.fixed)
    (tmp_path / "study.toml").write_text(f'base = "base.toml"\n[set]\n{fixed}\n[axes]\n"run.speed_kmh" = [30.0, 60.0]\n')
    assert tomllib.loads((tmp_path / "study.toml").read_text())
    cmd = [sys.executable, "-m", "cosim", "sweep", str(tmp_path / "study.toml"), "--out", str(tmp_path / "o"),
           "--workers", "2", "--threads", "1", "-q"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr
    assert "2 cases run" in r.stdout and (tmp_path / "o" / "summary.nc").is_file()
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0 and "0 cases run, 2 already done" in r.stdout, r.stdout + r.stderr
    r = subprocess.run([sys.executable, "-m", "cosim", "plot-sweep", str(tmp_path / "o")], capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0 and len(list((tmp_path / "o" / "figures").glob("*.png"))) >= 10, r.stderr


def json_key(k: str) -> str:
    import json

    return json.dumps(k)


def toml_value(v) -> str:
    """A TOML value (inline tables for the mesh and the probes) for the test's study file."""
    import json

    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, bool):
        return "true" if v else "false"
    return json.dumps(v)
