"""Study files: a base scenario and axes of dotted keys, expanded into validated cases.

A *study* is a set of normal scenarios (*cases*) that differ in a few dotted
keys. It is read from a TOML file, checked completely (every case is
validated as a scenario before anything runs) and returned as a frozen
:class:`Study` whose :attr:`Study.cases` are ready to run.

>>> from cosim.study import study_from_dict
>>> st = study_from_dict({"base": "builtin:demo", "axes": {"run.speed_kmh": [30.0, 60.0],
...                                                        "vehicle.load": ["standard", "overload"]}})
>>> [c.case_id for c in st.cases]
['speed_kmh-30_load-standard', 'speed_kmh-30_load-overload', 'speed_kmh-60_load-standard', 'speed_kmh-60_load-overload']
>>> st.cases[3].scenario.vehicle.load, st.shape
('overload', (2, 2))

Schema
------
::

    title = ""                  free text
    base = "scenario.toml"      the base scenario: a TOML file (relative to the study file),
                                "builtin:NAME" (a scenario shipped in cosim.scenarios), or an
                                inline [base] table holding a whole scenario (req.)
    mode = "product"            "product": every combination of the axis values (first axis slowest);
                                "zip": the i-th values of all axes form case i (equal lengths)
    unset = ["run.duration"]    dotted keys removed from the base (back to their defaults) before [set]
    [set]                       dotted keys applied to every case, e.g. "pavement.mesh.preset" = "tiny"
    [axes]                      (req., >= 1 axis) dotted scenario key = non-empty array of values, e.g.
      "run.speed_kmh" = [5.0, 30.0, 60.0]
      "vehicle.load" = ["standard", "overload"]
      "road.roughness" = ["A", "C", "E"]
      "pavement.layers_preset" = ["table1", "table1_viscoelastic"]
      "vehicle.fmu.path" = ["truck_a.fmu", "truck_b.fmu"]     (relative to the study file)

Validation
----------
* The study's own keys are the frozen dataclass :class:`StudyFile`, parsed by
  the scenario's schema machinery (:func:`cosim.schema.parse_dataclass`):
  unknown top-level keys are errors, with a "did you mean" and the allowed keys.
* Each axis must be a non-empty array; in product mode its values must be
  distinct, in zip mode the axes must have equal lengths and no two cases may
  be equal.
* Every case is validated as a whole scenario. An error that one axis
  *value* causes by itself (wrong type, out of range), in every case that
  holds it, is reported once for that value, naming the axis, the value's
  index and the scenario's dotted key; an unknown key once for its axis.
  Errors of combinations that are only wrong together name the case id.
* All problems are collected and raised together as one :class:`StudyError`
  whose ``errors`` attribute lists them, one line per problem.

Case ids
--------
``<last key part>-<value>`` joined by ``_`` over the axes, e.g.
``speed_kmh-60_load-overload``; file values use their stem; tables and arrays
use a short hash. Ids do not depend on the position of a value in its axis,
so adding a value to a study keeps the other cases' folders (and their
finished results) valid.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from cosim.config import Scenario, ScenarioError, load_builtin, load_scenario, override, scenario_fingerprint
from cosim.schema import INVALID, List, ParseContext, Spec, Str, ok, parse_dataclass, spec_field, suggest

__all__ = ["StudyError", "Axis", "Case", "Study", "StudyFile", "load_study", "study_from_dict", "builtin_studies",
           "MODES"]

MODES = ("product", "zip")
_DOTTED = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\[\d+\])?(\.[A-Za-z_][A-Za-z0-9_]*(\[\d+\])?)*$")
_SLUG_BAD = re.compile(r"[^A-Za-z0-9.+]+")


class StudyError(ScenarioError):
    """Invalid study. ``errors`` lists every problem found, one per line (each names the case or axis and key).

    A :class:`cosim.config.ScenarioError` (hence a :class:`ValueError`) with the study as its source.
    """

    def __init__(self, errors: Sequence[str], source: str = "study"):
        super().__init__(errors, source)


@dataclass(frozen=True)
class Axis:
    """One study axis.

    Attributes
    ----------
    key : str
        Dotted scenario key, e.g. ``"run.speed_kmh"``.
    values : tuple
        The values, in file order (TOML scalars, arrays or tables).
    dim : str
        Dimension name in the summary dataset (the key's last part, or the
        whole key with ``.`` -> ``_`` where two axes share a last part).
    """

    key: str
    values: tuple
    dim: str


@dataclass(frozen=True)
class Case:
    """One case of a study: a complete, validated scenario.

    Attributes
    ----------
    case_id : str
        Folder name under ``DIR/cases/`` (see the module docstring).
    index : tuple of int
        Position on each axis (product mode) or ``(i,)`` (zip mode).
    changes : tuple of (key, value)
        The axis values of this case.
    scenario : Scenario
        The resolved scenario of the case.
    fingerprint : str
        :func:`cosim.config.scenario_fingerprint` of ``scenario``.
    """

    case_id: str
    index: tuple[int, ...]
    changes: tuple[tuple[str, Any], ...]
    scenario: Scenario
    fingerprint: str


@dataclass(frozen=True)
class Study:
    """A validated study: base scenario, axes and the expanded cases.

    Attributes
    ----------
    title : str
    mode : str
        ``"product"`` or ``"zip"``.
    axes : tuple of Axis
    cases : tuple of Case
        Product mode: in C order over the axes (first axis slowest).
    base : Scenario
        The base scenario (before ``unset`` and ``set``).
    fixed : tuple of (key, value)
        The ``unset`` (value ``None``) and ``set`` changes applied to every case.
    source : str
        Where the study came from (file path or ``"study"``).
    """

    title: str
    mode: str
    axes: tuple[Axis, ...]
    cases: tuple[Case, ...]
    base: Scenario
    fixed: tuple[tuple[str, Any], ...] = ()
    source: str = "study"

    @property
    def shape(self) -> tuple[int, ...]:
        """Summary shape: one dimension per axis (product) or ``(n_cases,)`` (zip)."""
        if self.mode == "zip":
            return (len(self.cases),)
        return tuple(len(a.values) for a in self.axes)

    @property
    def dims(self) -> tuple[str, ...]:
        """Summary dimension names: the axes' ``dim`` (product) or ``("case",)`` (zip)."""
        return ("case",) if self.mode == "zip" else tuple(a.dim for a in self.axes)

    def case(self, case_id: str) -> Case:
        """The case with this id."""
        for c in self.cases:
            if c.case_id == case_id:
                return c
        raise KeyError(f"no case {case_id!r} in the study; cases: {[c.case_id for c in self.cases]}")


