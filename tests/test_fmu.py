"""FMI vehicles: FmuVehicle (fmpy import side) and cosim.fmu_export (pythonfmu export side).

The test FMUs of :mod:`fmu_helpers` are built once per session (PythonFMU
builds take milliseconds; the whole file runs in well under a minute).
References are closed forms (static sag of springs in series, the 2-DOF
quarter-car eigenfrequencies), an independent integration of the same ODE
(``scipy.integrate.solve_ivp``) and, for the exported FMUs, the in-process
Exudyn vehicle under the same exchange.
"""

from __future__ import annotations

import math
import tomllib
import zipfile

import numpy as np
import pytest

from cosim.tyre import tyre_force
from fmu_helpers import (
    CAR_A,
    CAR_B,
    build_test_fmu,
    copy_as_model_exchange_only,
    copy_without_interfaces,
    copy_without_binary,
    copy_without_model_description,
    quarter_car_source,
    write_not_a_zip,
)
from vehicle_models.fmu_vehicle import ContactMap, FmuError, FmuVehicle, fmu_vehicle_from_config, inspect_fmu

pytestmark = pytest.mark.integration

G = 9.81
KP = 2.0e7  # Winkler stand-in for the pavement [N/m]: 20 x the tyre, as a pavement is much stiffer


# --------------------------------------------------------------------------- closed forms
def static_state(car: dict, kp: float | None = None) -> dict[str, float]:
    """Series springs: ground (kp), tyre (kt) carry (ms+mu) g; the suspension ms g."""
    m = car["ms"] + car["mu"]
    ground = 0.0 if kp is None else m * G / kp
    zu = -ground - m * G / car["kt"]
    return {"force": m * G, "surface": -ground, "zu": zu, "zs": zu - car["ms"] * G / car["ks"]}


def natural_frequencies(car: dict, kp: float | None = None) -> np.ndarray:
    """Undamped 2-DOF quarter car: roots of ms mu w^4 - (ms (ks + k) + mu ks) w^2 + ks k = 0 [Hz]."""
    ms, mu, ks, k = car["ms"], car["mu"], car["ks"], car["kt"]
    if kp is not None:
        k = k * kp / (k + kp)
    a, b, c = ms * mu, ms * (ks + k) + mu * ks, ks * k
    disc = math.sqrt(b * b - 4 * a * c)
    return np.sqrt([2 * c / (b + disc), (b + disc) / (2 * a)]) / (2 * math.pi)


def modal_frequencies(y: np.ndarray, h: float) -> np.ndarray:
    """Frequencies [Hz] of a sampled free response ``y`` (n, 2) by a vector AR(2) fit.

    ``y_{k+2} = A1 y_{k+1} + A0 y_k + c`` holds exactly for the samples of a
    linear 2-DOF system (4 states, 2 outputs); the eigenvalues of the
    companion matrix are ``exp((-zeta w +- i w_d) h)``.
    """
    X = np.hstack([y[1:-1], y[:-2], np.ones((len(y) - 2, 1))])
    coef, *_ = np.linalg.lstsq(X, y[2:], rcond=None)
    A1, A0 = coef[:2].T, coef[2:4].T
    comp = np.block([[A1, A0], [np.eye(2), np.zeros((2, 2))]])
    lam = np.linalg.eigvals(comp)
    s = np.log(lam.astype(complex)) / h
    return np.sort(np.abs(s[s.imag > 0]) / (2 * math.pi))


# --------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    """All FMI 2.0 test FMUs, built once."""
    d = tmp_path_factory.mktemp("fmus")
    out = {
        "motion_a": build_test_fmu(quarter_car_source("QcMotionA", "motion", **CAR_A), "qc_motion_a", d),
        "motion_b": build_test_fmu(quarter_car_source("QcMotionB", "motion", **CAR_B), "qc_motion_b", d),
        "force_a": build_test_fmu(quarter_car_source("QcForceA", "force", **CAR_A), "qc_force_a", d),
        "force_b": build_test_fmu(quarter_car_source("QcForceB", "force", **CAR_B), "qc_force_b", d),
        "no_state": build_test_fmu(
            quarter_car_source("QcNoState", "motion", **CAR_A),
            "qc_no_state",
            d,
            canGetAndSetFMUstate="false",
            canSerializeFMUstate="false",
        ),
        "motion_noser": build_test_fmu(
            quarter_car_source("QcNoSerialize", "motion", **CAR_A),
            "qc_no_serialize",
            d,
            canGetAndSetFMUstate="true",
            canSerializeFMUstate="false",
        ),
        "fixed_step": build_test_fmu(
            quarter_car_source("QcFixedStep", "motion", **CAR_A),
            "qc_fixed_step",
            d,
            canHandleVariableCommunicationStepSize="false",
        ),
        "unfixed": build_test_fmu(
            quarter_car_source("QcUnfixed", "motion", **CAR_A), "qc_unfixed", d, fix_structure=False
        ),
    }
    return out


