"""Frequency-band damping (pavement.damping): relaxation mechanisms carried by the explicit solver.

References: the damping ratio ``Im M / (2 Re M)`` of the fitted complex
modulus; for the solver, free decay of single modes of a laterally confined
column (a 1-D chain: plane masses joined by springs of the constrained
modulus ``lam + 2 mu``), measured from the simulation and compared with the
target ratio and with the exact eigenvalue of the chain's modal ODE with the
mechanism histories as extra states (independent of the solver).
"""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest
import scipy.linalg as sla
from scipy.optimize import least_squares

import pavement.explicit as ex
from pavement.damping import band_damped_layer, band_mechanisms, complex_modulus, damping_ratio, scaled_mechanisms
from pavement.explicit import ExplicitSolver, stable_time_step
from pavement.materials import Layer, lame_parameters, table1_layers
from pavement.mesh import LayeredMesh, layered_mesh

ZETA, F1, F2 = 0.02, 2.0, 100.0
BASE = Layer("soil", None, E=100e6, E_static=100e6, nu=0.3, rho=2000.0)


def _band(f1=F1, f2=F2, n=200):
    return 2.0 * math.pi * np.geomspace(f1, f2, n)


# ---------------------------------------------------------------------------
# the fit
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("zeta, f1, f2, n, tol", [(0.02, 2.0, 100.0, 3, 0.02), (0.02, 2.0, 100.0, 2, 0.12),
                                                   (0.05, 1.0, 50.0, 3, 0.03), (0.01, 5.0, 500.0, 3, 0.04)])
def test_fit_holds_the_ratio_over_the_band(zeta, f1, f2, n, tol):
    """The fitted mechanisms' ratio stays within ``tol`` of the target over the band (the fit's own
    minimax error, rounded up: 1.9 % for 3 mechanisms over 2-100 Hz, 11.8 % for 2); strengths positive."""
    tau, delta = band_mechanisms(zeta, f1, f2, n)
    r = damping_ratio(_band(f1, f2, 1000), tau, delta) / zeta - 1.0
    assert np.abs(r).max() < tol
    assert np.all(delta > 0) and tau.size == n


def test_layer_transform_keeps_the_band_modulus():
    """``E`` is the storage modulus at sqrt(f1 f2) (1e-12); relaxed < E < instantaneous; proportional shapes."""
    lay = band_damped_layer(BASE, ZETA, F1, F2)
    tau = np.array([t for _, t in lay.prony])
    g = np.array([gj for gj, _ in lay.prony])
    delta = g / lay.g_inf
    m_ref = complex_modulus(np.array(2 * math.pi * math.sqrt(F1 * F2)), tau, delta)
    assert lay.E_long * float(m_ref.real) == pytest.approx(BASE.E, rel=1e-12)
    assert lay.E_long < BASE.E < lay.E
    # instantaneous / reference: 9.1 % for 2 % over 2-100 Hz (module docstring)
    assert lay.E / BASE.E == pytest.approx(1.091, abs=0.002)
    # another ratio on the same shape: strengths proportional, s = 1 at the shape's own ratio
    t0, d0 = band_mechanisms(ZETA, F1, F2)
    np.testing.assert_allclose(scaled_mechanisms(ZETA, F1, F2, t0, d0), d0, rtol=1e-12)
    d5 = scaled_mechanisms(0.005, F1, F2, t0, d0)
    np.testing.assert_allclose(d5 / d0, d5[0] / d0[0], rtol=1e-13)
    assert np.abs(damping_ratio(_band(), t0, d5) / 0.005 - 1).max() < 0.10
    with pytest.raises(ValueError, match="already viscoelastic"):
        band_damped_layer(lay, ZETA, F1, F2)
    with pytest.raises(ValueError, match="zeta"):
        band_mechanisms(0.3, F1, F2)
    with pytest.raises(ValueError, match="band"):
        band_mechanisms(ZETA, 5.0, 2.0)
    assert band_damped_layer(BASE, 0.0, F1, F2) is BASE


# ---------------------------------------------------------------------------
# free decay of single modes of a column
# ---------------------------------------------------------------------------
N_COL = 100