# --------------------------------------------------------------------------- helpers
def _value_text(v: Any) -> str:
    r = repr(v)
    return r if len(r) <= 60 else r[:57] + "..."


def _slug_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        x = float(v)
        return f"{x:g}" if math.isfinite(x) else str(x)
    if isinstance(v, str):
        s = Path(v).stem if ("/" in v or v.endswith(".fmu") or v.endswith(".toml")) else v
        s = _SLUG_BAD.sub("_", s).strip("_")
        return s[:40] or "x"
    return "h" + hashlib.sha256(json.dumps(v, sort_keys=True, default=str).encode()).hexdigest()[:8]


def _dims(keys: Sequence[str]) -> list[str]:
    last = [re.sub(r"\[(\d+)\]", r"_\1", k.split(".")[-1]) for k in keys]
    full = [re.sub(r"\[(\d+)\]", r"_\1", k).replace(".", "_") for k in keys]
    return [s if last.count(s) == 1 and s != "case" else f for s, f in zip(last, full)]


def _case_ids(axes: Sequence[Axis], combos: Sequence[tuple]) -> list[str]:
    ids = ["_".join(f"{a.dim}-{_slug_value(v)}" for a, v in zip(axes, combo)) for combo in combos]
    seen: dict[str, int] = {}
    for i in ids:
        seen[i] = seen.get(i, 0) + 1
    out = []
    for cid, combo in zip(ids, combos):
        if seen[cid] > 1:  # two values that slug alike (e.g. "a/b" and "a_b"): disambiguate by content
            cid += "_" + hashlib.sha256(json.dumps(combo, default=str).encode()).hexdigest()[:6]
        out.append(cid)
    return out


