"""The options of an FMU vehicle: one definition for the adapter, the scenario schema and the template.

:class:`~vehicle_models.fmu_vehicle.FmuVehicle` takes these as keyword
arguments and checks them with :func:`check_options`;
:func:`~vehicle_models.fmu_vehicle.fmu_vehicle_from_config` derives its
allowed keys from :data:`FMU_OPTIONS`; the scenario schema
(``cosim.config.FmuConfig``) builds its ``[vehicle.fmu]`` keys from the same
table, and ``cosim inspect-fmu`` writes them into its template
(:func:`template_lines`). A new option is one more :class:`Option` here.

>>> from vehicle_models.fmu_options import FMU_OPTIONS, check_options
>>> sorted(check_options({"settle_tol": 1e-8}))[:3]
['equilibrium', 'fmu_logging', 'me_rtol']
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

__all__ = ["Option", "FMU_OPTIONS", "OPTION_NAMES", "check_options", "describe_option", "template_lines"]


@dataclass(frozen=True)
class Option:
    """One FMU-vehicle option.

    Attributes
    ----------
    name : str
        Keyword of :class:`~vehicle_models.fmu_vehicle.FmuVehicle` = key of ``[vehicle.fmu]``.
    kind : {"int", "float", "choice", "bool", "str"}
        Value type.
    default : object
        Default (``None``: derived at run time, see ``doc``).
    lo, hi : float or None
        Allowed range of numbers (inclusive unless ``lo_open`` / ``hi_open``).
    choices : tuple of str
        Allowed values of a ``"choice"``.
    unit : str
        SI unit of a number.
    doc : str
        One line for the schema docstring and the template.
    """

    name: str
    kind: str
    default: Any
    doc: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[str, ...] = ()
    unit: str = ""


FMU_OPTIONS: tuple[Option, ...] = (
    Option("step_multiple", "int", 1, "hint: step the FMU every n pavement steps", lo=1, hi=10**6),
    Option("equilibrium", "choice", "settle",
           '"settle": run to rest on the fixed surface; "initial": the FMU starts at rest by itself',
           choices=("settle", "initial")),
    Option("settle_time", "float", None, 'longest settling run [default 30 s for "settle", 0 for "initial"]',
           lo=0.0, hi=1e4, unit="s"),
    Option("settle_step", "float", None,
           "communication step while settling [default: the run's communication step; before the run's "
           "step is known, the FMU's default-experiment step (at most 1 ms), halved on divergence]",
           lo=0.0, hi=1.0, lo_open=True, unit="s"),
    Option("settle_tol", "float", 1e-9, "relative contact-force spread over one window that counts as settled",
           lo=0.0, hi=1.0, hi_open=True),
    Option("settle_window", "float", 0.5, "settling window, longer than the slowest vehicle period",
           lo=0.0, hi=1e3, lo_open=True, unit="s"),
    Option("outputs_from", "choice", "static",
           '"static": each mapped output as its change from the last static equilibrium (as the built-in '
           'vehicles report cg_z, pitch, axle outputs); "fmu": the FMU\'s values as they are',
           choices=("static", "fmu")),
    Option("strict", "bool", False, "FMPy validation problems are errors (default: warnings, listed once)"),
    Option("instance_name", "str", None, "FMI instance name [default: the model name]"),
    Option("fmu_logging", "bool", False,
           "the FMU's own log messages (FMI loggingOn) go to the Python logger vehicle_models.fmu_vehicle"),
    Option("interface", "choice", "auto",
           '"auto": co-simulation where the FMU has it, else model exchange; "co-simulation" or '
           '"model-exchange" to choose (model exchange: CVODE between communication points)',
           choices=("auto", "co-simulation", "model-exchange")),
    Option("me_rtol", "float", 1e-10, "relative tolerance of CVODE for model-exchange-only FMUs",
           lo=0.0, hi=1e-2, lo_open=True),
)
"""Every option, in the order of the schema docstring."""

OPTION_NAMES: tuple[str, ...] = tuple(o.name for o in FMU_OPTIONS)


def describe_option(o: Option) -> str:
    """What values ``o`` allows, as the error messages say it."""
    if o.kind == "choice":
        return f"one of {list(o.choices)}"
    if o.kind == "bool":
        return "true or false"
    if o.kind == "str":
        return "a non-empty string"
    lb, rb = ("(" if o.lo_open else "["), (")" if o.hi_open else "]")
    what = "an integer" if o.kind == "int" else "a finite number"
    return f"{what} in {lb}{o.lo:g}, {o.hi:g}{rb}" + (f" [{o.unit}]" if o.unit else "")


def _check(o: Option, v: Any) -> Any:
    bad = ValueError(f"FmuVehicle {o.name} = {v!r} must be {describe_option(o)}")
    if o.kind == "choice":
        if v not in o.choices:
            raise bad
        return v
    if o.kind == "bool":
        if not isinstance(v, bool):
            raise bad
        return v
    if o.kind == "str":
        if not isinstance(v, str) or not v.strip():
            raise bad
        return v
    if isinstance(v, bool) or not isinstance(v, (int, float)) and not hasattr(v, "__float__"):
        raise bad
    if o.kind == "int":
        if int(v) != v:
            raise bad
        x: Any = int(v)
    else:
        x = float(v)
        if not math.isfinite(x):
            raise bad
    if (x <= o.lo if o.lo_open else x < o.lo) or (x >= o.hi if o.hi_open else x > o.hi):
        raise bad
    return x


def check_options(options: Mapping[str, Any]) -> dict[str, Any]:
    """Every option checked and completed with its default.

    Parameters
    ----------
    options : mapping
        ``{name: value}``; ``None`` values take the default.

    Returns
    -------
    dict
        All of :data:`OPTION_NAMES` -> checked value (``None`` where the
        default is derived at run time).

    Raises
    ------
    ValueError
        For an unknown name (listing the allowed ones) or a value outside its
        range (naming the option and the allowed values).
    """
    unknown = sorted(set(options) - set(OPTION_NAMES))
    if unknown:
        raise ValueError(f"FmuVehicle got unknown option(s) {unknown}; allowed: {sorted(OPTION_NAMES)}")
    out = {}
    for o in FMU_OPTIONS:
        v = options.get(o.name)
        out[o.name] = o.default if v is None else _check(o, v)
    return out


def template_lines(overrides: Mapping[str, str] | None = None) -> list[str]:
    """``# name = default   # doc`` lines of every option for the ``inspect-fmu`` template.

    ``overrides`` maps an option to the TOML text of a suggested value
    (written uncommented).
    """
    overrides = dict(overrides or {})
    lines = []
    for o in FMU_OPTIONS:
        if o.name in overrides:
            lines.append(f"{o.name} = {overrides[o.name]}   # {o.doc}")
            continue
        if o.default is None:
            value = "..."
        elif o.kind == "bool":
            value = "true" if o.default else "false"
        elif o.kind in ("choice", "str"):
            value = f'"{o.default}"'
        else:
            value = repr(o.default)
        lines.append(f"# {o.name} = {value}   # {o.doc}")
    return lines
