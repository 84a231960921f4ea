"""`cosim export-fmu --fmi 3` next to FMI 2: validated by FMPy, round-tripped against the in-process
vehicle, units and descriptions on the variables, requirements written into the FMU and shown by
`cosim inspect-fmu`, and a clear error when the host Python lacks vpcosim or exudyn."""

from __future__ import annotations

import math
import subprocess
import sys
import zipfile

import numpy as np
import pytest

pytestmark = pytest.mark.integration
pytest.importorskip("exudyn")
pytest.importorskip("pythonfmu")
pytest.importorskip("pythonfmu3")


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    from cosim.fmu_export import export_vehicle_fmu

    d = tmp_path_factory.mktemp("export3")
    return {(v, fmi): export_vehicle_fmu(v, out=d / f"{v}_{fmi}.fmu", fmi=fmi)
            for v in ("quarter_car", "eq1168g1") for fmi in (2, 3)}


def _road(t, xy):
    n = len(xy)
    return np.full(n, 1e-3 * math.sin(30.0 * t)), np.full(n, 3e-2 * math.cos(30.0 * t))


@pytest.mark.parametrize("vehicle", ["quarter_car", "eq1168g1"])
def test_fmi3_export_validates_and_round_trips(exported, vehicle):
    """FMI 3.0 export: FMPy's validation finds nothing, and on a 1 mm / 4.8 Hz road the FMU gives the
    in-process Exudyn vehicle's contact forces and outputs to round-off (1e-12 relative / absolute),
    and the FMI 2.0 export's to the bit (the same Python arithmetic behind either API)."""
    from fmpy.validation import validate_fmu

    from cosim.fmu_export import compare_with_in_process

    runs = {}
    for fmi in (2, 3):
        path = exported[(vehicle, fmi)]
        assert validate_fmu(str(path)) == []
        r = compare_with_in_process(path, n_steps=300, surface=_road)
        assert r["max_rel_force"] <= 1e-12
        assert max(r["max_abs_output"].values()) <= 1e-12
        np.testing.assert_allclose(r["static_fmu"], r["static_ref"], rtol=1e-12)
        runs[fmi] = r
    np.testing.assert_array_equal(runs[3]["fz_fmu"], runs[2]["fz_fmu"])


@pytest.mark.parametrize("fmi", [2, 3])
def test_exported_variables_have_units_and_descriptions(exported, fmi):
    """Every Real/Float64 variable has an SI unit defined in UnitDefinitions and a description."""
    from fmpy import read_model_description

    md = read_model_description(str(exported[("eq1168g1", fmi)]))
    defined = {u.name for u in md.unitDefinitions}
    reals = [v for v in md.modelVariables if v.type in ("Real", "Float64")]
    assert len(reals) > 40
    for v in reals:
        assert v.unit in defined, (v.name, v.unit)
        assert v.description, v.name
    units = {v.name: v.unit for v in reals}
    assert (units["front_left.fz"], units["cg_az"], units["pitch"], units["front_left.damping"]) == (
        "N", "m/s2", "rad", "N.s/m")


def test_requirements_in_the_fmu_and_in_inspect(exported):
    """documentation/requirements.txt names the Python version and packages; inspect-fmu prints them."""
    from vehicle_models.fmu_inspect import inspect_fmu

    for fmi, pkg in ((2, "pythonfmu"), (3, "pythonfmu3")):
        path = exported[("quarter_car", fmi)]
        text = zipfile.ZipFile(path).read("documentation/requirements.txt").decode()
        py = f"Python: {sys.version_info.major}.{sys.version_info.minor}"
        for part in (py, "vpcosim >=", "exudyn >=", "numpy >=", f"{pkg} >="):
            assert part in text, part
        shown = inspect_fmu(path)
        assert "requirements (documentation/requirements.txt):" in shown and f"  {py}" in shown


MISSING = """
import sys
sys.modules[{module!r}] = None  # the host Python lacks it: importing it raises ImportError
from cosim.fmu_export import exported_fmu_vehicle
v = exported_fmu_vehicle({path!r})
try:
    v.initialize(0.0)
except Exception as exc:
    print("ERROR:", exc)
"""


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("module,package", [("exudyn", "exudyn"), ("cosim.fmu_slave_core", "vpcosim")])
def test_clear_error_when_the_host_lacks_vpcosim_or_exudyn(exported, fmi, module, package):
    """Real failure mode: the FMU loaded by a Python without the package (run in a subprocess). The
    instantiation error says which package the FMU needs. Measured: PythonFMU3 0.3.4's binary prints
    the slave's ImportError and then crashes the host process (SIGSEGV) when the slave module itself
    cannot be imported (vpcosim missing, FMI 3.0): there the message is on stderr, and only crash
    isolation (a worker process) can keep the host alive."""
    code = MISSING.format(module=module, path=str(exported[("quarter_car", fmi)]))
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    text = r.stdout + r.stderr
    assert f"this vpcosim vehicle FMU needs {package}" in text, text[-2000:]
    if (fmi, package) == (3, "vpcosim"):
        assert r.returncode != 0 and "ERROR:" not in r.stdout  # the PythonFMU3 crash described above
    else:
        assert "ERROR:" in r.stdout and "instantiation failed" in r.stdout, text[-2000:]
        assert "the FMU says: " in r.stdout and f"needs {package}" in r.stdout
