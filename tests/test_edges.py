"""Output folders and run identity: nothing of one run is mixed into another.

Unit tests of :mod:`cosim.outdir` (fast), then the case of issue 12 end to end:
a reused ``--out`` is refused, ``--overwrite`` moves the old run aside, and a
run killed (SIGKILL) after its first checkpoint resumes to a results file equal,
variable by variable and bit for bit, to an uninterrupted run. The reference
is the uninterrupted run itself (same code, same machine): exact equality.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cosim.outdir import (
    IDENTITY,
    KEY,
    SCENARIO_RESOLVED,
    OutDirError,
    check_out_dir,
    read_identity,
    start_run_dir,
)

ROOT = Path(__file__).resolve().parents[1]
FP = "ab" * 32


def test_empty_name_and_files_are_refused(tmp_path):
    with pytest.raises(OutDirError, match="not a folder name"):
        check_out_dir("")
    with pytest.raises(OutDirError, match="not a folder name"):
        check_out_dir("  ")
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(OutDirError, match="is an existing file"):
        check_out_dir(f)
    with pytest.raises(OutDirError, match=r"lies below .*file, which is an existing file"):
        check_out_dir(f / "sub" / "out")


def test_non_empty_folder_is_refused_then_moved_aside_with_overwrite(tmp_path, caplog):
    d = tmp_path / "out"
    first = start_run_dir(d, fingerprint=FP)
    (d / "results.nc").write_bytes(b"old results")
    with pytest.raises(OutDirError, match=r"not empty .*--overwrite"):
        start_run_dir(d, fingerprint=FP)
    assert read_identity(d).run_id == first.run_id            # nothing changed by the refusal
    with caplog.at_level("WARNING", logger="cosim.outdir"):
        second = start_run_dir(d, fingerprint=FP, overwrite=True)
    aside = [p for p in tmp_path.iterdir() if p.name.startswith("out.replaced-")]
    assert len(aside) == 1 and str(aside[0]) in caplog.text
    assert (aside[0] / "results.nc").read_bytes() == b"old results"
    assert json.loads((aside[0] / IDENTITY).read_text())["run_id"] == first.run_id
    assert sorted(p.name for p in d.iterdir()) == [IDENTITY, KEY]
    assert second.run_id != first.run_id and len(second.key) == 32
    assert read_identity(d) == second
    assert (d / KEY).stat().st_mode & 0o077 == 0               # the key is private


def test_overwrite_of_the_current_folder(tmp_path, monkeypatch):
    """``--out . --overwrite`` moves the contents to a sibling ``<name>.replaced-*`` of the resolved folder."""
    d = tmp_path / "here"
    d.mkdir()
    (d / "old.txt").write_text("old")
    monkeypatch.chdir(d)
    with pytest.raises(OutDirError, match="not empty"):
        check_out_dir(".")
    start_run_dir(".", fingerprint=FP, overwrite=True)
    (aside,) = [p for p in tmp_path.iterdir() if p.name.startswith("here.replaced-")]
    assert (aside / "old.txt").read_text() == "old" and (d / IDENTITY).exists()


def test_the_users_scenario_file_in_out_is_kept(tmp_path):
    d = tmp_path / "D"
    d.mkdir()
    user = d / "scenario.toml"
    user.write_text("# my comments\n")
    check_out_dir(d, scenario_path=user)                      # the scenario being run does not count
    ident = start_run_dir(d, fingerprint=FP, scenario_path=user, overwrite=True)
    assert ident.scenario_file == SCENARIO_RESOLVED
    assert user.read_text() == "# my comments\n"
    assert not [p for p in tmp_path.iterdir() if "replaced" in p.name]   # nothing else was there to move
    other = tmp_path / "elsewhere.toml"
    other.write_text("")
    assert start_run_dir(tmp_path / "E", fingerprint=FP, scenario_path=other).scenario_file == "scenario.toml"


def test_damaged_identity(tmp_path):
    with pytest.raises(FileNotFoundError, match="no run.json"):
        read_identity(tmp_path)
    (tmp_path / IDENTITY).write_text("{not json")
    with pytest.raises(OutDirError, match="damaged run identity"):
        read_identity(tmp_path)


# ---------------------------------------------------------------------------- end to end
def _scenario_text(duration: float, x_start: float = 6.5) -> str:
    sys.path.insert(0, str(ROOT / "tests"))
    from test_coupling import SMALL_SCENARIO

    return SMALL_SCENARIO.format(duration=duration, ckpt=40).replace("x_start = 6.5", f"x_start = {x_start}")


def _cosim(*args, timeout=600):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "cosim", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, env=env)


def _run_and_kill_after_first_checkpoint(scenario: Path, out: Path, run_id_of_old: str | None) -> None:
    """``cosim run --overwrite`` killed with SIGKILL as soon as it wrote a checkpoint of its own."""
    from cosim.checkpoint import checkpoint_run_id, list_checkpoints

    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "cosim", "run", str(scenario), "--out", str(out), "-q",
                             "--overwrite"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 600
        while time.monotonic() < deadline and proc.poll() is None:
            ident = out / IDENTITY
            mine = json.loads(ident.read_text())["run_id"] if ident.exists() else None
            if mine is not None and mine != run_id_of_old:   # the new run has started (the old one moved aside)
                if any(checkpoint_run_id(p) == mine for _, p in list_checkpoints(out / "checkpoints")):
                    break
            time.sleep(0.01)
        assert proc.poll() is None, f"the run ended before it could be killed: {proc.stderr.read()}"
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
    assert not (out / "summary.json").exists()                 # killed before the end


def _same_results(a: Path, b: Path) -> None:
    from cosim.results import read_results

    x, y = read_results(a), read_results(b)
    assert set(x.variables) == set(y.variables)
    for v in x.variables:
        assert x[v].shape == y[v].shape and np.array_equal(x[v].values, y[v].values), v
    assert x.sizes["time"] > 20


@pytest.fixture(scope="module")
def reference_run(tmp_path_factory):
    """An uninterrupted ``cosim run`` of the small scenario (0.015 s, 203 steps of 7.4e-5 s with the far-field default, checkpoints every 40)."""
    base = tmp_path_factory.mktemp("ref")
    s1 = base / "s1.toml"
    s1.write_text(_scenario_text(0.015))
    r = _cosim("run", s1, "--out", base / "ref1", "-q")
    assert r.returncode == 0, r.stderr
    return s1, base / "ref1"


@pytest.mark.integration
def test_reused_out_kill_and_resume_is_complete_and_identical(tmp_path, reference_run):
    """Issue 12, case 1. A finished run (checkpoints every 40 steps up to 200) fills D. A second run into D
    is refused without --overwrite; with it the old run goes to D.replaced-*, the new run is killed after
    its own first checkpoint, and ``cosim resume D`` finishes it: results equal to the uninterrupted
    run of the same scenario (exact), status finished."""
    s1, ref1 = reference_run
    d = tmp_path / "D"
    shutil.copytree(ref1, d)                                  # D holds a finished run of the same scenario
    old_id = read_identity(d).run_id

    r = _cosim("run", s1, "--out", d, "-q")                   # reused --out: refused, nothing touched
    assert r.returncode == 2 and "not empty" in r.stderr and "--overwrite" in r.stderr
    assert read_identity(d).run_id == old_id

    _run_and_kill_after_first_checkpoint(s1, d, old_id)
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith("D.replaced-")]
    r = _cosim("resume", d, "-q")
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("finished")
    _same_results(d / "results.nc", ref1 / "results.nc")


@pytest.mark.slow
@pytest.mark.integration
def test_different_scenario_in_reused_out_with_foreign_checkpoints(tmp_path, reference_run):
    """Issue 12, case 1 with a *different* scenario whose file lies in D itself (``cosim run
    D/scenario.toml --out D --overwrite``): the user's file is untouched, the run killed after its
    first checkpoint resumes to results equal to an uninterrupted run of that scenario, although the
    (later, valid, same-named) checkpoints of another run were copied into its checkpoint folder:
    resume refuses them (signature of another run) and uses its own."""
    s1, ref1 = reference_run
    d = tmp_path / "D"
    shutil.copytree(ref1, d)
    user_text = "# the user's own comments\n" + _scenario_text(0.011, x_start=6.6)
    ref2 = tmp_path / "ref2"
    (tmp_path / "s2.toml").write_text(user_text)
    r = _cosim("run", tmp_path / "s2.toml", "--out", ref2, "-q")
    assert r.returncode == 0, r.stderr
    (d / "scenario.toml").write_text(user_text)
    _run_and_kill_after_first_checkpoint(d / "scenario.toml", d, read_identity(d).run_id)
    assert (d / "scenario.toml").read_text() == user_text
    assert read_identity(d).scenario_file == SCENARIO_RESOLVED
    for p in (ref1 / "checkpoints").iterdir():
        shutil.copy(p, d / "checkpoints" / p.name)
    r = _cosim("resume", d, "-q")
    assert r.returncode == 0, r.stderr
    assert "signature" in r.stderr
    assert (d / "scenario.toml").read_text() == user_text
    _same_results(d / "results.nc", ref2 / "results.nc")


# ---------------------------------------------------------------------------- failing writes in a real run
FSIZE_RUN = """
import resource, signal, sys
sys.path.insert(0, {root!r})
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)      # past the limit a write fails with EFBIG (no kill)
import cosim.checkpoint as ck
save = ck.save_checkpoint
def hooked(directory, step, state, *a, **k):
    p = save(directory, step, state, *a, **k)
    if step == {after}:                            # the limit hits the next write of at least {limit} bytes
        resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, resource.RLIM_INFINITY))
    return p