@pytest.fixture(scope="session")
def fmus3(tmp_path_factory):
    """FMI 3.0 test FMUs (PythonFMU3)."""
    pytest.importorskip("pythonfmu3")
    d = tmp_path_factory.mktemp("fmus3")
    return {
        "motion_a": build_test_fmu(
            quarter_car_source("QcMotionA3", "motion", fmi=3, **CAR_A), "qc_motion_a3", d, fmi=3
        ),
    }


def motion_contacts(**kw) -> list[ContactMap]:
    return [ContactMap("tyre", input_z="tyre.z", input_vz="tyre.vz", output_force="tyre.fz", **kw)]


def force_contacts(car: dict, **kw) -> list[ContactMap]:
    kw.setdefault("output_z", "tyre.z")
    kw.setdefault("output_vz", "tyre.vz")
    return [ContactMap("tyre", input_force="tyre.fz", stiffness=car["kt"], damping=car["ct"], **kw)]


OUTPUTS = {"cg_z": "cg_z", "wheel_z": "wheel_z", "cg_az": "cg_az"}


def make(fmus, name: str, car: dict, **kw) -> FmuVehicle:
    causality = "motion" if name.startswith("motion") else "force"
    contacts = motion_contacts() if causality == "motion" else force_contacts(car)
    kw.setdefault("outputs", OUTPUTS)
    v = FmuVehicle(fmus[name], causality=causality, contacts=contacts, **kw)
    v.initialize(0.0)
    return v


def run_loop(
    veh: FmuVehicle, car: dict, *, dt: float, n: int, kp: float | None = None, road=None, every: int = 1
) -> dict[str, np.ndarray]:
    """The test's coupling loop: rigid surface, Winkler stand-in ``z = -F/kp`` (lagged one
    step) or a prescribed road ``road(t) -> (z, vz)``; explicit exchange, inputs held."""
    zs = static_state(car, kp)["surface"] if kp is not None else 0.0
    vs = 0.0
    rec = {k: [] for k in ("t", "F", "cg_z", "wheel_z")}
    for k in range(n):
        t = k * dt
        if road is not None:
            zs, vs = road(t)
        if veh.causality == "motion":
            veh.set_surface_motion(np.array([zs]), np.array([vs]))
            f = float(veh.contact_forces()[0])
        else:
            z, vz = veh.contact_motion()
            f = float(tyre_force(zs - z, vs - vz, car["kt"], car["ct"])[0])
            veh.set_contact_forces(np.array([f]))
        veh.step(t, dt)
        if kp is not None:
            zs = -f / kp
        if (k + 1) % every == 0:
            o = veh.outputs()
            rec["t"].append(t + dt)
            rec["F"].append(f)
            rec["cg_z"].append(o["cg_z"])
            rec["wheel_z"].append(o["wheel_z"])
    return {k: np.array(v) for k, v in rec.items()}


# --------------------------------------------------------------------------- statics
@pytest.mark.parametrize("kind", ["motion", "force"])
@pytest.mark.parametrize("ground", ["rigid", "winkler"])
def test_static_sag_series_springs(fmus, kind, ground):
    """Static sag = series springs: tyre (and Winkler ground) carry (ms+mu) g, the suspension ms g.

    Reference: closed form. The FMU is settled dynamically (its own damping
    for "motion", through the tyre springs of the coupling for "force"); on the
    Winkler stand-in the surface follows ``z = -F/kp`` by the same fixed-point
    iteration the master uses. Tolerance 1e-8 relative: settle_tol = 1e-10
    bounds the residual oscillation.
    """
    car = CAR_A
    kp = KP if ground == "winkler" else None
    ref = static_state(car, kp)
    veh = make(fmus, f"{kind}_a", car, settle_tol=1e-10, outputs_from="fmu")
    try:
        s = np.zeros(1)
        for _ in range(10):
            f = veh.static_equilibrium(s)
            s_new = np.zeros(1) if kp is None else -f / kp
            if abs(s_new[0] - s[0]) < 1e-15:
                break
            s = s_new
        out = veh.outputs()
        assert f[0] == pytest.approx(ref["force"], rel=1e-8)
        assert s[0] == pytest.approx(ref["surface"], rel=1e-8, abs=1e-15)
        assert out["wheel_z"] == pytest.approx(ref["zu"], rel=1e-8)
        assert out["cg_z"] == pytest.approx(ref["zs"], rel=1e-8)
        if kind == "force":
            z, vz = veh.contact_motion()
            assert z[0] == pytest.approx(ref["zu"], rel=1e-8)
            assert abs(vz[0]) < 1e-8
        veh.initialize(0.0)  # a running instance keeps its (settled) state: only the clock is re-based
        assert veh.outputs() == out
    finally:
        veh.terminate()


