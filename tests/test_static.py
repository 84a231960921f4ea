"""Static solver (pavement.static): assembly, constraints, reactions and validations.

Validation references: Boussinesq / Love closed forms for a uniform circular load on a homogeneous
half-space, and our Burmister solver (pavement.layered_elastic, an independent code) for the
Table 1 structure. The default run keeps coarse versions; the refinement studies are marked slow.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pavement import amg, runtime
from pavement import static as st
from pavement.contact import Patches, patch_weights, spread
from pavement.element import brick_stiffness
from pavement.materials import Layer, material_arrays, table1_layers
from pavement.mesh import LayeredMesh, graded_axis, layered_mesh, preset_mesh
from pavement.response import ProbeSet
from pavement.static import (
    StaticSolver,
    assemble_bsr,
    assemble_stiffness,
    boundary_mask,
    rigid_body_modes,
    solve_static,
    to_component_major,
    to_node_major,
)


# --------------------------------------------------------------------------------------------------
# assembly
# --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("formulation", ["incompatible", "full"])
def test_assembly_matches_reference_element(formulation):
    """Global K equals the dense assembly of pavement.element.brick_stiffness (the specification) on a
    graded two-layer mesh, in the component-major dof order. Independent code path; 1e-13 relative."""
    m = layered_mesh((0.0, 1.0), (-0.4, 0.5), [0.15, 0.3], h_fine=0.15, h_max=0.4, growth=1.6, fine_x=[(0.0, 0.3)])
    layers = table1_layers()
    K = assemble_stiffness(m, layers, "static", formulation)
    mat = material_arrays(layers, "static")
    nnz_, nny, nnx = m.node_shape
    N = m.n_nodes
    Kr = np.zeros((3 * N, 3 * N))
    for k in range(nnz_ - 1):
        for j in range(nny - 1):
            for i in range(nnx - 1):
                L = m.slab_layer[k]
                Ke = brick_stiffness(m.dx[i], m.dy[j], m.dz[k], mat.lam[L], mat.mu[L], formulation)
                nodes = [((k + bz) * nny + j + by) * nnx + i + bx for bz in (0, 1) for by in (0, 1) for bx in (0, 1)]
                dofs = [c * N + n for n in nodes for c in range(3)]
                Kr[np.ix_(dofs, dofs)] += Ke
    assert K.has_sorted_indices
    assert np.abs(K.toarray() - Kr).max() <= 1e-13 * np.abs(Kr).max()
    # node-major BSR is the same operator
    B = assemble_bsr(m, layers, "static", formulation).toarray()
    perm = (np.arange(3)[None, :] * N + np.arange(N)[:, None]).ravel()  # node-major -> component-major
    assert np.abs(B - Kr[np.ix_(perm, perm)]).max() <= 1e-13 * np.abs(Kr).max()


def test_rigid_modes_are_null_space():
    """K times each rigid-body mode vanishes (free box): conservation law, 1e-10 relative."""
    m = preset_mesh("tiny")
    K = assemble_bsr(m, table1_layers())
    B = rigid_body_modes(m)
    scale = abs(K).max() * np.abs(B).max(axis=0)
    assert np.all(np.abs(K @ B).max(axis=0) <= 1e-10 * scale * m.n_nodes ** 0.0)


def test_dof_order_helpers_roundtrip():
    m = preset_mesh("tiny")
    rng = np.random.default_rng(0)
    u = rng.standard_normal((3,) + m.node_shape)
    v = to_node_major(u)
    assert v[3 * 5 + 2] == u.reshape(3, -1)[2, 5]
    assert np.array_equal(to_component_major(v, m.node_shape), u)


# --------------------------------------------------------------------------------------------------
# constraints, reactions, methods
# --------------------------------------------------------------------------------------------------
def _oedometer_forces(m, q):
    wx = np.zeros(m.x.size)
    wx[:-1] += 0.5 * m.dx
    wx[1:] += 0.5 * m.dx
    wy = np.zeros(m.y.size)
    wy[:-1] += 0.5 * m.dy
    wy[1:] += 0.5 * m.dy
    return -q * np.outer(wy, wx)


@pytest.mark.parametrize("method", ["direct", "amg-cg"])
def test_layered_oedometer_exact(method):
    """1-D layered column: fixed bottom, rollers on all sides (Table 2 sides), uniform pressure q on top.
    Exact: u_z(0) = -q sum_i h_i / (lam_i + 2 mu_i) (linear field per layer, reproduced exactly by the
    element); reactions balance the load. Tolerance 1e-8 relative (solver rtol 1e-10)."""
    layers = table1_layers()
    m = layered_mesh((0.0, 1.0), (-0.5, 0.5), [0.15, 0.34, 0.2, 2.0], h_fine=0.25, h_max=0.5, h_surface=0.05, growth=1.5)
    q = 0.7e6
    res = solve_static(m, layers, _oedometer_forces(m, q), method=method, rtol=1e-10)
    mat = material_arrays(layers, "static")
    M = mat.lam + 2 * mat.mu
    expected = -q * sum(t / M[i] for i, t in enumerate([0.15, 0.34, 0.2, 2.0]))
    assert np.allclose(res.u[2, -1], expected, rtol=1e-8)
    assert np.allclose(res.u[:2], 0.0, atol=1e-8 * abs(expected))
    assert res.info["method"] == method and res.info["residual"] < 1e-9
    Fz = q * 1.0 * 1.0
    assert abs(res.reactions[2].sum() - Fz) < 1e-8 * Fz
    mask = boundary_mask(m, "table2")
    assert np.all(res.reactions[~mask] == 0.0)


def test_reactions_balance_point_loads_and_methods_agree():
    """Equilibrium (conservation): reactions + loads sum to zero in every component and their moment
    about the vertical axis through the origin; direct and AMG-CG agree to the CG tolerance."""
    m = preset_mesh("tiny")
    layers = table1_layers()
    f = np.zeros((3,) + m.node_shape)
    f[2, -1, 2, 5] = -2e4
    f[0, -1, 3, 9] = 3e3  # horizontal traction, carried by rollers and bottom
    r1 = solve_static(m, layers, f, method="direct")
    r2 = solve_static(m, layers, f, method="amg-cg", rtol=1e-10)
    tot = (r1.reactions + f).reshape(3, -1).sum(axis=1)
    assert np.all(np.abs(tot) <= 1e-8 * 2e4)
    assert np.abs(r1.u - r2.u).max() <= 1e-7 * np.abs(r1.u).max()
    for bc in ("table2_roller", "bottom_fixed_only"):
        r = solve_static(m, layers, f, boundary=bc)
        assert np.all(np.abs((r.reactions + f).reshape(3, -1).sum(axis=1)) <= 1e-8 * 2e4)


def test_surface_force_shape_and_bad_input():
    m = preset_mesh("tiny")
    layers = table1_layers()
    f2 = np.zeros(m.node_shape[1:])
    f2[2, 5] = -1e4
    r = solve_static(m, layers, f2)
    assert r.u[2, -1, 2, 5] < 0
    with pytest.raises(ValueError, match="f_ext"):
        solve_static(m, layers, np.zeros(7))
    with pytest.raises(ValueError, match="boundary"):
        solve_static(m, layers, f2, boundary="clamped")
    with pytest.raises(ValueError, match="method"):
        solve_static(m, layers, f2, method="jacobi")
    with pytest.raises(ValueError, match="layer"):
        solve_static(m, layers[:2], f2)
    with pytest.raises(ValueError, match="analysis"):
        solve_static(m, layers, f2, analysis="quasi")


def test_refuses_when_memory_is_short(monkeypatch):
    """The solver estimates memory before assembling and refuses with a clear message."""
    m = preset_mesh("tiny")
    monkeypatch.setattr(runtime, "available_memory", lambda: 1000)
    with pytest.raises(MemoryError, match="GiB"):
        solve_static(m, table1_layers(), np.zeros(m.node_shape[1:]))


def test_static_vs_dynamic_modulus():
    """analysis='dynamic' uses E (stiffer asphalt and base): smaller deflection than E_static."""
    m = preset_mesh("tiny")
    f = np.zeros(m.node_shape[1:])
    f[2, 5] = -1e4
    us = solve_static(m, table1_layers(), f).u[2, -1, 2, 5]
    ud = solve_static(m, table1_layers(), f, analysis="dynamic").u[2, -1, 2, 5]
    assert ud > us  # both negative


# --------------------------------------------------------------------------------------------------
# reusable solver: one setup, many loads
# --------------------------------------------------------------------------------------------------
def _multilevel_mesh():
    """Table 1 layers on a 3 m x 2 m box, h = 0.15 m in |y| < 0.5 m: 6804 dofs, a two-level AMG
    hierarchy and ~19 CG iterations to 1e-8 (the tiny preset is below the coarsest-level size of the
    hierarchy: one exact solve, one iteration)."""
    return layered_mesh(length=3.0, width=2.0, thicknesses=(0.15, 0.34, 0.2, 2.0), h_fine=0.15, h_max=0.6,
                        growth=1.4, fine_y=[(-0.5, 0.5)], layer_names=("asphalt", "base", "subbase", "subgrade"))


def _two_loads(m):
    f1 = np.zeros((3,) + m.node_shape)
    f1[2, -1, 4, 6] = -2e4
    f1[0, -1, 8, 12] = 3e3  # horizontal traction
    f2 = np.zeros(m.node_shape[1:])
    f2[7:10, 13:18] = -5e3  # a surface patch elsewhere
    return f1, f2


def test_reused_solver_matches_fresh_solves_and_sets_up_once(monkeypatch):
    """Two different loads through one StaticSolver (amg-cg, rtol 1e-10) against a fresh solve_static
    each and the direct solution: agree to 1e-7 of the largest displacement, as direct and AMG-CG in
    test_reactions_balance_point_loads_and_methods_agree; reactions to 1e-7 of the largest. The
    stiffness is assembled and the AMG hierarchy built once for both solves."""
    import pyamg

    m = _multilevel_mesh()
    layers = table1_layers()
    f1, f2 = _two_loads(m)
    calls = {"assemble": 0, "amg": 0}
    assemble, sa = st.assemble_bsr, pyamg.smoothed_aggregation_solver

    def counted_assemble(*a, **k):
        calls["assemble"] += 1
        return assemble(*a, **k)

    def counted_sa(*a, **k):
        calls["amg"] += 1
        return sa(*a, **k)

    monkeypatch.setattr(st, "assemble_bsr", counted_assemble)
    monkeypatch.setattr(pyamg, "smoothed_aggregation_solver", counted_sa)
    solver = StaticSolver(m, layers, method="amg-cg", rtol=1e-10)
    reused = [solver.solve(f1), solver.solve(f2)]
    assert calls == {"assemble": 1, "amg": 1}
    assert solver.n_solves == 2 and solver.t_setup > 0
    assert not reused[0].info["reused"] and reused[1].info["reused"]
    assert reused[1].info["t_assemble"] == 0.0 and reused[1].info["t_setup"] == 0.0
    assert reused[0].info["t_assemble"] > 0 and reused[0].info["t_setup"] > 0
    for f, r in zip((f1, f2), reused):
        fresh = solve_static(m, layers, f, method="amg-cg", rtol=1e-10)
        exact = solve_static(m, layers, f, method="direct")
        scale = np.abs(exact.u).max()
        assert r.info["iterations"] > 5 and r.info["residual"] <= 1e-10
        assert np.abs(r.u - fresh.u).max() <= 1e-7 * scale
        assert np.abs(r.u - exact.u).max() <= 1e-7 * scale
        assert np.abs(r.reactions - exact.reactions).max() <= 1e-7 * np.abs(exact.reactions).max()
    assert calls == {"assemble": 5, "amg": 3}  # the fresh solves set up their own


@pytest.mark.parametrize("smoother", ["colour", "lexicographic"])
def test_reused_setup_is_the_fresh_setup(monkeypatch, smoother):
    """With the fine-level sweep order fixed (instead of timed at each setup), a load solved through a
    StaticSolver after another load is bit-for-bit the fresh solve_static result: the kept hierarchy
    is the one a fresh setup builds (seeded pyamg setup, deterministic kernels), and a solve leaves
    no state behind. An unknown order is refused."""
    monkeypatch.setattr(amg, "FINE_SMOOTHER", smoother)
    m = _multilevel_mesh()
    layers = table1_layers()
    f1, f2 = _two_loads(m)
    solver = StaticSolver(m, layers, method="amg-cg")
    solver.solve(f1)
    r = solver.solve(f2)
    fresh = solve_static(m, layers, f2, method="amg-cg")
    assert r.info["iterations"] == fresh.info["iterations"] > 5
    assert np.array_equal(r.u, fresh.u) and np.array_equal(r.reactions, fresh.reactions)
    assert (solver._fine.colours is None) == (smoother == "lexicographic")
    monkeypatch.setattr(amg, "FINE_SMOOTHER", "jacobi")
    with pytest.raises(ValueError, match=r"pavement\.amg\.FINE_SMOOTHER='jacobi' must be"):
        StaticSolver(m, layers, method="amg-cg").solve(f2)


def test_warm_start_needs_fewer_iterations():
    """Warm start from the solution of a nearby load (2 % larger plus a small extra force, like the
    contact forces between coupled static iterations): fewer CG iterations than a cold start
    (measured 12 against 14; with the 1e-4 force changes of a coupled iteration 6 against 14), the
    same solution to the CG tolerance (1e-7 of the largest
    displacement); started from the converged solution itself: zero iterations. An unrelated load
    started from another load's solution still converges to the same tolerance."""
    m = _multilevel_mesh()
    f1, f2 = _two_loads(m)
    solver = StaticSolver(m, table1_layers(), method="amg-cg")
    r1 = solver.solve(f1)
    g = 1.02 * f1
    g[2, -1, 4, 7] = -1e3
    cold = solver.solve(g)
    warm = solver.solve(g, x0=r1.u)
    assert warm.info["warm_start"] and not cold.info["warm_start"]
    assert 0 < warm.info["iterations"] < cold.info["iterations"]
    assert warm.info["residual"] <= 1e-8
    scale = np.abs(cold.u).max()
    assert np.abs(warm.u - cold.u).max() <= 1e-7 * scale
    again = solver.solve(g, x0=solve_static(m, table1_layers(), g, method="direct").u)
    assert again.info["iterations"] == 0 and np.abs(again.u - cold.u).max() <= 1e-7 * scale
    other = solver.solve(f2, x0=r1.u)
    exact = solve_static(m, table1_layers(), f2, method="direct")
    assert other.info["residual"] <= 1e-8
    assert np.abs(other.u - exact.u).max() <= 1e-7 * np.abs(exact.u).max()
    with pytest.raises(ValueError, match="x0"):
        solver.solve(g, x0=np.zeros(m.node_shape))