def _column_setup(history_dtype):
    lay = band_damped_layer(BASE, ZETA, F1, F2)
    lam, mu = lame_parameters(BASE.E, BASE.nu)
    c = math.sqrt(float(lam + 2 * mu) / BASE.rho)
    H = c / (4.0 * F1)  # first mode near f1
    h = H / N_COL
    mesh = LayeredMesh(np.array([0.0, h]), np.array([0.0, h]), np.linspace(-H, 0.0, N_COL + 1),
                       np.zeros(N_COL, np.int64), ("soil",))
    # the chain (planes 1..N; plane 0 fixed) with unit modulus: K1 phi = w2 M phi
    area = h * h
    m = np.full(N_COL, BASE.rho * area * h)
    m[-1] *= 0.5
    K1 = np.zeros((N_COL, N_COL))
    for e in range(N_COL):
        K1[e, e] += area / h
        if e > 0:
            K1[e - 1, e - 1] += area / h
            K1[e - 1, e] -= area / h
            K1[e, e - 1] -= area / h
    w2, phi = sla.eigh(K1, np.diag(m))
    return lay, mesh, m, w2, phi


def _exact_mode(lay, w2k):
    """Damping ratio and |s| [rad/s] of a chain mode: ODE y'' = -l (g_inf y + sum g_j q_j), q_j' = y' - q_j/tau_j."""
    lam, mu = lame_parameters(lay.E, lay.nu)
    l = w2k * float(lam + 2 * mu)
    g = np.array([gj for gj, _ in lay.prony])
    tau = np.array([t for _, t in lay.prony])
    n = g.size
    A = np.zeros((2 + n, 2 + n))
    A[0, 1] = 1.0
    A[1, 0] = -l * lay.g_inf
    A[1, 2:] = -l * g
    A[2:, 1] = 1.0
    A[2:, 2:] = -np.diag(1.0 / tau)
    ev = np.linalg.eigvals(A)
    s = ev[np.argmax(ev.imag)]
    return -s.real / abs(s), abs(s)


def _measured_ratio(t, y, tau, guess):
    """Fit y = e^(-sigma t)(a cos + b sin)(w_d t) + sum_j c_j e^(-t/tau_j) (variable projection); ratio sigma/|s|."""
    def res(p):
        sg, wd = p
        B = np.array([np.exp(-sg * t) * np.cos(wd * t), np.exp(-sg * t) * np.sin(wd * t)]
                     + [np.exp(-t / tj) for tj in tau]).T
        return B @ np.linalg.lstsq(B, y, rcond=None)[0] - y

    sg, wd = least_squares(res, guess, x_scale=np.abs(guess)).x
    return sg / math.hypot(sg, wd), sg


@pytest.mark.parametrize("history_dtype", ["float32", "float64"])
def test_free_decay_of_single_modes_across_the_band(history_dtype):
    """Modes 1, 2, 4, 8, 16, 25 of a 100-element column (1.95-98 Hz) started in their exact shape decay at the
    target ratio: within 5 % of 2 % (the fit's 1.9 % plus the O(zeta^2) of 'ratio = Im/(2 Re)'; the brief allows
    15 %), within 0.5 % of the exact modal ODE (observed <= 0.25 %, at w dt = 0.49 for mode 25: central
    differences are second order), and the solver's viscoelastic dissipation is the energy the decay removed,
    ``E0 (1 - exp(-2 sigma t))``, within 0.02 E0 (the mechanical energy falls unevenly within each cycle)."""
    lay, mesh, m, w2, phi = _column_setup(history_dtype)
    tau = np.array([t for _, t in lay.prony])
    for k in (0, 1, 3, 7, 15, 24):
        z_ex, w_ex = _exact_mode(lay, w2[k])
        s = ExplicitSolver(mesh, [lay], boundary="fixed", threads=1, history_dtype=history_dtype)
        shape = np.concatenate([[0.0], phi[:, k]])
        shape /= np.abs(shape).max()
        u0 = np.zeros_like(s.u)
        u0[2] = 1e-4 * shape[:, None, None]
        s.set_initial_state(u0)
        n = int(8 * 2 * math.pi / w_ex / s.dt)
        mphi = m * shape[1:]
        y = np.empty(n)
        for it in range(n):
            s.step(1)
            y[it] = mphi @ s.u[2, 1:, 0, 0] / (mphi @ shape[1:])
        t = s.dt * np.arange(1, n + 1)
        z_m, sigma = _measured_ratio(t, y, tau, np.array([z_ex * w_ex, w_ex * math.sqrt(1 - z_ex ** 2)]))
        f = w_ex / (2 * math.pi)
        assert abs(z_m / ZETA - 1) < 0.05, (f, z_m)
        assert abs(z_m / z_ex - 1) < 0.005, (f, z_m, z_ex)
        e = s.energies()
        assert e["damping_viscoelastic"] == pytest.approx(e["initial"] * (1 - math.exp(-2 * sigma * t[-1])),
                                                          abs=0.02 * e["initial"]), f
        assert abs(e["balance_error_rel"]) < 1e-12


