"""Viscoelastic (Prony / generalised Maxwell) layers of the explicit solver.

Reference: a laterally confined column (one element across, sides fixed in
their normal direction, bottom fixed) is exactly a 1-D chain: node plane
masses ``rho A (h_below + h_above)/2`` joined by elements of stiffness
``k_e(t) = M_e(t) A / h_e`` with the constrained modulus ``M = lam + 2 mu``,
which relaxes like ``E`` at a constant Poisson's ratio. With the branch
histories as extra states the chain is a linear ODE ``x' = A x + b``, solved
here exactly by a matrix exponential (scipy), independently of the solver.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg as sla

from pavement.explicit import ExplicitSolver
from pavement.materials import Layer, lame_parameters, prony_table, table1_viscoelastic_layers
from pavement.mesh import LayeredMesh, preset_mesh
from pavement.response import ProbeSet

SIDE = 0.1  # [m] column cross-section side
H = 0.1  # [m] element height
F = -1000.0  # [N] total vertical surface load (down)


def _column(specs) -> LayeredMesh:
    """Column of ``n`` elements per ``(layer, n)`` spec, top to bottom."""
    nz = sum(n for _, n in specs)
    z = np.linspace(-nz * H, 0.0, nz + 1)
    slab = []
    for li, (_, n) in reversed(list(enumerate(specs))):
        slab += [li] * n
    return LayeredMesh(np.array([0.0, SIDE]), np.array([0.0, SIDE]), z, np.array(slab, np.int64),
                       tuple(ly.name for ly, _ in specs))


def _chain_reference(mesh: LayeredMesh, layers, force: float, times) -> np.ndarray:
    """Exact top displacement [m] of the viscoelastic chain under a step force applied at t = 0."""
    nz = mesh.shape[0]
    area = SIDE * SIDE
    h = mesh.dz
    tau, _, _ = prony_table(layers)
    m = tau.size
    mass = np.zeros(nz + 1)
    for e in range(nz):
        half = 0.5 * layers[mesh.slab_layer[e]].rho * area * h[e]
        mass[e] += half
        mass[e + 1] += half
    n = nz  # free planes 1..nz: state [u (n), v (n), q (nz * m)]
    N = 2 * n + nz * m
    A = np.zeros((N + 1, N + 1))
    for p in range(n):
        A[p, n + p] = 1.0
    for e in range(nz):
        ly = layers[mesh.slab_layer[e]]
        lam, mu = lame_parameters(ly.E, ly.nu)
        k = float(lam + 2.0 * mu) * area / h[e]
        weights = dict((t, g) for g, t in ly.prony)
        ends = [(e + 1, 1.0), (e, -1.0)]  # element strain d = u_{e+1} - u_e; plane 0 is fixed

        def add(coef, col, ends=ends):
            # element compression force coef * x[col] pushes plane e+1 up (-) and plane e down (+)
            for plane, sgn in ends:
                if plane >= 1:
                    A[n + plane - 1, col] -= sgn * coef / mass[plane]

        for plane, sgn in ends:
            if plane >= 1:
                add(sgn * k * ly.g_inf, plane - 1)
        for j, t in enumerate(tau):
            qc = 2 * n + e * m + j
            if t in weights:
                add(k * weights[t], qc)
            A[qc, qc] = -1.0 / t
            for plane, sgn in ends:
                if plane >= 1:
                    A[qc, n + plane - 1] += sgn
    A[n + nz - 1, N] = force / mass[nz]
    return np.array([sla.expm(A * t)[nz - 1, N] for t in times])


def _static_top(layers, modulus: str) -> float:
    """Static top displacement [m] of the 3 + 3 element column for ``E`` or ``E_long``."""
    out = 0.0
    for ly in layers:
        lam, mu = lame_parameters(getattr(ly, modulus), ly.nu)
        out += F * 3 * H / (float(lam + 2 * mu) * SIDE * SIDE)
    return out


def _run_column(mesh, layers, div: int, t_end: float, every: int = 25):
    s = ExplicitSolver(mesh, layers, boundary="fixed")
    s.dt = s.stable_dt / div
    s.f_surface[:, :] = F / 4.0
    ts, us = [], []
    while s.time < t_end:
        s.step(every)
        ts.append(s.time)
        us.append(s.u[2, -1, 0, 0])
    return s, np.array(ts), np.array(us)


LAYER_A = Layer("a", 0.3, E=2e7, E_static=2e7, nu=0.3, rho=2000.0, prony=((0.3, 0.003), (0.3, 0.03)))
#: same relaxation shape as LAYER_A (proportional weights), other g / g_inf: one combined history,
#: fused into the element pass with a per-slab factor (no Rayleigh beta)
LAYER_B_PROP = Layer("b", None, E=1e7, E_static=1e7, nu=0.25, rho=1800.0, prony=((0.2, 0.003), (0.2, 0.03)))
#: different shape: one force pass per relaxation time
LAYER_B_OWN = Layer("b", None, E=1e7, E_static=1e7, nu=0.25, rho=1800.0, prony=((0.4, 0.01),))
#: LAYER_A's normalised series and g_inf: the branches fold into the element pass (fused form)
LAYER_B_SAME = Layer("b", None, E=1e7, E_static=1e7, nu=0.25, rho=1800.0, prony=((0.3, 0.003), (0.3, 0.03)))


@pytest.mark.parametrize("lower, passes, fused", [(LAYER_B_PROP, 1, True), (LAYER_B_OWN, 3, False),
                                                  (LAYER_B_SAME, 1, True)])
def test_column_matches_exact_chain_second_order(lower, passes, fused):
    """Creep of a two-material viscoelastic column under a step load vs the exact ODE solution.

    Central differences count a load switched on at ``t_0`` over
    ``[t_0 - dt/2, t_0 + dt/2]``, so the reference load starts at ``-dt/2``.
    Tolerance: at dt = stable/4 the error is 0.08 %; asserted < 0.2 %, and the
    error must fall by > 3x when dt halves (second order gives 4x).
    """
    layers = (LAYER_A, lower)
    mesh = _column([(LAYER_A, 3), (lower, 3)])
    errs = []
    for div in (4, 8):
        s, ts, us = _run_column(mesh, layers, div, 0.1)
        assert s.viscoelastic.n_passes == passes and s.viscoelastic.fused == fused
        ref = _chain_reference(mesh, layers, F, ts + 0.5 * s.dt)
        errs.append(float(np.abs(us - ref).max() / np.abs(ref).max()))
    assert errs[0] < 2e-3, errs
    assert errs[0] / errs[1] > 3.0, errs
    # the branches matter here: by the end the column has crept well beyond its instantaneous deflection
    assert abs(ref[-1]) > 1.5 * abs(_static_top(layers, "E"))

def test_long_time_creep_reaches_long_term_static_deflection():
    """After many relaxation times the column rests at ``F / k(E g_inf)`` (mass damping removes the ringing)."""
    from dataclasses import replace

    la = replace(LAYER_A, alpha=300.0)
    lb = replace(LAYER_B_OWN, alpha=300.0)
    mesh = _column([(la, 3), (lb, 3)])
    s = ExplicitSolver(mesh, (la, lb), boundary="fixed")
    s.f_surface[:, :] = F / 4.0
    # creep runs on the retardation times tau / g_inf (up to 0.075 s here): 1.5 s leaves exp(-20)
    s.step(int(1.5 / s.dt))
    assert s.u[2, -1, 0, 0] == pytest.approx(_static_top((la, lb), "E_long"), rel=1e-6)
    e = s.energies()
    assert e["damping_viscoelastic"] > 0.0
    assert abs(e["balance_error_rel"]) < 1e-9


def test_energy_bookkeeping_and_dissipation_sign():
    """Coupled surface load on a small Table 1 box with viscoelastic asphalt: balance and positive creep dissipation."""
    mesh = preset_mesh("tiny")
    layers = table1_viscoelastic_layers()[:4]
    s = ExplicitSolver(mesh, layers, boundary="absorbing")
    assert s.viscoelastic is not None
    j, i = mesh.node_shape[1] // 2, mesh.node_shape[2] // 2
    s.f_surface[j, i] = -2e4
    last = 0.0
    for _ in range(6):
        s.step(150)
        e = s.energies()
        assert e["damping_viscoelastic"] >= last - 1e-12 * abs(e["external_work"])
        last = e["damping_viscoelastic"]
        assert e["viscoelastic_stored"] >= 0.0
        assert abs(e["balance_error_rel"]) < 1e-9
    assert last > 0.0


def test_state_roundtrip_is_bit_identical():
    mesh = preset_mesh("tiny")
    layers = table1_viscoelastic_layers()[:4]
    a = ExplicitSolver(mesh, layers, boundary="absorbing")
    a.f_surface[3, 4] = -1e4
    a.step(80)
    st = a.get_state()
    a.step(80)
    b = ExplicitSolver(mesh, layers, boundary="absorbing")
    b.set_state(st)
    b.step(80)
    assert np.array_equal(a.u, b.u) and np.array_equal(a.viscoelastic.Q, b.viscoelastic.Q)
    assert a.energies()["damping_viscoelastic"] == b.energies()["damping_viscoelastic"]


def test_elastic_limit_equals_elastic_solver():
    """Branches that relax far slower than the run act with the instantaneous modulus: equal to the elastic run."""
    from dataclasses import replace

    mesh = preset_mesh("tiny")
    el = table1_viscoelastic_layers()[:4]
    slow = (replace(el[0], prony=((0.5, 1e6),)),) + el[1:]
    elastic = (replace(el[0], prony=()),) + el[1:]
    a = ExplicitSolver(mesh, slow, boundary="fixed")
    b = ExplicitSolver(mesh, elastic, boundary="fixed")
    assert a.dt == b.dt  # the stable step is the instantaneous modulus's
    for s in (a, b):
        s.f_surface[3, 4] = -1e4
        s.step(300)
    # q relaxes by exp(-t/tau) ~ 1 - 1e-8 over the run: relative difference at that level
    assert np.abs(a.u - b.u).max() < 1e-6 * np.abs(b.u).max()


def test_probe_stress_uses_branches():
    """Stress in a viscoelastic layer = D(E) (g_inf eps(u) + sum g_j eps(q_j)): check against a direct evaluation."""
    mesh = preset_mesh("tiny")
    layers = table1_viscoelastic_layers()[:4]
    s = ExplicitSolver(mesh, layers, boundary="absorbing")
    s.f_surface[3, 4] = -1e4
    s.step(200)
    x, y = float(mesh.x[4]), float(mesh.y[3])
    pts = [[x + 0.01, y + 0.01, -0.01], [x + 0.01, y + 0.01, -0.3]]  # asphalt, base
    ps = ProbeSet(mesh, layers, pts, analysis="dynamic")
    assert ps.viscoelastic_points.tolist() == [0]
    with pytest.raises(ValueError, match="viscoelastic"):
        ps.stress(s.u)
    sig = ps.stress(s.u, s.viscoelastic.Q)
    ve = s.viscoelastic
    # direct: embed each history into a full field and take elastic stresses with E g_j
    lay0 = layers[0]
    expected = ProbeSet(mesh, [lay0.long_term()] + list(layers[1:]), pts, analysis="dynamic").stress(s.u)[0]
    for j, (g, _tau) in enumerate(lay0.prony):
        q = np.zeros_like(s.u)
        q[:, ve.ka:ve.kb + 1] = ve.Q[j]
        scaled = [Layer(lay0.name, lay0.thickness, E=lay0.E * g, E_static=lay0.E_static, nu=lay0.nu, rho=lay0.rho)]
        expected = expected + ProbeSet(mesh, scaled + list(layers[1:]), pts, analysis="dynamic").stress(q)[0]
    np.testing.assert_allclose(sig[0], expected, rtol=1e-12, atol=1e-9 * np.abs(expected).max())
    # the base probe is elastic and unaffected
    relaxed = [lay.long_term() for lay in layers]
    np.testing.assert_allclose(sig[1], ProbeSet(mesh, relaxed, pts, analysis="dynamic").stress(s.u)[1], rtol=1e-12)


def test_invalid_prony_terms_are_refused():
    with pytest.raises(ValueError, match="sum"):
        Layer("a", 0.1, E=1e9, E_static=1e9, nu=0.3, rho=2000.0, prony=((0.6, 0.1), (0.5, 1.0)))
    with pytest.raises(ValueError, match="tau"):
        Layer("a", 0.1, E=1e9, E_static=1e9, nu=0.3, rho=2000.0, prony=((0.2, -0.1),))
    with pytest.raises(ValueError, match="distinct"):
        Layer("a", 0.1, E=1e9, E_static=1e9, nu=0.3, rho=2000.0, prony=((0.2, 0.1), (0.2, 0.1)))


# ---------------------------------------------------------------------------- scenario level
def test_scenario_prony_keys_parse_dump_and_refuse():
    from cosim.config import ScenarioError, dump_toml, load_builtin, override, scenario_from_dict

    scn = override(load_builtin("demo"), {"pavement.layers_preset": "table1_viscoelastic"})
    asphalt = scn.pavement.build_layers()[0]
    assert asphalt.viscoelastic and asphalt.E_long == pytest.approx(1200e6)
    import tomllib

    again = scenario_from_dict(tomllib.loads(dump_toml(scn)))
    assert again.pavement.build_layers() == scn.pavement.build_layers()
    bad = [{"name": "a", "thickness": 0.1, "E": 1e9, "nu": 0.3, "rho": 2000.0, "prony": [[0.7, 0.1], [0.5, 0.2]]},
           {"name": "b", "E": 1e8, "nu": 0.3, "rho": 2000.0, "prony": [[1.5, 0.1]]}]
    with pytest.raises(ScenarioError) as ei:
        override(load_builtin("demo"), {"pavement.layers_preset": None, "pavement.layers": bad})
    msg = str(ei.value)
    assert "pavement.layers[0].prony" in msg and "sum" in msg
    assert "pavement.layers[1].prony[0][0]" in msg and "(0, 1)" in msg


@pytest.mark.integration
def test_coupled_run_starts_relaxed_without_transient(tmp_path):
    """A coupled run on viscoelastic asphalt starts from the long-term static state with relaxed branches.

    With the truck (nearly) at rest the first steps then hardly move the
    pavement: its kinetic energy after 60 steps is ~1e-10 J, as on the elastic
    pavement, against ~0.1 J from a start at the instantaneous-modulus static
    state (the wrong initial state). Asserted: < 1e-6 of the wrong start.
    Also checks the snapshot stresses on the (viscoelastic) surface and the energy balance.
    """
    import xarray as xr

    from cosim.build import build_simulation
    from cosim.config import load_builtin, override
    from cosim.build import static_solver
    from cosim.jobs import run_scenario

    changes = {"pavement.layers_preset": "table1_viscoelastic", "pavement.damping_ratio": 0.0,
               "pavement.mesh": {"length": 9.0, "width": 4.0, "h_fine": 0.2, "h_max": 0.6, "growth": 1.4,
                                 "fine_y": [[-1.4, 1.4]]},
               "run.duration": 0.006, "run.x_start": 6.5, "output.snapshot_times": [0.004],
               "output.snapshot_planes": ["surface", "base_top"], "probes": [], "solver.energy_every": 20}
    scn = override(load_builtin("demo"), changes)

    def kinetic_after(relaxed: bool) -> float:
        sim = build_simulation(override(scn, {"run.speed_kmh": 0.01}))
        solve = static_solver(sim, "dynamic")
        if not relaxed:
            from pavement.static import solve_static

            def solve(f, sim=sim):
                r = solve_static(sim.mesh, sim.layers, f, boundary="table2", analysis="dynamic")
                return r.u, r.reactions
        sim.coupling.static_equilibrium(solve, tol=scn.static.tolerance)
        for _ in range(60):
            sim.coupling.step()
        return sim.pavement.energies()["kinetic"]

    good, wrong = kinetic_after(True), kinetic_after(False)
    assert good < 1e-6 * wrong, (good, wrong)

    s = run_scenario(scn, tmp_path / "ve", progress=False)
    with xr.open_dataset(tmp_path / "ve" / "results.nc") as ds:
        sxz = ds["snap_surface_sxz"].values
        assert np.isfinite(sxz).all() and np.abs(sxz).max() > 0
        bal = ds["energy_balance_error"].values
        ref = np.abs(ds["energy_external_work"].values).max()
        assert ref > 0 and np.abs(bal).max() < 1e-6 * ref
    assert s is not None


@pytest.mark.integration
def test_interrupted_viscoelastic_run_resumes_bit_identical(tmp_path):
    """Checkpoints carry the branch histories: stop + ``resume_run`` equals the uninterrupted run bit for bit
    (including stresses on the viscoelastic surface, which depend on the histories)."""
    import xarray as xr

    from cosim.config import load_builtin, override
    from cosim.jobs import resume_run, run_scenario

    changes = {"pavement.layers_preset": "table1_viscoelastic", "pavement.damping_ratio": 0.0,
               "pavement.mesh": {"length": 9.0, "width": 4.0, "h_fine": 0.2, "h_max": 0.6, "growth": 1.4,
                                 "fine_y": [[-1.4, 1.4]]},
               "run.duration": 0.01, "run.x_start": 6.5, "output.snapshot_times": [0.008], "checkpoint.every": 100,
               "probes": [{"name": "s", "x": 6.0, "y": -1.095, "z": 0.0, "quantity": "sxz", "layer": "asphalt"}]}
    scn = override(load_builtin("demo"), changes)
    run_scenario(scn, tmp_path / "a", progress=False)
    run_scenario(scn, tmp_path / "b", progress=False, stop_after_steps=250)
    resume_run(tmp_path / "b", progress=False)
    with xr.open_dataset(tmp_path / "a" / "results.nc") as a, xr.open_dataset(tmp_path / "b" / "results.nc") as b:
        for v in ("probe_s", "cg_z", "contact_force", "snap_surface_sxz"):
            assert a[v].shape == b[v].shape and np.array_equal(a[v].values, b[v].values), v
        assert np.abs(a["probe_s"].values).max() > 0


@pytest.mark.parametrize("damping", [0.0, 0.05])
def test_fused_form_equals_separate_pass(monkeypatch, damping):
    """The fused form (branch field read by the element pass) and the separate force pass are the same model.

    Same mesh, loads and steps; the separate path is forced by refusing the
    fused coefficients. Agreement to round-off (1e-11 of the largest
    displacement), with and without Rayleigh damping in the viscoelastic slabs.
    """
    from pavement.viscoelastic import MaxwellBranches

    mesh = preset_mesh("tiny")
    layers = tuple(ly.with_damping_ratio(damping) if damping else ly for ly in table1_viscoelastic_layers()[:4])

    def run():
        s = ExplicitSolver(mesh, layers, boundary="absorbing")
        s.f_surface[3, 4] = -1e4
        s.step(300)
        return s

    fused = run()
    monkeypatch.setattr(MaxwellBranches, "fused_coefficients", lambda self, beta: None)
    separate = run()
    assert fused.viscoelastic.fused and not separate.viscoelastic.fused
    assert fused.dt == separate.dt
    scale = np.abs(separate.u).max()
    assert np.abs(fused.u - separate.u).max() < 1e-11 * scale
    np.testing.assert_allclose(fused.viscoelastic.Q, separate.viscoelastic.Q, rtol=0, atol=1e-11 * scale)
    ef, es = fused.energies(), separate.energies()
    assert abs(ef["balance_error_rel"]) < 1e-9 and abs(es["balance_error_rel"]) < 1e-9
    assert ef["damping"] == pytest.approx(es["damping"], rel=1e-6)
    if damping:
        assert math.isnan(ef["damping_viscoelastic"])  # not separable from beta damping in the fused form
    else:
        assert ef["damping_viscoelastic"] == pytest.approx(es["damping_viscoelastic"], rel=1e-6)


def test_memory_estimate_counts_the_branches():
    """The pre-run memory estimate includes the viscoelastic arrays (within 2 %, as for elastic meshes)."""
    from pavement.mesh import layered_mesh

    mesh = layered_mesh(4.0, 2.0, (0.15, 0.34, 0.2, 2.0), h_fine=0.05, h_max=0.2, growth=1.2, fine_y=[(-0.3, 0.3)])
    layers = table1_viscoelastic_layers()[:4]
    s = ExplicitSolver(mesh, layers, boundary="absorbing")
    est = ExplicitSolver.estimate_memory(mesh, layers=layers)
    assert abs(s.memory_bytes() - est) <= 0.02 * est
    assert est > ExplicitSolver.estimate_memory(mesh)