def test_reused_direct_factorization_matches_fresh_solves():
    """Direct method: one LU factorization for two loads gives the fresh solve_static results to
    1e-12 relative (same factors, same order); x0 is ignored."""
    m = preset_mesh("tiny")
    layers = table1_layers()
    f1 = np.zeros((3,) + m.node_shape)
    f1[2, -1, 2, 5] = -2e4
    f1[0, -1, 3, 9] = 3e3
    f2 = np.zeros(m.node_shape[1:])
    f2[1:4, 10:14] = -5e3
    solver = StaticSolver(m, layers, method="direct")
    a = solver.solve(f1)
    b = solver.solve(f2, x0=a.u)
    assert b.info["reused"] and not b.info["warm_start"] and b.info["iterations"] == 0
    for f, r in ((f1, a), (f2, b)):
        fresh = solve_static(m, layers, f, method="direct")
        assert np.abs(r.u - fresh.u).max() <= 1e-12 * np.abs(fresh.u).max()
        assert np.abs(r.reactions - fresh.reactions).max() <= 1e-12 * np.abs(fresh.reactions).max()
    # a zero load needs no solve and returns zeros
    z = solver.solve(np.zeros(m.node_shape[1:]))
    assert np.all(z.u == 0.0) and np.all(z.reactions == 0.0)


