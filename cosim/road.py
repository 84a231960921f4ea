"""Road roughness: smooth, or an ISO 8608 random profile of class A-H.

:class:`RoadProfile` is only the roughness height added on top of the
pavement surface under each tyre (``z_surface = w_pavement(x, y) +
roughness(x)``); the master decides where the road is rigid (approach
section) and where it is the FE pavement. The roughness is the same across
the lane (one longitudinal profile, as in ISO 8608).

ISO 8608 profile
----------------
Displacement PSD (one-sided, spatial frequency ``n`` in cycles/m)::

    G_d(n) = G_d(n0) (n / n0)^(-w),   n0 = 0.1 cycles/m,  w = 2

with the geometric-mean class values ``G_d(n0) = 16e-6 * 4^k`` m^3 for
classes A (k = 0) to H (k = 7): each class has four times the PSD of the
previous one, i.e. twice the amplitude.

Realisation by harmonic superposition (Shinozuka)::

    h(x) = sum_k sqrt(2 G_d(n_k) dn) cos(2 pi n_k x + phi_k)

with ``N`` spectral lines at the midpoints ``n_k = n_min + (k + 1/2) dn`` of
``[n_min, n_max]``, ``dn = (n_max - n_min) / N``, and phases ``phi_k``
uniform on ``[0, 2 pi)`` from ``numpy.random.default_rng(seed)``. The default
band 0.011-2.83 cycles/m (wavelengths 0.35-90 m) is the band of ISO 8608's
own classification tables (0.011 <= n <= 2.83 cycles/m); shorter waves are
enveloped by the tyre patch, longer ones are seen as slope, not roughness.
The variance of the realisation is exactly ``sum_k G_d(n_k) dn``. Because the
class enters only as the factor ``2^k`` on every amplitude, two profiles with
the same seed differ by exactly that factor (B is twice A, bit for bit).

Each profile is a deterministic function of its parameters: every run that
shares ``(iso_class, seed, band, n_lines)`` sees the same road.

Two wheel tracks
----------------
``tracks`` chooses how the right track relates to the left one (the left
track is always the single-track profile above, so a centre-line tyre sees
the road it saw before tracks existed):

``"same"``
    The right track is the left one: no roll excitation (the old behaviour).
``"independent"``
    Independent phases (``default_rng((seed, 1))``): coherence 0.
``"coherent"`` (the scenario default)
    The isotropic-surface coherence of Kamash & Robson (1978, J. Sound Vib.
    57:89-100; Bogsjo 2007, Vehicle Syst. Dyn. 45:961-974): for a surface
    whose 2-D spectrum depends only on the wavenumber's magnitude and whose
    track PSD is ``n^-w``, the co-spectrum of two tracks ``B`` apart is
    ``gamma(n) G_d(n)`` with ::

        gamma(n) = 2^(1 - nu) / Gamma(nu) rho^nu K_nu(rho),  nu = w / 2,  rho = 2 pi n B

    (``K_nu`` the modified Bessel function; ``w = 2``: ``gamma = rho K_1(rho)``):
    long waves are common to both tracks, waves much shorter than ``B`` are
    unrelated. Each right-track line keeps the left line's amplitude and has
    the phase ``phi_k + s_k arccos(gamma(n_k))`` with random signs
    ``s_k = +-1`` (``default_rng((seed, 2))``), so both tracks have exactly
    the class PSD and variance, every line's co-spectrum is exactly
    ``gamma(n_k)`` times its auto-spectrum, and the quadrature spectrum
    averages out over neighbouring lines.

For stepping, :meth:`RoadProfile.tabulated` precomputes heights and slopes on
a grid and interpolates with cubic Hermite polynomials (O(1) per point
instead of O(N)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

__all__ = ["ISO8608_CLASSES", "TRACK_MODES", "iso8608_gd0", "iso8608_psd", "isotropic_coherence", "RoadProfile",
           "TabulatedRoad", "hermite_lookup", "hermite_table", "hermite_tracks", "track_of", "two_track_table"]

TRACK_MODES = ("same", "independent", "coherent")
"""How the right wheel track relates to the left one (module docstring)."""

ISO8608_CLASSES = "ABCDEFGH"
N0 = 0.1
"""Reference spatial frequency of ISO 8608 [cycles/m]."""

_CHUNK = 1 << 21  # elements of the (points x lines) phase matrix evaluated at once


def iso8608_gd0(iso_class: str) -> float:
    """Geometric-mean ``G_d(n0)`` of an ISO 8608 class [m^3]: ``16e-6 * 4^k`` for A..H."""
    if not isinstance(iso_class, str) or len(iso_class) != 1 or iso_class.upper() not in ISO8608_CLASSES:
        raise ValueError(f"iso_class = {iso_class!r} is not one of {list(ISO8608_CLASSES)}")
    return 16.0e-6 * 4.0 ** ISO8608_CLASSES.index(iso_class.upper())


def iso8608_psd(n: ArrayLike, iso_class: str, waviness: float = 2.0) -> NDArray[np.float64]:
    """One-sided displacement PSD ``G_d(n)`` [m^3] at spatial frequencies ``n`` [cycles/m]."""
    n = np.asarray(n, dtype=float)
    return iso8608_gd0(iso_class) * (n / N0) ** (-waviness)


def isotropic_coherence(n: ArrayLike, track_width: float, waviness: float = 2.0) -> NDArray[np.float64]:
    """Coherence ``gamma(n)`` [-] of two parallel tracks of an isotropic road (module docstring).

    Parameters
    ----------
    n : array_like
        Spatial frequencies [cycles/m], ``>= 0``.
    track_width : float
        Distance ``B`` between the tracks [m], ``>= 0``.
    waviness : float
        PSD exponent ``w`` in ``(0, 5]``.

    Returns
    -------
    ndarray
        ``2^(1-nu)/Gamma(nu) rho^nu K_nu(rho)``, ``nu = w/2``, ``rho = 2 pi n B``; 1 at ``rho = 0``,
        decreasing to 0. This is the (real) co-spectrum over the auto-spectrum; the
        magnitude-squared coherence of the two tracks is its square.
    """
    from scipy.special import gamma as gamma_fn, kv

    if not (math.isfinite(track_width) and track_width >= 0.0):
        raise ValueError(f"track_width = {track_width!r} m is outside the allowed range [0, inf)")
    if not (math.isfinite(waviness) and 0.0 < waviness <= 5.0):
        raise ValueError(f"waviness = {waviness!r} is outside the allowed range (0, 5] for the isotropic coherence")
    rho = 2.0 * np.pi * np.asarray(n, dtype=float) * track_width
    nu = 0.5 * waviness
    out = np.ones(rho.shape)
    pos = rho > 0.0
    r = rho[pos]
    with np.errstate(over="ignore", invalid="ignore"):
        g = 2.0 ** (1.0 - nu) / gamma_fn(nu) * r**nu * kv(nu, r)
    out[pos] = np.where(np.isfinite(g), g, 0.0)
    return np.clip(out, 0.0, 1.0)


@dataclass(frozen=True, eq=False)
class RoadProfile:
    """Longitudinal road-roughness profile ``h(x)`` [m].

    Parameters
    ----------
    iso_class : str or None
        ``"A"`` .. ``"H"``, or ``None`` for a smooth road (``h = 0``).
    seed : int
        Seed of the random phases.
    n_min, n_max : float
        Spatial-frequency band [cycles/m], ``0 < n_min < n_max``.
    n_lines : int
        Number of spectral lines ``N``.
    waviness : float
        PSD exponent ``w`` (ISO 8608: 2).
    x_start : float
        Shift of the profile: ``h(x) = h_0(x - x_start)`` [m].
    side : str
        ``"left"`` (the single-track profile) or ``"right"`` (derived from it by ``tracks``).
    tracks : str
        One of :data:`TRACK_MODES`: how the right track relates to the left (module docstring);
        no effect on the left track.
    track_width : float
        Distance between the two tracks [m] (``"coherent"`` only), ``> 0``.
    """

    iso_class: str | None = None
    seed: int = 0
    n_min: float = 0.011
    n_max: float = 2.83
    n_lines: int = 2048
    waviness: float = 2.0
    x_start: float = 0.0
    side: str = "left"
    tracks: str = "same"
    track_width: float = 2.0
    _n: NDArray[np.float64] = field(init=False, repr=False)
    _amp: NDArray[np.float64] = field(init=False, repr=False)
    _phase: NDArray[np.float64] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.iso_class is not None:
            iso8608_gd0(self.iso_class)
        if not (0.0 < self.n_min < self.n_max and math.isfinite(self.n_max)):
            raise ValueError(
                f"RoadProfile.n_min = {self.n_min!r}, n_max = {self.n_max!r}: need 0 < n_min < n_max < inf")
        if not (isinstance(self.n_lines, int) and 1 <= self.n_lines <= 1_000_000):
            raise ValueError(f"RoadProfile.n_lines = {self.n_lines!r} is outside the allowed range [1, 1000000]")
        if not (math.isfinite(self.waviness) and 0.0 <= self.waviness <= 5.0):
            raise ValueError(f"RoadProfile.waviness = {self.waviness!r} is outside the allowed range [0, 5]")
        if self.side not in ("left", "right"):
            raise ValueError(f"RoadProfile.side = {self.side!r} is not one of ['left', 'right']")
        if self.tracks not in TRACK_MODES:
            raise ValueError(f"RoadProfile.tracks = {self.tracks!r} is not one of {list(TRACK_MODES)}")
        if not (math.isfinite(self.track_width) and 0.0 < self.track_width <= 100.0):
            raise ValueError(f"RoadProfile.track_width = {self.track_width!r} m is outside the allowed range (0, 100]")
        dn = (self.n_max - self.n_min) / self.n_lines
        n = self.n_min + (np.arange(self.n_lines) + 0.5) * dn
        if self.iso_class is None:
            amp = np.zeros(self.n_lines)
        else:
            # class factor 2^k applied last and exactly, so classes scale bit for bit
            k = ISO8608_CLASSES.index(self.iso_class.upper())
            amp = np.sqrt(2.0 * 16.0e-6 * (n / N0) ** (-self.waviness) * dn) * 2.0**k
        phase = np.random.default_rng(self.seed).uniform(0.0, 2.0 * np.pi, self.n_lines)
        if self.side == "right" and self.tracks == "independent":
            phase = np.random.default_rng((self.seed, 1)).uniform(0.0, 2.0 * np.pi, self.n_lines)
        elif self.side == "right" and self.tracks == "coherent":
            sign = np.where(np.random.default_rng((self.seed, 2)).random(self.n_lines) < 0.5, -1.0, 1.0)
            phase = phase + sign * np.arccos(isotropic_coherence(n, self.track_width, self.waviness))
        for name, a in (("_n", n), ("_amp", amp), ("_phase", phase)):
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def smooth(self) -> bool:
        return self.iso_class is None

    @property
    def frequencies(self) -> NDArray[np.float64]:
        """Spectral lines ``n_k`` [cycles/m]."""
        return self._n

    @property
    def amplitudes(self) -> NDArray[np.float64]:
        """Line amplitudes ``sqrt(2 G_d(n_k) dn)`` [m]."""
        return self._amp

    @property
    def phases(self) -> NDArray[np.float64]:
        """Line phases ``phi_k`` [rad] (the right track's are shifted from the left's, module docstring)."""
        return self._phase

    def rms(self) -> float:
        """Exact RMS height of the realisation, ``sqrt(sum A_k^2 / 2)`` [m]."""
        return float(np.sqrt(0.5 * np.sum(self._amp**2)))

    def psd(self, n: ArrayLike) -> NDArray[np.float64]:
        """Target one-sided PSD [m^3] at ``n`` [cycles/m] (0 for a smooth road)."""
        if self.iso_class is None:
            return np.zeros_like(np.asarray(n, dtype=float))
        return iso8608_psd(n, self.iso_class, self.waviness)

    def _sum(self, x: ArrayLike, derivative: bool) -> NDArray[np.float64]:
        x = np.asarray(x, dtype=float)
        out = np.zeros(x.shape)
        if self.iso_class is None or x.size == 0:
            return out
        xf = x.reshape(-1) - self.x_start
        of = out.reshape(-1)
        w = 2.0 * np.pi * self._n
        step = max(1, _CHUNK // self.n_lines)
        for i in range(0, xf.size, step):
            arg = np.multiply.outer(xf[i:i + step], w)
            arg += self._phase
            if derivative:
                of[i:i + step] = -(np.sin(arg) @ (self._amp * w))
            else:
                of[i:i + step] = np.cos(arg) @ self._amp
        return out

    def height(self, x: ArrayLike) -> NDArray[np.float64]:
        """Roughness height [m] at longitudinal positions ``x`` [m] (any shape)."""
        return self._sum(x, derivative=False)

    def slope(self, x: ArrayLike) -> NDArray[np.float64]:
        """``dh/dx`` [-] at ``x`` [m]; the surface vertical velocity under a tyre at speed ``V`` is ``V dh/dx``."""
        return self._sum(x, derivative=True)

    def tabulated(self, x_min: float, x_max: float, dx: float = 0.01) -> "TabulatedRoad":
        """Precompute on ``[x_min, x_max]`` with spacing ``dx`` [m] for O(1) lookups.

        Cubic Hermite interpolation of exact heights and slopes: the error is
        of order ``(2 pi n_max dx)^4 / 384`` of the short-wave amplitude
        (about 1e-7 relative at ``dx = 0.01`` m and ``n_max = 2.83``).
        """
        m = int(math.ceil((x_max - x_min) / dx)) + 1
        h, s = self.sample_grid(x_min, dx, m)
        return TabulatedRoad(x_min=float(x_min), dx=float(dx), h=h, s=s)

    def sample_grid(self, x_min: float, dx: float, m: int, block: int = 512
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Heights [m] and slopes [-] at ``x_j = x_min + j dx``, ``j = 0 .. m-1``.

        Same values as :meth:`height` / :meth:`slope` (to round-off) but
        much faster on long grids: with ``x = x_b + x_l`` (block start plus
        offset in the block), ``exp(i w_k x) = exp(i w_k x_b) exp(i w_k x_l)``,
        so the ``cos`` of every (point, line) pair becomes one complex
        matrix-vector product per block.
        """
        h = np.zeros(m)
        s = np.zeros(m)
        if self.iso_class is None or m == 0:
            return h, s
        w = 2.0 * np.pi * self._n
        c = self._amp * np.exp(1j * self._phase)
        nb = min(block, m)
        local = np.exp(1j * np.multiply.outer(dx * np.arange(nb), w))          # (nb, N)
        for j0 in range(0, m, nb):
            xb = x_min + j0 * dx - self.x_start
            cb = c * np.exp(1j * w * xb)
            k = min(nb, m - j0)
            z = local[:k] @ cb
            zd = local[:k] @ (1j * w * cb)
            h[j0:j0 + k] = z.real
            s[j0:j0 + k] = zd.real
        return h, s


