"""The vertical tyre force law, defined once for Python and numba code.

A point-contact penalty spring-dashpot that cannot pull::

    delta = z_surface - z_tyre          (compression of the undeformed tyre, > 0 in contact)
    fz    = max(0, k delta + c delta')  if delta > 0, else 0

:func:`tyre_law` is the scalar law as a numba function: the coupling's compiled
exchange (:mod:`cosim.exchange`) calls it inside its kernel, and
:func:`tyre_force` (all contacts at once, from Python: :mod:`cosim.tyre`,
:mod:`vehicle_models.fmu_vehicle`, the exported FMU) loops over it. It lives in
:mod:`vehicle_models` because vehicles with coupling-side tyres evaluate it
themselves (the FMU adapter's settling), and :mod:`vehicle_models` must not
import :mod:`cosim`.

>>> import numpy as np
>>> tyre_force(np.array([0.01, -0.01, 0.01]), np.array([0.0, 0.0, -1.0]), 1.0e6, 2.0e4).tolist()
[10000.0, 0.0, 0.0]
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

__all__ = ["tyre_law", "tyre_forces", "tyre_force"]


@njit(cache=True)
def tyre_law(delta, delta_dot, k, c):
    """Contact force of one tyre [N], positive up, never negative.

    Parameters
    ----------
    delta : float
        Compression ``z_surface - z_tyre`` [m] (> 0 in contact).
    delta_dot : float
        Its rate [m/s].
    k, c : float
        Tyre stiffness [N/m] and damping [N s/m].

    Returns
    -------
    float
        ``max(0, k delta + c delta_dot)`` for ``delta > 0``, else 0.
    """
    f = k * delta
    f += c * delta_dot
    if f < 0.0:
        f = 0.0
    return f * (1.0 if delta > 0.0 else 0.0)


@njit(cache=True)
def tyre_forces(delta, delta_dot, k, c, out):
    """:func:`tyre_law` of every contact: ``out[i] = tyre_law(delta[i], delta_dot[i], k[i], c[i])``.

    Parameters
    ----------
    delta, delta_dot, k, c : ndarray (n,)
        As in :func:`tyre_law` [m], [m/s], [N/m], [N s/m].
    out : ndarray (n,)
        Output: the forces [N].
    """
    for i in range(out.size):
        out[i] = tyre_law(delta[i], delta_dot[i], k[i], c[i])


def tyre_force(delta: ArrayLike, delta_dot: ArrayLike, k: ArrayLike, c: ArrayLike,
               out: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """Vertical contact force of penalty spring-dashpot tyres that cannot pull (:func:`tyre_law`).

    Parameters
    ----------
    delta : array_like (n,)
        Tyre compression ``z_surface - z_tyre`` [m] (> 0 in contact).
    delta_dot : array_like (n,)
        Its rate [m/s].
    k, c : array_like (n,) or scalar
        Tyre stiffness [N/m] and damping [N s/m].
    out : ndarray (n,), optional
        Preallocated result.

    Returns
    -------
    ndarray (n,)
        ``fz`` [N], positive up on the tyre, never negative; zero where
        ``delta <= 0`` (no contact) and where the dashpot would pull the
        tyre down (``k delta + c delta_dot < 0``). Broadcast shape of the
        inputs (0-d for scalars).
    """
    arrays = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (delta, delta_dot, k, c)))
    shape = arrays[0].shape
    flat = [np.ascontiguousarray(a).reshape(-1) for a in arrays]
    res = np.empty(shape) if out is None else out
    if res.shape != shape:
        raise ValueError(f"out has shape {res.shape}, expected {shape}")
    if res.flags.c_contiguous:
        tyre_forces(flat[0], flat[1], flat[2], flat[3], res.reshape(-1))
    else:
        tmp = np.empty(flat[0].size)
        tyre_forces(flat[0], flat[1], flat[2], flat[3], tmp)
        res[...] = tmp.reshape(shape)
    return res
