"""Scenario files: TOML -> validated, frozen dataclasses, and back.

A *scenario* describes one coupled simulation: pavement (layers, mesh,
boundary), solver, vehicle, run (speed, duration, start), road roughness,
static initial state, probes, output and checkpoints. It is read from a TOML
file (stdlib :mod:`tomllib`) or a dict, checked completely, and returned as a
tree of frozen dataclasses whose field defaults *are* the scenario defaults.

>>> from cosim.config import load_builtin, dump_toml, scenario_from_dict
>>> s = load_builtin("demo")
>>> round(s.speed_ms, 4), s.pavement.mesh.preset
(16.6667, 'demo')
>>> scenario_from_dict(__import__("tomllib").loads(dump_toml(s))) == s
True

Validation
----------
* Unknown keys are errors, with a "did you mean" suggestion.
* Every value is checked (type, range, choice, finiteness); each message names
  the full dotted key (``pavement.layers[1].nu``), the value and what is
  allowed. *All* problems are collected and raised together as one
  :class:`ScenarioError` (a :class:`ValueError`) whose ``errors`` attribute
  lists them.
* Relative file paths (the FMU) are resolved against the scenario file's
  folder (or ``base_dir``); a missing file is an error.

Schema (SI units; defaults in brackets; "req." = required)
----------------------------------------------------------
::

    title = ""                                   free text
    [pavement]
      layers_preset = "table1"                   (when no [[pavement.layers]]) the paper's Table 1, or
                                                 "table1_viscoelastic" (its asphalt with Prony terms)
      [[pavement.layers]]                        top to bottom, instead of a preset
        name (req., identifier), thickness [m] (>0; omit on the last => half-space),
        E [Pa] (req., >0), E_static [Pa] (>0, [E]), nu (req., -1 < nu < 0.5), rho [kg/m^3] (req., >0),
        damping_ratio (0 <= z < 1, [pavement.damping_ratio]),
        prony = [[g, tau], ...]  viscoelastic layer (Prony series, E = instantaneous modulus):
                 0 < g < 1, sum g < 1, tau [s] > 0 and distinct; [[] = elastic]
      damping_ratio = 0.02                       Rayleigh damping ratio of preset layers / default
      damping_band = [2.0, 100.0]                [Hz], 0 < f1 < f2: Rayleigh ratio exact at both
      boundary = "absorbing"                     "absorbing" (dashpots + springs) | "fixed" (Table 2 supports) |
                                                 "dashpots" (dashpots holding the static reactions, no springs:
                                                 how ABAQUS infinite elements act in explicit dynamics)
      [pavement.mesh]
        preset = "demo"                          tiny|small|demo|model1|model2|model3; other keys override it.
                                                 Without a preset: length|x_range, width|y_range, h_fine, h_max req.
        length [m] | x_range = [lo, hi],  width [m] | y_range = [lo, hi]
        h_fine, h_max, h_surface, h_max_z [m] (>0, h_fine <= h_max), growth (1 <= g <= 2)
        fine_x, fine_y = [[lo, hi], ...]
        depth [m] (>0; truncates the layers, or fills a half-space; [sum of finite thicknesses])
    [solver]
      dt = 0.0 [s] (>=0; 0 => stable step), safety = 0.9 (0 < s <= 1), threads = 0 (0 => all cores),
      formulation = "incompatible" | "full", energy_every = 100, health_every = 100 (steps, 0 => off)
    [vehicle]
      kind = "exudyn" | "fmu" | "quarter_car";  model = "truck" | "half_truck" | "quarter_car" (exudyn)
      preset = "eq1168g1";  load = "standard" | "overload"
      [vehicle.params]   name = float, ... (overrides, checked by the vehicle builder)
      [vehicle.tyre]     patch_shape = "rectangle"|"ellipse", length_rule = "ratio"|"width"|"paper"|"paper_sqrt",
                         aspect = 0.8712/0.6 (L/W, 0.05..20; PCA rectangle), profile = "uniform"|"bowl",
                         bowl_peak_ratio = 2/0.7 (1..20), bowl_radius = 0.25 (0 < r <= 1)
      [vehicle.fmu]      (req. when kind = "fmu")
        path (req., existing file), causality = "motion" | "force", step_multiple = 1 (>=1),
        reference_offset_x = 0.0, reference_offset_y = 0.0 [m]
        [vehicle.fmu.start_values]  name = number | bool | string
        [vehicle.fmu.outputs]       our_name (cg_z, cg_az, pitch, roll, ...) = "fmu variable"
        [[vehicle.fmu.contacts]]    (>= 1) name (req.), x_offset, y_offset [m] (req.),
            motion: input_z (req.), input_vz, output_force (req.)
            force:  input_force (req.), output_z (req.), output_vz, stiffness [N/m] (req.), damping [N s/m] (req.)
            pressure = 0.7e6 [Pa], width = 0.22 [m]
    [run]
      speed [m/s] | speed_kmh (exactly one, >= 0), duration [s] | distance [m] (exactly one, > 0)
      x_start = 0.0 [m] (vehicle reference point at t = 0), lateral_offset = 0.0 [m], approach = 0.0 [m] (>= 0)
    [road]      roughness = "none" | "A" .. "H", seed = 0 (>= 0)
    [static]    enabled = true, tolerance = 1e-6 (0 < tol < 1), max_iterations = 20 (>= 1)
    [[probes]]  name (req., identifier, unique), x, y (req., inside the mesh), z = 0.0 (<= 0, >= -depth),
                quantity (req.: uz ux uy vz exx eyy ezz exy exz eyz sxx syy szz sxy sxz syz),
                layer (optional: picks the side of an interface; z must lie in it)
    [output]    sample_every = 10 (>= 1), snapshot_times = [] [s] (within the run), snapshot_planes =
                ["surface"] ("surface", "<layer>_top", "<layer>_bottom"), snapshot_fields = ["uz", "sxz"],
                vtk = false (true: ParaView files fields_<step>.vtu + fields.pvd at the snapshot times, which
                must then be given), flush_seconds = 5.0 (> 0)
    [checkpoint] every = 0 (steps; 0 => off), keep = 2 (>= 1)

The resolved scenario (every default filled in) is written next to the
results with :func:`dump_toml`; ``load(dump(s)) == s``.
"""

from __future__ import annotations

import abc
import dataclasses
import difflib
import hashlib
import logging
import math
import numbers
import os
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

logger = logging.getLogger(__name__)

__all__ = [
    "ScenarioError",
    "Scenario",
    "LayerConfig",
    "MeshConfig",
    "PavementConfig",
    "SolverConfig",
    "TyreConfig",
    "FmuContactConfig",
    "FmuConfig",
    "VehicleConfig",
    "RunConfig",
    "RoadConfig",
    "StaticConfig",
    "ProbeConfig",
    "OutputConfig",
    "CheckpointConfig",
    "PROBE_QUANTITIES",
    "load_scenario",
    "scenario_from_dict",
    "scenario_to_dict",
    "override",
    "dump_toml",
    "save_resolved",
    "scenario_fingerprint",
    "load_builtin",
    "builtin_scenarios",
]

