"""The coupling master: action = reaction, observed order of the exchange, static initial state,
a truck at rest, and the end-to-end chain (CLI run -> results file -> figures)."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from scenario_text import coarse_truck

from cosim.master import Coupling, CouplingOptions
from exchange_oracle import NumpyCoupling
from cosim.road import RoadProfile
from cosim.tyre import PatchModel
from pavement.contact import SurfaceContact
from pavement.explicit import ExplicitSolver, stable_time_step
from pavement.materials import table1_layers
from pavement.mesh import layered_mesh
from vehicle_models.params import quarter_car_default
from vehicle_models.quarter_car import QuarterCar

TABLE1 = (0.15, 0.34, 0.20, 2.00)
NAMES = ("asphalt", "base", "subbase", "subgrade")


def small_mesh(length=4.0, width=2.0, h=0.2):
    return layered_mesh(length, width, TABLE1, NAMES, h_fine=h, h_max=0.5, growth=1.5)


def quarter_car_coupling(mesh, dt=None, extrapolate=True, boundary="absorbing", road=None, speed=10.0, x0=1.0):
    layers = table1_layers()[:4]
    pav = ExplicitSolver(mesh, layers, boundary=boundary, dt=dt)
    car = QuarterCar(quarter_car_default(), speed=speed, x0=x0, y0=0.0)
    c = Coupling(pav, SurfaceContact(mesh, outside="clip"), car, PatchModel(), road,
                 CouplingOptions(speed=speed, extrapolate=extrapolate))
    f = car.static_equilibrium(np.zeros(1))
    c.f_now[:] = f
    c.f_prev[:] = f
    return c, car, pav


def test_action_equals_reaction_every_step():
    """Newton's third law at every step: the pavement's total nodal load equals minus the contact force
    at the same time level (to round-off, 1e-10 relative), and over the run the vehicle's impulse equals
    the pavement's up to the telescoping extrapolation term 0.5 dt (F_N - F_0)."""
    mesh = small_mesh()
    road = RoadProfile("D", seed=1).tabulated(-1.0, 6.0)
    c, car, pav = quarter_car_coupling(mesh, road=road)
    imp_pav = imp_veh = 0.0
    f0 = None
    for _ in range(300):
        c.exchange()
        if f0 is None:
            f0 = c.f_now.sum()
        assert abs(c.pavement_load_total() + c.f_now.sum()) <= 1e-10 * c.f_now.sum()
        imp_pav += c.f_now.sum() * c.dt
        imp_veh += float(np.sum(c.f_vehicle)) * c.dt
        c.advance()
    c.exchange()
    f_end = c.f_now.sum()
    # vehicle impulse sum (1.5 F_n - 0.5 F_{n-1}) dt = pavement impulse + 0.5 dt (F_{N-1} - F_0)
    assert abs(imp_veh - imp_pav) < 0.5 * c.dt * abs(c.f_prev.sum() - f0) + 1e-9 * abs(imp_pav)
    assert np.isfinite(f_end) and f_end > 0


def _converge(extrapolate, T=0.03, levels=4):
    mesh = small_mesh()
    layers = table1_layers()[:4]
    road = RoadProfile("E", seed=3).tabulated(-1.0, 6.0)
    dt0 = stable_time_step(mesh, layers)
    base = T / math.ceil(T / (0.8 * dt0))
    out = []
    for k in range(levels):
        dt = base / 2**k
        c, car, _ = quarter_car_coupling(mesh, dt=dt, extrapolate=extrapolate, road=road)
        for _ in range(int(round(T / dt))):
            c.step()
        c.exchange()
        out.append(car.outputs()["cg_z"])
    return np.abs(np.diff(out))