# --------------------------------------------------------------------------- dynamics
FREQ_CASES = [("motion", "rigid"), ("force", "rigid"), ("motion", "winkler"), ("force", "winkler")]


def free_response_frequencies(fmus, name, car, kp, dt=1e-4, t_end=2.0, every=10):
    st = static_state(car, kp)
    start = {"cs": 0.0, "ct": 0.0, "zs0": st["zs"] + 2e-3, "zu0": st["zu"] - 1e-3}
    undamped = dict(car, cs=0.0, ct=0.0)
    veh = make(fmus, name, undamped, start_values=start)
    try:
        rec = run_loop(veh, undamped, dt=dt, n=int(round(t_end / dt)), kp=kp, every=every)
    finally:
        veh.terminate()
    y = np.column_stack([rec["cg_z"], rec["wheel_z"]])
    return modal_frequencies(y, dt * every)


@pytest.mark.parametrize("kind,ground", FREQ_CASES)
def test_natural_frequencies(fmus, kind, ground):
    """Undamped free response: body-bounce and wheel-hop frequencies vs the closed form.

    Reference: roots of the 2-DOF characteristic polynomial, tyre on rigid
    ground or in series with the Winkler spring. Communication step 1e-4 s.
    Frequencies from an AR(2) fit of the sampled response (exact for a
    linear 2-DOF). Tolerance 0.5 % (the issue's bound); the achieved error
    is printed (-s): about 1e-9 for "motion" on rigid ground (constant
    inputs: only the FMU's RK4), 1e-6-1e-4 where the explicit exchange acts.
    """
    kp = KP if ground == "winkler" else None
    f = free_response_frequencies(fmus, f"{kind}_a", CAR_A, kp)
    ref = natural_frequencies(CAR_A, kp)
    err = np.abs(f / ref - 1.0)
    print(f"\n{kind}/{ground}: f = {f} Hz, analytic {ref} Hz, rel. error {err}")
    assert len(f) == 2
    assert np.all(err <= 5e-3)


def test_swapping_fmus_same_loop(fmus):
    """The same loop with two different FMUs (cars A and B) gives each its own analytic result.

    Reference: closed-form static force (m g) and frequencies of each car;
    tolerances as in the static and frequency tests.
    """
    results = {}
    for label, car in (("a", CAR_A), ("b", CAR_B)):
        veh = make(fmus, f"motion_{label}", car, settle_tol=1e-10)
        try:
            f = veh.static_equilibrium(np.zeros(1))
        finally:
            veh.terminate()
        freqs = free_response_frequencies(fmus, f"motion_{label}", car, None)
        results[label] = (f[0], freqs)
        assert f[0] == pytest.approx(static_state(car)["force"], rel=1e-8)
        np.testing.assert_allclose(freqs, natural_frequencies(car), rtol=5e-3)
    assert abs(results["a"][0] - results["b"][0]) > 1e3  # really two different vehicles


@pytest.mark.parametrize("kind,excitation", [("motion", "road"), ("force", "road"), ("force", "free")])
def test_zoh_communication_step_error(fmus, kind, excitation):
    """Cost of holding the inputs over a communication step (zero-order hold): error O(dt).

    Reference: ``solve_ivp`` (DOP853, rtol 1e-11) of the same quarter car
    with the road and the tyre law continuous in time. "road": sinusoidal
    road 5 mm at 3 Hz from the static state; "free": a 2 mm body
    displacement released (the tyre force is the held input). The error is
    max |z_s - z_s,ref| over 1 s relative to the response amplitude; the
    observed order (polyfit over dt = 4, 2, 1, 0.5 ms) must be 1 within 0.15.
    The errors are printed (-s).
    """
    from scipy.integrate import solve_ivp

    car = CAR_A
    st = static_state(car)
    A, Om = 5e-3, 2 * math.pi * 3.0
    if excitation == "road":
        road = lambda t: (A * math.sin(Om * t), A * Om * math.cos(Om * t))  # noqa: E731
        x0 = [st["zs"], st["zu"], 0.0, 0.0]
    else:
        road = None
        x0 = [st["zs"] + 2e-3, st["zu"], 0.0, 0.0]

    def rhs(t, x):
        zs, zu, vs, vu = x
        zr, vr = road(t) if road else (0.0, 0.0)
        fs = car["ks"] * (zs - zu) + car["cs"] * (vs - vu)
        d = zr - zu
        ft = max(0.0, car["kt"] * d + car["ct"] * (vr - vu)) if d > 0 else 0.0
        return [vs, vu, (-fs - car["ms"] * G) / car["ms"], (fs - car["mu"] * G + ft) / car["mu"]]

    t_end = 1.0
    dts = [4e-3, 2e-3, 1e-3, 5e-4]
    errors = []
    for dt in dts:
        n = int(round(t_end / dt))
        veh = make(fmus, f"{kind}_a", car, start_values={"zs0": x0[0], "zu0": x0[1]})
        try:
            rec = run_loop(veh, car, dt=dt, n=n, road=road)
        finally:
            veh.terminate()
        sol = solve_ivp(rhs, (0.0, t_end), x0, method="DOP853", rtol=1e-11, atol=1e-13, t_eval=rec["t"], max_step=1e-3)
        amp = np.max(np.abs(sol.y[0] - st["zs"]))
        errors.append(np.max(np.abs(rec["cg_z"] - sol.y[0])) / amp)
    order = np.polyfit(np.log(dts), np.log(errors), 1)[0]
    print(f"\nZOH {kind}/{excitation}: dt {dts} -> rel. error {['%.3e' % e for e in errors]}, order {order:.3f}")
    assert abs(order - 1.0) < 0.15


