"""Tests of the explicit central-difference solver (pavement.explicit).

Each physics test states its reference and tolerance. Meshes are small so the
default run stays fast; longer validations are marked ``slow``.
"""

from __future__ import annotations

import numba
import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spl

import pavement.explicit as ex
from pavement.element import brick_stiffness
from pavement.explicit import ExplicitSolver, InstabilityError, stable_time_step
from pavement.materials import Layer, lame_parameters, table1_layers
from pavement.mesh import LayeredMesh, layered_mesh

E0, NU0, RHO0 = 100e6, 0.3, 2000.0
LAM0, MU0 = (float(a) for a in lame_parameters(E0, NU0))
CP0 = float(np.sqrt((LAM0 + 2 * MU0) / RHO0))


def _layer(name="soil", E=E0, nu=NU0, rho=RHO0, alpha=0.0, beta=0.0):
    return Layer(name, 1.0, E=E, E_static=E, nu=nu, rho=rho, alpha=alpha, beta=beta)


def _column(nz, H=1.0, w=0.1, slab_layer=None, names=("soil",)):
    sl = np.zeros(nz, dtype=np.int64) if slab_layer is None else np.asarray(slab_layer, dtype=np.int64)
    return LayeredMesh(x=np.array([0.0, w]), y=np.array([0.0, w]), z=np.linspace(-H, 0.0, nz + 1), slab_layer=sl, layer_names=names)


def _box(nx=6, ny=5, nz=5, L=1.2, W=1.0, D=1.0, n_layers=2, graded=True):
    rng = np.random.default_rng(7)

    def axis(n, a, b):
        s = np.linspace(0, 1, n + 1)
        if graded:
            s = s + 0.25 * np.sin(np.pi * s) * rng.uniform(-0.5, 0.5)
        return a + (b - a) * s

    z = axis(nz, -D, 0.0)
    sl = np.minimum(np.arange(nz)[::-1] * n_layers // nz, n_layers - 1).astype(np.int64)
    return LayeredMesh(x=axis(nx, 0.0, L), y=axis(ny, -W / 2, W / 2), z=z, slab_layer=sl,
                       layer_names=tuple(f"L{i}" for i in range(n_layers)))


def _assemble(mesh, s):
    """Global K from brick_stiffness (component-major dofs ``c * n_nodes + node``)."""
    nz, ny, nx = mesh.shape
    nnz, nny, nnx = mesh.node_shape
    nn = mesh.n_nodes
    rows, cols, vals = [], [], []
    for k in range(nz):
        for j in range(ny):
            for i in range(nx):
                Ke = brick_stiffness(mesh.dx[i], mesh.dy[j], mesh.dz[k], s._lam[k], s._mu[k], s.formulation)
                nodes = [((k + (n >> 2)) * nny + j + ((n >> 1) & 1)) * nnx + i + (n & 1) for n in range(8)]
                g = np.array([c * nn + node for node in nodes for c in range(3)])
                rows.append(np.repeat(g, 24))
                cols.append(np.tile(g, 24))
                vals.append(Ke.ravel())
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(3 * nn, 3 * nn))


def _free_mask(s):
    """1 on free dofs, 0 on fixed ones (``boundary="fixed"``), shape of ``u``."""
    return s._boundary_field(0)


def _mass(s):
    return s._mz[:, None, None] * s._mxy.reshape(s.mesh.node_shape[1:])[None]


# ---------------------------------------------------------------------------
# waves and frequencies
# ---------------------------------------------------------------------------
def _axial_frequency(nz, H=1.0, periods=6):
    """First axial frequency of a fixed-free column with roller sides (cube elements), from zero crossings."""
    mesh = _column(nz, H=H, w=H / nz)
    s = ExplicitSolver(mesh, [_layer()], threads=1, track_energy=False)
    s.u[2] = (1e-4 * np.sin(0.5 * np.pi * (mesh.z + H) / H))[:, None, None]
    n = int(periods * 4 * H / CP0 / s.dt)
    ut = np.empty(n)
    for it in range(n):
        s.step(1)
        ut[it] = s.u[2, -1, 0, 0]
    t = s.dt * np.arange(1, n + 1)
    i = np.nonzero(np.sign(ut[1:]) != np.sign(ut[:-1]))[0]
    tz = t[i] - ut[i] * (t[i + 1] - t[i]) / (ut[i + 1] - ut[i])
    return (len(tz) - 1) / (2.0 * (tz[-1] - tz[0]))