# ---------------------------------------------------------------------------
# time step, cost-free structure, determinism, restart, memory
# ---------------------------------------------------------------------------
def _table1_band(n_layers=4):
    return tuple(band_damped_layer(ly, ZETA, F1, F2) for ly in table1_layers()[:n_layers])


def test_stable_step_is_the_undamped_one_of_the_instantaneous_modulus():
    """Band damping enters the stable step only through the instantaneous modulus: the step equals the
    undamped one of the elastic layers with ``E`` = the instantaneous modulus (1e-12), i.e. 1/sqrt(1.091) =
    0.957 of the undamped Table 1 step; Rayleigh damping of the same ratio cuts it > 3x on the same mesh.
    And it is stable there: 20 000 steps at safety 1 from a random field stay bounded."""
    mesh = layered_mesh(2.0, 1.0, (0.15, 0.34, 0.2, 0.6), h_fine=0.05, h_max=0.2, growth=1.3, h_surface=0.04)
    band = _table1_band()
    undamped = stable_time_step(mesh, table1_layers()[:4])
    elastic_u = stable_time_step(mesh, [Layer(ly.name, ly.thickness, E=ly.E, E_static=ly.E_static, nu=ly.nu,
                                              rho=ly.rho) for ly in band])
    dt_band = stable_time_step(mesh, band)
    assert dt_band == pytest.approx(elastic_u, rel=1e-12)
    assert dt_band / undamped == pytest.approx(1 / math.sqrt(1.091), abs=0.002)
    rayleigh = stable_time_step(mesh, [ly.with_damping_ratio(ZETA, F1, F2) for ly in table1_layers()[:4]])
    assert dt_band > 3.0 * rayleigh
    s = ExplicitSolver(mesh, band, boundary="fixed", safety=1.0, track_energy=False, history_dtype="float32")
    s.u[...] = np.random.default_rng(3).standard_normal(s.u.shape) * 1e-6 * s._boundary_field(0)
    s.set_initial_state(s.u.copy())
    e0 = s.energies()["strain"]
    s.step(20000)
    s.check_health()
    e = s.energies()
    assert e["kinetic"] + e["strain"] < e0  # damped: the energy only fell


def test_global_step_estimate_uses_the_instantaneous_modulus():
    """dt_estimate="global" (Lanczos on the solver's operator) sees the instantaneous stiffness of band-damped
    layers: the same critical step as the elastic model with the instantaneous moduli (1e-9: the two operators
    differ by rounding only), and longer than the element bound."""
    mesh = layered_mesh(1.0, 0.6, (0.15, 0.34, 0.3), h_fine=0.05, h_max=0.15, growth=1.3)
    band = _table1_band(3)
    elastic_u = [Layer(ly.name, ly.thickness, E=ly.E, E_static=ly.E_static, nu=ly.nu, rho=ly.rho) for ly in band]
    s_b = ExplicitSolver(mesh, band, threads=1, track_energy=False, dt_estimate="global")
    s_e = ExplicitSolver(mesh, elastic_u, threads=1, track_energy=False, dt_estimate="global")
    assert s_b.critical_dt == pytest.approx(s_e.critical_dt, rel=1e-9)
    assert s_b.critical_dt > float(s_b._slab_dt.min())


