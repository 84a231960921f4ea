"""Vehicle models: NumPy quarter car, Exudyn quarter car, half truck and full truck.

Each test drives the vehicle through a minimal coupling loop (the master's order: contact
motion -> tyre law of cosim.tyre -> set_contact_forces -> step) on a rigid or a Winkler
stand-in pavement, and compares with the analytic linear model.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim.interfaces import VehicleModel
from cosim.road import RoadProfile
from cosim.tyre import tyre_force
from vehicle_models import (
    QuarterCar,
    QuarterCarParams,
    TruckParams,
    TyreParams,
    eq1168g1,
    half_truck,
    quarter_car_default,
)

exudyn = pytest.importorskip("exudyn")
from vehicle_models.exudyn_vehicle import ExudynHalfTruck, ExudynQuarterCar, ExudynTruck  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


# --------------------------------------------------------------------------- helpers
def couple(vehicle, n_steps: int, dt: float, surface=None, ground_stiffness=None, record=None):
    """Minimal coupling loop; returns the last contact forces.

    surface(t, xy) -> (z, vz) of the rigid surface under the contacts (default: z = 0).
    ground_stiffness: Winkler stand-in in series, z = -F_prev / k_p (one-step lag, like the master);
        its surface velocity is taken as 0 (a finite difference of the lagged force fed back through
        the tyre damper, c_t / (k_p dt) > 1, would make the massless lagged spring unstable).
    record(i, t, vehicle, fz): called after every step.
    """
    tyres = vehicle.tyres()
    k, c = tyres.stiffness, tyres.damping
    n = len(vehicle.contact_names)
    f_prev = np.asarray(vehicle.contact_forces(), dtype=float).copy() if ground_stiffness is not None else None
    for i in range(n_steps):
        t = i * dt
        z, vz = vehicle.contact_motion()
        if surface is not None:
            zs, vs = surface(t, vehicle.contact_xy(t))
        else:
            zs, vs = np.zeros(n), np.zeros(n)
        if ground_stiffness is not None:
            zs = zs - f_prev / ground_stiffness
        fz = tyre_force(zs - z, vs - vz, k, c)
        vehicle.set_contact_forces(fz)
        vehicle.step(t, dt)
        if ground_stiffness is not None:
            f_prev = fz
        if record is not None:
            record(i, t + dt, vehicle, fz)
    return fz


def state_q(vehicle) -> np.ndarray:
    """Coordinates of any of our vehicles (NumPy quarter car: (z_s, z_u))."""
    if isinstance(vehicle, QuarterCar):
        return np.array(vehicle.get_state()["x"][:2])
    return vehicle.coordinates()[0]


def set_q(vehicle, q):
    if isinstance(vehicle, QuarterCar):
        vehicle.set_initial_state((q[0], q[1]))
    else:
        vehicle.set_initial_state(np.asarray(q))


def crossing_frequency(t: np.ndarray, y: np.ndarray) -> float:
    """Frequency [Hz] from upward zero crossings (linear interpolation), mean period over all."""
    idx = np.nonzero((y[:-1] < 0.0) & (y[1:] >= 0.0))[0]
    tc = t[idx] - y[idx] * (t[idx + 1] - t[idx]) / (y[idx + 1] - y[idx])
    assert tc.size >= 3, "too few periods to measure a frequency"
    return (tc.size - 1) / (tc[-1] - tc[0])


def undamped(params):
    """Copy of a parameter set with all suspension and tyre damping removed."""
    if isinstance(params, QuarterCarParams):
        return dataclasses.replace(params, suspension_damping=0.0,
                                   tyre=dataclasses.replace(params.tyre, damping=0.0))
    if isinstance(params, TruckParams):
        return dataclasses.replace(
            params,
            front=dataclasses.replace(params.front, spring_damping=0.0,
                                      tyre=dataclasses.replace(params.front.tyre, damping=0.0)),
            rear=dataclasses.replace(params.rear, spring_damping=0.0,
                                     tyre=dataclasses.replace(params.rear.tyre, damping=0.0)))
    return dataclasses.replace(params, front_spring_damping=0.0, rear_spring_damping=0.0,
                               front_tyre=dataclasses.replace(params.front_tyre, damping=0.0),
                               rear_tyre=dataclasses.replace(params.rear_tyre, damping=0.0))


QC_KINDS = ["numpy", "exudyn", "exudyn-generic"]


def make_qc(kind: str, params=None):
    if kind == "numpy":
        return QuarterCar(params)
    return ExudynQuarterCar(params, formulation="generic" if kind.endswith("generic") else "mass1d")


# --------------------------------------------------------------------------- packaging
def test_import_vehicle_models_does_not_import_exudyn():
    """`import vehicle_models` stays light; the Exudyn classes load on first access."""
    code = ("import sys, vehicle_models as vm; assert 'exudyn' not in sys.modules; "
            "vm.ExudynTruck; assert 'exudyn' in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=REPO)


@pytest.mark.parametrize("cls", [QuarterCar, ExudynQuarterCar, ExudynHalfTruck, ExudynTruck])
def test_protocol(cls):
    v = cls()
    assert isinstance(v, VehicleModel)
    assert v.causality == "force"
    n = len(v.contact_names)
    assert v.tyres().stiffness.shape == (n,)
    assert v.contact_xy(0.0).shape == (n, 2)
    with pytest.raises(NotImplementedError):
        v.set_surface_motion(np.zeros(n), np.zeros(n))
    assert set(v.outputs()) >= {"cg_z", "cg_vz", "cg_az", "pitch", "roll"}
    v.terminate()


def test_parameter_validation_names_the_field():
    with pytest.raises(ValueError, match="sprung_mass = -1"):
        QuarterCarParams(sprung_mass=-1.0)
    with pytest.raises(ValueError, match="stiffness"):
        TyreParams(stiffness=0.0)
    with pytest.raises(ValueError, match="cg_from_rear"):
        dataclasses.replace(eq1168g1(), cg_from_rear=6.0)
    with pytest.raises(ValueError, match="load"):
        eq1168g1("heavy")
    with pytest.raises(ValueError, match="integrator"):
        ExudynTruck(integrator="Bogus")


def test_contact_positions():
    """contact_xy = (x0 + V t + offset_x, y0 + offset_y); front axle is the reference point."""
    p = eq1168g1()
    v = ExudynTruck(p, speed=16.0, x0=10.0, y0=0.5)
    xy = v.contact_xy(0.5)
    assert v.contact_names == ("front_left", "front_right", "rear_left_outer", "rear_left_inner",
                               "rear_right_inner", "rear_right_outer")
    np.testing.assert_allclose(xy[:, 0], [18.0, 18.0, 12.4, 12.4, 12.4, 12.4], rtol=1e-14)
    np.testing.assert_allclose(xy[:, 1] - 0.5, [0.97, -0.97, 1.095, 0.765, -0.765, -1.095], rtol=1e-14)
    h = ExudynHalfTruck(half_truck(), speed=10.0)
    np.testing.assert_allclose(h.contact_xy(1.0), [[10.0, 0.97], [4.4, 1.095], [4.4, 0.765]], rtol=1e-14)
    q = QuarterCar(speed=2.0, x0=1.0, y0=-0.3)
    np.testing.assert_allclose(q.contact_xy(2.0), [[5.0, -0.3]])


@pytest.mark.parametrize("cls", [QuarterCar, ExudynQuarterCar, ExudynHalfTruck, ExudynTruck])
def test_contact_offsets_are_the_kinematics_of_contact_xy(cls):
    """The coupling's compiled exchange computes the contact points from ``contact_offsets()``, ``x0``,
    ``y0`` and ``speed`` as ``offsets + (x0 + speed t, y0)``: that must be ``contact_xy(t)`` to the last bit
    (the exchange is compared bit for bit with the NumPy oracle, which calls ``contact_xy``)."""
    v = cls(speed=16.7, x0=3.3, y0=-0.7)
    off = v.contact_offsets()
    assert off.shape == (len(v.contact_names), 2)
    for t in (0.0, 0.123456789, 3.0):
        xy = np.empty_like(off)
        xy[:, 0] = off[:, 0] + (v.x0 + v.speed * t)
        xy[:, 1] = off[:, 1] + v.y0
        np.testing.assert_array_equal(xy, v.contact_xy(t))
    off[...] = 99.0  # a copy: the vehicle's own offsets are not exposed
    assert not np.any(v.contact_offsets() == 99.0)
    v.terminate()


# --------------------------------------------------------------------------- quarter car
@pytest.mark.parametrize("kind", QC_KINDS)
def test_quarter_car_static_sag_rigid_road(kind):
    """Damped run from the unstressed reference state on z = 0 settles at the series-spring sag:
    unsprung drop (m_s+m_u) g / k_t, sprung drop additionally m_s g / k_s (1e-6 relative), and the
    tyre force -> (m_s+m_u) g. Heavier damping (zeta ~ 0.7) only shortens the settling time."""
    p = dataclasses.replace(quarter_car_default(), suspension_damping=45e3)
    v = make_qc(kind, p)
    v.initialize(0.0)
    fz = couple(v, 40000, 1e-4)
    sag = QuarterCar(p).static_sag()
    q = state_q(v)
    assert -q[1] == pytest.approx(sag["unsprung"], rel=1e-6)
    assert -q[0] == pytest.approx(sag["sprung"], rel=1e-6)
    assert sag["sprung"] == pytest.approx(p.sprung_mass * 9.81 / p.suspension_stiffness
                                          + p.total_mass * 9.81 / p.tyre.stiffness, rel=1e-14)
    assert fz[0] == pytest.approx(p.total_mass * 9.81, rel=1e-6)
    # static_equilibrium() gives the same state directly
    w = make_qc(kind, p)
    f_eq = w.static_equilibrium(np.zeros(1))
    np.testing.assert_allclose(state_q(w), [-sag["sprung"], -sag["unsprung"]], rtol=1e-12)
    assert f_eq[0] == pytest.approx(p.total_mass * 9.81, rel=1e-12)


def _free_vibration_frequencies(kind, p, ground_stiffness=None, dt=5e-5, periods=6):
    """Excite each analytic mode shape of the quarter car from its static state; measure its frequency."""
    ref = QuarterCar(p)
    f_an = ref.natural_frequencies(ground_stiffness)
    ks, ms = p.suspension_stiffness, p.sprung_mass
    measured = []
    for f in f_an:
        w2 = (2 * np.pi * f) ** 2
        shape = np.array([ks / (ks - ms * w2), 1.0])     # z_s / z_u from the sprung-mass equation
        shape *= 1e-3 / np.max(np.abs(shape))             # 1 mm peak: the tyre never lifts
        v = make_qc(kind, p)
        v.initialize(0.0)
        sag = ref.static_sag(ground_stiffness)
        q_eq = np.array([-sag["sprung"], -sag["unsprung"]])
        set_q(v, q_eq + shape)
        if ground_stiffness is not None:  # the Winkler spring starts compressed by the static force
            v.set_contact_forces(np.array([p.total_mass * p.gravity]))
        n = int(periods / f / dt)
        ys = np.empty(n)
        ts = dt * np.arange(1, n + 1)
        M = np.diag([ms, p.unsprung_mass])

        def rec(i, t, veh, fz):
            ys[i] = shape @ M @ (state_q(veh) - q_eq)      # modal coordinate
        couple(v, n, dt, ground_stiffness=ground_stiffness, record=rec)
        measured.append(crossing_frequency(ts, ys))
    return np.array(f_an), np.array(measured)


@pytest.mark.parametrize("kind", QC_KINDS)
def test_quarter_car_frequencies_rigid_road(kind):
    """Undamped free vibration in each mode on z = 0: measured frequencies (zero crossings of the
    modal coordinate) match the analytic 2-DOF eigenfrequencies within 0.5 %."""
    p = undamped(quarter_car_default())
    f_an, f_meas = _free_vibration_frequencies(kind, p)
    np.testing.assert_allclose(f_meas, f_an, rtol=5e-3)
    # the analytic helper agrees with the eigenvalues of the assembled linear model
    np.testing.assert_allclose(p.linear_system().natural_frequencies()[0], f_an, rtol=1e-12)


@pytest.mark.parametrize("kind", QC_KINDS)
def test_quarter_car_on_winkler_static(kind):
    """On a Winkler stand-in (z = -F/k_p under the tyre, one-step lag as in the master) the
    damped run settles to springs in series: surface at -m g/k_p, tyre compression m g/k_t,
    suspension m_s g/k_s (1e-6 relative)."""
    p = dataclasses.replace(quarter_car_default(), suspension_damping=45e3)
    kp = 5.0 * p.tyre.stiffness
    v = make_qc(kind, p)
    v.initialize(0.0)
    fz = couple(v, 40000, 1e-4, ground_stiffness=kp)
    m, g = p.total_mass, p.gravity
    q = state_q(v)
    surface = -fz[0] / kp
    assert surface == pytest.approx(-m * g / kp, rel=1e-6)
    assert surface - q[1] == pytest.approx(m * g / p.tyre.stiffness, rel=1e-6)
    assert q[1] - q[0] == pytest.approx(p.sprung_mass * g / p.suspension_stiffness, rel=1e-6)
    assert -q[0] == pytest.approx(QuarterCar(p).static_sag(kp)["sprung"], rel=1e-6)


@pytest.mark.parametrize("kind", QC_KINDS)
def test_quarter_car_on_winkler_frequencies(kind):
    """Tyre and Winkler spring in series act as k_t k_p/(k_t+k_p): the coupled free vibration
    matches that 2-DOF model's eigenfrequencies within 0.5 % (and differs from the rigid-road ones)."""
    p = undamped(quarter_car_default())
    kp = 3.0 * p.tyre.stiffness
    f_an, f_meas = _free_vibration_frequencies(kind, p, ground_stiffness=kp)
    np.testing.assert_allclose(f_meas, f_an, rtol=5e-3)
    f_rigid = QuarterCar(p).natural_frequencies()
    assert f_an[1] < 0.95 * f_rigid[1]