def _resolve_paths(key: str, value: Any, base_dir: Path) -> Any:
    """Relative file paths on path keys (``...path``) are taken relative to the study file."""
    if isinstance(value, str) and key.split(".")[-1] == "path" and not os.path.isabs(value):
        return str((base_dir / value).resolve())
    return value


def _load_base(base: str | Mapping, base_dir: Path, errors: list[str]) -> Scenario | None:
    """The base scenario from a file name, ``"builtin:NAME"`` or an inline table (problems into ``errors``)."""
    try:
        if isinstance(base, str):
            if base.startswith("builtin:"):
                return load_builtin(base[len("builtin:"):])
            p = Path(base)
            p = p if p.is_absolute() else base_dir / p
            if not p.is_file():
                errors.append(f"base: scenario file {str(p)!r} not found")
                return None
            return load_scenario(p)
        if isinstance(base, Mapping):
            from cosim.config import scenario_from_dict

            return scenario_from_dict(base, base_dir, source="base")
    except ScenarioError as exc:
        errors.extend(f"base: {e}" for e in exc.errors)
    except ValueError as exc:  # unknown built-in
        errors.append(f"base: {exc}")
    return None


# --------------------------------------------------------------------------- the study file's own keys
def _axis_key(k: str) -> str:
    """The dotted name of axis ``k`` in messages: ``axes.k`` or ``axes."run.speed_kmh"``."""
    return f"axes.{json.dumps(k)}" if not re.match(r"^[A-Za-z0-9_]+$", k) else f"axes.{k}"


class StudyContext(ParseContext):
    """A :class:`cosim.schema.ParseContext` that keeps the study's parsed fields even when some failed.

    ``fields`` (set by :meth:`StudyFile.resolve_fields`): every field's value, ``INVALID`` where it
    failed; the axes and ``[set]`` keys that parsed are kept, so the cases of the valid axes are still
    validated and all problems are reported together.
    """

    def __init__(self, base_dir: Path):
        super().__init__(base_dir)
        self.fields: dict[str, Any] = {}


@dataclass(frozen=True)
class DottedKey(Spec):
    """A dotted scenario key such as ``"run.speed_kmh"`` or ``"probes[0].x"``."""

    def parse(self, v: Any, key: str, ctx: ParseContext) -> Any:
        if not isinstance(v, str) or not _DOTTED.match(v):
            return ctx.error(key, v, 'must be a dotted scenario key (like "run.speed_kmh")')
        return v


@dataclass(frozen=True)
class ModeSpec(Spec):
    """One of :data:`MODES`."""

    def parse(self, v: Any, key: str, ctx: ParseContext) -> Any:
        if not isinstance(v, str) or v not in MODES:
            return ctx.fail(key, f"{_value_text(v)} is not one of {list(MODES)}"
                                 f"{suggest(v, MODES) if isinstance(v, str) else ''}")
        return v


@dataclass(frozen=True)
class BaseSpec(Spec):
    """The base scenario as given: a file name, ``"builtin:NAME"`` or a table (loaded by :func:`study_from_dict`)."""

    def parse(self, v: Any, key: str, ctx: ParseContext) -> Any:
        if isinstance(v, (str, Mapping)):
            return v
        return ctx.fail(key, f"expected a file name or a table, got {type(v).__name__} {_value_text(v)}")