PROBE_QUANTITIES = ("uz", "ux", "uy", "vz", "exx", "eyy", "ezz", "exy", "exz", "eyz",
                    "sxx", "syy", "szz", "sxy", "sxz", "syz")
"""Quantities a probe or snapshot can record (u: m, v: m/s, e: strain, s: Pa)."""

LAYER_PRESETS = ("table1", "table1_viscoelastic")
MESH_PRESETS = ("tiny", "small", "demo", "model1", "model2", "model3")
VEHICLE_PRESETS = ("eq1168g1",)
ROUGHNESS_CLASSES = ("none", "A", "B", "C", "D", "E", "F", "G", "H")

_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


class ScenarioError(ValueError):
    """Invalid scenario. ``errors`` lists every problem found (each names its dotted key)."""

    def __init__(self, errors: Sequence[str], source: str = "scenario"):
        self.errors = list(errors)
        self.source = source
        n = len(self.errors)
        lines = "\n".join(f"  - {e}" for e in self.errors)
        super().__init__(f"{source}: {n} error{'s' if n != 1 else ''}:\n{lines}")


# =========================================================================== value specs
class _Invalid:
    """Marker of a value that failed validation (its error is already recorded)."""

    def __repr__(self) -> str:
        return "<invalid>"


INVALID = _Invalid()


def _ok(*values: Any) -> bool:
    return not any(v is INVALID for v in values)


def _show(v: Any) -> str:
    r = repr(v)
    return r if len(r) <= 80 else r[:77] + "..."


def _type_name(v: Any) -> str:
    if isinstance(v, bool):
        return "boolean"
    if isinstance(v, numbers.Integral):
        return "integer"
    if isinstance(v, numbers.Real):
        return "float"
    if isinstance(v, str):
        return "string"
    if isinstance(v, Mapping):
        return "table"
    if isinstance(v, (list, tuple)):
        return "array"
    return type(v).__name__


class _Ctx:
    def __init__(self, base_dir: Path):
        self.errors: list[str] = []
        self.base_dir = base_dir

    def error(self, key: str, value: Any, msg: str) -> _Invalid:
        self.errors.append(f"{key} = {_show(value)}: {msg}")
        return INVALID

    def fail(self, key: str, msg: str) -> _Invalid:
        self.errors.append(f"{key}: {msg}")
        return INVALID


def _suggest(word: str, choices: Sequence[str]) -> str:
    choices = list(choices)
    low = {c.lower(): c for c in choices}
    if word.lower() in low:
        return f" (did you mean {low[word.lower()]!r}?)"
    m = difflib.get_close_matches(word, choices, n=1, cutoff=0.6)
    return f" (did you mean {m[0]!r}?)" if m else ""


class _Spec(abc.ABC):
    """How one field is parsed from TOML data and written back."""

    @abc.abstractmethod
    def parse(self, v: Any, key: str, ctx: _Ctx) -> Any:
        """The validated value of ``v`` at ``key`` (problems recorded in ``ctx``)."""

    def dump(self, v: Any) -> Any:
        return v


@dataclass(frozen=True)
class _Num(_Spec):
    integer: bool = False
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    unit: str = ""

    def describe(self) -> str:
        kind = "an integer" if self.integer else "a finite number"
        parts = []
        if self.lo is not None and self.hi is not None:
            lb, rb = ("(" if self.lo_open else "["), (")" if self.hi_open else "]")
            parts.append(f"in {lb}{self.lo:g}, {self.hi:g}{rb}")
        elif self.lo is not None:
            parts.append(f"{'>' if self.lo_open else '>='} {self.lo:g}")
        elif self.hi is not None:
            parts.append(f"{'<' if self.hi_open else '<='} {self.hi:g}")
        s = kind + (" " + " ".join(parts) if parts else "")
        return s + (f" [{self.unit}]" if self.unit else "")

    def parse(self, v: Any, key: str, ctx: _Ctx) -> Any:
        if isinstance(v, bool) or not isinstance(v, numbers.Real):
            return ctx.error(key, v, f"must be {self.describe()}, got a {_type_name(v)}")
        if self.integer:
            if not isinstance(v, numbers.Integral):
                return ctx.error(key, v, f"must be {self.describe()}, got a {_type_name(v)}")
            x: Any = int(v)
            if not -(2**63) <= x <= 2**63 - 1:
                return ctx.error(key, v, f"must be {self.describe()} (64-bit)")
        else:
            try:
                x = float(v)
            except (OverflowError, ValueError):
                return ctx.error(key, v, f"must be {self.describe()} (out of float range)")
            if not math.isfinite(x):
                return ctx.error(key, v, f"must be {self.describe()} (NaN and inf are not allowed)")
        bad = (
            (self.lo is not None and (x <= self.lo if self.lo_open else x < self.lo))
            or (self.hi is not None and (x >= self.hi if self.hi_open else x > self.hi))
        )
        if bad:
            return ctx.error(key, v, f"must be {self.describe()}")
        return x


@dataclass(frozen=True)
class _Poisson(_Num):
    """Poisson's ratio, with a hint for the incompressible limit."""

    def parse(self, v: Any, key: str, ctx: _Ctx) -> Any:
        x = super().parse(v, key, ctx)
        if x is INVALID and isinstance(v, numbers.Real) and not isinstance(v, bool) and v == 0.5:
            ctx.errors[-1] += (" (nu = 0.5 is incompressible: the explicit solver's stable time step"
                               " goes to zero; use e.g. 0.49)")
        return x


@dataclass(frozen=True)
class _Str(_Spec):
    identifier: bool = False
    nonempty: bool = True

    def parse(self, v: Any, key: str, ctx: _Ctx) -> Any:
        if not isinstance(v, str):
            return ctx.error(key, v, f"must be a string, got a {_type_name(v)}")
        if self.identifier and not _IDENT.match(v):
            return ctx.error(key, v, "must be an identifier (ASCII letters, digits, '_'; not starting with a digit)")
        if self.nonempty and not v.strip():
            return ctx.error(key, v, "must be a non-empty string")
        return str(v)


@dataclass(frozen=True)
class _Choice(_Spec):
    choices: tuple[str, ...]

    def parse(self, v: Any, key: str, ctx: _Ctx) -> Any:
        if not isinstance(v, str):
            return ctx.error(key, v, f"must be one of {list(self.choices)}, got a {_type_name(v)}")
        if v not in self.choices:
            return ctx.error(key, v, f"must be one of {list(self.choices)}{_suggest(v, self.choices)}")
        return v


@dataclass(frozen=True)
class _Bool(_Spec):
    def parse(self, v: Any, key: str, ctx: _Ctx) -> Any:
        if not isinstance(v, bool):
            return ctx.error(key, v, f"must be true or false, got a {_type_name(v)}")
        return v