def test_exudyn_quarter_car_matches_numpy_under_prescribed_force():
    """Same contact-force history (static weight + 3 Hz and 11 Hz harmonics, held per step) into
    the NumPy RK4 quarter car and both Exudyn RK44 formulations: displacements agree within
    1e-12 m and velocities within 1e-10 m/s over 0.5 s (the schemes are the same; only round-off
    differs)."""
    p = quarter_car_default()
    cars = [QuarterCar(p), ExudynQuarterCar(p), ExudynQuarterCar(p, formulation="generic")]
    dt, n = 2e-5, 25000
    W = p.total_mass * p.gravity
    hist = [np.empty((n, 4)) for _ in cars]
    for car in cars:
        car.initialize(0.0)
        car.static_equilibrium(np.zeros(1))
    for i in range(n):
        t = i * dt
        f = np.array([W * (1 + 0.3 * np.sin(2 * np.pi * 3 * t) + 0.1 * np.sin(2 * np.pi * 11 * t))])
        for car, h in zip(cars, hist):
            car.set_contact_forces(f)
            car.step(t, dt)
            z, vz = car.contact_motion()
            o = car.outputs()
            h[i] = (o["cg_z"], z[0], o["cg_vz"], vz[0])
    for h in hist[1:]:
        np.testing.assert_allclose(h[:, :2], hist[0][:, :2], rtol=0, atol=1e-12)
        np.testing.assert_allclose(h[:, 2:], hist[0][:, 2:], rtol=0, atol=1e-10)
    assert np.ptp(hist[0][:, 0]) > 1e-3  # the force history really moved the car
    # cg_az is the sprung-mass acceleration: compare with the velocity's central difference
    a_fd = (hist[0][2:, 2] - hist[0][:-2, 2]) / (2 * dt)
    a_out = []
    car = QuarterCar(p)
    car.static_equilibrium(np.zeros(1))
    for i in range(n - 1):
        t = i * dt
        car.set_contact_forces(np.array([W * (1 + 0.3 * np.sin(2 * np.pi * 3 * t)
                                              + 0.1 * np.sin(2 * np.pi * 11 * t))]))
        car.step(t, dt)
        a_out.append(car.outputs()["cg_az"])
    np.testing.assert_allclose(a_fd, np.array(a_out)[:-1], rtol=0, atol=1e-3 * np.abs(a_fd).max())