@njit(cache=True)
def hermite_lookup(x, x_min, dx, h, s):
    """Cubic-Hermite height and slope of a tabulated road at one point (the one definition).

    Parameters
    ----------
    x : float
        Longitudinal position [m].
    x_min, dx : float
        First grid point and spacing [m].
    h, s : ndarray (m,)
        Heights [m] and slopes [-] at ``x_min + j dx``, ``m >= 2``.

    Returns
    -------
    height : float
        [m]; beyond the grid the end value is held.
    slope : float
        ``dh/dx`` [-]; 0 beyond the grid.
    """
    u = (x - x_min) / dx
    inside = u >= 0.0 and u <= h.size - 1
    fl = math.floor(u)
    top = h.size - 2
    j = 0 if fl < 0.0 else (top if fl > top else int(fl))
    t = u - j
    t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
    h0 = h[j]
    h1 = h[j + 1]
    m0 = s[j] * dx
    m1 = s[j + 1] * dx
    t2 = t * t
    t3 = t * t * t
    z = (2 * t3 - 3 * t2 + 1) * h0 + (t3 - 2 * t2 + t) * m0 + (-2 * t3 + 3 * t2) * h1 + (t3 - t2) * m1
    d = (6 * t2 - 6 * t) * h0 + (3 * t2 - 4 * t + 1) * m0 + (-6 * t2 + 6 * t) * h1 + (3 * t2 - 2 * t) * m1
    return z, (d / dx if inside else 0.0)