# --------------------------------------------------------------------------------------------------
# Boussinesq: uniform circular load on a homogeneous half-space
# --------------------------------------------------------------------------------------------------
BOUS_E, BOUS_NU, BOUS_P, BOUS_A = 100e6, 0.3, 0.7e6, 1.0


def boussinesq_fe(n: int, D: float, h_max: float = 10.0, growth: float = 1.3, z_fine: float = 1.0):
    """Quarter model (symmetry planes x = 0, y = 0 are the Table 2 rollers) of a box D x D x D
    (in units of the load radius a = 1 m), fixed bottom; h = a/n up to r = 1.05 a and depth z_fine a.

    Returns dict: ``ratio`` centre deflection / (2 (1 - nu^2) p a / E); ``zs`` depths of the
    centroids of the corner element column (0.2 a .. 4 a); ``szz`` FE s_zz there (r = a/(2n) sqrt 2);
    ``szz_exact`` the exact half-space s_zz at the same points (closed form of
    pavement.layered_elastic.halfspace_circular_load); ``szz_axis`` FE s_zz on the axis (element
    corner) and ``szz_axis_exact`` = -p [1 - z^3/(a^2 + z^2)^1.5].
    """
    from pavement.layered_elastic import CircularLoad, halfspace_circular_load

    a = BOUS_A
    layer = [Layer("soil", 1.0, E=BOUS_E, E_static=BOUS_E, nu=BOUS_NU, rho=2000.0)]
    x = graded_axis(0.0, D * a, a / n, h_max * a, growth, fine=[(0.0, 1.05 * a)])
    z = graded_axis(-D * a, 0.0, a / n, h_max * a, growth, fine=[(-z_fine * a, 0.0)])
    m = LayeredMesh(x, x.copy(), z, np.zeros(z.size - 1, dtype=np.int64), ("soil",))
    w = patch_weights(m, Patches(0.0, 0.0, 2 * a, 2 * a, "ellipse"), outside="clip")
    f = np.zeros(m.node_shape[1:])
    spread(w, [-BOUS_P * math.pi * a * a], f)  # the mesh keeps the quarter on x, y >= 0
    res = solve_static(m, layer, f)
    w0 = 2 * (1 - BOUS_NU**2) * BOUS_P * a / BOUS_E
    zc = 0.5 * (m.z[1:] + m.z[:-1])
    zs = -zc[(zc > -4 * a) & (zc < -0.2 * a)]
    xc = 0.5 * (m.x[0] + m.x[1])
    pts = np.stack([np.full(zs.size, xc), np.full(zs.size, xc), -zs], axis=1)
    axis = pts.copy()
    axis[:, :2] = 0.0
    return {
        "mesh": m, "result": res, "ratio": -res.u[2, -1, 0, 0] / w0, "zs": zs,
        "szz": ProbeSet(m, layer, pts).stress(res.u)[:, 2],
        "szz_exact": halfspace_circular_load(BOUS_E, BOUS_NU, CircularLoad(0.0, 0.0, a, BOUS_P), pts).stress[:, 2],
        "szz_axis": ProbeSet(m, layer, axis).stress(res.u)[:, 2],
        "szz_axis_exact": -BOUS_P * (1 - zs**3 / (a * a + zs * zs) ** 1.5),
    }


