"""Layer materials: linear (visco)elasticity per layer, Rayleigh damping, the paper's Table 1.

All values SI (Pa, kg/m^3, m). Table 1 of Cao et al. gives thicknesses, a
compressive ("static") modulus, a dynamic modulus and Poisson's ratios; it gives
no densities and no Poisson ratio for the natural soil. The values we add are
marked *assumed* below and documented in the README.

Viscoelastic layers
-------------------
A layer may carry a Prony series (generalised Maxwell model, as ABAQUS'
``*VISCOELASTIC, TIME=PRONY`` with equal shear and bulk series)::

    E(t) = E (g_inf + sum_i g_i exp(-t / tau_i)),   g_inf = 1 - sum_i g_i > 0

with a constant Poisson's ratio, so the whole constitutive matrix relaxes in
proportion. ``E`` is then the *instantaneous* modulus (it sets the stable time
step) and ``E g_inf`` the long-term one (the truck at rest for a long time:
the relaxed static initial state, :meth:`Layer.long_term`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "Layer",
    "MaterialArrays",
    "lame_parameters",
    "p_wave_speed",
    "s_wave_speed",
    "rayleigh_coefficients",
    "table1_layers",
    "table1_viscoelastic_layers",
    "TABLE1_ASPHALT_PRONY",
    "material_arrays",
    "prony_table",
]


def lame_parameters(E: float | NDArray, nu: float | NDArray) -> tuple:
    """Lamé parameters ``(lam, mu)`` [Pa] from Young's modulus ``E`` [Pa] and Poisson's ratio ``nu``."""
    E = np.asarray(E, dtype=float)
    nu = np.asarray(nu, dtype=float)
    lam = E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
    mu = E / (2.0 * (1.0 + nu))
    return lam, mu


def p_wave_speed(E: float, nu: float, rho: float) -> float:
    """Compression (P) wave speed ``sqrt((lam + 2 mu) / rho)`` [m/s]."""
    lam, mu = lame_parameters(E, nu)
    return float(np.sqrt((lam + 2.0 * mu) / rho))


def s_wave_speed(E: float, nu: float, rho: float) -> float:
    """Shear (S) wave speed ``sqrt(mu / rho)`` [m/s]."""
    _, mu = lame_parameters(E, nu)
    return float(np.sqrt(mu / rho))


def rayleigh_coefficients(zeta: float, f1: float, f2: float) -> tuple[float, float]:
    """Rayleigh coefficients ``(alpha, beta)`` giving damping ratio ``zeta`` at ``f1`` and ``f2`` [Hz].

    ``C = alpha M + beta K``; the damping ratio is ``alpha/(2 w) + beta w/2``,
    equal to ``zeta`` at both frequencies and slightly lower between them.
    """
    if zeta < 0:
        raise ValueError(f"damping ratio zeta={zeta!r} must be >= 0")
    if not (0 < f1 < f2):
        raise ValueError(f"damping band must satisfy 0 < f1 < f2, got f1={f1!r}, f2={f2!r}")
    w1, w2 = 2 * math.pi * f1, 2 * math.pi * f2
    alpha = 2.0 * zeta * w1 * w2 / (w1 + w2)
    beta = 2.0 * zeta / (w1 + w2)
    return alpha, beta


@dataclass(frozen=True)
class Layer:
    """One horizontal pavement layer (top to bottom order in a structure).

    Attributes
    ----------
    name : str
        Layer name, e.g. ``"asphalt"``.
    thickness : float or None
        Thickness [m]; ``None`` for the bottom half-space (natural soil), which
        a finite-element mesh truncates at a chosen depth.
    E : float
        Young's modulus used in dynamic analyses [Pa] (Table 1 "dynamic modulus").
    E_static : float
        Young's modulus used in static analyses [Pa] (Table 1 "compressive modulus").
    nu : float
        Poisson's ratio, in (-1, 0.5).
    rho : float
        Density [kg/m^3].
    alpha, beta : float
        Rayleigh damping ``C = alpha M + beta K`` [1/s], [s]; both >= 0.
    prony : tuple of (g, tau)
        Prony terms of a viscoelastic layer (module docstring): weights
        ``g_i > 0`` with ``sum g_i < 1`` and relaxation times ``tau_i > 0`` [s],
        distinct; empty (default) for an elastic layer. ``E`` is then the
        instantaneous modulus.
    """

    name: str
    thickness: float | None
    E: float
    E_static: float
    nu: float
    rho: float
    alpha: float = 0.0
    beta: float = 0.0
    prony: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        if self.thickness is not None and not (math.isfinite(self.thickness) and self.thickness > 0):
            raise ValueError(f"layer {self.name!r}: thickness={self.thickness!r} must be > 0 m (or None for a half-space)")
        for field in ("E", "E_static", "rho"):
            val = getattr(self, field)
            if not (math.isfinite(val) and val > 0):
                raise ValueError(f"layer {self.name!r}: {field}={val!r} must be > 0")
        if not (-1.0 < self.nu < 0.5):
            hint = " (0.5 is incompressible: the explicit solver needs nu < 0.5; use e.g. 0.49)" if self.nu == 0.5 else ""
            raise ValueError(f"layer {self.name!r}: nu={self.nu!r} must be in (-1, 0.5){hint}")
        for field in ("alpha", "beta"):
            val = getattr(self, field)
            if not (math.isfinite(val) and val >= 0):
                raise ValueError(f"layer {self.name!r}: Rayleigh {field}={val!r} must be >= 0")
        terms = tuple((float(g), float(t)) for g, t in self.prony)
        object.__setattr__(self, "prony", terms)
        for i, (g, t) in enumerate(terms):
            if not (math.isfinite(g) and 0.0 < g < 1.0):
                raise ValueError(f"layer {self.name!r}: prony[{i}] weight g={g!r} must be in (0, 1)")
            if not (math.isfinite(t) and t > 0.0):
                raise ValueError(f"layer {self.name!r}: prony[{i}] relaxation time tau={t!r} must be > 0 s")
        if terms and not sum(g for g, _ in terms) < 1.0:
            raise ValueError(f"layer {self.name!r}: the Prony weights sum to {sum(g for g, _ in terms)!r}; "
                             "the sum must be < 1 (g_inf = 1 - sum > 0)")
        if len({t for _, t in terms}) != len(terms):
            raise ValueError(f"layer {self.name!r}: Prony relaxation times must be distinct, got {[t for _, t in terms]}")

    @property
    def viscoelastic(self) -> bool:
        """True for a layer with Prony terms."""
        return bool(self.prony)

    @property
    def g_inf(self) -> float:
        """Long-term fraction ``1 - sum g_i`` of the modulus (1 for an elastic layer)."""
        return 1.0 - sum(g for g, _ in self.prony)

    @property
    def E_long(self) -> float:
        """Long-term (fully relaxed) Young's modulus ``E g_inf`` [Pa]."""
        return self.E * self.g_inf

    def relaxation_modulus(self, t: float | NDArray) -> float | NDArray:
        """``E(t)`` [Pa] of the Prony series at times ``t >= 0`` [s] (``E`` for an elastic layer)."""
        t = np.asarray(t, dtype=float)
        out = self.g_inf + sum(g * np.exp(-t / tau) for g, tau in self.prony)
        return self.E * out

    def long_term(self) -> "Layer":
        """Elastic copy with the long-term modulus ``E g_inf`` (itself for an elastic layer).

        The static state of a viscoelastic structure loaded for a long time:
        the Maxwell branches have relaxed, so the dynamic run that starts from
        it starts with zero branch stresses.
        """
        if not self.prony:
            return self
        return replace(self, E=self.E_long, prony=())

    def with_damping_ratio(self, zeta: float, f1: float = 2.0, f2: float = 100.0) -> "Layer":
        """Copy with Rayleigh damping giving ratio ``zeta`` at ``f1`` and ``f2`` [Hz]."""
        a, b = rayleigh_coefficients(zeta, f1, f2)
        return replace(self, alpha=a, beta=b)

    def modulus(self, analysis: str) -> float:
        """``E`` for ``analysis="dynamic"``, ``E_static`` for ``"static"``."""
        if analysis == "dynamic":
            return self.E
        if analysis == "static":
            return self.E_static
        raise ValueError(f"analysis={analysis!r} must be 'dynamic' or 'static'")