# --------------------------------------------------------------------------- trucks
@pytest.mark.parametrize("load,mass", [("standard", 16000.0), ("overload", 25000.0)])
@pytest.mark.parametrize("suspension", ["realistic", "paper"])
def test_truck_static_axle_loads(load, mass, suspension):
    """Full truck at rest on a flat rigid road (static_equilibrium): front axle 1/3 and rear axle
    2/3 of M g, sum M g (1e-12 relative; the statics of two axles is determinate), the two duals
    of each rear side share equally, left = right, no roll."""
    p = eq1168g1(load, suspension)
    assert p.total_mass == mass
    v = ExudynTruck(p)
    f = v.static_equilibrium(np.zeros(6))
    W = mass * 9.81
    assert f.sum() == pytest.approx(W, rel=1e-12)
    assert f[:2].sum() == pytest.approx(W / 3, rel=1e-12)
    assert f[2:].sum() == pytest.approx(2 * W / 3, rel=1e-12)
    assert f[0] == pytest.approx(f[1], rel=1e-12)
    assert f[2] == pytest.approx(f[3], rel=1e-12) and f[4] == pytest.approx(f[5], rel=1e-12)
    assert f[2] == pytest.approx(f[5], rel=1e-12)
    assert abs(v.outputs()["roll"]) < 1e-12
    assert p.static_axle_loads() == pytest.approx((W / 3, 2 * W / 3), rel=1e-14)
    # the contact forces the coupling computes from that state are the same forces
    z, _ = v.contact_motion()
    np.testing.assert_allclose(tyre_force(-z, 0.0, v.tyres().stiffness, 0.0), f, rtol=1e-12)
    v.terminate()


