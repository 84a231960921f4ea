"""Vehicle models for the coupling.

``import vehicle_models`` is light: the parameter presets and the NumPy
:class:`QuarterCar` load eagerly, the Exudyn-based classes (and the FMU
adapter ``FmuVehicle``) only on first access (``vehicle_models.ExudynTruck``
imports :mod:`exudyn` then).

>>> import vehicle_models as vm
>>> car = vm.QuarterCar(vm.quarter_car_default())
>>> round(float(car.static_equilibrium([0.0])[0]))
26160
"""

from __future__ import annotations

import importlib
from typing import Any

from .params import (
    GRAVITY,
    AxleParams,
    HalfTruckParams,
    LinearSystem,
    QuarterCarParams,
    TruckParams,
    TyreParams,
    eq1168g1,
    half_truck,
    quarter_car_default,
)
from .params import __all__ as _params_all
from .quarter_car import QuarterCar
from .travel import SpeedProfile

_LAZY = {
    "ExudynQuarterCar": "exudyn_vehicle",
    "ExudynHalfTruck": "exudyn_vehicle",
    "ExudynTruck": "exudyn_vehicle",
    "FmuVehicle": "fmu_vehicle",
    "ContactMap": "fmu_vehicle",
    "FmuError": "fmu_vehicle",
    "inspect_fmu": "fmu_vehicle",
}

__all__ = [*_params_all, "QuarterCar", "SpeedProfile", *_LAZY]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        module = importlib.import_module(f".{_LAZY[name]}", __name__)
        return getattr(module, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
