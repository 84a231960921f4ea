"""FMU crash isolation (``[vehicle.fmu] isolate = true``, :mod:`vehicle_models.fmu_worker`).

Real damaged FMUs, built with PythonFMU (:mod:`fmu_helpers`) or ``cosim export-fmu`` and then damaged:
a slave that calls ``os.abort()`` or ``os._exit(3)`` at its 60th coupled ``doStep`` (mid-run), a slave
module that raises at import, an exported FMU whose slave resource is missing (SIGSEGV when loaded in
process). Each must end ``cosim run`` with one line, exit status 2 ("invalid FMU"), the signal or
status named, no ``vpcosim_fmu_*`` folder left in the temporary directory (a private ``TMPDIR`` per
test, so other runs on the machine cannot interfere) and the results flushed before the crash
readable. An isolated vehicle must give the in-process vehicle's results bit for bit (the same
float64 numbers cross the socket), and a checkpointed isolated run must resume bit-identical.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pythonfmu")

from fmu_helpers import CAR_A, build_test_fmu, quarter_car_source  # noqa: E402
from tiny_scenario import QC_CONTACT, TINY_PAVEMENT  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
G = 9.81
#: the test car at rest on z = 0 (zu0, zs0 of its static equilibrium): it settles within one window
ZU0 = -(CAR_A["ms"] + CAR_A["mu"]) * G / CAR_A["kt"]
ZS0 = ZU0 - CAR_A["ms"] * G / CAR_A["ks"]
CRASH_AT = 60  # the crashing FMUs end their process at their 60th coupled step

SCENARIO = """title = "isolated FMU"
""" + TINY_PAVEMENT + """[solver]
dt = 2.0e-5
[vehicle]
kind = "fmu"
[vehicle.fmu]
path = "{fmu}"
causality = "motion"
isolate = {isolate}
settle_step = 1.0e-3
[vehicle.fmu.start_values]
zs0 = {zs0!r}
zu0 = {zu0!r}
{extra}
[vehicle.fmu.outputs]
cg_z = "cg_z"
wheel_z = "wheel_z"
""" + QC_CONTACT + """[run]
speed_kmh = 36.0
duration = {duration}
x_start = 1.0
[output]
sample_every = 5
flush_seconds = 1000.0
[checkpoint]
every = 20
"""


def crash_source(class_name: str, how: str) -> str:
    """The test quarter car that ends its process at doStep number ``crash_at`` (``abort`` or ``exit``)."""
    src = quarter_car_source(class_name, "motion", crash_at=1e9)
    act = "os.abort()" if how == "abort" else "os._exit(3)"
    marker = "        self.n_steps += 1\n"
    assert marker in src
    # count the coupled steps only (the scenario's dt, 2e-5 s; it settles with settle_step = 1e-3 s)
    src = src.replace(marker, marker + "        self.n_coupled = getattr(self, 'n_coupled', 0) + (step_size < 5e-4)\n"
                      f"        if self.n_coupled == int(self.crash_at):\n            {act}\n")
    return "import os\n" + src


def _rewrite(src: Path, dst: Path, edit) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            data = edit(info.filename, zin.read(info.filename))
            if data is not None:
                zout.writestr(info.filename, data)
    return dst


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    d = tmp_path_factory.mktemp("iso_fmus")
    good = build_test_fmu(quarter_car_source("IsoQc", "motion"), "iso_qc", d)
    out = {"good": good}
    for how in ("abort", "exit"):
        out[how] = build_test_fmu(crash_source(f"IsoCrash{how.title()}", how), f"iso_crash_{how}", d)
    # the slave module raises when the FMU imports it (a damaged resource, not a build failure)
    out["import"] = _rewrite(good, d / "raising.fmu", lambda name, data: (
        b"raise RuntimeError('this slave is broken at import')\n" + data if name == "resources/iso_qc.py" else data))
    from cosim.fmu_export import export_vehicle_fmu

    exported = export_vehicle_fmu("quarter_car", out=d / "qc_exported.fmu")
    out["exported"] = exported
    out["noslave"] = _rewrite(exported, d / "noslave.fmu", lambda name, data: (
        None if name == "resources/vpcosim_vehicle_slave.py" else data))
    return out


def write_scenario(d: Path, fmu: Path, *, isolate: bool = True, duration: float = 0.0016, crash: bool = False,
                   name: str = "iso.toml") -> Path:
    extra = f"crash_at = {CRASH_AT}" if crash else ""
    p = d / name
    p.write_text(SCENARIO.format(fmu=fmu.as_posix(), isolate=str(isolate).lower(), zs0=ZS0, zu0=ZU0, extra=extra,
                                 duration=duration))
    return p


def _env(tmp: Path) -> dict:
    env = dict(os.environ, TMPDIR=str(tmp), NUMBA_NUM_THREADS="1")
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    return env


def _leftovers(tmp: Path) -> list[str]:
    return sorted(p.name for p in tmp.glob("vpcosim_fmu*"))


def _results(out: Path):
    from cosim.results import read_results

    return read_results(out / "results.nc")


@pytest.mark.integration
def test_isolated_run_equals_in_process_run_and_resumes_identically(tmp_path, fmus, monkeypatch):
    """The same scenario with ``isolate = true`` and ``false`` gives bit-identical results (the same float64
    numbers cross the socket; the FMU's own arithmetic is the same); an isolated run stopped after its
    checkpoint at step 40 and resumed gives the uninterrupted run's results bit for bit; the worker's
    temporary folder is gone after each run."""
    from cosim.jobs import resume_run, run_scenario

    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr("tempfile.tempdir", str(tmp))
    runs = {}
    for iso in (False, True):
        scn = write_scenario(tmp_path, fmus["good"], isolate=iso, name=f"s{int(iso)}.toml")
        s = run_scenario(scn, tmp_path / f"run{int(iso)}", progress=False)
        assert s.status == "finished" and s.steps == 80
        runs[iso] = _results(tmp_path / f"run{int(iso)}")
    import gc

    gc.collect()  # the in-process FmuVehicle's extracted copy goes with the object
    assert _leftovers(tmp) == []
    a, b = runs[False], runs[True]
    assert a.sizes["time"] == b.sizes["time"] == 17
    for v in ("contact_force", "cg_z", "wheel_z", "surface_z"):
        assert np.array_equal(a[v].values, b[v].values), v
    assert np.ptp(b["contact_force"].values) > 0  # the tyre force does vary (the pavement drops under it)

    scn = write_scenario(tmp_path, fmus["good"], isolate=True, name="s_resume.toml")
    out = tmp_path / "resumed"
    s = run_scenario(scn, out, progress=False, stop_after_steps=50)  # checkpoints at 20, 40
    assert s.status == "stopped"
    s = resume_run(out, progress=False)
    assert s.status == "finished" and s.steps == 80
    c = _results(out)
    for v in ("contact_force", "cg_z", "wheel_z", "surface_z"):
        assert np.array_equal(c[v].values, b[v].values), v
    gc.collect()
    assert _leftovers(tmp) == []


@pytest.mark.integration
@pytest.mark.parametrize("kind, expect", [
    ("abort", "SIGABRT"),
    ("exit", "exited with status 3"),
    ("import", "instantiation failed"),  # in process this aborted the run 1 time in 7 (heap corruption)
    ("noslave", "SIGSEGV"),
])
def test_crashing_fmu_gives_one_line_exit_2_no_temp_folder_and_readable_results(tmp_path, fmus, kind, expect):
    """``cosim run`` of a damaged FMU under isolation: exit status 2, one line naming the FMU and what
    happened (the signal, the exit status or the slave's own error), no traceback, no temporary folder
    left; a crash mid-run keeps every sample up to the crash (steps 0, 5, ..., 55 of the crash at the
    60th coupled step, equal to the good FMU's) and the checkpoints of steps 20 and 40."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    midrun = kind in ("abort", "exit")
    fmu = fmus[kind] if kind != "noslave" else fmus["noslave"]
    scn = write_scenario(tmp_path, fmu, crash=midrun, duration=0.0016)
    if kind == "noslave":  # the exported FMU's own variables (the quarter car of cosim export-fmu)
        text = scn.read_text().replace("zs0 = ", "# zs0 = ").replace("zu0 = ", "# zu0 = ")
        scn.write_text(text.replace('wheel_z = "wheel_z"', 'wheel_z = "unsprung_z"'))
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "cosim", "run", str(scn), "--out", str(out), "-q"],
                       capture_output=True, text=True, timeout=300, env=_env(tmp))
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("cosim:")]
    assert len(lines) == 1 and lines[0].startswith("cosim: invalid FMU:"), r.stderr
    assert expect in lines[0], lines[0]
    assert "Traceback" not in r.stderr
    assert _leftovers(tmp) == [], _leftovers(tmp)
    if midrun:
        assert "the FMU worker process" in lines[0] and "doStep" in lines[0]
        ds = _results(out)
        steps = np.rint(ds["time"].values / float(ds.attrs["dt"])).astype(int)
        assert list(steps) == list(range(0, 60, 5))
        assert np.isfinite(ds["contact_force"].values).all()
        ckpts = sorted(p.name for p in (out / "checkpoints").glob("*.npz"))
        assert len(ckpts) == 2, ckpts