# --------------------------------------------------------------------------- instances and checkpoints
def test_two_instances_keep_separate_states(fmus):
    """Two instances of one FMU in one process, stepped interleaved, equal each one run alone.

    Reference: the same runs done one after the other (exact equality: the
    same arithmetic).
    """
    car = CAR_A
    st = static_state(car)
    starts = [{"zs0": st["zs"] + 3e-3, "zu0": st["zu"]}, {"zs0": st["zs"] - 1e-3, "zu0": st["zu"] + 2e-3}]
    alone = []
    for sv in starts:
        v = make(fmus, "motion_a", car, start_values=sv)
        alone.append(run_loop(v, car, dt=1e-3, n=300)["cg_z"])
        v.terminate()
    v1, v2 = (make(fmus, "motion_a", car, start_values=sv) for sv in starts)
    together = [[], []]
    try:
        for k in range(300):
            for v, rec in ((v1, together[0]), (v2, together[1])):
                v.set_surface_motion(np.zeros(1), np.zeros(1))
                v.step(k * 1e-3, 1e-3)
                rec.append(v.outputs()["cg_z"])
    finally:
        v1.terminate()
        v2.terminate()
    np.testing.assert_array_equal(np.array(together[0]), alone[0])
    np.testing.assert_array_equal(np.array(together[1]), alone[1])
    assert np.max(np.abs(alone[0] - alone[1])) > 1e-4


@pytest.mark.parametrize("version", [2, 3])
def test_checkpoint_roundtrip(fmus, request, version):
    """get_state/set_state (getFMUstate + serialize) restores a run exactly, also into a new instance.

    Reference: the continued run itself (bitwise equality).
    """
    path = (fmus if version == 2 else request.getfixturevalue("fmus3"))["motion_a"]
    road = lambda t: (2e-3 * math.sin(20.0 * t), 4e-2 * math.cos(20.0 * t))  # noqa: E731

    def new():
        v = FmuVehicle(path, causality="motion", contacts=motion_contacts(), outputs=OUTPUTS)
        v.initialize(0.0)
        return v

    def cont(v, k0, n=100):
        out = []
        for k in range(k0, k0 + n):
            zs, vs = road(k * 1e-3)
            v.set_surface_motion(np.array([zs]), np.array([vs]))
            out.append(float(v.contact_forces()[0]))
            v.step(k * 1e-3, 1e-3)
            out.append(v.outputs()["cg_z"])
        return np.array(out)

    v = new()
    try:
        cont(v, 0)
        state = v.get_state()
        assert state["fmu_state"].dtype == np.uint8  # serialized
        first = cont(v, 100)
        v.set_state(state)
        again = cont(v, 100)
        w = new()
        try:
            w.set_state(state)
            other = cont(w, 100)
        finally:
            w.terminate()
    finally:
        v.terminate()
    np.testing.assert_array_equal(again, first)
    np.testing.assert_array_equal(other, first)


def test_checkpoint_without_serialization(fmus):
    """canGetAndSetFMUstate without canSerializeFMUstate: an in-process handle, this instance only.

    Reference: the continued run (bitwise); another instance refuses the handle.
    """
    car = CAR_A
    v = make(fmus, "motion_noser", car)
    w = make(fmus, "motion_noser", car)
    try:
        run_loop(v, car, dt=1e-3, n=50, road=lambda t: (1e-3 * math.sin(40 * t), 4e-2 * math.cos(40 * t)))
        state = v.get_state()
        assert state["fmu_state"].dtype == object
        a = run_loop(v, car, dt=1e-3, n=50)["cg_z"]
        v.set_state(state)
        np.testing.assert_array_equal(run_loop(v, car, dt=1e-3, n=50)["cg_z"], a)
        with pytest.raises(FmuError, match="state handle of another instance"):
            w.set_state(state)
    finally:
        v.terminate()
        w.terminate()