def test_axial_frequency_and_convergence():
    """Fixed-free column with roller sides = 1-D constrained modulus: f1 = c_p/(4H), c_p = sqrt((lam+2mu)/rho).

    Measured error -0.09 % at 8 elements and order 2.00 under refinement; asserted: |error| <= 1 % from
    8 elements on and polyfit order within 0.1 of 2 (linear elements + central difference at fixed CFL:
    the exact discrete error is (1 - CFL^2)(kh)^2/24, also asserted to 3 %)."""
    f1 = CP0 / 4.0
    nzs = [8, 16, 32, 64]
    errs = np.array([_axial_frequency(n) / f1 - 1.0 for n in nzs])
    assert np.all(np.abs(errs) < 0.01), errs
    rate = np.polyfit(np.log(1.0 / np.array(nzs)), np.log(np.abs(errs)), 1)[0]
    assert abs(rate - 2.0) < 0.1, rate
    s = ExplicitSolver(_column(8, w=1 / 8), [_layer()], threads=1, track_energy=False)
    cfl = CP0 * s.dt / (1 / 8)
    pred = -(1 - cfl**2) * (np.pi / 16) ** 2 / 24
    assert abs(errs[0] / pred - 1) < 0.03, (errs[0], pred)


def test_pulse_front_speed():
    """A step load on top of a long roller column: the front (half the final velocity jump) arrives at
    depth d at d/c_p. Reference: 1-D wave speed sqrt((lam + 2 mu)/rho); tolerance 2 % (front spreading of
    linear elements at 100 elements over the distance); measured +0.7 %."""
    H, nz = 2.0, 200
    mesh = _column(nz, H=H, w=H / nz)
    s = ExplicitSolver(mesh, [_layer()], threads=1, track_energy=False)
    s.f_surface[...] = -1e3 * (H / nz) ** 2 / 4
    kk = nz // 2  # node at depth 1 m
    n = int(1.5 / CP0 / s.dt)
    vz = np.empty(n)
    for it in range(n):
        s.step(1)
        vz[it] = s.v[2, kk, 0, 0]
    v_inf = 1e3 / (RHO0 * CP0)  # particle velocity behind a front: sigma/(rho c)
    it = np.nonzero(vz < -0.5 * v_inf)[0][0]
    t_arr = (it + 0.5) * s.dt
    assert abs(t_arr * CP0 / 1.0 - 1.0) < 0.02, t_arr * CP0


# ---------------------------------------------------------------------------
# energy and stability
# ---------------------------------------------------------------------------
def test_undamped_energy_conservation():
    """Free vibration from a smooth initial displacement, fixed boundaries, two layers, no damping, 1e4 steps.
    Reference: energy conservation. Central difference conserves 1/2 v_{n+1/2} M v_{n+1/2} + 1/2 u_{n+1} K u_n
    exactly, so the reported total (its pairing) may drift <= 0.1 % (brief) - measured 1e-15. The naive
    t_n energy 1/2 v_n M v_n + 1/2 u_n K u_n differs from it by O((w dt)^2) per mode (a few % here: the coarse
    mesh resolves the initial shape poorly, so high modes carry energy) and only oscillates: asserted within
    +-1 % of its own mean, the means of the first and last 20 samples within 0.3 %."""
    mesh = _box()
    layers = [_layer("L0", E=3e8), _layer("L1")]
    s = ExplicitSolver(mesh, layers, threads=1)
    Z, Y, X = np.meshgrid(mesh.z, mesh.y, mesh.x, indexing="ij")
    s.u[2] = 1e-4 * np.sin(np.pi * X / 1.2) * np.cos(np.pi * Y / 1.0) * np.sin(0.5 * np.pi * (Z + 1.0))
    s.u *= _free_mask(s)
    s.set_initial_state(s.u.copy())
    e0 = s.energies()["total"]
    naive = []
    m = _mass(s)
    for _ in range(100):
        s.step(99)
        # naive energy at t_n, with v_n = (v_{n-1/2} + v_{n+1/2}) / 2 from one extra step
        u_n = s.u.copy()
        v_old = s.v.copy()
        s.step(1)
        vn = 0.5 * (v_old + s.v)
        naive.append(0.5 * np.sum(m * vn**2) + 0.5 * np.vdot(u_n, s.internal_forces(u_n)))
    e1 = s.energies()
    assert s.n_steps == 10_000
    assert abs(e1["total"] / e0 - 1.0) < 1e-3, e1["total"] / e0
    assert abs(e1["balance_error_rel"]) < 1e-9
    naive = np.array(naive) / e0
    assert np.all(np.abs(naive - 1.0) < 0.1)
    assert np.abs(naive / naive.mean() - 1).max() < 0.01
    assert abs(naive[-20:].mean() / naive[:20].mean() - 1) < 3e-3, (naive[:20].mean(), naive[-20:].mean())


