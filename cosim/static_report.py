"""``cosim static``: the vehicle at rest, FE against multilayer elastic theory.

The truck stands on the pavement (coupled static equilibrium, implicit static
solves with the Table 1 *compressive* moduli, as the paper's static analysis).
Three sets of responses are compared with our Burmister solver
(:mod:`pavement.layered_elastic`, each tyre an equal-area circle at its
inflation pressure), in two columns: *half-space* (the bottom layer continuing
to infinite depth: the reference of the default far-field boundary) and *rigid*
(the same layers on a base 1000x stiffer than the bottom layer at the mesh
depth: the reference of ``pavement.boundary = "fixed"``):

* the deflection at each tyre centre;
* the critical strains of a design check under each tyre centre: horizontal
  strains ``exx``, ``eyy`` at the bottom of the top layer (asphalt), the
  vertical strain ``ezz`` at the top of the second layer (base) and at the top
  of the bottom layer (subgrade); the table keeps the most critical tyre
  (most tensile horizontal, most compressive vertical strain);
* every ``[[probes]]`` entry of the scenario (static velocity ``vz`` is zero
  and has no layered-theory value).

>>> from cosim.config import load_builtin, override          # doctest: +SKIP
>>> rep = static_analysis(load_builtin("demo"), "static-out")  # doctest: +SKIP
>>> print(rep.table())                                        # doctest: +SKIP

Files written in the output folder: ``static.nc`` (surface deflection, the
plane fields ``plane_<plane>_<field>`` of ``output.snapshot_planes`` x
``output.snapshot_fields``, the tables as variables), ``static_table.txt``
and ``scenario.toml``; ``cosim plot`` draws ``static_basin.png`` and
``static_strains.png`` from ``static.nc``.

The scenario's ``run.duration`` / ``run.distance`` do not matter at rest: only
the start position is checked (every tyre on the mesh). Tyres closer to the
mesh ends or sides than :data:`cosim.placement.EDGE_WARN_DISTANCE` are
reported with the error measured at that distance.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim.config import Scenario, load_scenario, save_resolved

logger = logging.getLogger(__name__)

__all__ = ["StaticReport", "ResponseRow", "static_analysis", "at_rest_scenario", "display_scale", "STATIC_FILE", "STATIC_TABLE", "VOIGT"]

STATIC_FILE = "static.nc"
STATIC_TABLE = "static_table.txt"
VOIGT = {"xx": 0, "yy": 1, "zz": 2, "yz": 3, "xz": 4, "xy": 5}
"""Voigt index of a tensor component in :class:`pavement.layered_elastic.LayeredResult` and ProbeSet."""


@dataclass(frozen=True)
class ResponseRow:
    """One compared response: FE value and the two layered-theory values (SI: m, 1, Pa).

    ``let`` is the half-space column, ``let_rigid`` the rigid-base column; NaN where the
    theory has no value (``vz`` at rest).
    """

    name: str
    quantity: str
    x: float
    y: float
    z: float
    layer: str
    fe: float
    let: float
    let_rigid: float
    where: str = ""


@dataclass
class StaticReport:
    """The vehicle at rest: FE deflections, critical strains and probes against layered elastic theory.

    Attributes
    ----------
    contact_names : tuple of str
    forces : ndarray (n_contacts,)
        Static contact forces [N] (on the tyres, positive up).
    fe_deflection, let_deflection, let_rigid_deflection : ndarray (n_contacts,)
        Downward deflection ``-u_z`` at each tyre centre [m]: FE, layered theory over a
        half-space, layered theory on a rigid base at the mesh depth.
    max_deflection : float
        Largest FE surface deflection [m].
    iterations : int
        Coupled static iterations.
    depth : float
        Mesh depth [m].
    critical, probes : list of ResponseRow
        The critical strains (most critical tyre each) and the scenario's probes.
    warnings : list of str
        Placement warnings (tyres near the mesh edge).
    """

    contact_names: tuple[str, ...]
    forces: np.ndarray
    fe_deflection: np.ndarray
    let_deflection: np.ndarray
    let_rigid_deflection: np.ndarray
    max_deflection: float
    iterations: int
    depth: float
    critical: list[ResponseRow] = field(default_factory=list)
    probes: list[ResponseRow] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def table(self) -> str:
        """Plain-text tables (mm for deflections, microstrain for strains, MPa for stresses)."""
        lines = [f"{'tyre':<18}{'force [kN]':>11}{'FE [mm]':>10}{'LET rigid [mm]':>16}{'diff [%]':>9}"
                 f"{'LET half-space [mm]':>21}{'diff [%]':>9}"]
        for i, n in enumerate(self.contact_names):
            fe, lr, le = self.fe_deflection[i] * 1e3, self.let_rigid_deflection[i] * 1e3, self.let_deflection[i] * 1e3
            lines.append(f"{n:<18}{self.forces[i] / 1e3:>11.2f}{fe:>10.4f}{lr:>16.4f}{_pct(fe, lr):>9.2f}"
                         f"{le:>21.4f}{_pct(fe, le):>9.2f}")
        lines.append(f"maximum surface deflection (FE): {self.max_deflection * 1e3:.4f} mm")
        for title, rows in (("critical strains (most critical tyre)", self.critical), ("probes", self.probes)):
            if not rows:
                continue
            lines.append("")
            lines.append(f"{title}: strains in microstrain, stresses in MPa, displacements in mm (tension +)")
            lines.append(f"{'name':<28}{'tyre/point':<18}{'FE':>11}{'LET rigid':>11}{'diff [%]':>9}"
                         f"{'LET half-sp.':>13}{'diff [%]':>9}")
            for r in rows:
                s = display_scale(r.quantity)
                fe, lr, le = s * r.fe, s * r.let_rigid, s * r.let
                lines.append(f"{r.name:<28}{r.where:<18}{fe:>11.2f}{lr:>11.2f}{_pct(fe, lr):>9.2f}"
                             f"{le:>13.2f}{_pct(fe, le):>9.2f}")
        lines.append("")
        lines.append(f"LET half-space: the bottom layer continues to infinite depth (the reference of the far-field"
                     f" boundary, the default); LET rigid: the same layers on a (1000x stiffer) base at the mesh depth"
                     f" {self.depth:g} m (the reference of pavement.boundary = \"fixed\")")
        lines.extend(f"warning: {w}" for w in self.warnings)
        return "\n".join(lines)


def display_scale(quantity: str) -> float:
    """Factor from SI to the table's display unit: mm (u), mm/s (v), microstrain (e), MPa (s)."""
    return {"u": 1e3, "v": 1e3, "e": 1e6, "s": 1e-6}[quantity[0]]