def _loaded_run(s, n0, n1):
    nnz, nny, nnx = s.mesh.node_shape
    for n in range(n0, n1, 10):
        s.f_surface[...] = 0.0
        s.f_surface[nny // 2, min(nnx - 1, 1 + n // 20)] = -2e4
        s.step(10)


@pytest.mark.parametrize("history_dtype", ["float32", "float64"])
def test_restart_carries_the_histories_bit_identically(history_dtype):
    """get_state/set_state mid-run: the continued run is bit-identical (u, v, histories, energies)."""
    mesh = layered_mesh(2.0, 1.0, (0.15, 0.34, 0.6), h_fine=0.1, h_max=0.3, growth=1.3)
    layers = _table1_band(3)
    s = ExplicitSolver(mesh, layers, boundary="absorbing", threads=1, history_dtype=history_dtype)
    assert s.viscoelastic.fused and s.viscoelastic.Q.dtype == np.dtype(history_dtype)
    _loaded_run(s, 0, 200)
    chk = s.get_state()
    _loaded_run(s, 200, 400)
    s2 = ExplicitSolver(mesh, layers, boundary="absorbing", threads=1, history_dtype=history_dtype)
    s2.set_state(chk)
    _loaded_run(s2, 200, 400)
    assert np.array_equal(s2.u, s.u) and np.array_equal(s2.v, s.v)
    assert np.array_equal(s2.viscoelastic.Q, s.viscoelastic.Q)
    assert s2.energies() == s.energies()
    assert s.energies()["damping_viscoelastic"] > 0


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 numba threads")
def test_band_damping_is_thread_independent(monkeypatch):
    """1 vs 2 threads: bit-identical (histories advance per node, in the rows the owning block updates)."""
    monkeypatch.setattr(ex, "MIN_PARALLEL_ELEMENTS", 0)
    mesh = layered_mesh(2.0, 1.0, (0.15, 0.34, 0.6), h_fine=0.1, h_max=0.3, growth=1.3)
    layers = _table1_band(3)
    out = []
    for th in (2, 1):
        s = ExplicitSolver(mesh, layers, boundary="absorbing", threads=th, history_dtype="float32")
        assert s._kblock.size - 1 == th
        _loaded_run(s, 0, 300)
        out.append((s.u.copy(), s.v.copy(), s.viscoelastic.Q.copy(), s.energies()))
    assert np.array_equal(out[0][0], out[1][0]) and np.array_equal(out[0][1], out[1][1])
    assert np.array_equal(out[0][2], out[1][2]) and out[0][3] == out[1][3]


def test_fused_in_step_histories_equal_the_separate_pass(monkeypatch):
    """The in-step history update (fused form) and the separate force pass (forced by refusing the fused
    form) are the same model: double-precision histories agree to 1e-11 of the largest displacement."""
    from pavement.viscoelastic import MaxwellBranches

    mesh = layered_mesh(2.0, 1.0, (0.15, 0.34, 0.6), h_fine=0.1, h_max=0.3, growth=1.3)
    layers = _table1_band(3)

    def run():
        s = ExplicitSolver(mesh, layers, boundary="absorbing", threads=1)
        _loaded_run(s, 0, 300)
        return s

    fused = run()
    monkeypatch.setattr(MaxwellBranches, "fused_coefficients", lambda self, beta: None)
    separate = run()
    assert fused.viscoelastic.fused and not separate.viscoelastic.fused
    scale = np.abs(separate.u).max()
    assert np.abs(fused.u - separate.u).max() < 1e-11 * scale
    ef, es = fused.energies(), separate.energies()
    assert ef["damping_viscoelastic"] == pytest.approx(es["damping_viscoelastic"], rel=1e-6)


def test_memory_of_band_damping():
    """memory_bytes matches the estimate (2 %); Model 3 with 3 single-precision mechanisms stays under the
    issue's 200 bytes per element (solver arrays, estimate; measured by benchmarks/bench_model3.py)."""
    mesh = layered_mesh(4.0, 2.0, (0.15, 0.34, 0.2, 2.0), h_fine=0.05, h_max=0.2, growth=1.2, fine_y=[(-0.3, 0.3)])
    layers = _table1_band()
    for dtype in ("float32", "float64"):
        s = ExplicitSolver(mesh, layers, boundary="absorbing", history_dtype=dtype)
        est = ExplicitSolver.estimate_memory(mesh, layers=layers, history_dtype=dtype)
        assert abs(s.memory_bytes() - est) <= 0.02 * est, dtype
    from pavement.mesh import preset_mesh

    m3 = preset_mesh("model3")
    layers3 = tuple(band_damped_layer(ly, ZETA, F1, F2) for ly in table1_layers()[:4])
    assert ExplicitSolver.estimate_memory(m3, threads=2, layers=layers3, history_dtype="float32") / m3.n_elements < 200
