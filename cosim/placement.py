"""Where the vehicle sits on the mesh: edge warnings and what each mesh preset fits.

The ends and sides of the pavement box are rollers (Table 2 supports, or the
absorbing boundary anchored at the static state), which act like a mirror: a
tyre close to them deflects the pavement as if a second tyre stood behind the
boundary. Measured with ``cosim static`` (EQ1168G1, standard load, Table 1
compressive moduli, mesh preset ``demo``, rear axle moved towards the mesh
start ``x = 0``; FE deflection at the rear tyre centres against our Burmister
solver on a rigid base at the mesh depth, worst of the outer and inner tyre;
patch half-length 0.117 m):

==========================  ======================  ==========================
patch edge to mesh end [m]  axle centre to end [m]  FE deflection above theory
==========================  ======================  ==========================
0.08                        0.2                     +67 % (``small``: +66 %)
0.28                        0.4                     +52 %
0.58                        0.7                     +31 %
0.88                        1.0                     +15 %
1.38                        1.5                     +1 %
1.88                        2.0                     -2 %
2.88                        3.0                     +2 %
5.08 (mid-mesh)             5.2                     +4 %
==========================  ======================  ==========================

Beyond about 1.3 m the differences (-6 to +4 % between the tyres and
positions) are the mesh's own discretisation error, which depends on where the
patch sits on the 0.1 m element grid. A tyre whose patch comes within
:data:`EDGE_WARN_DISTANCE` (1.25 m, where the table gives +5 %) of an end at rest
(the static start) or during the run is reported with the error that distance
implies (interpolated in :data:`EDGE_ERROR_TABLE`); the sides are rollers too
and are checked against the same distance (see :data:`SIDE_ERROR_TABLE` for
what was measured there). The error concerns responses near that tyre; probes
far from the edge are not affected.

>>> from cosim.placement import preset_table                 # doctest: +SKIP
>>> print(preset_table(speed_kmh=60.0))                       # doctest: +SKIP
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

logger = logging.getLogger(__name__)

__all__ = ["EDGE_ERROR_TABLE", "EDGE_WARN_DISTANCE", "edge_error", "edge_warnings", "preset_rows", "preset_table",
           "PresetRow"]

EDGE_ERROR_TABLE: tuple[tuple[float, float], ...] = (
    (0.083, 67.2), (0.283, 52.0), (0.583, 30.7), (0.883, 14.7), (1.383, 1.0), (1.883, -1.6), (2.883, 2.2), (5.083, 4.2))
"""Measured ``(gap [m], excess deflection [%])`` pairs, gap = patch edge to the mesh end, rear tyres (worst of
outer/inner); see the module docstring for how they were measured."""

EDGE_WARN_DISTANCE = 1.25
"""Gap [m] from a patch edge to the mesh boundary below which a warning is logged."""


def edge_error(gap: float) -> float:
    """Deflection error [%] measured at a patch-edge-to-boundary ``gap`` [m] (linear interpolation, clipped)."""
    g = np.array([p[0] for p in EDGE_ERROR_TABLE])
    e = np.array([p[1] for p in EDGE_ERROR_TABLE])
    return float(np.interp(gap, g, e))


def _patches(sim) -> tuple[np.ndarray, np.ndarray]:
    """Half-length and half-width [m] of each tyre's patch at its static load."""
    v = sim.vehicle
    tyres = v.tyres()
    try:
        fz = np.asarray(v.static_equilibrium(np.zeros(len(v.contact_names))), float)
    except Exception:  # noqa: BLE001 - an FMU without an equilibrium: a point contact
        logger.debug("vehicle gave no static forces for the edge check", exc_info=True)
        fz = np.zeros(len(v.contact_names))
    length, width = sim.patch_model.dimensions(fz, tyres.pressure, tyres.width)
    return 0.5 * np.asarray(length, float), 0.5 * np.asarray(width, float)


def edge_warnings(sim, *, at_rest_only: bool = False) -> list[str]:
    """Warnings for tyres whose patch comes within :data:`EDGE_WARN_DISTANCE` of the mesh boundary.

    Parameters
    ----------
    sim : cosim.build.Simulation
        The built simulation (mesh, vehicle, patch model, scenario).
    at_rest_only : bool
        Check the start position only (``cosim static``); otherwise also the run
        from ``t = 0`` to the end, while the tyre is on the mesh (a tyre on the
        rigid approach before the mesh is not on the FE model).

    Returns
    -------
    list of str
        One line per tyre and boundary, also logged as warnings.
    """
    scn = sim.scenario
    (x_lo, x_hi), (y_lo, y_hi), _ = sim.mesh.bounds
    hl, hw = _patches(sim)
    t_end = 0.0 if at_rest_only else scn.duration_s
    xy0 = np.asarray(sim.vehicle.contact_xy(0.0), float)
    xy1 = np.asarray(sim.vehicle.contact_xy(t_end), float)
    rest = "at rest" if at_rest_only else "at rest (the static start)"
    out: list[str] = []
    for i, name in enumerate(sim.vehicle.contact_names):
        x_a, x_b = sorted((float(xy0[i, 0]), float(xy1[i, 0])))
        y = float(xy0[i, 1])
        if x_b + hl[i] <= x_lo:  # never on the FE mesh
            continue
        gap_start = x_a - hl[i] - x_lo
        checks = [
            (f"start x = {x_lo:g} m", max(gap_start, 0.0), rest if gap_start >= 0 else "when it enters from the approach"),
            (f"end x = {x_hi:g} m", x_hi - (x_b + hl[i]), rest if at_rest_only else f"at the end of the run (t = {t_end:g} s)"),
            (f"side y = {y_lo:g} m", y - hw[i] - y_lo, "at rest and during the run"),
            (f"side y = {y_hi:g} m", y_hi - (y + hw[i]), "at rest and during the run"),
        ]
        for where, gap, when in checks:
            if gap < EDGE_WARN_DISTANCE:
                out.append(f"tyre {name!r}: its patch comes within {max(gap, 0.0):.2f} m of the mesh {where} {when}"
                           f" (warning below {EDGE_WARN_DISTANCE:g} m): measured deflection error near that tyre about"
                           f" +{edge_error(max(gap, 0.0)):.0f} % (cosim.placement); keep tyres farther from the edges"
                           f" (run.x_start, run.duration) or use a longer mesh")
    for w in out:
        logger.warning("%s", w)
    return out