@njit(cache=True)
def hermite_table(x, x_min, dx, h, s, height, slope):
    """:func:`hermite_lookup` at every point of ``x`` (n,) into ``height``, ``slope`` (n,) [m], [-]."""
    for i in range(x.size):
        height[i], slope[i] = hermite_lookup(x[i], x_min, dx, h, s)


@njit(cache=True)
def hermite_tracks(x, track, x_min, dx, h, s, height, slope):
    """:func:`hermite_lookup` of the track ``track[i]`` (row of ``h``, ``s`` (n_tracks, m)) at every ``x[i]`` (n,)."""
    for i in range(x.size):
        height[i], slope[i] = hermite_lookup(x[i], x_min, dx, h[track[i]], s[track[i]])


def track_of(lateral: ArrayLike) -> NDArray[np.int64]:
    """Wheel track of each tyre from its lateral offset [m] from the vehicle's centre line (y to the left).

    Returns 1 (left track) where ``lateral >= 0``, else 0 (right track); the row of a
    two-track :class:`TabulatedRoad`.
    """
    return np.where(np.asarray(lateral, dtype=float) >= 0.0, 1, 0).astype(np.int64)


def two_track_table(iso_class: str, seed: int, tracks: str, track_width: float, x_min: float, x_max: float,
                    dx: float = 0.01, **band) -> "TabulatedRoad":
    """Both wheel tracks of an ISO 8608 road tabulated on ``[x_min, x_max]`` (spacing ``dx`` [m]).

    Row 0 is the right track, row 1 the left (:func:`track_of`); ``band``: ``n_min``,
    ``n_max``, ``n_lines``, ``waviness`` of :class:`RoadProfile`. With ``tracks = "same"``
    both rows are the single-track table bit for bit.
    """
    left = RoadProfile(iso_class, seed=seed, tracks=tracks, track_width=track_width, **band)
    tl = left.tabulated(x_min, x_max, dx)
    if tracks == "same":
        tr = tl
    else:
        tr = RoadProfile(iso_class, seed=seed, side="right", tracks=tracks, track_width=track_width,
                         **band).tabulated(x_min, x_max, dx)
    return TabulatedRoad(x_min=tl.x_min, dx=tl.dx, h=np.stack([tr.h, tl.h]), s=np.stack([tr.s, tl.s]))