def table1_layers() -> tuple[Layer, ...]:
    """The pavement of Cao et al. Table 1 (top to bottom).

    Thicknesses, moduli and Poisson ratios are the paper's. Densities are
    *assumed* typical values (asphalt concrete 2400, cement-stabilised base
    2200, subbase 2100, subgrade and natural soil 1900 kg/m^3), and so is the
    natural soil's Poisson ratio 0.4 (the subgrade's; the table leaves it
    blank). The paper's finite-element models end 2.69 m deep, at the top of
    the natural soil, which they model with infinite elements.
    """
    return (
        Layer("asphalt", 0.15, E=3000e6, E_static=1200e6, nu=0.35, rho=2400.0),
        Layer("base", 0.34, E=5000e6, E_static=2000e6, nu=0.20, rho=2200.0),
        Layer("subbase", 0.20, E=2500e6, E_static=1000e6, nu=0.30, rho=2100.0),
        Layer("subgrade", 2.00, E=80e6, E_static=80e6, nu=0.40, rho=1900.0),
        Layer("natural_soil", None, E=80e6, E_static=80e6, nu=0.40, rho=1900.0),
    )


#: Prony terms ``(g, tau [s])`` of the viscoelastic Table 1 asphalt (ASSUMED, see
#: :func:`table1_viscoelastic_layers`): instantaneous 3000 MPa (Table 1 dynamic),
#: long-term 1200 MPa (Table 1 compressive), relaxing over 0.01-1 s.
TABLE1_ASPHALT_PRONY: tuple[tuple[float, float], ...] = ((0.2, 0.01), (0.2, 0.1), (0.2, 1.0))