def _omega_max(s):
    """omega_max of M^-1 K on the free dofs: exact (eigsh of the assembled brick_stiffness) and by power
    iteration with the solver's own kernel."""
    free = _free_mask(s)
    m = _mass(s)
    Kg = _assemble(s.mesh, s)
    fr = free.ravel() > 0
    minv = 1.0 / np.sqrt(np.broadcast_to(m[None], s.u.shape).ravel()[fr])
    A = sp.diags(minv) @ Kg[fr][:, fr] @ sp.diags(minv)
    w_exact = float(np.sqrt(spl.eigsh(A, k=1, which="LA", return_eigenvectors=False)[0]))
    x = np.random.default_rng(0).standard_normal(s.u.shape) * free
    lam = 0.0
    for _ in range(3000):
        y = s.internal_forces(x / np.sqrt(m)) / np.sqrt(m) * free
        lam = float(np.vdot(x, y) / np.vdot(x, x))
        x = y / np.linalg.norm(y)
    return w_exact, float(np.sqrt(lam))


def _growth(s, dt, n=400):
    s._set_dt_unchecked(dt)
    rng = np.random.default_rng(1)
    s.set_initial_state(rng.standard_normal(s.u.shape) * 1e-6 * _free_mask(s))
    u0 = np.abs(s.u).max()
    s.step(n)
    return np.abs(s.u).max() / u0


@pytest.mark.parametrize("beta", [0.0, 2e-5])
def test_stable_time_step_bound(beta):
    """Reference: the exact omega_max of M^-1 K of a tiny layered mesh (eigsh; power iteration with the
    kernel agrees to 1e-6). stable_dt <= critical_dt <= the scheme's limit (2/w)(sqrt(1+xi^2) - xi),
    xi = beta w/2 (= 2/w undamped); a step 1 % above the limit diverges (x1e6 in 400 steps) and 1 % below
    it stays bounded (x10); the default step (safety 0.9) stays bounded."""
    mesh = _box(3, 3, 3, L=0.3, W=0.3, D=0.3)
    layers = [_layer("L0", E=3e8, beta=beta), _layer("L1", beta=beta)]
    s = ExplicitSolver(mesh, layers, threads=1, track_energy=False)
    w, w_pow = _omega_max(s)
    assert abs(w_pow / w - 1) < 1e-6
    xi = 0.5 * beta * w
    limit = 2.0 / w * (np.sqrt(1 + xi * xi) - xi)
    assert s.stable_dt <= s.critical_dt <= limit * (1 + 1e-9)
    assert s.critical_dt > 0.5 * limit  # the element bound is not uselessly conservative
    assert _growth(s, 1.01 * limit) > 1e6
    assert _growth(s, 0.99 * limit) < 10.0
    assert _growth(s, s.stable_dt) < 10.0
    assert stable_time_step(mesh, layers) == pytest.approx(s.stable_dt, rel=1e-14)


def test_global_time_step_estimate():
    """dt_estimate="global" (Lanczos on the solver's own operator): its critical step lies between the element
    bound and the exact limit 2/omega_max (eigsh of the assembled brick_stiffness), within the 1 % margin."""
    mesh = _box(5, 4, 4, L=0.5, W=0.4, D=0.4)
    layers = [_layer("L0", E=3e8), _layer("L1")]
    s_el = ExplicitSolver(mesh, layers, threads=1, track_energy=False)
    s_gl = ExplicitSolver(mesh, layers, threads=1, track_energy=False, dt_estimate="global")
    w, _ = _omega_max(s_el)
    assert s_el.critical_dt < s_gl.critical_dt <= 2.0 / w
    assert s_gl.critical_dt > 0.985 * 2.0 / w
    assert _growth(s_gl, s_gl.stable_dt) < 10.0