def test_boussinesq_coarse():
    """Centre deflection of a uniform circular load (p, a) on a half-space, 2 (1 - nu^2) p a / E
    (Boussinesq/Love), with a coarse quarter model (h = a/2, box 100 a deep and wide, ~6900
    elements). The truncated box is stiffer by ~0.7 % at 100 a (measured: deflection ~ 1/D
    between 50 a and 200 a); tolerance 3 % (measured 1.8 % low). s_zz at the element centroids
    near the axis vs the exact half-space solution at the same points: measured max error 3.1 % of
    p at this coarse size (tolerance 5 % of p; the slow test shows it converging); on the axis
    itself (element corners) vs -p [1 - z^3/(a^2 + z^2)^1.5]: measured 9.5 % of p (tolerance 12 %)."""
    r = boussinesq_fe(2, 100.0)
    assert abs(r["ratio"] - 1) < 0.03, r["ratio"]
    assert r["ratio"] < 1  # truncation and discretisation both stiffen
    assert np.abs(r["szz"] - r["szz_exact"]).max() < 0.05 * BOUS_P
    assert np.abs(r["szz_axis"] - r["szz_axis_exact"]).max() < 0.12 * BOUS_P
    assert np.all(r["szz"] < 0)  # compression negative


@pytest.mark.slow
def test_boussinesq_convergence():
    """Refinement h = a/2, a/4, a/8 (box 200 a, fine to 4 a depth): the centre-deflection error vs
    2 (1 - nu^2) p a / E decreases monotonically and ends within 1 % (truncation at 200 a is about
    0.35 %, the FE is stiffer); the s_zz error near the axis (element centroids, depth 0.2 a .. 4 a,
    vs the exact half-space solution at the same points) decreases and ends below 2 % of p."""
    errs, serrs = [], []
    for n in (2, 4, 8):
        r = boussinesq_fe(n, 200.0, z_fine=4.0)
        errs.append(abs(r["ratio"] - 1))
        serrs.append(np.abs(r["szz"] - r["szz_exact"]).max() / BOUS_P)
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 0.01
    assert serrs[0] > serrs[1] > serrs[2] and serrs[2] < 0.02