ck.save_checkpoint = hooked
from cosim.cli import main
sys.exit(main(["run", sys.argv[1], "--out", sys.argv[2], "-q"]))
"""


@pytest.mark.integration
@pytest.mark.parametrize("where", ["flush", pytest.param("checkpoint", marks=pytest.mark.slow)])
def test_file_size_limit_in_a_run_then_resume_is_identical(tmp_path, reference_run, where):
    """Issue 12, case 2, in a real run: after the checkpoint at step 80 a file-size limit (RLIMIT_FSIZE,
    SIGXFSZ ignored) is set. ``flush``: 1 kB, below a results part (~8 kB), so the flush before the
    checkpoint at step 120 fails. ``checkpoint``: 100 kB, above a part, below a checkpoint (~480 kB), so
    the checkpoint at 120 fails. Either way: exit status 4, one message naming the file and "file too
    large", no traceback; the results file (with its parts) holds every sample before step 80 equal to
    the uninterrupted run; and ``cosim resume`` without the limit finishes it identically (exact)."""
    from cosim.results import read_results

    s1, ref1 = reference_run
    limit = 1024 if where == "flush" else 100_000
    script = tmp_path / "child.py"
    script.write_text(FSIZE_RUN.format(root=str(ROOT), after=80, limit=limit))
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, str(script), str(s1), str(out)], capture_output=True, text=True, timeout=600,
                       env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert r.returncode == 4, r.stderr
    assert "Traceback" not in r.stderr and "file too large" in r.stderr
    named = str(out / "results.nc.parts") if where == "flush" else str(out / "checkpoints")
    assert named in r.stderr, r.stderr
    got, ref = read_results(out / "results.nc"), read_results(ref1 / "results.nc")
    n = got.sizes["time"]
    dt = float(json.loads((ref1 / "summary.json").read_text())["dt"])
    assert float(got["time"][-1]) >= 75 * dt * (1 - 1e-9)   # the samples before the checkpoint at 80 (every 5 steps)
    for v in ("time", "cg_z", "contact_force", "probe_defl"):
        assert np.array_equal(got[v].values, ref[v].values[:n]), v
    r = _cosim("resume", out, "-q")
    assert r.returncode == 0, r.stderr
    _same_results(out / "results.nc", ref1 / "results.nc")


@pytest.mark.integration
def test_hand_made_checkpoints_are_refused_with_the_entry_named(tmp_path, reference_run, capsys):
    """Issue 12, case 7: checkpoints rewritten by hand (float32 ``u``; a step counter of 10^15; a valid
    name and checksum but no signature) are refused by ``cosim resume`` with exit status 3 and a message
    naming the entry, before any stepping; the run's own checkpoint is then accepted."""
    from cosim.checkpoint import list_checkpoints, load_checkpoint, save_checkpoint
    from cosim.cli import main

    s1, ref1 = reference_run
    d = tmp_path / "D"
    shutil.copytree(ref1, d)
    (d / "summary.json").unlink()
    ident = read_identity(d)
    (step, good), *_ = [load_checkpoint(p) for _, p in list_checkpoints(d / "checkpoints")]
    own = list_checkpoints(d / "checkpoints")
    for _, p in own:
        shutil.move(p, tmp_path / p.name)

    def attempt(state, key=ident.key, expect=""):
        for q in (d / "checkpoints").iterdir():
            q.unlink()
        save_checkpoint(d / "checkpoints", step, state, run_id=ident.run_id, key=key)
        capsys.readouterr()
        rc = main(["resume", str(d), "-q"])
        err = capsys.readouterr().err
        assert rc == 3 and expect in err and "Traceback" not in err, err
        return err

    bad = dict(good, pavement=dict(good["pavement"], u=good["pavement"]["u"].astype(np.float32)))
    attempt(bad, expect="'pavement/u' has dtype float32")
    bad = dict(good, coupling=dict(good["coupling"], n=np.array(10**15)))
    attempt(bad, expect="step counters disagree")
    bad = dict(good, meta=dict(good["meta"], step=10**15))
    attempt(bad, expect="meta/step")
    attempt(good, key=None, expect="not signed")
    for q in (d / "checkpoints").iterdir():
        q.unlink()
    for _, p in own:
        shutil.move(tmp_path / p.name, p)
    assert main(["resume", str(d), "-q"]) == 0
    _same_results(d / "results.nc", ref1 / "results.nc")


