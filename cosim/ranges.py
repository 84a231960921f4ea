"""Physical ranges of material values: extreme but finite inputs refused, naming the field.

The scenario schema (:mod:`cosim.config`) checks signs and open bounds
(``E > 0``, ``-1 < nu < 0.5``); this module adds the ranges that real pavement
materials and this explicit solver can handle, so that ``E = 1e300`` or
``rho = 1e-300`` are refused before the build instead of ending in
``dt = 0.0`` or ``dt = nan``, and a Poisson's ratio near 1/2 is refused with
its consequence for the stable time step stated.

======================  ==================  ====================================================
field                   allowed             why
======================  ==================  ====================================================
``E``, ``E_static``     [1e4, 1e12] Pa      10 kPa (softer than any soil a truck can stand on) to
                                            1 TPa (diamond 1.2 TPa; steel 0.2 TPa)
``rho``                 [10, 3e4] kg m-3    light foam to above osmium (22 590 kg m-3)
``nu``                  <= 0.499            near 1/2 the P-wave speed, hence ``1 / dt``, grows
                                            without bound
                                            (``c_p / c_s = sqrt(2 (1 - nu) / (1 - 2 nu))``)
======================  ==================  ====================================================

>>> round(stable_step_factor(0.4999999))
1019
"""

from __future__ import annotations

import math

__all__ = ["check_physical_ranges", "stable_step_factor", "E_RANGE", "RHO_RANGE", "NU_MAX", "NU_REFERENCE"]

E_RANGE = (1e4, 1e12)
RHO_RANGE = (10.0, 3e4)
NU_MAX = 0.499
NU_REFERENCE = 0.35


def _p_modulus_factor(nu: float) -> float:
    """``(lambda + 2 mu) / E = (1 - nu) / ((1 + nu) (1 - 2 nu))``."""
    return (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu))


def stable_step_factor(nu: float, reference: float = NU_REFERENCE) -> float:
    """How many times smaller the stable explicit step is at ``nu`` than at ``reference`` (same E, rho, mesh).

    The step is bounded by ``h / c_p`` with ``c_p = sqrt(E (1 - nu) / ((1 + nu) (1 - 2 nu) rho))``.
    """
    return math.sqrt(_p_modulus_factor(nu) / _p_modulus_factor(reference))


def check_physical_ranges(scn) -> None:
    """Refuse material values outside the physical ranges of the module table.

    Parameters
    ----------
    scn : cosim.config.Scenario

    Raises
    ------
    cosim.config.ScenarioError
        One line per value, naming the dotted field, the value, the allowed range and, for ``nu``,
        what it would do to the stable time step.
    """
    from cosim.config import ScenarioError

    pav = scn.pavement
    errors = []
    for i, ly in enumerate(pav.layer_list()):
        key = f"pavement.layers[{i}]" if pav.layers else f"pavement.layers_preset {pav.layers_preset!r} ({ly.name})"
        for name, lo, hi, unit in (("E", *E_RANGE, "Pa"), ("E_static", *E_RANGE, "Pa"), ("rho", *RHO_RANGE, "kg/m^3")):
            v = getattr(ly, name)
            if v is not None and not lo <= v <= hi:
                errors.append(f"{key}.{name} = {v!r} {unit} is outside the physical range [{lo:g}, {hi:g}] {unit}")
        if ly.nu > NU_MAX:
            c = math.sqrt(2.0 * (1.0 - ly.nu) / (1.0 - 2.0 * ly.nu))
            errors.append(f"{key}.nu = {ly.nu!r} is above {NU_MAX} (nearly incompressible): the P-wave speed would be"
                          f" {c:.4g} x the shear-wave speed, so the stable explicit time step would be"
                          f" {stable_step_factor(ly.nu):.4g} x smaller than at nu = {NU_REFERENCE} (and the static"
                          f" stiffness nearly singular); use nu <= {NU_MAX}")
    if errors:
        raise ScenarioError(errors, "scenario")
