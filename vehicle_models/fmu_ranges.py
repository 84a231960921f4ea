"""Start values of an FMU against its own limits and against our vehicle parameter ranges.

:func:`start_value_problems` checks every numeric start value a scenario gives an FMU
(``[vehicle.fmu.start_values]``) before anything runs:

* against the variable's ``min``/``max`` in the FMU's ``modelDescription.xml``
  (on the variable, else on its declared type);
* where the variable is one of ours under another name (:data:`MAPPED`), against the
  range the built-in vehicles enforce for that parameter (the same check, run through
  :class:`vehicle_models.params.TyreParams`, so the ranges have one definition): the
  tyre stiffness and damping of a mapped contact (``<contact>.stiffness``, ``<contact>.damping``
  with ``<contact>`` one of the scenario's contact names: the convention of the FMUs written by
  ``cosim export-fmu``) and the internal step ``max_substep`` of those FMUs.

Each problem names the variable, the value and the allowed range with its source.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from .params import TyreParams

__all__ = ["MAPPED", "start_value_problems", "fmu_limits"]


def _tyre(field: str) -> Callable[[float], None]:
    def check(value: float) -> None:
        TyreParams(**{field: value})  # raises ValueError naming TyreParams.<field> and its range

    return check


def _substep(value: float) -> None:
    if not (math.isfinite(value) and 0.0 < value <= 1.0):
        raise ValueError(f"max_substep = {value!r} is outside the allowed range (0, 1] s (the longest internal"
                         " vehicle step: it must be positive)")


#: FMU variable names that are vehicle parameters of ours (``{c}``: a contact name) ->
#: (our parameter, its check raising ValueError with the range)
MAPPED: tuple[tuple[str, str, Callable[[float], None]], ...] = (
    ("{c}.stiffness", "TyreParams.stiffness", _tyre("stiffness")),
    ("{c}.damping", "TyreParams.damping", _tyre("damping")),
    ("max_substep", "the exported vehicles' max_substep", _substep),
)


def _number(text: Any) -> float | None:
    if text is None:
        return None
    try:
        return float(text)
    except (TypeError, ValueError):
        return None


def fmu_limits(variable: Any) -> tuple[float | None, float | None]:
    """``(min, max)`` of a model-description variable (its own, else its declared type's); ``None`` where absent."""
    dt = getattr(variable, "declaredType", None)
    lo = _number(getattr(variable, "min", None))
    hi = _number(getattr(variable, "max", None))
    if lo is None and dt is not None:
        lo = _number(getattr(dt, "min", None))
    if hi is None and dt is not None:
        hi = _number(getattr(dt, "max", None))
    return lo, hi


def start_value_problems(model_description: Any, start_values: Mapping[str, Any],
                         contact_names: Sequence[str] = ()) -> list[tuple[str, str]]:
    """Start values outside the FMU's own limits or outside our range of a mapped parameter.

    Parameters
    ----------
    model_description : fmpy.model_description.ModelDescription
        The FMU's description (:func:`vehicle_models.fmu_description.open_model_description`).
    start_values : mapping
        ``{FMU variable: value}``; booleans, strings and unknown names are left to the adapter.
    contact_names : sequence of str
        The vehicle's contact names (for the ``<contact>.stiffness`` / ``.damping`` mapping).

    Returns
    -------
    list of (str, str)
        ``(variable name, message)`` per problem, in the order given; empty when all fit.
    """
    variables = {v.name: v for v in model_description.modelVariables}

    def mapped_names(pattern: str, contacts: Sequence[str]) -> set[str]:
        return {pattern.format(c=c) for c in contacts} if "{c}" in pattern else {pattern}

    problems: list[tuple[str, str]] = []
    for name, value in start_values.items():
        v = variables.get(name)
        if v is None or isinstance(value, (bool, str)) or not isinstance(value, (int, float)):
            continue
        x = float(value)
        if not math.isfinite(x):
            problems.append((name, f"start value {value!r} for {name!r} is not a finite number"))
            continue
        lo, hi = fmu_limits(v)
        if (lo is not None and x < lo) or (hi is not None and x > hi):
            rng = f"[{'-inf' if lo is None else repr(lo)}, {'inf' if hi is None else repr(hi)}]"
            problems.append((name, f"start value {value!r} for {name!r} is outside the FMU's own range {rng}"
                                   " (min/max in its modelDescription.xml)"))
            continue
        for pattern, ours, check in MAPPED:
            if name in mapped_names(pattern, contact_names):
                try:
                    check(x)
                except ValueError as exc:
                    problems.append((name, f"start value {value!r} for {name!r} (our {ours}): {exc}, the range of"
                                           " the built-in vehicles"))
                break
    return problems