# ---------------------------------------------------------------------------- the CLI error boundary
def test_cli_os_errors_give_one_line_and_exit_status(tmp_path, capsys):
    """Issue 12, case 3: --out below a read-only place (sysfs refuses even root), --out an existing file
    or below one, --out "": one message each, the documented exit status, no traceback; --debug adds it."""
    from cosim.cli import EXIT_CODES, main

    scn = tmp_path / "s.toml"
    scn.write_text(_scenario_text(0.004))
    f = tmp_path / "a_file"
    f.write_text("x")
    cases = [(["--out", "/sys/vpcosim_test/out"], 4, "file system error"),
             (["--out", str(f)], 2, "is an existing file"),
             (["--out", str(f / "below")], 2, "which is an existing file"),
             (["--out", ""], 2, "not a folder name")]
    for extra, code, msg in cases:
        capsys.readouterr()
        assert main(["run", str(scn), "-q", *extra]) == code, extra
        err = capsys.readouterr().err
        assert msg in err and "Traceback" not in err, err
        assert code in EXIT_CODES
    assert main(["run", str(scn), "-q", "--debug", "--out", "/sys/vpcosim_test/out"]) == 4
    assert "Traceback" in capsys.readouterr().err


def test_cli_memory_error_bad_fmu_and_broken_pipe(tmp_path, capsys):
    """A real MemoryError (numpy refusing 2^62 bytes) -> exit 5; FMPy's bare Exception for an FMU with an
    absolute-path entry -> exit 2 "invalid FMU"; ``cosim inspect-fmu x.fmu`` into a closed pipe -> quiet,
    exit 141. Each a single message without a traceback."""
    import zipfile

    from cosim.cli import guarded

    assert guarded(lambda: np.empty(2**62, dtype=np.uint8), False) == 5
    err = capsys.readouterr().err
    assert "out of memory" in err and err.count("\n") == 1
    md = ('<?xml version="1.0" encoding="UTF-8"?><fmiModelDescription fmiVersion="2.0" modelName="m" guid="{1}">'
          '<CoSimulation modelIdentifier="m"/><ModelVariables>'
          + "".join(f'<ScalarVariable name="x{i}" valueReference="{i}" causality="output"><Real/></ScalarVariable>'
                    for i in range(50))
          + '</ModelVariables><ModelStructure/></fmiModelDescription>')
    fmu = tmp_path / "abs.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", md)
        z.writestr("/tmp/vpcosim_absolute_entry", "x")

    def extract():
        from fmpy import extract as fx

        fx(str(fmu), unzipdir=str(tmp_path / "x"))

    assert guarded(extract, False) == 2
    err = capsys.readouterr().err
    assert err.startswith("cosim: invalid FMU:") and "Illegal path" in err and err.count("\n") == 1
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "cosim", "inspect-fmu", str(fmu)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=env)
    proc.stdout.close()                                        # like `| head` that has already exited
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141 and err == "", err


