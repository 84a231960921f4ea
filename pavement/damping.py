"""Frequency-band damping by relaxation mechanisms (constant damping ratio over a band).

Why
---
Rayleigh damping ``C = alpha M + beta K`` damps the highest mesh frequencies
heavily (ratio ``beta omega / 2``) and, evaluated with the lagged velocity of
central differences, shortens the stable step to ``(2/omega)(sqrt(1 + xi^2) -
xi)``: for Table 1 with 2 % over 2-100 Hz, ``xi`` is about 2 at the thin
asphalt elements' ``omega_max`` and the step 4.7x shorter than the undamped
one. Between its two anchor frequencies its ratio also sags (0.55 % at 14 Hz
for 2 % at 2 and 100 Hz).

How
---
As wave-propagation codes model constant Q, each layer gets ``n`` standard
linear solid (Zener) mechanisms in parallel: a generalised Maxwell solid
with relaxation times ``tau_j`` spread over the band and strengths
``Delta_j`` fitted so that the damping ratio ``Im M / (2 Re M)`` of the
complex modulus

    M(omega) = M_R (1 + sum_j Delta_j i omega tau_j / (1 + i omega tau_j))

is the target over the band (linear least squares on a log-spaced grid, the
``tau_j`` placed by a one-parameter search; 3 mechanisms hold 2 % to
+-2 % of itself over 2-100 Hz). This *is* a Prony series, so the layer
becomes a viscoelastic :class:`~pavement.materials.Layer` and the explicit
solver's exact nodal Maxwell-branch histories (:mod:`pavement.viscoelastic`)
carry it: fused into the element pass, advanced inside the step, no extra
pass over the mesh. Its forces respond to displacement increments through
the exponential recursion, which is unconditionally stable, so the stable
step is that of the instantaneous (unrelaxed) modulus ``M_R (1 + sum Delta)``.

Reference modulus
-----------------
A damped material has no single modulus (it disperses: the storage modulus
grows by about ``(4 zeta / pi) ln(f2 / f1)`` across the band). The layer's
``E`` is taken as the storage modulus at the reference frequency, by default
the band's geometric centre ``sqrt(f1 f2)``, so wave speeds inside the band
stay within a few percent of the elastic model's. Consequences, stated:
the relaxed (static, long-term) modulus is lower than ``E`` (for 2 % over
2-100 Hz by 8.3 %: a static deflection 9 % larger, which the coupled static
start uses, see :meth:`pavement.materials.Layer.long_term`), and the
instantaneous modulus higher (by 9.1 %: the stable step 4.3 % shorter than the
undamped one, against 4.7x shorter with Rayleigh damping).

>>> tau, delta = band_mechanisms(0.02, 2.0, 100.0)
>>> w = 2 * np.pi * np.geomspace(2.0, 100.0, 50)
>>> bool(np.abs(damping_ratio(w, tau, delta) / 0.02 - 1).max() < 0.03)
True
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from pavement.materials import Layer

__all__ = ["DEFAULT_MECHANISMS", "band_mechanisms", "scaled_mechanisms", "complex_modulus", "damping_ratio", "band_damped_layer"]

#: Mechanisms per layer by default: 3 hold the ratio to +-2 % of itself over
#: 2-100 Hz (2 give +-12 %, 4 +-1.3 %); each costs one history field.
DEFAULT_MECHANISMS = 3
_GRID = 400  # log-spaced fitting frequencies across the band
_PADS = np.linspace(-1.5, 1.5, 121)  # placement search: outer tau_j at the band edges -/+ this (ln omega)


def complex_modulus(omega: NDArray, tau: NDArray, delta: NDArray) -> NDArray[np.complex128]:
    """``M(omega) / M_R`` of the mechanisms (module docstring), shape of ``omega`` [rad/s]."""
    wt = np.asarray(omega, dtype=float)[..., None] * np.asarray(tau, dtype=float)
    return 1.0 + (np.asarray(delta, dtype=float) * (1j * wt) / (1.0 + 1j * wt)).sum(axis=-1)


def damping_ratio(omega: NDArray, tau: NDArray, delta: NDArray) -> NDArray[np.float64]:
    """Damping ratio ``Im M / (2 Re M)`` at ``omega`` [rad/s]: that of a lightly damped mode of that frequency."""
    m = complex_modulus(omega, tau, delta)
    return m.imag / (2.0 * m.real)


def _fit(zeta: float, w: NDArray, lo: float, hi: float, n: int, pad: float):
    lnw = np.array([0.5 * (lo + hi)]) if n == 1 else np.linspace(lo - pad, hi + pad, n)
    tau = np.exp(-lnw)
    wt = w[:, None] * tau[None, :]
    A = (wt - 2.0 * zeta * wt * wt) / (1.0 + wt * wt)
    delta = np.linalg.lstsq(A, np.full(w.size, 2.0 * zeta), rcond=None)[0]
    return tau, delta


def band_mechanisms(zeta: float, f1: float, f2: float, n: int = DEFAULT_MECHANISMS) -> tuple[NDArray, NDArray]:
    """Relaxation times and strengths of ``n`` mechanisms giving damping ratio ``zeta`` over ``[f1, f2]``.

    Parameters
    ----------
    zeta : float
        Target damping ratio, ``0 < zeta <= 0.25``.
    f1, f2 : float
        Band [Hz], ``0 < f1 < f2``.
    n : int
        Number of mechanisms, 1..8.

    Returns
    -------
    tau : ndarray (n,)
        Relaxation times [s], descending.
    delta : ndarray (n,)
        Strengths relative to the relaxed modulus (all > 0).

    The fit minimises the squared ``Im M - 2 zeta Re M`` on a log grid of the
    band (linear in ``delta``) for each placement of the ``tau_j`` (evenly in
    ``ln omega``, the outer ones ``pad`` beyond the band edges) and keeps the
    placement with the smallest largest relative error of the ratio.
    """
    if not (0.0 < zeta <= 0.25):
        raise ValueError(f"damping ratio zeta={zeta!r} must be in (0, 0.25] for band damping")
    if not (0.0 < f1 < f2 and math.isfinite(f2)):
        raise ValueError(f"damping band must satisfy 0 < f1 < f2, got f1={f1!r}, f2={f2!r}")
    if not (1 <= int(n) <= 8) or int(n) != n:
        raise ValueError(f"number of damping mechanisms n={n!r} must be an integer in 1..8")
    n = int(n)
    w = 2.0 * math.pi * np.geomspace(f1, f2, _GRID)
    lo, hi = math.log(2.0 * math.pi * f1), math.log(2.0 * math.pi * f2)
    best = None
    for pad in _PADS[:1] if n == 1 else _PADS:
        tau, delta = _fit(zeta, w, lo, hi, n, float(pad))
        if not np.all(delta > 0):
            continue
        err = float(np.abs(damping_ratio(w, tau, delta) / zeta - 1.0).max())
        if best is None or err < best[0]:
            best = (err, tau, delta)
    if best is None:
        raise ValueError(f"no positive {n}-mechanism fit of damping ratio {zeta} over [{f1}, {f2}] Hz")
    return best[1], best[2]


def scaled_mechanisms(zeta: float, f1: float, f2: float, tau: NDArray, shape: NDArray) -> NDArray[np.float64]:
    """Strengths ``s * shape`` of given mechanisms with the one amplitude ``s`` that fits ``zeta`` best over the band.

    Layers of different damping ratios then share one normalised series
    (proportional Prony weights), which keeps the explicit solver's fused form
    (one combined history field, :mod:`pavement.viscoelastic`). Same least
    squares as :func:`band_mechanisms`, in the single unknown ``s``; with the
    ``zeta`` that ``shape`` was fitted for, ``s = 1``.
    """
    if not (0.0 < zeta <= 0.25):
        raise ValueError(f"damping ratio zeta={zeta!r} must be in (0, 0.25] for band damping")
    w = 2.0 * math.pi * np.geomspace(f1, f2, _GRID)
    wt = w[:, None] * np.asarray(tau, dtype=float)[None, :]
    a = ((wt - 2.0 * zeta * wt * wt) / (1.0 + wt * wt)) @ np.asarray(shape, dtype=float)
    return float(a @ np.full(w.size, 2.0 * zeta) / (a @ a)) * np.asarray(shape, dtype=float)


def band_damped_layer(layer: Layer, zeta: float, f1: float, f2: float, n: int = DEFAULT_MECHANISMS,
                      f_ref: float | None = None, shape: tuple[NDArray, NDArray] | None = None) -> Layer:
    """Copy of an elastic layer with frequency-band damping as a Prony series.

    Parameters
    ----------
    layer : Layer
        Elastic layer (no Prony terms, no Rayleigh coefficients); its ``E`` is
        the storage modulus at ``f_ref``.
    zeta, f1, f2, n
        See :func:`band_mechanisms`. ``zeta = 0`` returns ``layer`` unchanged.
    f_ref : float, optional
        Reference frequency [Hz] (default ``sqrt(f1 f2)``).
    shape : (tau, delta), optional
        Mechanisms of :func:`band_mechanisms` (for another ratio) to reuse:
        only their amplitude is fitted (:func:`scaled_mechanisms`), so layers
        of different ratios keep proportional series. ``n`` is then ignored.

    Returns
    -------
    Layer
        ``E`` = instantaneous modulus ``E_R (1 + sum Delta)``, ``prony`` =
        ``(Delta_j / (1 + sum Delta), tau_j)``; ``E_static`` and the rest as given.
    """
    if layer.prony:
        raise ValueError(f"layer {layer.name!r} is already viscoelastic (Prony terms): its series is its damping")
    if layer.alpha or layer.beta:
        raise ValueError(f"layer {layer.name!r} has Rayleigh damping; give band damping to an undamped layer")
    if zeta == 0.0:
        return layer
    if shape is None:
        tau, delta = band_mechanisms(zeta, f1, f2, n)
    else:
        tau = np.asarray(shape[0], dtype=float)
        delta = scaled_mechanisms(zeta, f1, f2, tau, shape[1])
    fr = math.sqrt(f1 * f2) if f_ref is None else float(f_ref)
    if not (fr > 0 and math.isfinite(fr)):
        raise ValueError(f"reference frequency f_ref={f_ref!r} must be > 0 Hz")
    e_relaxed = layer.E / float(complex_modulus(np.array(2.0 * math.pi * fr), tau, delta).real)
    total = 1.0 + float(delta.sum())
    prony = tuple((float(d / total), float(t)) for d, t in zip(delta, tau, strict=True))
    return replace(layer, E=e_relaxed * total, prony=prony)
