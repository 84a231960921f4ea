"""Scenario files: validation (property-based), did-you-mean, TOML round trip, paths.

The property-based tests break a valid scenario at random (wrong types,
out-of-range numbers, NaN/inf, unknown keys, missing required keys, typos in
key names) and require a :class:`ScenarioError` -- never another exception --
whose message names every broken dotted key. The broken-value tables below
are written from the schema in the task description, not read back from the
implementation.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from cosim.config import (
    PROBE_QUANTITIES,
    Scenario,
    ScenarioError,
    dump_toml,
    load_builtin,
    load_scenario,
    override,
    save_resolved,
    scenario_fingerprint,
    scenario_from_dict,
)

# --------------------------------------------------------------------------- valid bases
FMU_DIR = None  # set by the module fixture


def base_exudyn() -> dict:
    """A valid scenario using most of the schema (explicit layers and mesh)."""
    return {
        "title": "test scenario",
        "pavement": {
            "layers": [
                {"name": "asphalt", "thickness": 0.15, "E": 3.0e9, "E_static": 1.2e9, "nu": 0.35, "rho": 2400.0,
                 "damping_ratio": 0.03},
                {"name": "base", "thickness": 0.34, "E": 5.0e9, "nu": 0.2, "rho": 2200.0},
                {"name": "soil", "E": 8.0e7, "nu": 0.4, "rho": 1900.0},
            ],
            "damping_ratio": 0.02,
            "damping_band": [2.0, 80.0],
            "boundary": "absorbing",
            "mesh": {"length": 6.0, "width": 3.0, "h_fine": 0.2, "h_max": 0.5, "h_surface": 0.05, "h_max_z": 0.4,
                     "growth": 1.3, "fine_y": [[-1.2, -0.6], [0.6, 1.2]], "depth": 1.5},
        },
        "solver": {"dt": 0.0, "safety": 0.9, "threads": 2, "formulation": "incompatible", "energy_every": 50,
                   "health_every": 100},
        "vehicle": {"kind": "exudyn", "model": "half_truck", "preset": "eq1168g1", "load": "overload",
                    "params": {"front_spring_stiffness": 4.0e5, "rear_spring_damping": 3.0e4},
                    "tyre": {"patch_shape": "ellipse", "length_rule": "paper", "aspect": 1.2, "profile": "bowl"}},
        "run": {"speed_kmh": 60.0, "duration": 0.3, "x_start": 1.0, "lateral_offset": 0.1, "approach": 2.0},
        "road": {"roughness": "B", "seed": 7},
        "static": {"enabled": True, "tolerance": 1e-5, "max_iterations": 10},
        "probes": [
            {"name": "d0", "x": 3.0, "y": -0.9, "z": 0.0, "quantity": "uz"},
            {"name": "e_base", "x": 3.0, "y": -0.9, "z": -0.15, "quantity": "ezz", "layer": "base"},
            {"name": "e_asph", "x": 3.0, "y": 0.9, "z": -0.15, "quantity": "exx", "layer": "asphalt"},
        ],
        "output": {"sample_every": 5, "snapshot_times": [0.1, 0.2], "snapshot_planes": ["surface", "base_top"],
                   "snapshot_fields": ["uz", "sxz"], "vtk": False, "flush_seconds": 2.0},
        "checkpoint": {"every": 1000, "keep": 3},
    }


def base_fmu() -> dict:
    """A valid FMU scenario (causality force, contact mapping, start values, outputs)."""
    return {
        "title": "fmu",
        "pavement": {"layers_preset": "table1", "mesh": {"preset": "tiny"}},
        "vehicle": {
            "kind": "fmu",
            "fmu": {
                "path": "car.fmu",
                "causality": "force",
                "step_multiple": 2,
                "reference_offset_x": 0.5,
                "start_values": {"m_body": 1500.0, "n": 3, "flag": True, "mode": "linear"},
                "outputs": {"cg_z": "body.z", "cg_az": "body.az"},
                "contacts": [
                    {"name": "fl", "x_offset": 0.0, "y_offset": 0.8, "input_force": "fl.F", "output_z": "fl.z",
                     "output_vz": "fl.vz", "stiffness": 2.0e5, "damping": 500.0},
                    {"name": "fr", "x_offset": 0.0, "y_offset": -0.8, "input_force": "fr.F", "output_z": "fr.z",
                     "stiffness": 2.0e5, "damping": 500.0, "pressure": 2.5e5, "width": 0.2},
                ],
            },
        },
        "run": {"speed": 10.0, "distance": 2.0},
        "probes": [{"name": "p", "x": 2.0, "y": 0.0, "quantity": "vz"}],
    }


@pytest.fixture(scope="module", autouse=True)
def fmu_dir(tmp_path_factory):
    global FMU_DIR
    d = tmp_path_factory.mktemp("fmu")
    (d / "car.fmu").write_bytes(b"not really an fmu")
    FMU_DIR = d
    return d


def parse(d: dict) -> Scenario:
    return scenario_from_dict(d, base_dir=FMU_DIR)


BASES = {"exudyn": base_exudyn, "fmu": base_fmu}


# --------------------------------------------------------------------------- helpers
def dotted(path: tuple) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else p)
    return out


def get(d, path):
    for p in path:
        d = d[p]
    return d


def put(d, path, value):
    get(d, path[:-1])[path[-1]] = value


def leaves(d, prefix=()):
    """(path, value) of every value, tables and arrays included (not the root)."""
    items = d.items() if isinstance(d, dict) else enumerate(d)
    for k, v in items:
        p = prefix + (k,)
        yield p, v
        if isinstance(v, (dict, list)):
            yield from leaves(v, p)


def tables(d, prefix=()):
    """Paths of every table (dict), the root included."""
    if isinstance(d, dict):
        yield prefix
        for k, v in d.items():
            yield from tables(v, prefix + (k,))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            yield from tables(v, prefix + (i,))


def kind(v) -> str:
    if isinstance(v, bool):
        return "bool"
    if isinstance(v, int):
        return "int"
    if isinstance(v, float):
        return "float"
    if isinstance(v, str):
        return "str"
    if isinstance(v, dict):
        return "dict"
    return "list"


VALUES_BY_KIND = {
    "bool": st.booleans(),
    "int": st.integers(-10**6, 10**6),
    "float": st.floats(allow_nan=False, allow_infinity=False, width=64).filter(lambda x: x != int(x)),
    "str": st.text(max_size=8),
    "dict": st.dictionaries(st.sampled_from(["a", "zz"]), st.integers(), max_size=2),
    "list": st.lists(st.integers(), max_size=3),
}

# keys whose value may legitimately be of several kinds
FREE_KIND = ("vehicle.fmu.start_values.",)


def assert_names(exc: ScenarioError, *keys: str) -> None:
    msg = str(exc)
    for k in keys:
        assert k in msg, f"{k!r} not named in:\n{msg}"
    assert isinstance(exc, ValueError)
    assert exc.errors and all(isinstance(e, str) for e in exc.errors)


# --------------------------------------------------------------------------- the bases are valid
def test_bases_are_valid():
    for make in BASES.values():
        parse(make())


# --------------------------------------------------------------------------- property: wrong types
@st.composite
def wrong_type(draw, base_name=None):
    name = draw(st.sampled_from(sorted(BASES))) if base_name is None else base_name
    d = BASES[name]()
    paths = [p for p, _ in leaves(d) if not any(dotted(p).startswith(f) for f in FREE_KIND)]
    path = draw(st.sampled_from(paths))
    k = kind(get(d, path))
    bad_kinds = [x for x in VALUES_BY_KIND if x != k and not (k == "float" and x == "int")]
    # a dict entry of params is a float: ints are fine there, covered by the rule above
    value = draw(st.sampled_from(bad_kinds).flatmap(lambda bk: VALUES_BY_KIND[bk]))
    put(d, path, value)
    return d, dotted(path)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(wrong_type())
def test_wrong_types_are_reported(case):
    d, key = case
    with pytest.raises(ScenarioError) as ei:
        parse(d)
    assert_names(ei.value, key)


# --------------------------------------------------------------------------- property: NaN / inf
@st.composite
def non_finite(draw):
    name = draw(st.sampled_from(sorted(BASES)))
    d = BASES[name]()
    paths = [p for p, v in leaves(d) if kind(v) in ("float", "int") and not isinstance(v, bool)
             and not any(dotted(p).startswith(f) for f in FREE_KIND)]
    path = draw(st.sampled_from(paths))
    put(d, path, draw(st.sampled_from([math.nan, math.inf, -math.inf])))
    return d, dotted(path)


@settings(max_examples=200, deadline=None)
@given(non_finite())
def test_nan_and_inf_are_reported(case):
    d, key = case
    with pytest.raises(ScenarioError) as ei:
        parse(d)
    assert_names(ei.value, key)


# --------------------------------------------------------------------------- property: out of range
# (base, path, strategy of bad values) written from the schema
_neg = st.floats(max_value=0.0, allow_nan=False, allow_infinity=False)
_negstrict = st.floats(max_value=-1e-9, allow_nan=False, allow_infinity=False)
OUT_OF_RANGE = [
    ("exudyn", ("pavement", "layers", 0, "thickness"), _neg),
    ("exudyn", ("pavement", "layers", 1, "E"), _neg),
    ("exudyn", ("pavement", "layers", 0, "E_static"), _neg),
    ("exudyn", ("pavement", "layers", 2, "nu"), st.one_of(st.floats(max_value=-1.0, allow_infinity=False),
                                                          st.floats(min_value=0.5, allow_infinity=False))),
    ("exudyn", ("pavement", "layers", 1, "rho"), _neg),
    ("exudyn", ("pavement", "layers", 0, "damping_ratio"), st.one_of(_negstrict, st.floats(min_value=1.0, max_value=1e9))),
    ("exudyn", ("pavement", "damping_ratio"), st.one_of(_negstrict, st.floats(min_value=1.0, max_value=1e9))),
    ("exudyn", ("pavement", "damping_band", 0), _neg),
    ("exudyn", ("pavement", "damping_band"), st.tuples(st.floats(1.0, 100.0), st.floats(0.0, 1.0)).map(list)),
    ("exudyn", ("pavement", "boundary"), st.sampled_from(["absorb", "Fixed", "free", ""])),
    ("exudyn", ("pavement", "mesh", "length"), _neg),
    ("exudyn", ("pavement", "mesh", "width"), _neg),
    ("exudyn", ("pavement", "mesh", "h_fine"), _neg),
    ("exudyn", ("pavement", "mesh", "h_max_z"), _neg),
    ("exudyn", ("pavement", "mesh", "growth"), st.one_of(st.floats(max_value=0.999, allow_infinity=False),
                                                         st.floats(min_value=2.001, max_value=1e6))),
    ("exudyn", ("pavement", "mesh", "depth"), _neg),
    ("exudyn", ("pavement", "mesh", "fine_y", 0), st.tuples(st.floats(0, 1), st.floats(-1, 0)).map(list)),
    ("exudyn", ("pavement", "mesh", "fine_y", 1), st.lists(st.floats(-1, 1), min_size=3, max_size=4)),
    ("exudyn", ("solver", "dt"), _negstrict),
    ("exudyn", ("solver", "safety"), st.one_of(_neg, st.floats(min_value=1.0001, max_value=1e6))),
    ("exudyn", ("solver", "threads"), st.integers(max_value=-1)),
    ("exudyn", ("solver", "formulation"), st.sampled_from(["C3D8I", "reduced", "incompatibles"])),
    ("exudyn", ("solver", "energy_every"), st.integers(max_value=-1)),
    ("exudyn", ("vehicle", "kind"), st.sampled_from(["exudn", "FMU", "quarter-car"])),
    ("exudyn", ("vehicle", "model"), st.sampled_from(["lorry", "halftruck"])),
    ("exudyn", ("vehicle", "load"), st.sampled_from(["heavy", "overloaded"])),
    ("exudyn", ("vehicle", "tyre", "aspect"), st.one_of(st.floats(max_value=0.0499), st.floats(min_value=20.001,
                                                                                             max_value=1e9))),
    ("exudyn", ("vehicle", "tyre", "length_rule"), st.sampled_from(["paper-sqrt", "ratios", "Width"])),
    ("exudyn", ("vehicle", "tyre", "patch_shape"), st.sampled_from(["square", "circle"])),
    ("exudyn", ("run", "speed_kmh"), _negstrict),
    ("exudyn", ("run", "duration"), _neg),
    ("exudyn", ("run", "approach"), _negstrict),
    ("exudyn", ("road", "roughness"), st.sampled_from(["I", "a", "smooth"])),
    ("exudyn", ("road", "seed"), st.integers(max_value=-1)),
    ("exudyn", ("static", "tolerance"), st.one_of(_neg, st.floats(min_value=1.0, max_value=1e9))),
    ("exudyn", ("static", "max_iterations"), st.integers(max_value=0)),
    ("exudyn", ("probes", 0, "z"), st.floats(min_value=1e-9, max_value=1e9)),
    ("exudyn", ("probes", 1, "quantity"), st.sampled_from(["u_z", "e33", "szx", "S13"])),
    ("exudyn", ("probes", 2, "name"), st.sampled_from(["1abc", "a b", "", "é"])),
    ("exudyn", ("output", "sample_every"), st.integers(max_value=0)),
    ("exudyn", ("output", "flush_seconds"), _neg),
    ("exudyn", ("output", "snapshot_times", 1), _negstrict),
    ("exudyn", ("output", "snapshot_fields", 0), st.sampled_from(["u", "szz ", "S13"])),
    ("exudyn", ("checkpoint", "every"), st.integers(max_value=-1)),
    ("exudyn", ("checkpoint", "keep"), st.integers(max_value=0)),
    ("fmu", ("vehicle", "fmu", "step_multiple"), st.integers(max_value=0)),
    ("fmu", ("vehicle", "fmu", "causality"), st.sampled_from(["input", "Force"])),
    ("fmu", ("vehicle", "fmu", "contacts", 0, "stiffness"), _neg),
    ("fmu", ("vehicle", "fmu", "contacts", 1, "damping"), _negstrict),
    ("fmu", ("vehicle", "fmu", "contacts", 1, "pressure"), _neg),
    ("fmu", ("run", "speed"), _negstrict),
    ("fmu", ("run", "distance"), _neg),
]

# cross-field checks (reported only when the fields themselves are valid)
CROSS = [
    ("exudyn", ("pavement", "mesh", "h_fine"), st.floats(0.51, 10.0)),          # > h_max = 0.5
    ("exudyn", ("probes", 0, "x"), st.one_of(st.floats(-1e6, -1e-6), st.floats(6.000001, 1e6))),
    ("exudyn", ("probes", 1, "y"), st.one_of(st.floats(-1e6, -1.500001), st.floats(1.500001, 1e6))),
    ("exudyn", ("probes", 2, "z"), st.floats(-1e6, -1.500001)),                  # below the mesh depth
    ("exudyn", ("probes", 1, "z"), st.floats(-1.5, -0.4901)),                    # outside layer "base"
    ("exudyn", ("probes", 1, "layer"), st.sampled_from(["subbase", "Base", "asphlt"])),
    ("exudyn", ("output", "snapshot_times", 0), st.floats(0.30001, 1e6)),        # > duration 0.3
    ("exudyn", ("output", "snapshot_planes", 1), st.sampled_from(["base_middle", "bse_top", "natural_soil_top"])),
    ("fmu", ("run", "speed"), st.just(0.0)),                                     # distance needs speed > 0
]


@settings(max_examples=400, deadline=None)
@given(st.sampled_from(OUT_OF_RANGE + CROSS).flatmap(lambda c: st.tuples(st.just(c[0]), st.just(c[1]), c[2])))
def test_out_of_range_values_are_reported(case):
    name, path, value = case
    d = BASES[name]()
    put(d, path, value)
    with pytest.raises(ScenarioError) as ei:
        parse(d)
    key = dotted(path)
    if path[-1] == "damping_band" or path[:3] == ("pavement", "mesh", "fine_y"):
        key = dotted(path)  # the array is named (or one element of it)
    assert_names(ei.value, key)


# --------------------------------------------------------------------------- property: missing required keys
REQUIRED = [
    ("exudyn", ("run", "speed_kmh"), "run.speed"),
    ("exudyn", ("run", "duration"), "run.duration"),
    ("exudyn", ("run",), "run.speed"),
    ("exudyn", ("pavement", "layers", 0, "name"), "pavement.layers[0].name"),
    ("exudyn", ("pavement", "layers", 1, "E"), "pavement.layers[1].E"),
    ("exudyn", ("pavement", "layers", 2, "nu"), "pavement.layers[2].nu"),
    ("exudyn", ("pavement", "layers", 1, "rho"), "pavement.layers[1].rho"),
    ("exudyn", ("pavement", "layers", 1, "thickness"), "pavement.layers[1].thickness"),
    ("exudyn", ("pavement", "mesh", "h_fine"), "pavement.mesh.h_fine"),
    ("exudyn", ("pavement", "mesh", "length"), "pavement.mesh.length"),
    ("exudyn", ("probes", 0, "name"), "probes[0].name"),
    ("exudyn", ("probes", 1, "x"), "probes[1].x"),
    ("exudyn", ("probes", 2, "y"), "probes[2].y"),
    ("exudyn", ("probes", 0, "quantity"), "probes[0].quantity"),
    ("fmu", ("vehicle", "fmu"), "vehicle.fmu"),
    ("fmu", ("vehicle", "fmu", "path"), "vehicle.fmu.path"),
    ("fmu", ("vehicle", "fmu", "contacts"), "vehicle.fmu.contacts"),
    ("fmu", ("vehicle", "fmu", "contacts", 0, "x_offset"), "vehicle.fmu.contacts[0].x_offset"),
    ("fmu", ("vehicle", "fmu", "contacts", 1, "input_force"), "vehicle.fmu.contacts[1].input_force"),
    ("fmu", ("vehicle", "fmu", "contacts", 0, "stiffness"), "vehicle.fmu.contacts[0].stiffness"),
    ("fmu", ("run", "distance"), "run.duration"),
]


@pytest.mark.parametrize("name,path,key", REQUIRED, ids=[r[2] + "-" + str(i) for i, r in enumerate(REQUIRED)])
def test_missing_required_keys_are_reported(name, path, key):
    d = BASES[name]()
    del get(d, path[:-1])[path[-1]]
    with pytest.raises(ScenarioError) as ei:
        parse(d)
    assert_names(ei.value, key)
    assert "missing" in str(ei.value)


# --------------------------------------------------------------------------- property: unknown keys and typos
@st.composite
def unknown_key(draw):
    name = draw(st.sampled_from(sorted(BASES)))
    d = BASES[name]()
    paths = [p for p in tables(d) if not dotted(p).endswith(("params", "start_values", "outputs"))]
    path = draw(st.sampled_from(paths))
    t = get(d, path)
    new = draw(st.from_regex(r"[a-z][a-z0-9_]{0,10}", fullmatch=True))
    assume(new not in t)
    # a new key that happens to be a valid optional key of that table would be legal
    assume(new not in _ALL_SCHEMA_KEYS)
    t[new] = draw(st.one_of(st.integers(), st.text(max_size=4), st.booleans()))
    return d, dotted(path + (new,))


def _schema_keys() -> set[str]:
    import cosim.config as c

    out = set()
    for cls in (c.Scenario, c.PavementConfig, c.LayerConfig, c.MeshConfig, c.SolverConfig, c.VehicleConfig,
                c.TyreConfig, c.FmuConfig, c.FmuContactConfig, c.RunConfig, c.RoadConfig, c.StaticConfig,
                c.ProbeConfig, c.OutputConfig, c.CheckpointConfig):
        out |= {f.name for f in dataclasses.fields(cls)}
    return out


_ALL_SCHEMA_KEYS = _schema_keys()


@settings(max_examples=200, deadline=None)
@given(unknown_key())
def test_unknown_keys_are_reported(case):
    d, key = case
    with pytest.raises(ScenarioError) as ei:
        parse(d)
    assert_names(ei.value, key)
    assert "unknown key" in str(ei.value)


def _typo(draw, word: str) -> str:
    i = draw(st.integers(0, len(word) - 1))
    op = draw(st.sampled_from(["delete", "swap", "double", "replace"]))
    if op == "delete":
        return word[:i] + word[i + 1:]
    if op == "swap" and i < len(word) - 1:
        return word[:i] + word[i + 1] + word[i] + word[i + 2:]
    if op == "double":
        return word[:i] + word[i] * 2 + word[i:]
    c = draw(st.sampled_from("abcdefghijklmnopqrstuvwxyz_"))
    return word[:i] + c + word[i + 1:]


@st.composite
def typo_key(draw):
    name = draw(st.sampled_from(sorted(BASES)))
    d = BASES[name]()
    cands = []
    for p in tables(d):
        if dotted(p).endswith(("params", "start_values", "outputs")):
            continue
        for k in get(d, p):
            if len(k) >= 4:
                cands.append((p, k))
    path, k = draw(st.sampled_from(cands))
    t = get(d, path)
    new = _typo(draw, k)
    assume(new and new != k and new not in t and new not in _ALL_SCHEMA_KEYS)
    t[new] = t.pop(k)
    return d, dotted(path + (new,)), k


@settings(max_examples=200, deadline=None)
@given(typo_key())
def test_typos_get_a_suggestion(case):
    d, key, right = case
    with pytest.raises(ScenarioError) as ei:
        parse(d)
    assert_names(ei.value, key)
    line = next(e for e in ei.value.errors if e.startswith(key + ":"))
    m = re.search(r"did you mean '([^']+)'", line)
    assert m, line
    # the true key, or one at least as similar when the typo is ambiguous (x_offset/y_offset)
    typo = key.rsplit(".", 1)[-1]
    ratio = lambda a: difflib.SequenceMatcher(None, typo, a).ratio()  # noqa: E731
    assert m.group(1) == right or ratio(m.group(1)) >= ratio(right), line


# --------------------------------------------------------------------------- property: several at once
@st.composite
def several(draw):
    """Up to 4 independent local breakages (no cross-field checks, no nested paths)."""
    d = base_exudyn()
    n = draw(st.integers(2, 4))
    chosen = draw(st.lists(st.sampled_from([c for c in OUT_OF_RANGE if c[0] == "exudyn"]), min_size=n, max_size=n,
                           unique_by=lambda c: c[1]))
    paths = [c[1] for c in chosen]
    for a in paths:
        for b in paths:
            assume(a == b or a[:len(b)] != b)
    keys = []
    for _, path, strat in chosen:
        put(d, path, draw(strat))
        keys.append(dotted(path))
    return d, keys


@settings(max_examples=150, deadline=None)
@given(several())
def test_all_errors_are_collected(case):
    d, keys = case
    with pytest.raises(ScenarioError) as ei:
        parse(d)
    assert_names(ei.value, *keys)
    assert len(ei.value.errors) >= len(keys)


@settings(max_examples=100, deadline=None)
@given(st.one_of(st.none(), st.integers(), st.text(), st.lists(st.integers()), st.floats()))
def test_non_table_documents(doc):
    with pytest.raises(ScenarioError):
        scenario_from_dict(doc)


# --------------------------------------------------------------------------- unit tests
def test_did_you_mean_messages():
    d = base_exudyn()
    d["pavement"]["mesh"]["h_fien"] = d["pavement"]["mesh"].pop("h_fine")
    d["vehicel"] = d.pop("vehicle")
    d["solver"]["formulation"] = "incompatibel"
    with pytest.raises(ScenarioError) as ei:
        parse(d)
    msg = str(ei.value)
    assert "pavement.mesh.h_fien: unknown key (did you mean 'h_fine'?)" in msg
    assert "vehicel: unknown key (did you mean 'vehicle'?)" in msg
    assert "solver.formulation = 'incompatibel': must be one of ['incompatible', 'full'] (did you mean 'incompatible'?)" in msg
    # h_fine was renamed away: an explicit mesh then lacks its required h_fine
    assert "pavement.mesh.h_fine: missing required key" in msg
    assert len(ei.value.errors) == 4


def test_nu_one_half_gets_a_hint():
    d = base_exudyn()
    d["pavement"]["layers"][2]["nu"] = 0.5
    with pytest.raises(ScenarioError) as ei:
        parse(d)
    assert "pavement.layers[2].nu = 0.5" in str(ei.value)
    assert "incompressible" in str(ei.value) and "explicit" in str(ei.value)


def test_exactly_one_of_speed_and_duration():
    d = base_exudyn()
    d["run"]["speed"] = 16.0
    d["run"]["distance"] = 5.0
    with pytest.raises(ScenarioError) as ei:
        parse(d)
    assert "give only one of run.speed and run.speed_kmh" in str(ei.value)
    assert "give only one of run.duration and run.distance" in str(ei.value)


def test_speed_and_duration_resolved():
    s = parse(base_exudyn())
    assert s.speed_ms == pytest.approx(60 / 3.6, rel=1e-15)
    assert s.duration_s == 0.3
    s = parse(base_fmu())
    assert s.speed_ms == 10.0 and s.duration_s == pytest.approx(0.2, rel=1e-15)


def test_defaults_with_only_run():
    s = scenario_from_dict({"run": {"speed": 20.0, "duration": 0.1}})
    assert s.pavement.layers_preset == "table1" and s.pavement.layers is None
    assert s.pavement.mesh.preset == "demo"
    assert s.vehicle.kind == "exudyn" and s.vehicle.model == "truck" and s.vehicle.load == "standard"
    assert s.solver.safety == 0.9 and s.solver.dt == 0.0 and s.output.sample_every == 10
    assert s.checkpoint.every == 0 and s.checkpoint.keep == 2 and s.static.max_iterations == 20
    assert s.probes == ()
    # the defaults written out and read back are the same scenario
    assert scenario_from_dict(tomllib.loads(dump_toml(s))) == s


def test_quarter_car_kind_sets_model():
    s = scenario_from_dict({"vehicle": {"kind": "quarter_car"}, "run": {"speed": 1.0, "duration": 1.0}})
    assert s.vehicle.model == "quarter_car"
    with pytest.raises(ScenarioError, match="vehicle.model"):
        scenario_from_dict({"vehicle": {"kind": "quarter_car", "model": "truck"}, "run": {"speed": 1.0, "duration": 1.0}})


def test_fmu_table_needs_fmu_kind_and_causality_keys():
    d = base_fmu()
    d["vehicle"]["kind"] = "exudyn"
    with pytest.raises(ScenarioError, match=r"vehicle\.fmu.*kind"):
        parse(d)
    d = base_fmu()
    d["vehicle"]["fmu"]["causality"] = "motion"
    with pytest.raises(ScenarioError) as ei:
        parse(d)
    msg = str(ei.value)
    assert "vehicle.fmu.contacts[0].input_z: missing" in msg
    assert "vehicle.fmu.contacts[0].input_force: not used with causality 'motion'" in msg


def test_duplicate_names():
    d = base_exudyn()
    d["probes"][1]["name"] = "d0"
    d["pavement"]["layers"][1]["name"] = "asphalt"
    with pytest.raises(ScenarioError) as ei:
        parse(d)
    assert "probes[1].name: duplicate probe name 'd0'" in str(ei.value)
    assert "pavement.layers[1].name: duplicate layer name 'asphalt'" in str(ei.value)


def test_half_space_and_depth():
    s = parse(base_exudyn())
    # depth 1.5 m: asphalt 0.15 + base 0.34 + the half-space fills 1.01 m
    names = [n for n, _ in s.pavement.mesh_layers()]
    th = [t for _, t in s.pavement.mesh_layers()]
    assert names == ["asphalt", "base", "soil"]
    assert th[:2] == [0.15, 0.34] and th[2] == pytest.approx(1.01, rel=1e-12)
    assert s.pavement.plane_z("base_top") == -0.15
    assert s.pavement.plane_z("soil_bottom") == pytest.approx(-1.5, rel=1e-12)
    # truncation: depth 0.3 m cuts into the base and drops the soil
    s2 = override(s, {"pavement.mesh.depth": 0.3, "probes": [], "output.snapshot_planes": ["surface"]})
    assert [n for n, _ in s2.pavement.mesh_layers()] == ["asphalt", "base"]
    # no half-space: a depth beyond the layers is an error
    d = base_exudyn()
    d["pavement"]["layers"][2]["thickness"] = 0.5
    d["pavement"]["mesh"]["depth"] = 2.0
    with pytest.raises(ScenarioError, match="pavement.mesh.depth"):
        parse(d)
    # no depth and a half-space: the mesh ends at the half-space's top
    d = base_exudyn()
    del d["pavement"]["mesh"]["depth"]
    d["probes"] = d["probes"][:2]
    d["output"]["snapshot_planes"] = ["surface"]
    s3 = parse(d)
    assert s3.pavement.depth == pytest.approx(0.49, rel=1e-12)


def test_layers_resolved_with_damping():
    s = parse(base_exudyn())
    ly = s.pavement.layers
    assert ly[0].damping_ratio == 0.03 and ly[1].damping_ratio == 0.02       # explicit / inherited
    assert ly[1].E_static == ly[1].E                                          # defaulted to E
    assert s.pavement.damping == "band" and s.pavement.damping_mechanisms == 3  # defaults
    f1, f2 = s.pavement.damping_band
    # Rayleigh (option): the ratio at the two band frequencies equals the requested ratio
    mats = dataclasses.replace(s.pavement, damping="rayleigh").build_layers()
    assert [m.name for m in mats] == ["asphalt", "base", "soil"]
    for m, z in zip(mats, (0.03, 0.02, 0.02)):
        for f in (f1, f2):
            w = 2 * math.pi * f
            assert m.alpha / (2 * w) + m.beta * w / 2 == pytest.approx(z, rel=1e-12)
    # band (default): each layer's ratio over the whole band within 5 % of its own (one mechanism shape for
    # 0.03 and 0.02, fitted at their geometric mean: pavement.damping), proportional series, the given E
    # as the storage modulus at the band centre
    from pavement.damping import complex_modulus, damping_ratio

    mats = s.pavement.build_layers()
    w = 2 * math.pi * np.geomspace(f1, f2, 200)
    shapes = []
    for m, z, given in zip(mats, (0.03, 0.02, 0.02), s.pavement.layers):
        tau = np.array([t for _, t in m.prony])
        delta = np.array([g for g, _ in m.prony]) / m.g_inf
        assert m.alpha == 0 and m.beta == 0 and len(m.prony) == 3
        assert np.abs(damping_ratio(w, tau, delta) / z - 1).max() < 0.05
        wc = np.array(2 * math.pi * math.sqrt(f1 * f2))
        assert m.E_long * float(complex_modulus(wc, tau, delta).real) == pytest.approx(given.E, rel=1e-12)
        shapes.append(delta / delta.sum())
    np.testing.assert_allclose(shapes[0], shapes[1], rtol=1e-13)


def test_demo_mesh_equals_pavement_preset():
    """Reference: pavement.mesh.preset_mesh('demo') (the independent preset path); exact equality
    (without the far field's soil extension; with it, the preset's nodes are the top of the mesh and
    the extension slabs below grow geometrically into the natural soil)."""
    from pavement.mesh import EXTENSION_GROWTH, preset_mesh

    s = override(load_builtin("demo"), {"pavement.mesh.soil_extension": 0.0})
    m = s.pavement.build_mesh()
    ref = preset_mesh("demo")
    for a in ("x", "y", "z", "slab_layer"):
        np.testing.assert_array_equal(getattr(m, a), getattr(ref, a))
    assert m.layer_names == ref.layer_names
    ext = load_builtin("demo").pavement.build_mesh()  # boundary = "farfield": natural soil to 2 x 2.69 m
    np.testing.assert_array_equal(ext.x, ref.x)
    np.testing.assert_array_equal(ext.z[-ref.z.size:], ref.z)
    assert ext.depth == pytest.approx(2 * ref.depth)
    h = np.diff(ext.z[: ext.z.size - ref.z.size + 1])[::-1]  # extension slabs, top down
    assert np.all(h[1:] / h[:-1] == pytest.approx(EXTENSION_GROWTH)) and h[0] >= EXTENSION_GROWTH * ref.dz[0]
    assert ext.layer_names[ext.slab_layer[0]] == "natural_soil"


def test_demo_scenario_is_sensible():
    s = load_builtin("demo")
    assert s.vehicle.kind == "exudyn" and s.vehicle.model == "truck" and s.vehicle.preset == "eq1168g1"
    assert s.vehicle.load == "standard" and s.speed_ms == pytest.approx(60 / 3.6)
    assert s.pavement.layers_preset == "table1" and s.pavement.mesh.preset == "demo"
    assert s.pavement.mesh.x_bounds() == (0.0, 16.0)
    q = {p.quantity for p in s.probes}
    assert {"uz", "ezz", "sxz", "exx"} <= q
    for p in s.probes:
        assert -1.35 <= p.y <= 1.35 and 0 < p.x < 16
    assert set(s.output.snapshot_planes) == {"surface", "base_top"}
    assert all(0 < t <= s.duration_s for t in s.output.snapshot_times)
    # front axle (reference point) stays on the mesh; travel ~9 m
    assert s.run.x_start + s.speed_ms * s.duration_s < 16.0


def test_round_trip_demo_and_bases(tmp_path):
    for s in (load_builtin("demo"), parse(base_exudyn()), parse(base_fmu())):
        text = dump_toml(s)
        assert scenario_from_dict(tomllib.loads(text)) == s
        p = tmp_path / "resolved.toml"
        p.write_text(text, encoding="utf-8")
        assert load_scenario(p) == s
        assert scenario_fingerprint(load_scenario(p)) == scenario_fingerprint(s)
    s = load_builtin("demo")
    assert scenario_fingerprint(override(s, {"run.duration": 0.5})) != scenario_fingerprint(s)


@settings(max_examples=150, deadline=None)
@given(title=st.text(max_size=40),
       speed=st.floats(0.0, 1e3, allow_nan=False),
       safety=st.floats(1e-300, 1.0, exclude_min=False).filter(lambda x: x > 0),
       tol=st.floats(1e-300, 0.999),
       key=st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,12}", fullmatch=True),
       val=st.floats(allow_nan=False, allow_infinity=False),
       sv=st.one_of(st.text(max_size=10), st.integers(-2**63, 2**63 - 1), st.booleans(),
                    st.floats(allow_nan=False, allow_infinity=False)))
def test_round_trip_property(title, speed, safety, tol, key, val, sv):
    d = base_fmu()
    d["title"] = title
    d["run"]["speed"] = speed if speed > 0 else 1.0
    d["solver"] = {"safety": safety}
    d["static"] = {"tolerance": tol}
    d["vehicle"]["params"] = {key: val}
    d["vehicle"]["fmu"]["start_values"] = {"weird key \" \\ é": sv}
    s = parse(d)
    assert scenario_from_dict(tomllib.loads(dump_toml(s)), base_dir=FMU_DIR) == s


def test_relative_fmu_path_resolved_against_scenario_folder(tmp_path, monkeypatch):
    sdir = tmp_path / "case"
    (sdir / "models").mkdir(parents=True)
    (sdir / "models" / "car.fmu").write_bytes(b"x")
    d = base_fmu()
    d["vehicle"]["fmu"]["path"] = "models/car.fmu"
    text = dump_toml(d)
    (sdir / "scenario.toml").write_text(text, encoding="utf-8")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    s = load_scenario(Path("..") / "case" / "scenario.toml")
    assert s.vehicle.fmu.path == (sdir / "models" / "car.fmu").resolve()
    assert s.vehicle.fmu.path.is_absolute()
    # the resolved TOML holds the absolute path: it loads from anywhere
    (elsewhere / "resolved.toml").write_text(dump_toml(s), encoding="utf-8")
    assert load_scenario(elsewhere / "resolved.toml") == s


def test_missing_fmu_file(tmp_path):
    d = base_fmu()
    d["vehicle"]["fmu"]["path"] = "nope/missing.fmu"
    with pytest.raises(ScenarioError) as ei:
        scenario_from_dict(d, base_dir=tmp_path)
    assert "vehicle.fmu.path = 'nope/missing.fmu': file not found" in str(ei.value)
    assert str(tmp_path / "nope" / "missing.fmu") in str(ei.value)


def test_file_errors(tmp_path):
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(tmp_path / "absent.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[run\nspeed = 1", encoding="utf-8")
    with pytest.raises(ScenarioError, match="TOML syntax error"):
        load_scenario(bad)


def test_override_and_builtin_errors():
    s = load_builtin("demo")
    s2 = override(s, {"run.speed_kmh": None, "run.speed": 20.0, "probes[0].x": 9.0})
    assert s2.speed_ms == 20.0 and s2.probes[0].x == 9.0 and s2.probes[1] == s.probes[1]
    with pytest.raises(ScenarioError, match="run.speed"):
        override(s, {"run.speed": 20.0})          # speed_kmh still set
    with pytest.raises(ScenarioError, match="probes\\[99\\]"):
        override(s, {"probes[99].x": 1.0})
    with pytest.raises(ValueError, match="did you mean 'demo'"):
        load_builtin("dem")


def test_probe_quantities_cover_the_schema():
    assert set(PROBE_QUANTITIES) == {"uz", "ux", "uy", "vz", "exx", "eyy", "ezz", "exy", "exz", "eyz",
                                     "sxx", "syy", "szz", "sxy", "sxz", "syz"}


def test_scenario_is_frozen_and_hashable_parts():
    s = load_builtin("demo")
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.title = "x"  # type: ignore[misc]
    assert isinstance(s.vehicle.params, tuple) and isinstance(s.probes, tuple)
    assert copy.deepcopy(s) == s


def test_save_resolved_and_speed_warning(tmp_path, caplog):
    s = load_builtin("demo")
    p = save_resolved(s, tmp_path / "out" / "scenario.toml")
    assert load_scenario(p) == s
    assert scenario_fingerprint(s) in p.read_text(encoding="utf-8")
    with caplog.at_level("WARNING", logger="cosim.config"):
        scenario_from_dict({"run": {"speed": 60.0, "duration": 0.1}})
    assert "did you mean speed_kmh" in caplog.text


@pytest.mark.parametrize("boundary, solver_boundary, springs", [("absorbing", "absorbing", True),
                                                                 ("dashpots", "absorbing", False),
                                                                 ("fixed", "fixed", False)])
def test_boundary_choices_reach_the_solver(boundary, solver_boundary, springs):
    from cosim.build import build_simulation

    mesh = {"length": 9.0, "width": 4.0, "h_fine": 0.3, "h_max": 0.6, "growth": 1.4}
    s = override(load_builtin("demo"), {"pavement.boundary": boundary, "pavement.mesh": mesh, "run.x_start": 6.5,
                                        "run.duration": 0.001, "probes": [], "output.snapshot_times": []})
    sim = build_simulation(s)
    assert (sim.pavement.boundary, sim.pavement.springs) == (solver_boundary, springs)


def test_damping_keys_checked():
    """``pavement.damping`` / ``damping_mechanisms`` are validated and named; band damping's ratio range
    (the mechanism fit, pavement.damping: <= 0.25) is checked before any build, Rayleigh keeps [0, 1)."""
    for key, value in (("damping", "viscous"), ("damping_mechanisms", 0), ("damping_mechanisms", 9),
                       ("damping_mechanisms", 2.5)):
        d = base_exudyn()
        d["pavement"][key] = value
        with pytest.raises(ScenarioError) as ei:
            parse(d)
        assert_names(ei.value, f"pavement.{key}")
    d = base_exudyn()
    d["pavement"]["damping_ratio"] = 0.3
    with pytest.raises(ScenarioError) as ei:
        parse(d)
    assert_names(ei.value, "pavement.damping_ratio")
    d["pavement"]["damping"] = "rayleigh"
    assert parse(d).pavement.damping_ratio == 0.3
    d = base_exudyn()
    d["pavement"]["layers"][0]["damping_ratio"] = 0.3
    with pytest.raises(ScenarioError) as ei:
        parse(d)
    assert_names(ei.value, "pavement.layers[0].damping_ratio")
    d = base_exudyn()
    d["pavement"]["damping_mechanisms"] = 2
    assert all(len(m.prony) == 2 for m in parse(d).pavement.build_layers())