def test_dt_above_stable_refused():
    """A user dt above stable_dt raises ValueError quoting the stable value."""
    mesh = _column(4)
    s = ExplicitSolver(mesh, [_layer()])
    with pytest.raises(ValueError, match=f"{s.stable_dt:.6g}"):
        ExplicitSolver(mesh, [_layer()], dt=1.01 * s.stable_dt)
    with pytest.raises(ValueError, match="stable time step"):
        s.dt = 2 * s.stable_dt
    s.dt = 0.5 * s.stable_dt
    assert s.dt == 0.5 * s.stable_dt


def test_instability_error_reports_node():
    """Beyond the limit the run blows up; check_health raises InstabilityError with step, time, node, layer."""
    mesh = _box(3, 3, 3, L=0.3, W=0.3, D=0.3)
    s = ExplicitSolver(mesh, [_layer("L0", E=3e8), _layer("L1")], threads=1)
    s.check_health()
    s._set_dt_unchecked(1.5 * s.critical_dt)
    s.u[2, -1, 1, 1] = 1e-6
    s.step(2000)
    with pytest.raises(InstabilityError) as exc:
        s.check_health()
    err = exc.value
    assert err.step == 2000 and err.time > 0 and err.stable_dt == s.stable_dt
    assert err.layer in ("L0", "L1") and len(err.node) == 3
    assert isinstance(err, RuntimeError)


# ---------------------------------------------------------------------------
# static limits
# ---------------------------------------------------------------------------
def _settle(s, q, ramp_steps, total_steps):
    area = s.mesh.dx[0] * s.mesh.dy[0]
    for n in range(0, total_steps, 100):
        frac = min(1.0, (n + 50) / ramp_steps)
        s.f_surface[...] = -q * frac * area / 4
        s.step(100)


def test_oedometric_column_static_limit():
    """Slowly applied pressure q on a roller column (fixed bottom), heavily mass-damped: u_top -> -q H/(lam+2mu),
    exact for linear bricks (linear field); asserted to 1e-6 relative, and u(z) linear to 1e-6."""
    H, nz, q = 1.0, 10, 1e5
    w1 = 0.5 * np.pi * CP0 / H
    s = ExplicitSolver(_column(nz, H=H), [_layer(alpha=2 * w1)], threads=1)
    _settle(s, q, 500, 6000)
    u_ref = -q * H / (LAM0 + 2 * MU0)
    assert np.abs(s.surface_uz() / u_ref - 1).max() < 1e-6
    prof = s.u[2, :, 0, 0]
    assert np.abs(prof - u_ref * (s.mesh.z + H) / H).max() < 1e-6 * abs(u_ref)


def test_layered_column_static_limit():
    """Three layers in series (roller column): u_top -> -q sum(h_i/(lam_i + 2 mu_i)) (exact for linear bricks);
    asserted to 1e-6 relative."""
    q = 1e5
    nz = 12
    sl = np.array([2] * 6 + [1] * 3 + [0] * 3)  # bottom to top slabs: subgrade-like, base, asphalt
    mesh = _column(nz, H=1.2, slab_layer=sl, names=("a", "b", "c"))
    mods = [(3e9, 0.35, 2400.0), (5e8, 0.25, 2200.0), (8e7, 0.4, 1900.0)]
    cps = [np.sqrt(E * (1 - nu) / ((1 + nu) * (1 - 2 * nu)) / rho) for E, nu, rho in mods]
    w1 = 0.5 * np.pi * min(cps) / 1.2
    layers = [_layer(n, E=E, nu=nu, rho=rho, alpha=2 * w1) for n, (E, nu, rho) in zip("abc", mods, strict=True)]
    s = ExplicitSolver(mesh, layers, threads=1)
    _settle(s, q, 2000, 20000)
    ref = -q * sum(h * (1 + nu) * (1 - 2 * nu) / (E * (1 - nu)) for h, (E, nu, _) in zip((0.3, 0.3, 0.6), mods, strict=True))
    assert abs(s.surface_uz()[0, 0] / ref - 1) < 1e-6