def test_exchange_order_on_the_fe_pavement():
    """Halving dt on the FE pavement (rough road, absorbing boundaries): holding F_n over the vehicle step
    (zero-order hold) is first order (observed order 1 +- 0.15); the midpoint extrapolation
    1.5 F_n - 0.5 F_{n-1} makes the vehicle's error at least 100x smaller at every dt.
    (The extrapolated error, ~1e-6 of the response, is not in a clean asymptotic regime: the pavement's
    own dashpot terms use the half-step velocity, which is first order.)"""
    e_hold = _converge(False)
    e_extr = _converge(True)
    orders = np.log2(e_hold[:-1] / e_hold[1:])
    assert np.all(np.abs(orders - 1.0) < 0.15), orders
    assert np.all(e_extr * 100 < e_hold), (e_extr, e_hold)


class _WinklerStub:
    """A one-DOF pavement (mass m_p on a spring k_p and dashpot c_p) stepped by central differences,
    exposing just what the coupling master uses; second order on its own. Its surface is one element
    200 m x 200 m (2 x 2 nodes moving together), so the coupling's patch weights sample its height
    exactly and spread the whole force onto it."""

    class _Mesh:
        x = np.array([-100.0, 100.0])
        y = np.array([-100.0, 100.0])
        bounds = ((-100.0, 100.0), (-100.0, 100.0), (-1.0, 0.0))

    def __init__(self, dt, m=500.0, k=5e7, c=2e4):
        self.mesh = self._Mesh()
        self.dt, self.m, self.k, self.c = dt, m, k, c
        self.u = np.zeros((2, 2))
        self.vh = 0.0  # velocity at t - dt/2
        self.f_surface = np.zeros((2, 2))

    def surface_uz(self):
        return self.u

    def step(self, n=1):
        for _ in range(n):
            # velocity at t_n for the dashpot from the half steps (second order: average with a predictor)
            f = self.f_surface.sum()
            z = self.u[0, 0]
            a_pred = (f - self.k * z - self.c * self.vh) / self.m
            v_n = self.vh + 0.5 * self.dt * a_pred
            a = (f - self.k * z - self.c * v_n) / self.m
            self.vh += self.dt * a
            self.u[...] = z + self.dt * self.vh


def _stub_run(dt, extrapolate, T=0.2):
    car = QuarterCar(quarter_car_default(), speed=0.0, x0=0.0)
    pav = _WinklerStub(dt)
    c = Coupling(pav, SurfaceContact(pav.mesh, outside="clip"), car, PatchModel(), None,
                 CouplingOptions(extrapolate=extrapolate))
    # start off equilibrium: the car dropped from 5 mm above its static position
    f = car.static_equilibrium(np.zeros(1))
    x = car.get_state()["x"]
    car.set_initial_state((x[0] + 0.005, x[1]))
    pav.u[...] = -f[0] / pav.k  # the pavement in its static state
    c.f_now[:] = f
    c.f_prev[:] = f
    for _ in range(int(round(T / dt))):
        c.step()
    c.exchange()
    return car.outputs()["cg_z"]


def test_exchange_is_second_order_with_a_second_order_pavement():
    """With a pavement stand-in that is itself second order (1-DOF, central differences with a
    predicted dashpot velocity), the coupled response (the quarter car dropped 5 mm) converges at an
    observed order of 2 (measured 2.15-2.3; accepted 1.8-2.6) with the midpoint extrapolation and 1
    (1.00-1.002; accepted +-0.1) with a zero-order hold. Reference: Richardson differences."""
    dts = [4e-3 / 2**k for k in range(4)]
    for extrap, lo, hi in ((True, 1.8, 2.6), (False, 0.9, 1.1)):
        y = [_stub_run(dt, extrap) for dt in dts]
        e = np.abs(np.diff(y))
        orders = np.log2(e[:-1] / e[1:])
        assert np.all((orders > lo) & (orders < hi)), (extrap, orders, e)