@dataclass(frozen=True)
class _List(_Spec):
    item: _Spec
    length: int | None = None
    min_len: int = 0
    unique: bool = False
    increasing: bool = False

    def parse(self, v: Any, key: str, ctx: _Ctx) -> Any:
        if isinstance(v, (str, bytes, Mapping)) or not isinstance(v, (list, tuple)):
            return ctx.error(key, v, f"must be an array, got a {_type_name(v)}")
        if self.length is not None and len(v) != self.length:
            return ctx.error(key, v, f"must be an array of exactly {self.length} values")
        if len(v) < self.min_len:
            return ctx.error(key, v, f"must hold at least {self.min_len} value(s)")
        out = tuple(self.item.parse(x, f"{key}[{i}]", ctx) for i, x in enumerate(v))
        if not _ok(*out):
            return INVALID
        if self.unique and len(set(out)) != len(out):
            return ctx.error(key, v, "values must be unique")
        if self.increasing and any(b <= a for a, b in zip(out[:-1], out[1:])):
            return ctx.error(key, v, "values must be strictly increasing")
        return out

    def dump(self, v: Any) -> Any:
        return [self.item.dump(x) for x in v]


@dataclass(frozen=True)
class _Prony(_Spec):
    """Prony terms ``[[g, tau], ...]``: weights in (0, 1) summing below 1, distinct times > 0 s."""

    def parse(self, v: Any, key: str, ctx: _Ctx) -> Any:
        pair = _List(_Num(lo=0.0, lo_open=True), length=2)
        terms = _List(pair).parse(v, key, ctx)
        if not _ok(terms):
            return INVALID
        n_errors = len(ctx.errors)
        for i, (g, _tau) in enumerate(terms):
            if not g < 1.0:
                ctx.error(f"{key}[{i}][0]", g, "weight g must be in (0, 1)")
        total = sum(g for g, _ in terms)
        if len(ctx.errors) == n_errors and terms and not total < 1.0:
            ctx.error(key, v, f"Prony weights sum to {total:g}; the sum must be < 1 (long-term fraction 1 - sum > 0)")
        taus = [t for _, t in terms]
        if len(set(taus)) != len(taus):
            ctx.error(key, v, f"relaxation times tau [s] must be distinct, got {taus}")
        bad = len(ctx.errors) > n_errors
        return INVALID if bad else tuple((float(g), float(t)) for g, t in terms)

    def dump(self, v: Any) -> Any:
        return [[g, t] for g, t in v]


_INTERVAL = _List(_Num(unit="m"), length=2, increasing=True)
_INTERVALS = _List(_INTERVAL)


@dataclass(frozen=True)
class _Scalar(_Spec):
    """A number, boolean or string (FMU start values)."""

    def parse(self, v: Any, key: str, ctx: _Ctx) -> Any:
        if isinstance(v, bool):
            return v
        if isinstance(v, str):
            return v
        if isinstance(v, numbers.Integral):
            return _Num(integer=True).parse(v, key, ctx)
        if isinstance(v, numbers.Real):
            return _Num().parse(v, key, ctx)
        return ctx.error(key, v, f"must be a number, boolean or string, got a {_type_name(v)}")


@dataclass(frozen=True)
class _Map(_Spec):
    """A table of free keys -> values, stored as a tuple of ``(key, value)`` pairs."""

    value: _Spec
    identifier_keys: bool = True

    def parse(self, v: Any, key: str, ctx: _Ctx) -> Any:
        if not isinstance(v, Mapping):
            return ctx.error(key, v, f"must be a table, got a {_type_name(v)}")
        out = []
        for k, x in v.items():
            if not isinstance(k, str) or (self.identifier_keys and not _IDENT.match(k)) or not k:
                ctx.fail(f"{key}.{k}", "key must be an identifier (ASCII letters, digits, '_')")
                out.append(INVALID)
                continue
            out.append((k, self.value.parse(x, f"{key}.{k}", ctx)))
        if any(p is INVALID or p[1] is INVALID for p in out):
            return INVALID
        return tuple(out)

    def dump(self, v: Any) -> Any:
        return {k: self.value.dump(x) for k, x in v}


@dataclass(frozen=True)
class _File(_Spec):
    """A path to an existing file, resolved against the scenario folder."""

    def parse(self, v: Any, key: str, ctx: _Ctx) -> Any:
        if not isinstance(v, (str, os.PathLike)) or not str(v).strip():
            return ctx.error(key, v, f"must be a file path string, got a {_type_name(v)}")
        try:
            p = Path(os.path.expanduser(str(v)))
            if not p.is_absolute():
                p = ctx.base_dir / p
            p = p.resolve()
            found = p.is_file()
        except (OSError, ValueError) as exc:
            return ctx.error(key, v, f"not a usable file path ({exc})")
        if not found:
            return ctx.error(key, v, f"file not found (looked for {str(p)!r})")
        return p

    def dump(self, v: Any) -> Any:
        return str(v)


@dataclass(frozen=True)
class _Table(_Spec):
    cls: type

    def parse(self, v: Any, key: str, ctx: _Ctx) -> Any:
        return _parse_dataclass(self.cls, v, key, ctx)

    def dump(self, v: Any) -> Any:
        return _dump_dataclass(v)


@dataclass(frozen=True)
class _TableArray(_Spec):
    cls: type
    min_len: int = 0

    def parse(self, v: Any, key: str, ctx: _Ctx) -> Any:
        if isinstance(v, Mapping) or not isinstance(v, (list, tuple)):
            return ctx.error(key, v, f"must be an array of tables ([[{key}]]), got a {_type_name(v)}")
        if len(v) < self.min_len:
            return ctx.fail(key, f"must list at least {self.min_len} entr{'y' if self.min_len == 1 else 'ies'}")
        out = tuple(_parse_dataclass(self.cls, x, f"{key}[{i}]", ctx) for i, x in enumerate(v))
        return out if _ok(*out) else INVALID

    def dump(self, v: Any) -> Any:
        return [_dump_dataclass(x) for x in v]


_REQUIRED = dataclasses.MISSING


def _f(spec: _Spec, default: Any = None, *, required: bool = False, doc: str = "") -> Any:
    """A dataclass field carrying its parse spec (``required``: no default in TOML)."""
    return field(default=default, metadata={"spec": spec, "required": required, "doc": doc})


def _parse_dataclass(cls: type, data: Any, key: str, ctx: _Ctx) -> Any:
    where = key or "scenario"
    if not isinstance(data, Mapping):
        return ctx.error(where, data, f"must be a table, got a {_type_name(data)}")
    n_errors = len(ctx.errors)
    fields = {f.name: f for f in dataclasses.fields(cls) if "spec" in f.metadata}
    names = list(fields)
    absent = [n for n in names if n not in data]
    for k in data:
        if not isinstance(k, str) or k not in fields:
            kk = k if isinstance(k, str) else repr(k)
            hint = _suggest(kk, absent) or _suggest(kk, names)  # prefer keys not given yet
            ctx.fail(f"{key}.{kk}" if key else kk, f"unknown key{hint}; allowed keys here: {', '.join(names)}")
    vals: dict[str, Any] = {}
    for name, f in fields.items():
        sub = f"{key}.{name}" if key else name
        if name in data and data[name] is not None:
            vals[name] = f.metadata["spec"].parse(data[name], sub, ctx)
        elif f.metadata["required"] and isinstance(f.metadata["spec"], _Table):
            vals[name] = f.metadata["spec"].parse({}, sub, ctx)
        elif f.metadata["required"]:
            vals[name] = ctx.fail(sub, f"missing required key ({f.metadata['doc'] or 'no default'})")
        else:
            vals[name] = f.default
    resolve = getattr(cls, "_resolve", None)
    if resolve is not None:
        resolve(vals, key, ctx)
    if len(ctx.errors) > n_errors:
        return INVALID
    return cls(**vals)


