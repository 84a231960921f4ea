"""The far field (pavement.farfield): mapped infinite elements below and beside the box.

References: an independent isoparametric integration of the mapped element (generic 3-D Jacobian,
Gauss-Legendre in 1/t), Boussinesq/Love (uniform circular load on a homogeneous half-space), our
Burmister solver (pavement.layered_elastic, itself checked against closed forms in
test_layered_elastic.py), and energy conservation of the explicit scheme.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pavement import farfield as F
from pavement.contact import Patches, patch_weights, spread
from pavement.explicit import ExplicitSolver
from pavement.layered_elastic import CircularLoad, halfspace_circular_load
from pavement.materials import Layer, table1_layers
from pavement.mesh import LayeredMesh, graded_axis, preset_mesh
from pavement.response import ProbeSet
from pavement.static import solve_static


def _isoparametric_face_stiffness(X, pole, lam, mu, nxi=4, ns=12):
    """Stiffness of one mapped infinite element by brute force: the map x = P + (X(xi, eta) - P) t,
    u = sum N_q u_q / t, integrated with the generic 3-D Jacobian (no use of the closed form of
    pavement.farfield), Gauss-Legendre in xi, eta and in s = 1/t on (0, 1) (dt = ds / s^2).
    X: (4, 3) face corners in the order (A0 B0, A1 B0, A0 B1, A1 B1)."""
    gx, gw = np.polynomial.legendre.leggauss(nxi)
    gs, gws = np.polynomial.legendre.leggauss(ns)
    gs, gws = 0.5 * (gs + 1.0), 0.5 * gws
    sxi = np.array([-1.0, 1.0, -1.0, 1.0])
    seta = np.array([-1.0, -1.0, 1.0, 1.0])
    D = np.zeros((6, 6))
    D[:3, :3] = lam
    D[np.arange(3), np.arange(3)] += 2 * mu
    D[3:, 3:] = np.eye(3) * mu
    K = np.zeros((12, 12))
    for xi, wx in zip(gx, gw):
        for eta, we in zip(gx, gw):
            N = 0.25 * (1 + sxi * xi) * (1 + seta * eta)
            dN = np.stack([0.25 * sxi * (1 + seta * eta), 0.25 * seta * (1 + sxi * xi)])  # (2, 4)
            Xp = N @ X
            dX = dN @ X  # (2, 3): dX/dxi, dX/deta
            for s, ws in zip(gs, gws):
                t = 1.0 / s
                J = np.stack([dX[0] * t, dX[1] * t, Xp - pole])  # rows: dx/dxi, dx/deta, dx/dt
                Jinv = np.linalg.inv(J)
                # du/d(xi, eta, t) of node q: (dN/dxi / t, dN/deta / t, -N / t^2)
                dref = np.stack([dN[0] / t, dN[1] / t, -N / t**2])  # (3, 4)
                g = Jinv @ dref  # (3 global, 4 nodes): d(N_q / t)/dx
                B = np.zeros((6, 12))
                for q in range(4):
                    B[0, 3 * q] = g[0, q]
                    B[1, 3 * q + 1] = g[1, q]
                    B[2, 3 * q + 2] = g[2, q]
                    B[3, 3 * q + 1], B[3, 3 * q + 2] = g[2, q], g[1, q]
                    B[4, 3 * q], B[4, 3 * q + 2] = g[2, q], g[0, q]
                    B[5, 3 * q], B[5, 3 * q + 1] = g[1, q], g[0, q]
                K += wx * we * ws / s**2 * abs(np.linalg.det(J)) * B.T @ D @ B
    return K


def _one_face_mesh():
    x = np.array([0.0, 0.7, 1.5, 3.0])
    y = np.array([-1.0, -0.2, 0.4, 1.2])
    z = np.array([-2.0, -0.9, -0.3, 0.0])
    return LayeredMesh(x, y, z, np.array([1, 0, 0]), ("a", "b"))


def test_element_matches_isoparametric_integration():
    """The closed form K_F = |d| int G^T D G (2 x 2 Gauss) against a generic isoparametric
    integration of the same mapped element, for a bottom, a y- and an x-face with the pole off
    their centres: equal to 1e-6 (the brute force converges like its 1/t quadrature; 12 points)."""
    m = _one_face_mesh()
    layers = [Layer("a", 1.0, E=80e6, E_static=80e6, nu=0.4, rho=1900.0),
              Layer("b", 1.0, E=3e9, E_static=3e9, nu=0.35, rho=2400.0)]
    pole = (1.1, 0.1)
    ff = F.far_field(m, layers, "static", pole=pole)
    K = F.face_stiffness(ff)
    X3 = np.stack(np.meshgrid(m.z, m.y, m.x, indexing="ij")[::-1], axis=-1).reshape(-1, 3)  # node -> (x, y, z)
    P = np.array([pole[0], pole[1], 0.0])
    for f in (0, ff.nodes.shape[0] // 2, ff.nodes.shape[0] - 1):
        lam, mu = ff.lame[f]
        ref = _isoparametric_face_stiffness(X3[ff.nodes[f]], P, lam, mu)
        assert np.abs(K[f] - ref).max() <= 1e-6 * np.abs(ref).max(), f
        ev = np.linalg.eigvalsh(K[f])
        assert ev.min() > 1e-8 * ev.max()  # positive definite: the far field alone supports the box


def test_matrix_free_forces_equal_the_matrix():
    """add_forces (numba, used by tests and the static checks) = -K u with the assembled matrix,
    and the BSR addition puts the same matrix into the static stiffness."""
    from pavement.static import assemble_bsr, to_component_major, to_node_major

    m = preset_mesh("tiny")
    layers = table1_layers()
    ff = F.far_field(m, layers, "static")
    u = np.random.default_rng(3).standard_normal((3, m.n_nodes))
    out = np.zeros_like(u)
    F.add_forces(u, ff.nodes, ff.axes, ff.geom, ff.lame, out)
    Kf = F.stiffness_matrix(ff)
    ref = -(Kf @ u.ravel()).reshape(3, -1)
    assert np.abs(out - ref).max() <= 1e-12 * np.abs(ref).max()
    A0 = assemble_bsr(m, layers)
    A1 = A0.copy()
    F.add_to_bsr(A1, ff)
    un = to_node_major(u.reshape((3,) + m.node_shape))
    diff = to_component_major(A1 @ un - A0 @ un, m.node_shape).reshape(3, -1)
    assert np.abs(diff + ref).max() <= 1e-9 * np.abs(ref).max()


def _bous(n, D, hmax, boundary):
    E, nu, p, a = 100e6, 0.3, 0.7e6, 1.0
    layer = [Layer("soil", 1.0, E=E, E_static=E, nu=nu, rho=2000.0)]
    x = graded_axis(0.0, D * a, a / n, hmax * a, 1.3, fine=[(0.0, 1.05 * a)])
    z = graded_axis(-D * a, 0.0, a / n, hmax * a, 1.3, fine=[(-1.0 * a, 0.0)])
    m = LayeredMesh(x, x.copy(), z, np.zeros(z.size - 1, dtype=np.int64), ("soil",))
    w = patch_weights(m, Patches(0.0, 0.0, 2 * a, 2 * a, "ellipse"), outside="clip")
    f = np.zeros(m.node_shape[1:])
    spread(w, [-p * math.pi * a * a], f)
    # quarter model: rollers on the symmetry planes x = 0 and y = 0, the far field on the rest
    mask = np.zeros((3,) + m.node_shape, bool)
    mask[0, :, :, 0] = mask[1, :, 0, :] = True
    if boundary == "farfield":
        ff = F.far_field(m, layer, "static", pole=(0.0, 0.0), sets=("bottom", "x1", "y1"))
        res = solve_static(m, layer, f, boundary=mask, far_field=ff)
    else:
        mask[:, 0] = True
        mask[0, :, :, -1] = mask[1, :, -1, :] = True
        res = solve_static(m, layer, f, boundary=mask)
    pts = np.array([[0.0, 0, 0], [5 * a, 0, 0], [10 * a * 0.999, 0, 0]])
    fe = ProbeSet(m, layer, pts).displacement(res.u)[:, 2]
    ex = halfspace_circular_load(E, nu, CircularLoad(0, 0, a, p), pts).displacement[:, 2]
    return fe / ex, res


def test_boussinesq_box_of_20_radii_with_far_field():
    """Uniform circular load (p = 0.7 MPa, a = 1 m) on a homogeneous half-space (E = 100 MPa,
    nu = 0.3), quarter model of a box 10 a deep and 20 a wide (h = a/2, 729 elements) with infinite
    elements on the bottom and the far sides: centre deflection within 1.5 % of Boussinesq
    2 (1 - nu^2) p a / E (measured -0.9 %; the FE discretisation is most of it), surface deflection
    at 5 a and 10 a within 3 % of the exact half-space solution (measured +0.6 % and -0.8 %). The same
    box with fixed supports: -8 % at the centre and -63 % at 5 a (asserted < -5 % and < -50 %, to
    show what the far field fixes); reactions balance the load."""
    r, res = _bous(2, 10.0, 2.0, "farfield")
    assert abs(r[0] - 1) < 0.015, r
    assert abs(r[1] - 1) < 0.03 and abs(r[2] - 1) < 0.03, r
    assert abs(res.reactions[2].sum() - 0.7e6 * math.pi / 4) < 1e-6 * 0.7e6
    r_fixed, _ = _bous(2, 10.0, 2.0, "fixed")
    assert r_fixed[0] - 1 < -0.05 and r_fixed[1] - 1 < -0.5, r_fixed


def test_explicit_far_field_energy_balance_and_equilibrium():
    """Explicit solver with boundary="farfield" (coarse far field + dashpots): the static state of
    the far-field model is an equilibrium (no motion after 200 steps: velocities 1e-9 of the
    deflection rate scale), and under a step load the energy balance (kinetic + strain + absorbed +
    far-field work = external work) holds to 1e-12 of the total; the time step stays within 10 %
    of the dashpot-only one on the small preset (measured 0.93)."""
    m = preset_mesh("tiny")
    layers = table1_layers()[:4]
    s = ExplicitSolver(m, layers, boundary="farfield")
    s.f_surface[2, 8] = -1e4
    s.step(2000)
    e = s.energies()
    assert e["balance_error_rel"] < 1e-12, e
    assert s.surface_uz()[2, 8] < 0
    # the far-field static state handed over: an equilibrium of the dynamic model
    f = np.zeros(m.node_shape[1:])
    f[2, 8] = -1e4
    st = solve_static(m, layers, f, boundary="farfield", analysis="dynamic", pole=s.far_field.pole[:2])
    s2 = ExplicitSolver(m, layers, boundary="farfield")
    s2.f_surface[...] = f
    s2.set_initial_state(st.u)
    s2.step(200)
    assert np.abs(s2.v).max() < 1e-9 * np.abs(st.u).max() / s2.dt
    small = preset_mesh("small")
    a = ExplicitSolver(small, layers, boundary="absorbing", springs=False)
    b = ExplicitSolver(small, layers, boundary="farfield")
    assert b.stable_dt > 0.9 * a.stable_dt


# --------------------------------------------------------------------------------------------------
# Table 1 structure vs Burmister on the half-space (the paper's static check)
# --------------------------------------------------------------------------------------------------
def _table1_quarter(depth, n, dual, h_max=3.0):
    """Quarter of the Model 1 footprint (15 m x 10 m: x in [0, 7.5], y in [0, 5]), Table 1 layers and
    natural soil to ``depth``, h = a/n under the tyre; rollers on the symmetry planes, infinite elements
    on the bottom and the far sides (pole at the load centre). Returns FE / Burmister ratios."""
    from test_static import BASIN_OFFSETS, DUAL_SPACING, TYRE_FORCE, TYRE_RADIUS, table1_burmister, table1_mesh

    y_load = 0.5 * DUAL_SPACING if dual else 0.0
    m = table1_mesh(depth, 7.5, 5.0, y_load, n=n, h_max=h_max)
    layers = table1_layers()
    a = TYRE_RADIUS
    w = patch_weights(m, Patches(0.0, y_load, 2 * a, 2 * a, "ellipse"), outside="clip")
    f = np.zeros(m.node_shape[1:])
    spread(w, [-TYRE_FORCE], f)
    mask = np.zeros((3,) + m.node_shape, bool)
    mask[0, :, :, 0] = mask[1, :, 0, :] = True
    ff = F.far_field(m, layers, "static", pole=(0.0, 0.0), sets=("bottom", "x1", "y1"))
    res = solve_static(m, layers, f, boundary=mask, far_field=ff)
    offsets = BASIN_OFFSETS[BASIN_OFFSETS <= 1.5]
    pts = np.stack([offsets, np.full(offsets.size, y_load), np.zeros(offsets.size)], axis=1)
    ub = ProbeSet(m, layers, pts).displacement(res.u)[:, 2]
    e = ProbeSet(m, layers, [[0.0, y_load, -0.15]] * 2, layer=["base", "asphalt"]).strain(res.u)
    hs = table1_burmister(y_load, dual)
    return {"basin": ub / hs["basin"][: offsets.size], "ezz_base": e[0, 2] / hs["ezz_base"],
            "exx_asphalt": e[1, 0] / hs["exx_asphalt"], "n_elements": m.n_elements}


@pytest.mark.parametrize("dual", [False, True])
def test_table1_model1_footprint_with_far_field_vs_burmister_half_space(dual):
    """One rear tyre (26.16 kN, 0.7 MPa) or the dual pair (0.32 m), the Model 1 footprint with the
    far field and the natural-soil extension of the scenarios (box 5.38 m deep), coarse mesh
    (h = a/2, ~3 800 elements): the deflection at the tyre centre and along the basin to 1.5 m within
    2 % of Burmister on the half-space (measured -0.7 to -1.0 %). With the far field directly at the
    2.69 m bottom the basin is 1.5-3.5 % low, with fixed supports 24-30 %."""
    r = _table1_quarter(5.38, 2, dual)
    assert np.all(np.abs(r["basin"] - 1) < 0.02), r["basin"]


@pytest.mark.slow
@pytest.mark.parametrize("dual", [False, True])
def test_table1_far_field_strains_converge(dual):
    """The same at h = a/8 (slow): the vertical strain at the top of the base and the horizontal
    strain at the bottom of the asphalt within 5 % of Burmister (interface strains converge like h:
    about -9 % / +6 % at h = a/4), the basin within 2 %."""
    r = _table1_quarter(5.38, 8, dual, h_max=2.0)
    assert np.all(np.abs(r["basin"] - 1) < 0.02), r["basin"]
    assert abs(r["ezz_base"] - 1) < 0.05, r
    assert abs(r["exx_asphalt"] - 1) < 0.05, r


# --------------------------------------------------------------------------------------------------
# explicit dynamics: a slowly moving load, and wave absorption
# --------------------------------------------------------------------------------------------------
def test_slow_moving_load_reproduces_the_static_half_space_history():
    """Uniform circular load (a = 1 m, p = 0.05 MPa) moving at 5 km/h over a 12 x 8 x 4 m box of
    homogeneous soil (E = 100 MPa, nu = 0.3; h = 0.2 m near the path, 13 200 elements) with the
    explicit far field (coarse infinite elements + dashpots, pole following the load), starting from
    the static state of that model: the surface deflection history at a probe in the middle, against
    the Boussinesq deflection of the static half-space for each load position, within 3 % of the peak
    (measured 0.9 %; the peak itself +0.1 %). Energy balance of the run below 1e-9 (measured 2e-15)."""
    from pavement.static import StaticSolver

    E, nu, p, a = 100e6, 0.3, 0.05e6, 1.0
    layer = [Layer("soil", 1.0, E=E, E_static=E, nu=nu, rho=2000.0)]
    x = graded_axis(0.0, 12.0, 0.2, 1.0, 1.3, fine=[(2.0, 10.0)])
    y = graded_axis(-4.0, 4.0, 0.2, 1.0, 1.3, fine=[(-1.3, 1.3)])
    z = graded_axis(-4.0, 0.0, 0.2, 1.0, 1.3, fine=[(-1.0, 0.0)])
    m = LayeredMesh(x, y, z, np.zeros(z.size - 1, dtype=np.int64), ("soil",))
    s = ExplicitSolver(m, layer, boundary="farfield", threads=1)
    speed, x0, x1, xp = 5.0 / 3.6, 3.0, 9.0, 6.0

    def load(xc):
        w = patch_weights(m, Patches(xc, 0.0, 2 * a, 2 * a, "ellipse"), outside="clip")
        f = np.zeros(m.node_shape[1:])
        spread(w, [-p * math.pi * a * a], f)
        return f

    s.far_field_pole = x0
    f0 = load(x0)
    st = StaticSolver(m, layer, boundary="farfield", analysis="dynamic", pole=(s.far_field_pole, 0.0),
                      far_field_operator=s.far_field_operator()).solve(f0)
    s.f_surface[...] = f0
    s.set_initial_state(st.u)
    probe = ProbeSet(m, layer, [[xp, 0.0, 0.0]])
    xs, fe = [], []
    n = int(round((x1 - x0) / speed / s.dt))
    for k in range(n + 1):
        xc = x0 + speed * s.time
        if k % 20 == 0:
            xs.append(xc)
            fe.append(probe.displacement(s.u)[0, 2])
        s.f_surface[...] = load(xc)
        s.far_field_pole = xc
        s.step(1)
    ex = np.array([halfspace_circular_load(E, nu, CircularLoad(xc, 0, a, p), [[xp, 0, 0]]).displacement[0, 2] for xc in xs])
    fe = np.array(fe)
    assert np.abs(fe - ex).max() < 0.03 * np.abs(ex).max(), np.abs(fe - ex).max() / np.abs(ex).max()
    assert abs(fe.min() / ex.min() - 1) < 0.02
    assert abs(s.energies()["balance_error_rel"]) < 1e-9


def _pulse(boundary, source, t_end=0.12, T0=0.02):
    """4 x 4 x 2 m box (h = 0.2 m), E = 100 MPa soil: a 0.02 s surface pulse, energy left at 0.12 s."""
    L, D, h = 4.0, 2.0, 0.2
    n, m = int(L / h), int(D / h)
    mesh = LayeredMesh(x=np.linspace(-L / 2, L / 2, n + 1), y=np.linspace(-L / 2, L / 2, n + 1),
                       z=np.linspace(-D, 0, m + 1), slab_layer=np.zeros(m, dtype=np.int64))
    layer = [Layer("soil", 1.0, E=100e6, E_static=100e6, nu=0.3, rho=2000.0)]
    s = ExplicitSolver(mesh, layer, boundary=boundary, threads=1)
    area = np.outer(np.diff(np.r_[mesh.y[0], 0.5 * (mesh.y[1:] + mesh.y[:-1]), mesh.y[-1]]),
                    np.diff(np.r_[mesh.x[0], 0.5 * (mesh.x[1:] + mesh.x[:-1]), mesh.x[-1]]))
    fe = np.zeros((3,) + mesh.node_shape)
    while s.time < t_end:
        amp = np.sin(np.pi * s.time / T0) ** 2 if s.time < T0 else 0.0
        if source == "point":
            fe[2, -1, n // 2, n // 2] = -1e4 * amp      # P, S and mostly Rayleigh waves
        elif source == "P":
            fe[2, -1] = -2e4 * area * amp               # a plane P pulse down to the bottom
        else:
            fe[0, -1] = -2e4 * area * amp               # a plane S pulse
        s.f_ext = fe
        s.step(1)
    e = s.energies()
    return (e["kinetic"] + e["strain"]) / e["external_work"], e


@pytest.mark.parametrize("source", ["P", "S", "point"])
def test_far_field_absorbs_P_S_and_Rayleigh_pulses(source):
    """Surface pulses (0.02 s) on a 4 x 4 x 2 m box: after 0.12 s every wave has reached the boundary
    several times over; the energy left in the box (reflected) is <= 2 % of the input work with the
    far field (measured: plane P 0.002 %, plane S 0.01 %, point source - mostly Rayleigh - 0.8 %),
    100 % with fixed supports (control: energy conserved), and the balance (far-field transfer
    included) holds to 1e-12."""
    left, e = _pulse("farfield", source)
    assert left <= 0.02, left
    assert abs(e["balance_error_rel"]) < 1e-12
    fixed, _ = _pulse("fixed", source)
    assert fixed == pytest.approx(1.0, rel=1e-9)


@pytest.mark.slow
def test_whole_truck_on_model1_matches_layered_half_space(tmp_path):
    """The paper's check: the EQ1168G1 (16 t) at rest on Model 1 (cosim static; Table 1 compressive
    moduli; far field with the natural-soil extension, 69 888 elements): the FE deflection at every
    tyre centre within 4 % of Burmister on the half-space with the same six loads (measured -1.9 %
    rear inner to -3.4 % front; the paper's ABAQUS model with infinite elements: +4 %; fixed
    supports at 2.69 m: -46 to -50 %)."""
    from cosim.config import load_builtin, override
    from cosim.jobs import static_analysis

    scn = override(load_builtin("demo"), {"pavement.mesh.preset": "model1", "run.x_start": 5.6, "run.duration": 0.01, "output.snapshot_times": [],
                                          "probes": []})
    rep = static_analysis(scn, tmp_path)
    ratio = rep.fe_deflection / rep.let_deflection
    assert np.all(np.abs(ratio - 1) < 0.04), ratio


@pytest.mark.slow
def test_far_field_no_late_time_growth():
    """A load held on the tiny far-field box for 10^6 explicit steps (about 70 s of physical time,
    thousands of boundary round trips): no late-time growth (the known weakness of PMLs): the kinetic
    energy of the last 10^5 steps stays below 1e-12 of the strain energy and the displacement equals
    the static far-field solution to 1e-6."""
    m = preset_mesh("tiny")
    layers = table1_layers()[:4]
    s = ExplicitSolver(m, layers, boundary="farfield", track_energy=True)
    s.f_surface[2, 8] = -1e4
    for _ in range(9):
        s.step(100_000)
    ke = []
    for _ in range(10):
        s.step(10_000)
        ke.append(s.energies()["kinetic"])
    e = s.energies()
    assert max(ke) < 1e-12 * e["strain"], (max(ke), e["strain"])
    from pavement.static import StaticSolver

    f = np.zeros(m.node_shape[1:])
    f[2, 8] = -1e4
    st = StaticSolver(m, layers, boundary="farfield", analysis="dynamic", pole=s.far_field.pole[:2],
                      far_field_operator=s.far_field_operator()).solve(f)
    assert np.abs(s.u - st.u).max() < 1e-6 * np.abs(st.u).max()


def _study_quick_truck(position):
    """The speed study's layout at quick resolution (13 x 4 m, fine band |y| < 1.35 m, Table 1 + natural
    soil to 5.38 m, 2 640 elements) under the EQ1168G1's six static tyre loads (26.16 kN each,
    0.233 x 0.160 m patches): rear axle over x = 6.5 m ("rear") or mid-wheelbase there ("mid")."""
    from pavement.mesh import layered_mesh

    m = layered_mesh((0.0, 13.0), 4.0, (0.15, 0.34, 0.20, 2.00, 2.69), ("asphalt", "base", "subbase", "subgrade", "natural_soil"),
                     h_fine=0.25, h_max=1.0, h_surface=0.15, h_max_z=1.0, growth=1.5, fine_x=[(5.5, 7.5)],
                     fine_y=[(-1.35, 1.35)], extension_from=2.69)
    xr = 6.5 if position == "rear" else 3.7
    xy = np.array([[xr + 5.6, 0.97], [xr + 5.6, -0.97], [xr, 1.095], [xr, 0.765], [xr, -0.765], [xr, -1.095]])
    forces = np.full(6, 26160.0)
    w = patch_weights(m, Patches(xy[:, 0], xy[:, 1], 0.23294, 0.16043, "rectangle", profile="uniform"))
    f = np.zeros(m.node_shape[1:])
    spread(w, -forces, f)
    return m, f, F.clamp_pole(m, F.load_centroid(xy, forces)[0])


@pytest.mark.parametrize("position, tol", [("rear", 0.02), ("mid", 0.05)])
def test_coarse_far_field_matches_the_exact_elements_for_the_whole_truck(position, tol):
    """The explicit solver's coarse far field (CoarseFarField, what a run starts from and carries the
    load with) against the exact infinite elements, static, the whole truck on the speed study's narrow
    layout (tyres 0.9 m from the sides): the deflection under the right rear outer tyre path within 2 %
    (rear axle over the probe; measured -0.2 %) and 5 % (mid-wheelbase; measured -4.1 %) of the exact
    elements with the same pole. Before the interface lines and condensed bubbles (docs/farfield.md)
    the coarse far field was 9.4 % and 18 % stiff here (13 % and 27 % on the full-resolution layout).
    The cells are built with their interface lines (interfaces=True): on this mesh they cost 1 % of the step."""
    from pavement.static import StaticSolver

    m, f, px = _study_quick_truck(position)
    layers = table1_layers()
    pole = (px, 0.0)
    exact = solve_static(m, layers, f, boundary="farfield", analysis="dynamic", pole=pole, method="direct")
    ffc = F.CoarseFarField.of(m, tuple(ly.long_term() for ly in layers), 0.0, interfaces=True)
    mats = ffc.matrices(px)
    coarse = StaticSolver(m, layers, boundary="farfield", analysis="dynamic", pole=pole,
                          far_field_operator=lambda ub: -ffc.forces(np.asarray(ub).T, mats=mats).T).solve(f)
    probe = ProbeSet(m, layers, [[6.5, -1.095, 0.0]])
    ue = probe.displacement(exact.u)[0, 2]
    uc = probe.displacement(coarse.u)[0, 2]
    assert ue < 0 and abs(uc / ue - 1) < tol, (uc / ue, ue, uc)


def test_pre_step_writes_static_reactions_plus_coarse_forces_into_every_slot():
    """The explicit solver's far-field pass (one compiled kernel, grouped arguments) against the NumPy
    path of the same operator (``CoarseFarField.forces``): every far-field node's boundary force slot
    holds ``fb0 + f`` and the kept force ``f`` equals it exactly (same arithmetic, same order), and every
    node's slot is written (a node missed would keep the sentinel)."""
    m = preset_mesh("tiny")
    s = ExplicitSolver(m, table1_layers()[:4], boundary="farfield", track_energy=False)
    rng = np.random.default_rng(3)
    u = s.u.reshape(3, -1)
    u[...] = rng.standard_normal(u.shape) * 1e-4
    s._ff_fb0[...] = rng.standard_normal(s._ff_fb0.shape)
    s._bot_coef[3] = np.nan  # slot 3 (f_b) of each group: a slot not written stays NaN
    s._yrow_coef[:, :, 3] = np.nan
    s._xend_coef[:, :, :, 3] = np.nan
    s._ff_pre()
    c = s._ffc
    ref = c.forces(u[:, c.bnodes], mats=s._ff_data).T
    assert np.array_equal(s._ff_f, ref)
    got = np.empty((c.n_nodes, 3))
    for b, (g, a, bb, cc) in enumerate(c.slot):
        got[b] = s._bot_coef[3, :, a] if g == 0 else s._yrow_coef[a, bb, 3, :, cc] if g == 1 else s._xend_coef[a, bb, cc, 3, :]
    assert np.array_equal(got, s._ff_fb0 + ref)