# --------------------------------------------------------------------------------------------------
# Table 1 structure vs Burmister (pavement.layered_elastic)
# --------------------------------------------------------------------------------------------------
#: one rear tyre of the 16 t EQ1168G1: rear axle 2/3 of the weight over four tyres
TYRE_FORCE = 2.0 / 3.0 * 16000 * 9.81 / 4
TYRE_PRESSURE = 0.7e6
TYRE_RADIUS = math.sqrt(TYRE_FORCE / (math.pi * TYRE_PRESSURE))
DUAL_SPACING = 0.32  # centre-to-centre [m]; to be confirmed against the vehicle preset
BASIN_OFFSETS = np.array([0.0, 0.2, 0.3, 0.45, 0.6, 0.9, 1.2, 1.8])


def table1_mesh(depth: float, lat_x: float, lat_y: float, y_load: float, n: int = 4,
                h_max: float = 3.0, growth: float = 1.3) -> LayeredMesh:
    """Quarter model x in [0, lat_x], y in [0, lat_y] of the Table 1 layers (natural soil below
    2.69 m down to ``depth``); h = a/n under the tyre and in the top 0.2 m."""
    a = TYRE_RADIUS
    h = a / n
    x = graded_axis(0.0, lat_x, h, h_max, growth, fine=[(0.0, 1.05 * a)])
    y = graded_axis(0.0, lat_y, h, h_max, growth, fine=[(max(0.0, y_load - 1.05 * a), y_load + 1.05 * a)])
    tops = [0.15, 0.49, 0.69, 2.69]
    z = graded_axis(-depth, 0.0, h, h_max, growth, fine=[(-0.2, 0.0)], breakpoints=[-t for t in tops if t < depth])
    zc = 0.5 * (z[1:] + z[:-1])
    sl = np.clip(np.searchsorted(np.array([0.0] + tops), -zc) - 1, 0, 4).astype(np.int64)
    return LayeredMesh(x, y, z, sl, tuple(ly.name for ly in table1_layers()))