def _pct(fe: float, ref: float) -> float:
    return 100.0 * (fe - ref) / ref if ref and math.isfinite(ref) else math.nan


def _let_value(res, i: int, quantity: str) -> float:
    kind, comp = quantity[0], quantity[1:]
    if kind == "u":
        return float(res.displacement[i, "xyz".index(comp)])
    if kind == "e":
        return float(res.strain[i, VOIGT[comp]])
    if kind == "s":
        return float(res.stress[i, VOIGT[comp]])
    return math.nan


def _fe_values(sim, u: np.ndarray, points: np.ndarray, quantities: list[str], layers: list[str | None]) -> np.ndarray:
    from pavement.response import ProbeSet

    from cosim.build import quantity_values

    out = np.empty(len(points))
    for choice in sorted(set(layers), key=lambda s: "" if s is None else s):
        idx = [i for i, s in enumerate(layers) if s == choice]
        ps = ProbeSet(sim.mesh, sim.layers, points[idx], layer=choice, analysis="static",
                      formulation=sim.formulation)
        qs = sorted({quantities[i] for i in idx})
        vals = quantity_values(ps, u, np.zeros_like(u), qs)
        for j, i in enumerate(idx):
            out[i] = vals[j, qs.index(quantities[i])]
    return out


def _let_values(stacks, loads, sim, points: np.ndarray, quantities: list[str], layers: list[str | None]) -> list[np.ndarray]:
    """Layered-theory values per stack; a point on an interface takes the side of its ``layer``."""
    from pavement.layered_elastic import layered_response

    names = list(sim.mesh.layer_names)
    bottoms = np.cumsum([ly.thickness for ly in sim.layers])
    side = []
    for (x, y, z), lay in zip(points, layers):
        above = lay is not None and lay in names and abs(-z - bottoms[names.index(lay)]) < 1e-9
        side.append("above" if above else "below")
    outs = []
    for stack in stacks:
        out = np.full(len(points), math.nan)
        for s in ("above", "below"):
            idx = [i for i, v in enumerate(side) if v == s]
            if not idx:
                continue
            res = layered_response(stack, loads, points[idx], interface_side=s)
            for j, i in enumerate(idx):
                out[i] = _let_value(res, j, quantities[i])
        outs.append(out)
    return outs


