"""Layer materials: linear elasticity per layer, Rayleigh damping, the paper's Table 1.

All values SI (Pa, kg/m^3, m). Table 1 of Cao et al. gives thicknesses, a
compressive ("static") modulus, a dynamic modulus and Poisson's ratios; it gives
no densities and no Poisson ratio for the natural soil. The values we add are
marked *assumed* below and documented in the README.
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
    "material_arrays",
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
    """

    name: str
    thickness: float | None
    E: float
    E_static: float
    nu: float
    rho: float
    alpha: float = 0.0
    beta: float = 0.0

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