@pytest.mark.parametrize("load", ["standard", "overload"])
def test_truck_settles_to_static_forces(load):
    """Damped run on the rigid flat road from 10 mm / 3 mrad pitch / 2 mrad roll off equilibrium:
    after 6 s the tyre forces equal the static ones within 0.1 % (sum m g, 1/3 - 2/3, duals equal)."""
    v = ExudynTruck(eq1168g1(load))
    v.initialize(0.0)
    f_static = v.static_equilibrium(np.zeros(6))
    q_eq, _ = v.coordinates()
    q0 = q_eq + np.array([0.01, 0.003, 0.002, 0.0, 0.0, 0.0, 0.0])
    v.set_initial_state(q0)
    fz = couple(v, 60000, 1e-4)
    np.testing.assert_allclose(fz, f_static, rtol=1e-3)
    W = v.params.total_mass * 9.81
    assert fz.sum() == pytest.approx(W, rel=1e-3)
    assert fz[:2].sum() / fz.sum() == pytest.approx(1 / 3, rel=1e-3)
    assert fz[2] == pytest.approx(fz[3], rel=1e-3)


def test_truck_pitch_and_roll_are_relative_to_the_static_state():
    """Like cg_z, the pitch and roll outputs are measured from the static equilibrium: on a surface
    with the left tyres 5 mm higher the equilibrium itself has pitch and roll (|q| > 0.1 mrad), yet
    the outputs there are exactly 0; off equilibrium they are the coordinate changes (1e-12)."""
    v = ExudynTruck(eq1168g1("standard"))
    v.initialize(0.0)
    zs = np.where(v.system.contact_offsets[:, 1] > 0, 0.005, 0.0)
    v.static_equilibrium(zs)
    q_eq, _ = v.coordinates()
    ip, ir = v.system.pitch_index, v.system.roll_index
    assert abs(q_eq[ip]) > 1e-4 and abs(q_eq[ir]) > 1e-4
    o = v.outputs()
    assert o["pitch"] == 0.0 and o["roll"] == 0.0 and o["cg_z"] == 0.0
    dq = np.zeros_like(q_eq)
    dq[0], dq[ip], dq[ir] = 0.01, 0.003, -0.002
    v.set_initial_state(q_eq + dq)
    o = v.outputs()
    assert o["pitch"] == pytest.approx(0.003, rel=1e-12) and o["roll"] == pytest.approx(-0.002, rel=1e-12)
    assert o["cg_z"] == pytest.approx(0.01, rel=1e-12)
    v.terminate()