def _critical_points(sim, xy: np.ndarray) -> list[tuple[str, str, float, str]]:
    """(name, quantity, z, layer) of the design-check strains for this layer structure."""
    names = list(sim.mesh.layer_names)
    tops = np.concatenate([[0.0], -np.cumsum([ly.thickness for ly in sim.layers])])
    pts = [(f"{names[0]}_bottom_exx", "exx", float(tops[1]), names[0]),
           (f"{names[0]}_bottom_eyy", "eyy", float(tops[1]), names[0])]
    if len(names) >= 2:
        pts.append((f"{names[1]}_top_ezz", "ezz", float(tops[1]), names[1]))
    if len(names) >= 3:
        pts.append((f"{names[-1]}_top_ezz", "ezz", float(tops[len(names) - 1]), names[-1]))
    return pts


def at_rest_scenario(scn: Scenario) -> Scenario:
    """The scenario with a run too short to matter: at rest only the start position is checked.

    The vehicle stands still (speed 0, no speed profile): no rolling resistance and no braking load,
    so the pavement carries the vertical tyre loads only, as layered theory assumes.
    """
    run = dataclasses.replace(scn.run, duration=1e-12, distance=None, speed=0.0, speed_kmh=None, speed_profile=None,
                              speed_profile_kmh=None)
    return dataclasses.replace(scn, run=run)


def static_analysis(scn: Scenario | str | os.PathLike, out_dir: str | os.PathLike, *,
                    scenario_path: str | os.PathLike | None = None) -> StaticReport:
    """The vehicle at rest on the pavement (implicit static, Table 1 compressive moduli).

    Parameters
    ----------
    scn : Scenario or path
        The scenario or its TOML file; ``run.duration`` is irrelevant here.
    out_dir : path
        Output folder, created only once the model is built and checked.
    scenario_path : path, optional
        The user's scenario file ``scn`` came from when ``scn`` is a :class:`Scenario` (``--set``):
        never overwritten (the resolved copy is written beside it).

    Returns
    -------
    StaticReport
        Also written as ``static_table.txt`` and ``static.nc`` (see the module docstring).
    """
    from cosim.build import build_simulation, static_solver
    from cosim.outdir import check_out_dir, resolved_scenario_name
    from cosim.placement import edge_warnings
    from cosim.ranges import check_physical_ranges
    from pavement.layered_elastic import CircularLoad, ElasticLayer

    source = scenario_path if isinstance(scn, Scenario) else scn
    if not isinstance(scn, Scenario):
        scn = load_scenario(scn)
    check_physical_ranges(scn)
    check_out_dir(out_dir, overwrite=True)  # names and files checked; static results are replaced
    sim = build_simulation(at_rest_scenario(scn))
    warnings = edge_warnings(sim, at_rest_only=True)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    save_resolved(scn, out / resolved_scenario_name(out, source))
    res = sim.coupling.static_equilibrium(static_solver(sim, "static"), tol=sim.static.tolerance,
                                          max_iterations=sim.static.max_iterations)
    u = sim.pavement.u
    xy = np.asarray(sim.vehicle.contact_xy(0.0), float)
    tyres = sim.vehicle.tyres()
    bottom = sim.layers[-1]
    half = [ElasticLayer(ly.E_static, ly.nu, ly.thickness) for ly in sim.layers[:-1]]
    half.append(ElasticLayer(bottom.E_static, bottom.nu, None))
    rigid = [ElasticLayer(ly.E_static, ly.nu, ly.thickness) for ly in sim.layers]
    rigid.append(ElasticLayer(1000 * bottom.E_static, bottom.nu, None))
    loads = [CircularLoad.from_force(x, y, f, p) for (x, y), f, p in zip(xy, res.forces, tyres.pressure) if f > 0]

    # deflections at the tyre centres
    centres = np.column_stack([xy, np.zeros(len(xy))])
    q_uz = ["uz"] * len(xy)
    fe = -_fe_values(sim, u, centres, q_uz, [None] * len(xy))
    let, let_rigid = (-a for a in _let_values((half, rigid), loads, sim, centres, q_uz, [None] * len(xy)))

    # critical strains under every tyre centre, most critical tyre kept
    names = list(sim.vehicle.contact_names)
    critical: list[ResponseRow] = []
    for cname, q, z, lay in _critical_points(sim, xy):
        pts = np.column_stack([xy, np.full(len(xy), z)])
        qs, lays = [q] * len(xy), [lay] * len(xy)
        v = _fe_values(sim, u, pts, qs, lays)
        lh, lr = _let_values((half, rigid), loads, sim, pts, qs, lays)
        i = int(np.argmin(v)) if q == "ezz" else int(np.argmax(v))
        critical.append(ResponseRow(cname, q, float(xy[i, 0]), float(xy[i, 1]), z, lay, float(v[i]), float(lh[i]),
                                    float(lr[i]), where=names[i]))

    # the scenario's probes
    probe_rows: list[ResponseRow] = []
    probes = sim.output.probes
    if probes:
        pts = np.array([[p.x, p.y, p.z] for p in probes], float)
        qs, lays = [p.quantity for p in probes], [p.layer for p in probes]
        v = _fe_values(sim, u, pts, qs, lays)
        lh, lr = _let_values((half, rigid), loads, sim, pts, qs, lays)
        for i, p in enumerate(probes):
            probe_rows.append(ResponseRow(p.name, p.quantity, p.x, p.y, p.z, p.layer or "", float(v[i]),
                                          float(lh[i]), float(lr[i]), where=f"x={p.x:g}, y={p.y:g}"))

    report = StaticReport(tuple(names), res.forces, fe, let, let_rigid, float(-u[2, -1].min()), res.iterations,
                          float(sim.mesh.depth), critical, probe_rows, warnings)
    ds = _dataset(sim, res, u, report)
    ds.to_netcdf(out / STATIC_FILE)
    (out / STATIC_TABLE).write_text(report.table() + "\n")
    logger.info("static analysis: %d iterations, largest deflection %.4f mm -> %s", res.iterations,
                report.max_deflection * 1e3, out / STATIC_FILE)
    return report