def _dump_dataclass(obj: Any) -> dict:
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        if "spec" not in f.metadata:
            continue
        v = getattr(obj, f.name)
        if v is None:
            continue
        out[f.name] = f.metadata["spec"].dump(v)
    return out


def _exactly_one(vals: dict, a: str, b: str, key: str, ctx: _Ctx, what: str) -> None:
    ka = f"{key}.{a}" if key else a
    kb = f"{key}.{b}" if key else b
    if vals[a] is None and vals[b] is None:
        ctx.fail(ka, f"missing required key: give {what} as {ka} or {kb}")
    elif vals[a] is not None and vals[b] is not None:
        ctx.fail(ka, f"give only one of {ka} and {kb} (both given: {_show(vals[a])}, {_show(vals[b])})")


# =========================================================================== pavement
@dataclass(frozen=True)
class LayerConfig:
    """One pavement layer, top to bottom (see :class:`pavement.materials.Layer`)."""

    name: str = _f(_Str(identifier=True), required=True, doc="layer name")
    thickness: float | None = _f(_Num(lo=0.0, lo_open=True, unit="m"))
    E: float = _f(_Num(lo=0.0, lo_open=True, unit="Pa"), required=True, doc="dynamic Young's modulus [Pa]")
    E_static: float | None = _f(_Num(lo=0.0, lo_open=True, unit="Pa"))
    nu: float = _f(_Poisson(lo=-1.0, hi=0.5, lo_open=True, hi_open=True), required=True, doc="Poisson's ratio")
    rho: float = _f(_Num(lo=0.0, lo_open=True, unit="kg/m^3"), required=True, doc="density [kg/m^3]")
    damping_ratio: float | None = _f(_Num(lo=0.0, hi=1.0, hi_open=True))
    prony: tuple[tuple[float, float], ...] = _f(_Prony(), ())

    @classmethod
    def _resolve(cls, vals: dict, key: str, ctx: _Ctx) -> None:
        if vals["E_static"] is None:
            vals["E_static"] = vals["E"]


@dataclass(frozen=True)
class MeshConfig:
    """Mesh of the pavement box: a preset of :data:`pavement.mesh.PRESETS` with overrides, or explicit."""

    preset: str | None = _f(_Choice(MESH_PRESETS))
    length: float | None = _f(_Num(lo=0.0, lo_open=True, unit="m"))
    x_range: tuple[float, float] | None = _f(_INTERVAL)
    width: float | None = _f(_Num(lo=0.0, lo_open=True, unit="m"))
    y_range: tuple[float, float] | None = _f(_INTERVAL)
    h_fine: float | None = _f(_Num(lo=0.0, lo_open=True, unit="m"))
    h_max: float | None = _f(_Num(lo=0.0, lo_open=True, unit="m"))
    h_surface: float | None = _f(_Num(lo=0.0, lo_open=True, unit="m"))
    h_max_z: float | None = _f(_Num(lo=0.0, lo_open=True, unit="m"))
    growth: float | None = _f(_Num(lo=1.0, hi=2.0))
    fine_x: tuple[tuple[float, float], ...] | None = _f(_INTERVALS)
    fine_y: tuple[tuple[float, float], ...] | None = _f(_INTERVALS)
    depth: float | None = _f(_Num(lo=0.0, lo_open=True, unit="m"))

    _GEOMETRY = ("length", "x_range", "width", "y_range", "h_fine", "h_max", "h_surface", "h_max_z",
                 "growth", "fine_x", "fine_y")

    @classmethod
    def _resolve(cls, vals: dict, key: str, ctx: _Ctx) -> None:
        given = [k for k in cls._GEOMETRY if vals[k] is not None]
        for a, b in (("length", "x_range"), ("width", "y_range")):
            if vals[a] is not None and vals[b] is not None:
                ctx.fail(f"{key}.{a}", f"give only one of {key}.{a} and {key}.{b}")
        if vals["preset"] is None:
            if not given:
                vals["preset"] = "demo"
            else:
                for a, b in (("length", "x_range"), ("width", "y_range"), ("h_fine", None), ("h_max", None)):
                    if vals[a] is None and (b is None or vals[b] is None):
                        alt = f" (or {key}.{b})" if b else ""
                        ctx.fail(f"{key}.{a}", f"missing required key{alt}: a mesh without a preset needs it")
        if vals["preset"] is INVALID or not all(_ok(vals[k]) for k in cls._GEOMETRY):
            return
        kw = _mesh_kwargs_from(vals)
        hf, hm = kw.get("h_fine"), kw.get("h_max")
        if hf is not None and hm is not None and hf > hm:
            ctx.fail(f"{key}.h_fine", f"h_fine = {hf!r} must not exceed h_max = {hm!r}")
        hs, hz = kw.get("h_surface"), kw.get("h_max_z")
        if hs is not None and hz is not None and hs > hz:
            ctx.fail(f"{key}.h_surface", f"h_surface = {hs!r} must not exceed h_max_z = {hz!r}")

    def mesh_kwargs(self) -> dict:
        """Keyword arguments for :func:`pavement.mesh.layered_mesh` (without the layers)."""
        return _mesh_kwargs_from({f.name: getattr(self, f.name) for f in dataclasses.fields(self)})

    def x_bounds(self) -> tuple[float, float]:
        """x-extent of the mesh [m]."""
        return _bounds(self.mesh_kwargs()["length"], centred=False)

    def y_bounds(self) -> tuple[float, float]:
        """y-extent of the mesh [m]."""
        return _bounds(self.mesh_kwargs()["width"], centred=True)


def _bounds(v: Any, centred: bool) -> tuple[float, float]:
    if isinstance(v, (tuple, list)):
        return (float(v[0]), float(v[1]))
    return (-0.5 * float(v), 0.5 * float(v)) if centred else (0.0, float(v))


def _mesh_kwargs_from(vals: Mapping[str, Any]) -> dict:
    from pavement.mesh import PRESETS

    kw: dict[str, Any] = {}
    if vals.get("preset") is not None:
        kw.update({k: v for k, v in PRESETS[vals["preset"]].items() if k not in ("thicknesses",)})
    if vals.get("length") is not None:
        kw["length"] = vals["length"]
    if vals.get("x_range") is not None:
        kw["length"] = tuple(vals["x_range"])
    if vals.get("width") is not None:
        kw["width"] = vals["width"]
    if vals.get("y_range") is not None:
        kw["width"] = tuple(vals["y_range"])
    for k in ("h_fine", "h_max", "h_surface", "h_max_z", "growth"):
        if vals.get(k) is not None:
            kw[k] = vals[k]
    for k in ("fine_x", "fine_y"):
        if vals.get(k) is not None:
            kw[k] = [tuple(iv) for iv in vals[k]]
    return kw