def _demo_truck_at_rest(sim, probe_x: float, ahead: float):
    """Surface loads of the demo truck's six static wheel loads with the rear axle ``ahead`` [m] behind the
    front axle's position ``probe_x + ahead`` (``ahead`` = wheelbase: rear axle over ``probe_x``), the load
    centroid's pole, and the Burmister deflection at the probe (same loads, the model's long-term moduli,
    the last layer a half-space)."""
    from pavement.layered_elastic import ElasticLayer, layered_response

    forces = np.asarray(sim.vehicle.static_equilibrium(np.zeros(len(sim.vehicle.contact_names))), float)
    pm = sim.patch_model
    # run.speed = 1 m/s: the front axle is at x_start + t
    xy, length, width, _ = sim.coupling.patches(probe_x + ahead - float(sim.scenario.run.x_start), forces)
    w = sim.contact.weights(Patches(xy[:, 0], xy[:, 1], length, width, shape=pm.shape, profile=pm.profile))
    f = np.zeros(sim.mesh.node_shape[1:])
    sim.contact.spread(w, -forces, f)
    px = F.clamp_pole(sim.mesh, F.load_centroid(xy, forces)[0])
    layers = tuple(ly.long_term() for ly in sim.layers)
    half = [ElasticLayer(ly.E, ly.nu, ly.thickness) for ly in layers[:-1]] + [ElasticLayer(layers[-1].E, layers[-1].nu, None)]
    loads = [CircularLoad.from_force(x, y, fz, p) for (x, y), fz, p in zip(xy, forces, sim.vehicle.tyres().pressure)]
    return f, px, layers, -layered_response(half, loads, np.array([[probe_x, -1.095, 0.0]])).displacement[0, 2]


