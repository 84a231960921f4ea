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
patch sits on the 0.1 m element grid.

The sides (also rollers) matter less. Measured the same way, the truck at
mid-length (front axle at x = 10.8 m) and moved sideways with
``run.lateral_offset`` on the 4 m wide ``demo`` mesh, or the mesh widened to
6 and 8 m (right rear outer tyre; patch half-width 0.080 m):

=====================================  ==========================
patch edge to mesh side [m]            FE deflection above theory
=====================================  ==========================
0.43 (offset -0.4 m)                   +16 %
0.63 (offset -0.2 m)                   +12 %
0.83 (``demo`` as is)                  +4 %
1.83 (6 m wide)                        -6 %
2.83 (8 m wide)                        +2 %
=====================================  ==========================

(closer than 0.3 m is refused: ``cosim.build.SIDE_MARGIN``). A tyre whose patch
comes within :data:`EDGE_WARN_DISTANCE` (1.25 m, where the first table gives
+5 %) of an end, or within :data:`SIDE_WARN_DISTANCE` (0.75 m, +7 %) of a side,
at rest (the static start) or during the run is reported with the error that
distance implies (interpolated in :data:`EDGE_ERROR_TABLE` /
:data:`SIDE_ERROR_TABLE`). The error concerns responses near that tyre; probes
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

__all__ = ["EDGE_ERROR_TABLE", "SIDE_ERROR_TABLE", "EDGE_WARN_DISTANCE", "SIDE_WARN_DISTANCE", "edge_error", "edge_warnings", "preset_rows", "preset_table",
           "PresetRow", "truck_footprint"]

EDGE_ERROR_TABLE: tuple[tuple[float, float], ...] = (
    (0.083, 67.2), (0.283, 52.0), (0.583, 30.7), (0.883, 14.7), (1.383, 1.0), (1.883, -1.6), (2.883, 2.2), (5.083, 4.2))
"""Measured ``(gap [m], excess deflection [%])`` pairs, gap = patch edge to the mesh end, rear tyres (worst of
outer/inner); see the module docstring for how they were measured."""

SIDE_ERROR_TABLE: tuple[tuple[float, float], ...] = (
    (0.425, 15.9), (0.625, 12.3), (0.825, 4.2), (1.825, -6.3), (2.825, 2.3))
"""Measured ``(gap [m], excess deflection [%])`` pairs, gap = patch edge to the mesh side (right rear outer tyre)."""

EDGE_WARN_DISTANCE = 1.25
"""Gap [m] from a patch edge to a mesh end (x) below which a warning is logged."""

SIDE_WARN_DISTANCE = 0.75
"""Gap [m] from a patch edge to a mesh side (y) below which a warning is logged."""


def edge_error(gap: float, side: bool = False) -> float:
    """Deflection error [%] measured at a patch-edge-to-boundary ``gap`` [m] (linear interpolation, clipped).

    ``side``: the gap is to a side (y) of the mesh rather than an end (x).
    """
    table = SIDE_ERROR_TABLE if side else EDGE_ERROR_TABLE
    g = np.array([p[0] for p in table])
    e = np.array([p[1] for p in table])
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
    found: dict[tuple, list[str]] = {}
    for i, name in enumerate(sim.vehicle.contact_names):
        x_a, x_b = sorted((float(xy0[i, 0]), float(xy1[i, 0])))
        y = float(xy0[i, 1])
        if x_b + hl[i] <= x_lo:  # never on the FE mesh
            continue
        gap_start = x_a - hl[i] - x_lo
        checks = [
            (f"start x = {x_lo:g} m", max(gap_start, 0.0), rest if gap_start >= 0 else "when it enters from the approach",
             False),
            (f"end x = {x_hi:g} m", x_hi - (x_b + hl[i]), rest if at_rest_only else f"at the end of the run (t = {t_end:g} s)",
             False),
            (f"side y = {y_lo:g} m", y - hw[i] - y_lo, "all along", True),
            (f"side y = {y_hi:g} m", y_hi - (y + hw[i]), "all along", True),
        ]
        for where, gap, when, side in checks:
            if gap < (SIDE_WARN_DISTANCE if side else EDGE_WARN_DISTANCE):
                found.setdefault((where, when, side, round(max(gap, 0.0), 2)), []).append(name)
    out: list[str] = []
    for (where, when, side, gap), names in found.items():
        limit = SIDE_WARN_DISTANCE if side else EDGE_WARN_DISTANCE
        fix = "run.lateral_offset or a wider mesh" if side else "run.x_start / run.duration or a longer mesh"
        who = f"tyre {names[0]!r} is" if len(names) == 1 else f"tyres {', '.join(repr(n) for n in names)} are"
        out.append(f"{who} {gap:.2f} m from the mesh {where} {when} (warned below {limit:g} m): deflections near"
                   f" {'it' if len(names) == 1 else 'them'} are about +{edge_error(gap, side):.0f} % too large"
                   f" (measured, cosim.placement); change {fix}")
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