@dataclass(frozen=True)
class PresetRow:
    """One mesh preset: size [m], counts, smallest element [m] and the travel [m] it fits (see :func:`preset_rows`)."""

    name: str
    length: float
    width: float
    depth: float
    elements: int
    nodes: int
    h_min: float
    travel_fit: float
    travel_clear: float


def _truck_footprint() -> tuple[float, float]:
    """(span [m] from the rear patch's back edge to the front patch's front edge, largest patch half-width [m])
    of the default truck (EQ1168G1, standard load, the default PCA rectangle patch)."""
    from cosim.config import load_builtin
    from cosim.build import build_vehicle
    from cosim.tyre import PatchModel

    scn = load_builtin("demo")
    v = build_vehicle(scn)
    t = scn.vehicle.tyre
    pm = PatchModel(shape=t.patch_shape, length_rule=t.length_rule, aspect=t.aspect, profile=t.profile,
                    bowl_peak_ratio=t.bowl_peak_ratio, bowl_radius=t.bowl_radius)
    tyres = v.tyres()
    fz = np.asarray(v.static_equilibrium(np.zeros(len(v.contact_names))), float)
    length, width = pm.dimensions(fz, tyres.pressure, tyres.width)
    x = np.asarray(v.contact_xy(0.0), float)[:, 0]
    return float(np.max(x + 0.5 * length) - np.min(x - 0.5 * length)), float(0.5 * np.max(width))


def preset_rows() -> list[PresetRow]:
    """Size and capacity of every mesh preset for the default truck.

    ``travel_fit``: the longest travel [m] with every patch on the mesh;
    ``travel_clear``: the longest travel with every patch at least
    :data:`EDGE_WARN_DISTANCE` from the ends (negative: it never fits).
    """
    from pavement.mesh import PRESETS, preset_mesh

    span, _ = _truck_footprint()
    rows = []
    for name in PRESETS:
        m = preset_mesh(name)
        (x0, x1), (y0, y1), _ = m.bounds
        L = x1 - x0
        rows.append(PresetRow(name, L, y1 - y0, m.depth, m.n_elements, m.n_nodes, min(m.smallest_element()),
                              L - span, L - span - 2 * EDGE_WARN_DISTANCE))
    return rows


def preset_table(speed_kmh: float = 60.0) -> str:
    """The presets as a text table with the longest run at ``speed_kmh`` for the default truck."""
    if not (speed_kmh > 0 and math.isfinite(speed_kmh)):
        raise ValueError(f"speed_kmh={speed_kmh:g} must be a finite speed > 0 km/h")
    v = speed_kmh / 3.6
    span, _ = _truck_footprint()
    lines = [f"mesh presets (pavement.mesh.preset); default truck EQ1168G1: {span:.2f} m from the rear patch's back"
             f" edge to the front patch's front edge",
             f"{'preset':<8}{'size L x W x D [m]':>22}{'elements':>11}{'nodes':>11}{'h_min [m]':>10}"
             f"{'longest run at ' + format(speed_kmh, 'g') + ' km/h [s]':>30}{'clear of edges [s]':>20}"]
    for r in preset_rows():
        fit = f"{r.travel_fit / v:.3f}" if r.travel_fit > 0 else "does not fit"
        clear = f"{r.travel_clear / v:.3f}" if r.travel_clear > 0 else "-"
        lines.append(f"{r.name:<8}{f'{r.length:g} x {r.width:g} x {r.depth:g}':>22}{r.elements:>11,d}{r.nodes:>11,d}"
                     f"{r.h_min:>10.3f}{fit:>30}{clear:>20}")
    lines.append(f"longest run: every patch stays on the mesh (start with the rear patch at the mesh start); clear of edges:"
                 f" every patch at least {EDGE_WARN_DISTANCE:g} m from both ends (run.x_start = rear offset +"
                 f" {EDGE_WARN_DISTANCE:g} m), below which cosim warns (deflection error about"
                 f" +{edge_error(EDGE_WARN_DISTANCE):.0f} % at {EDGE_WARN_DISTANCE:g} m, +{edge_error(0.1):.0f} % at 0.1 m)")
    return "\n".join(lines)
