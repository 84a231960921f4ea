"""Surface shear from the tyres: speed profile, longitudinal tyre forces, their traction on the pavement,
braking pitch and load transfer, and the paper's S13 (Fig. 13).

Each test states its reference and tolerance.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.master import Coupling, CouplingOptions
from cosim.road import RoadProfile
from cosim.tyre import PatchModel, longitudinal_forces, tyre_force
from exchange_oracle import NumpyCoupling
from pavement.contact import Patches, SurfaceContact
from pavement.explicit import ExplicitSolver
from pavement.materials import table1_layers
from pavement.mesh import layered_mesh
from vehicle_models.params import eq1168g1, half_truck, quarter_car_default
from vehicle_models.quarter_car import QuarterCar
from vehicle_models.travel import SpeedProfile

TABLE1 = (0.15, 0.34, 0.20, 2.00)
NAMES = ("asphalt", "base", "subbase", "subgrade")


def small_mesh(length=4.0, width=2.0, h=0.2):
    return layered_mesh(length, width, TABLE1, NAMES, h_fine=h, h_max=0.5, growth=1.5)


# ---------------------------------------------------------------------------
# the speed profile
# ---------------------------------------------------------------------------
def test_speed_profile_closed_forms():
    """Piecewise-linear v(t): distance = the exact integral (closed form per segment, to 1e-12 m), the
    inverse time_at_distance returns the time (1e-12 s), the last speed holds after the last breakpoint,
    and a one-speed profile gives distance(t) == v t exactly (the constant-speed path bit for bit)."""
    p = SpeedProfile([0.0, 1.0, 3.0, 4.0], [20.0, 20.0, 10.0, 0.0])
    assert p.accelerations == (0.0, -5.0, -10.0, 0.0)
    for t, s in ((0.5, 10.0), (1.0, 20.0), (2.0, 20.0 + 20.0 - 2.5), (3.0, 50.0), (3.5, 50.0 + 5.0 - 1.25),
                 (4.0, 55.0), (9.0, 55.0)):
        assert abs(p.distance(t) - s) < 1e-12, (t, p.distance(t), s)
        if t <= 4.0:
            assert abs(p.time_at_distance(s) - t) < 1e-12
    assert p.speed(2.0) == 15.0 and p.speed(7.0) == 0.0 and p.acceleration(1.0) == -5.0
    assert p.max_deceleration == 10.0
    with pytest.raises(ValueError, match="never reaches"):
        p.time_at_distance(60.0)
    c = SpeedProfile([0.0, 10.0], [13.7, 13.7])
    for t in np.linspace(0.0, 10.0, 97):
        assert c.distance(float(t)) == 13.7 * float(t)
    start = SpeedProfile([0.0, 2.0], [0.0, 4.0])  # from rest
    assert abs(start.time_at_distance(4.0) - 2.0) < 1e-12
    for times, speeds, msg in (([0.0], [1.0], "at least 2"), ([0.1, 1.0], [1.0, 1.0], "first time"),
                               ([0.0, 1.0, 1.0], [1, 1, 1], "increase strictly"), ([0.0, 1.0], [1.0, -1.0], "speed\\[1\\]"),
                               ([0.0, 1.0], [1.0, math.nan], "speed\\[1\\]"), ([0.0, 1.0], [1.0], "2 times but 1")):
        with pytest.raises(ValueError, match=msg):
            SpeedProfile(times, speeds)


def test_scenario_speed_profile_validated():
    """run.speed_profile(_kmh): exactly one speed key, the profile must cover the run (duration, or the
    time the distance takes), positive speeds; it round-trips through the resolved TOML."""
    import tomllib

    from cosim.config import ScenarioError, dump_toml, load_builtin, override, scenario_from_dict

    s = load_builtin("demo")
    ok = override(s, {"run.speed_kmh": None, "run.speed_profile_kmh": [[0.0, 72.0], [2.0, 36.0]],
                      "run.duration": None, "run.distance": 30.0})
    assert ok.run.profile().speeds == (20.0, 10.0) and ok.speed_ms == 20.0
    assert abs(ok.duration_s - 2.0) < 1e-12  # 30 m = 20 * 2 - 2.5 * 4
    assert scenario_from_dict(tomllib.loads(dump_toml(ok))) == ok
    bad = [({"run.speed_profile": [[0.0, 10.0], [1.0, 5.0]]}, "give only one of"),
           ({"run.speed_kmh": None, "run.speed_profile": [[0.0, 10.0], [1.0, 5.0]], "run.duration": 2.0},
            "runs past the last breakpoint"),
           ({"run.speed_kmh": None, "run.speed_profile": [[0.0, 10.0], [1.0, -5.0]]}, "run.speed_profile"),
           ({"run.speed_kmh": None, "run.speed_profile": [[0.0, 10.0], [0.0, 5.0]]}, "increase strictly"),
           ({"run.speed_kmh": None, "run.speed_profile": [[0.0, 20.0], [1.0, 5.0]]}, "exceeds what tyre-road friction"),
           ({"vehicle.tyre.rolling_resistance": 0.2}, "vehicle.tyre.rolling_resistance")]
    for changes, msg in bad:
        with pytest.raises(ScenarioError, match=msg):
            override(s, changes)
    # cosim static: the truck at rest has no rolling resistance and no braking load
    from cosim.static_report import at_rest_scenario

    rest = at_rest_scenario(ok)
    assert rest.run.profile() is None and rest.speed_ms == 0.0


def test_run_length_checks_follow_the_profile():
    """The placement check (every tyre on the modelled road at the end of the run) reads x(t) of the
    profile: at constant 20 km/h for 0.8 s the front tyres leave a 9 m mesh from x_start = 6 m (4.44 m of
    travel; refused naming run.duration), braking from 20 km/h to rest in the same 0.8 s (0.7 g) travels
    2.22 m (accepted); the built vehicle and the exchange put the contacts at x_start + distance(t)."""
    from cosim.build import build_simulation
    from cosim.config import ScenarioError, load_builtin, override

    mesh = {"length": 9.0, "width": 4.0, "h_fine": 0.3, "h_max": 0.6, "growth": 1.4, "fine_y": [[-1.4, 1.4]]}
    common = {"pavement.mesh": mesh, "run.x_start": 6.0, "run.duration": 0.8, "static.enabled": False,
              "probes": [], "output.snapshot_times": [], "run.speed_kmh": 20.0}
    with pytest.raises(ScenarioError, match="run.duration"):
        build_simulation(override(load_builtin("demo"), common))
    scn = override(load_builtin("demo"), {**common, "run.speed_kmh": None,
                                          "run.speed_profile_kmh": [[0.0, 20.0], [0.8, 0.0]]})
    sim = build_simulation(scn)
    prof = sim.vehicle.speed_profile
    assert abs(prof.distance(0.8) - 20 / 3.6 * 0.4) < 1e-12
    sim.coupling.exchange()
    t = 0.8
    assert np.allclose(sim.vehicle.contact_xy(t)[:, 0] - sim.vehicle.contact_offsets()[:, 0], 6.0 + prof.distance(t),
                       rtol=0, atol=1e-12)
    assert np.array_equal(sim.coupling.xy, sim.vehicle.contact_xy(0.0))


# ---------------------------------------------------------------------------
# the exchange: oracle, action = reaction, moments
# ---------------------------------------------------------------------------
def _quarter_car_run(cls, profile, rolling, n=200, mesh=None, road=None):
    mesh = mesh or small_mesh()
    pav = ExplicitSolver(mesh, table1_layers()[:4], boundary="absorbing")
    car = QuarterCar(quarter_car_default(), speed=10.0, x0=1.0, y0=0.0, speed_profile=profile)
    c = cls(pav, SurfaceContact(mesh, outside="clip"), car, PatchModel(profile="bowl", rolling_resistance=rolling),
            road, CouplingOptions(speed=10.0))
    f = car.static_equilibrium(np.zeros(1))
    c.f_now[:] = f
    c.f_prev[:] = f
    rows = []
    for _ in range(n):
        c.exchange()
        rows.append(np.concatenate([c.f_now, c.f_x, c.surface_z, c.surface_vz, c.road_z, np.ravel(c.xy),
                                    car.get_state()["x"]]))
        c.advance()
    return np.array(rows), pav, c


def test_compiled_exchange_with_shear_and_speed_profile_is_the_numpy_oracle():
    """Braking (20 -> 10 m/s) with rolling resistance on a rough road: the compiled exchange (travel from
    the profile, longitudinal forces, their spread over f_surface_xy) does the NumPy oracle's arithmetic
    (tests/exchange_oracle.py): every force, position, surface motion, the pavement field and both surface
    force arrays identical (exact equality). The longitudinal force is fz (m a / sum fz - f_r) exactly
    (cosim.tyre.longitudinal_forces), and the travelled distance that of the profile."""
    road = RoadProfile("D", seed=1).tabulated(-1.0, 6.0)
    prof = SpeedProfile([0.0, 1.0], [10.0, 6.0])
    (a, pa, ca), (b, pb, cb) = (_quarter_car_run(cls, prof, 0.01, road=road) for cls in (Coupling, NumpyCoupling))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(pa.u, pb.u)
    np.testing.assert_array_equal(pa._fzs, pb._fzs)
    m = quarter_car_default().total_mass
    fz, fx = a[:, 0], a[:, 1]
    np.testing.assert_array_equal(fx, fz * (m * -4.0 / fz - 0.01))
    assert np.all(fx < 0)  # braking: the pavement pushes the tyre backwards
    t = ca.dt * np.arange(a.shape[0])
    np.testing.assert_allclose(a[:, 5], 1.0 + 10.0 * t - 2.0 * t * t, rtol=0, atol=1e-12)
    # action = reaction along x: the nodal x-forces sum to -fx (1e-12 relative: round-off of the spread)
    assert abs(pa.f_surface_xy[0].sum() + ca.f_x.sum()) <= 1e-12 * abs(ca.f_x.sum())
    assert np.all(pa.f_surface_xy[1] == 0.0)


def test_constant_speed_without_rolling_resistance_is_unchanged():
    """The constant-speed path is today's: without rolling resistance the exchange never touches the
    tangential forces (f_surface_xy stays exactly 0, I_SHEAR off) and a one-speed profile reproduces the
    constant-speed run bit for bit (distance v t exactly, same P_SPEED); rolling resistance alone gives
    fx = -f_r fz exactly on every step."""
    from cosim import exchange as kx

    a, pa, ca = _quarter_car_run(Coupling, None, 0.0, n=120)
    assert ca._pi[kx.I_SHEAR] == 0 and ca._pi[kx.I_PROFILE] == 0
    assert np.all(pa.f_surface_xy == 0.0) and np.all(a[:, 1] == 0.0)
    b, pb, _ = _quarter_car_run(Coupling, SpeedProfile([0.0, 1.0], [10.0, 10.0]), 0.0, n=120)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(pa.u, pb.u)
    c, pc, cc = _quarter_car_run(Coupling, None, 0.008, n=50)
    np.testing.assert_array_equal(c[:, 1], c[:, 0] * (0.0 / c[:, 0] - 0.008))
    assert abs(pc.f_surface_xy[0].sum() + cc.f_x.sum()) <= 1e-12 * abs(cc.f_x.sum())


def test_tangential_traction_force_and_moment_equal_the_tyre_forces():
    """Patches anywhere on a graded mesh, uniform and bowl profiles, rectangles and ellipses: the nodal
    x-forces of the consistent spread sum to the patch force (1e-12 relative) and have no moment about
    the vertical axis through the patch centre (the continuous traction's moment, 0 by symmetry;
    1e-12 F L): the resultant and moment of the pavement's tangential load are those of the tyre forces
    acting at the patch centres. Same check for y-forces (lateral) with the roles of x and y swapped."""
    mesh = layered_mesh((0.0, 3.0), (-1.0, 1.2), TABLE1, NAMES, h_fine=0.07, h_max=0.3, growth=1.3,
                        fine_x=[(0.8, 2.0)], fine_y=[(-0.4, 0.5)])
    sc = SurfaceContact(mesh)
    X, Y = np.meshgrid(mesh.x, mesh.y)
    pts = Patches([1.03, 1.61, 0.47], [0.11, -0.27, 0.83], [0.23, 0.18, 0.31], [0.16, 0.21, 0.12],
                  shape=["rectangle", "ellipse", "ellipse"], profile=["uniform", "bowl", "uniform"])
    w = sc.weights(pts)
    fx = np.array([-2.3e3, 850.0, 4.1e3])
    for p in range(len(pts)):
        f = np.zeros(mesh.node_shape[1:])
        one = np.zeros(len(pts))
        one[p] = fx[p]
        sc.spread(w, one, f)
        assert abs(f.sum() - fx[p]) <= 1e-12 * abs(fx[p])
        scale = abs(fx[p]) * pts.length[p]
        assert abs(np.sum((Y - pts.y[p]) * f)) <= 1e-12 * scale  # M_z of x-forces about the centre
        assert abs(np.sum((X - pts.x[p]) * f)) <= 1e-12 * scale  # M_z of the same as y-forces
    f = np.zeros(mesh.node_shape[1:])
    sc.spread(w, fx, f)
    assert abs(np.sum(-Y * f) - np.sum(-pts.y * fx)) <= 1e-12 * np.abs(fx).sum()


# ---------------------------------------------------------------------------
# braking: pitch and load transfer
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("model", ["truck", "half_truck"])
def test_braking_static_load_transfer_rigid_road(model):
    """Steady deceleration a on a rigid road: the longitudinal couple -m a h moves exactly m |a| h / L
    from the rear to the front axle (rigid-body statics of a two-axle vehicle, statically determinate;
    tolerance 1e-9 of the transfer) and pitches the body nose down (theta > 0); no change of the total."""
    params = eq1168g1("standard") if model == "truck" else half_truck("standard")
    sysm = params.linear_system()
    a, h, L = -3.0, params.cg_height, params.wheelbase
    zs = np.zeros(sysm.n_contacts)
    q0, f0 = sysm.static_equilibrium(zs)
    q1, f1 = sysm.static_equilibrium(zs, extra_force=sysm.longitudinal_load(a))
    front = np.array([n.startswith("front") for n in sysm.contact_names])
    transfer = sysm.total_mass * abs(a) * h / L
    assert abs((f1[front].sum() - f0[front].sum()) - transfer) <= 1e-9 * transfer
    assert abs(f1.sum() - f0.sum()) <= 1e-9 * f0.sum()
    assert q1[sysm.pitch_index] - q0[sysm.pitch_index] > 0
    import dataclasses

    for bad in (0.0, 4.5, math.nan):
        with pytest.raises(ValueError, match=f"{type(params).__name__}.cg_height"):
            dataclasses.replace(params, cg_height=bad)


@pytest.mark.integration
def test_braking_pitch_dynamic_rigid_road():
    """The Exudyn truck driven by a speed profile (20 m/s held 0.3 s, then braking at 3 m/s^2) on a rigid
    road (tyre law at z = 0, forces updated every 1 ms step): after the pitch transient the front tyres
    carry m |a| h / L more than at rest (mean over the last 0.5 s within 1 % of the transfer: the pitch mode
    at 2.1 Hz with 0.2-0.25 of critical damping has decayed to < 0.5 % by then) and the pitch equals the
    static pitch of the same couple (within 1 %); the contact points travel 20 t - 1.5 (t - 0.3)^2."""
    from vehicle_models.exudyn_vehicle import ExudynTruck

    prof = SpeedProfile([0.0, 0.3, 4.3], [20.0, 20.0, 8.0])
    truck = ExudynTruck(eq1168g1("standard"), x0=0.0, speed_profile=prof)
    sysm = truck.system
    zs = np.zeros(sysm.n_contacts)
    f_rest = truck.static_equilibrium(zs)
    q_rest = truck.coordinates()[0]
    tyres = truck.tyres()
    dt, n = 1e-3, 3300
    front = np.array([c.startswith("front") for c in truck.contact_names])
    fronts, pitches = [], []
    for k in range(n):
        z, vz = truck.contact_motion()
        f = tyre_force(zs - z, -vz, tyres.stiffness, tyres.damping)
        truck.set_contact_forces(f)
        truck.step(k * dt, dt)
        fronts.append(f[front].sum())
        pitches.append(truck.coordinates()[0][sysm.pitch_index])
    m, h, L = sysm.total_mass, truck.params.cg_height, truck.params.wheelbase
    transfer = m * 3.0 * h / L
    last = slice(n - 500, n)
    got = np.mean(fronts[last]) - f_rest[front].sum()
    assert abs(got / transfer - 1.0) < 0.01, (got, transfer)
    q_st, _ = sysm.static_equilibrium(zs, extra_force=sysm.longitudinal_load(-3.0))
    dth = q_st[sysm.pitch_index] - q_rest[sysm.pitch_index]
    assert abs((np.mean(pitches[last]) - q_rest[sysm.pitch_index]) / dth - 1.0) < 0.01
    assert truck.outputs()["pitch"] > 0  # nose down
    t = 3.0
    assert abs(truck.contact_xy(t)[0, 0] - (20.0 * t - 1.5 * (t - 0.3) ** 2)) < 1e-12


@pytest.mark.integration
def test_braking_coupled_static_start_and_hold():
    """The half truck braking at 2 m/s^2 from 15 m/s on the FE pavement (coupled): the coupled static start
    includes the braking couple, so the front tyre carries W_f + m |a| h / L (axle loads of a two-axle
    vehicle are statically determinate whatever the pavement's compliance: 1e-6 of the transfer, the
    static iteration's tolerance); over 300 explicit steps from it the front force stays within 0.5 %
    of that (no drop or pitch transient); at every step the pavement's nodal x-forces sum to -sum fx on
    the mesh (1e-12) and sum fx = m a - f_r sum fz (the braking force of the prescribed deceleration)."""
    from pavement.static import StaticSolver
    from vehicle_models.exudyn_vehicle import ExudynHalfTruck

    mesh = layered_mesh((0.0, 8.0), (0.0, 2.0), TABLE1, NAMES, h_fine=0.2, h_max=0.5, growth=1.5)
    layers = table1_layers()[:4]
    pav = ExplicitSolver(mesh, layers, boundary="absorbing")
    prof = SpeedProfile([0.0, 2.0], [15.0, 11.0])
    veh = ExudynHalfTruck(half_truck("standard"), x0=6.8, y0=0.0, speed_profile=prof)
    pm = PatchModel(rolling_resistance=0.008)
    c = Coupling(pav, SurfaceContact(mesh, outside="clip"), veh, pm, None, CouplingOptions())
    solver = StaticSolver(mesh, layers, boundary="table2", analysis="dynamic")

    def solve(f):
        r = solver.solve(f)
        return r.u, r.reactions

    res = c.static_equilibrium(solve, tol=1e-8)
    p = veh.params
    m, h, L = veh.system.total_mass, p.cg_height, p.wheelbase
    wf = veh.system.static_equilibrium(np.zeros(3))[1][0]  # front static load of the half truck at rest
    transfer = m * 2.0 * h / L
    assert abs(res.forces[0] - wf - transfer) <= 1e-6 * transfer
    assert np.abs(pav.f_surface_xy[0]).sum() > 0
    for _ in range(300):
        c.exchange()
        on = c.on_fe
        assert abs(pav.f_surface_xy[0].sum() + c.f_x[on].sum()) <= 1e-12 * np.abs(c.f_x).sum()
        assert abs(c.f_x.sum() - (m * -2.0 - 0.008 * c.f_now.sum())) <= 1e-9 * abs(m * 2.0)
        assert abs(c.f_now[0] / (wf + transfer) - 1.0) < 5e-3
        c.advance()


# ---------------------------------------------------------------------------
# the paper's S13 (Fig. 13)
# ---------------------------------------------------------------------------
def test_s13_under_a_braking_tyre_matches_the_paper_magnitude():
    """The paper's Fig. 13: S13 about 0.08 MPa "distributed almost evenly" over the contact area (Model 3,
    the standard truck's rear tyre: 26.2 kN at 0.7 MPa). A vertical load alone gives S13 = 0 at the patch
    centre (antisymmetric about it): the even 0.08 MPa needs a tangential traction, tau/p = 0.08/0.7 =
    0.114 (a deceleration of about 1.0 m/s^2 on top of f_r = 0.008). With that braking force on our uniform
    patch (static, Table 1, 0.02 m elements under the patch), over the inner half of the patch:

    * S13 is positive (the tyre pushes the road forward: traction t_x = s_xz on the top face);
    * the top elements' S13 (element values, like the paper's element output) is 0.066-0.070 MPa
      (measured), asserted within [0.75, 0.95] of the traction: the element average of a shear stress that
      decays from the traction at the surface (0.047 MPa already at 3.7 cm depth in the stiff asphalt);
    * extrapolated linearly to z = 0 from the two top element layers it is 0.0775-0.079 MPa (measured),
      asserted within 5 % of 0.08 MPa; with the vertical load's own (antisymmetric) S13 added it is
      0.071-0.086 MPa, "almost evenly" as in the paper (each point within 15 %, the mean within 5 %);
    * the vertical load alone gives |S13| < 0.005 MPa at the centre (measured 1e-4 MPa)."""
    from pavement.response import ProbeSet
    from pavement.static import StaticSolver

    fz, p = 26.16e3, 0.7e6
    pm = PatchModel()
    length, width = (float(v[0]) for v in pm.dimensions(np.array([fz]), np.array([p]), np.array([0.22])))
    xc = 1.0
    mesh = layered_mesh((0.0, 2.0), (-0.9, 0.9), TABLE1, NAMES, h_fine=0.02, h_max=0.4, growth=1.35,
                        h_surface=0.02, fine_x=[(xc - 0.2, xc + 0.2)], fine_y=[(-0.15, 0.15)])
    layers = table1_layers()
    sc = SurfaceContact(mesh)
    w = sc.weights(Patches([xc], [0.0], length, width))
    f = np.zeros((3,) + mesh.node_shape)
    sc.spread(w, np.array([-fz]), f[2, -1])
    solver = StaticSolver(mesh, layers, boundary="table2")
    u_v = solver.solve(f).u
    tau = 0.08e6
    sc.spread(w, np.array([tau / p * fz]), f[0, -1])  # on the pavement: +x (a braking tyre)
    u_b = solver.solve(f).u
    z = mesh.z
    z1, z2 = 0.5 * (z[-1] + z[-2]), 0.5 * (z[-2] + z[-3])
    pts = np.array([[xc + a * length, b * width, z1] for a in (-0.25, 0.0, 0.25) for b in (-0.25, 0.0, 0.25)])
    top, second = ProbeSet(mesh, layers, pts), ProbeSet(mesh, layers, pts + [0.0, 0.0, z2 - z1])

    def surface_s13(u):
        s1, s2 = top.stress(u)[:, 4], second.stress(u)[:, 4]
        return s1, s1 + (s1 - s2) * (0.0 - z1) / (z1 - z2)

    s1, s0 = surface_s13(u_b - u_v)  # the traction's part (linear superposition)
    assert np.all((s1 > 0.75 * tau) & (s1 < 0.95 * tau)), s1
    assert np.all(np.abs(s0 / tau - 1.0) < 0.05), s0
    _, both = surface_s13(u_b)  # with the vertical load: its antisymmetric S13 added (measured 0.071-0.086 MPa)
    assert np.all(np.abs(both / tau - 1.0) < 0.15) and abs(both.mean() / tau - 1.0) < 0.05, both
    centre = ProbeSet(mesh, layers, np.array([[xc, 0.0, 0.0]]))
    assert abs(centre.stress(u_v)[0, 4]) < 0.005e6


@pytest.mark.integration
def test_braking_run_resumes_bit_for_bit():
    """A checkpoint in the middle of a braking run (Exudyn half truck, rolling resistance, tangential
    pavement load): fresh objects restored from the vehicle, pavement and coupling states continue exactly
    as the uninterrupted run (forces, longitudinal forces, contact points, vehicle state and the pavement
    field identical): the travel, the pitch load and the tyre shear are functions of the restored time.
    The braking (2 m/s^2) starts inside the resumed half: sum fx = -f_r sum fz before, m a - f_r sum fz after
    (1e-12)."""
    from vehicle_models.exudyn_vehicle import ExudynHalfTruck

    mesh = layered_mesh((0.0, 8.0), (0.0, 2.0), TABLE1, NAMES, h_fine=0.25, h_max=0.5, growth=1.5)
    dt = ExplicitSolver(mesh, table1_layers()[:4], boundary="absorbing").dt
    t_brake = 60.5 * dt  # the braking starts in the resumed half
    prof = SpeedProfile([0.0, t_brake, 2.0], [15.0, 15.0, 15.0 - 2.0 * (2.0 - t_brake)])

    def build():
        pav = ExplicitSolver(mesh, table1_layers()[:4], boundary="absorbing")
        veh = ExudynHalfTruck(half_truck("standard"), x0=6.8, y0=0.0, speed_profile=prof)
        c = Coupling(pav, SurfaceContact(mesh, outside="clip"), veh, PatchModel(rolling_resistance=0.008), None,
                     CouplingOptions())
        f = veh.static_equilibrium(np.zeros(3))
        c.f_now[:] = f
        c.f_prev[:] = f
        return c

    def run(c, n):
        rows = []
        for _ in range(n):
            c.step()
            rows.append(np.concatenate([c.f_now, c.f_x, np.ravel(c.xy), c.vehicle.coordinates()[0]]))
        return np.array(rows)

    a = build()
    run(a, 40)
    states = (a.vehicle.get_state(), a.pavement.get_state(), a.get_state())
    ref = run(a, 40)
    b = build()
    b.vehicle.set_state(states[0])
    b.pavement.set_state(states[1])
    b.set_state(states[2])
    got = run(b, 40)
    np.testing.assert_array_equal(got, ref)
    np.testing.assert_array_equal(b.pavement.u, a.pavement.u)
    np.testing.assert_array_equal(b.pavement.f_surface_xy, a.pavement.f_surface_xy)
    m = b.vehicle.total_mass
    late = np.arange(40, 80) * dt > t_brake  # exchanges at t_n = n dt, n = 40..79
    assert late.any() and (~late).any()
    np.testing.assert_allclose(ref[late, 3:6].sum(axis=1), -2.0 * m - 0.008 * ref[late, :3].sum(axis=1), rtol=1e-12)
    np.testing.assert_allclose(ref[~late, 3:6].sum(axis=1), -0.008 * ref[~late, :3].sum(axis=1), rtol=1e-12)