# ---------------------------------------------------------------------------- scenario level
SMALL_SCENARIO = """
title = "small test run"
""" + coarse_truck("absorbing") + """[run]
speed_kmh = 60.0
duration = {duration}
x_start = 6.5
[output]
sample_every = 5
snapshot_times = [0.004]
snapshot_planes = ["surface", "base_top"]
[checkpoint]
every = {ckpt}
[[probes]]
name = "defl"
x = 6.0
y = -1.095
quantity = "uz"
[[probes]]
name = "ezz_base"
x = 6.0
y = -1.095
z = -0.15
layer = "base"
quantity = "ezz"
"""


def write_scenario(tmp_path, duration=0.008, ckpt=0):
    p = tmp_path / "small.toml"
    p.write_text(SMALL_SCENARIO.format(duration=duration, ckpt=ckpt))
    return p


@pytest.mark.integration
def test_cli_run_results_and_plot(tmp_path):
    """`cosim run` writes a self-describing results file (xarray-readable, units on every variable),
    the resolved scenario and a summary; `cosim plot` draws the figures from it. The truck starts in
    the coupled static state, so the contact forces at t = 0 sum to m g (0.01 %) and cg_z, pitch and
    roll (recorded from that state) are exactly 0 at t = 0."""
    import xarray as xr

    scn = write_scenario(tmp_path)
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "cosim", "run", str(scn), "--out", str(out), "-q"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert (out / "scenario.toml").exists() and (out / "summary.json").exists()
    ds = xr.open_dataset(out / "results.nc")
    for name in ("cg_z", "cg_az", "pitch", "roll", "contact_force", "probe_defl", "probe_ezz_base"):
        assert name in ds and "units" in ds[name].attrs
    f0 = ds.contact_force.isel(time=0).values
    assert abs(f0.sum() - 16000 * 9.81) < 1e-4 * 16000 * 9.81
    # body motion is recorded from the coupled static state: exactly 0 at t = 0, then moving
    for name in ("cg_z", "pitch", "roll"):
        assert float(ds[name].isel(time=0)) == 0.0, name
    assert np.ptp(ds.pitch.values) > 0
    assert ds.probe_defl.values.max() < 0  # deflected downwards
    assert "snap_surface_uz" in ds and np.isfinite(ds.snap_surface_uz.values).all()
    # energy balance of the pavement (kinetic + strain + damping + absorbed - external work): < 1 % of the total
    assert np.nanmax(np.abs(ds.energy_balance_error_rel.values)) < 0.01
    ds.close()
    r = subprocess.run([sys.executable, "-m", "cosim", "plot", str(out)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    figs = list((out / "figures").glob("*.png"))
    assert len(figs) >= 6 and all(f.stat().st_size > 1000 for f in figs)


@pytest.mark.integration
def test_bad_scenario_gives_clean_error(tmp_path):
    """A scenario with a typo and an out-of-range value fails before any work with exit code 2 and a
    message naming both keys (no traceback)."""
    p = tmp_path / "bad.toml"
    p.write_text(SMALL_SCENARIO.format(duration=0.01, ckpt=0).replace("growth = 1.4", "growht = 1.4")
                 .replace("speed_kmh = 60.0", "speed_kmh = -5.0"))
    r = subprocess.run([sys.executable, "-m", "cosim", "run", str(p), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert "growht" in r.stderr and "growth" in r.stderr and "run.speed_kmh" in r.stderr
    assert "Traceback" not in r.stderr


@pytest.mark.integration
def test_vehicle_leaving_the_mesh_is_refused(tmp_path):
    """The whole path is checked before the run: a duration that takes the front tyres past the mesh end
    is an error naming run.duration and the longest allowed duration."""
    from cosim.build import build_simulation
    from cosim.config import ScenarioError, load_scenario

    scn = load_scenario(write_scenario(tmp_path, duration=0.5))
    with pytest.raises(ScenarioError, match=r"run\.duration.*at most"):
        build_simulation(scn)


@pytest.mark.integration
def test_sigkill_then_resume_is_bit_identical(tmp_path):
    """Kill a run with SIGKILL after its first checkpoints, `cosim resume` it, and compare with an
    uninterrupted run of the same scenario: every recorded variable is bit-for-bit identical (same
    thread count on both)."""
    import os
    import signal
    import time

    import xarray as xr

    scn = write_scenario(tmp_path, duration=0.05, ckpt=150)
    full, killed = tmp_path / "full", tmp_path / "killed"
    env = dict(os.environ, NUMBA_NUM_THREADS="2")
    # warm numba's on-disk cache first, so every compared process runs the same cached machine code
    # (a process that JIT-compiles the kernels itself was seen to differ at 1e-9 after a few hundred
    # steps; see the issue note)
    warm = write_scenario(tmp_path / "warm", duration=0.01, ckpt=150) if (tmp_path / "warm").mkdir() is None else None
    r = subprocess.run([sys.executable, "-m", "cosim", "run", str(warm), "--out", str(tmp_path / "warm_out"), "-q"],
                       capture_output=True, text=True, timeout=600, env=env)
    assert r.returncode == 0, r.stderr
    r = subprocess.run([sys.executable, "-m", "cosim", "run", str(scn), "--out", str(full), "-q"],
                       capture_output=True, text=True, timeout=600, env=env)
    assert r.returncode == 0, r.stderr
    p = subprocess.Popen([sys.executable, "-m", "cosim", "run", str(scn), "--out", str(killed), "-q"],
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
    deadline = time.time() + 300
    while time.time() < deadline:
        ck = list((killed / "checkpoints").glob("ckpt_*.npz")) if (killed / "checkpoints").exists() else []
        if len(ck) >= 2 or p.poll() is not None:
            break
        time.sleep(0.05)
    assert p.poll() is None, "the run finished before it could be killed; lengthen it"
    p.send_signal(signal.SIGKILL)
    p.wait()
    partial = xr.open_dataset(killed / "results.nc")  # still opens after the kill
    n_partial = partial.sizes["time"]
    partial.close()
    r = subprocess.run([sys.executable, "-m", "cosim", "resume", str(killed), "-q"],
                       capture_output=True, text=True, timeout=600, env=env)
    assert r.returncode == 0, r.stderr
    a, b = xr.open_dataset(full / "results.nc"), xr.open_dataset(killed / "results.nc")
    assert a.sizes["time"] == b.sizes["time"] > n_partial
    for name in a.data_vars:
        if name in ("wall_time",):
            continue
        np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)
    a.close()
    b.close()


@pytest.mark.slow
def test_demo_scenario_smooth_road(tmp_path):
    """The built-in demo (EQ1168G1, 60 km/h, smooth road, Table 1 pavement): the paper reports a
    mass-centre displacement range below 5 mm and an acceleration below g (Figs. 15-16); the pavement's
    energy balance error stays below 1 % of its total energy (issue requirement). Measured on the
    development machine: range 0.089 mm, max |a| 0.006 m/s^2, balance error 9e-15 relative."""
    import xarray as xr

    from cosim.config import load_builtin
    from cosim.jobs import run_scenario

    s = run_scenario(load_builtin("demo"), tmp_path / "demo", progress=False)
    assert s.status == "finished"
    ds = xr.open_dataset(tmp_path / "demo" / "results.nc")
    assert float(ds.cg_z.max() - ds.cg_z.min()) < 5e-3
    assert float(np.abs(ds.cg_az.values).max()) < 9.81
    assert np.nanmax(np.abs(ds.energy_balance_error_rel.values)) < 0.01
    ds.close()


@pytest.mark.integration
def test_unstable_run_stops_with_diagnosis_and_saved_state(tmp_path, monkeypatch):
    """Fault injection: the pavement is stepped at 1.5x its critical time step (bypassing the check that
    refuses such a dt). The health check stops the run with the step, time, worst node, layer and stable
    dt in the error, the state is saved for inspection, and the results written so far stay readable."""
    import xarray as xr

    import cosim.jobs as jobs
    from cosim.build import build_simulation
    from cosim.config import load_scenario, override
    from pavement.explicit import InstabilityError

    def unstable_build(scn, **kw):
        sim = build_simulation(scn, **kw)
        sim.pavement._set_dt_unchecked(1.5 * sim.pavement.critical_dt)
        sim.coupling.dt = sim.pavement.dt
        return sim

    monkeypatch.setattr(jobs, "build_simulation", unstable_build)
    scn = override(load_scenario(write_scenario(tmp_path, duration=0.02)), {"solver.health_every": 20})
    with pytest.raises(InstabilityError) as info:
        jobs.run_scenario(scn, tmp_path / "bad", progress=False)
    e = info.value
    assert e.step > 0 and e.stable_dt > 0 and e.layer in ("asphalt", "base", "subbase", "subgrade")
    assert str(e.step) in str(e) and e.layer in str(e)
    assert list((tmp_path / "bad" / "unstable").glob("ckpt_*.npz"))
    xr.open_dataset(tmp_path / "bad" / "results.nc").close()


@pytest.mark.integration
def test_coupled_static_state_reuses_one_solver_setup(tmp_path, monkeypatch):
    """The coupled static iteration of `cosim run` (cosim.build.static_solver: one StaticSolver,
    warm-started CG) gives the state of a fresh solve_static per call (the former behaviour) to the
    CG tolerance: contact forces to 1e-9 relative (measured 1e-12), displacement and reactions to
    1e-7 of their largest values (measured 2e-9 and 9e-9; rtol 1e-8). It assembles the stiffness
    and builds the AMG hierarchy once for all its solves (23 598 dofs: amg-cg), and the warm starts
    need fewer iterations than the cold first solve (measured 14, 6, 1)."""
    import pyamg

    from cosim import jobs
    from cosim.build import build_simulation
    from cosim.config import load_scenario
    from pavement import static as st

    from cosim.config import override

    # the Table 2 static solve of the former default boundary: the reference below is its one-shot solve
    scn = override(load_scenario(write_scenario(tmp_path)), {"pavement.boundary": "absorbing"})

    def fresh_solve(sim):
        # the dynamic run's initial state: relaxed branches (band damping, viscoelastic layers), long-term moduli
        layers = tuple(ly.long_term() for ly in sim.layers)

        def solve(f):
            r = st.solve_static(sim.mesh, layers, f, boundary="table2", analysis="dynamic",
                                formulation=sim.scenario.solver.formulation)
            return r.u, r.reactions
        return solve

    sim = build_simulation(scn)
    ref = sim.coupling.static_equilibrium(fresh_solve(sim), tol=scn.static.tolerance, max_iterations=scn.static.max_iterations)

    calls = {"assemble": 0, "amg": 0, "iterations": []}
    assemble, sa, solve = st.assemble_bsr, pyamg.smoothed_aggregation_solver, st.StaticSolver.solve

    def counted_assemble(*a, **k):
        calls["assemble"] += 1
        return assemble(*a, **k)

    def counted_sa(*a, **k):
        calls["amg"] += 1
        return sa(*a, **k)

    def recorded_solve(self, *a, **k):
        r = solve(self, *a, **k)
        calls["iterations"].append((r.info["method"], r.info["iterations"]))
        return r

    monkeypatch.setattr(st, "assemble_bsr", counted_assemble)
    monkeypatch.setattr(pyamg, "smoothed_aggregation_solver", counted_sa)
    monkeypatch.setattr(st.StaticSolver, "solve", recorded_solve)
    sim = build_simulation(scn)
    res = sim.coupling.static_equilibrium(jobs.static_solver(sim, "dynamic"), tol=scn.static.tolerance,
                                          max_iterations=scn.static.max_iterations)
    its = [n for _, n in calls["iterations"]]
    assert len(its) == res.iterations + 1 >= 3
    assert {m for m, _ in calls["iterations"]} == {"amg-cg"}
    assert calls["assemble"] == 1 and calls["amg"] == 1
    assert max(its[1:]) < its[0]
    assert res.iterations == ref.iterations
    assert np.abs(res.forces - ref.forces).max() <= 1e-9 * np.abs(ref.forces).max()
    assert np.abs(res.u - ref.u).max() <= 1e-7 * np.abs(ref.u).max()
    assert np.abs(res.reactions - ref.reactions).max() <= 1e-7 * np.abs(ref.reactions).max()
    assert np.array_equal(sim.pavement.u, res.u)


def test_multi_rate_vehicle_error_is_first_order_in_the_macro_step():
    """Multi-rate exchange (the vehicle stepped every k pavement steps, inputs held): against the
    single-rate run, the quarter car's error doubles with k (first order in k dt: measured ratios
    1.98-1.99; accepted 1.8-2.2). Measured at k = 2 on a class E road: 4.5e-6 m on a 3.8e-4 m
    mass-centre response (1.2 %); so multi-rate is an option for cheap vehicles' sake, not the default."""
    mesh = small_mesh()
    road = RoadProfile("E", seed=3).tabulated(-1.0, 6.0)
    res = {}
    for k in (1, 2, 4, 8):
        c, car, _ = quarter_car_coupling(mesh, road=road)
        c.options = CouplingOptions(speed=10.0, extrapolate=True, vehicle_every=k)
        c.k = k
        for _ in range(8 * (int(0.03 / c.dt) // 8)):
            c.step()
        c.exchange()
        res[k] = car.outputs()["cg_z"]
    e = np.array([abs(res[k] - res[1]) for k in (2, 4, 8)])
    ratios = e[1:] / e[:-1]
    assert np.all((ratios > 1.8) & (ratios < 2.2)), ratios


def test_cli_layered_and_export_inspect(tmp_path):
    """`cosim layered` runs the Burmister solver: a single layer's centre deflection is the closed form
    2 (1 - nu^2) p a / E (0.1 %)."""
    E, nu, F, p = 80e6, 0.4, 26160.0, 0.7e6
    a = math.sqrt(F / (math.pi * p))
    r = subprocess.run([sys.executable, "-m", "cosim", "layered", "--layers", f"{E},{nu}", "--load", f"0,0,{F},{p}",
                        "--points", "0,0,0"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    row = [ln for ln in r.stdout.splitlines() if ln.strip() and not ln.lstrip().startswith(("#", "x"))][-1]
    uz = float(row.split()[5])
    assert abs(-uz / (2 * (1 - nu**2) * p * a / E) - 1) < 1e-3


class _MotionQuarterCar:
    """The quarter car with its tyre inside (causality "motion"), for the exchange-path comparison."""

    causality = "motion"

    def __init__(self, car):
        self.car = car
        self.contact_names = car.contact_names
        self._zs = np.zeros(1)
        self._vzs = np.zeros(1)

    def __getattr__(self, name):
        return getattr(self.car, name)

    def set_surface_motion(self, z, vz):
        self._zs, self._vzs = np.array(z, float), np.array(vz, float)

    def contact_forces(self):
        from cosim.tyre import tyre_force

        z, vz = self.car.contact_motion()
        t = self.car.tyres()
        f = tyre_force(self._zs - z, self._vzs - vz, t.stiffness, t.damping)
        self.car.set_contact_forces(f)
        return f


@pytest.mark.parametrize("shape,profile,causality,k", [("rectangle", "uniform", "force", 1),
                                                       ("ellipse", "bowl", "force", 1),
                                                       ("rectangle", "bowl", "force", 3),
                                                       ("ellipse", "uniform", "motion", 1)])
def test_kernel_exchange_is_the_numpy_exchange_bit_for_bit(shape, profile, causality, k):
    """The compiled exchange (cosim.exchange: patch geometry, weights, sampling, BDF2 rate, tyre
    law, spreading, extrapolation) does the NumPy oracle's arithmetic (tests/exchange_oracle.py)
    operation by operation: over 250
    coupled steps on a rough road (patch sizes change every step; both causalities, multi-rate) every
    contact force, vehicle force, surface height/rate, patch size, the vehicle state and the
    pavement's displacement field are identical (exact equality)."""
    mesh = small_mesh()
    road = RoadProfile("D", seed=1).tabulated(-1.0, 6.0)
    runs = []
    for cls in (Coupling, NumpyCoupling):
        layers = table1_layers()[:4]
        pav = ExplicitSolver(mesh, layers, boundary="absorbing")
        car = QuarterCar(quarter_car_default(), speed=10.0, x0=1.0, y0=0.0)
        veh = car if causality == "force" else _MotionQuarterCar(car)
        c = cls(pav, SurfaceContact(mesh, outside="clip"), veh, PatchModel(shape=shape, profile=profile), road,
                CouplingOptions(speed=10.0, vehicle_every=k))
        f = car.static_equilibrium(np.zeros(1))
        c.f_now[:] = f
        c.f_prev[:] = f
        rows = []
        for _ in range(250):
            c.exchange()
            rows.append(np.concatenate([c.f_now, c.f_prev, np.ravel(c.f_vehicle), c.surface_z, c.surface_vz, c.road_z,
                                        c.patch_length, c.patch_width, car.get_state()["x"]]))
            c.advance()
        runs.append((np.array(rows), pav.u.copy(), pav.f_surface.copy()))
    (a, ua, fa), (b, ub, fb) = runs
    assert np.ptp(a[:, 0]) > 0 and np.all(a[:, 0] > 0)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ua, ub)
    np.testing.assert_array_equal(fa, fb)


@pytest.mark.integration
@pytest.mark.parametrize("roughness", ["none", "D"])
def test_compiled_exchange_of_the_exudyn_truck_equals_the_numpy_oracle(roughness):
    """The Exudyn truck (six contacts, through its public methods ``contact_xy``, ``contact_motion``,
    ``set_contact_forces``) exchanged by the compiled call against the NumPy oracle
    (tests/exchange_oracle.py). Over 200 coupled steps forces, surface motion, vehicle state and
    pavement field agree to 1e-14 relative (the bound of the former one-call path, whose matrix
    products summed in another order; both now use the vehicle's own ``B q``, so they agree exactly),
    on a smooth road and on a class D road with two coherent wheel tracks (the scenario default; each
    tyre's cubic-Hermite lookup of its own track is done inside the kernel, road_z compared too)."""
    from cosim.build import build_simulation
    from cosim.config import load_builtin, override

    mesh = {"length": 9.0, "width": 4.0, "h_fine": 0.2, "h_max": 0.6, "growth": 1.4, "fine_y": [[-1.4, 1.4]]}
    scn = override(load_builtin("demo"), {"pavement.mesh": mesh, "run.x_start": 6.5, "run.duration": 0.01,
                                          "static.enabled": False, "probes": [], "output.snapshot_times": [],
                                          "road.roughness": roughness, "road.seed": 3})
    runs = []
    for oracle in (False, True):
        sim = build_simulation(scn)
        c = sim.coupling
        if oracle:
            c = NumpyCoupling(sim.pavement, sim.contact, sim.vehicle, sim.patch_model, sim.road, c.options)
        f = np.asarray(sim.vehicle.static_equilibrium(np.zeros(len(sim.vehicle.contact_names))), float)
        c.f_now[:] = f
        c.f_prev[:] = f
        rows = []
        for _ in range(200):
            c.step()
            rows.append(np.concatenate([c.f_now, c.f_vehicle, c.surface_z, c.surface_vz, c.road_z, np.ravel(c.xy),
                                        sim.vehicle.get_state()["q"], sim.vehicle.contact_forces()]))
        runs.append((np.array(rows), sim.pavement.u.copy()))
    (a, ua), (b, ub) = runs
    assert np.ptp(a[:, 0]) > 0
    assert np.abs(a - b).max() <= 1e-14 * np.abs(b).max()
    assert np.abs(ua - ub).max() <= 1e-14 * np.abs(ub).max()