def _dataset(sim, res, u, report: StaticReport):
    import xarray as xr

    from cosim.build import PlaneSampler
    from cosim.results import quantity_long_name, quantity_units

    contacts = list(report.contact_names)
    data = {
        "deflection": (("y", "x"), -u[2, -1], {"units": "m", "long_name": "surface deflection -u_z (positive down)"}),
        "contact_force": (("contact",), res.forces, {"units": "N", "long_name": "static contact force on the tyre, positive up"}),
        "contact_x": (("contact",), np.asarray(sim.vehicle.contact_xy(0.0))[:, 0], {"units": "m", "long_name": "x of the tyre centre"}),
        "contact_y": (("contact",), np.asarray(sim.vehicle.contact_xy(0.0))[:, 1], {"units": "m", "long_name": "y of the tyre centre"}),
        "fe_deflection": (("contact",), report.fe_deflection, {"units": "m", "long_name": "FE deflection at the tyre centre (positive down)"}),
        "let_deflection": (("contact",), report.let_deflection,
                           {"units": "m", "long_name": "layered elastic deflection at the tyre centre, half-space (positive down)"}),
        "let_rigid_deflection": (("contact",), report.let_rigid_deflection,
                                 {"units": "m", "long_name": "layered elastic deflection at the tyre centre, rigid base at the mesh depth (positive down)"}),
    }
    coords = {"x": ("x", sim.mesh.x, {"units": "m", "long_name": "x (direction of travel)"}),
              "y": ("y", sim.mesh.y, {"units": "m", "long_name": "y (lateral, left positive)"}),
              "contact": ("contact", contacts, {"long_name": "contact (tyre) name"})}
    for kind, rows in (("critical", report.critical), ("probe", report.probes)):
        if not rows:
            continue
        coords[kind] = (kind, [r.name for r in rows], {"long_name": f"{kind} point name"})
        for col, label in (("fe", "FE"), ("let", "layered elastic, half-space"), ("let_rigid", "layered elastic, rigid base")):
            vals = np.array([getattr(r, col) for r in rows])
            units = sorted({quantity_units(r.quantity) for r in rows})
            data[f"{kind}_{col}"] = ((kind,), vals, {"units": units[0] if len(units) == 1 else "mixed (see quantity)",
                                                     "long_name": f"{label} value at the {kind} point"})
        data[f"{kind}_quantity"] = ((kind,), [r.quantity for r in rows], {"long_name": "quantity (u* m, e* 1, s* Pa)"})
        data[f"{kind}_where"] = ((kind,), [r.where for r in rows], {"long_name": "tyre or position of the point"})
        for c in ("x", "y", "z"):
            data[f"{kind}_{c}"] = ((kind,), [getattr(r, c) for r in rows], {"units": "m", "long_name": f"{c} of the {kind} point"})
    for plane, (z, layer) in sim.output.planes.items():
        ps = PlaneSampler(sim.mesh, sim.layers, z, layer, analysis="static", formulation=sim.formulation)
        for f, arr in ps.fields(u, np.zeros_like(u), list(sim.output.snapshot_fields)).items():
            data[f"plane_{plane}_{f}"] = (("y", "x"), arr, {"units": quantity_units(f), "z": ps.z,
                                                            "long_name": f"{quantity_long_name(f)} on plane {plane}"})
    attrs = {"title": sim.output.title, "product": "vpcosim static analysis",
             "analysis": "static (Table 1 compressive moduli)", "iterations": res.iterations,
             "warnings": "\n".join(report.warnings)}
    return xr.Dataset(data, coords=coords, attrs=attrs)
