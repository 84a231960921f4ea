"""A small TOML writer for the resolved scenario (the inverse of :mod:`tomllib` for the types a scenario holds).

>>> print(dump_table({"title": "demo", "run": {"speed_kmh": 60.0}, "probes": [{"name": "a", "x": 1.0}]}), end="")
title = "demo"
<BLANKLINE>
[run]
speed_kmh = 60.0
<BLANKLINE>
[[probes]]
name = "a"
x = 1.0
"""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Mapping
from typing import Any

from cosim.schema import BARE_KEY

__all__ = ["dump_table", "emit_table", "toml_key", "toml_string", "toml_value"]


def toml_string(s: str) -> str:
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


def toml_key(k: str) -> str:
    return k if BARE_KEY.match(k) else toml_string(k)


def toml_value(v: Any) -> str:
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
        return toml_string(v)
    if isinstance(v, os.PathLike):
        return toml_string(os.fspath(v))
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{toml_key(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def is_table_array(v: Any) -> bool:
    return isinstance(v, (list, tuple)) and len(v) > 0 and all(isinstance(x, Mapping) for x in v)


def emit_table(table: Mapping[str, Any], path: list[str], lines: list[str], header: str | None) -> None:
    scalars = [(k, v) for k, v in table.items() if not isinstance(v, Mapping) and not is_table_array(v)]
    subtables = [(k, v) for k, v in table.items() if isinstance(v, Mapping)]
    arrays = [(k, v) for k, v in table.items() if is_table_array(v)]
    if header is not None:
        if lines:
            lines.append("")
        lines.append(header)
    for k, v in scalars:
        lines.append(f"{toml_key(k)} = {toml_value(v)}")
    for k, v in subtables:
        p = path + [k]
        emit_table(v, p, lines, "[" + ".".join(toml_key(x) for x in p) + "]")
    for k, v in arrays:
        p = path + [k]
        for item in v:
            emit_table(item, p, lines, "[[" + ".".join(toml_key(x) for x in p) + "]]")




def dump_table(d: Mapping[str, Any]) -> str:
    """TOML text of a (nested) mapping: scalars, arrays, tables and arrays of tables."""
    lines: list[str] = []
    emit_table(d, [], lines, None)
    return "\n".join(lines) + "\n"