def test_fmi3_matches_fmi2(fmus, fmus3):
    """The FMI 3.0 build of the same quarter car (PythonFMU3, FMU3Slave code path) runs identically.

    Reference: the FMI 2.0 run (same Python arithmetic: exact equality), and
    the closed-form static force.
    """
    car = CAR_A
    runs = []
    for path in (fmus["motion_a"], fmus3["motion_a"]):
        v = FmuVehicle(path, causality="motion", contacts=motion_contacts(), outputs=OUTPUTS)
        v.initialize(0.0)
        try:
            f = v.static_equilibrium(np.zeros(1))
            rec = run_loop(v, car, dt=1e-3, n=200, road=lambda t: (1e-3 * math.sin(30 * t), 3e-2 * math.cos(30 * t)))
            runs.append((f, rec["cg_z"], rec["F"]))
        finally:
            v.terminate()
    assert v.fmi3
    assert runs[1][0][0] == pytest.approx(static_state(car)["force"], rel=1e-8)
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    np.testing.assert_array_equal(runs[0][2], runs[1][2])


def test_force_fmu_z_offset_and_finite_difference(fmus):
    """Causality "force" with the wheel centre as output (z_offset = -radius) and no vz output.

    Reference: the mapping with the tyre's lowest point and its velocity:
    same contact height to round-off (1e-12 m); the backward difference
    equals (z_n - z_{n-1})/dt exactly and is within O(dt) of the true velocity.
    """
    car = CAR_A
    st = static_state(car)
    sv = {"zs0": st["zs"] + 2e-3, "zu0": st["zu"]}
    a = FmuVehicle(fmus["force_a"], causality="force", contacts=force_contacts(car), outputs=OUTPUTS, start_values=sv)
    b = FmuVehicle(
        fmus["force_a"],
        causality="force",
        outputs=OUTPUTS,
        start_values=sv,
        contacts=force_contacts(car, output_z="wheel_centre_z", output_vz=None, z_offset=-0.5),
    )
    try:
        a.initialize(0.0)
        b.initialize(0.0)
        dt = 1e-4
        prev = b.contact_motion()[0][0]
        for k in range(200):
            for v in (a, b):
                v.set_contact_forces(np.array([static_state(car)["force"]]))
                v.step(k * dt, dt)
            (za, vza), (zb, vzb) = a.contact_motion(), b.contact_motion()
            assert zb[0] == pytest.approx(za[0], abs=1e-12)
            assert vzb[0] == pytest.approx((zb[0] - prev) / dt, rel=1e-12, abs=1e-15)
            assert abs(vzb[0] - vza[0]) < 2e-3 * 0.5 + 1e-6  # |a_u| dt/2 with |a_u| < 10 m/s^2
            prev = zb[0]
    finally:
        a.terminate()
        b.terminate()


# --------------------------------------------------------------------------- errors
def _motion(path, **kw):
    kw.setdefault("contacts", motion_contacts())
    return FmuVehicle(path, causality="motion", **kw)


def test_error_missing_file(tmp_path):
    with pytest.raises(FmuError, match="does not exist"):
        _motion(tmp_path / "nope.fmu")


def test_error_not_a_zip(tmp_path):
    with pytest.raises(FmuError, match="not a zip archive"):
        _motion(write_not_a_zip(tmp_path / "bad.fmu"))


def test_error_zip_without_model_description(fmus, tmp_path):
    with pytest.raises(FmuError, match="contains no modelDescription.xml"):
        _motion(copy_without_model_description(fmus["motion_a"], tmp_path / "nomd.fmu"))


def test_error_unknown_variable_lists_variables(fmus):
    with pytest.raises(FmuError) as exc:
        _motion(fmus["motion_a"], contacts=[ContactMap("tyre", input_z="tyre.zz", output_force="tyre.fz")])
    msg = str(exc.value)
    assert "'tyre.zz'" in msg and "does not exist" in msg
    assert "inputs: tyre.z (Real), tyre.vz (Real)" in msg and "tyre.fz (Real)" in msg and "ms (Real)" in msg


def test_error_wrong_causality(fmus):
    with pytest.raises(FmuError, match="'tyre.fz' .*has causality 'output'; it must be 'input'"):
        _motion(fmus["motion_a"], contacts=[ContactMap("tyre", input_z="tyre.fz", output_force="tyre.fz")])
    with pytest.raises(FmuError, match="'tyre.z' .*has causality 'input'; it must be 'output'"):
        _motion(fmus["motion_a"], contacts=[ContactMap("tyre", input_z="tyre.z", output_force="tyre.z")])
    with pytest.raises(FmuError, match="causality 'force' contacts map .*fields of causality 'motion'"):
        FmuVehicle(
            fmus["force_a"],
            causality="force",
            contacts=[ContactMap("tyre", input_z="tyre.z", input_force="tyre.fz", output_z="tyre.z", stiffness=1e6)],
        )