def _wait_for(pred, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.05)
    return False


@pytest.mark.integration
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL])
def test_signals_to_the_run_leave_no_temp_folder(tmp_path, fmus, sig):
    """A long isolated run, once it wrote its first checkpoint (step 20: samples 0-15 flushed), is stopped by
    SIGINT (Ctrl-C: exit 130, results kept), SIGTERM (exit 143, the same path) or
    SIGKILL of the parent only (the worker sees its socket close and removes the folder itself): the
    worker process ends and no ``vpcosim_fmu_*`` folder is left."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    scn = write_scenario(tmp_path, fmus["good"], duration=0.15)  # 7500 steps, the longest the 3 m mesh allows
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "cosim", "run", str(scn), "--out", str(out), "-q"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(tmp))
    try:
        assert _wait_for(lambda: proc.poll() is not None or any((out / "checkpoints").glob("*.npz")), 240)
        assert proc.poll() is None, proc.stderr.read()
        folders = list(tmp.glob("vpcosim_fmu_iso_*"))
        assert len(folders) == 1
        pid_file = folders[0] / "worker.pid"
        worker = int(pid_file.read_text())
        proc.send_signal(sig)
        rc = proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    expect = {signal.SIGINT: 130, signal.SIGTERM: 143, signal.SIGKILL: -9}[sig]
    assert rc == expect, proc.stderr.read()
    assert _wait_for(lambda: not _alive(worker), 30), "the worker outlived its parent"
    assert _wait_for(lambda: _leftovers(tmp) == [], 10), _leftovers(tmp)
    if sig != signal.SIGKILL:  # stopped like Ctrl-C: everything sampled up to the stop is flushed
        import json

        info = json.loads((out / "summary.json").read_text())
        assert info["status"] == "interrupted"
        n = int(info["steps"])
        size = _results(out).sizes["time"]
        # samples at steps 0, 5, ... <= n (the one at n itself only if the stop came after its exchange)
        assert n // 5 <= size <= n // 5 + 1 and size >= 4, (n, size)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie of an exited child is not alive
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] != "Z"
    except OSError:
        return False


def test_worker_killed_between_calls_is_an_fmu_error_naming_the_signal(tmp_path, fmus, monkeypatch):
    """The worker killed from outside (SIGKILL) while the parent waits: the next call raises FmuError naming
    SIGKILL, the temporary folder is gone, and every later call repeats the error instead of hanging."""
    from vehicle_models.fmu_description import FmuError
    from vehicle_models.fmu_vehicle import ContactMap
    from vehicle_models.fmu_worker import IsolatedFmuVehicle

    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr("tempfile.tempdir", str(tmp))
    v = IsolatedFmuVehicle(fmus["good"], causality="motion",
                           contacts=[ContactMap("tyre", input_z="tyre.z", input_vz="tyre.vz", output_force="tyre.fz")],
                           outputs={"cg_z": "cg_z"}, start_values={"zs0": ZS0, "zu0": ZU0})
    v.initialize(0.0)
    f = v.static_equilibrium(np.zeros(1))
    # closed form: the car at rest carries (ms + mu) g; the settling found it within settle_tol = 1e-9
    assert f[0] == pytest.approx((CAR_A["ms"] + CAR_A["mu"]) * G, rel=1e-9)
    assert _leftovers(tmp) != []
    os.kill(v.worker_pid, signal.SIGKILL)
    with pytest.raises(FmuError, match="SIGKILL"):
        for i in range(100):  # the death shows at the first call that needs an answer
            v.set_surface_motion(np.zeros(1), np.zeros(1))
            v.contact_forces()
            v.step(i * 1e-3, 1e-3)
    assert _leftovers(tmp) == []
    with pytest.raises(FmuError, match="SIGKILL"):
        v.outputs()
    v.terminate()