# ---------------------------------------------------------------------------- endless runs
@pytest.mark.parametrize("changes, steps", [({"solver.dt": 1e-30}, "4e+27 steps"),
                                            ({"run.speed_kmh": 0.0, "run.duration": 1e9}, "e+13 steps")])
def test_endless_runs_are_refused_with_the_estimate(tmp_path, capsys, changes, steps):
    """Issue 12, case 5: ``solver.dt = 1e-30`` (4e27 steps) and ``duration = 1e9`` s at speed 0 (2.5e13
    steps) are refused before the static solve with exit status 2, naming run.max_hours and the estimate
    (steps, dt, elements). The estimate is nominal: steps x (elements / (30 M element-steps/s per thread)
    + 1 ms); raising run.max_hours lets the run pass the check (with a warning above 1 h)."""
    from cosim.config import load_scenario, override, save_resolved
    from cosim.build import build_simulation
    from cosim.cli import main
    from cosim.runner import check_run_budget, estimate_wall_seconds

    p = tmp_path / "s.toml"
    p.write_text(_scenario_text(0.004))
    scn = override(load_scenario(p), changes)
    save_resolved(scn, tmp_path / "endless.toml")
    t0 = time.perf_counter()
    assert main(["run", str(tmp_path / "endless.toml"), "--out", str(tmp_path / "o"), "-q"]) == 2
    assert time.perf_counter() - t0 < 60                      # refused at once, not after a static solve
    err = capsys.readouterr().err
    assert "run.max_hours" in err and steps in err and "6480 elements" in err and "Traceback" not in err, err
    assert not (tmp_path / "o" / "results.nc").exists()
    sim = build_simulation(override(scn, {"run.max_hours": 1e30}))
    est = check_run_budget(sim)
    assert est == estimate_wall_seconds(sim.n_steps, 6480, sim.pavement.threads)
    assert est > 1e6 * 3600