def truck_footprint() -> tuple[float, float]:
    """(span [m] from the rear patch's back edge to the front patch's front edge, rear offset [m] of that edge
    behind the reference point) of the default truck (EQ1168G1, standard load, the default PCA rectangle patch,
    sized at twice the static load like the path check)."""
    from cosim.config import load_builtin
    from cosim.build import build_vehicle
    from cosim.tyre import PatchModel

    scn = load_builtin("demo")
    v = build_vehicle(scn)
    t = scn.vehicle.tyre
    pm = PatchModel(shape=t.patch_shape, length_rule=t.length_rule, aspect=t.aspect, profile=t.profile,
                    bowl_peak_ratio=t.bowl_peak_ratio, bowl_radius=t.bowl_radius)
    tyres = v.tyres()
    # the patch at twice the static load, as the path check of cosim.build (a run that fits passes it)
    fz = 2.0 * np.asarray(v.static_equilibrium(np.zeros(len(v.contact_names))), float)
    length, width = pm.dimensions(fz, tyres.pressure, tyres.width)
    x = np.asarray(v.contact_xy(0.0), float)[:, 0] - scn.run.x_start
    back = float(np.min(x - 0.5 * length))
    return float(np.max(x + 0.5 * length)) - back, -back


def preset_rows() -> list[PresetRow]:
    """Size and capacity of every mesh preset for the default truck.

    ``travel_fit``: the longest travel [m] with every patch on the mesh;
    ``travel_clear``: the longest travel with every patch at least
    :data:`EDGE_WARN_DISTANCE` from the ends (negative: it never fits).
    """
    from pavement.mesh import PRESETS, preset_mesh

    span, _ = truck_footprint()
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
    span, back = truck_footprint()
    lines = [f"mesh presets (pavement.mesh.preset); default truck EQ1168G1: {span:.2f} m from the rear patch's back"
             f" edge to the front patch's front edge (patches at twice the static load, as the path check)",
             f"{'preset':<8}{'size L x W x D [m]':>22}{'elements':>11}{'nodes':>11}{'h_min [m]':>10}"
             f"{'longest run at ' + format(speed_kmh, 'g') + ' km/h [s]':>30}{'clear of edges [s]':>20}"]
    for r in preset_rows():
        fit = f"{r.travel_fit / v:.3f}" if r.travel_fit > 0 else "does not fit"
        clear = f"{r.travel_clear / v:.3f}" if r.travel_clear > 0 else "-"
        lines.append(f"{r.name:<8}{f'{r.length:g} x {r.width:g} x {r.depth:g}':>22}{r.elements:>11,d}{r.nodes:>11,d}"
                     f"{r.h_min:>10.3f}{fit:>30}{clear:>20}")
    lines.append(f"longest run: every patch stays on the mesh, starting with run.x_start = mesh start + {back:.3f} m"
                 f" (the rear patch at the mesh start); clear of edges: every patch at least {EDGE_WARN_DISTANCE:g} m from"
                 f" both ends (run.x_start = mesh start + {back + EDGE_WARN_DISTANCE:.3f} m). Closer than"
                 f" {EDGE_WARN_DISTANCE:g} m to an end or {SIDE_WARN_DISTANCE:g} m to a side cosim warns: deflections"
                 f" there are too large by about +{edge_error(EDGE_WARN_DISTANCE):.0f} % at {EDGE_WARN_DISTANCE:g} m and"
                 f" +{edge_error(0.1):.0f} % at 0.1 m from an end (measured, cosim.placement)")
    return "\n".join(lines)
