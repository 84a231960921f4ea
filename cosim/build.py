"""From a validated scenario to running objects, with every check done before long work.

:func:`build_simulation` turns a :class:`~cosim.config.Scenario` into the mesh,
the explicit pavement solver, the vehicle, the coupling and the probes, after
checking what a scenario file alone cannot know: that the mesh fits in memory,
that every tyre stays on the modelled road for the whole run, that a user time
step is below the stable one. Each problem is a :class:`~cosim.config.ScenarioError`
naming the scenario key.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim.config import Scenario, ScenarioError
from pavement.runtime import available_memory

logger = logging.getLogger(__name__)

__all__ = ["Simulation", "StaticStart", "OutputPlan", "plane_layer", "build_simulation", "build_vehicle", "apply_param_overrides",
           "available_memory", "static_solver", "track_width", "pavement_fields"]

#: lateral clearance between a tyre's edge and the mesh side [m]
SIDE_MARGIN = 0.3


def apply_param_overrides(params, overrides: dict[str, float], key: str = "vehicle.params"):
    """Copy of a (nested) frozen parameter dataclass with dotted-name overrides.

    ``{"front.spring_stiffness": 5e5, "rear.tyre.stiffness": 1.2e6}``; unknown
    names raise :class:`ScenarioError` listing the valid ones, and the
    dataclasses' own range checks apply.
    """
    def names(obj, prefix=""):
        out = []
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if dataclasses.is_dataclass(v):
                out += names(v, f"{prefix}{f.name}.")
            elif isinstance(v, (int, float)) and not isinstance(v, bool):
                out.append(f"{prefix}{f.name}")
        return out

    valid = names(params)
    errors = []
    for name in overrides:
        if name not in valid:
            import difflib

            close = difflib.get_close_matches(name, valid, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            errors.append(f"{key}.{name}: unknown vehicle parameter{hint}; valid: {', '.join(valid)}")
    if errors:
        raise ScenarioError(errors, "scenario")

    def setp(obj, parts, value):
        if len(parts) == 1:
            return dataclasses.replace(obj, **{parts[0]: value})
        child = getattr(obj, parts[0])
        return dataclasses.replace(obj, **{parts[0]: setp(child, parts[1:], value)})

    out = params
    for name, value in overrides.items():
        try:
            out = setp(out, name.split("."), float(value))
        except ValueError as exc:
            raise ScenarioError([f"{key}.{name}: {exc}"], "scenario") from None
    return out


def check_fmu_start_values(fc) -> None:
    """Refuse ``[vehicle.fmu.start_values]`` outside the FMU's min/max or our mapped parameter ranges.

    Raises
    ------
    ScenarioError
        One entry per value, keyed ``vehicle.fmu.start_values."<variable>"``, with the allowed range.
    """
    from vehicle_models.fmu_description import open_model_description
    from vehicle_models.fmu_ranges import start_value_problems

    if not fc.start_values:
        return
    _, md = open_model_description(fc.path)
    problems = start_value_problems(md, dict(fc.start_values), [c.name for c in fc.contacts])
    if problems:
        raise ScenarioError([f'vehicle.fmu.start_values."{name}": {msg}' for name, msg in problems], "scenario")


def build_vehicle(scn: Scenario):
    """The vehicle of a scenario (Exudyn, FMU or NumPy quarter car)."""
    vc = scn.vehicle
    speed = scn.speed_ms
    prof = scn.run.profile()  # None at constant speed
    x0 = scn.run.x_start
    y0 = scn.run.lateral_offset
    if vc.kind == "fmu":
        # the scenario schema validated [vehicle.fmu] already: build the adapter from the typed table
        from vehicle_models.fmu_vehicle import ContactMap, FmuVehicle
        from vehicle_models.fmu_worker import IsolatedFmuVehicle

        fc = vc.fmu
        check_fmu_start_values(fc)
        if prof is not None and any(a != 0.0 for a in prof.accelerations):
            logger.warning("vehicle.kind = 'fmu': an FMU has no longitudinal-force or acceleration input, so the"
                           " braking/traction of run.%s gives it no pitch load (its tyres still load the pavement"
                           " in shear)", "speed_profile" if scn.run.speed_profile is not None else "speed_profile_kmh")
        contacts = [ContactMap(**{k: v for k, v in dataclasses.asdict(c).items() if v is not None}) for c in fc.contacts]
        make = IsolatedFmuVehicle if fc.isolate else FmuVehicle  # isolate: the FMU runs in a worker process
        return make(fc.path, causality=fc.causality, contacts=contacts, outputs=dict(fc.outputs),
                    start_values=dict(fc.start_values), speed=speed, x0=x0 + fc.reference_offset_x,
                    y0=y0 + fc.reference_offset_y, speed_profile=prof, **fc.vehicle_options())
    from vehicle_models import params as P

    if vc.model == "quarter_car" or vc.kind == "quarter_car":
        params = apply_param_overrides(P.quarter_car_default(), vc.params_dict())
        if vc.kind == "quarter_car":
            from vehicle_models.quarter_car import QuarterCar

            return QuarterCar(params, speed=speed, x0=x0, y0=y0, speed_profile=prof)
        from vehicle_models.exudyn_vehicle import ExudynQuarterCar

        return ExudynQuarterCar(params, speed=speed, x0=x0, y0=y0, speed_profile=prof)
    if vc.model == "half_truck":
        from vehicle_models.exudyn_vehicle import ExudynHalfTruck

        params = apply_param_overrides(P.half_truck(vc.load), vc.params_dict())
        return ExudynHalfTruck(params, speed=speed, x0=x0, y0=y0, speed_profile=prof)
    from vehicle_models.exudyn_vehicle import ExudynTruck

    params = apply_param_overrides(P.eq1168g1(vc.load), vc.params_dict())
    return ExudynTruck(params, speed=speed, x0=x0, y0=y0, speed_profile=prof)


def _patch_model(scn: Scenario):
    from cosim.tyre import PatchModel

    t = scn.vehicle.tyre
    return PatchModel(shape=t.patch_shape, length_rule=t.length_rule, aspect=t.aspect, profile=t.profile,
                      bowl_peak_ratio=t.bowl_peak_ratio, bowl_radius=t.bowl_radius,
                      rolling_resistance=t.rolling_resistance)


def check_vehicle_path(scn: Scenario, mesh, vehicle, patch_model) -> None:
    """Every tyre must stay on the modelled road (mesh or rigid approach) for the whole run."""
    errors = []
    tyres = vehicle.tyres()
    t_end = scn.duration_s
    (x_lo, x_hi), (y_lo, y_hi), _ = mesh.bounds
    approach = scn.run.approach
    # a generous patch: the size at twice the heaviest static wheel load
    fz = np.full(len(vehicle.contact_names), 1.0)
    try:
        fz = np.asarray(vehicle.static_equilibrium(np.zeros(len(vehicle.contact_names))), float) * 2.0
    except Exception:  # noqa: BLE001 - the size check is only advisory when the vehicle cannot tell
        logger.debug("vehicle gave no static forces for the path check", exc_info=True)
    length, width = patch_model.dimensions(fz, tyres.pressure, tyres.width)
    for t, when in ((0.0, "start"), (t_end, "end")):
        xy = np.asarray(vehicle.contact_xy(t), float)
        for i, name in enumerate(vehicle.contact_names):
            x, y = xy[i]
            hl, hw = 0.5 * float(length[i]), 0.5 * float(width[i])
            if y - hw < y_lo + SIDE_MARGIN or y + hw > y_hi - SIDE_MARGIN:
                errors.append(
                    f"run.lateral_offset: tyre {name!r} runs at y = {y:.3f} m; with its patch half-width {hw:.3f} m it must"
                    f" stay {SIDE_MARGIN} m inside the mesh sides y in [{y_lo:g}, {y_hi:g}] m")
                break
            if x - hl < x_lo - approach - 1e-9:
                errors.append(
                    f"run.x_start: at the {when} (t = {t:g} s) tyre {name!r} is at x = {x:.3f} m, before the modelled road"
                    f" (mesh from x = {x_lo:g} m, rigid approach run.approach = {approach:g} m)")
                break
            if x + hl > x_hi + 1e-9:
                key = "run.duration" if when == "end" else "run.x_start"
                limit = ""
                prof = scn.run.profile()
                v_end = scn.speed_ms if prof is None else prof.speed(t_end)
                if when == "end" and v_end > 0:
                    front = float(np.max(xy[:, 0] + 0.5 * length))
                    limit = f"; at most {t_end - (front - x_hi) / v_end:.4g} s (or {front - x_hi:.3g} m less travel)"
                errors.append(
                    f"{key}: at the {when} (t = {t:g} s) tyre {name!r} is at x = {x:.3f} m, beyond the end of the pavement"
                    f" mesh x = {x_hi:g} m{limit}")
                break
    if errors:
        raise ScenarioError(sorted(set(errors)), "scenario")


@dataclass(frozen=True)
class StaticStart:
    """How the run starts: the coupled static equilibrium (``[static]``) or the rigid-road wheel loads.

    Attributes
    ----------
    enabled : bool
        Coupled static iteration (:meth:`cosim.master.Coupling.static_equilibrium`) before the run.
    tolerance : float
        Relative contact-force change that ends the iteration [-].
    max_iterations : int
    """

    enabled: bool
    tolerance: float
    max_iterations: int


@dataclass(frozen=True)
class OutputPlan:
    """What the recorder writes besides the time histories of :class:`cosim.runner.RecordPlan`.

    Attributes
    ----------
    title : str
        Title of the results file.
    fingerprint : str
        :func:`cosim.config.scenario_fingerprint` (checkpoints and resumes must match it).
    scenario_toml : str
        The resolved scenario as TOML (stored in the results file).
    planes : dict of str to (float, str or None)
        Snapshot planes: name -> ``(z [m], layer whose side of an interface is sampled)``.
    snapshot_fields : tuple of str
        Quantities of the snapshots (``uz``, ``sxz``, ...).
    vtk : bool
        Also write a VTK file at every snapshot.
    flush_seconds : float
        Results-file flush interval [s].
    checkpoint_keep : int
        Checkpoints kept.
    probes : tuple
        The probe configurations (names and quantities for the results file).
    """

    title: str
    fingerprint: str
    scenario_toml: str
    planes: dict
    snapshot_fields: tuple[str, ...]
    vtk: bool
    flush_seconds: float
    checkpoint_keep: int
    probes: tuple


@dataclass
class Simulation:
    """Everything a run needs, built and checked: the typed run object of a scenario.

    :func:`build_simulation` is the only reader of the :class:`~cosim.config.Scenario`;
    :mod:`cosim.jobs` sequences these parts (static start, master loop, recorder).
    ``scenario`` is kept for writing it next to the results.
    """

    scenario: Scenario
    mesh: object
    layers: tuple
    pavement: object
    contact: object
    vehicle: object
    patch_model: object
    road: object
    coupling: object
    probes: object
    n_steps: int
    static: StaticStart
    plan: object  # cosim.runner.RecordPlan
    output: OutputPlan
    formulation: str

    @property
    def dt(self) -> float:
        return float(self.pavement.dt)


def plane_layer(mesh, plane: str) -> str | None:
    """The layer whose side of an interface a snapshot plane samples (``base_top`` -> the base)."""
    if plane == "surface":
        return mesh.layer_names[0]
    name, side = plane.rsplit("_", 1)
    return name if name in mesh.layer_names else None


def track_width(scn, vehicle) -> float:
    """Distance between the road's wheel tracks [m]: ``road.track_width``, or (0) the vehicle's own.

    The vehicle's own: mean lateral position of its left tyres (``y >= y0``) minus that of its
    right ones at ``t = 0``; 2.0 m for a vehicle with tyres on one side only (the coherence of the
    tracks does not matter then).
    """
    if scn.road.track_width > 0.0:
        return float(scn.road.track_width)
    lateral = np.asarray(vehicle.contact_xy(0.0), dtype=float)[:, 1] - float(getattr(vehicle, "y0", 0.0))
    left, right = lateral[lateral >= 0.0], lateral[lateral < 0.0]
    if left.size == 0 or right.size == 0:
        return 2.0
    return float(left.mean() - right.mean())

def build_simulation(scn: Scenario, *, check_memory: bool = True, static_analysis: str = "dynamic") -> Simulation:
    """Build the coupled simulation of a scenario (no time stepping yet).

    Raises
    ------
    ScenarioError
        For anything that would fail later: memory, vehicle path, time step.
    """
    import numba

    from cosim.master import Coupling, CouplingOptions
    from cosim.config import dump_toml, scenario_fingerprint
    from cosim.runner import RecordPlan, steps_for_times
    from pavement.explicit import ExplicitSolver

    mesh = scn.pavement.build_mesh()
    layers = scn.pavement.build_layers()
    history_dtype = "float32" if scn.pavement.damping == "band" else "float64"
    need = ExplicitSolver.estimate_memory(mesh, layers=layers, history_dtype=history_dtype,
                                          subcycling=scn.solver.subcycling)
    have = available_memory()
    logger.info("mesh: %d elements, %d nodes, %g x %g x %g m; explicit solver memory estimate %.1f MiB", mesh.n_elements,
                mesh.n_nodes, mesh.bounds[0][1] - mesh.bounds[0][0], mesh.bounds[1][1] - mesh.bounds[1][0], mesh.depth,
                need / 2**20)
    logger.debug("mesh: %s", mesh.summary_dict())
    if check_memory and need > 0.8 * have:
        raise ScenarioError([f"pavement.mesh: the mesh of {mesh.n_elements} elements needs about {need / 2**30:.2f} GiB,"
                             f" more than 80 % of the {have / 2**30:.2f} GiB available; coarsen it (h_fine, h_max, growth)"],
                            "scenario")
    threads = scn.solver.threads or numba.config.NUMBA_NUM_THREADS
    if threads > numba.config.NUMBA_NUM_THREADS:
        raise ScenarioError([f"solver.threads: {threads} exceeds the {numba.config.NUMBA_NUM_THREADS} available"], "scenario")
    dt = scn.solver.dt or None
    vehicle = build_vehicle(scn)
    patch_model = _patch_model(scn)
    check_vehicle_path(scn, mesh, vehicle, patch_model)
    boundary = "absorbing" if scn.pavement.boundary == "dashpots" else scn.pavement.boundary
    pole = None
    if boundary == "farfield":
        # the far field's pole starts at the load centroid of the vehicle at rest (then follows the load)
        from pavement.farfield import load_centroid

        xy0 = np.asarray(vehicle.contact_xy(0.0), float)
        pole = load_centroid(xy0, vehicle.static_equilibrium(np.zeros(len(xy0))))
    solver_kw = dict(boundary=boundary, springs=scn.pavement.boundary != "dashpots",
                     formulation=scn.solver.formulation,
                     safety=scn.solver.safety, dt=None, threads=threads, track_energy=True, pole=pole,
                     dt_estimate=scn.solver.dt_estimate,
                     subcycling=scn.solver.subcycling, max_ratio=scn.solver.max_ratio,
                     # band-damping histories in single precision: half the memory of 3 mechanisms
                     history_dtype=history_dtype)
    if scn.solver.window is None:
        pavement = ExplicitSolver(mesh, layers, **solver_kw)
    else:
        pavement = _moving_window(scn, mesh, layers, vehicle, solver_kw)
    stable = pavement.stable_dt  # the one stable step: the solver's own (its boundary springs included)
    if dt is not None:
        if dt > stable * (1.0 + 1e-12):
            raise ScenarioError([f"solver.dt: {dt!r} s is above the stable time step {stable:.6g} s of this mesh, these"
                                 f" materials and boundaries (safety {scn.solver.safety}); use dt <= {stable:.6g} or"
                                 " dt = 0 for automatic"], "scenario")
        pavement.dt = dt
    from pavement.contact import SurfaceContact

    contact = SurfaceContact(mesh, outside="clip", bowl_peak_ratio=patch_model.bowl_peak_ratio,
                             bowl_radius=patch_model.bowl_radius)
    road = None
    if scn.road.roughness != "none":
        from cosim.road import two_track_table

        (x_lo, x_hi), _, _ = mesh.bounds
        road = two_track_table(scn.road.roughness, scn.road.seed, scn.road.tracks, track_width(scn, vehicle),
                               x_lo - scn.run.approach - 10.0, x_hi + 10.0)
    every = scn.vehicle.fmu.step_multiple if scn.vehicle.kind == "fmu" else 1
    if hasattr(vehicle, "set_communication_step"):  # an FMU settles with the run's communication step
        vehicle.set_communication_step(float(pavement.dt) * every)
    n_steps = int(math.ceil(scn.duration_s / pavement.dt - 1e-9))
    if scn.coupling.mode == "one_way":
        # the indirect method: the vehicle on a rigid road first (lazily, on first need), its forces replayed
        from cosim.one_way import ReplayVehicle, record_rigid_road

        real, dt_run = vehicle, float(pavement.dt)
        vehicle = ReplayVehicle(real, lambda: record_rigid_road(
            real, contact, patch_model, road, mesh, dt_run, n_steps, vehicle_every=every,
            static_start=scn.static.enabled))
        every = 1  # the replayed forces change every pavement step
    coupling = Coupling(pavement, contact, vehicle, patch_model, road,
                        CouplingOptions(fe_x_range=(float(mesh.x[0]), float(mesh.x[-1])), vehicle_every=every))
    probes = ProbeRecorder(mesh, layers, scn.probes, scn.solver.formulation) if scn.probes else None
    logger.info("dt = %.4g s (stable %.4g s), %d steps, %d elements", pavement.dt, stable, n_steps, mesh.n_elements)
    out = scn.output
    plan = RecordPlan(sample_every=out.sample_every, energy_every=scn.solver.energy_every,
                      health_every=scn.solver.health_every,
                      snapshot_steps=steps_for_times(out.snapshot_times, 0.0, pavement.dt),
                      checkpoint_every=scn.checkpoint.every)
    output = OutputPlan(title=scn.title or "vpcosim run", fingerprint=scenario_fingerprint(scn),
                        scenario_toml=dump_toml(scn),
                        planes={p: (float(scn.pavement.plane_z(p)), plane_layer(mesh, p)) for p in out.snapshot_planes},
                        snapshot_fields=tuple(out.snapshot_fields), vtk=bool(out.vtk), flush_seconds=out.flush_seconds,
                        checkpoint_keep=scn.checkpoint.keep, probes=tuple(scn.probes))
    static = StaticStart(enabled=scn.static.enabled, tolerance=scn.static.tolerance,
                         max_iterations=scn.static.max_iterations)
    return Simulation(scn, mesh, tuple(layers), pavement, contact, vehicle, patch_model, road, coupling, probes, n_steps,
                      static, plan, output, scn.solver.formulation)


def _moving_window(scn: Scenario, mesh, layers, vehicle, solver_kw: dict):
    """The :class:`pavement.window.MovingWindow` of ``[solver.window]``, its errors naming the keys."""
    from pavement.window import MovingWindow

    win = scn.solver.window
    if solver_kw["boundary"] not in ("farfield", "absorbing") or solver_kw["boundary"] == "absorbing" and solver_kw["springs"]:
        raise ScenarioError([f"solver.window: needs pavement.boundary = \"farfield\" or \"dashpots\" (its cut planes "
                             f"absorb), got {scn.pavement.boundary!r}"], "scenario")
    xs = np.asarray(vehicle.contact_xy(0.0), dtype=float)[:, 0]
    try:
        return MovingWindow(mesh, layers, ahead=win.ahead, behind=win.behind, x_front=float(xs.max()),
                            x_rear=float(xs.min()), **solver_kw)
    except ValueError as exc:
        msg = str(exc)
        raise ScenarioError([msg if msg.startswith("solver.window") else f"solver.window: {msg}"], "scenario") from None


def pavement_fields(pavement) -> tuple:
    """``(u, v, branch histories or None)`` of the whole mesh at the pavement's current time, for outputs.

    An :class:`~pavement.explicit.ExplicitSolver` gives its own arrays (``u`` synchronised over
    subcycled groups); a :class:`~pavement.window.MovingWindow` its background with the window in it
    (velocity and histories 0 outside the window).
    """
    if hasattr(pavement, "full_u"):
        return pavement.full_u(), pavement.full_v(), pavement.full_branches()
    u = pavement.synchronized_u() if hasattr(pavement, "synchronized_u") else pavement.u
    ve = getattr(pavement, "viscoelastic", None)
    return u, pavement.v, None if ve is None else ve.Q


def static_solver(sim: Simulation, analysis: str):
    """``f_surface -> (u, reactions)`` for the coupled static iteration.

    One :class:`pavement.static.StaticSolver` serves every call: the stiffness and the AMG
    hierarchy (or LU factors) are set up on the first call only, and each CG solve starts from
    the previous solution (the contact forces change little between iterations). The solver is
    the returned function's attribute ``solver`` and is freed with it.

    With ``analysis="dynamic"`` (the initial state of a dynamic run) viscoelastic
    layers take their long-term modulus: the truck has stood long enough for
    the branches to relax, which is the state the dynamic run starts from.
    """
    from pavement.static import StaticSolver

    layers = tuple(ly.long_term() for ly in sim.layers) if analysis == "dynamic" else sim.layers
    ff = getattr(sim.pavement, "far_field", None)
    # the dynamic start uses the explicit model's own (coarse) far field, so that it is its equilibrium;
    # cosim static (the comparison with layered theory) the exact infinite elements
    window = hasattr(sim.pavement, "full_u")
    pole = None if ff is None else ff.pole[:2]
    op = None
    if ff is not None and analysis == "dynamic":
        if window:
            # the window's far field covers the window only: the static start is the full mesh's, with the
            # far field a full-mesh solver would have (the window re-derives its reactions from this state)
            from pavement.window import full_far_field_operator

            pole = (sim.pavement.far_field_pole, ff.pole[1])
            op = full_far_field_operator(sim.mesh, sim.layers, pole)
        else:
            op = sim.pavement.far_field_operator()
    solver = StaticSolver(sim.mesh, layers, boundary="table2" if ff is None else "farfield", analysis=analysis,
                          formulation=sim.formulation, pole=pole, far_field_operator=op)
    last: list = [None]

    def solve(f_surface):
        if window:  # the coupling's loads are the window's: placed into the full mesh
            f_surface = sim.pavement.pad(f_surface)
        res = solver.solve(f_surface, x0=last[0])
        last[0] = res.u
        logger.info("static solve: %s", {k: v for k, v in res.info.items() if isinstance(v, (int, float, str))})
        return res.u, res.reactions

    solve.solver = solver
    return solve


_COMPONENT = {"xx": 0, "yy": 1, "zz": 2, "yz": 3, "xz": 4, "xy": 5}


def quantity_values(ps, u, v, quantities, branches=None) -> np.ndarray:
    """Values (n_points, n_quantities) of named quantities (``uz``, ``vz``, ``exx``, ``sxz``, ...) from a ProbeSet.

    ``branches``: the pavement's viscoelastic histories (``ExplicitSolver.viscoelastic.Q``) or None.
    """
    need = {q[0] for q in quantities}
    disp = ps.displacement(u) if "u" in need else None
    vel = ps.displacement(v) if "v" in need else None
    strain = ps.strain(u) if "e" in need else None
    stress = ps.stress(u, branches) if "s" in need else None
    out = np.empty((len(ps), len(quantities)))
    for j, q in enumerate(quantities):
        if q[0] == "u":
            out[:, j] = disp[:, "xyz".index(q[1])]
        elif q[0] == "v":
            out[:, j] = vel[:, "xyz".index(q[1])]
        elif q[0] == "e":
            out[:, j] = strain[:, _COMPONENT[q[1:]]]
        else:
            out[:, j] = stress[:, _COMPONENT[q[1:]]]
    return out


class ProbeRecorder:
    """Probe values by name from the pavement state (strain/stress via :class:`pavement.response.ProbeSet`)."""

    def __init__(self, mesh, layers, probes, formulation: str = "incompatible") -> None:
        from pavement.response import ProbeSet

        self.names = [p.name for p in probes]
        self.quantities = [p.quantity for p in probes]
        pts = np.array([[p.x, p.y, p.z] for p in probes], float)
        sel = [p.layer for p in probes]
        # one ProbeSet per distinct layer choice
        self._sets = []
        for choice in sorted(set(sel), key=lambda s: "" if s is None else s):
            idx = [i for i, s in enumerate(sel) if s == choice]
            ps = ProbeSet(mesh, layers, pts[idx], layer=choice, analysis="dynamic", formulation=formulation)
            self._sets.append((idx, ps))

    def values(self, pavement) -> dict[str, float]:
        out: dict[str, float] = {}
        # every node at the current time (with subcycling, coarse-group planes of ``u`` run ahead mid-cycle)
        u, v, q = pavement_fields(pavement)
        for idx, ps in self._sets:
            qs = sorted({self.quantities[i] for i in idx})
            vals = quantity_values(ps, u, v, qs, q)
            for j, i in enumerate(idx):
                out[self.names[i]] = float(vals[j, qs.index(self.quantities[i])])
        return out


class PlaneSampler:
    """Fields on a horizontal plane at the mesh's node lines, for snapshots (ProbeSet built once)."""

    def __init__(self, mesh, layers, z: float, layer: str | None, analysis: str = "dynamic",
                 formulation: str = "incompatible") -> None:
        from pavement.response import plane_probes

        self.probes, self.x, self.y = plane_probes(mesh, layers, z, layer=layer, at="nodes", analysis=analysis,
                                                   formulation=formulation)
        self.z = z

    def fields(self, u, v, quantities, branches=None) -> dict[str, np.ndarray]:
        vals = quantity_values(self.probes, u, v, list(quantities), branches)
        return {q: vals[:, j].reshape(self.y.size, self.x.size) for j, q in enumerate(quantities)}


def results_path(out_dir: str | os.PathLike) -> Path:
    return Path(out_dir) / "results.nc"