def test_wall_time_estimate_closed_form(caplog):
    """The estimate is the stated formula (exact), the refusal threshold is run.max_hours, 1 h warns."""
    from cosim.config import ScenarioError
    from cosim.runner import check_wall_time, estimate_wall_seconds

    assert estimate_wall_seconds(1000, 3_000_000, 2) == 1000 * (3e6 / 60e6 + 1e-3)
    assert estimate_wall_seconds(1000, 0, 1, "fmu", vehicle_every=2) == pytest.approx(1000 * 1.06e-3 / 2, rel=1e-15)
    n = int(24 * 3600 / (1e6 / 30e6 + 1e-3))                  # just under 24 h on 1 thread, 1 M elements
    with caplog.at_level("WARNING", logger="cosim.runner"):
        check_wall_time(n, 1_000_000, 1, 24.0, 1e-5)
        assert "will take about 24 h" in caplog.text
        caplog.clear()
        check_wall_time(n // 30, 1_000_000, 1, 24.0, 1e-5)  # 0.8 h: no warning
        assert caplog.text == ""
    with pytest.raises(ScenarioError, match="run.max_hours = 24 h"):
        check_wall_time(n + 10, 1_000_000, 1, 24.0, 1e-5)


def test_exit_codes_are_documented_in_the_readme_and_help(capsys):
    """The README's exit-status table and ``cosim --help`` list exactly :data:`cosim.cli.EXIT_CODES`."""
    import re

    from cosim.cli import EXIT_CODES, main

    rows = re.findall(r"^  \| (\d+) \| (.+) \|$", (ROOT / "README.md").read_text(), re.M)
    assert [int(k) for k, _ in rows] == list(EXIT_CODES)
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    for k, v in EXIT_CODES.items():
        assert f"{k:>3}  {v}" in out


# ---------------------------------------------------------------------------- extreme material values
@pytest.mark.parametrize("field, value, expect", [
    ("E", 1e300, "pavement.layers[1].E = 1e+300 Pa is outside the physical range [10000, 1e+12] Pa"),
    ("E", 1e-300, "pavement.layers[1].E = 1e-300 Pa is outside"),
    ("rho", 1e-300, "pavement.layers[1].rho = 1e-300 kg/m^3 is outside the physical range [10, 30000]"),
    ("nu", 0.4999999, "pavement.layers[1].nu = 0.4999999 is above 0.499"),
])
def test_extreme_material_values_are_refused_naming_the_field(tmp_path, capsys, field, value, expect):
    """Issue 12, case 6: extreme but finite moduli, densities and a Poisson ratio near 1/2 give exit
    status 2 and a message naming the dotted field before the build (not "dt=0.0", "dt=nan" or an AMG
    failure after a minute). For nu the message states the consequence: the stable step ~1019x smaller
    than at nu = 0.35 (closed form sqrt(((1-nu)/((1+nu)(1-2nu))) / ((0.65)/(1.35*0.3))) = 1019.0)."""
    import dataclasses

    from cosim.cli import main
    from cosim.config import load_scenario, override, save_resolved

    p = tmp_path / "s.toml"
    p.write_text(_scenario_text(0.004))
    scn = load_scenario(p)
    layers = [{k: v for k, v in dataclasses.asdict(ly).items() if v is not None and v != ()}
              for ly in scn.pavement.layer_list()]
    layers[1][field] = value
    if field == "E":
        layers[1]["E_static"] = value
    bad = override(scn, {"pavement.layers_preset": None, "pavement.layers": layers})
    save_resolved(bad, tmp_path / "bad.toml")
    t0 = time.perf_counter()
    assert main(["run", str(tmp_path / "bad.toml"), "--out", str(tmp_path / "o"), "-q"]) == 2
    assert time.perf_counter() - t0 < 30
    err = capsys.readouterr().err
    assert expect in err and "Traceback" not in err, err
    if field == "nu":
        assert "1019 x smaller than at nu = 0.35" in err
    assert not (tmp_path / "o").exists()                      # refused before anything was written
    good = override(scn, {"pavement.layers_preset": None, "pavement.layers": [dict(ly) for ly in layers[:1]]
                          + [dict(layers[1], **{field: {"E": 3e9, "rho": 2000.0, "nu": 0.49}[field], "E_static": 1e9})]
                          + layers[2:]})
    from cosim.ranges import check_physical_ranges

    check_physical_ranges(good)                               # in range: accepted


def test_static_solve_memory_is_checked_before_it_starts(tmp_path):
    """The coupled static start's memory (pavement.static.estimate_memory of the method it will use:
    AMG-CG above 8000 dofs, hierarchy included) is compared with the memory left after the build:
    refused naming pavement.mesh when above 90 % of it, accepted below (the estimate itself is
    validated against measured peak RSS in pavement.static)."""
    from cosim.build import build_simulation
    from cosim.config import ScenarioError, load_scenario
    from cosim.runner import check_run_budget, check_static_memory
    from pavement.static import estimate_memory

    p = tmp_path / "s.toml"
    p.write_text(_scenario_text(0.004))
    sim = build_simulation(load_scenario(p))
    need = estimate_memory(sim.mesh, "amg-cg")
    assert 3 * sim.mesh.n_nodes > 8000 and need > 0
    assert check_static_memory(sim.mesh, available=int(need / 0.9) + 1) == need
    with pytest.raises(ScenarioError, match=r"pavement\.mesh: the static solve of the 6480 elements .*AMG hierarchy"):
        check_static_memory(sim.mesh, available=int(need / 0.9) - 1)
    with pytest.raises(ScenarioError, match="static.enabled"):
        check_run_budget(sim, available=need)
