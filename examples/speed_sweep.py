"""Speed sweep: the EQ1168G1 truck crossing a probe line at several speeds.

For each speed the truck (Exudyn full-truck model, standard load, coupled
every explicit step to the layered Table 1 pavement) drives over a probe line
so that *both* axles pass it, and the example records at the probe under the
right rear outer tyre path (``y = -1.095 m``):

* the surface deflection ``w = -u_z`` [m] (positive down),
* the vertical strain ``e_zz`` at the top of the base (``z = -0.15 m``, base side),
* the vertical strain ``e_zz`` at the surface (asphalt).

Per speed it reports the peak under the front-axle pass and under the
rear-axle pass, and the *overlap* ratio: the minimum between the two peaks
divided by the rear peak (paper section 5.2: the deflection does not recover
between the axles, and more so at higher speed; the vertical strain shows
little overlap). Strains are reported as compression magnitudes ``-e_zz``.

For a like-for-like check of the slow run, the same quantities are computed
by static solves with the **dynamic** moduli on the same mesh (truck at rest
with the front axle, the mid-point between the axles, and the rear axle over
the probe line, ``pavement.static.StaticSolver``): with the default far field
(``--boundary farfield``) on the exact infinite elements (pole at the load
centroid), otherwise on the paper's Table 2 supports. The coupled runs start
from the static equilibrium of the explicit model's own boundary (for the far
field its coarse operator), so even a very slow run is not exactly the static
reference when the two boundaries differ.

Layout (x forward; the vehicle reference point is the front axle, wheelbase
5.6 m): probe line at ``x_p = 6.5 m``; the front axle starts ``LEAD = 0.5 m``
before it and the run ends when the rear axle is ``TAIL = 0.5 m`` past it
(``run.distance = 5.6 + LEAD + TAIL = 6.6 m``). Every tyre stays on the
13 m long mesh for the whole run (no entry transient), starting from the
coupled static equilibrium (computed once and shared by all speeds).

Mesh (full mode): the demo mesh settings (``h_fine = 0.1 m``, ``h_surface =
0.05 m``, fine lateral band ``|y| < 1.35 m``, 8 m wide, 2.69 m deep) on
``x in [0, 13] m``, fine along x only in ``x_p +- 1.5 m`` and graded (ratio 1.3)
to 0.8 m elements away from it: 25 704 elements (29 988 with the far field's
natural-soil extension). On the former 4 m wide layout, against the all-fine 13 m
mesh, the static probe values differed by -1.4 % (deflection, rear axle over the
probe) and -6.5 % (base-top strain; the probe lies mid-element here and on an
element face there).

Damping: ``pavement.damping_ratio = 0`` by default; ``--damping-ratio 0.02``
gives the scenario default (2 % band damping over 2-100 Hz, the undamped stable
step; with ``pavement.damping = "rayleigh"`` the stiffness term would cut the
step 5x). Without it the pavement is purely elastic, with wave radiation
through the boundary as its only loss.

Measured with the default far field (full mode, 29 988 elements, 1 thread,
2-core machine at load 3-6, 18.7 min): overlap 0.560, 0.549, 0.536, 0.524 at 5,
30, 60, 90 km/h; rear peak 0.3074-0.3104 mm, equal to the static solution of the
explicit model's own (coarse) far field (0.3072 mm) to 0.07 % at 5 km/h and 0.8 %
above the exact infinite elements (0.3048 mm), which are 3.8 % below the layered
half-space (0.3170 mm); static overlap 0.591 (half-space 0.601). On the former 4 m
wide mesh the exact elements were 28.5 % below the half-space and the runs gave
an overlap of 0.427-0.411 (README, speed sweep).

Measured before the far field existed (absorbing boundary, 21 420 elements):

* 5 km/h vs the static solves: deflection peaks +2.7 % (front) / +0.8 % (rear),
  base-top strain -0.3 % / -2.7 %; with the fixed boundary (30 km/h) they agree
  within 1 % / 0.2 % and 0.02 % -- the difference is the absorbing boundary's
  springs, not inertia.
* The deflection overlap does *not* grow with speed here: 0.221, 0.214, 0.207,
  0.199 at 5, 30, 60, 90 km/h (absorbing), 0.064 and 0.060 at 30 and 90 km/h
  (fixed); 2 % Rayleigh damping leaves it at 0.199 at 90 km/h. The pavement is
  elastic and the truck is slow against the subgrade's Rayleigh wave
  (~115 m/s; Mach <= 0.22), so the response is nearly quasi-static; most of the
  between-axle deflection of the absorbing runs is the boundary's quasi-static
  compliance (it is 3x the fixed-boundary value even at 5 km/h).
* Viscoelastic asphalt (``--layers table1_viscoelastic``, absorbing): overlap 0.205,
  0.215, 0.213, 0.207 at 5, 30, 60, 90 km/h; the rear-tyre deflection peak falls from 0.174
  to 0.164 mm and the surface vertical strain under the tyre from 160 to 111 ue with speed.
  Dashpot-only boundary (``--boundary dashpots``, elastic): the boundary drifts under the
  moving load (rear peak 1.04 mm at 5 km/h, 0.43 mm at 90 km/h) and the overlap falls, 0.395,
  0.149, 0.093, 0.096. Static layered elastic theory for the same six loads gives 0.601 on a
  half-space and 0.131 on a rigid base at 2.69 m: the overlap level is the truncation's. A
  12 m deep, 12 m wide, 19 m long absorbing box (``mesh`` with ``depth=12``, 66 552 elements)
  gives 0.451, 0.444, 0.424 at 5, 30, 90 km/h (rear peak 0.24 mm; half-space 0.317 mm).
* The vertical strains show no overlap (they turn tensile between the axles):
  -0.10 (base top) and -0.23 (surface) at every speed. At the surface the front
  tyre (y = -0.97 m) misses the probe laterally: its "front peak" is ~1 ue, not a peak.

Usage::

    python examples/speed_sweep.py                      # 5, 30, 60, 90 km/h (minutes)
    python examples/speed_sweep.py --speeds 10 60 --threads 1
    python examples/speed_sweep.py --quick              # tiny mesh, 10 and 90 km/h (seconds)
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

logger = logging.getLogger(__name__)

__all__ = ["run", "pass_metrics", "build_scenario", "DEFAULT_SPEEDS", "QUICK_SPEEDS"]

DEFAULT_SPEEDS = (5.0, 30.0, 60.0, 90.0)
QUICK_SPEEDS = (10.0, 90.0)
WHEELBASE = 5.6  # [m] EQ1168G1 (vehicle_models.params.eq1168g1)
PROBE_X = 6.5  # [m] probe line
PROBE_Y = -1.095  # [m] right rear outer tyre path
BASE_TOP_Z = -0.15  # [m] asphalt/base interface
LEAD = 0.5  # [m] front axle before the probe line at t = 0
TAIL = 0.5  # [m] rear axle past the probe line at the end
X_RANGE = (0.0, 13.0)  # [m] mesh extent along x
SAMPLE_SPACING = 0.005  # [m] of travel between recorded samples

#: pavement.mesh overrides of the full mode (demo settings on a shorter, x-graded box)
FULL_MESH = {"preset": "demo", "x_range": list(X_RANGE), "fine_x": [[PROBE_X - 1.5, PROBE_X + 1.5]]}
#: tiny mesh of quick mode (~2 000 elements; 4 m wide: a cheap smoke test of the trends, not of the half-space)
QUICK_MESH = {"preset": "demo", "width": 4.0, "x_range": list(X_RANGE), "h_fine": 0.25, "h_max": 1.0, "h_surface": 0.15,
              "h_max_z": 1.0, "growth": 1.5, "fine_x": [[PROBE_X - 1.0, PROBE_X + 1.0]]}

PROBES = [
    {"name": "defl", "x": PROBE_X, "y": PROBE_Y, "z": 0.0, "quantity": "uz"},
    {"name": "ezz_base_top", "x": PROBE_X, "y": PROBE_Y, "z": BASE_TOP_Z, "quantity": "ezz", "layer": "base"},
    {"name": "ezz_surface", "x": PROBE_X, "y": PROBE_Y, "z": 0.0, "quantity": "ezz", "layer": "asphalt"},
]
#: output name -> (probe name, sign): the reported quantity is sign * probe value (positive = down / compression)
QUANTITIES = {"deflection": ("defl", -1.0), "ezz_base_top": ("ezz_base_top", -1.0), "ezz_surface": ("ezz_surface", -1.0)}


def build_scenario(speed_kmh: float, mesh: dict, *, damping_ratio: float = 0.0, threads: int = 0,
                   boundary: str = "farfield", layers: str = "table1"):
    """The sweep's scenario at one speed (demo scenario with the sweep's layout, mesh and probes).

    ``layers``: ``pavement.layers_preset`` (``"table1"`` elastic, ``"table1_viscoelastic"``).
    """
    from cosim.config import load_builtin, override

    changes = {
        "title": f"speed sweep: EQ1168G1 at {speed_kmh:g} km/h",
        "pavement.layers_preset": layers,
        "pavement.damping_ratio": float(damping_ratio),
        "pavement.boundary": boundary,
        "pavement.mesh": dict(mesh),
        "solver.threads": int(threads),
        "run.speed_kmh": float(speed_kmh),
        "run.duration": None,
        "run.distance": WHEELBASE + LEAD + TAIL,
        "run.x_start": PROBE_X - LEAD,
        "probes": [dict(p) for p in PROBES],
        "output.snapshot_times": [],
    }
    return override(load_builtin("demo"), changes)


class StaticCache:
    """``f_surface -> (u, reactions)`` with the dynamic moduli, remembering solutions by mesh and load.

    Viscoelastic layers take their long-term modulus (the relaxed state a
    dynamic run starts from, and the slow limit of a moving load).

    All speeds start from the same coupled static equilibrium (same position,
    same loads) and its static solves do not depend on the dynamic boundary;
    pass one instance to several :func:`run` calls to solve each only once.
    New loads on the same mesh reuse one :class:`pavement.static.StaticSolver`
    (assembly and AMG hierarchy / LU factors set up once; the cache holds it,
    and with it that memory, until a different mesh or material set comes or
    the cache is dropped).
    """

    def __init__(self) -> None:
        self._cache: dict[bytes, tuple] = {}
        self._solver_key = None
        self._solver = None
        self.solves = 0
        self.setups = 0
        self.wall = 0.0

    def for_sim(self, sim, warm_start: bool = True):
        """The solve function for ``sim``'s mesh and materials.

        ``warm_start``: start each CG solve from the previous solution of this function (the
        coupled static iteration, whose loads change little); off for unrelated loads.
        """
        from pavement.static import StaticSolver

        formulation = sim.scenario.solver.formulation
        m = sim.mesh
        geometry = hashlib.sha1(b"".join(np.ascontiguousarray(a).tobytes() for a in (m.x, m.y, m.z, m.slab_layer))).hexdigest()
        layers = tuple(ly.long_term() for ly in sim.layers)  # viscoelastic layers: relaxed
        ff = getattr(sim.pavement, "far_field", None)
        # far field: the start is the equilibrium of the explicit model's own far field (pole at the load)
        ffkey = None if ff is None else ("farfield", ff.pole)
        key0 = (m.shape, geometry, tuple((float(ly.E), float(ly.nu)) for ly in layers), formulation, ffkey)
        last: list = [None]

        def solve(f_surface):
            key = repr(key0).encode() + np.ascontiguousarray(f_surface).tobytes()
            if key not in self._cache:
                t0 = time.perf_counter()
                if self._solver_key != key0:
                    self._solver = None  # free the previous mesh's solver first
                    if ff is None:
                        self._solver = StaticSolver(sim.mesh, layers, boundary="table2", analysis="dynamic",
                                                    formulation=formulation)
                    else:
                        self._solver = StaticSolver(sim.mesh, layers, boundary="farfield", analysis="dynamic",
                                                    formulation=formulation, pole=ff.pole[:2],
                                                    far_field_operator=sim.pavement.far_field_operator())
                    self._solver_key = key0
                    self.setups += 1
                res = self._solver.solve(f_surface, x0=last[0] if warm_start else None)
                last[0] = res.u
                self.wall += time.perf_counter() - t0
                self.solves += 1
                self._cache[key] = (res.u, res.reactions)
            u, r = self._cache[key]
            return u.copy(), r.copy()

        return solve


def _probe_values(sim, u) -> dict[str, float]:
    """Reported quantities (positive down / compression) of a displacement field."""

    class _State:
        pass

    st = _State()
    st.u, st.v = u, np.zeros_like(u)
    raw = sim.probes.values(st)
    return {q: s * raw[p] for q, (p, s) in QUANTITIES.items()}


def static_reference(scn, solver: StaticCache) -> dict[str, dict[str, float]]:
    """Probe values of the truck at rest (dynamic moduli, Table 2 supports, same mesh).

    Positions: front axle over the probe line (``front``), front axle half a
    wheelbase past it (``mid``), rear axle over it (``rear``). Contact forces:
    the vehicle's static wheel loads on a rigid road (the coupled iteration
    changes them by < 1e-4 relative on this pavement).
    """
    from cosim.build import build_simulation
    from pavement.contact import Patches

    # speed 1 m/s: the front axle is at x_start + t
    scn1 = _with(scn, {"run.speed_kmh": None, "run.speed": 1.0, "run.x_start": PROBE_X - LEAD})
    sim = build_simulation(scn1)
    solve = solver.for_sim(sim, warm_start=False)  # three unrelated truck positions
    forces = np.asarray(sim.vehicle.static_equilibrium(np.zeros(len(sim.vehicle.contact_names))), float)
    pm = sim.patch_model
    out = {}
    for name, ahead in (("front", 0.0), ("mid", 0.5 * WHEELBASE), ("rear", WHEELBASE)):
        xy, length, width, on_fe = sim.coupling.patches(LEAD + ahead, forces)
        if not on_fe.all():
            raise RuntimeError(f"static reference {name!r}: a tyre is off the mesh")
        w = sim.contact.weights(Patches(xy[:, 0], xy[:, 1], length, width, shape=pm.shape, profile=pm.profile))
        f = np.zeros(sim.mesh.node_shape[1:])
        sim.contact.spread(w, -forces, f)
        if getattr(sim.pavement, "far_field", None) is not None:
            # the half-space at rest: the exact infinite elements, pole at this position's load centroid
            from pavement.farfield import clamp_pole, load_centroid
            from pavement.static import StaticSolver

            pole = (clamp_pole(sim.mesh, load_centroid(xy, forces)[0]), sim.pavement.far_field.pole[1])
            u = StaticSolver(sim.mesh, tuple(ly.long_term() for ly in sim.layers), boundary="farfield",
                             analysis="dynamic", formulation=sim.scenario.solver.formulation, pole=pole).solve(f).u
        else:
            u, _ = solve(f)
        out[name] = _probe_values(sim, u)
    return out


def _with(scn, changes):
    from cosim.config import override

    return override(scn, changes)


def pass_metrics(t: np.ndarray, s: np.ndarray, t_front: float, t_rear: float, speed: float,
                 window: float = 0.25 * WHEELBASE) -> dict[str, float]:
    """Peaks of a two-axle pass and the overlap ratio.

    Each peak is the largest value within ``window`` (travel distance) of the
    axle's passage; the minimum is taken between the two peaks.

    Parameters
    ----------
    t : ndarray (n,)
        Times [s].
    s : ndarray (n,)
        Signal, positive in the loading sense (deflection down, compression).
    t_front, t_rear : float
        Times at which the front and the rear axle cross the probe line [s].
    speed : float
        Vehicle speed [m/s] (for the windows and the peak lags in metres).
    window : float
        Half-width of the peak search windows [m] (default a quarter wheelbase).

    Returns
    -------
    dict
        ``front_peak``, ``rear_peak``, ``between_min`` (minimum between the two
        peaks), ``overlap`` = ``between_min / rear_peak``, and the lags of the
        peaks behind the axles ``front_lag_m``, ``rear_lag_m`` [m] (positive:
        the peak comes after the axle passed).
    """
    t = np.asarray(t, float)
    s = np.asarray(s, float)
    if not (0 < window <= 0.5 * speed * (t_rear - t_front)):
        raise ValueError(f"window={window!r} m must be in (0, half the axle spacing]")
    a = np.flatnonzero(np.abs(t - t_front) * speed <= window)
    b = np.flatnonzero(np.abs(t - t_rear) * speed <= window)
    if a.size == 0 or b.size == 0:
        raise ValueError("the history does not cover both axle passes")
    i_f = a[np.argmax(s[a])]
    i_r = b[np.argmax(s[b])]
    between = s[i_f:i_r + 1]
    rear = float(s[i_r])
    return {
        "front_peak": float(s[i_f]),
        "rear_peak": rear,
        "between_min": float(between.min()),
        "overlap": float(between.min() / rear) if rear != 0 else math.nan,
        "front_lag_m": float((t[i_f] - t_front) * speed),
        "rear_lag_m": float((t[i_r] - t_rear) * speed),
    }


def _run_one(scn, solver: StaticCache, out_dir: Path) -> dict:
    """One coupled run: shared static start, probes recorded every SAMPLE_SPACING of travel."""
    import xarray as xr

    from cosim.build import build_simulation
    from cosim.runner import RecordPlan, simulate

    t_build = time.perf_counter()
    sim = build_simulation(scn)
    build_s = time.perf_counter() - t_build
    c = sim.coupling
    xf0 = float(np.asarray(sim.vehicle.contact_xy(0.0))[0, 0])
    if abs(xf0 - (PROBE_X - LEAD)) > 1e-9:
        raise RuntimeError(f"front axle at x = {xf0} m at t = 0, expected {PROBE_X - LEAD} m")
    c.static_equilibrium(solver.for_sim(sim), tol=scn.static.tolerance, max_iterations=scn.static.max_iterations)
    v = scn.speed_ms
    every = max(1, int(round(SAMPLE_SPACING / (v * sim.dt))))
    rows_t, rows_p, rows_f = [], [], []

    def record(coupling):
        rows_t.append(coupling.time)
        vals = sim.probes.values(coupling.pavement)
        rows_p.append([vals[p["name"]] for p in PROBES])
        rows_f.append(np.asarray(coupling.f_now, float).copy())

    c.exchange()
    record(c)
    plan = RecordPlan(sample_every=every, energy_every=0, health_every=scn.solver.health_every)
    summary = simulate(c, sim.n_steps, plan=plan, progress=False, step_callback=record)
    c.exchange()
    record(c)
    t = np.asarray(rows_t)
    P = np.asarray(rows_p)
    t_front, t_rear = LEAD / v, (LEAD + WHEELBASE) / v
    metrics = {}
    for q, (p, sign) in QUANTITIES.items():
        j = [pp["name"] for pp in PROBES].index(p)
        metrics[q] = pass_metrics(t, sign * P[:, j], t_front, t_rear, v)
    ds = xr.Dataset(
        {
            **{f"probe_{pp['name']}": (("time",), P[:, j], {"quantity": pp["quantity"], "x": pp["x"], "y": pp["y"],
                                                           "z": pp["z"]})
               for j, pp in enumerate(PROBES)},
            "contact_force": (("time", "contact"), np.asarray(rows_f), {"units": "N"}),
            "x_front": (("time",), xf0 + v * t, {"units": "m", "long_name": "front axle position"}),
        },
        coords={"time": ("time", t, {"units": "s"}), "contact": list(sim.vehicle.contact_names)},
        attrs={"speed_kmh": scn.run.speed_kmh or v * 3.6, "dt": sim.dt, "n_elements": sim.mesh.n_elements,
               "damping_ratio": scn.pavement.damping_ratio},
    )
    ds.to_netcdf(out_dir / f"{scn.pavement.boundary}_{scn.pavement.layers_preset}_{v * 3.6:06.2f}kmh.nc")
    return {
        "speed_kmh": v * 3.6,
        "steps": summary.steps,
        "dt": sim.dt,
        "n_elements": sim.mesh.n_elements,
        "samples": int(t.size),
        "wall_s": summary.wall,
        "build_s": build_s,
        "timers_s": dict(summary.timers),
        "t_front": t_front,
        "t_rear": t_rear,
        "metrics": metrics,
    }


def run(speeds_kmh=DEFAULT_SPEEDS, out_dir: str | Path = "speed-sweep", mesh: dict | None = None, quick: bool = False,
        *, damping_ratio: float = 0.0, threads: int = 0, boundary: str = "absorbing", static: bool = True,
        static_cache: StaticCache | None = None, layers: str = "table1") -> dict:
    """Run the sweep and return its results (also written to ``out_dir/sweep.json``).

    Parameters
    ----------
    speeds_kmh : sequence of float
        Speeds [km/h] (> 0). With ``quick=True`` and the default, :data:`QUICK_SPEEDS`.
    out_dir : path
        Output folder: ``<boundary>_<layers>_<v>kmh.nc`` probe histories per speed and
        ``sweep_<boundary>_<layers>.json``.
    mesh : dict, optional
        ``pavement.mesh`` table (default :data:`FULL_MESH`, or :data:`QUICK_MESH` with ``quick``).
    quick : bool
        Tiny mesh and two speeds (seconds; for tests).
    damping_ratio : float
        ``pavement.damping_ratio`` (0: no Rayleigh damping, ~5x fewer steps than 0.02).
    threads : int
        numba threads of the pavement solver (0: all).
    boundary : {"absorbing", "fixed", "dashpots"}
        ``pavement.boundary`` of the coupled runs (the static solves always use
        the Table 2 supports). ``"fixed"`` is the like-for-like check of the slow
        limit; ``"absorbing"`` (the scenario default) is the physical model;
        ``"dashpots"`` drops its springs (the static reactions are held and the
        boundary nodes are free to drift: ABAQUS' infinite elements in an
        explicit dynamic step behave this way).
    static : bool
        Also compute the static reference (three static solves).
    static_cache : StaticCache, optional
        Shared between calls to reuse static solves.
    layers : {"table1", "table1_viscoelastic"}
        ``pavement.layers_preset``: the paper's elastic Table 1, or with the
        viscoelastic asphalt of :func:`pavement.materials.table1_viscoelastic_layers`.

    Returns
    -------
    dict
        ``runs``: per speed (ascending) the steps, dt, timings and ``metrics``
        (``deflection``, ``ezz_base_top``, ``ezz_surface`` -> :func:`pass_metrics`);
        ``static``: ``front``/``mid``/``rear`` -> quantity -> value; ``slow_vs_static``:
        relative differences of the slowest run's peaks from the static values.
    """
    if quick and tuple(speeds_kmh) == DEFAULT_SPEEDS:
        speeds_kmh = QUICK_SPEEDS
    speeds = sorted(float(s) for s in speeds_kmh)
    if not speeds or speeds[0] <= 0:
        raise ValueError(f"speeds_kmh={tuple(speeds_kmh)!r} must be positive")
    mesh = dict(mesh if mesh is not None else (QUICK_MESH if quick else FULL_MESH))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    solver = static_cache if static_cache is not None else StaticCache()
    t0 = time.perf_counter()
    runs = []
    for s in speeds:
        scn = build_scenario(s, mesh, damping_ratio=damping_ratio, threads=threads, boundary=boundary, layers=layers)
        r = _run_one(scn, solver, out)
        logger.info("%.1f km/h: %d steps in %.1f s", s, r["steps"], r["wall_s"])
        runs.append(r)
    result = {"speeds_kmh": speeds, "mesh": mesh, "damping_ratio": damping_ratio, "boundary": boundary, "layers": layers,
              "probe_x": PROBE_X,
              "probe_y": PROBE_Y, "lead_m": LEAD, "tail_m": TAIL, "runs": runs}
    result["n_elements"] = runs[0]["n_elements"]
    if static:
        scn0 = build_scenario(speeds[0], mesh, damping_ratio=damping_ratio, threads=threads, boundary=boundary,
                              layers=layers)
        ref = static_reference(scn0, solver)
        result["static"] = ref
        slow = runs[0]["metrics"]
        result["slow_vs_static"] = {
            q: {"front": slow[q]["front_peak"] / ref["front"][q] - 1.0, "rear": slow[q]["rear_peak"] / ref["rear"][q] - 1.0}
            for q in QUANTITIES}
        result["static_overlap"] = {q: ref["mid"][q] / ref["rear"][q] for q in QUANTITIES}
    result["static_solves"] = solver.solves
    result["static_setups"] = solver.setups
    result["static_wall_s"] = solver.wall
    result["wall_s"] = time.perf_counter() - t0
    (out / f"sweep_{boundary}_{layers}.json").write_text(json.dumps(result, indent=2, default=float))
    return result


def format_table(res: dict) -> str:
    """Plain-text table of a :func:`run` result."""
    lines = [f"layers = {res.get('layers', 'table1')}, boundary = {res['boundary']}, damping_ratio = {res['damping_ratio']}, {res['n_elements']} elements, probe at x = {res['probe_x']} m, y = {res['probe_y']} m"]
    units = {"deflection": (1e3, "mm"), "ezz_base_top": (1e6, "ue"), "ezz_surface": (1e6, "ue")}
    for q, (k, u) in units.items():
        lines.append(f"\n{q} [{u}] (positive down / compression)")
        lines.append(f"{'speed km/h':>10} {'front pk':>9} {'rear pk':>9} {'min betw':>9} {'overlap':>8} "
                     f"{'lag f mm':>9} {'lag r mm':>9} {'steps':>7} {'wall s':>7}")
        for r in res["runs"]:
            m = r["metrics"][q]
            lines.append(f"{r['speed_kmh']:>10.1f} {m['front_peak'] * k:>9.4f} {m['rear_peak'] * k:>9.4f} "
                         f"{m['between_min'] * k:>9.4f} {m['overlap']:>8.4f} {m['front_lag_m'] * 1e3:>9.1f} "
                         f"{m['rear_lag_m'] * 1e3:>9.1f} {r['steps']:>7d} {r['wall_s']:>7.1f}")
        if "static" in res:
            st = res["static"]
            lines.append(f"{'static':>10} {st['front'][q] * k:>9.4f} {st['rear'][q] * k:>9.4f} "
                         f"{st['mid'][q] * k:>9.4f} {res['static_overlap'][q]:>8.4f}   (min betw = mid-wheelbase position)")
            d = res["slow_vs_static"][q]
            lines.append(f"slowest run vs static: front {100 * d['front']:+.2f} %, rear {100 * d['rear']:+.2f} %")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--speeds", type=float, nargs="+", default=None, help="speeds [km/h]")
    ap.add_argument("--out", default="speed-sweep", help="output folder")
    ap.add_argument("--quick", action="store_true", help="tiny mesh, 10 and 90 km/h")
    ap.add_argument("--damping-ratio", type=float, default=0.0, help="pavement.damping_ratio (default 0)")
    ap.add_argument("--threads", type=int, default=0, help="pavement solver threads (0: all)")
    ap.add_argument("--boundary", default="farfield", choices=("farfield", "absorbing", "fixed", "dashpots"),
                    help="pavement.boundary of the coupled runs")
    ap.add_argument("--also-fixed", type=float, nargs="*", default=None,
                    help="speeds [km/h] to rerun with the fixed boundary (like-for-like with the static solves)")
    ap.add_argument("--no-static", action="store_true", help="skip the static reference")
    ap.add_argument("--layers", default="table1", choices=("table1", "table1_viscoelastic"),
                    help="pavement.layers_preset: elastic Table 1 or its viscoelastic-asphalt variant")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    speeds = a.speeds if a.speeds else (QUICK_SPEEDS if a.quick else DEFAULT_SPEEDS)
    cache = StaticCache()
    res = run(speeds, a.out, quick=a.quick, damping_ratio=a.damping_ratio, threads=a.threads, boundary=a.boundary,
              static=not a.no_static, static_cache=cache, layers=a.layers)
    print(format_table(res))
    print(f"\nwall {res['wall_s']:.1f} s ({res['static_solves']} static solves so far, {res['static_wall_s']:.1f} s)")
    if a.also_fixed:
        res = run(a.also_fixed, a.out, quick=a.quick, damping_ratio=a.damping_ratio, threads=a.threads,
                  boundary="fixed", static=not a.no_static, static_cache=cache, layers=a.layers)
        print("\n" + format_table(res))
        print(f"\nwall {res['wall_s']:.1f} s ({res['static_solves']} static solves so far, {res['static_wall_s']:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
