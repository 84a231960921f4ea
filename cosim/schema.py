"""The schema machinery behind the scenario files: value specs, dataclass parsing and dumping.

A scenario table is a frozen dataclass whose fields carry a :class:`Spec` in
their metadata (:func:`spec_field`); :func:`parse_dataclass` checks a TOML
table against it, collecting every problem (each naming its dotted key) in a
:class:`ParseContext`, and :func:`dump_dataclass` writes it back. The scenario
dataclasses themselves are :mod:`cosim.config`; the TOML text writer is
:mod:`cosim.toml_writer`. A dataclass may define a classmethod
``resolve_fields(vals, key, ctx)`` for checks across its fields.
"""

from __future__ import annotations

import abc
import dataclasses
import difflib
import math
import numbers
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["ScenarioError", "ParseContext", "Spec", "spec_field", "parse_dataclass", "dump_dataclass"]

IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


class ScenarioError(ValueError):
    """Invalid scenario. ``errors`` lists every problem found (each names its dotted key)."""

    def __init__(self, errors: Sequence[str], source: str = "scenario"):
        self.errors = list(errors)
        self.source = source
        n = len(self.errors)
        lines = "\n".join(f"  - {e}" for e in self.errors)
        super().__init__(f"{source}: {n} error{'s' if n != 1 else ''}:\n{lines}")


# =========================================================================== value specs
class Invalid:
    """Marker of a value that failed validation (its error is already recorded)."""

    def __repr__(self) -> str:
        return "<invalid>"


INVALID = Invalid()


def ok(*values: Any) -> bool:
    return not any(v is INVALID for v in values)


def show(v: Any) -> str:
    r = repr(v)
    return r if len(r) <= 80 else r[:77] + "..."


def type_name(v: Any) -> str:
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


class ParseContext:
    def __init__(self, base_dir: Path):
        self.errors: list[str] = []
        self.base_dir = base_dir

    def error(self, key: str, value: Any, msg: str) -> Invalid:
        self.errors.append(f"{key} = {show(value)}: {msg}")
        return INVALID

    def fail(self, key: str, msg: str) -> Invalid:
        self.errors.append(f"{key}: {msg}")
        return INVALID


def suggest(word: str, choices: Sequence[str]) -> str:
    choices = list(choices)
    low = {c.lower(): c for c in choices}
    if word.lower() in low:
        return f" (did you mean {low[word.lower()]!r}?)"
    m = difflib.get_close_matches(word, choices, n=1, cutoff=0.6)
    return f" (did you mean {m[0]!r}?)" if m else ""


class Spec(abc.ABC):
    """How one field is parsed from TOML data and written back."""

    @abc.abstractmethod
    def parse(self, v: Any, key: str, ctx: ParseContext) -> Any:
        """The validated value of ``v`` at ``key`` (problems recorded in ``ctx``)."""

    def dump(self, v: Any) -> Any:
        return v


@dataclass(frozen=True)
class Num(Spec):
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

    def parse(self, v: Any, key: str, ctx: ParseContext) -> Any:
        if isinstance(v, bool) or not isinstance(v, numbers.Real):
            return ctx.error(key, v, f"must be {self.describe()}, got a {type_name(v)}")
        if self.integer:
            if not isinstance(v, numbers.Integral):
                return ctx.error(key, v, f"must be {self.describe()}, got a {type_name(v)}")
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
class Poisson(Num):
    """Poisson's ratio, with a hint for the incompressible limit."""

    def parse(self, v: Any, key: str, ctx: ParseContext) -> Any:
        x = super().parse(v, key, ctx)
        if x is INVALID and isinstance(v, numbers.Real) and not isinstance(v, bool) and v == 0.5:
            ctx.errors[-1] += (" (nu = 0.5 is incompressible: the explicit solver's stable time step"
                               " goes to zero; use e.g. 0.49)")
        return x