# ---------------------------------------------------------------------------
# boundaries
# ---------------------------------------------------------------------------
def _pulse_run(boundary, springs=True, t_end=0.12, T0=0.02):
    L, D, h = 4.0, 2.0, 0.2
    n, m = int(L / h), int(D / h)
    mesh = LayeredMesh(x=np.linspace(-L / 2, L / 2, n + 1), y=np.linspace(-L / 2, L / 2, n + 1), z=np.linspace(-D, 0, m + 1),
                       slab_layer=np.zeros(m, dtype=np.int64))
    s = ExplicitSolver(mesh, [_layer()], boundary=boundary, springs=springs, threads=1)
    ic = n // 2
    while s.time < t_end:
        s.f_surface[ic, ic] = -1e4 * np.sin(np.pi * s.time / T0) ** 2 if s.time < T0 else 0.0
        s.step(1)
    return s.energies()


def test_absorbing_boundary_reduces_reflections():
    """Short surface pulse (0.02 s) at the centre of a 4 x 4 x 2 m box, 0.12 s later (P, S and Rayleigh
    waves have reached every boundary): the energy left in the domain (kinetic + strain) with Lysmer dashpots
    is <= 10 % of that with fixed boundaries (brief: >= 90 % reduction; measured 99 %). Reference: energy
    conservation with fixed boundaries (remaining = input work)."""
    e_fix = _pulse_run("fixed")
    e_abs = _pulse_run("absorbing")
    rem_fix = e_fix["kinetic"] + e_fix["strain"]
    rem_abs = e_abs["kinetic"] + e_abs["strain"]
    assert rem_fix == pytest.approx(e_fix["external_work"], rel=1e-9)
    assert rem_abs / rem_fix < 0.1, rem_abs / rem_fix
    assert e_abs["absorbed"] > 0.9 * e_abs["external_work"]


def _moving_load(s, speed, F, t):
    """Vertical point load moving along x at mid-width, spread bilinearly onto the surface nodes."""
    x = s.mesh.x[0] + 0.2 + speed * t
    s.f_surface[...] = 0.0
    i = int(np.clip(np.searchsorted(s.mesh.x, x) - 1, 0, s.mesh.x.size - 2))
    j = s.mesh.y.size // 2
    a = (x - s.mesh.x[i]) / (s.mesh.x[i + 1] - s.mesh.x[i])
    if 0.0 <= a <= 1.0:
        s.f_surface[j, i] = -F * (1 - a)
        s.f_surface[j, i + 1] = -F * a


@pytest.mark.parametrize("beta", [0.0, 1e-4])
def test_energy_balance_damping_absorbing_moving_load(beta):
    """Rayleigh damping (alpha, beta), absorbing boundary with springs and a moving, varying surface load.
    Reference: energy balance KE + SE + D + A = W_ext. Brief: error < 1 % of the largest energy; the scheme's
    bookkeeping is exact, measured 2e-15 (with beta = 0 this also checks that K is conservative)."""
    mesh = _box(10, 6, 5, L=2.0, W=1.0, D=1.0)
    layers = [_layer("L0", E=3e8, alpha=5.0, beta=beta), _layer("L1", alpha=5.0, beta=beta)]
    s = ExplicitSolver(mesh, layers, boundary="absorbing", threads=1)
    for _ in range(3000):
        _moving_load(s, 20.0, 1e4 * (1 + 0.3 * np.sin(200 * s.time)), s.time)
        s.step(1)
    e = s.energies()
    assert e["damping_alpha"] > 0 and e["absorbed"] > 0 and e["external_work"] > 0
    if beta > 0:
        assert e["damping_beta"] > 0
    assert abs(e["balance_error_rel"]) < 0.01, e


def _static_fixed(mesh, s_fix, f):
    """Static displacement (3, nnz, nny, nnx) of the fixed-boundary solver's free dofs under nodal forces ``f``."""
    Kg = _assemble(mesh, s_fix)
    fr = _free_mask(s_fix).ravel() > 0
    u0 = np.zeros(f.size)
    u0[fr] = spl.spsolve(Kg[fr][:, fr].tocsc(), f.ravel()[fr])
    return u0.reshape(f.shape)