@dataclass(frozen=True)
class PavementConfig:
    """Pavement structure, damping, boundary and mesh."""

    layers_preset: str | None = _f(_Choice(LAYER_PRESETS))
    layers: tuple[LayerConfig, ...] | None = _f(_TableArray(LayerConfig, min_len=1))
    damping_ratio: float = _f(_Num(lo=0.0, hi=1.0, hi_open=True), 0.02)
    damping_band: tuple[float, float] = _f(_List(_Num(lo=0.0, lo_open=True, unit="Hz"), length=2,
                                                 increasing=True), (2.0, 100.0))
    boundary: str = _f(_Choice(("absorbing", "fixed", "dashpots")), "absorbing")
    mesh: MeshConfig = _f(_Table(MeshConfig), MeshConfig(preset="demo"))

    @classmethod
    def _resolve(cls, vals: dict, key: str, ctx: _Ctx) -> None:
        if vals["layers_preset"] is not None and vals["layers"] is not None:
            ctx.fail(f"{key}.layers_preset", f"give either {key}.layers_preset or [[{key}.layers]], not both")
        elif vals["layers_preset"] is None and vals["layers"] is None:
            vals["layers_preset"] = "table1"
        layers = vals["layers"]
        if layers is not None and layers is not INVALID:
            names = [ly.name for ly in layers]
            for i, n in enumerate(names):
                if n is not INVALID and names.index(n) != i:
                    ctx.fail(f"{key}.layers[{i}].name", f"duplicate layer name {n!r}")
            for i, ly in enumerate(layers[:-1]):
                if ly.thickness is None:
                    ctx.fail(f"{key}.layers[{i}].thickness",
                             "missing: only the last layer may omit its thickness (half-space)")
            if _ok(vals["damping_ratio"]):
                vals["layers"] = tuple(
                    dataclasses.replace(ly, damping_ratio=vals["damping_ratio"]) if ly.damping_ratio is None else ly
                    for ly in layers
                )
        # depth / layers compatibility
        mesh = vals["mesh"]
        if mesh is INVALID or vals["layers"] is INVALID or vals["layers_preset"] is INVALID:
            return
        if vals["layers"] is not None and any(ly.thickness is None for ly in vals["layers"][:-1]):
            return
        try:
            _mesh_layers(_layer_tuples(vals["layers_preset"], vals["layers"]), mesh.depth)
        except ValueError as exc:
            ctx.fail(f"{key}.mesh.depth", str(exc))
            return
        kw = mesh.mesh_kwargs()
        hs = kw.get("h_surface", kw.get("h_fine"))
        thin = min(t for _, t in _mesh_layers(_layer_tuples(vals["layers_preset"], vals["layers"]), mesh.depth))
        if hs is not None and hs > thin:
            untouched = mesh.preset is not None and all(getattr(mesh, k) is None for k in MeshConfig._GEOMETRY)
            (logger.info if untouched else logger.warning)("%s.mesh: surface element size %g m exceeds the thinnest layer (%g m);"
                           " that layer gets a single element through its thickness", key, hs, thin)

    # ------------------------------------------------------------------ helpers for the solver
    def layer_list(self) -> tuple[LayerConfig, ...]:
        """The layers (from the preset or as given), damping ratios filled in."""
        return tuple(LayerConfig(**t) for t in _layer_tuples(self.layers_preset, self.layers, self.damping_ratio))

    def build_layers(self) -> tuple:
        """:class:`pavement.materials.Layer` objects with Rayleigh damping, for the meshed layers only."""
        from pavement.materials import Layer

        f1, f2 = self.damping_band
        meshed = dict(self.mesh_layers())
        out = []
        for ly in self.layer_list():
            if ly.name not in meshed:
                continue
            layer = Layer(ly.name, meshed[ly.name], E=ly.E, E_static=ly.E_static, nu=ly.nu, rho=ly.rho,
                          prony=tuple(ly.prony or ()))
            out.append(layer.with_damping_ratio(ly.damping_ratio, f1, f2) if ly.damping_ratio else layer)
        return tuple(out)

    def mesh_layers(self) -> tuple[tuple[str, float], ...]:
        """``(name, thickness)`` of the layers as meshed (truncated by / filled to ``mesh.depth``) [m]."""
        return _mesh_layers(_layer_tuples(self.layers_preset, self.layers), self.mesh.depth)

    @property
    def depth(self) -> float:
        """Depth of the meshed box [m]."""
        return float(sum(t for _, t in self.mesh_layers()))

    def plane_z(self, plane: str) -> float:
        """z [m] of a named plane: ``"surface"``, ``"<layer>_top"`` or ``"<layer>_bottom"``."""
        z = _plane_table(self.mesh_layers())
        if plane not in z:
            raise ValueError(f"plane {plane!r} unknown; choose one of {sorted(z)}")
        return z[plane]

    def layer_interval(self, name: str) -> tuple[float, float]:
        """``(z_bottom, z_top)`` of a meshed layer [m]."""
        return (self.plane_z(f"{name}_bottom"), self.plane_z(f"{name}_top"))

    def build_mesh(self):
        """The :class:`pavement.mesh.LayeredMesh` of this configuration."""
        from pavement.mesh import layered_mesh

        ml = self.mesh_layers()
        kw = self.mesh.mesh_kwargs()
        return layered_mesh(thicknesses=[t for _, t in ml], layer_names=[n for n, _ in ml], **kw)


def _table1_tuples(preset: str = "table1") -> list[dict]:
    from pavement.materials import table1_layers, table1_viscoelastic_layers

    layers = table1_viscoelastic_layers() if preset == "table1_viscoelastic" else table1_layers()
    return [dict(name=ly.name, thickness=ly.thickness, E=ly.E, E_static=ly.E_static, nu=ly.nu, rho=ly.rho,
                 prony=ly.prony) for ly in layers]


def _layer_tuples(preset: str | None, layers: tuple[LayerConfig, ...] | None,
                  damping_ratio: float | None = None) -> list[dict]:
    if layers is not None:
        return [dict(name=ly.name, thickness=ly.thickness, E=ly.E, E_static=ly.E_static, nu=ly.nu, rho=ly.rho,
                     damping_ratio=ly.damping_ratio if ly.damping_ratio is not None else damping_ratio,
                     prony=ly.prony)
                for ly in layers]
    out = _table1_tuples(preset or "table1")
    for d in out:
        d["damping_ratio"] = damping_ratio
    return out


def _mesh_layers(layers: list[dict], depth: float | None) -> tuple[tuple[str, float], ...]:
    finite = sum(d["thickness"] for d in layers if d["thickness"] is not None)
    half = layers[-1]["thickness"] is None
    if depth is None:
        if finite <= 0:
            raise ValueError("the only layer is a half-space: give pavement.mesh.depth")
        depth = finite
    if depth > finite * (1 + 1e-12) and not half:
        raise ValueError(f"depth = {depth!r} m exceeds the total thickness {finite:g} m of the layers;"
                         " omit the last layer's thickness to make it a half-space")
    out, acc = [], 0.0
    for d in layers:
        t = d["thickness"] if d["thickness"] is not None else math.inf
        take = min(t, depth - acc)
        if take > 1e-9 * max(depth, 1.0):
            out.append((d["name"], float(take)))
            acc += take
    return tuple(out)