@dataclass(frozen=True)
class Str(Spec):
    identifier: bool = False
    nonempty: bool = True

    def parse(self, v: Any, key: str, ctx: ParseContext) -> Any:
        if not isinstance(v, str):
            return ctx.error(key, v, f"must be a string, got a {type_name(v)}")
        if self.identifier and not IDENT.match(v):
            return ctx.error(key, v, "must be an identifier (ASCII letters, digits, '_'; not starting with a digit)")
        if self.nonempty and not v.strip():
            return ctx.error(key, v, "must be a non-empty string")
        return str(v)


@dataclass(frozen=True)
class Choice(Spec):
    choices: tuple[str, ...]

    def parse(self, v: Any, key: str, ctx: ParseContext) -> Any:
        if not isinstance(v, str):
            return ctx.error(key, v, f"must be one of {list(self.choices)}, got a {type_name(v)}")
        if v not in self.choices:
            return ctx.error(key, v, f"must be one of {list(self.choices)}{suggest(v, self.choices)}")
        return v


@dataclass(frozen=True)
class Bool(Spec):
    def parse(self, v: Any, key: str, ctx: ParseContext) -> Any:
        if not isinstance(v, bool):
            return ctx.error(key, v, f"must be true or false, got a {type_name(v)}")
        return v


@dataclass(frozen=True)
class List(Spec):
    item: Spec
    length: int | None = None
    min_len: int = 0
    unique: bool = False
    increasing: bool = False

    def parse(self, v: Any, key: str, ctx: ParseContext) -> Any:
        if isinstance(v, (str, bytes, Mapping)) or not isinstance(v, (list, tuple)):
            return ctx.error(key, v, f"must be an array, got a {type_name(v)}")
        if self.length is not None and len(v) != self.length:
            return ctx.error(key, v, f"must be an array of exactly {self.length} values")
        if len(v) < self.min_len:
            return ctx.error(key, v, f"must hold at least {self.min_len} value(s)")
        out = tuple(self.item.parse(x, f"{key}[{i}]", ctx) for i, x in enumerate(v))
        if not ok(*out):
            return INVALID
        if self.unique and len(set(out)) != len(out):
            return ctx.error(key, v, "values must be unique")
        if self.increasing and any(b <= a for a, b in zip(out[:-1], out[1:])):
            return ctx.error(key, v, "values must be strictly increasing")
        return out

    def dump(self, v: Any) -> Any:
        return [self.item.dump(x) for x in v]


@dataclass(frozen=True)
class Prony(Spec):
    """Prony terms ``[[g, tau], ...]``: weights in (0, 1) summing below 1, distinct times > 0 s."""

    def parse(self, v: Any, key: str, ctx: ParseContext) -> Any:
        pair = List(Num(lo=0.0, lo_open=True), length=2)
        terms = List(pair).parse(v, key, ctx)
        if not ok(terms):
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


INTERVAL = List(Num(unit="m"), length=2, increasing=True)
INTERVALS = List(INTERVAL)


@dataclass(frozen=True)
class Scalar(Spec):
    """A number, boolean or string (FMU start values)."""

    def parse(self, v: Any, key: str, ctx: ParseContext) -> Any:
        if isinstance(v, bool):
            return v
        if isinstance(v, str):
            return v
        if isinstance(v, numbers.Integral):
            return Num(integer=True).parse(v, key, ctx)
        if isinstance(v, numbers.Real):
            return Num().parse(v, key, ctx)
        return ctx.error(key, v, f"must be a number, boolean or string, got a {type_name(v)}")


@dataclass(frozen=True)
class Map(Spec):
    """A table of free keys -> values, stored as a tuple of ``(key, value)`` pairs."""

    value: Spec
    identifier_keys: bool = True

    def parse(self, v: Any, key: str, ctx: ParseContext) -> Any:
        if not isinstance(v, Mapping):
            return ctx.error(key, v, f"must be a table, got a {type_name(v)}")
        out = []
        for k, x in v.items():
            if not isinstance(k, str) or (self.identifier_keys and not IDENT.match(k)) or not k:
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
class File(Spec):
    """A path to an existing file, resolved against the scenario folder."""

    def parse(self, v: Any, key: str, ctx: ParseContext) -> Any:
        if not isinstance(v, (str, os.PathLike)) or not str(v).strip():
            return ctx.error(key, v, f"must be a file path string, got a {type_name(v)}")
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
class Table(Spec):
    cls: type

    def parse(self, v: Any, key: str, ctx: ParseContext) -> Any:
        return parse_dataclass(self.cls, v, key, ctx)

    def dump(self, v: Any) -> Any:
        return dump_dataclass(v)