def test_error_wrong_type(fmus):
    with pytest.raises(FmuError, match="'n_steps' .*is of type Integer; it must be Real"):
        _motion(fmus["motion_a"], contacts=[ContactMap("tyre", input_z="tyre.z", output_force="n_steps")])
    with pytest.raises(FmuError, match="start value 'heavy' for 'ms' does not fit its type Real"):
        _motion(fmus["motion_a"], start_values={"ms": "heavy"})
    with pytest.raises(FmuError, match="start value for 'cg_z' .*cannot be set"):
        _motion(fmus["motion_a"], start_values={"cg_z": 1.0})


def test_error_model_exchange_binary_that_cannot(fmus, tmp_path):
    """Model exchange is driven with CVODE (tests/test_fmu_me.py); an FMU that only *claims* it (the
    PythonFMU 2 binary implements co-simulation only) fails at the start with a clear error."""
    me2 = copy_as_model_exchange_only(fmus["motion_a"], tmp_path / "me2.fmu")
    v = _motion(me2)
    assert v.model_exchange
    with pytest.raises(FmuError, match=r"me2.fmu': (instantiation|initialization) failed"):
        v.initialize(0.0)
    v.terminate()


def test_error_no_interface(fmus, tmp_path):
    with pytest.raises(FmuError, match=r"\(model 'QcMotionA', FMI 2.0\) has neither a co-simulation nor a model-exchange"):
        _motion(copy_without_interfaces(fmus["motion_a"], tmp_path / "none.fmu"))


def test_error_no_binary_for_platform(fmus, tmp_path):
    import fmpy

    nobin = copy_without_binary(fmus["motion_a"], tmp_path / "nobin.fmu")
    with pytest.raises(
        FmuError,
        match=f"no co-simulation binary for this platform: expected binaries/{fmpy.platform}/QcMotionA.so; binaries present for: \\['win64'\\]",
    ):
        _motion(nobin)


def test_validation_problems_are_warnings_listed_once(fmus, caplog):
    """PythonFMU 0.7 omits ModelStructure/InitialUnknowns: FMPy's validation reports it, the FMU stays usable.

    Real failure mode: the FMU as PythonFMU writes it. Lenient (default): one
    warning listing the problem, logged once per file however many vehicles
    open it; the FMU runs. ``strict=True``: an error naming the problem and
    the switch. No message tells the user to pass a keyword a scenario
    file cannot give.
    """
    import logging

    from vehicle_models import fmu_description

    fmu_description.WARNED_ONCE.clear()
    with caplog.at_level(logging.WARNING, logger="vehicle_models"):
        v = _motion(fmus["unfixed"])
        w = _motion(fmus["unfixed"])
    warnings = [r for r in caplog.records if "FMPy's validation" in r.getMessage()]
    assert len(warnings) == 1
    assert "InitialUnknowns" in warnings[0].getMessage() and "strict = true" in warnings[0].getMessage()
    assert v.validation_problems and v.validation_problems == w.validation_problems
    v.initialize(0.0)
    v.step(0.0, 1e-3)
    v.terminate()
    w.terminate()
    with pytest.raises(FmuError, match="(?s)fails FMPy's validation .*strict = true makes them errors.*InitialUnknowns") as exc:
        _motion(fmus["unfixed"], strict=True)
    assert "validate=False" not in str(exc.value)
    assert _motion(fmus["motion_a"], strict=True).validation_problems == ()


def test_error_refused_step(fmus):
    v = _motion(fmus["motion_a"], start_values={"max_step": 1e-3})
    v.initialize(0.0)
    try:
        v.step(0.0, 1e-3)
        with pytest.raises(
            FmuError,
            match="communicationStepSize=0.002\\) failed.*discarded the step.*refuses this communication step size",
        ):
            v.step(1e-3, 2e-3)
    finally:
        v.terminate()


def test_error_fixed_step_fmu(fmus):
    v = _motion(fmus["fixed_step"])
    v.initialize(0.0)
    try:
        v.step(0.0, 1e-3)
        v.step(1e-3, 1e-3)
        with pytest.raises(FmuError, match="canHandleVariableCommunicationStepSize=false"):
            v.step(2e-3, 5e-4)
    finally:
        v.terminate()


