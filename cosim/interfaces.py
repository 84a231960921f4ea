"""Re-export of :mod:`vehicle_models.interfaces` (the interfaces live below both packages).

Existing code that imports ``cosim.interfaces`` keeps working; new code imports
:mod:`vehicle_models.interfaces`.
"""

from vehicle_models.interfaces import (  # noqa: F401
    Causality,
    CausalityError,
    PavementModel,
    TyreSet,
    VehicleModel,
    __all__,
)