def test_preloaded_absorbing_model_stays_static():
    """Static solution of a loaded two-layer box (bottom fixed, sides on rollers; sparse direct solve of the
    assembled brick_stiffness), handed to the explicit solver with absorbing boundaries under the same held
    load: the static reactions are applied as constant forces, so over 2000 steps the state stays within
    1e-6 (relative to max |u0|) of the static one (measured 2e-15: the static solve's residual)."""
    mesh = _box(6, 6, 4, L=1.2, W=1.2, D=0.8)
    layers = [_layer("L0", E=3e8), _layer("L1")]
    s_fix = ExplicitSolver(mesh, layers, boundary="fixed", threads=1, track_energy=False)
    nnz, nny, nnx = mesh.node_shape
    fs = np.zeros((nny, nnx))
    fs[2:5, 2:5] = -500.0
    f = np.zeros((3, nnz, nny, nnx))
    f[2, -1] = fs
    u0 = _static_fixed(mesh, s_fix, f)
    s = ExplicitSolver(mesh, layers, boundary="absorbing", threads=1)
    s.f_surface = fs
    s.set_initial_state(u0)
    s.step(2000)
    dev = np.abs(s.u - u0).max() / np.abs(u0).max()
    assert dev < 1e-6, dev
    e = s.energies()
    assert abs(e["balance_error_rel"]) < 1e-6


def test_tangential_surface_forces_match_assembled_recurrence():
    """Surface nodal forces with x, y and z components (tyre shear): 30 steps of the solver equal the
    central-difference recurrence ``v += dt M^-1 (f - K u)``, ``u += dt v`` on the free dofs of the assembled
    brick_stiffness (fixed boundary, no damping) to round-off (rtol 1e-10: only the summation order
    differs). The load covers interior nodes, y-face rows (u_x free there) and x-face nodes (u_y free), so
    each of the kernel's three update paths carries a tangential force."""
    mesh = _box(6, 5, 4)
    layers = [_layer("L0", E=3e8), _layer("L1")]
    s = ExplicitSolver(mesh, layers, boundary="fixed", threads=1, track_energy=False)
    nnz, nny, nnx = mesh.node_shape
    rng = np.random.default_rng(3)
    fxy = rng.uniform(-300.0, 300.0, (2, nny, nnx))
    fz = rng.uniform(-800.0, 0.0, (nny, nnx))
    s.f_surface_xy = fxy
    s.f_surface = fz
    assert np.array_equal(s.f_surface_xy, fxy) and np.array_equal(s.f_surface, fz)
    f = np.zeros((3, nnz, nny, nnx))
    f[:2, -1] = fxy
    f[2, -1] = fz
    free = _free_mask(s)
    m = np.broadcast_to(_mass(s)[None], s.u.shape)
    Kg = _assemble(mesh, s)
    u = np.zeros(f.size)
    v = np.zeros(f.size)
    fr, mr, fv = free.ravel(), m.ravel(), f.ravel()
    for _ in range(30):
        v = fr * (v + s.dt * (fv - Kg @ u) / mr)
        u = u + s.dt * v
    s.step(30)
    scale = np.abs(u).max()
    assert np.abs(s.u.ravel() - u).max() < 1e-10 * scale
    assert np.abs(s.u[0, -1]).max() > 0.05 * scale  # the x forces did move the surface