def test_error_cannot_checkpoint(fmus):
    v = _motion(fmus["no_state"])
    v.initialize(0.0)
    try:
        with pytest.raises(FmuError, match=r"this FMU cannot be checkpointed \(canGetAndSetFMUstate=false\)"):
            v.get_state()
    finally:
        v.terminate()


def test_error_wrong_protocol_side_and_settle(fmus):
    v = _motion(fmus["motion_a"], start_values={"cs": 0.0, "ct": 0.0}, settle_time=1.0)
    v.initialize(0.0)
    try:
        with pytest.raises(FmuError, match="contact_motion\\(\\) is for causality 'force'"):
            v.contact_motion()
        with pytest.raises(FmuError, match="did not settle .*settle_time=1.0 s"):
            v.static_equilibrium(np.zeros(1))
    finally:
        v.terminate()
    with pytest.raises(ValueError, match="stiffness = 0.0 must be > 0 for causality 'force'"):
        FmuVehicle(
            fmus["force_a"], causality="force", contacts=[ContactMap("tyre", input_force="tyre.fz", output_z="tyre.z")]
        )


# --------------------------------------------------------------------------- inspection and config
def test_inspect_fmu_and_template_roundtrip(fmus):
    """inspect_fmu lists the interface and its TOML template builds a working FmuVehicle."""
    text = inspect_fmu(fmus["force_a"])
    for part in (
        "FMI version: 2.0",
        "model name: QcForceA",
        "co-simulation (modelIdentifier QcForceA",
        "platforms: linux64",
        "validation: ok",
        "inputs (1):",
        "  tyre.fz: Real start=0",
        "parameters (14):",
        "  ms: Real start=2400",
        "[vehicle.fmu]",
        'causality = "force"',
    ):
        assert part in text, part
    toml = text[text.index("[vehicle.fmu]") :]
    cfg = tomllib.loads(toml)["vehicle"]["fmu"]
    cfg["path"] = str(fmus["force_a"])
    assert cfg["contacts"][0]["input_force"] == "tyre.fz" and cfg["contacts"][0]["stiffness"] == 1.0e6
    v = fmu_vehicle_from_config(cfg)
    v.initialize(0.0)
    try:
        f = v.static_equilibrium(np.zeros(1))
        assert f[0] == pytest.approx(static_state(CAR_A)["force"], rel=1e-7)
    finally:
        v.terminate()
    with pytest.raises(ValueError, match="unknown key\\(s\\) \\['colour'\\]"):
        fmu_vehicle_from_config(dict(cfg, colour="red"))


def test_inspect_template_is_a_valid_scenario_vehicle(fmus, tmp_path):
    """The template's [vehicle] table passes the scenario loader (cosim.config) unchanged but for the path."""
    config = pytest.importorskip("cosim.config")
    import shutil

    for name in ("motion_a", "force_a"):
        fmu = shutil.copy2(fmus[name], tmp_path / fmus[name].name)
        text = inspect_fmu(fmu)
        vehicle = tomllib.loads(text[text.index("[vehicle]\n") :])["vehicle"]
        data = config.scenario_to_dict(config.load_builtin("demo"))
        data["vehicle"] = vehicle
        s = config.scenario_from_dict(data, base_dir=tmp_path)
        assert s.vehicle.kind == "fmu" and s.vehicle.fmu.contacts[0].name == "tyre"


# --------------------------------------------------------------------------- exported vehicles
@pytest.fixture(scope="session")
def exported(tmp_path_factory):
    pytest.importorskip("exudyn")
    from cosim.fmu_export import export_vehicle_fmu

    d = tmp_path_factory.mktemp("exported")
    return {v: export_vehicle_fmu(v, out=d / f"{v}.fmu") for v in ("quarter_car", "half_truck", "eq1168g1")}


def _spec(path):
    import json

    with zipfile.ZipFile(path) as zf:
        return json.loads(zf.read("resources/vehicle.json"))


@pytest.mark.parametrize("vehicle", ["quarter_car", "half_truck", "eq1168g1"])
def test_exported_fmu_validates_and_rests_in_simulate_fmu(exported, vehicle):
    """Exported FMU: FMPy's validation finds no problem; fmpy.simulate_fmu with zero inputs
    keeps it at its static equilibrium: contact forces sum to m g.

    Reference: m g (closed form); tolerance 1e-9 relative (the equilibrium is
    solved exactly at initialization; the run only adds round-off).
    """
    import fmpy
    from fmpy.validation import validate_fmu

    path = exported[vehicle]
    assert validate_fmu(str(path)) == []
    spec = _spec(path)
    names = [f"{c}.fz" for c in spec["contacts"]]
    res = fmpy.simulate_fmu(str(path), stop_time=0.05, output_interval=1e-3, output=names + ["cg_z"])
    total = sum(res[n] for n in names)
    mg = spec["total_mass"] * spec["gravity"]
    np.testing.assert_allclose(total, mg, rtol=1e-9)
    assert np.max(np.abs(res["cg_z"])) < 1e-9