@pytest.mark.slow
@pytest.mark.parametrize("position, ahead, tol_exact, tol_coarse", [("rear", 5.6, 0.055, 0.05), ("mid", 2.8, 0.07, 0.07)])
def test_default_demo_model_at_rest_is_the_layered_half_space(position, ahead, tol_exact, tol_coarse):
    """The default demo model (mesh preset ``demo``, 16 x 8 m, far field + natural soil to 5.38 m, 94 080
    elements) with the EQ1168G1 at rest: the deflection at the demo's probe (x = 8 m, y = -1.095 m, under
    the right rear outer tyre path) with the rear axle over it and with the mid-wheelbase over it, against
    Burmister on the layered half-space (same six loads, the model's long-term moduli). Both far fields:
    the exact infinite elements (``cosim static``, ``StaticSolver``) and the explicit solver's coarse far
    field (what the coupled demo starts from and carries the load with).

    Measured (this mesh, Burmister 0.3458 / 0.2078 mm): exact -3.6 % (rear) / -5.0 % (mid), coarse -2.8 % /
    -4.9 % (its interface lines are dropped here, they would cost 12.5 % of the step; with them -1.6 % /
    -2.4 %). On the former 4 m wide preset the exact elements were -28.5 % / -35.5 % (speed-study layout).
    Tolerances: the measured error plus about 2 points (the remaining error is the mesh and the 5.38 m deep
    extension: 3.5 % / 3.0 % at 10 m wide); a 6 m wide mesh (-11 / -12 %) fails them."""
    from cosim.build import build_simulation
    from cosim.config import load_builtin, override
    from pavement.static import StaticSolver

    scn = override(load_builtin("demo"), {"run.speed_kmh": None, "run.speed": 1.0, "run.duration": 9.0,
                                          "output.snapshot_times": [], "solver.threads": 1,
                                          "probes": [{"name": "d", "x": 8.0, "y": -1.095, "z": 0.0, "quantity": "uz"}]})
    sim = build_simulation(scn)
    assert sim.mesh.n_elements == 94_080 and sim.pavement.boundary == "farfield"
    f, px, layers, let = _demo_truck_at_rest(sim, 8.0, ahead)
    pole = (px, sim.pavement.far_field.pole[1])
    probe = ProbeSet(sim.mesh, layers, [[8.0, -1.095, 0.0]])
    exact = StaticSolver(sim.mesh, layers, boundary="farfield", analysis="dynamic", pole=pole).solve(f).u
    sim.pavement.far_field_pole = px
    coarse = StaticSolver(sim.mesh, layers, boundary="farfield", analysis="dynamic", pole=pole,
                          far_field_operator=sim.pavement.far_field_operator()).solve(f, x0=exact).u
    de = -probe.displacement(exact)[0, 2]
    dc = -probe.displacement(coarse)[0, 2]
    assert abs(de / let - 1) < tol_exact, (de, let)
    assert abs(dc / let - 1) < tol_coarse, (dc, let)