def table1_fe(m: LayeredMesh, y_load: float, shape: str = "ellipse"):
    """FE response under a tyre centred at (0, y_load) (mirrored by the symmetry planes).

    Returns dict: basin u_z at BASIN_OFFSETS along x through the tyre centre, e_zz at the top of
    the base and e_xx, e_yy at the bottom of the asphalt under the tyre centre (tensor strains).
    """
    a = TYRE_RADIUS
    if shape == "ellipse":
        P = Patches(0.0, y_load, 2 * a, 2 * a, "ellipse")
    else:
        s = math.sqrt(math.pi) * a  # square of the same area
        P = Patches(0.0, y_load, s, s, "rectangle")
    w = patch_weights(m, P, outside="clip")
    f = np.zeros(m.node_shape[1:])
    spread(w, [-TYRE_FORCE], f)
    layers = table1_layers()
    res = solve_static(m, layers, f)
    pts = np.stack([BASIN_OFFSETS, np.full(BASIN_OFFSETS.size, y_load), np.zeros(BASIN_OFFSETS.size)], axis=1)
    ub = ProbeSet(m, layers, pts).displacement(res.u)[:, 2]
    ps = ProbeSet(m, layers, [[0.0, y_load, -0.15]] * 2, layer=["base", "asphalt"])
    e = ps.strain(res.u)
    return {"basin": ub, "ezz_base": e[0, 2], "exx_asphalt": e[1, 0], "eyy_asphalt": e[1, 1], "info": res.info}