def table1_viscoelastic_layers() -> tuple[Layer, ...]:
    """Table 1 with a viscoelastic asphalt layer (Prony series), the other layers elastic.

    The paper treats its asphalt as elastic with a "dynamic modulus" and
    notes its load-duration dependence (section 3.2). This preset keeps the
    table's two asphalt moduli as the two ends of a relaxation curve:
    ``E(0) = 3000 MPa`` (dynamic) and ``E(inf) = 1200 MPa`` (compressive),
    i.e. ``sum g_i = 0.6``, spread in equal parts over ``tau = 0.01, 0.1, 1 s``
    (:data:`TABLE1_ASPHALT_PRONY`). The relaxation times are an *assumption*
    (one term per decade across the loading and recovery times of a truck
    axle at 5-90 km/h: 0.01-0.3 s under a tyre, 0.2-4 s between the axles), not
    a fitted master curve; give measured Prony terms for a real mix. Poisson's
    ratio stays 0.35 (constant-ratio relaxation).
    """
    layers = list(table1_layers())
    layers[0] = replace(layers[0], prony=TABLE1_ASPHALT_PRONY)
    return tuple(layers)


def prony_table(layers: Sequence[Layer]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Prony terms of all layers on a common list of relaxation times.

    Returns
    -------
    tau : ndarray (m,)
        Distinct relaxation times of all layers, ascending [s] (``m = 0`` if all are elastic).
    g : ndarray (n_layers, m)
        Weight of each time per layer (0 where a layer lacks it).
    g_inf : ndarray (n_layers,)
        Long-term fractions (1 for elastic layers).
    """
    tau = np.array(sorted({t for ly in layers for _, t in ly.prony}), dtype=float)
    g = np.zeros((len(layers), tau.size))
    for li, ly in enumerate(layers):
        for w, t in ly.prony:
            g[li, int(np.searchsorted(tau, t))] = w
    g_inf = np.array([ly.g_inf for ly in layers], dtype=float)
    return tau, g, g_inf


@dataclass(frozen=True)
class MaterialArrays:
    """Per-layer material arrays for kernels, each ``(n_layers,)``.

    ``lam, mu`` [Pa], ``rho`` [kg/m^3], ``alpha`` [1/s], ``beta`` [s].
    """

    lam: NDArray[np.float64]
    mu: NDArray[np.float64]
    rho: NDArray[np.float64]
    alpha: NDArray[np.float64]
    beta: NDArray[np.float64]

    @property
    def p_wave_speed(self) -> NDArray[np.float64]:
        return np.sqrt((self.lam + 2 * self.mu) / self.rho)


def material_arrays(layers: Sequence[Layer], analysis: str = "dynamic") -> MaterialArrays:
    """Stack layer properties into :class:`MaterialArrays` (``analysis``: ``"dynamic"`` or ``"static"``)."""
    E = np.array([ly.modulus(analysis) for ly in layers], dtype=float)
    nu = np.array([ly.nu for ly in layers], dtype=float)
    lam, mu = lame_parameters(E, nu)
    return MaterialArrays(
        lam=np.ascontiguousarray(lam),
        mu=np.ascontiguousarray(mu),
        rho=np.array([ly.rho for ly in layers], dtype=float),
        alpha=np.array([ly.alpha for ly in layers], dtype=float),
        beta=np.array([ly.beta for ly in layers], dtype=float),
    )