@dataclass(frozen=True)
class SetSpec(Spec):
    """``[set]``: dotted scenario keys -> values, as ``((key, value), ...)`` (file paths resolved).

    Keys that are not dotted scenario keys are errors; the others are kept (see :class:`StudyContext`).
    """

    def parse(self, v: Any, key: str, ctx: ParseContext) -> Any:
        if not isinstance(v, Mapping):
            return ctx.fail(key, f"expected a table of dotted keys, got {type(v).__name__}")
        out = []
        for k, x in v.items():
            if not isinstance(k, str) or not _DOTTED.match(k):
                ctx.fail(f"{key}.{k!r}", 'not a dotted scenario key (like "run.speed_kmh")')
                continue
            out.append((k, _resolve_paths(k, x, ctx.base_dir)))
        return tuple(out)


@dataclass(frozen=True)
class AxesSpec(Spec):
    """``[axes]``: dotted scenario keys -> non-empty arrays, as ``((key, values), ...)`` in file order.

    Each bad axis is an error naming it (``axes."run.speed_kmh"``); the valid axes are kept (see
    :class:`StudyContext`). The checks that need the mode and ``[set]`` are :meth:`StudyFile.resolve_fields`.
    """

    def parse(self, v: Any, key: str, ctx: ParseContext) -> Any:
        if not isinstance(v, Mapping):
            return ctx.fail(key, f"expected a table, got {type(v).__name__}")
        if not v:
            return ctx.fail(key, 'empty; give at least one axis, e.g. "run.speed_kmh" = [30.0, 60.0]')
        out = []
        for k, vals in v.items():
            ak = _axis_key(str(k))
            if not isinstance(k, str) or not _DOTTED.match(k):
                ctx.fail(ak, 'not a dotted scenario key (like "run.speed_kmh")')
            elif not isinstance(vals, list):
                ctx.fail(ak, f"expected an array of values, got {type(vals).__name__} {_value_text(vals)}")
            elif not vals:
                ctx.fail(ak, "empty axis; give at least one value")
            else:
                out.append((k, tuple(_resolve_paths(k, x, ctx.base_dir) for x in vals)))
        return tuple(out)


@dataclass(frozen=True)
class StudyFile:
    """The study file's own keys (schema in the module docstring), parsed by :func:`cosim.schema.parse_dataclass`:
    unknown keys are rejected with a "did you mean", each problem names its dotted key. The base scenario
    is still as given here (loaded and validated with the cases by :func:`study_from_dict`)."""

    title: str = spec_field(Str(nonempty=False), "", doc="free text")
    base: Any = spec_field(BaseSpec(), None, doc='a scenario file, "builtin:NAME" or an inline [base] table')
    mode: str = spec_field(ModeSpec(), "product", doc="product or zip")
    unset: tuple = spec_field(List(DottedKey()), (), doc="dotted keys removed from the base")
    set: tuple = spec_field(SetSpec(), (), doc="dotted keys applied to every case")
    axes: tuple | None = spec_field(AxesSpec(), None, doc="dotted keys = arrays of values")

    @classmethod
    def resolve_fields(cls, vals: dict, key: str, ctx: StudyContext) -> None:
        """Checks across fields: required ``base`` and ``axes``; an axis may not be in ``[set]``; product mode
        needs distinct values per axis, zip mode equal lengths. Keeps the fields in ``ctx.fields``."""
        if vals["base"] is None:
            ctx.fail("base", 'required (a scenario file, "builtin:NAME" or an inline [base] table)')
        if vals["axes"] is None:
            ctx.fail("axes", "required: a table of dotted scenario keys with arrays of values")
        mode = vals["mode"]
        sets = dict(vals["set"]) if ok(vals["set"]) else {}
        keep = []
        for k, values in vals["axes"] if ok(vals["axes"]) and vals["axes"] is not None else ():
            ak = _axis_key(k)
            if k in sets:
                ctx.fail(ak, "also given in [set]; a key is either fixed or an axis")
                continue
            if mode == "product":
                keys = [json.dumps(x, sort_keys=True, default=str) for x in values]
                dup = sorted({values[i] if not isinstance(values[i], (dict, list)) else keys[i]
                              for i in range(len(values)) if keys.index(keys[i]) != i}, key=str)
                if dup:
                    ctx.fail(ak, f"repeated value(s) {dup}; each value once (product mode)")
                    continue
            keep.append((k, values))
        if mode == "zip" and keep:
            lens = {k: len(v) for k, v in keep}
            if len(set(lens.values())) > 1:
                ctx.fail("axes", f"zip mode needs axes of equal length, got {lens}")
                mode = INVALID
        vals["axes"] = tuple(keep)
        vals["mode"] = mode
        if isinstance(ctx, StudyContext):
            ctx.fields = dict(vals)