def table1_burmister(y_load: float, dual: bool, rigid_below: float | None = None):
    """Burmister reference; ``rigid_below`` replaces the material below that depth by a 1000x stiffer
    half-space (a bonded, nearly rigid base: like the FE's fixed bottom)."""
    from pavement.layered_elastic import (
        CircularLoad,
        ElasticLayer,
        elastic_layers_from,
        layered_response,
    )

    bl = elastic_layers_from(table1_layers(), "static")
    if rigid_below is not None:
        bl = bl[:4]
        if rigid_below > 2.69 + 1e-9:
            bl.append(ElasticLayer(80e6, 0.4, rigid_below - 2.69))
        bl.append(ElasticLayer(80e9, 0.4, None))
    loads = [CircularLoad.from_force(0.0, y_load, TYRE_FORCE, TYRE_PRESSURE)]
    if dual:
        loads.append(CircularLoad.from_force(0.0, -y_load, TYRE_FORCE, TYRE_PRESSURE))
    pts = np.stack([BASIN_OFFSETS, np.full(BASIN_OFFSETS.size, y_load), np.zeros(BASIN_OFFSETS.size)], axis=1)
    ub = layered_response(bl, loads, pts).displacement[:, 2]
    below = layered_response(bl, loads, [[0.0, y_load, -0.15]], interface_side="below").strain[0]
    above = layered_response(bl, loads, [[0.0, y_load, -0.15]], interface_side="above").strain[0]
    return {"basin": ub, "ezz_base": below[2], "exx_asphalt": above[0], "eyy_asphalt": above[1]}


def test_table1_fixed_bottom_model_vs_burmister_rigid_base():
    """Paper's Model 1 geometry (2.69 m deep, fixed bottom; quarter of 15 m x 10 m), one tyre, coarse
    mesh (h = a/2): centre deflection vs Burmister with a (nearly) rigid bonded base at 2.69 m
    (E = 80 GPa half-space below 2.69 m: the like-for-like layered solution; lateral boundaries at
    5-7.5 m are the remaining difference): within 3 % (measured -0.9 %; -0.5 % at h = a/4 and
    a/8). The same FE model is far below the Burmister half-space (natural soil infinitely deep):
    measured ratio 0.76 (the paper's Model 1 had infinite elements below 2.69 m and found 4 %);
    asserted only as < 0.85 to pin the sign and size of the effect."""
    m = table1_mesh(2.69, 7.5, 5.0, 0.0, n=2)
    fe = table1_fe(m, 0.0)
    rb = table1_burmister(0.0, False, rigid_below=2.69)
    hs = table1_burmister(0.0, False)
    assert abs(fe["basin"][0] / rb["basin"][0] - 1) < 0.03, fe["basin"][0] / rb["basin"][0]
    assert fe["basin"][0] / hs["basin"][0] < 0.85


@pytest.mark.slow
@pytest.mark.parametrize("dual", [False, True])
def test_table1_deep_extension_vs_burmister(dual):
    """Table 1 structure with the natural soil (80 MPa, nu 0.4) extended to 100 m depth and 100 m
    laterally (quarter model, h = a/4, ~40 000-46 000 elements, direct solve ~80 s), one rear tyre
    (26.16 kN, 0.7 MPa, a = 0.109 m) or the dual pair (0.32 m): centre deflection vs the Burmister
    half-space (independent code) within 3 % (measured -1.2 % single, -1.6 % dual; the truncation
    at 100 m accounts for -0.7 % / -0.9 %: Burmister with a rigid base at 100 m). Interface strains
    converge only like h (2.69 m model: e_zz top of base -16 %, -9 %, -4.4 % at h = a/2, a/4, a/8);
    at h = a/4 measured e_zz(top of base) -9.1 % / -9.8 % and e_xx(bottom of asphalt) +6.3 % /
    +7.6 %, asserted within 15 %."""
    y_load = 0.5 * DUAL_SPACING if dual else 0.0
    m = table1_mesh(100.0, 100.0, 100.0, y_load, n=4, h_max=8.0)
    fe = table1_fe(m, y_load)
    hs = table1_burmister(y_load, dual)
    assert abs(fe["basin"][0] / hs["basin"][0] - 1) < 0.03
    assert abs(fe["ezz_base"] / hs["ezz_base"] - 1) < 0.15
    assert abs(fe["exx_asphalt"] / hs["exx_asphalt"] - 1) < 0.15
