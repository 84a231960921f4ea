"""The README is a promise: its code blocks run as written.

Every fenced block is found and every line of it is accounted for:

* ``cosim`` command lines that are quick run **as written** (``cosim layered``, ``cosim presets``);
* command lines with placeholders (``SCENARIO.toml``, ``DIR``, ``vehicle.fmu``) are checked for the
  subcommand and every option they use against that subcommand's ``--help``;
* ``cosim run`` / ``cosim demo`` lines on real files are checked as far as CI time allows: the scenario,
  with the line's ``--set`` overrides, must pass every check of a run (``build_simulation``) - what made
  the README's 80 km/h example fail - and the runs themselves are the slow tests;
* the Python block runs as written in the slow test; in the default suite it runs with ``run_scenario``
  replaced by the checks a run makes before any work;
* lines that cannot run here (``pip install``, the test suite itself, benchmarks) are listed in
  ``NOT_RUN`` with the reason, and a line that falls in no class fails the test, so a new README line
  forces a decision.
"""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"

NOT_RUN = {
    "pip install": "installs from the network (the test environment is the installed package)",
    "python -m pytest": "the test suite itself",
    "python benchmarks/": "benchmark, minutes (run by hand; see benchmarks/)",
}
RUN_AS_WRITTEN = ("cosim layered ", "cosim presets")
PLACEHOLDERS = re.compile(r"\b(SCENARIO\.toml|DIR|vehicle\.fmu)\b")
LONG_EXAMPLES = {"python examples/paraview_fields.py": "tests/test_readme.py::test_paraview_example_as_written (slow)"}


def blocks(lang: str) -> list[str]:
    text = README.read_text()
    return re.findall(rf"^```{lang}\n(.*?)^```", text, flags=re.S | re.M)


def shell_lines() -> list[str]:
    out = []
    for b in blocks("bash"):
        for line in b.splitlines():
            cmd = line.split("  #")[0].strip()
            if cmd:
                out.append(cmd)
    return out


def _cosim(args: list[str], timeout=300, cwd=None):
    return subprocess.run([sys.executable, "-m", "cosim", *args], capture_output=True, text=True, timeout=timeout,
                          cwd=cwd)


#: Python blocks that cannot run here, by their first line, with the reason (the rest must run)
NOT_RUN_PYTHON = {
    "from cosim.sweep import run_study": "a study file and an output folder named by placeholders "
                                         "(tests/test_sweep.py runs run_study on real studies)",
    "from dask_jobqueue import SLURMCluster": "needs a Slurm cluster",
}


def runnable_python() -> list[str]:
    return [b for b in blocks("python") if not any(b.startswith(k) for k in NOT_RUN_PYTHON)]


def test_readme_has_the_blocks():
    assert len(runnable_python()) == 1
    assert len(blocks("python")) == 1 + sum(any(b.startswith(k) for b in blocks("python")) for k in NOT_RUN_PYTHON)
    assert len(shell_lines()) >= 15


def test_every_shell_line_is_accounted_for():
    for line in shell_lines():
        if any(line.startswith(k) for k in NOT_RUN) or any(line.startswith(k) for k in LONG_EXAMPLES):
            continue
        assert line.startswith("cosim "), f"README line in no class of tests/test_readme.py: {line!r}"


@pytest.mark.parametrize("line", [ln for ln in shell_lines() if ln.startswith("cosim ")])
def test_cosim_line(line, tmp_path):
    args = shlex.split(line)[1:]
    if line.startswith(RUN_AS_WRITTEN):
        r = _cosim(args, cwd=tmp_path)
        assert r.returncode == 0, (line, r.stderr)
        assert r.stdout.strip()
        return
    sub = [a for a in args if not a.startswith("-")][0]
    h = _cosim([sub, "--help"])
    assert h.returncode == 0, (line, h.stderr)
    for opt in re.findall(r"(?<![\w-])(--?[A-Za-z][\w-]*)", line):
        assert opt in h.stdout, f"{line!r}: option {opt} is not in `cosim {sub} --help`"
    if sub in ("run", "demo", "static") and not PLACEHOLDERS.search(line):
        _check_scenario_line(sub, args)


def _check_scenario_line(sub: str, args: list[str]) -> None:
    """The scenario of a README run line, with its --set overrides, passes every check of a run."""
    from cosim.build import build_simulation
    from cosim.cli import build_parser, load_with_overrides
    from cosim.config import load_builtin

    ns = build_parser().parse_args([sub, *args[1:]] if args[0] == sub else args)
    src = load_builtin("demo") if sub == "demo" else ROOT / ns.scenario
    build_simulation(load_with_overrides(src, ns.set))


def _exec_python_block(tmp_path, monkeypatch, run_scenario=None):
    import cosim.jobs

    if run_scenario is not None:
        monkeypatch.setattr(cosim.jobs, "run_scenario", run_scenario)
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    exec(compile(runnable_python()[0], "README.md", "exec"), ns)  # noqa: S102 - the README's own code
    return ns


def test_python_block_passes_every_check_of_a_run(tmp_path, monkeypatch):
    """The Python example as written, with run_scenario replaced by what a run checks before any work
    (mesh, memory, the vehicle's path for the whole run, time step): the 80 km/h run fits the mesh."""
    from cosim.build import build_simulation
    from cosim.runner import RunSummary

    seen = []

    def checked(scn, out_dir, **kw):
        sim = build_simulation(scn)
        seen.append((scn, out_dir, sim.n_steps))
        return RunSummary(steps=sim.n_steps, time=0.0, wall=0.0, status="checked")

    ns = _exec_python_block(tmp_path, monkeypatch, checked)
    scn, out_dir, n = seen[0]
    assert scn.run.speed_kmh == 80.0 and out_dir == "run80" and n > 0 and ns["summary"].status == "checked"


@pytest.mark.slow
def test_python_block_as_written(tmp_path, monkeypatch):
    """The Python example runs to the end (several minutes: 0.4 s on the demo mesh) and writes results.nc."""
    ns = _exec_python_block(tmp_path, monkeypatch)
    assert ns["summary"].status == "finished"
    assert (tmp_path / "run80" / "results.nc").exists()


@pytest.mark.slow
def test_paraview_example_as_written(tmp_path):
    """`python examples/paraview_fields.py` as in the README (about a minute)."""
    line = next(ln for ln in shell_lines() if ln.startswith("python examples/paraview_fields.py"))
    args = shlex.split(line)[2:]
    args = [str(tmp_path / a) if a in ("paraview-demo", "docs/vtk_ezz_section.png") else a for a in args]
    r = subprocess.run([sys.executable, str(ROOT / "examples" / "paraview_fields.py"), *args], capture_output=True,
                       text=True, timeout=1200, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "paraview-demo" / "fields.pvd").exists() and (tmp_path / "docs" / "vtk_ezz_section.png").exists()
