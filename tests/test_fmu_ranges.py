"""FMU start values checked before any work (:mod:`vehicle_models.fmu_ranges`, ``cosim.build.check_fmu_start_values``).

Real FMUs: the quarter car of ``cosim export-fmu`` (its tyre stiffness/damping ``tyre.stiffness``,
``tyre.damping`` are our ``TyreParams`` fields, ``max_substep`` its internal step) and a PythonFMU
test car whose ``modelDescription.xml`` is given ``min``/``max`` on the parameter ``ms``. The issue's
cases: a tyre stiffness of 0 and a negative substep were accepted (the first makes the tyre law
vanish, the second a step count of max(1, negative)).
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import pytest

pytest.importorskip("pythonfmu")

from fmu_helpers import build_test_fmu, quarter_car_source  # noqa: E402
from tiny_scenario import QC_CONTACT, TINY_PAVEMENT  # noqa: E402

SCENARIO = """title = "start values"
""" + TINY_PAVEMENT + """[vehicle]
kind = "fmu"
[vehicle.fmu]
path = "{fmu}"
causality = "motion"
[vehicle.fmu.start_values]
{values}
""" + QC_CONTACT + """[run]
speed_kmh = 36.0
duration = 0.01
x_start = 1.0
"""


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    from cosim.fmu_export import export_vehicle_fmu

    d = tmp_path_factory.mktemp("ranges")
    exported = export_vehicle_fmu("quarter_car", out=d / "qc.fmu")
    car = build_test_fmu(quarter_car_source("RangeQc", "motion"), "range_qc", d)
    limited = d / "limited.fmu"
    with zipfile.ZipFile(car) as zin, zipfile.ZipFile(limited, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            data = zin.read(info.filename)
            if info.filename == "modelDescription.xml":
                text = data.decode()
                old = '<ScalarVariable name="ms" valueReference="0" causality="parameter" variability="fixed">\n      <Real start="2400" />'
                assert old in text
                data = text.replace(old, old.replace('<Real start="2400" />',
                                                     '<Real start="2400" min="100" max="10000" />')).encode()
            zout.writestr(info.filename, data)
    return {"exported": exported, "limited": limited}


def _scenario(d: Path, fmu: Path, values: str) -> Path:
    p = d / "s.toml"
    p.write_text(SCENARIO.format(fmu=fmu.as_posix(), values=values))
    return p


@pytest.mark.parametrize("values, key, expect", [
    ('"tyre.stiffness" = 0.0', 'vehicle.fmu.start_values."tyre.stiffness"',
     "TyreParams.stiffness = 0.0 is outside the allowed range (0.0, 1000000000.0]"),
    ('"tyre.damping" = -5.0', 'vehicle.fmu.start_values."tyre.damping"',
     "TyreParams.damping = -5.0 is outside the allowed range [0.0, 10000000.0]"),
    ("max_substep = -1e-4", 'vehicle.fmu.start_values."max_substep"', "outside the allowed range (0, 1] s"),
])
def test_exported_fmu_start_values_outside_our_ranges_are_refused_before_any_work(tmp_path, fmus, values, key,
                                                                                   expect):
    """The mapped tyre parameters get the built-in vehicles' ranges (one definition: TyreParams); the run
    is refused before its output folder exists, naming the scenario key, the value and the range."""
    from cosim.config import ScenarioError
    from cosim.jobs import run_scenario

    out = tmp_path / "out"
    with pytest.raises(ScenarioError) as e:
        run_scenario(_scenario(tmp_path, fmus["exported"], values), out, progress=False)
    assert key in str(e.value) and expect in str(e.value), str(e.value)
    assert not out.exists()


def test_fmu_own_min_max_and_the_good_values_pass(tmp_path, fmus):
    """``ms`` has min 100, max 10000 in the (edited) modelDescription: 1e5 and 50 are refused naming that
    range, 2400 and the edges 100 and 10000 pass; in-range tyre values of the exported FMU pass too, as
    do values the check does not know (booleans, unmapped names)."""
    from cosim.build import build_vehicle
    from cosim.config import ScenarioError, load_scenario

    for bad in (1e5, 50.0):
        with pytest.raises(ScenarioError) as e:
            build_vehicle(load_scenario(_scenario(tmp_path, fmus["limited"], f"ms = {bad!r}")))
        msg = str(e.value)
        assert 'vehicle.fmu.start_values."ms"' in msg and "outside the FMU's own range [100.0, 10000.0]" in msg, msg
    for good in (100.0, 2400.0, 10000.0):
        v = build_vehicle(load_scenario(_scenario(tmp_path, fmus["limited"], f"ms = {good!r}")))
        v.terminate()
    ok = '"tyre.stiffness" = 8.0e5\n"tyre.damping" = 0.0\nmax_substep = 5e-5\nextrapolate = false'
    v = build_vehicle(load_scenario(_scenario(tmp_path, fmus["exported"], ok)))
    v.terminate()


def test_start_value_problems_unit():
    """The function alone on a hand-made description: only mapped names get our ranges (``susp.stiffness``
    of a contact we do not have is the FMU's business), several problems are all reported in order."""
    from types import SimpleNamespace as NS

    from vehicle_models.fmu_ranges import fmu_limits, start_value_problems

    typed = NS(min="0", max="2")
    md = NS(modelVariables=[
        NS(name="fl.stiffness", min=None, max=None, declaredType=None),
        NS(name="susp.stiffness", min=None, max=None, declaredType=None),
        NS(name="ratio", min=None, max=None, declaredType=typed),
    ])
    assert fmu_limits(md.modelVariables[2]) == (0.0, 2.0)
    problems = start_value_problems(md, {"fl.stiffness": 2e9, "susp.stiffness": 0.0, "ratio": 3, "x": 1.0},
                                    ["fl"])
    assert [p[0] for p in problems] == ["fl.stiffness", "ratio"]
    assert "TyreParams.stiffness = 2000000000.0" in problems[0][1]
    assert "[0.0, 2.0]" in problems[1][1]
    assert start_value_problems(md, {"fl.stiffness": float("nan")}, ["fl"])[0][1].endswith("is not a finite number")