@pytest.mark.parametrize("cls", [ExudynQuarterCar, ExudynHalfTruck, ExudynTruck])
def test_exudyn_static_equilibrium_is_exact(cls):
    """Consistency of the NumPy equilibrium and the Exudyn model: a damped coupled run on the rigid
    road from static_equilibrium() stays there, drift < 1e-9 m over 1 s."""
    v = cls()
    v.initialize(0.0)
    v.static_equilibrium(np.zeros(len(v.contact_names)))
    q_eq, _ = v.coordinates()
    drift = []
    couple(v, 20000, 5e-5, record=lambda i, t, veh, fz: drift.append(np.abs(veh.coordinates()[0] - q_eq).max()))
    assert max(drift) < 1e-9
    assert abs(v.outputs()["cg_z"]) < 1e-9 and abs(v.outputs()["cg_az"]) < 1e-6


def test_truck_static_equilibrium_releases_lifted_tyres():
    """No-tension active set: the rear-left outer tyre over a 20 cm deep pothole carries nothing; the forces
    still sum to m g."""
    v = ExudynTruck()
    s = np.zeros(6)
    s[2] = -0.20
    f = v.static_equilibrium(s)
    assert f[2] == 0.0 and np.all(f[[0, 1, 3, 4, 5]] > 0)
    assert f.sum() == pytest.approx(v.params.total_mass * 9.81, rel=1e-12)