def _plane_table(mesh_layers: Sequence[tuple[str, float]]) -> dict[str, float]:
    z = {"surface": 0.0}
    top = 0.0
    for name, t in mesh_layers:
        z[f"{name}_top"] = top
        top -= t
        z[f"{name}_bottom"] = top
    return z


# =========================================================================== solver, vehicle
@dataclass(frozen=True)
class SolverConfig:
    """Explicit pavement solver."""

    dt: float = _f(_Num(lo=0.0, unit="s"), 0.0)
    safety: float = _f(_Num(lo=0.0, hi=1.0, lo_open=True), 0.9)
    threads: int = _f(_Num(integer=True, lo=0), 0)
    formulation: str = _f(_Choice(("incompatible", "full")), "incompatible")
    energy_every: int = _f(_Num(integer=True, lo=0), 100)
    health_every: int = _f(_Num(integer=True, lo=0), 100)


@dataclass(frozen=True)
class TyreConfig:
    """Contact patch model (maps onto :class:`cosim.tyre.PatchModel`; ``patch_shape`` is its ``shape``)."""

    patch_shape: str = _f(_Choice(("rectangle", "ellipse")), "rectangle")
    length_rule: str = _f(_Choice(("ratio", "width", "paper", "paper_sqrt")), "ratio")
    aspect: float = _f(_Num(lo=0.05, hi=20.0), 0.8712 / 0.6)
    profile: str = _f(_Choice(("uniform", "bowl")), "uniform")
    bowl_peak_ratio: float = _f(_Num(lo=1.0, hi=20.0), 2.0 / 0.7)
    bowl_radius: float = _f(_Num(lo=0.0, hi=1.0, lo_open=True), 0.25)


_VARNAME = _Str()


@dataclass(frozen=True)
class FmuContactConfig:
    """One contact point of an FMU vehicle and the FMU variables that serve it."""

    name: str = _f(_Str(identifier=True), required=True, doc="contact name")
    x_offset: float = _f(_Num(unit="m"), required=True, doc="longitudinal offset from the reference point [m]")
    y_offset: float = _f(_Num(unit="m"), required=True, doc="lateral offset from the reference point [m]")
    input_z: str | None = _f(_VARNAME)
    input_vz: str | None = _f(_VARNAME)
    output_force: str | None = _f(_VARNAME)
    input_force: str | None = _f(_VARNAME)
    output_z: str | None = _f(_VARNAME)
    output_vz: str | None = _f(_VARNAME)
    stiffness: float | None = _f(_Num(lo=0.0, lo_open=True, unit="N/m"))
    damping: float | None = _f(_Num(lo=0.0, unit="N s/m"))
    pressure: float = _f(_Num(lo=0.0, lo_open=True, unit="Pa"), 0.7e6)
    width: float = _f(_Num(lo=0.0, lo_open=True, unit="m"), 0.22)


_CONTACT_KEYS = {
    "motion": (("input_z", "output_force"), ("input_vz",), ("input_force", "output_z", "output_vz",
                                                            "stiffness", "damping")),
    "force": (("input_force", "output_z", "stiffness", "damping"), ("output_vz",),
              ("input_z", "input_vz", "output_force")),
}


@dataclass(frozen=True)
class FmuConfig:
    """A co-simulation FMU vehicle (:mod:`vehicle_models.fmu_vehicle`)."""

    path: Path = _f(_File(), required=True, doc="path to the .fmu file")
    causality: str = _f(_Choice(("motion", "force")), "motion")
    step_multiple: int = _f(_Num(integer=True, lo=1), 1)
    reference_offset_x: float = _f(_Num(unit="m"), 0.0)
    reference_offset_y: float = _f(_Num(unit="m"), 0.0)
    start_values: tuple[tuple[str, Any], ...] = _f(_Map(_Scalar(), identifier_keys=False), ())
    outputs: tuple[tuple[str, str], ...] = _f(_Map(_VARNAME), ())
    contacts: tuple[FmuContactConfig, ...] = _f(_TableArray(FmuContactConfig, min_len=1), required=True,
                                                doc="[[vehicle.fmu.contacts]] entries")

    @classmethod
    def _resolve(cls, vals: dict, key: str, ctx: _Ctx) -> None:
        contacts, caus = vals["contacts"], vals["causality"]
        if contacts is INVALID or contacts is None:
            return
        names = [c.name for c in contacts]
        for i, n in enumerate(names):
            if names.index(n) != i:
                ctx.fail(f"{key}.contacts[{i}].name", f"duplicate contact name {n!r}")
        if caus is INVALID:
            return
        need, _optional, forbid = _CONTACT_KEYS[caus]
        for i, c in enumerate(contacts):
            for k in need:
                if getattr(c, k) is None:
                    ctx.fail(f"{key}.contacts[{i}].{k}", f"missing required key for causality {caus!r}")
            for k in forbid:
                if getattr(c, k) is not None:
                    ctx.fail(f"{key}.contacts[{i}].{k}", f"not used with causality {caus!r}; remove it")


@dataclass(frozen=True)
class VehicleConfig:
    """The vehicle: an Exudyn model, an FMU or the NumPy quarter car."""

    kind: str = _f(_Choice(("exudyn", "fmu", "quarter_car")), "exudyn")
    model: str | None = _f(_Choice(("truck", "half_truck", "quarter_car")))
    preset: str = _f(_Choice(VEHICLE_PRESETS), "eq1168g1")
    load: str = _f(_Choice(("standard", "overload")), "standard")
    params: tuple[tuple[str, float], ...] = _f(_Map(_Num(), identifier_keys=False), ())  # dotted names: "rear.tyre.stiffness"
    fmu: FmuConfig | None = _f(_Table(FmuConfig))
    tyre: TyreConfig = _f(_Table(TyreConfig), TyreConfig())

    @classmethod
    def _resolve(cls, vals: dict, key: str, ctx: _Ctx) -> None:
        kind = vals["kind"]
        if kind is INVALID:
            return
        if vals["model"] is None:
            vals["model"] = "quarter_car" if kind == "quarter_car" else "truck"
        elif kind == "quarter_car" and vals["model"] not in ("quarter_car", INVALID):
            ctx.fail(f"{key}.model", f"{key}.kind = 'quarter_car' needs model = 'quarter_car' (or no model),"
                                     f" got {vals['model']!r}")
        if kind == "fmu" and vals["fmu"] is None:
            ctx.fail(f"{key}.fmu", f"missing required table [{key}.fmu] for {key}.kind = 'fmu'")
        if kind != "fmu" and vals["fmu"] is not None:
            ctx.fail(f"{key}.fmu", f"[{key}.fmu] is given but {key}.kind = {kind!r}; set kind = 'fmu' or remove it")

    def params_dict(self) -> dict[str, float]:
        """The parameter overrides as a dict."""
        return dict(self.params)


