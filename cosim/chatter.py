"""Contact-chatter guard of the coupling master: a tyre force oscillating at the step frequency.

An explicit exchange (the force of ``t_n`` held over a communication step ``h``)
of a mass ``m`` on a tyre spring ``k`` is stable only for ``omega h < 2``
(``omega^2 = k / m``; less with the midpoint extrapolation). Beyond it the
contact force flips every communication step with a growing amplitude, or
(once it saturates at zero: tyres cannot pull) the tyre leaves and re-enters
contact every step; the run then goes on producing numbers that mean nothing
(the issue's 1e9 N/m tyre on a 1 kg mass chattered between 0 and 129 kN).

:func:`chatter_update` is the per-contact test, called by
:meth:`cosim.master.Coupling.exchange` at every communication point with the
contact forces ``F``: it trips when, for one contact,

* the increment ``dF = F - F_last`` alternated in sign at :data:`N_GROWING`
  consecutive communication points and its magnitude grew by more than
  :data:`GROWTH` from the run's second alternation on (an oscillation that
  decays or holds its amplitude does not trip, nor does the decaying flicker
  after one jump that a tyre leaving the road shows: measured on an ISO
  class-G road, 1.9 kN, 0, 2.4 kN, 0, 2.3 kN, ... dying out in 40 steps), or
* the contact opened or closed (``F > 0`` toggled) at :data:`N_TOGGLING`
  consecutive points with a force in contact above :data:`TOGGLE_LOAD` times the
  contact's reference force (its force when the guard started: the static
  force). A tyre that bounces off the road every step must be thrown off by
  its own force, so that force is large; a tyre grazing the road at the edge
  of contact flickers with a small force (measured on an ISO class-G road:
  2 kN against the 26 kN static load) and does not count, or
* the force more than doubled at :data:`N_RUNAWAY` consecutive points (the same
  instability without the sign change: a 0.05 kg wheel on a 1e9 N/m tyre at a
  20 us step grows 27-fold per step). A tyre landing after a jump does not
  double its force at consecutive steps for long: its force grows about
  linearly from contact (x2, x1.5, x1.33, ...).

Increments below ``1e-9 |F| + 1e-6 N`` (round-off) count as no change. When it
trips, the master first runs the pavement's health check: a pavement stepped
beyond its stable step makes the tyre forces chatter too, and its own
:class:`pavement.explicit.InstabilityError` (node, layer, stable step) is the
right diagnosis then. A
physical oscillation cannot trigger it: its period spans many steps (the
highest vehicle mode, the wheel hop at 10-15 Hz, lasts thousands of 20 us steps),
and a bouncing tyre stays off the road for many steps. The cost is one compiled
call on a few numbers per step (measured in ``tests/test_chatter.py``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["N_GROWING", "N_TOGGLING", "N_RUNAWAY", "GROWTH", "TOGGLE_LOAD", "ChatterError", "new_guard", "prime", "chatter_update", "diagnosis"]

#: consecutive communication points with alternating, growing force increments that trip the guard
N_GROWING = 12
#: consecutive communication points at which the tyre left or re-entered contact that trip the guard
N_TOGGLING = 8

#: growth of the increment's magnitude over the run of alternations that counts as "growing"
GROWTH = 2.0
#: consecutive communication points at which the force more than doubled that trip the guard (runaway)
N_RUNAWAY = 6

#: a toggle counts only when the force in contact exceeds this fraction of the contact's reference force
TOGGLE_LOAD = 0.5

# rows of the guard state (float64, (G_ROWS, n))
G_LAST, G_DPREV, G_GROW, G_TOGGLE, G_AMP, G_AMP0, G_RUN, G_REF = 0, 1, 2, 3, 4, 5, 6, 7
G_ROWS = 8


class ChatterError(RuntimeError):
    """A tyre force oscillates at the step frequency (the exchange is unstable for this tyre and step).

    Attributes
    ----------
    contact : str
        The contact (tyre) name.
    time : float
        Simulated time of the detection [s].
    frequency : float
        The oscillation frequency ``1 / (2 h)`` [Hz], ``h`` the communication step.
    """

    def __init__(self, message: str, *, contact: str, time: float, frequency: float) -> None:
        super().__init__(message)
        self.contact = contact
        self.time = time
        self.frequency = frequency


def new_guard(n: int) -> np.ndarray:
    """A zeroed guard state for ``n`` contacts, shape ``(G_ROWS, n)`` (prime it with :func:`prime`)."""
    return np.zeros((G_ROWS, n))


def prime(g: np.ndarray, f: np.ndarray) -> None:
    """Start the guard from the contact forces ``f`` (n,) [N]: the last force and the reference force."""
    g[...] = 0.0
    g[G_LAST] = f
    g[G_REF] = np.abs(f)


@njit(cache=True)
def chatter_update(f, g, n_growing, n_toggling, n_runaway):
    """Advance the guard by one communication point with the contact forces ``f`` (n,) [N].

    ``g`` (:func:`new_guard`) holds per contact the force of the last point, the last increment,
    the length of the current run of sign alternations and the increment's magnitude at its start,
    the number of contact toggles in a row and the last increment's magnitude. Returns the first
    contact that trips, or -1.
    """
    trip = -1
    for i in range(f.shape[0]):
        last = g[G_LAST, i]
        d = f[i] - last
        floor = 1e-9 * max(abs(f[i]), abs(last)) + 1e-6
        dp = g[G_DPREV, i]
        if abs(d) > floor and d * dp < 0.0:
            g[G_GROW, i] += 1.0
            if g[G_GROW, i] == 2.0:  # the run's reference amplitude: after a first jump, not before it
                g[G_AMP0, i] = abs(d)
        else:
            g[G_GROW, i] = 0.0
        if (f[i] > 0.0) != (last > 0.0) and max(f[i], last) > TOGGLE_LOAD * max(g[G_REF, i], 1.0):
            g[G_TOGGLE, i] += 1.0
        else:
            g[G_TOGGLE, i] = 0.0
        if abs(last) > floor and abs(f[i]) > 2.0 * abs(last):
            g[G_RUN, i] += 1.0
        else:
            g[G_RUN, i] = 0.0
        g[G_DPREV, i] = d if abs(d) > floor else 0.0
        g[G_AMP, i] = abs(d)
        g[G_LAST, i] = f[i]
        growing = g[G_GROW, i] >= n_growing and abs(d) > GROWTH * g[G_AMP0, i]
        if trip < 0 and (growing or g[G_TOGGLE, i] >= n_toggling or g[G_RUN, i] >= n_runaway):
            trip = i
    return trip


def diagnosis(i: int, g: np.ndarray, *, name: str, time: float, h: float, dt: float, k: int,
              stiffness: float, causality: str) -> ChatterError:
    """The error for contact ``i`` that tripped: which tyre, the frequency and the likely cause."""
    freq = 1.0 / (2.0 * h)
    runaway = g[G_RUN, i] >= N_RUNAWAY
    if runaway:
        how = f"the force more than doubled at {int(g[G_RUN, i])} communication points in a row"
    elif g[G_TOGGLE, i] >= N_TOGGLING:
        how = f"the tyre left and re-entered contact at {int(g[G_TOGGLE, i])} communication points in a row"
    else:
        how = (f"the force increment changed sign at {int(g[G_GROW, i])} communication points in a row while its"
               f" magnitude grew {g[G_AMP, i] / max(g[G_AMP0, i], 1e-300):.3g} times")
    step = (f"the communication step h = {h:.4g} s" + (f" (= {k} x the pavement step {dt:.4g} s)" if k > 1 else
                                                       " (the pavement step)"))
    if stiffness > 0.0:
        cause = (f"the tyre stiffness {stiffness:.4g} N/m is too high for {step}: an explicit exchange of a mass m"
                 f" on this tyre is stable only for m > k h^2 / 4 = {stiffness * h * h / 4.0:.4g} kg (less with the"
                 " force extrapolation), so the mass on the tyre (the unsprung mass) is too small")
    else:
        cause = (f"the tyre inside the FMU (causality '{causality}') is too stiff for {step}: an explicit exchange"
                 " of a mass m on a tyre of stiffness k is stable only for k h^2 / m < 4")
    what = ("its force runs away from one communication step to the next" if runaway else
            f"its force oscillates at the step frequency 1/(2h) = {freq:.4g} Hz")
    msg = (f"contact chatter: tyre {name!r} at t = {time:.6g} s: {what} ({how}; last change {g[G_AMP, i]:.4g} N, force now {g[G_LAST, i]:.4g} N)."
           f" Likely cause: {cause}. Lower the tyre stiffness, raise the unsprung mass, or shorten the communication"
           " step (vehicle.fmu.step_multiple, solver.dt); the results up to here are kept")
    return ChatterError(msg, contact=name, time=time, frequency=freq)
