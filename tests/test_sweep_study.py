"""Study files: expansion into cases (product / zip) and one clear error per problem.

References: the case lists are written out by hand; every error test names the exact problems
it plants and asserts that each is reported once (naming the axis or case and the dotted key)
and that nothing else is.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from cosim.config import load_builtin, override, scenario_fingerprint
from cosim.study import StudyError, builtin_studies, load_study, study_from_dict


def test_product_mode_cases_are_the_scenarios_overridden():
    """Product of 2 x 3 values: 6 cases in C order, each equal to the base overridden by hand."""
    st = study_from_dict({"base": "builtin:demo", "set": {"run.duration": 0.1, "output.snapshot_times": []},
                          "axes": {"vehicle.load": ["standard", "overload"], "road.roughness": ["A", "C", "E"]}})
    assert st.mode == "product" and st.shape == (2, 3) and st.dims == ("load", "roughness")
    expect = [(ld, r) for ld in ("standard", "overload") for r in ("A", "C", "E")]
    assert [(c.scenario.vehicle.load, c.scenario.road.roughness) for c in st.cases] == expect
    assert [c.index for c in st.cases] == [(i, j) for i in range(2) for j in range(3)]
    ref = override(load_builtin("demo"), {"run.duration": 0.1, "output.snapshot_times": [], "vehicle.load": "overload", "road.roughness": "C"})
    assert st.cases[4].scenario == ref and st.cases[4].fingerprint == scenario_fingerprint(ref)
    assert st.cases[4].case_id == "load-overload_roughness-C"
    assert len({c.case_id for c in st.cases}) == 6


def test_zip_mode_pairs_values_and_allows_repeats_within_an_axis():
    st = study_from_dict({"base": "builtin:demo", "mode": "zip",
                          "axes": {"run.speed_kmh": [30.0, 30.0, 60.0], "vehicle.load": ["standard", "overload", "standard"]}})
    assert st.shape == (3,) and st.dims == ("case",)
    assert [(c.scenario.run.speed_kmh, c.scenario.vehicle.load) for c in st.cases] == [
        (30.0, "standard"), (30.0, "overload"), (60.0, "standard")]


def test_unset_and_set_apply_to_the_base(tmp_path):
    """``unset`` removes a key (so an axis can use its alternative), ``[set]`` fixes keys; a base file
    is resolved relative to the study file."""
    (tmp_path / "sub").mkdir()
    base = tmp_path / "base.toml"
    base.write_text('[run]\nspeed_kmh = 60.0\nduration = 0.2\n')
    study = tmp_path / "sub" / "study.toml"
    study.write_text('base = "../base.toml"\nunset = ["run.duration"]\n[set]\n"run.x_start" = 6.0\n'
                     '[axes]\n"run.distance" = [1.0, 2.0]\n')
    st = load_study(study)
    assert [c.scenario.run.distance for c in st.cases] == [1.0, 2.0]
    assert all(c.scenario.run.duration is None and c.scenario.run.x_start == 6.0 for c in st.cases)


def test_bad_study_one_error_per_problem():
    """Six planted problems, six errors: an unknown top-level key, an empty axis, a repeated value, a
    value of the wrong type, a value out of range and an unknown scenario key (reported once for its
    axis although it has two values). The valid axis values make no error."""
    with pytest.raises(StudyError) as ei:
        study_from_dict({"base": "builtin:demo", "mdoe": "zip",
                         "axes": {"run.speed_kmh": [30.0, "fast", -5.0], "vehicle.load": [],
                                  "road.seed": [1, 1], "road.roughnes": ["A", "B"]}})
    errs = ei.value.errors
    assert len(errs) == 6, errs
    one = lambda *words: sum(all(w in e for w in words) for e in errs) == 1  # noqa: E731
    assert one("mdoe", "did you mean 'mode'")
    assert one('axes."vehicle.load"', "empty")
    assert one('axes."road.seed"', "repeated")
    assert one('axes."run.speed_kmh"[1]', "'fast'", "run.speed_kmh", "string")
    assert one('axes."run.speed_kmh"[2]', "-5.0", ">= 0")
    assert one('axes."road.roughnes"', "unknown key", "roughness")


def test_bad_combination_names_the_case():
    """A value that clashes with the base alone is reported per value; values valid alone but not
    together (a snapshot time beyond that case's duration) are reported per case, naming the case id
    and the dotted key."""
    with pytest.raises(StudyError) as ei:
        study_from_dict({"base": "builtin:demo", "mode": "zip",
                         "axes": {"run.speed": [10.0, 20.0], "run.x_start": [6.0, 7.0]}})
    # run.speed alone already clashes with the base's speed_kmh: reported per value, not per case
    assert all("run.speed" in e for e in ei.value.errors) and len(ei.value.errors) == 2
    ok = study_from_dict({"base": "builtin:demo", "mode": "zip",
                          "axes": {"run.duration": [0.1, 0.2], "output.snapshot_times": [[0.05], [0.15]]}})
    assert len(ok.cases) == 2  # each snapshot time within its own run: valid
    with pytest.raises(StudyError) as ei:
        study_from_dict({"base": "builtin:demo", "mode": "zip",
                         "axes": {"run.duration": [0.1, 0.2], "output.snapshot_times": [[0.15], [0.05]]}})
    (e,) = ei.value.errors
    assert e.startswith("case duration-0.1_snapshot_times-") and "output.snapshot_times" in e


def test_structural_errors():
    cases = [
        ({"axes": {"run.speed_kmh": [1.0]}}, ["base: required"]),
        ({"base": "builtin:nope", "axes": {"run.speed_kmh": [1.0]}}, ["base:", "nope"]),
        ({"base": "missing.toml", "axes": {"run.speed_kmh": [1.0]}}, ["base:", "not found"]),
        ({"base": "builtin:demo"}, ["axes: required"]),
        ({"base": "builtin:demo", "axes": {}}, ["axes: empty"]),
        ({"base": "builtin:demo", "axes": {"run.speed_kmh": 5.0}}, ['axes."run.speed_kmh"', "expected an array"]),
        ({"base": "builtin:demo", "mode": "grid", "axes": {"run.speed_kmh": [1.0]}}, ["mode:", "product"]),
        ({"base": "builtin:demo", "mode": "zip", "axes": {"run.speed_kmh": [1.0, 2.0], "road.seed": [1]}},
         ["zip mode needs axes of equal length"]),
        ({"base": "builtin:demo", "mode": "zip", "axes": {"run.speed_kmh": [1.0, 1.0]}}, ["zip cases 0 and 1 are equal"]),
        ({"base": "builtin:demo", "set": {"run.speed_kmh": 5.0}, "axes": {"run.speed_kmh": [1.0]}},
         ["also given in [set]"]),
        ({"base": "builtin:demo", "set": {"run.sped": 5.0}, "axes": {"run.speed_kmh": [1.0]}},
         ["set:", "run.sped", "unknown key"]),
    ]
    for data, words in cases:
        with pytest.raises(StudyError) as ei:
            study_from_dict(data)
        assert len(ei.value.errors) == 1, (data, ei.value.errors)
        assert all(w in ei.value.errors[0] for w in words), (data, ei.value.errors)


def test_shipped_studies_validate():
    """The shipped studies load (every case validated): the paper's speed study and the roughness study."""
    assert {"speed", "roughness"} <= set(builtin_studies())
    sp = load_study("speed")
    assert sp.shape == (5, 2) and sp.dims == ("speed_kmh", "load")
    assert [a.values for a in sp.axes] == [(5.0, 30.0, 60.0, 90.0, 120.0), ("standard", "overload")]
    ro = load_study("roughness")
    assert ro.shape == (5, 3) and [a.values for a in ro.axes] == [("A", "B", "C", "D", "E"), (0, 1, 2)]


@pytest.mark.integration
def test_cli_bad_study_exit_code_and_no_traceback(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('base = "builtin:demo"\nmode = "product"\nworkers = 3\n[axes]\n'
                 '"run.speed_kmh" = [30.0, "x"]\n"vehicle.load" = []\n')
    r = subprocess.run([sys.executable, "-m", "cosim", "sweep", str(p), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert "invalid study" in r.stderr and "3 errors" in r.stderr
    assert "workers: unknown key" in r.stderr and '"vehicle.load": empty' in r.stderr and "'x'" in r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "o").exists()  # nothing ran, nothing was written


def test_local_cluster_plan_respects_the_cores():
    """workers x threads <= cores: two numba threads per case by default, threads filling the cores
    when there are fewer cases than workers; an over-subscription names both options."""
    from cosim.sweep import plan_local_cluster

    assert plan_local_cluster(10, cores=2) == (1, 2)
    assert plan_local_cluster(10, cores=16) == (8, 2)
    assert plan_local_cluster(3, cores=16) == (3, 5)
    assert plan_local_cluster(10, cores=1) == (1, 1)
    assert plan_local_cluster(10, workers=2, cores=2) == (2, 1)
    assert plan_local_cluster(10, threads=1, cores=2) == (2, 1)
    with pytest.raises(ValueError, match=r"--workers 2 x --threads 2 = 4 exceeds the 2 cores"):
        plan_local_cluster(10, workers=2, threads=2, cores=2)
    with pytest.raises(ValueError, match=r"--workers: must be an integer >= 1"):
        plan_local_cluster(10, workers=0, cores=2)


def test_set_overrides_fix_a_key_in_every_case_and_refuse_an_axis(tmp_path):
    """``cosim sweep --set``: the value lands in every case (each case equal to the base overridden by
    hand) and replaces the file's own [set] value; a key that is an axis is refused by name."""
    study = tmp_path / "s.toml"
    study.write_text('base = "builtin:demo"\n[set]\n"road.roughness" = "A"\n"run.duration" = 0.1\n"output.snapshot_times" = []\n'
                     '[axes]\n"vehicle.load" = ["standard", "overload"]\n')
    st = load_study(study, {"road.roughness": "C", "road.seed": 4})
    assert [c.scenario.road.roughness for c in st.cases] == ["C", "C"]
    assert all(c.scenario.road.seed == 4 for c in st.cases)
    ref = override(load_builtin("demo"), {"road.roughness": "C", "road.seed": 4, "run.duration": 0.1, "output.snapshot_times": [],
                                          "vehicle.load": "overload"})
    assert st.cases[1].scenario == ref
    with pytest.raises(StudyError, match=r"--set vehicle\.load: is an axis of the study"):
        load_study(study, {"vehicle.load": "overload"})
    with pytest.raises(StudyError, match=r"road\.roughness"):  # validated like the file's [set]
        load_study(study, {"road.roughness": "Z"})
    assert load_study("speed", {"road.roughness": "B"}).cases[0].scenario.road.roughness == "B"


def test_a_second_sweep_on_a_busy_folder_is_refused(tmp_path):
    """Two sweeps on one folder would run the same cases twice: while another process holds the
    folder's lock, run_study refuses before touching it, naming the holder; the lock dies with its
    process (a killed sweep leaves no stale lock)."""
    from cosim.sweep import LOCK, StudyBusyError, run_study, study_lock

    out = tmp_path / "o"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", (
        "import sys, time; from pathlib import Path; from cosim.sweep import study_lock\n"
        f"with study_lock(Path({str(out)!r})):\n    print('held', flush=True); time.sleep(60)\n")],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        st = study_from_dict({"base": "builtin:demo", "set": {"run.duration": 0.01, "output.snapshot_times": []},
                              "axes": {"vehicle.load": ["standard", "overload"]}})
        with pytest.raises(StudyBusyError, match=rf"another sweep is running on this folder \(host .*, pid {holder.pid}\)"):
            run_study(st, out, progress=False)
        assert sorted(p.name for p in out.iterdir()) == ["cases", LOCK]  # nothing written
        assert not any((out / "cases").iterdir())
    finally:
        holder.kill()
        holder.wait()
    with study_lock(out):  # free again once the holder died
        pass