# =========================================================================== run and the rest
@dataclass(frozen=True)
class RunConfig:
    """Travel: speed, how long, where the vehicle starts."""

    speed: float | None = _f(_Num(lo=0.0, unit="m/s"))
    speed_kmh: float | None = _f(_Num(lo=0.0, unit="km/h"))
    duration: float | None = _f(_Num(lo=0.0, lo_open=True, unit="s"))
    distance: float | None = _f(_Num(lo=0.0, lo_open=True, unit="m"))
    x_start: float = _f(_Num(unit="m"), 0.0)
    lateral_offset: float = _f(_Num(unit="m"), 0.0)
    approach: float = _f(_Num(lo=0.0, unit="m"), 0.0)

    @classmethod
    def _resolve(cls, vals: dict, key: str, ctx: _Ctx) -> None:
        _exactly_one(vals, "speed", "speed_kmh", key, ctx, "the speed")
        _exactly_one(vals, "duration", "distance", key, ctx, "the length of the run")
        sk = "speed" if vals["speed"] is not None else "speed_kmh"
        v = vals[sk]
        if vals["distance"] not in (None, INVALID) and v not in (None, INVALID) and v <= 0:
            ctx.fail(f"{key}.distance", f"{key}.distance needs {key}.{sk} > 0, got {v!r}"
                                        f" (give {key}.duration for a vehicle at rest)")
        if vals["speed"] not in (None, INVALID) and vals["speed"] > 50.0:
            logger.warning("%s.speed = %g m/s (%g km/h): did you mean speed_kmh?", key, vals["speed"],
                           vals["speed"] * 3.6)

    @property
    def speed_ms(self) -> float:
        """Speed [m/s]."""
        return float(self.speed) if self.speed is not None else float(self.speed_kmh) / 3.6

    @property
    def duration_s(self) -> float:
        """Duration of the dynamic run [s]."""
        return float(self.duration) if self.duration is not None else float(self.distance) / self.speed_ms


@dataclass(frozen=True)
class RoadConfig:
    """Road roughness (ISO 8608 classes) on top of the pavement surface."""

    roughness: str = _f(_Choice(ROUGHNESS_CLASSES), "none")
    seed: int = _f(_Num(integer=True, lo=0), 0)


@dataclass(frozen=True)
class StaticConfig:
    """Coupled static equilibrium used as the initial state."""

    enabled: bool = _f(_Bool(), True)
    tolerance: float = _f(_Num(lo=0.0, hi=1.0, lo_open=True, hi_open=True), 1e-6)
    max_iterations: int = _f(_Num(integer=True, lo=1), 20)


@dataclass(frozen=True)
class ProbeConfig:
    """A point where one quantity is recorded every sample."""

    name: str = _f(_Str(identifier=True), required=True, doc="probe name")
    x: float = _f(_Num(unit="m"), required=True, doc="x [m]")
    y: float = _f(_Num(unit="m"), required=True, doc="y [m]")
    z: float = _f(_Num(hi=0.0, unit="m"), 0.0)
    quantity: str = _f(_Choice(PROBE_QUANTITIES), required=True, doc=f"one of {list(PROBE_QUANTITIES)}")
    layer: str | None = _f(_Str(identifier=True))


@dataclass(frozen=True)
class OutputConfig:
    """What is written and how often."""

    sample_every: int = _f(_Num(integer=True, lo=1), 10)
    snapshot_times: tuple[float, ...] = _f(_List(_Num(lo=0.0, unit="s"), unique=True), ())
    snapshot_planes: tuple[str, ...] = _f(_List(_Str(identifier=True), unique=True), ("surface",))
    snapshot_fields: tuple[str, ...] = _f(_List(_Choice(PROBE_QUANTITIES), unique=True), ("uz", "sxz"))
    vtk: bool = _f(_Bool(), False)
    flush_seconds: float = _f(_Num(lo=0.0, lo_open=True, unit="s"), 5.0)


@dataclass(frozen=True)
class CheckpointConfig:
    """Periodic restart files (``cosim resume``)."""

    every: int = _f(_Num(integer=True, lo=0), 0)
    keep: int = _f(_Num(integer=True, lo=1), 2)


@dataclass(frozen=True)
class Scenario:
    """A complete, validated scenario (see the module docstring for the schema)."""

    title: str = _f(_Str(nonempty=False), "")
    pavement: PavementConfig = _f(_Table(PavementConfig), PavementConfig(layers_preset="table1"))
    solver: SolverConfig = _f(_Table(SolverConfig), SolverConfig())
    vehicle: VehicleConfig = _f(_Table(VehicleConfig), VehicleConfig(model="truck"))
    run: RunConfig = _f(_Table(RunConfig), required=True, doc="[run] with speed and duration")
    road: RoadConfig = _f(_Table(RoadConfig), RoadConfig())
    static: StaticConfig = _f(_Table(StaticConfig), StaticConfig())
    probes: tuple[ProbeConfig, ...] = _f(_TableArray(ProbeConfig), ())
    output: OutputConfig = _f(_Table(OutputConfig), OutputConfig())
    checkpoint: CheckpointConfig = _f(_Table(CheckpointConfig), CheckpointConfig())

    @property
    def speed_ms(self) -> float:
        """Travel speed [m/s]."""
        return self.run.speed_ms

    @property
    def duration_s(self) -> float:
        """Duration of the dynamic run [s]."""
        return self.run.duration_s

    @classmethod
    def _resolve(cls, vals: dict, key: str, ctx: _Ctx) -> None:
        pav, probes, out, run = vals["pavement"], vals["probes"], vals["output"], vals["run"]
        planes: dict[str, float] | None = None
        layers_z: dict[str, tuple[float, float]] = {}
        if pav is not INVALID:
            try:
                ml = pav.mesh_layers()
            except (ValueError, TypeError, AttributeError):
                ml = None
            if ml is not None:
                planes = _plane_table(ml)
                layers_z = {n: (planes[f"{n}_bottom"], planes[f"{n}_top"]) for n, _ in ml}
        # probes
        if probes is not INVALID:
            names = [p.name for p in probes]
            for i, p in enumerate(probes):
                k = f"probes[{i}]"
                if names.index(p.name) != i:
                    ctx.fail(f"{k}.name", f"duplicate probe name {p.name!r}")
                if pav is INVALID or planes is None:
                    continue
                try:
                    xb, yb = pav.mesh.x_bounds(), pav.mesh.y_bounds()
                except (KeyError, TypeError, ValueError):
                    continue
                if not xb[0] <= p.x <= xb[1]:
                    ctx.error(f"{k}.x", p.x, f"must lie inside the mesh, x in [{xb[0]:g}, {xb[1]:g}] m")
                if not yb[0] <= p.y <= yb[1]:
                    ctx.error(f"{k}.y", p.y, f"must lie inside the mesh, y in [{yb[0]:g}, {yb[1]:g}] m")
                depth = -min(planes.values())
                if p.z < -depth - 1e-12:
                    ctx.error(f"{k}.z", p.z, f"must lie inside the mesh, z in [{-depth:g}, 0] m")
                if p.layer is not None:
                    if p.layer not in layers_z:
                        ctx.error(f"{k}.layer", p.layer,
                                  f"not a meshed layer; choose one of {list(layers_z)}{_suggest(p.layer, list(layers_z))}")
                    else:
                        lo, hi = layers_z[p.layer]
                        if not lo - 1e-12 <= p.z <= hi + 1e-12:
                            ctx.error(f"{k}.z", p.z, f"must lie in layer {p.layer!r}, z in [{lo:g}, {hi:g}] m")
        # output
        if out is not INVALID:
            if out.vtk and not out.snapshot_times:
                ctx.error("output.vtk", True, "writes the fields at output.snapshot_times, which is empty; give the"
                          " times [s] of the fields, e.g. snapshot_times = [0.1, 0.2]")
            if planes is not None:
                for i, pl in enumerate(out.snapshot_planes):
                    if pl not in planes:
                        ctx.error(f"output.snapshot_planes[{i}]", pl,
                                  f"unknown plane; choose 'surface', '<layer>_top' or '<layer>_bottom'"
                                  f" with a meshed layer{_suggest(pl, list(planes))}")
            if run is not INVALID:
                try:
                    dur = run.duration_s
                except (TypeError, ZeroDivisionError):
                    dur = None
                if dur is not None:
                    for i, t in enumerate(out.snapshot_times):
                        if t > dur * (1 + 1e-12):
                            ctx.error(f"output.snapshot_times[{i}]", t, f"must lie within the run, [0, {dur:g}] s")


