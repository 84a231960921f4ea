"""Model-exchange FMUs as co-simulation steps: CVODE (FMPy's ``fmpy.sundials``) between communication points.

:class:`MeStepper` gives a model-exchange instance the one operation
:class:`~vehicle_models.fmu_vehicle.FmuVehicle` needs, ``advance(t, dt)``:
integrate the FMU's continuous states from ``t`` to ``t + dt`` with the
inputs held (zero-order hold, as a co-simulation FMU sees them), handling
time, state and step events the way FMPy's own ``simulate_fmu`` does
(``enterEventMode`` / discrete-state iteration / ``enterContinuousTimeMode``,
then a solver restart).

Accuracy
--------
CVODE's BDF method with relative tolerance ``rtol`` (``[vehicle.fmu]
me_rtol``, default 1e-10) and absolute tolerance ``rtol`` x the FMU's state
nominals (1 where the FMU gives none). The solver restarts whenever the held
inputs changed since the last step (a jump of the right-hand side must not
be integrated across with the old history), so on a moving surface every
communication step is a fresh initial-value problem and the error grows
with the number of steps. Measured (``tests/test_fmu_me.py``): a
model-exchange quarter car against the co-simulation build of the same
equations (RK4, 0.25 ms sub-steps), 5 mm / 3 Hz road, 1000 communication
steps of 1 ms, max body-displacement difference relative to its amplitude:
7.0e-4, 1.1e-5, 1.3e-7 at rtol = 1e-6, 1e-8, 1e-10 (about 1000 rtol, i.e.
rtol per communication step); the static force agrees to 1e-10. The
communication step adds the same zero-order-hold error as for a
co-simulation FMU (first order in ``dt``; module docstring of
:mod:`vehicle_models.fmu_vehicle`).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from .fmu_description import FmuError

__all__ = ["MeStepper", "initialize_model_exchange"]

logger = logging.getLogger(__name__)


class _HeldInputs:
    """FMPy's solver re-applies inputs inside its root function; ours are held by the adapter."""

    def apply(self, *_args: Any, **_kwargs: Any) -> None:
        return None


def initialize_model_exchange(fmu: Any, fmi3: bool) -> tuple[bool, float]:
    """Event iteration after ``exitInitializationMode``, then continuous-time mode.

    Returns
    -------
    (bool, float)
        Whether a next time event is defined, and its time [s].
    """
    need, terminate, defined, t_next = True, False, False, math.inf
    while need and not terminate:
        if fmi3:
            need, terminate, _nom, _val, defined, t_next = fmu.updateDiscreteStates()
        else:
            need, terminate, _nom, _val, defined, t_next = fmu.newDiscreteStates()
    if terminate:
        raise FmuError("the model-exchange FMU asked to terminate during its initial event update")
    fmu.enterContinuousTimeMode()
    return bool(defined), float(t_next)


class MeStepper:
    """CVODE integration of one model-exchange instance between communication points.

    Parameters
    ----------
    fmu : fmpy.fmi2.FMU2Model or fmpy.fmi3.FMU3Model
        An initialized instance in continuous-time mode.
    md : fmpy model description
        Its model description.
    start_time : float
        Time of the instance [s].
    rtol : float
        CVODE relative tolerance (absolute: ``rtol`` x the state nominals).
    inputs : callable
        ``inputs() -> ndarray``: the held input values; a change since the
        last step restarts the solver.
    next_event : (bool, float)
        From :func:`initialize_model_exchange`.
    """

    def __init__(self, fmu: Any, md: Any, start_time: float, rtol: float, inputs: Callable[[], np.ndarray],
                 next_event: tuple[bool, float]) -> None:
        from fmpy.sundials import CVodeSolver

        self.fmu = fmu
        self.fmi3 = md.fmiVersion.startswith("3")
        self.nx = int(md.numberOfContinuousStates)
        self.nz = int(md.numberOfEventIndicators)
        self.step_event_needed = bool(md.modelExchange.needsCompletedIntegratorStep)
        self._inputs = inputs
        self._last_inputs = np.array(inputs(), dtype=float)
        self.event_defined, self.t_event = next_event
        self.n_restarts = 0
        self.solver = CVodeSolver(
            nx=self.nx,
            nz=self.nz,
            get_x=fmu.getContinuousStates,
            set_x=fmu.setContinuousStates,
            get_dx=fmu.getContinuousStateDerivatives if self.fmi3 else fmu.getDerivatives,
            get_z=fmu.getEventIndicators,
            get_nominals=fmu.getNominalsOfContinuousStates,
            set_time=fmu.setTime,
            input=_HeldInputs(),
            startTime=float(start_time),
            relativeTolerance=float(rtol),
            maxNumSteps=100000,
        )

    def reset(self, t: float) -> None:
        """Restart the solver from the instance's current states at time ``t`` [s] (after a set state)."""
        self.fmu.setTime(t)
        self.solver.reset(t)
        self._last_inputs = np.array(self._inputs(), dtype=float)
        self.n_restarts += 1

    def advance(self, t: float, dt: float) -> None:
        """Integrate from ``t`` to ``t + dt`` [s] with the inputs held, handling events on the way."""
        u = np.asarray(self._inputs(), dtype=float)
        if u.shape != self._last_inputs.shape or not np.array_equal(u, self._last_inputs):
            self.reset(t)
        t_end = t + dt
        time = t
        tol = 1e-12 * max(1.0, abs(t_end))
        while time < t_end - tol:
            target = t_end
            time_event = self.event_defined and self.t_event < t_end - tol
            if time_event:
                target = max(self.t_event, time)
            try:
                state_event, _roots, time = self.solver.step(time, target)
            except RuntimeError as exc:
                raise FmuError(f"CVODE failed between t = {t!r} and {t_end!r} s: {exc}") from exc
            self.fmu.setTime(time)
            step_event = False
            if self.step_event_needed:
                step_event, terminate = self.fmu.completedIntegratorStep()
                if terminate:
                    raise FmuError(f"the model-exchange FMU asked to terminate at t = {time!r} s")
            at_time_event = time_event and abs(time - self.t_event) <= tol
            if state_event or at_time_event or step_event:
                self._event(time)
        self.fmu.setTime(t_end)

    def _event(self, time: float) -> None:
        fmu = self.fmu
        fmu.enterEventMode()
        self.event_defined, self.t_event = initialize_model_exchange(fmu, self.fmi3)
        self.solver.reset(time)
        self.n_restarts += 1