@dataclass(frozen=True, eq=False)
class TabulatedRoad:
    """A :class:`RoadProfile` sampled on a uniform grid, cubic-Hermite interpolated (:func:`hermite_lookup`).

    ``h``, ``s`` are (m,) for one track, or (n_tracks, m) with one row per wheel track
    (:func:`two_track_table`: row 0 right, row 1 left). Outside the grid the end values are
    held (height) and the slope is 0.
    """

    x_min: float
    dx: float
    h: NDArray[np.float64]
    s: NDArray[np.float64]

    @property
    def n_tracks(self) -> int:
        """Number of wheel tracks (rows of :meth:`tables`)."""
        return 1 if np.ndim(self.h) == 1 else int(np.shape(self.h)[0])

    def tables(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Heights [m] and slopes [-] as contiguous (n_tracks, m) arrays (the compiled exchange's road table)."""
        h = np.ascontiguousarray(np.atleast_2d(np.asarray(self.h, dtype=float)))
        s = np.ascontiguousarray(np.atleast_2d(np.asarray(self.s, dtype=float)))
        if h.shape != s.shape or h.ndim != 2 or h.shape[1] < 2:
            raise ValueError(f"TabulatedRoad: h {h.shape} and s {s.shape} must be equal (m,) or (n_tracks, m), m >= 2")
        return h, s

    def lookup(self, x: ArrayLike, track: ArrayLike | None = None) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Height [m] and slope [-] at positions ``x`` [m] (any shape).

        ``track``: the row (broadcast to ``x``) of a multi-track table; ``None`` is the last row
        (the left track, which is also the only row of a one-track table).
        """
        x = np.asarray(x, dtype=float)
        flat = np.ascontiguousarray(x).reshape(-1)
        h, s = self.tables()
        if track is None:
            tr = np.full(flat.size, h.shape[0] - 1, dtype=np.int64)
        else:
            tr = np.ascontiguousarray(np.broadcast_to(np.asarray(track, dtype=np.int64), x.shape)).reshape(-1)
            if tr.size and (tr.min() < 0 or tr.max() >= h.shape[0]):
                raise ValueError(f"track must be in [0, {h.shape[0] - 1}], got {sorted(set(tr.tolist()))}")
        height = np.empty(flat.size)
        slope = np.empty(flat.size)
        hermite_tracks(flat, tr, float(self.x_min), float(self.dx), h, s, height, slope)
        return height.reshape(x.shape), slope.reshape(x.shape)

    def height(self, x: ArrayLike, track: ArrayLike | None = None) -> NDArray[np.float64]:
        """Height [m] at ``x`` [m] (any shape) on ``track`` (:meth:`lookup`)."""
        return self.lookup(x, track)[0]

    def slope(self, x: ArrayLike, track: ArrayLike | None = None) -> NDArray[np.float64]:
        """``dh/dx`` [-] at ``x`` [m] (any shape) on ``track``; 0 beyond the grid."""
        return self.lookup(x, track)[1]