# =========================================================================== loading
def scenario_from_dict(data: Mapping[str, Any], base_dir: str | os.PathLike | None = None,
                       *, source: str = "scenario") -> Scenario:
    """Validate a scenario given as a (TOML-like) dict.

    Parameters
    ----------
    data : mapping
        The parsed TOML document.
    base_dir : path, optional
        Folder against which relative file paths are resolved (default: the
        current directory).
    source : str
        Name used in error messages.

    Raises
    ------
    ScenarioError
        Listing every problem found.
    """
    ctx = _Ctx(Path(base_dir) if base_dir is not None else Path.cwd())
    s = _parse_dataclass(Scenario, data, "", ctx)
    if ctx.errors:
        raise ScenarioError(ctx.errors, source)
    return s


def load_scenario(path: str | os.PathLike | Mapping[str, Any]) -> Scenario:
    """Load and validate a scenario TOML file (or a dict, resolved against the current directory)."""
    if isinstance(path, Mapping):
        return scenario_from_dict(path)
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError([f"cannot read the scenario file: {exc.strerror or exc}"], str(p)) from None
    except UnicodeDecodeError as exc:
        raise ScenarioError([f"the scenario file is not UTF-8 text: {exc}"], str(p)) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError([f"TOML syntax error: {exc}"], str(p)) from None
    return scenario_from_dict(data, p.resolve().parent, source=str(p))


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped in :mod:`cosim.scenarios`."""
    from importlib import resources

    return sorted(r.name[:-5] for r in resources.files("cosim.scenarios").iterdir() if r.name.endswith(".toml"))


def load_builtin(name: str = "demo") -> Scenario:
    """A built-in scenario by name (``"demo"``: EQ1168G1 at 60 km/h on the paper's pavement)."""
    from importlib import resources

    names = builtin_scenarios()
    if name not in names:
        raise ValueError(f"built-in scenario {name!r} unknown; choose one of {names}{_suggest(name, names)}")
    res = resources.files("cosim.scenarios") / f"{name}.toml"
    with resources.as_file(res) as p:
        return load_scenario(p)


def scenario_to_dict(s: Scenario) -> dict:
    """The resolved scenario as a TOML-like dict (``None`` values omitted; paths as strings)."""
    return _dump_dataclass(s)


def override(s: Scenario, changes: Mapping[str, Any], base_dir: str | os.PathLike | None = None) -> Scenario:
    """A re-validated copy with dotted keys changed, e.g. ``{"run.speed_kmh": 80, "run.speed": None}``.

    A value ``None`` removes the key (back to its default). Array-of-table
    entries are addressed as ``probes[0].x``.
    """
    d = scenario_to_dict(s)
    for dotted, value in changes.items():
        parts = re.findall(r"[^.\[\]]+|\[\d+\]", dotted)
        node: Any = d
        try:
            for p in parts[:-1]:
                node = node[int(p[1:-1])] if p.startswith("[") else node.setdefault(p, {})
            last = parts[-1]
            if last.startswith("["):
                node[int(last[1:-1])] = value
            elif value is None:
                node.pop(last, None)
            else:
                node[last] = value
        except (IndexError, TypeError, AttributeError, KeyError):
            raise ScenarioError([f"{dotted}: cannot set this key (no such table or entry)"], "override") from None
    return scenario_from_dict(d, base_dir, source="override")


# =========================================================================== TOML writer
def _toml_str(s: str) -> str:
    out = ['"']
    esc = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r"}
    for ch in s:
        if ch in esc:
            out.append(esc[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


def _toml_key(k: str) -> str:
    return k if _BARE_KEY.match(k) else _toml_str(k)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, numbers.Integral):
        return str(int(v))
    if isinstance(v, numbers.Real):
        x = float(v)
        if not math.isfinite(x):
            return "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf")
        r = repr(x)
        return r if any(c in r for c in ".en") else r + ".0"
    if isinstance(v, str):
        return _toml_str(v)
    if isinstance(v, os.PathLike):
        return _toml_str(os.fspath(v))
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _is_table_array(v: Any) -> bool:
    return isinstance(v, (list, tuple)) and len(v) > 0 and all(isinstance(x, Mapping) for x in v)


def _emit(table: Mapping[str, Any], path: list[str], lines: list[str], header: str | None) -> None:
    scalars = [(k, v) for k, v in table.items() if not isinstance(v, Mapping) and not _is_table_array(v)]
    subtables = [(k, v) for k, v in table.items() if isinstance(v, Mapping)]
    arrays = [(k, v) for k, v in table.items() if _is_table_array(v)]
    if header is not None:
        if lines:
            lines.append("")
        lines.append(header)
    for k, v in scalars:
        lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
    for k, v in subtables:
        p = path + [k]
        _emit(v, p, lines, "[" + ".".join(_toml_key(x) for x in p) + "]")
    for k, v in arrays:
        p = path + [k]
        for item in v:
            _emit(item, p, lines, "[[" + ".".join(_toml_key(x) for x in p) + "]]")


def dump_toml(s: Scenario | Mapping[str, Any]) -> str:
    """The resolved scenario as TOML text (``load_scenario`` of it gives back an equal scenario).

    Handles the types a scenario holds: str, int, float, bool, arrays, tables
    and arrays of tables.
    """
    d = scenario_to_dict(s) if isinstance(s, Scenario) else dict(s)
    lines: list[str] = []
    _emit(d, [], lines, None)
    return "\n".join(lines) + "\n"


def save_resolved(s: Scenario, path: str | os.PathLike) -> Path:
    """Write the resolved scenario as TOML (e.g. ``<out>/scenario.toml`` next to the results); returns the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    header = ("# Resolved scenario (every default filled in), written by vpcosim.\n"
              f"# Fingerprint (sha256 of the text below): {scenario_fingerprint(s)}\n")
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text(header + dump_toml(s), encoding="utf-8")
    os.replace(tmp, p)
    return p


def scenario_fingerprint(s: Scenario) -> str:
    """SHA-256 (hex) of :func:`dump_toml`: equal scenarios, equal fingerprints (for resume checks)."""
    return hashlib.sha256(dump_toml(s).encode("utf-8")).hexdigest()
