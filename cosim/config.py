"""Scenario files: TOML -> validated, frozen dataclasses, and back.

A *scenario* describes one coupled simulation: pavement (layers, mesh,
boundary), solver, vehicle, run (speed, duration, start), road roughness,
static initial state, probes, output and checkpoints. It is read from a TOML
file (stdlib :mod:`tomllib`) or a dict, checked completely, and returned as a
tree of frozen dataclasses whose field defaults *are* the scenario defaults.

>>> from cosim.config import load_builtin, dump_toml, scenario_from_dict
>>> s = load_builtin("demo")
>>> round(s.speed_ms, 4), s.pavement.mesh.preset
(16.6667, 'demo')
>>> scenario_from_dict(__import__("tomllib").loads(dump_toml(s))) == s
True

Validation
----------
* Unknown keys are errors, with a "did you mean" suggestion.
* Every value is checked (type, range, choice, finiteness); each message names
  the full dotted key (``pavement.layers[1].nu``), the value and what is
  allowed. *All* problems are collected and raised together as one
  :class:`ScenarioError` (a :class:`ValueError`) whose ``errors`` attribute
  lists them.
* Relative file paths (the FMU) are resolved against the scenario file's
  folder (or ``base_dir``); a missing file is an error.

Schema (SI units; defaults in brackets; "req." = required)
----------------------------------------------------------
::

    title = ""                                   free text
    [pavement]
      layers_preset = "table1"                   (when no [[pavement.layers]]) the paper's Table 1, or
                                                 "table1_viscoelastic" (its asphalt with Prony terms)
      [[pavement.layers]]                        top to bottom, instead of a preset
        name (req., identifier), thickness [m] (>0; omit on the last => half-space),
        E [Pa] (req., >0), E_static [Pa] (>0, [E]), nu (req., -1 < nu < 0.5), rho [kg/m^3] (req., >0),
        damping_ratio (0 <= z < 1, [pavement.damping_ratio]),
        prony = [[g, tau], ...]  viscoelastic layer (Prony series, E = instantaneous modulus):
                 0 < g < 1, sum g < 1, tau [s] > 0 and distinct; [[] = elastic]
      damping_ratio = 0.02                       damping ratio of preset layers / default
      damping_band = [2.0, 100.0]                [Hz], 0 < f1 < f2: the band of the damping ratio
      damping = "band"                           "band": relaxation mechanisms, the ratio over the whole band,
                                                 no effect on the stable step (pavement.damping; viscoelastic
                                                 layers keep their own series) | "rayleigh": alpha M + beta K,
                                                 the ratio exact at f1 and f2 (beta shortens the step ~5x)
      damping_mechanisms = 3                     (1..8) mechanisms per layer of "band" damping
      boundary = "farfield"                      "farfield" (the layered half-space: infinite elements in the static
                                                 solves, their stiffness + dashpots in explicit dynamics, pole following
                                                 the load) | "absorbing" (dashpots + springs) | "fixed" (Table 2
                                                 supports) | "dashpots" (dashpots holding the static reactions, no
                                                 springs: how ABAQUS infinite elements act in explicit dynamics)
      [pavement.mesh]
        preset = "demo"                          tiny|small|demo|model1|model2|model3; other keys override it.
                                                 Without a preset: length|x_range, width|y_range, h_fine, h_max req.
        length [m] | x_range = [lo, hi],  width [m] | y_range = [lo, hi]
        h_fine, h_max, h_surface, h_max_z [m] (>0, h_fine <= h_max), growth (1 <= g <= 2)
        fine_x, fine_y = [[lo, hi], ...]
        depth [m] (>0; truncates the layers, or fills a half-space; [sum of finite thicknesses])
        soil_extension [m] (>=0; natural soil below the finite layers, slabs growing 1.6x; no depth given;
                           [the finite layers' depth with boundary = "farfield", else 0])
    [solver]
      dt = 0.0 [s] (>=0; 0 => stable step), safety = 0.9 (0 < s <= 1), threads = 0 (0 => all cores),
      formulation = "incompatible" | "full", energy_every = 100, health_every = 100 (steps, 0 => off),
      dt_estimate = "element" (rigorous element bound) | "global" (the mesh's omega_max by Lanczos, +1 % margin:
                    a 1.3-1.4x longer step on large meshes; pavement.explicit.ExplicitSolver)
      subcycling = "off" | "auto" (multi-time-stepping: groups of z-slabs take integer multiples of dt,
                   pavement.explicit.subcycling_plan), max_ratio = 4 (1..64; largest multiple)
      [solver.window]  (absent: off) ahead, behind [m] (req., > 0): a moving active window (pavement.window): only
                       [x_rear - behind, x_front + ahead] is computed; needs a mesh uniform along x (fine_x over the
                       whole length), boundary "farfield" or "dashpots"; probes outside it read the static state
                       ahead / the frozen state behind
    [vehicle]
      kind = "exudyn" | "fmu" | "quarter_car";  model = "truck" | "half_truck" | "quarter_car" (exudyn)
      preset = "eq1168g1";  load = "standard" | "overload"
      [vehicle.params]   name = float, ... (overrides, checked by the vehicle builder)
      [vehicle.tyre]     patch_shape = "rectangle"|"ellipse", length_rule = "ratio"|"width"|"paper"|"paper_sqrt",
                         aspect = 0.8712/0.6 (L/W, 0.05..20; PCA rectangle), profile = "uniform"|"bowl",
                         bowl_peak_ratio = 2/0.7 (1..20), bowl_radius = 0.25 (0 < r <= 1),
                         rolling_resistance = 0.008 (0..0.1; f_r: the longitudinal force -f_r fz of a rolling tyre)
      [vehicle.fmu]      (req. when kind = "fmu")
        path (req., existing file), causality = "motion" | "force",
        isolate = true (the FMU in a worker process: a crashing FMU is an error, not a dead run),
        reference_offset_x = 0.0, reference_offset_y = 0.0 [m]
        FMU-vehicle options (vehicle_models.fmu_options.FMU_OPTIONS, the FmuVehicle keywords):
        step_multiple = 1 (1..1e6): hint: step the FMU every n pavement steps
        equilibrium = "settle" | "initial": run to rest on the fixed surface | the FMU starts at rest by itself
        settle_time [s] (0..1e4; [30 for "settle", 0 for "initial"]): longest settling run
        settle_step [s] (0 < h <= 1; [the run's communication step; before it is known the FMU's default-
                    experiment step, at most 1 ms, halved on divergence]): communication step while settling
        settle_tol = 1e-9 (0 <= tol < 1): relative contact-force spread over one window that counts as settled
        settle_window = 0.5 [s] (0 < w <= 1e3): settling window, longer than the slowest vehicle period
        outputs_from = "static" | "fmu": outputs as changes from the last static equilibrium | as the FMU gives them
        strict = false: FMPy validation problems are errors (else warnings, listed once)
        instance_name = [the model name]: FMI instance name
        fmu_logging = false: the FMU's log messages (FMI loggingOn) to the Python logger
        interface = "auto" | "co-simulation" | "model-exchange": co-simulation where the FMU has it, else model
                    exchange (CVODE between communication points) | insist on one
        me_rtol = 1e-10 (0 < rtol <= 1e-2): CVODE relative tolerance of model-exchange-only FMUs
        [vehicle.fmu.start_values]  name = number | bool | string
        [vehicle.fmu.outputs]       our_name (cg_z, cg_az, pitch, roll, ...) = "fmu variable"
        [[vehicle.fmu.contacts]]    (>= 1) name (req.), x_offset, y_offset [m] (req.),
            motion: input_z (req.), input_vz, output_force (req.)
            force:  input_force (req.), output_z (req.), output_vz, z_offset = 0.0 [m] (-radius when output_z
                    is the wheel centre), stiffness [N/m] (req.), damping [N s/m] (req.)
            pressure = 0.7e6 [Pa], width = 0.22 [m]
    [run]
      speed [m/s] | speed_kmh | speed_profile | speed_profile_kmh (exactly one): a constant speed >= 0, or
        [[t, v], ...] breakpoints [s], [m/s | km/h] (t from 0, strictly increasing, v >= 0; linear in between,
        vehicle_models.travel.SpeedProfile; x(t) = x_start + int v dt; the profile must cover the run;
        |dv/dt| <= 9.81 m/s^2)
      duration [s] | distance [m] (exactly one, > 0)
      x_start = 0.0 [m] (vehicle reference point at t = 0), lateral_offset = 0.0 [m], approach = 0.0 [m] (>= 0)
    [road]      roughness = "none" | "A" .. "H", seed = 0 (>= 0), tracks = "coherent" | "independent" | "same"
                (how the right wheel track's profile relates to the left one: isotropic coherence, none,
                identical), track_width = 0.0 [m] (0 <= w <= 10; 0: the vehicle's own track, the distance
                between the mean lateral positions of its left and right tyres)
    [static]    enabled = true, tolerance = 1e-6 (0 < tol < 1), max_iterations = 20 (>= 1)
    [[probes]]  name (req., identifier, unique), x, y (req., inside the mesh), z = 0.0 (<= 0, >= -depth),
                quantity (req.: uz ux uy vz exx eyy ezz exy exz eyz sxx syy szz sxy sxz syz),
                layer (optional: picks the side of an interface; z must lie in it)
    [output]    sample_every = 10 (>= 1), snapshot_times = [] [s] (within the run), snapshot_planes =
                ["surface"] ("surface", "<layer>_top", "<layer>_bottom"), snapshot_fields = ["uz", "sxz"],
                vtk = false (true: ParaView files fields_<step>.vtu + fields.pvd at the snapshot times, which
                must then be given), flush_seconds = 5.0 (> 0)
    [checkpoint] every = 0 (steps; 0 => off), keep = 2 (>= 1)
    [coupling]  mode = "direct" (vehicle and pavement exchanged every step) | "one_way" (the indirect method:
                the vehicle runs on a rigid road first, its recorded tyre forces are then replayed on the
                pavement; the vehicle outputs are those of the rigid-road run; cosim.one_way)

The resolved scenario (every default filled in) is written next to the
results with :func:`dump_toml`; ``load(dump(s)) == s``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import logging
import math
import os
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cosim.schema import (  # the schema machinery: value specs, parsing, dumping
    INTERVAL,
    INTERVALS,
    INVALID,
    Bool,
    Choice,
    List,
    File,
    Map,
    Num,
    ParseContext,
    Poisson,
    Prony,
    Scalar,
    ScenarioError,
    Spec,
    Str,
    Table,
    TableArray,
    dump_dataclass,
    exactly_one,
    ok,
    parse_dataclass,
    spec_field,
    suggest,
)
from cosim.toml_writer import dump_table
from vehicle_models.fmu_options import FMU_OPTIONS, OPTION_NAMES, Option

logger = logging.getLogger(__name__)

__all__ = [
    "ScenarioError",
    "Scenario",
    "LayerConfig",
    "MeshConfig",
    "PavementConfig",
    "SolverConfig",
    "WindowConfig",
    "TyreConfig",
    "FmuContactConfig",
    "FmuOptionsConfig",
    "FmuConfig",
    "VehicleConfig",
    "RunConfig",
    "RoadConfig",
    "StaticConfig",
    "CouplingConfig",
    "COUPLING_MODES",
    "ProbeConfig",
    "OutputConfig",
    "CheckpointConfig",
    "PROBE_QUANTITIES",
    "load_scenario",
    "scenario_from_dict",
    "scenario_to_dict",
    "override",
    "dump_toml",
    "save_resolved",
    "scenario_fingerprint",
    "load_builtin",
    "builtin_scenarios",
]

PROBE_QUANTITIES = ("uz", "ux", "uy", "vz", "exx", "eyy", "ezz", "exy", "exz", "eyz",
                    "sxx", "syy", "szz", "sxy", "sxz", "syz")
"""Quantities a probe or snapshot can record (u: m, v: m/s, e: strain, s: Pa)."""

LAYER_PRESETS = ("table1", "table1_viscoelastic")
MESH_PRESETS = ("tiny", "small", "demo", "model1", "model2", "model3")
VEHICLE_PRESETS = ("eq1168g1",)
TRACK_MODES = ("same", "independent", "coherent")  # cosim.road.TRACK_MODES (checked equal in the tests)
ROUGHNESS_CLASSES = ("none", "A", "B", "C", "D", "E", "F", "G", "H")

# =========================================================================== pavement
@dataclass(frozen=True)
class LayerConfig:
    """One pavement layer, top to bottom (see :class:`pavement.materials.Layer`)."""

    name: str = spec_field(Str(identifier=True), required=True, doc="layer name")
    thickness: float | None = spec_field(Num(lo=0.0, lo_open=True, unit="m"))
    E: float = spec_field(Num(lo=0.0, lo_open=True, unit="Pa"), required=True, doc="dynamic Young's modulus [Pa]")
    E_static: float | None = spec_field(Num(lo=0.0, lo_open=True, unit="Pa"))
    nu: float = spec_field(Poisson(lo=-1.0, hi=0.5, lo_open=True, hi_open=True), required=True, doc="Poisson's ratio")
    rho: float = spec_field(Num(lo=0.0, lo_open=True, unit="kg/m^3"), required=True, doc="density [kg/m^3]")
    damping_ratio: float | None = spec_field(Num(lo=0.0, hi=1.0, hi_open=True))
    prony: tuple[tuple[float, float], ...] = spec_field(Prony(), ())

    @classmethod
    def resolve_fields(cls, vals: dict, key: str, ctx: ParseContext) -> None:
        if vals["E_static"] is None:
            vals["E_static"] = vals["E"]


@dataclass(frozen=True)
class MeshConfig:
    """Mesh of the pavement box: a preset of :data:`pavement.mesh.PRESETS` with overrides, or explicit."""

    preset: str | None = spec_field(Choice(MESH_PRESETS))
    length: float | None = spec_field(Num(lo=0.0, lo_open=True, unit="m"))
    x_range: tuple[float, float] | None = spec_field(INTERVAL)
    width: float | None = spec_field(Num(lo=0.0, lo_open=True, unit="m"))
    y_range: tuple[float, float] | None = spec_field(INTERVAL)
    h_fine: float | None = spec_field(Num(lo=0.0, lo_open=True, unit="m"))
    h_max: float | None = spec_field(Num(lo=0.0, lo_open=True, unit="m"))
    h_surface: float | None = spec_field(Num(lo=0.0, lo_open=True, unit="m"))
    h_max_z: float | None = spec_field(Num(lo=0.0, lo_open=True, unit="m"))
    growth: float | None = spec_field(Num(lo=1.0, hi=2.0))
    fine_x: tuple[tuple[float, float], ...] | None = spec_field(INTERVALS)
    fine_y: tuple[tuple[float, float], ...] | None = spec_field(INTERVALS)
    depth: float | None = spec_field(Num(lo=0.0, lo_open=True, unit="m"))
    soil_extension: float | None = spec_field(Num(lo=0.0, unit="m"))

    _GEOMETRY = ("length", "x_range", "width", "y_range", "h_fine", "h_max", "h_surface", "h_max_z",
                 "growth", "fine_x", "fine_y")

    @classmethod
    def resolve_fields(cls, vals: dict, key: str, ctx: ParseContext) -> None:
        given = [k for k in cls._GEOMETRY if vals[k] is not None]
        for a, b in (("length", "x_range"), ("width", "y_range")):
            if vals[a] is not None and vals[b] is not None:
                ctx.fail(f"{key}.{a}", f"give only one of {key}.{a} and {key}.{b}")
        if vals["preset"] is None:
            if not given:
                vals["preset"] = "demo"
            else:
                for a, b in (("length", "x_range"), ("width", "y_range"), ("h_fine", None), ("h_max", None)):
                    if vals[a] is None and (b is None or vals[b] is None):
                        alt = f" (or {key}.{b})" if b else ""
                        ctx.fail(f"{key}.{a}", f"missing required key{alt}: a mesh without a preset needs it")
        if vals["preset"] is INVALID or not all(ok(vals[k]) for k in cls._GEOMETRY):
            return
        kw = _mesh_kwargs_from(vals)
        hf, hm = kw.get("h_fine"), kw.get("h_max")
        if hf is not None and hm is not None and hf > hm:
            ctx.fail(f"{key}.h_fine", f"h_fine = {hf!r} must not exceed h_max = {hm!r}")
        hs, hz = kw.get("h_surface"), kw.get("h_max_z")
        if hs is not None and hz is not None and hs > hz:
            ctx.fail(f"{key}.h_surface", f"h_surface = {hs!r} must not exceed h_max_z = {hz!r}")

    def mesh_kwargs(self) -> dict:
        """Keyword arguments for :func:`pavement.mesh.layered_mesh` (without the layers)."""
        return _mesh_kwargs_from({f.name: getattr(self, f.name) for f in dataclasses.fields(self)})

    def x_bounds(self) -> tuple[float, float]:
        """x-extent of the mesh [m]."""
        return _bounds(self.mesh_kwargs()["length"], centred=False)

    def y_bounds(self) -> tuple[float, float]:
        """y-extent of the mesh [m]."""
        return _bounds(self.mesh_kwargs()["width"], centred=True)


def _bounds(v: Any, centred: bool) -> tuple[float, float]:
    if isinstance(v, (tuple, list)):
        return (float(v[0]), float(v[1]))
    return (-0.5 * float(v), 0.5 * float(v)) if centred else (0.0, float(v))


def _mesh_kwargs_from(vals: Mapping[str, Any]) -> dict:
    from pavement.mesh import PRESETS

    kw: dict[str, Any] = {}
    if vals.get("preset") is not None:
        kw.update({k: v for k, v in PRESETS[vals["preset"]].items() if k not in ("thicknesses",)})
    if vals.get("length") is not None:
        kw["length"] = vals["length"]
    if vals.get("x_range") is not None:
        kw["length"] = tuple(vals["x_range"])
    if vals.get("width") is not None:
        kw["width"] = vals["width"]
    if vals.get("y_range") is not None:
        kw["width"] = tuple(vals["y_range"])
    for k in ("h_fine", "h_max", "h_surface", "h_max_z", "growth"):
        if vals.get(k) is not None:
            kw[k] = vals[k]
    for k in ("fine_x", "fine_y"):
        if vals.get(k) is not None:
            kw[k] = [tuple(iv) for iv in vals[k]]
    return kw


@dataclass(frozen=True)
class PavementConfig:
    """Pavement structure, damping, boundary and mesh."""

    layers_preset: str | None = spec_field(Choice(LAYER_PRESETS))
    layers: tuple[LayerConfig, ...] | None = spec_field(TableArray(LayerConfig, min_len=1))
    damping_ratio: float = spec_field(Num(lo=0.0, hi=1.0, hi_open=True), 0.02)
    damping_band: tuple[float, float] = spec_field(List(Num(lo=0.0, lo_open=True, unit="Hz"), length=2,
                                                 increasing=True), (2.0, 100.0))
    boundary: str = spec_field(Choice(("farfield", "absorbing", "fixed", "dashpots")), "farfield")
    mesh: MeshConfig = spec_field(Table(MeshConfig), MeshConfig(preset="demo"))
    damping: str = spec_field(Choice(("band", "rayleigh")), "band")
    damping_mechanisms: int = spec_field(Num(integer=True, lo=1, hi=8), 3)

    @classmethod
    def resolve_fields(cls, vals: dict, key: str, ctx: ParseContext) -> None:
        if vals["layers_preset"] is not None and vals["layers"] is not None:
            ctx.fail(f"{key}.layers_preset", f"give either {key}.layers_preset or [[{key}.layers]], not both")
        elif vals["layers_preset"] is None and vals["layers"] is None:
            vals["layers_preset"] = "table1"
        layers = vals["layers"]
        if layers is not None and layers is not INVALID:
            names = [ly.name for ly in layers]
            for i, n in enumerate(names):
                if n is not INVALID and names.index(n) != i:
                    ctx.fail(f"{key}.layers[{i}].name", f"duplicate layer name {n!r}")
            for i, ly in enumerate(layers[:-1]):
                if ly.thickness is None:
                    ctx.fail(f"{key}.layers[{i}].thickness",
                             "missing: only the last layer may omit its thickness (half-space)")
            if ok(vals["damping_ratio"]):
                vals["layers"] = tuple(
                    dataclasses.replace(ly, damping_ratio=vals["damping_ratio"]) if ly.damping_ratio is None else ly
                    for ly in layers
                )
        if vals["damping"] == "band":  # the mechanism fit's range (pavement.damping.band_mechanisms)
            if ok(vals["damping_ratio"]) and vals["damping_ratio"] > 0.25:
                ctx.fail(f"{key}.damping_ratio", f"= {vals['damping_ratio']!r}: band damping needs a ratio in [0, 0.25]")
            for i, ly in enumerate(vals["layers"] if ok(vals["layers"]) and vals["layers"] is not None else ()):
                if ly is not INVALID and ok(ly.damping_ratio) and ly.damping_ratio is not None and ly.damping_ratio > 0.25:
                    ctx.fail(f"{key}.layers[{i}].damping_ratio",
                             f"= {ly.damping_ratio!r}: band damping needs a ratio in [0, 0.25]")
        # depth / layers compatibility
        mesh = vals["mesh"]
        if mesh is INVALID or vals["layers"] is INVALID or vals["layers_preset"] is INVALID:
            return
        if vals["layers"] is not None and any(ly.thickness is None for ly in vals["layers"][:-1]):
            return
        try:
            _mesh_layers(_layer_tuples(vals["layers_preset"], vals["layers"]), mesh.depth)
        except ValueError as exc:
            ctx.fail(f"{key}.mesh.depth", str(exc))
            return
        kw = mesh.mesh_kwargs()
        hs = kw.get("h_surface", kw.get("h_fine"))
        thin = min(t for _, t in _mesh_layers(_layer_tuples(vals["layers_preset"], vals["layers"]), mesh.depth))
        if hs is not None and hs > thin:
            untouched = mesh.preset is not None and all(getattr(mesh, k) is None for k in MeshConfig._GEOMETRY)
            (logger.info if untouched else logger.warning)("%s.mesh: surface element size %g m exceeds the thinnest layer (%g m);"
                           " that layer gets a single element through its thickness", key, hs, thin)

    # ------------------------------------------------------------------ helpers for the solver
    def layer_list(self) -> tuple[LayerConfig, ...]:
        """The layers (from the preset or as given), damping ratios filled in."""
        return tuple(LayerConfig(**t) for t in _layer_tuples(self.layers_preset, self.layers, self.damping_ratio))

    def build_layers(self) -> tuple:
        """:class:`pavement.materials.Layer` objects with their damping, for the meshed layers only.

        ``damping = "band"``: elastic layers get :func:`pavement.damping.band_damped_layer`
        (``E`` is then the storage modulus at the band's centre); viscoelastic layers keep
        their own Prony series, which is their damping. ``"rayleigh"``: Rayleigh coefficients.
        """
        from pavement.damping import band_damped_layer, band_mechanisms
        from pavement.materials import Layer

        f1, f2 = self.damping_band
        meshed = dict(self.mesh_layers())
        out = []
        # one mechanism shape for all layers, scaled per layer: proportional series keep the solver's fused
        # form. Fitted at the geometric mean of the ratios (exact for one ratio; 0.005 and 0.05 together:
        # each within +-10 % of its own ratio over the band)
        ratios = [ly.damping_ratio for ly in self.layer_list() if ly.damping_ratio and not ly.prony]
        shape = (band_mechanisms(math.sqrt(min(ratios) * max(ratios)), f1, f2, self.damping_mechanisms)
                 if ratios else None)
        for ly in self.layer_list():
            if ly.name not in meshed:
                continue
            layer = Layer(ly.name, meshed[ly.name], E=ly.E, E_static=ly.E_static, nu=ly.nu, rho=ly.rho,
                          prony=tuple(ly.prony or ()))
            if not ly.damping_ratio:
                out.append(layer)
            elif self.damping == "rayleigh":
                out.append(layer.with_damping_ratio(ly.damping_ratio, f1, f2))
            elif layer.prony:
                logger.info("layer %r: viscoelastic, no band damping added (its Prony series is its damping)", ly.name)
                out.append(layer)
            else:
                out.append(band_damped_layer(layer, ly.damping_ratio, f1, f2, shape=shape))
        return tuple(out)

    def soil_extension(self) -> float:
        """Thickness [m] of the natural-soil extension below the finite layers (0 when none).

        ``mesh.soil_extension`` if given; with ``boundary = "farfield"``, no ``mesh.depth`` and a
        half-space last layer it defaults to the depth of the finite layers (Table 1: 2.69 m more,
        a 5.38 m deep box): the infinite elements are accurate once the box bottom is about a
        wheelbase below the load (Model 1, whole truck: -7 to -13 % against layered theory at
        2.69 m, -1.9 to -3.4 % at 5.38 m, -1.8 to -2.1 % at 8 m).
        """
        lt = _layer_tuples(self.layers_preset, self.layers)
        if self.mesh.depth is not None or lt[-1]["thickness"] is not None:
            return 0.0
        if self.mesh.soil_extension is not None:
            return float(self.mesh.soil_extension)
        if self.boundary == "farfield":
            return float(sum(d["thickness"] for d in lt if d["thickness"] is not None))
        return 0.0

    def mesh_layers(self) -> tuple[tuple[str, float], ...]:
        """``(name, thickness)`` of the layers as meshed (truncated by / filled to ``mesh.depth``) [m]."""
        lt = _layer_tuples(self.layers_preset, self.layers)
        depth = self.mesh.depth
        ext = self.soil_extension()
        if ext > 0:
            depth = sum(d["thickness"] for d in lt if d["thickness"] is not None) + ext
        return _mesh_layers(lt, depth)

    @property
    def depth(self) -> float:
        """Depth of the meshed box [m]."""
        return float(sum(t for _, t in self.mesh_layers()))

    def plane_z(self, plane: str) -> float:
        """z [m] of a named plane: ``"surface"``, ``"<layer>_top"`` or ``"<layer>_bottom"``."""
        z = _plane_table(self.mesh_layers())
        if plane not in z:
            raise ValueError(f"plane {plane!r} unknown; choose one of {sorted(z)}")
        return z[plane]

    def layer_interval(self, name: str) -> tuple[float, float]:
        """``(z_bottom, z_top)`` of a meshed layer [m]."""
        return (self.plane_z(f"{name}_bottom"), self.plane_z(f"{name}_top"))

    def build_mesh(self):
        """The :class:`pavement.mesh.LayeredMesh` of this configuration."""
        from pavement.mesh import layered_mesh

        ml = self.mesh_layers()
        kw = self.mesh.mesh_kwargs()
        ext = self.soil_extension()
        if ext > 0:
            kw["extension_from"] = float(sum(t for _, t in ml)) - ext
        return layered_mesh(thicknesses=[t for _, t in ml], layer_names=[n for n, _ in ml], **kw)


def _table1_tuples(preset: str = "table1") -> list[dict]:
    from pavement.materials import table1_layers, table1_viscoelastic_layers

    layers = table1_viscoelastic_layers() if preset == "table1_viscoelastic" else table1_layers()
    return [dict(name=ly.name, thickness=ly.thickness, E=ly.E, E_static=ly.E_static, nu=ly.nu, rho=ly.rho,
                 prony=ly.prony) for ly in layers]


def _layer_tuples(preset: str | None, layers: tuple[LayerConfig, ...] | None,
                  damping_ratio: float | None = None) -> list[dict]:
    if layers is not None:
        return [dict(name=ly.name, thickness=ly.thickness, E=ly.E, E_static=ly.E_static, nu=ly.nu, rho=ly.rho,
                     damping_ratio=ly.damping_ratio if ly.damping_ratio is not None else damping_ratio,
                     prony=ly.prony)
                for ly in layers]
    out = _table1_tuples(preset or "table1")
    for d in out:
        d["damping_ratio"] = damping_ratio
    return out


def _mesh_layers(layers: list[dict], depth: float | None) -> tuple[tuple[str, float], ...]:
    finite = sum(d["thickness"] for d in layers if d["thickness"] is not None)
    half = layers[-1]["thickness"] is None
    if depth is None:
        if finite <= 0:
            raise ValueError("the only layer is a half-space: give pavement.mesh.depth")
        depth = finite
    if depth > finite * (1 + 1e-12) and not half:
        raise ValueError(f"depth = {depth!r} m exceeds the total thickness {finite:g} m of the layers;"
                         " omit the last layer's thickness to make it a half-space")
    out, acc = [], 0.0
    for d in layers:
        t = d["thickness"] if d["thickness"] is not None else math.inf
        take = min(t, depth - acc)
        if take > 1e-9 * max(depth, 1.0):
            out.append((d["name"], float(take)))
            acc += take
    return tuple(out)


def _plane_table(mesh_layers: Sequence[tuple[str, float]]) -> dict[str, float]:
    z = {"surface": 0.0}
    top = 0.0
    for name, t in mesh_layers:
        z[f"{name}_top"] = top
        top -= t
        z[f"{name}_bottom"] = top
    return z


# =========================================================================== solver, vehicle
@dataclass(frozen=True)
class WindowConfig:
    """Moving active window (:mod:`pavement.window`): the explicit solver computes only around the vehicle."""

    ahead: float = spec_field(Num(lo=0.0, lo_open=True, unit="m"), required=True,
                              doc="length kept ahead of the front-most contact [m] (> 0)")
    behind: float = spec_field(Num(lo=0.0, lo_open=True, unit="m"), required=True,
                               doc="length kept behind the rear-most contact [m] (> 0)")


@dataclass(frozen=True)
class SolverConfig:
    """Explicit pavement solver."""

    dt: float = spec_field(Num(lo=0.0, unit="s"), 0.0)
    safety: float = spec_field(Num(lo=0.0, hi=1.0, lo_open=True), 0.9)
    threads: int = spec_field(Num(integer=True, lo=0), 0)
    formulation: str = spec_field(Choice(("incompatible", "full")), "incompatible")
    energy_every: int = spec_field(Num(integer=True, lo=0), 100)
    health_every: int = spec_field(Num(integer=True, lo=0), 100)
    dt_estimate: str = spec_field(Choice(("element", "global")), "element")
    subcycling: str = spec_field(Choice(("off", "auto")), "off")
    max_ratio: int = spec_field(Num(integer=True, lo=1, hi=64), 4)
    window: WindowConfig | None = spec_field(Table(WindowConfig))


@dataclass(frozen=True)
class TyreConfig:
    """Contact patch model (maps onto :class:`cosim.tyre.PatchModel`; ``patch_shape`` is its ``shape``)."""

    patch_shape: str = spec_field(Choice(("rectangle", "ellipse")), "rectangle")
    length_rule: str = spec_field(Choice(("ratio", "width", "paper", "paper_sqrt")), "ratio")
    aspect: float = spec_field(Num(lo=0.05, hi=20.0), 0.8712 / 0.6)
    profile: str = spec_field(Choice(("uniform", "bowl")), "uniform")
    bowl_peak_ratio: float = spec_field(Num(lo=1.0, hi=20.0), 2.0 / 0.7)
    bowl_radius: float = spec_field(Num(lo=0.0, hi=1.0, lo_open=True), 0.25)
    rolling_resistance: float = spec_field(Num(lo=0.0, hi=0.1), 0.008,
                                           doc="rolling-resistance coefficient f_r of the tyres [-] (cosim.tyre)")


_VARNAME = Str()


@dataclass(frozen=True)
class FmuContactConfig:
    """One contact point of an FMU vehicle and the FMU variables that serve it."""

    name: str = spec_field(Str(identifier=True), required=True, doc="contact name")
    x_offset: float = spec_field(Num(unit="m"), required=True, doc="longitudinal offset from the reference point [m]")
    y_offset: float = spec_field(Num(unit="m"), required=True, doc="lateral offset from the reference point [m]")
    input_z: str | None = spec_field(_VARNAME)
    input_vz: str | None = spec_field(_VARNAME)
    output_force: str | None = spec_field(_VARNAME)
    input_force: str | None = spec_field(_VARNAME)
    output_z: str | None = spec_field(_VARNAME)
    output_vz: str | None = spec_field(_VARNAME)
    z_offset: float = spec_field(Num(lo=-1e3, hi=1e3, unit="m"), 0.0)
    stiffness: float | None = spec_field(Num(lo=0.0, lo_open=True, unit="N/m"))
    damping: float | None = spec_field(Num(lo=0.0, unit="N s/m"))
    pressure: float = spec_field(Num(lo=0.0, lo_open=True, unit="Pa"), 0.7e6)
    width: float = spec_field(Num(lo=0.0, lo_open=True, unit="m"), 0.22)


_CONTACT_KEYS = {
    "motion": (("input_z", "output_force"), ("input_vz",), ("input_force", "output_z", "output_vz",
                                                            "stiffness", "damping")),
    "force": (("input_force", "output_z", "stiffness", "damping"), ("output_vz",),
              ("input_z", "input_vz", "output_force")),
}


def _option_spec(o: Option) -> Spec:
    """The scenario spec of one FMU-vehicle option (:data:`vehicle_models.fmu_options.FMU_OPTIONS`)."""
    if o.kind == "choice":
        return Choice(o.choices)
    if o.kind == "bool":
        return Bool()
    if o.kind == "str":
        return Str()
    return Num(integer=o.kind == "int", lo=o.lo, hi=o.hi, lo_open=o.lo_open, hi_open=o.hi_open, unit=o.unit)


#: the [vehicle.fmu] keys of the FMU-vehicle options, built from their one definition
FmuOptionsConfig = dataclasses.make_dataclass(
    "FmuOptionsConfig",
    [(o.name, Any, spec_field(_option_spec(o), o.default, doc=o.doc)) for o in FMU_OPTIONS],
    frozen=True,
)
FmuOptionsConfig.__module__ = __name__
FmuOptionsConfig.__doc__ = "The FMU-vehicle options of ``[vehicle.fmu]`` (:data:`vehicle_models.fmu_options.FMU_OPTIONS`)."


@dataclass(frozen=True)
class FmuConfig(FmuOptionsConfig):
    """A co-simulation or model-exchange FMU vehicle (:mod:`vehicle_models.fmu_vehicle`).

    Its own fields plus the options of :class:`FmuOptionsConfig`; :meth:`vehicle_options`
    gives those as the keyword arguments of :class:`~vehicle_models.fmu_vehicle.FmuVehicle`.
    """

    path: Path = spec_field(File(), required=True, doc="path to the .fmu file")
    causality: str = spec_field(Choice(("motion", "force")), "motion")
    isolate: bool = spec_field(Bool(), True, doc="run the FMU in a worker process (vehicle_models.fmu_worker)")
    reference_offset_x: float = spec_field(Num(unit="m"), 0.0)
    reference_offset_y: float = spec_field(Num(unit="m"), 0.0)
    start_values: tuple[tuple[str, Any], ...] = spec_field(Map(Scalar(), identifier_keys=False), ())
    outputs: tuple[tuple[str, str], ...] = spec_field(Map(_VARNAME), ())
    contacts: tuple[FmuContactConfig, ...] = spec_field(TableArray(FmuContactConfig, min_len=1), required=True,
                                                doc="[[vehicle.fmu.contacts]] entries")

    def vehicle_options(self) -> dict[str, Any]:
        """``{option: value}`` of every FMU-vehicle option (``None``: derived at run time)."""
        return {name: getattr(self, name) for name in OPTION_NAMES}

    @classmethod
    def resolve_fields(cls, vals: dict, key: str, ctx: ParseContext) -> None:
        contacts, caus = vals["contacts"], vals["causality"]
        if contacts is INVALID or contacts is None:
            return
        names = [c.name for c in contacts]
        for i, n in enumerate(names):
            if names.index(n) != i:
                ctx.fail(f"{key}.contacts[{i}].name", f"duplicate contact name {n!r}")
        if caus is INVALID:
            return
        need, _optional, forbid = _CONTACT_KEYS[caus]
        for i, c in enumerate(contacts):
            for k in need:
                if getattr(c, k) is None:
                    ctx.fail(f"{key}.contacts[{i}].{k}", f"missing required key for causality {caus!r}")
            for k in forbid:
                if getattr(c, k) is not None:
                    ctx.fail(f"{key}.contacts[{i}].{k}", f"not used with causality {caus!r}; remove it")


@dataclass(frozen=True)
class VehicleConfig:
    """The vehicle: an Exudyn model, an FMU or the NumPy quarter car."""

    kind: str = spec_field(Choice(("exudyn", "fmu", "quarter_car")), "exudyn")
    model: str | None = spec_field(Choice(("truck", "half_truck", "quarter_car")))
    preset: str = spec_field(Choice(VEHICLE_PRESETS), "eq1168g1")
    load: str = spec_field(Choice(("standard", "overload")), "standard")
    params: tuple[tuple[str, float], ...] = spec_field(Map(Num(), identifier_keys=False), ())  # dotted names: "rear.tyre.stiffness"
    fmu: FmuConfig | None = spec_field(Table(FmuConfig))
    tyre: TyreConfig = spec_field(Table(TyreConfig), TyreConfig())

    @classmethod
    def resolve_fields(cls, vals: dict, key: str, ctx: ParseContext) -> None:
        kind = vals["kind"]
        if kind is INVALID:
            return
        if vals["model"] is None:
            vals["model"] = "quarter_car" if kind == "quarter_car" else "truck"
        elif kind == "quarter_car" and vals["model"] not in ("quarter_car", INVALID):
            ctx.fail(f"{key}.model", f"{key}.kind = 'quarter_car' needs model = 'quarter_car' (or no model),"
                                     f" got {vals['model']!r}")
        if kind == "fmu" and vals["fmu"] is None:
            ctx.fail(f"{key}.fmu", f"missing required table [{key}.fmu] for {key}.kind = 'fmu'")
        if kind != "fmu" and vals["fmu"] is not None:
            ctx.fail(f"{key}.fmu", f"[{key}.fmu] is given but {key}.kind = {kind!r}; set kind = 'fmu' or remove it")

    def params_dict(self) -> dict[str, float]:
        """The parameter overrides as a dict."""
        return dict(self.params)


# =========================================================================== run and the rest
_PROFILE_ROWS = List(List(Num(lo=0.0), length=2), min_len=2)
MAX_ACCELERATION = 9.81
"""Largest |dv/dt| of a speed profile [m/s^2]: 1 g, about the tyre-road friction limit (dry asphalt)."""
_SPEED_KEYS = ("speed", "speed_kmh", "speed_profile", "speed_profile_kmh")


@dataclass(frozen=True)
class RunConfig:
    """Travel: speed (constant or a profile), how long, where the vehicle starts."""

    speed: float | None = spec_field(Num(lo=0.0, unit="m/s"))
    speed_kmh: float | None = spec_field(Num(lo=0.0, unit="km/h"))
    speed_profile: tuple[tuple[float, float], ...] | None = spec_field(
        _PROFILE_ROWS, doc="[[t, v], ...] speed breakpoints [s], [m/s]: t from 0, increasing; v >= 0")
    speed_profile_kmh: tuple[tuple[float, float], ...] | None = spec_field(
        _PROFILE_ROWS, doc="[[t, v], ...] speed breakpoints [s], [km/h]")
    duration: float | None = spec_field(Num(lo=0.0, lo_open=True, unit="s"))
    distance: float | None = spec_field(Num(lo=0.0, lo_open=True, unit="m"))
    x_start: float = spec_field(Num(unit="m"), 0.0)
    lateral_offset: float = spec_field(Num(unit="m"), 0.0)
    approach: float = spec_field(Num(lo=0.0, unit="m"), 0.0)
    max_hours: float = spec_field(Num(lo=0.0, lo_open=True, unit="h"), 24.0,
                                  doc="refuse runs whose estimated wall time exceeds this [h] (cosim.runner.check_wall_time)")

    @classmethod
    def resolve_fields(cls, vals: dict, key: str, ctx: ParseContext) -> None:
        given = [k for k in _SPEED_KEYS if vals[k] is not None]
        if not given:
            ctx.fail(f"{key}.speed", f"missing required key: give the speed as {key}.speed, {key}.speed_kmh,"
                                     f" {key}.speed_profile or {key}.speed_profile_kmh")
        elif len(given) > 1:
            ctx.fail(f"{key}.{given[0]}", f"give only one of {' and '.join(f'{key}.{k}' for k in given)}"
                                          f" (the speed is one of {', '.join(f'{key}.{k}' for k in _SPEED_KEYS)})")
        exactly_one(vals, "duration", "distance", key, ctx, "the length of the run")
        if len(given) != 1 or INVALID in (vals[given[0]], vals["duration"], vals["distance"]):
            return
        sk = given[0]
        if sk.startswith("speed_profile"):
            from vehicle_models.travel import SpeedProfile

            scale = 1.0 if sk == "speed_profile" else 1.0 / 3.6
            try:
                prof = SpeedProfile([r[0] for r in vals[sk]], [r[1] * scale for r in vals[sk]])
            except ValueError as exc:
                ctx.fail(f"{key}.{sk}", f"{key}.{sk}: {exc}")
                return
            a_max = max(abs(a) for a in prof.accelerations)
            if a_max > MAX_ACCELERATION:
                k = max(range(len(prof.accelerations)), key=lambda i: abs(prof.accelerations[i]))
                ctx.fail(f"{key}.{sk}", f"{key}.{sk}: the acceleration {prof.accelerations[k]:.4g} m/s^2 between"
                                        f" t = {prof.times[k]:g} and {prof.times[k + 1]:g} s exceeds what tyre-road"
                                        f" friction can carry, |a| <= {MAX_ACCELERATION:g} m/s^2 (1 g)")
                return
            dur, dist = vals["duration"], vals["distance"]
            if dist is not None:
                try:
                    dur = prof.time_at_distance(dist)
                except ValueError as exc:
                    ctx.fail(f"{key}.distance", f"{key}.distance = {dist:g} m: {exc} (see {key}.{sk})")
                    return
            if dur > prof.end_time * (1.0 + 1e-12):
                what = f"{key}.duration = {dur:g} s" if vals["duration"] is not None else \
                    f"{key}.distance = {dist:g} m takes {dur:.6g} s and"
                ctx.fail(f"{key}.{sk}", f"{what} runs past the last breakpoint of {key}.{sk} (t = {prof.end_time:g} s);"
                                        f" extend the profile to cover the run")
            return
        v = vals[sk]
        if vals["distance"] is not None and v <= 0:
            ctx.fail(f"{key}.distance", f"{key}.distance needs {key}.{sk} > 0, got {v!r}"
                                        f" (give {key}.duration for a vehicle at rest)")
        if vals["speed"] is not None and vals["speed"] > 50.0:
            logger.warning("%s.speed = %g m/s (%g km/h): did you mean speed_kmh?", key, vals["speed"],
                           vals["speed"] * 3.6)

    def profile(self):
        """The speed profile (:class:`vehicle_models.travel.SpeedProfile`, in m/s), or None at constant speed."""
        from vehicle_models.travel import SpeedProfile

        if self.speed_profile is not None:
            return SpeedProfile.from_pairs(self.speed_profile)
        if self.speed_profile_kmh is not None:
            return SpeedProfile([r[0] for r in self.speed_profile_kmh], [r[1] / 3.6 for r in self.speed_profile_kmh])
        return None

    @property
    def speed_ms(self) -> float:
        """Speed [m/s] (with a speed profile: the speed at t = 0)."""
        prof = self.profile()
        if prof is not None:
            return prof.speed(0.0)
        return float(self.speed) if self.speed is not None else float(self.speed_kmh) / 3.6

    @property
    def duration_s(self) -> float:
        """Duration of the dynamic run [s]."""
        if self.duration is not None:
            return float(self.duration)
        prof = self.profile()
        if prof is not None:
            return prof.time_at_distance(float(self.distance))
        return float(self.distance) / self.speed_ms


@dataclass(frozen=True)
class RoadConfig:
    """Road roughness (ISO 8608 classes) on top of the pavement surface."""

    roughness: str = spec_field(Choice(ROUGHNESS_CLASSES), "none")
    seed: int = spec_field(Num(integer=True, lo=0), 0)
    tracks: str = spec_field(Choice(TRACK_MODES), "coherent",
                             doc="right wheel track vs the left: isotropic coherence, independent, identical")
    track_width: float = spec_field(Num(lo=0.0, hi=10.0), 0.0,
                                    doc="distance between the wheel tracks [m]; 0: the vehicle's own track")


@dataclass(frozen=True)
class StaticConfig:
    """Coupled static equilibrium used as the initial state."""

    enabled: bool = spec_field(Bool(), True)
    tolerance: float = spec_field(Num(lo=0.0, hi=1.0, lo_open=True, hi_open=True), 1e-6)
    max_iterations: int = spec_field(Num(integer=True, lo=1), 20)


@dataclass(frozen=True)
class ProbeConfig:
    """A point where one quantity is recorded every sample."""

    name: str = spec_field(Str(identifier=True), required=True, doc="probe name")
    x: float = spec_field(Num(unit="m"), required=True, doc="x [m]")
    y: float = spec_field(Num(unit="m"), required=True, doc="y [m]")
    z: float = spec_field(Num(hi=0.0, unit="m"), 0.0)
    quantity: str = spec_field(Choice(PROBE_QUANTITIES), required=True, doc=f"one of {list(PROBE_QUANTITIES)}")
    layer: str | None = spec_field(Str(identifier=True))


@dataclass(frozen=True)
class OutputConfig:
    """What is written and how often."""

    sample_every: int = spec_field(Num(integer=True, lo=1), 10)
    snapshot_times: tuple[float, ...] = spec_field(List(Num(lo=0.0, unit="s"), unique=True), ())
    snapshot_planes: tuple[str, ...] = spec_field(List(Str(identifier=True), unique=True), ("surface",))
    snapshot_fields: tuple[str, ...] = spec_field(List(Choice(PROBE_QUANTITIES), unique=True), ("uz", "sxz"))
    vtk: bool = spec_field(Bool(), False)
    flush_seconds: float = spec_field(Num(lo=0.0, lo_open=True, unit="s"), 5.0)


@dataclass(frozen=True)
class CheckpointConfig:
    """Periodic restart files (``cosim resume``)."""

    every: int = spec_field(Num(integer=True, lo=0), 0)
    keep: int = spec_field(Num(integer=True, lo=1), 2)


COUPLING_MODES = ("direct", "one_way")


@dataclass(frozen=True)
class CouplingConfig:
    """How vehicle and pavement are coupled: ``"direct"`` (every step) or ``"one_way"`` (forces replayed)."""

    mode: str = spec_field(Choice(COUPLING_MODES), "direct")


@dataclass(frozen=True)
class Scenario:
    """A complete, validated scenario (see the module docstring for the schema)."""

    title: str = spec_field(Str(nonempty=False), "")
    pavement: PavementConfig = spec_field(Table(PavementConfig), PavementConfig(layers_preset="table1"))
    solver: SolverConfig = spec_field(Table(SolverConfig), SolverConfig())
    vehicle: VehicleConfig = spec_field(Table(VehicleConfig), VehicleConfig(model="truck"))
    run: RunConfig = spec_field(Table(RunConfig), required=True, doc="[run] with speed and duration")
    road: RoadConfig = spec_field(Table(RoadConfig), RoadConfig())
    static: StaticConfig = spec_field(Table(StaticConfig), StaticConfig())
    probes: tuple[ProbeConfig, ...] = spec_field(TableArray(ProbeConfig), ())
    output: OutputConfig = spec_field(Table(OutputConfig), OutputConfig())
    checkpoint: CheckpointConfig = spec_field(Table(CheckpointConfig), CheckpointConfig())
    coupling: CouplingConfig = spec_field(Table(CouplingConfig), CouplingConfig())

    @property
    def speed_ms(self) -> float:
        """Travel speed [m/s]."""
        return self.run.speed_ms

    @property
    def duration_s(self) -> float:
        """Duration of the dynamic run [s]."""
        return self.run.duration_s

    @classmethod
    def resolve_fields(cls, vals: dict, key: str, ctx: ParseContext) -> None:
        pav, probes, out, run = vals["pavement"], vals["probes"], vals["output"], vals["run"]
        planes: dict[str, float] | None = None
        layers_z: dict[str, tuple[float, float]] = {}
        if pav is not INVALID:
            try:
                ml = pav.mesh_layers()
            except (ValueError, TypeError, AttributeError):
                ml = None
            if ml is not None:
                planes = _plane_table(ml)
                layers_z = {n: (planes[f"{n}_bottom"], planes[f"{n}_top"]) for n, _ in ml}
        # probes
        if probes is not INVALID:
            names = [p.name for p in probes]
            for i, p in enumerate(probes):
                k = f"probes[{i}]"
                if names.index(p.name) != i:
                    ctx.fail(f"{k}.name", f"duplicate probe name {p.name!r}")
                if pav is INVALID or planes is None:
                    continue
                try:
                    xb, yb = pav.mesh.x_bounds(), pav.mesh.y_bounds()
                except (KeyError, TypeError, ValueError):
                    continue
                if not xb[0] <= p.x <= xb[1]:
                    ctx.error(f"{k}.x", p.x, f"must lie inside the mesh, x in [{xb[0]:g}, {xb[1]:g}] m")
                if not yb[0] <= p.y <= yb[1]:
                    ctx.error(f"{k}.y", p.y, f"must lie inside the mesh, y in [{yb[0]:g}, {yb[1]:g}] m")
                depth = -min(planes.values())
                if p.z < -depth - 1e-12:
                    ctx.error(f"{k}.z", p.z, f"must lie inside the mesh, z in [{-depth:g}, 0] m")
                if p.layer is not None:
                    if p.layer not in layers_z:
                        ctx.error(f"{k}.layer", p.layer,
                                  f"not a meshed layer; choose one of {list(layers_z)}{suggest(p.layer, list(layers_z))}")
                    else:
                        lo, hi = layers_z[p.layer]
                        if not lo - 1e-12 <= p.z <= hi + 1e-12:
                            ctx.error(f"{k}.z", p.z, f"must lie in layer {p.layer!r}, z in [{lo:g}, {hi:g}] m")
        # output
        if out is not INVALID:
            if out.vtk and not out.snapshot_times:
                ctx.error("output.vtk", True, "writes the fields at output.snapshot_times, which is empty; give the"
                          " times [s] of the fields, e.g. snapshot_times = [0.1, 0.2]")
            if planes is not None:
                for i, pl in enumerate(out.snapshot_planes):
                    if pl not in planes:
                        ctx.error(f"output.snapshot_planes[{i}]", pl,
                                  f"unknown plane; choose 'surface', '<layer>_top' or '<layer>_bottom'"
                                  f" with a meshed layer{suggest(pl, list(planes))}")
            if run is not INVALID:
                try:
                    dur = run.duration_s
                except (TypeError, ZeroDivisionError):
                    dur = None
                if dur is not None:
                    for i, t in enumerate(out.snapshot_times):
                        if t > dur * (1 + 1e-12):
                            ctx.error(f"output.snapshot_times[{i}]", t, f"must lie within the run, [0, {dur:g}] s")


# =========================================================================== loading
def scenario_from_dict(data: Mapping[str, Any], base_dir: str | os.PathLike | None = None,
                       *, source: str = "scenario") -> Scenario:
    """Validate a scenario given as a (TOML-like) dict.

    Parameters
    ----------
    data : mapping
        The parsed TOML document.
    base_dir : path, optional
        Folder against which relative file paths are resolved (default: the
        current directory).
    source : str
        Name used in error messages.

    Raises
    ------
    ScenarioError
        Listing every problem found.
    """
    ctx = ParseContext(Path(base_dir) if base_dir is not None else Path.cwd())
    s = parse_dataclass(Scenario, data, "", ctx)
    if ctx.errors:
        raise ScenarioError(ctx.errors, source)
    return s


def load_scenario(path: str | os.PathLike | Mapping[str, Any]) -> Scenario:
    """Load and validate a scenario TOML file (or a dict, resolved against the current directory)."""
    if isinstance(path, Mapping):
        return scenario_from_dict(path)
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError([f"cannot read the scenario file: {exc.strerror or exc}"], str(p)) from None
    except UnicodeDecodeError as exc:
        raise ScenarioError([f"the scenario file is not UTF-8 text: {exc}"], str(p)) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError([f"TOML syntax error: {exc}"], str(p)) from None
    return scenario_from_dict(data, p.resolve().parent, source=str(p))


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped in :mod:`cosim.scenarios`."""
    from importlib import resources

    return sorted(r.name[:-5] for r in resources.files("cosim.scenarios").iterdir() if r.name.endswith(".toml"))


def load_builtin(name: str = "demo") -> Scenario:
    """A built-in scenario by name (``"demo"``: EQ1168G1 at 60 km/h on the paper's pavement)."""
    from importlib import resources

    names = builtin_scenarios()
    if name not in names:
        raise ValueError(f"built-in scenario {name!r} unknown; choose one of {names}{suggest(name, names)}")
    res = resources.files("cosim.scenarios") / f"{name}.toml"
    with resources.as_file(res) as p:
        return load_scenario(p)


def scenario_to_dict(s: Scenario) -> dict:
    """The resolved scenario as a TOML-like dict (``None`` values omitted; paths as strings)."""
    return dump_dataclass(s)


def override(s: Scenario, changes: Mapping[str, Any], base_dir: str | os.PathLike | None = None) -> Scenario:
    """A re-validated copy with dotted keys changed, e.g. ``{"run.speed_kmh": 80, "run.speed": None}``.

    A value ``None`` removes the key (back to its default). Array-of-table
    entries are addressed as ``probes[0].x``.
    """
    d = scenario_to_dict(s)
    for dotted, value in changes.items():
        parts = re.findall(r"[^.\[\]]+|\[\d+\]", dotted)
        node: Any = d
        try:
            for p in parts[:-1]:
                node = node[int(p[1:-1])] if p.startswith("[") else node.setdefault(p, {})
            last = parts[-1]
            if last.startswith("["):
                node[int(last[1:-1])] = value
            elif value is None:
                node.pop(last, None)
            else:
                node[last] = value
        except (IndexError, TypeError, AttributeError, KeyError):
            raise ScenarioError([f"{dotted}: cannot set this key (no such table or entry)"], "override") from None
    return scenario_from_dict(d, base_dir, source="override")


def dump_toml(s: Scenario | Mapping[str, Any]) -> str:
    """The resolved scenario as TOML text (``load_scenario`` of it gives back an equal scenario).

    Handles the types a scenario holds: str, int, float, bool, arrays, tables
    and arrays of tables.
    """
    return dump_table(scenario_to_dict(s) if isinstance(s, Scenario) else dict(s))


def save_resolved(s: Scenario, path: str | os.PathLike) -> Path:
    """Write the resolved scenario as TOML (e.g. ``<out>/scenario.toml`` next to the results); returns the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    header = ("# Resolved scenario (every default filled in), written by vpcosim.\n"
              f"# Fingerprint (sha256 of the text below): {scenario_fingerprint(s)}\n")
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text(header + dump_toml(s), encoding="utf-8")
    os.replace(tmp, p)
    return p


def scenario_fingerprint(s: Scenario) -> str:
    """SHA-256 (hex) of :func:`dump_toml`: equal scenarios, equal fingerprints (for resume checks)."""
    return hashlib.sha256(dump_toml(s).encode("utf-8")).hexdigest()