def _mode_frequencies(vehicle_cls, params, dt=1e-4, periods=4):
    """Undamped free vibration in each eigenmode of the linear model; frequency of its modal coordinate."""
    sysm = params.linear_system()
    f_an, modes = sysm.natural_frequencies()
    M = sysm.mass
    measured = []
    for j, f in enumerate(f_an):
        v = vehicle_cls(params)
        v.initialize(0.0)
        v.static_equilibrium(np.zeros(sysm.n_contacts))
        q_eq, _ = v.coordinates()
        phi = modes[:, j]
        amp = 1e-3 / np.max(np.abs(sysm.contact_matrix @ phi))   # 1 mm at the tyres at most
        v.set_initial_state(q_eq + amp * phi)
        n = int(periods / f / dt)
        ys = np.empty(n)

        def rec(i, t, veh, fz):
            ys[i] = phi @ M @ (veh.coordinates()[0] - q_eq)
        couple(v, n, dt, record=rec)
        measured.append(crossing_frequency(dt * np.arange(1, n + 1), ys))
        v.terminate()
    return f_an, np.array(measured)


def test_half_truck_frequencies():
    """Half truck, undamped: bounce, pitch and both wheel-hop frequencies from free vibration
    match the eigenvalues of its linear model (4 DOF, tyres on rigid ground) within 0.5 %."""
    f_an, f_meas = _mode_frequencies(ExudynHalfTruck, undamped(half_truck("standard")))
    np.testing.assert_allclose(f_meas, f_an, rtol=5e-3)
    assert 1.0 < f_an[0] < 3.0 and 8.0 < f_an[-1] < 16.0


def test_truck_frequencies():
    """Full truck, undamped: all 7 modes (roll, bounce, pitch, 4 axle hop/roll) from free vibration
    match the eigenvalues of the linear model within 0.5 %; the half truck has the same bounce and
    pitch frequencies (it is an exact half)."""
    p = undamped(eq1168g1("standard"))
    f_an, f_meas = _mode_frequencies(ExudynTruck, p)
    np.testing.assert_allclose(f_meas, f_an, rtol=5e-3)
    f_half = half_truck(p).linear_system().natural_frequencies()[0]
    assert np.min(np.abs(f_an[:, None] - f_half[None, :2]), axis=0) == pytest.approx([0.0, 0.0], abs=1e-9)


# --------------------------------------------------------------------------- checkpoints
VEHICLES = {
    "numpy-qc": lambda: QuarterCar(speed=20.0),
    "exudyn-qc": lambda: ExudynQuarterCar(speed=20.0),
    "exudyn-qc-generic": lambda: ExudynQuarterCar(speed=20.0, formulation="generic"),
    "half-truck": lambda: ExudynHalfTruck(speed=20.0),
    "truck": lambda: ExudynTruck(speed=20.0, y0=0.2),
}


@pytest.mark.parametrize("name", list(VEHICLES))
def test_get_set_state_bit_for_bit(name):
    """A run split by get_state/set_state (into the same and into a fresh instance) equals the
    uninterrupted run exactly (np.array_equal) on a class-D road at 20 m/s."""
    road = RoadProfile("D", seed=1)
    dt = 2e-5

    def surface(t, xy):
        return road.height(xy[:, 0]), 20.0 * road.slope(xy[:, 0])

    def run(v, n, t0):
        hist = []
        tyres = v.tyres()
        for i in range(n):
            t = t0 + i * dt
            z, vz = v.contact_motion()
            zs, vs = surface(t, v.contact_xy(t))
            v.set_contact_forces(tyre_force(zs - z, vs - vz, tyres.stiffness, tyres.damping))
            v.step(t, dt)
            hist.append(np.concatenate([*v.contact_motion(), list(v.outputs().values())]))
        return np.array(hist)

    a = VEHICLES[name]()
    a.initialize(0.0)
    a.static_equilibrium(np.zeros(len(a.contact_names)))
    run(a, 500, 0.0)
    state = a.get_state()
    ref = run(a, 500, 500 * dt)
    # rewind the same instance
    a.set_state(state)
    np.testing.assert_array_equal(run(a, 500, 500 * dt), ref)
    # continue in a fresh instance
    b = VEHICLES[name]()
    b.initialize(500 * dt)
    b.set_state(state)
    np.testing.assert_array_equal(run(b, 500, 500 * dt), ref)
    assert np.ptp(ref[:, 0]) > 0  # the road moved it