def test_preloaded_absorbing_model_with_shear_stays_static():
    """As the vertical case above with a tangential (x and y) surface load added: the static reactions
    include the tangential load, so the held state stays within 1e-6 of the static one over 1000 steps and
    the energy balance (the tangential load's work counted) closes to 1e-6."""
    mesh = _box(6, 6, 4, L=1.2, W=1.2, D=0.8)
    layers = [_layer("L0", E=3e8), _layer("L1")]
    s_fix = ExplicitSolver(mesh, layers, boundary="fixed", threads=1, track_energy=False)
    nnz, nny, nnx = mesh.node_shape
    f = np.zeros((3, nnz, nny, nnx))
    f[2, -1, 2:5, 2:5] = -500.0
    f[0, -1, 2:5, 2:5] = 150.0
    f[1, -1, 2:5, 2:5] = -60.0
    u0 = _static_fixed(mesh, s_fix, f)
    s = ExplicitSolver(mesh, layers, boundary="absorbing", threads=1)
    s.f_surface = f[2, -1]
    s.f_surface_xy = f[:2, -1]
    s.set_initial_state(u0)
    s.step(1000)
    dev = np.abs(s.u - u0).max() / np.abs(u0).max()
    assert dev < 1e-6, dev
    assert abs(s.energies()["balance_error_rel"]) < 1e-6
    st = s.get_state()
    assert np.array_equal(st["f_surface_xy"].reshape(2, nny, nnx), f[:2, -1])
    old = {k: val for k, val in st.items() if k != "f_surface_xy"}  # a state from before the tangential forces
    s.set_state(old)
    assert np.all(s.f_surface_xy == 0.0) and np.array_equal(s.f_surface, f[2, -1])


def test_absorbing_springs_stop_drift():
    """A net vertical load held on an absorbing box: with the boundary springs the response settles (the
    velocity decays, ratio late/early < 0.2); with dashpots only the box keeps sinking (reference: a
    dashpot-only support has no static stiffness)."""
    def run(springs):
        mesh = _box(6, 6, 4, L=1.2, W=1.2, D=0.8, graded=False)
        s = ExplicitSolver(mesh, [_layer("L0", E=3e8), _layer("L1")], boundary="absorbing", springs=springs, threads=1)
        s.f_surface[2:5, 2:5] = -500.0
        s.step(3000)
        v_early = abs(s.v[2, -1, 3, 3])
        u_early = s.u[2, -1, 3, 3]
        s.step(6000)
        return abs(s.v[2, -1, 3, 3]) / v_early, s.u[2, -1, 3, 3] / u_early
    v_ratio_spring, _ = run(True)
    _, u_growth_dashpot = run(False)
    assert v_ratio_spring < 0.2
    assert u_growth_dashpot > 1.5


def test_fixed_boundary_constraints():
    """Table 2 constraints: x-faces u_x = 0, y-faces u_y = 0, bottom all fixed (default) or u_z only."""
    mesh = _box(4, 4, 3)
    for bottom in ("all", "vertical"):
        s = ExplicitSolver(mesh, [_layer("L0"), _layer("L1")], bottom=bottom, threads=1)
        s.f_surface[...] = -100.0
        s.step(50)
        assert np.all(s.u[0, :, :, [0, -1]] == 0) and np.all(s.u[1, :, [0, -1], :] == 0)
        assert np.all(s.u[2, 0] == 0)
        if bottom == "all":
            assert np.all(s.u[:, 0] == 0)
        else:
            assert np.abs(s.u[0, 0, 1:-1, 1:-1]).max() > 0


# ---------------------------------------------------------------------------
# restart, determinism, threads
# ---------------------------------------------------------------------------
def _loaded_run(s, n0, n1):
    for _ in range(n0, n1):
        _moving_load(s, 15.0, 5e3, s.time)
        s.step(1)


def test_restart_bit_for_bit():
    """get_state/set_state: continuing from a checkpoint gives bit-identical u, v and energies."""
    mesh = _box(8, 5, 5, L=2.0)
    layers = [_layer("L0", E=3e8, alpha=3.0, beta=1e-4), _layer("L1", alpha=3.0)]
    s = ExplicitSolver(mesh, layers, boundary="absorbing", threads=1)
    _loaded_run(s, 0, 200)
    chk = s.get_state()
    _loaded_run(s, 200, 400)
    ref_u, ref_v, ref_e = s.u.copy(), s.v.copy(), s.energies()
    s2 = ExplicitSolver(mesh, layers, boundary="absorbing", threads=1)
    s2.set_state(chk)
    _loaded_run(s2, 200, 400)
    assert np.array_equal(s2.u, ref_u) and np.array_equal(s2.v, ref_v)
    assert s2.energies() == ref_e and s2.n_steps == s.n_steps and s2.time == s.time


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 numba threads")
def test_deterministic_and_thread_independent(monkeypatch):
    """Same run twice: identical. 1 thread vs 2 threads: bit-identical too (every nodal force is summed in a
    fixed order whatever the slab partition; energies are summed per node plane)."""
    monkeypatch.setattr(ex, "MIN_PARALLEL_ELEMENTS", 0)
    mesh = _box(8, 5, 9, L=2.0)
    layers = [_layer("L0", E=3e8, alpha=3.0, beta=1e-4), _layer("L1", alpha=3.0)]
    out = []
    for th in (2, 2, 1):
        s = ExplicitSolver(mesh, layers, boundary="absorbing", threads=th)
        assert s._kblock.size - 1 == th
        _loaded_run(s, 0, 300)
        out.append((s.u.copy(), s.v.copy(), s.energies()))
    for u, v, e in out[1:]:
        assert np.array_equal(u, out[0][0]) and np.array_equal(v, out[0][1]) and e == out[0][2]