# --------------------------------------------------------------------------- loading
def study_from_dict(data: Mapping[str, Any], base_dir: str | os.PathLike | None = None,
                    *, source: str = "study") -> Study:
    """Validate a study given as a (TOML-like) dict and expand its cases.

    Parameters
    ----------
    data : mapping
        The parsed study TOML (schema in the module docstring).
    base_dir : path, optional
        Folder against which relative paths (``base``, FMU paths) resolve; default: the
        current directory.
    source : str
        Name used in error messages.

    Raises
    ------
    StudyError
        Listing every problem found (one line per problem).
    """
    bdir = Path(base_dir) if base_dir is not None else Path.cwd()
    if not isinstance(data, Mapping):
        raise StudyError([f"a study is a TOML table, got {type(data).__name__}"], source)
    ctx = StudyContext(bdir)
    spec = parse_dataclass(StudyFile, data, "", ctx)
    # after errors of its own keys the study goes on with what parsed (every problem reported at once)
    f = {fl.name: getattr(spec, fl.name) for fl in fields(StudyFile)} if ok(spec) else ctx.fields
    errors = list(ctx.errors)
    title = f["title"] if ok(f["title"]) else ""
    mode = f["mode"] if ok(f["mode"]) else None
    unset = f["unset"] if ok(f["unset"]) else ()
    sets = dict(f["set"]) if ok(f["set"]) else {}
    axes_in = list(f["axes"])
    base = _load_base(f["base"], bdir, errors) if ok(f["base"]) and f["base"] is not None else None
    fixed: dict[str, Any] = {k: None for k in unset}
    fixed.update(sets)
    if base is None or mode is None or not axes_in:
        raise StudyError(errors or ["no valid base scenario"], source)
    # the base with [set] need not be complete alone (an axis may give a required key)
    set_errors: list[str] = []
    if fixed:
        try:
            override(base, fixed, bdir)
        except ScenarioError as exc:
            set_errors = list(exc.errors)

    dims = _dims([k for k, _ in axes_in])
    axes = tuple(Axis(k, tuple(v), d) for (k, v), d in zip(axes_in, dims))
    if mode == "product":
        index = list(itertools.product(*[range(len(a.values)) for a in axes]))
    else:
        index = [tuple(i for _ in axes) for i in range(len(axes[0].values))]
    combos = [tuple(a.values[i] for a, i in zip(axes, idx)) for idx in index]
    if mode == "zip":
        keys = [json.dumps(c, sort_keys=True, default=str) for c in combos]
        for i, k in enumerate(keys):
            if keys.index(k) != i:
                errors.append(f"axes: zip cases {keys.index(k)} and {i} are equal ({_value_text(combos[i])})")
    ids = _case_ids(axes, combos)
    # every case as a whole scenario
    case_errors: list[list[str]] = []
    cases = []
    for idx, combo, cid in zip(index, combos, ids):
        ch = tuple((a.key, v) for a, v in zip(axes, combo))
        try:
            scn = override(base, {**fixed, **dict(ch)}, bdir)
        except ScenarioError as exc:
            case_errors.append(list(exc.errors))
            continue
        case_errors.append([])
        cases.append(Case(cid, tuple(idx) if mode == "product" else (idx[0],), ch, scn, scenario_fingerprint(scn)))
    # an error that a value makes alone and in every case holding it is that value's problem: report it
    # once for the value (once for the axis if it is an unknown key), not once per case
    for e in set_errors:  # a problem of [set] / unset itself: in every case
        if case_errors and all(e in ce for ce in case_errors):
            errors.append(f"set: {e}")
            for ce in case_errors:
                ce.remove(e)
    if any(case_errors):
        for ai, ax in enumerate(axes):
            key_errors: list[str] = []
            for vi, v in enumerate(ax.values):
                holders = [k for k, idx in enumerate(index) if idx[ai] == vi]
                if not any(case_errors[k] for k in holders):
                    continue
                try:
                    override(base, {**fixed, ax.key: v}, bdir)
                    continue
                except ScenarioError as exc:
                    alone = exc.errors
                for e in alone:
                    if e in set_errors or not all(e in case_errors[k] for k in holders):
                        continue
                    for k in holders:
                        case_errors[k].remove(e)
                    if "unknown key" in e or "cannot set this key" in e:
                        if e not in key_errors:
                            key_errors.append(e)
                    else:
                        errors.append(f"axes.{json.dumps(ax.key)}[{vi}] = {_value_text(v)}: {e}")
            errors.extend(f"axes.{json.dumps(ax.key)}: {e}" for e in key_errors)
        for cid, errs in zip(ids, case_errors):
            errors.extend(f"case {cid}: {e}" for e in errs)
    if errors:
        raise StudyError(errors, source)
    return Study(title=title, mode=mode, axes=axes, cases=tuple(cases), base=base,
                 fixed=tuple(fixed.items()), source=source)