@dataclass(frozen=True)
class TableArray(Spec):
    cls: type
    min_len: int = 0

    def parse(self, v: Any, key: str, ctx: ParseContext) -> Any:
        if isinstance(v, Mapping) or not isinstance(v, (list, tuple)):
            return ctx.error(key, v, f"must be an array of tables ([[{key}]]), got a {type_name(v)}")
        if len(v) < self.min_len:
            return ctx.fail(key, f"must list at least {self.min_len} entr{'y' if self.min_len == 1 else 'ies'}")
        out = tuple(parse_dataclass(self.cls, x, f"{key}[{i}]", ctx) for i, x in enumerate(v))
        return out if ok(*out) else INVALID

    def dump(self, v: Any) -> Any:
        return [dump_dataclass(x) for x in v]


REQUIRED = dataclasses.MISSING


def spec_field(spec: Spec, default: Any = None, *, required: bool = False, doc: str = "") -> Any:
    """A dataclass field carrying its parse spec (``required``: no default in TOML)."""
    return field(default=default, metadata={"spec": spec, "required": required, "doc": doc})


def parse_dataclass(cls: type, data: Any, key: str, ctx: ParseContext) -> Any:
    where = key or "scenario"
    if not isinstance(data, Mapping):
        return ctx.error(where, data, f"must be a table, got a {type_name(data)}")
    n_errors = len(ctx.errors)
    fields = {f.name: f for f in dataclasses.fields(cls) if "spec" in f.metadata}
    names = list(fields)
    absent = [n for n in names if n not in data]
    for k in data:
        if not isinstance(k, str) or k not in fields:
            kk = k if isinstance(k, str) else repr(k)
            hint = suggest(kk, absent) or suggest(kk, names)  # prefer keys not given yet
            ctx.fail(f"{key}.{kk}" if key else kk, f"unknown key{hint}; allowed keys here: {', '.join(names)}")
    vals: dict[str, Any] = {}
    for name, f in fields.items():
        sub = f"{key}.{name}" if key else name
        if name in data and data[name] is not None:
            vals[name] = f.metadata["spec"].parse(data[name], sub, ctx)
        elif f.metadata["required"] and isinstance(f.metadata["spec"], Table):
            vals[name] = f.metadata["spec"].parse({}, sub, ctx)
        elif f.metadata["required"]:
            vals[name] = ctx.fail(sub, f"missing required key ({f.metadata['doc'] or 'no default'})")
        else:
            vals[name] = f.default
    resolve = getattr(cls, "resolve_fields", None)
    if resolve is not None:
        resolve(vals, key, ctx)
    if len(ctx.errors) > n_errors:
        return INVALID
    return cls(**vals)


def dump_dataclass(obj: Any) -> dict:
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        if "spec" not in f.metadata:
            continue
        v = getattr(obj, f.name)
        if v is None:
            continue
        out[f.name] = f.metadata["spec"].dump(v)
    return out


def exactly_one(vals: dict, a: str, b: str, key: str, ctx: ParseContext, what: str) -> None:
    ka = f"{key}.{a}" if key else a
    kb = f"{key}.{b}" if key else b
    if vals[a] is None and vals[b] is None:
        ctx.fail(ka, f"missing required key: give {what} as {ka} or {kb}")
    elif vals[a] is not None and vals[b] is not None:
        ctx.fail(ka, f"give only one of {ka} and {kb} (both given: {show(vals[a])}, {show(vals[b])})")
