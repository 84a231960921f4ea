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
* Unknown top-level keys are errors, with a "did you mean".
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

import difflib
import hashlib
import itertools
import json
import math
import os
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cosim.config import Scenario, ScenarioError, load_builtin, load_scenario, override, scenario_fingerprint

__all__ = ["StudyError", "Axis", "Case", "Study", "load_study", "study_from_dict", "builtin_studies", "MODES"]

MODES = ("product", "zip")
STUDY_KEYS = ("title", "base", "mode", "unset", "set", "axes")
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
def _suggest(word: str, choices: Sequence[str]) -> str:
    m = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f" (did you mean {m[0]!r}?)" if m else ""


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


def _load_base(data: Mapping[str, Any], base_dir: Path, errors: list[str]) -> Scenario | None:
    base = data.get("base")
    try:
        if base is None:
            errors.append("base: required (a scenario file, \"builtin:NAME\" or an inline [base] table)")
            return None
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
        errors.append(f"base: expected a file name or a table, got {type(base).__name__} {_value_text(base)}")
    except ScenarioError as exc:
        errors.extend(f"base: {e}" for e in exc.errors)
    except ValueError as exc:  # unknown built-in
        errors.append(f"base: {exc}")
    return None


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
    errors: list[str] = []
    if not isinstance(data, Mapping):
        raise StudyError([f"a study is a TOML table, got {type(data).__name__}"], source)
    for k in data:
        if k not in STUDY_KEYS:
            errors.append(f"{k}: unknown key{_suggest(k, STUDY_KEYS)}; allowed: {', '.join(STUDY_KEYS)}")
    title = data.get("title", "")
    if not isinstance(title, str):
        errors.append(f"title: expected a string, got {type(title).__name__} {_value_text(title)}")
        title = ""
    mode = data.get("mode", "product")
    if mode not in MODES:
        errors.append(f"mode: {_value_text(mode)} is not one of {list(MODES)}"
                      f"{_suggest(mode, MODES) if isinstance(mode, str) else ''}")
        mode = None
    unset = data.get("unset", [])
    if not isinstance(unset, list) or not all(isinstance(k, str) and _DOTTED.match(k) for k in unset):
        errors.append(f"unset: expected an array of dotted keys, got {_value_text(unset)}")
        unset = []
    sets = data.get("set", {})
    if not isinstance(sets, Mapping):
        errors.append(f"set: expected a table of dotted keys, got {type(sets).__name__}")
        sets = {}
    for k in sets:
        if not _DOTTED.match(k):
            errors.append(f"set.{k!r}: not a dotted scenario key (like \"run.speed_kmh\")")
    raw_axes = data.get("axes")
    axes_in: list[tuple[str, list]] = []
    if raw_axes is None:
        errors.append("axes: required: a table of dotted scenario keys with arrays of values")
    elif not isinstance(raw_axes, Mapping):
        errors.append(f"axes: expected a table, got {type(raw_axes).__name__}")
    elif not raw_axes:
        errors.append("axes: empty; give at least one axis, e.g. \"run.speed_kmh\" = [30.0, 60.0]")
    else:
        for k, vals in raw_axes.items():
            ak = f"axes.{json.dumps(k)}" if not re.match(r"^[A-Za-z0-9_]+$", k) else f"axes.{k}"
            if not _DOTTED.match(k):
                errors.append(f"{ak}: not a dotted scenario key (like \"run.speed_kmh\")")
                continue
            if k in sets:
                errors.append(f"{ak}: also given in [set]; a key is either fixed or an axis")
                continue
            if not isinstance(vals, list):
                errors.append(f"{ak}: expected an array of values, got {type(vals).__name__} {_value_text(vals)}")
                continue
            if not vals:
                errors.append(f"{ak}: empty axis; give at least one value")
                continue
            vals = [_resolve_paths(k, v, bdir) for v in vals]
            if mode == "product":
                keys = [json.dumps(v, sort_keys=True, default=str) for v in vals]
                dup = sorted({vals[i] if not isinstance(vals[i], (dict, list)) else keys[i]
                              for i in range(len(vals)) if keys.index(keys[i]) != i}, key=str)
                if dup:
                    errors.append(f"{ak}: repeated value(s) {dup}; each value once (product mode)")
                    continue
            axes_in.append((k, vals))
        if mode == "zip" and axes_in:
            lens = {k: len(v) for k, v in axes_in}
            if len(set(lens.values())) > 1:
                errors.append(f"axes: zip mode needs axes of equal length, got {lens}")
                mode = None
    base = _load_base(data, bdir, errors)
    fixed: dict[str, Any] = {k: None for k in unset}
    fixed.update({k: _resolve_paths(k, v, bdir) for k, v in sets.items()})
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