def load_study(path: str | os.PathLike, overrides: Mapping[str, Any] | None = None) -> Study:
    """Load and validate a study TOML file, or a built-in study by name (see :func:`builtin_studies`).

    Parameters
    ----------
    path : path or str
        The study TOML file, or a built-in study name.
    overrides : mapping, optional
        Dotted scenario keys fixed for every case (``cosim sweep --set``), added to the file's
        ``[set]`` table (replacing a key given there); a key that is also an axis is an error.

    Raises
    ------
    StudyError
        Listing every problem found (unreadable file, TOML syntax, schema, each bad value or case).
    """
    p = Path(path)
    if not p.exists() and str(path) in builtin_studies():
        from importlib import resources

        with resources.as_file(resources.files("cosim.scenarios") / "studies" / f"{path}.toml") as q:
            return load_study(q, overrides)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        hint = f"; built-in studies: {builtin_studies()}" if not p.exists() else ""
        raise StudyError([f"cannot read the study file: {exc.strerror or exc}{hint}"], str(p)) from None
    except UnicodeDecodeError as exc:
        raise StudyError([f"the study file is not UTF-8 text: {exc}"], str(p)) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise StudyError([f"TOML syntax error: {exc}"], str(p)) from None
    if overrides:
        axes = data.get("axes") if isinstance(data.get("axes"), Mapping) else {}
        clash = [k for k in overrides if k in axes]
        if clash:
            raise StudyError([f"--set {k}: is an axis of the study; a key is either fixed or an axis"
                              for k in clash], str(p))
        sets = data.get("set")
        data["set"] = {**(sets if isinstance(sets, Mapping) else {}), **overrides}
    return study_from_dict(data, p.resolve().parent, source=str(p) + (" with --set" if overrides else ""))


def builtin_studies() -> list[str]:
    """Names of the studies shipped in ``cosim/scenarios/studies``."""
    from importlib import resources

    d = resources.files("cosim.scenarios") / "studies"
    try:
        return sorted(r.name[:-5] for r in d.iterdir() if r.name.endswith(".toml"))
    except (FileNotFoundError, NotADirectoryError):
        return []
