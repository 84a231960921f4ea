"""ISO 2631-1:1997 frequency weighting W_k (vertical whole-body vibration) and its RMS measures.

The weighting is the product of four analogue filters (ISO 2631-1 Annex A,
Table A.2 parameters for W_k, gain k = 1), with ``s = j 2 pi f``:

* band-limiting high-pass, ``f1 = 0.4 Hz``, ``Q1 = 1/sqrt(2)``:
  ``H_h = s^2 / (s^2 + w1 s / Q1 + w1^2)``
* band-limiting low-pass, ``f2 = 100 Hz``, ``Q2 = 1/sqrt(2)``:
  ``H_l = w2^2 / (s^2 + w2 s / Q2 + w2^2)``
* acceleration-velocity transition, ``f3 = f4 = 12.5 Hz``, ``Q4 = 0.63``:
  ``H_t = (1 + s/w3) / (1 + s/(Q4 w4) + s^2/w4^2)``
* upward step, ``f5 = 2.37 Hz``, ``Q5 = 0.91``, ``f6 = 3.35 Hz``, ``Q6 = 0.91``:
  ``H_s = (1 + s/(Q5 w5) + s^2/w5^2) / (1 + s/(Q6 w6) + s^2/w6^2) (w5/w6)^2``

:func:`wk_gain` evaluates ``|H_h H_l H_t H_s|``; it reproduces the standard's
tabulated W_k weights (Table 3, 0.1-400 Hz) to their printed precision
(``tests/test_sweep_metrics.py``). :func:`wk_filter` applies the weighting to a
sampled signal as a cascade of second-order digital sections obtained by the
bilinear transform, each section's characteristic frequencies pre-warped so
that they are exact; the remaining warping is ``~(pi f / fs)^2 / 3`` relative
(measured: 0.2 % at 31.5 Hz and 3.3 % at 100 Hz for ``fs = 1 kHz``; 0.03 % at
100 Hz for ``fs = 10 kHz``). Coupled runs sample at ``1 / (dt sample_every)``,
typically 1-5 kHz.

>>> round(float(wk_gain(5.0)), 3)
1.039
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["WK_PARAMETERS", "wk_gain", "wk_sos", "wk_filter", "weighted_rms", "crest_factor"]

#: ISO 2631-1 Table A.2, weighting W_k: frequencies [Hz] and quality factors
WK_PARAMETERS = {"f1": 0.4, "f2": 100.0, "f3": 12.5, "f4": 12.5, "Q4": 0.63,
                 "f5": 2.37, "Q5": 0.91, "f6": 3.35, "Q6": 0.91}

_Q12 = 1.0 / math.sqrt(2.0)


def _sections(warp):
    """Analogue second-order sections ``(b, a)`` (coefficients of s^2, s, 1) with angular frequencies ``warp(f)``."""
    p = WK_PARAMETERS
    w1, w2, w3, w4, w5, w6 = (warp(p[k]) for k in ("f1", "f2", "f3", "f4", "f5", "f6"))
    return [
        ((1.0, 0.0, 0.0), (1.0, w1 / _Q12, w1 * w1)),                                    # high-pass
        ((0.0, 0.0, w2 * w2), (1.0, w2 / _Q12, w2 * w2)),                                # low-pass
        ((0.0, 1.0 / w3, 1.0), (1.0 / w4**2, 1.0 / (p["Q4"] * w4), 1.0)),              # a-v transition
        (tuple(c * (w5 / w6) ** 2 for c in (1.0 / w5**2, 1.0 / (p["Q5"] * w5), 1.0)),  # upward step
         (1.0 / w6**2, 1.0 / (p["Q6"] * w6), 1.0)),
    ]


def wk_gain(f: ArrayLike) -> NDArray[np.float64]:
    """Modulus of the analogue W_k weighting at frequencies ``f`` [Hz] (any shape) [-]."""
    s = 2j * np.pi * np.asarray(f, float)
    h = np.ones_like(s)
    for b, a in _sections(lambda x: 2.0 * math.pi * x):
        h = h * np.polyval(b, s) / np.polyval(a, s)
    return np.abs(h)


def wk_sos(fs: float) -> NDArray[np.float64]:
    """Second-order sections (``scipy.signal.sosfilt`` layout, shape (4, 6)) of W_k at sample rate ``fs`` [Hz].

    Bilinear transform with each section's frequencies pre-warped,
    ``w -> 2 fs tan(w / (2 fs))``. Needs ``fs > 2 f2 = 200 Hz`` (the low-pass
    corner below Nyquist).
    """
    from scipy.signal import bilinear

    fs = float(fs)
    if not (math.isfinite(fs) and fs > 2.0 * WK_PARAMETERS["f2"]):
        raise ValueError(f"fs: the W_k filter needs a sample rate above {2 * WK_PARAMETERS['f2']:g} Hz, got {fs!r}")
    warp = lambda x: 2.0 * fs * math.tan(math.pi * x / fs)  # noqa: E731
    rows = []
    for b, a in _sections(warp):
        bz, az = bilinear(b, a, fs)
        bz, az = np.pad(bz, (3 - len(bz), 0)), np.pad(az, (3 - len(az), 0))
        rows.append(np.concatenate([bz / az[0], az / az[0]]))
    return np.asarray(rows)


def wk_filter(a: ArrayLike, fs: float) -> NDArray[np.float64]:
    """W_k-weighted acceleration of the samples ``a`` (n,) [m/s^2] at sample rate ``fs`` [Hz] (zero initial state)."""
    from scipy.signal import sosfilt

    return sosfilt(wk_sos(fs), np.asarray(a, float))


def weighted_rms(a: ArrayLike, fs: float) -> float:
    """ISO 2631-1 frequency-weighted RMS acceleration a_w [m/s^2] of ``a`` (n,) sampled at ``fs`` [Hz]."""
    aw = wk_filter(a, fs)
    return float(np.sqrt(np.mean(aw * aw))) if aw.size else math.nan


def crest_factor(x: ArrayLike) -> float:
    """Peak over RMS of a signal (ISO 2631-1 6.2.1 uses the weighted acceleration) [-]; NaN for a zero signal."""
    x = np.asarray(x, float)
    rms = float(np.sqrt(np.mean(x * x))) if x.size else 0.0
    return float(np.max(np.abs(x)) / rms) if rms > 0 else math.nan