def test_exported_quarter_car_settles_from_drop(exported):
    """Without equilibrium_at_init the quarter car is dropped from the reference configuration
    and settles in fmpy.simulate_fmu to contact force m g.

    Reference: m g; tolerance 5e-5 relative after 8 s: the body mode
    (1.73 Hz) decays at about 1.6 1/s (measured envelope 16 % at 2 s, 0.6 %
    at 4 s), leaving ~1e-5 of the initial 100 % force deficit; the explicit
    exchange at the 1 ms communication step has no static bias.
    """
    import fmpy

    path = exported["quarter_car"]
    spec = _spec(path)
    res = fmpy.simulate_fmu(
        str(path), stop_time=8.0, output_interval=1e-3, output=["tyre.fz"], start_values={"equilibrium_at_init": False}
    )
    mg = spec["total_mass"] * spec["gravity"]
    assert res["tyre.fz"][0] == 0.0
    assert res["tyre.fz"][-1] == pytest.approx(mg, rel=5e-5)
    assert np.max(res["tyre.fz"]) > 1.2 * mg  # it really fell


@pytest.mark.parametrize("vehicle", ["quarter_car", "half_truck", "eq1168g1"])
def test_exported_fmu_reproduces_in_process_vehicle(exported, vehicle):
    """The exported FMU through FmuVehicle ("motion") vs the in-process Exudyn vehicle ("force")
    with the master's exchange on a rigid, moving road.

    Reference: the in-process Exudyn vehicle (same tyre law, same
    extrapolation, same RK44 steps). Tolerance 1e-12 relative on the contact
    forces and 1e-15 m on cg_z: the arithmetic is the same, so only
    round-off could differ (observed: exactly equal).
    """
    from cosim.fmu_export import compare_with_in_process

    def road(t, xy):
        ph = xy[:, 0] * 2.0 + xy[:, 1]
        return 3e-3 * np.sin(25.0 * t + ph), 7.5e-2 * np.cos(25.0 * t + ph)

    r = compare_with_in_process(exported[vehicle], n_steps=400, dt=5e-5, surface=road)
    print(f"\n{vehicle}: max rel force diff {r['max_rel_force']:.3e}, outputs {r['max_abs_output']}")
    np.testing.assert_allclose(r["static_fmu"], r["static_ref"], rtol=1e-12)
    assert r["max_rel_force"] <= 1e-12
    assert r["max_abs_output"]["cg_z"] <= 1e-15
    assert np.ptp(r["fz_ref"][:, 0]) > 100.0  # the road really excites the vehicle


def test_exported_fmu_mapping_and_checkpoint(exported):
    """The exported truck's constants give the in-process truck's contact geometry; its FMU
    state round-trips through FmuVehicle.get_state/set_state.

    Reference: ExudynTruck.contact_xy / tyres (exact), and the continued run (bitwise).
    """
    from cosim.fmu_export import exported_fmu_vehicle, vehicle_from_spec

    path = exported["eq1168g1"]
    v = exported_fmu_vehicle(path, speed=15.0, x0=3.0, y0=0.2)
    ref = vehicle_from_spec(_spec(path), speed=15.0, x0=3.0, y0=0.2)
    try:
        np.testing.assert_array_equal(v.contact_xy(0.3), ref.contact_xy(0.3))
        assert v.contact_names == ref.contact_names
        np.testing.assert_array_equal(v.tyres().pressure, ref.tyres().pressure)
        v.initialize(0.0)
        f = v.static_equilibrium(np.zeros(6))
        assert f.sum() == pytest.approx(16000.0 * 9.81, rel=1e-12)

        def run(k0):
            out = []
            for k in range(k0, k0 + 20):
                v.set_surface_motion(np.full(6, 1e-3 * math.sin(k)), np.zeros(6))
                out.append(v.contact_forces())
                v.step(k * 1e-4, 1e-4)
            return np.array(out)

        run(0)
        state = v.get_state()
        a = run(20)
        v.set_state(state)
        np.testing.assert_array_equal(run(20), a)
        text = inspect_fmu(path)
        cfg = tomllib.loads(text[text.index("[vehicle.fmu]") :])["vehicle"]["fmu"]
        assert cfg["equilibrium"] == "initial"  # our exported FMUs start at rest: the template says so
        assert [c["name"] for c in cfg["contacts"]] == list(ref.contact_names)
        np.testing.assert_allclose(
            [[c["x_offset"], c["y_offset"]] for c in cfg["contacts"]], ref.system.contact_offsets, rtol=1e-15
        )
    finally:
        v.terminate()
        ref.terminate()