# ---------------------------------------------------------------------------
# API details
# ---------------------------------------------------------------------------
def test_memory_estimate_and_budget():
    """memory_bytes matches estimate_memory, and stays <= 300 bytes per element on a graded 80 x 40 x 54-class
    mesh (brief)."""
    mesh = layered_mesh(4.0, 2.0, (0.15, 0.34, 0.2, 2.0), h_fine=0.05, h_max=0.2, growth=1.2, fine_y=[(-0.3, 0.3)])
    s = ExplicitSolver(mesh, table1_layers()[:4], boundary="absorbing")
    est = ExplicitSolver.estimate_memory(mesh)
    assert abs(s.memory_bytes() - est) <= 0.02 * est
    assert s.memory_bytes() / mesh.n_elements <= 300


def test_api_and_validation():
    """Views, setters and error messages."""
    mesh = _box(4, 3, 3)
    layers = [_layer("L0"), _layer("L1")]
    s = ExplicitSolver(mesh, layers, threads=1)
    assert np.shares_memory(s.surface_uz(), s.u) and np.shares_memory(s.surface_vz(), s.v)
    s.f_surface[1, 1] = -10.0
    assert s._fzs[2, 1 * mesh.node_shape[2] + 1] == -10.0
    s.f_surface_xy[0, 1, 2] = 4.0
    assert s._fzs[0, 1 * mesh.node_shape[2] + 2] == 4.0 and s.f_surface[1, 2] == 0.0
    with pytest.raises(ValueError, match="f_surface"):
        s.f_surface = np.zeros((2, 2))
    with pytest.raises(ValueError, match="f_surface_xy"):
        s.f_surface_xy = np.zeros(mesh.node_shape[1:])
    with pytest.raises(ValueError, match="boundary"):
        ExplicitSolver(mesh, layers, boundary="open")
    with pytest.raises(ValueError, match="formulation"):
        ExplicitSolver(mesh, layers, formulation="reduced")
    with pytest.raises(ValueError, match="safety"):
        ExplicitSolver(mesh, layers, safety=1.5)
    with pytest.raises(ValueError, match="layers"):
        ExplicitSolver(mesh, layers[:1])
    with pytest.raises(ValueError, match="f_ext"):
        s.f_ext = np.zeros(3)
    s.f_ext = np.zeros(s.u.shape)
    assert s.f_ext is not None
    s.f_ext = None
    e = s.energies()
    assert set(e) >= {"kinetic", "strain", "external_work", "damping", "absorbed", "balance_error", "balance_error_rel"}
    s_off = ExplicitSolver(mesh, layers, threads=1, track_energy=False)
    s_off.step(3)
    assert np.isnan(s_off.energies()["external_work"])


def test_gravity_as_constant_force():
    """f_ext as a constant body force (gravity) on a roller column, damped to rest: u_top = -rho g H^2/(2 M)
    with M = lam + 2 mu (exact: the lumped load is consistent for a linear field... to O(h^2): 1 %)."""
    H, nz = 1.0, 20
    w1 = 0.5 * np.pi * CP0 / H
    mesh = _column(nz, H=H)
    s = ExplicitSolver(mesh, [_layer(alpha=2 * w1)], threads=1)
    g = 9.81
    fc = np.zeros(s.u.shape)
    fc[2] = -g * _mass(s)
    s.f_ext = fc
    s.step(8000)
    ref = -RHO0 * g * H**2 / (2 * (LAM0 + 2 * MU0))
    assert abs(s.surface_uz()[0, 0] / ref - 1) < 0.01
