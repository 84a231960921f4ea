"""The moving active window (pavement.window) against the full model it stands for.

Model: a 24 m x 3 m box of the Table 1 layering with 0.25 m columns (uniform along x), the
scenarios' band damping and far field; two 20 kN loads 2 m apart (an axle pair) ramped on over
0.05 s and travelling at 20 m/s, bilinearly spread onto the centreline surface nodes.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from pavement.explicit import ExplicitSolver
from pavement.mesh import layered_mesh
from pavement.window import MovingWindow, window_columns

ROOT = Path(__file__).resolve().parents[1]
SPAN = 2.0      # m between the two loads
SPEED = 20.0    # m/s
X0 = 3.0        # m, initial x of the front load
FORCE = 2e4     # N per load
H = 0.25        # m, element column


def _layers():
    from cosim.config import load_builtin

    return load_builtin("demo").pavement.build_layers()


def _mesh(length=24.0):
    return layered_mesh(length, 3.0, (0.15, 0.34, 0.20, 2.00), ("asphalt", "base", "subbase", "subgrade"),
                        h_fine=H, h_max=0.6, growth=1.5)


def _load(fs, x, xc, F):
    """Both loads bilinearly onto the centreline nodes of a surface-force view ``fs`` (nny, nnx) with node x ``x``."""
    fs[...] = 0.0
    jc = fs.shape[0] // 2
    for xl in (xc, xc - SPAN):
        t = (xl - x[0]) / (x[1] - x[0])
        i = int(np.floor(t))
        w = t - i
        if 0 <= i < x.size - 1:
            fs[jc, i] -= F * (1.0 - w)
            fs[jc, i + 1] -= F * w


def _drive(p, k, dt, shift=True):
    """Step ``k`` of the moving load on a solver or window ``p``."""
    xc = X0 + SPEED * k * dt
    if shift and isinstance(p, MovingWindow):
        p.shift_to(xc, xc - SPAN)
    if p.far_field_pole is not None:
        p.far_field_pole = xc - 0.5 * SPAN
    _load(p.f_surface, p.mesh.x, xc, FORCE * min(1.0, k * dt / 0.05))
    p.step(1)


def _window(mesh, layers, ahead=5.0, behind=5.0, **kw):
    kw.setdefault("threads", 1)
    return MovingWindow(mesh, layers, ahead=ahead, behind=behind, x_front=X0, x_rear=X0 - SPAN, boundary="farfield", **kw)


def _probe_value(w: MovingWindow, i: int, j: int) -> float:
    """Surface u_z at full-mesh node column ``i``: the window's if inside it, else the background's."""
    a = w.i0
    if a <= i <= a + w.n_columns:
        return float(w.u[2, -1, j, i - a])
    return float(w.background[2, -1, j, i])


def test_window_columns():
    """ceil((ahead + span + behind) / h) + one shift."""
    assert window_columns(0.25, 5.0, 5.0, 2.0, 3) == 48 + 3
    assert window_columns(0.1, 1.0, 1.0, 0.05, 14) == 21 + 14


def test_full_length_window_is_the_full_model():
    """A window as long as the mesh never shifts and is the full model: identical u, v and energies."""
    mesh, layers = _mesh(12.0), _layers()
    full = ExplicitSolver(mesh, layers, boundary="farfield", threads=1)
    q = full.shift_quantum
    nx = mesh.shape[2]
    # ahead chosen so that ceil((ahead + span + behind) / h) + q == nx
    win = _window(mesh, layers, ahead=(nx - q) * H - SPAN - 1.0, behind=1.0)
    assert win.n_columns == nx and win.i0 == 0
    for p in (full, win):
        p.set_initial_state(np.zeros(full.u.shape))
    for k in range(1500):
        _drive(full, k, full.dt)
        _drive(win, k, full.dt)
    assert win.shifts == 0
    assert np.array_equal(win.u, full.u) and np.array_equal(win.v, full.v)
    assert np.array_equal(win.full_u(), full.u)
    ew = win.energies()
    assert ew.pop("window_transfer") == 0.0 and ew == full.energies()


@pytest.fixture(scope="module")
def crossing():
    """The moving load over the 24 m box: full model and a window 5 m ahead / 5 m behind, same dt."""
    mesh, layers = _mesh(), _layers()
    full = ExplicitSolver(mesh, layers, boundary="farfield", threads=1)
    win = _window(mesh, layers)
    dt = min(full.dt, win.dt)
    full.dt = win.dt = dt
    for p in (full, win):
        p.set_initial_state(np.zeros(full.u.shape))
    probes = np.array([6.0, 10.0, 14.0, 18.0])
    ip = np.rint(probes / H).astype(int)
    jc = mesh.node_shape[1] // 2
    n = int((24.0 - 6.0) / SPEED / dt)
    hf, hw = np.zeros((n, ip.size)), np.zeros((n, ip.size))
    inside = np.zeros((n, ip.size), dtype=bool)
    energy = []
    for k in range(n):
        _drive(full, k, dt)
        _drive(win, k, dt)
        hf[k] = full.u[2, -1, jc, ip]
        hw[k] = [_probe_value(win, i, jc) for i in ip]
        inside[k] = (ip >= win.i0) & (ip <= win.i0 + win.n_columns)
        if k % 2000 == 0:
            energy.append(win.energies()["balance_error_rel"])
    return dict(full=full, win=win, hf=hf, hw=hw, inside=inside, probes=probes, ip=ip, energy=energy, dt=dt)


def test_window_matches_full_model_inside_the_window(crossing):
    """Probe deflection histories inside the window within 1 % of the full model's peak.

    Measured: 0.26-0.46 % at the four probes (6, 10, 14, 18 m; the last two enter the window only
    after it has moved 5-9 m). The window moved in 15 shifts of 3 columns (the far field's coarse cell).
    """
    win, hf, hw, inside = crossing["win"], crossing["hf"], crossing["hw"], crossing["inside"]
    assert win.shifts >= 10 and win.quantum == 3
    pk = np.abs(hf).max(axis=0)
    for q in range(hf.shape[1]):
        assert inside[:, q].any() and not inside[:, q].all()
        err = np.abs(hw[inside[:, q], q] - hf[inside[:, q], q]).max() / pk[q]
        assert err < 0.01, (crossing["probes"][q], err)
    # the peaks (under the axle pair, always inside the window) agree to 0.5 %
    assert np.allclose(np.abs(hw).max(axis=0), pk, rtol=5e-3)


def test_outside_the_window_static_ahead_frozen_behind(crossing):
    """Ahead of the window a probe reads its static value (0 here: the load starts from rest on an
    unloaded box); behind, the value it had when the window left it (the documented behaviour: the
    full model's 11 % precursor deflection 5 m ahead and the recovery behind are what it misses)."""
    win, hw, inside = crossing["win"], crossing["hw"], crossing["inside"]
    q = 3  # 18 m: ahead of the window at the start
    first = int(np.argmax(inside[:, q]))
    assert first > 0 and np.all(hw[:first, q] == 0.0)
    q = 0  # 6 m: behind it at the end
    last = inside.shape[0] - int(np.argmax(inside[::-1, q]))
    assert last < inside.shape[0] and np.all(hw[last:, q] == hw[last, q])
    assert hw[last, q] != 0.0


def test_window_energy_balance(crossing):
    """The window's energy balance closes with the shifts' transfer term (relative error < 1e-10;
    measured 1e-15): what the shifts bring in or take out is kinetic + stored energy of the content."""
    e = crossing["win"].energies()
    assert e["window_transfer"] != 0.0
    assert max(abs(x) for x in crossing["energy"]) < 1e-10 and abs(e["balance_error_rel"]) < 1e-10


def test_background_keeps_what_the_window_left(crossing):
    """full_u: the window's state in its columns, the background elsewhere."""
    win = crossing["win"]
    before = win.background.copy()
    fu = win.full_u()
    cols = win.columns()
    assert np.array_equal(fu[..., cols], win.u)
    outside = np.ones(fu.shape[-1], dtype=bool)
    outside[cols] = False
    assert np.array_equal(fu[..., outside], before[..., outside])
    fv = win.full_v()
    assert np.array_equal(fv[..., cols], win.v) and not fv[..., outside].any()
    fq = win.full_branches()
    assert np.array_equal(fq[..., cols], win.viscoelastic.Q) and not fq[..., outside].any()
    assert win.memory_bytes() > win.background.nbytes


@pytest.mark.parametrize("boundary", ["absorbing", "farfield"])
def test_shift_is_a_translation(boundary):
    """After a shift the window steps exactly as a solver built at its new place with the same state:
    absorbing boundary bit for bit; far field to 1e-12 of the peak (its cell tables are rebuilt from
    translated coordinates, so they differ in the last bits). And the shifted state is the old one moved
    by s columns (u, v, the branch histories)."""
    mesh, layers = _mesh(16.0), _layers()
    kw = dict(springs=False) if boundary == "absorbing" else {}
    win = MovingWindow(mesh, layers, ahead=4.0, behind=3.0, x_front=X0, x_rear=X0 - SPAN, boundary=boundary,
                       threads=1, **kw)
    win.set_initial_state(np.zeros(win.background.shape))
    dt = win.dt
    k = 1000
    for kk in range(k):
        _drive(win, kk, dt, shift=False)
    st0 = win.solver.get_state()
    s = win.quantum
    pre_i0 = win.i0
    # contacts placed so that the rear one is exactly s columns past the window's position
    x_rear = float(mesh.x[0]) + 3.0 + (pre_i0 + s) * H + 1e-6
    assert win.shift_to(x_rear + SPAN, x_rear) == s
    st1 = win.solver.get_state()
    assert win.i0 == pre_i0 + s
    for key in ("u", "v", "ve_Q"):
        assert np.array_equal(st1[key][..., :-s], st0[key][..., s:]), key
    assert np.all(st1["ve_Q"][..., -s:] == 0.0)
    # a solver built at the window's new place, given the window's state (pole in its own coordinates)
    ref = ExplicitSolver(win.mesh, layers, boundary=boundary, threads=1, dt=dt, **kw)
    st = {key: val.copy() for key, val in st1.items()}
    if "ff_pole" in st:
        st["ff_pole"] = st["ff_pole"] + win.offset
    ref.set_state(st)
    for kk in range(k, k + 1500):
        _drive(win, kk, dt, shift=False)
        _drive(ref, kk, dt)
    scale = np.abs(ref.u).max()
    if boundary == "absorbing":
        assert np.array_equal(win.u, ref.u) and np.array_equal(win.v, ref.v)
    else:
        assert np.abs(win.u - ref.u).max() <= 1e-12 * scale


def test_checkpoint_resume_bit_identical():
    """get_state after shifts, a new window set_state, the same steps: identical state and background."""
    mesh, layers = _mesh(16.0), _layers()
    win = _window(mesh, layers, ahead=4.0, behind=3.0)
    win.set_initial_state(np.zeros(win.background.shape))
    dt = win.dt
    for k in range(3000):
        _drive(win, k, dt)
    assert win.shifts >= 1
    chk = win.get_state()
    for k in range(3000, 5000):
        _drive(win, k, dt)
    ref = (win.u.copy(), win.v.copy(), win.full_u(), win.i0, win.energies())
    win2 = _window(mesh, layers, ahead=4.0, behind=3.0)
    win2.set_state(chk)
    for k in range(3000, 5000):
        _drive(win2, k, dt)
    assert win2.i0 == ref[3] and win2.shifts > 1
    assert np.array_equal(win2.u, ref[0]) and np.array_equal(win2.v, ref[1])
    assert np.array_equal(win2.full_u(), ref[2])
    assert win2.energies() == ref[4]
    plain = ExplicitSolver(mesh, layers, boundary="farfield", threads=1).get_state()
    with pytest.raises(ValueError, match="window_i0"):
        win2.set_state(plain)


def test_one_vs_two_threads_bit_identical():
    """A shifting window on 1 and on 2 threads (child process, NUMBA_NUM_THREADS=2, the parallel threshold
    lowered so the window's slabs split into 2 blocks): identical u, v, background and energies."""
    code = textwrap.dedent("""
        import numpy as np, pavement.explicit as ex, sys
        sys.path.insert(0, "tests")
        from test_window import _mesh, _layers, _window, _drive
        ex.MIN_PARALLEL_ELEMENTS = 0
        out = []
        for th in (2, 1):
            w = _window(_mesh(16.0), _layers(), ahead=4.0, behind=3.0, threads=th)
            assert w.solver._kblock.size - 1 == th
            w.set_initial_state(np.zeros(w.background.shape))
            for k in range(2500):
                _drive(w, k, w.dt)
            assert w.shifts >= 1
            out.append((w.u.copy(), w.v.copy(), w.full_u(), w.energies()))
        ok = all(np.array_equal(a, b) for a, b in zip(out[0][:3], out[1][:3])) and out[0][3] == out[1][3]
        print("IDENTICAL" if ok else "DIFFERENT")
    """)
    env = dict(os.environ, NUMBA_NUM_THREADS="2", PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.strip().endswith("IDENTICAL")


def test_bad_windows_raise_clear_errors():
    layers = _layers()
    mesh = _mesh(12.0)
    with pytest.raises(ValueError, match=r"solver.window.ahead=0.0 must be > 0 m"):
        MovingWindow(mesh, layers, ahead=0.0, behind=1.0, x_front=3.0, x_rear=1.0)
    with pytest.raises(ValueError, match=r"solver.window.behind=-1.0 must be > 0 m"):
        MovingWindow(mesh, layers, ahead=1.0, behind=-1.0, x_front=3.0, x_rear=1.0)
    with pytest.raises(ValueError, match=r"needs \d+ element columns of 0.25 m; the mesh has 48"):
        MovingWindow(mesh, layers, ahead=8.0, behind=4.0, x_front=3.0, x_rear=1.0)
    graded = layered_mesh(12.0, 3.0, (0.15, 0.34, 0.20, 2.00), h_fine=0.25, h_max=0.6, growth=1.5,
                          fine_x=[(2.0, 4.0)])
    with pytest.raises(ValueError, match="uniform along x"):
        MovingWindow(graded, layers, ahead=3.0, behind=3.0, x_front=3.0, x_rear=1.0)
    with pytest.raises(ValueError, match=r"solver.window.ahead=2 m must be >= 2.69 m: the far field's pole"):
        MovingWindow(mesh, layers, ahead=2.0, behind=3.0, x_front=3.0, x_rear=1.0)
    with pytest.raises(ValueError, match="springs=False or a spring_radius"):
        MovingWindow(mesh, layers, ahead=3.0, behind=3.0, x_front=3.0, x_rear=1.0, boundary="absorbing")
    with pytest.raises(ValueError, match="boundary in"):
        MovingWindow(mesh, layers, ahead=3.0, behind=3.0, x_front=3.0, x_rear=1.0, boundary="fixed")
    w = MovingWindow(mesh, layers, ahead=3.0, behind=3.0, x_front=3.0, x_rear=1.0)
    with pytest.raises(ValueError, match="shape"):
        w.set_initial_state(np.zeros(w.u.shape))
    with pytest.raises(ValueError, match="f_const"):
        w.set_initial_state(np.zeros(w.background.shape), np.zeros(w.background.shape))
    with pytest.raises(ValueError, match="multiple of the far field's coarse cell"):
        MovingWindow(mesh, layers, ahead=3.0, behind=3.0, x_front=3.0, x_rear=1.0, shift=2)


# ---------------------------------------------------------------------------
# coupled: the demo truck over a 24 m box, windowed against the full model
# ---------------------------------------------------------------------------
# 4 m wide (the demo preset was 4 m when these cases were measured; the demo is 8 m wide now): the window's
# behind = 3 m must exceed the pole margin max(depth, half width)
CPL_MESH = {"preset": "demo", "width": 4.0, "x_range": [0.0, 30.0], "h_fine": 0.25, "h_max": 1.0, "h_surface": 0.15,
            "h_max_z": 1.0, "growth": 1.5, "soil_extension": 0.0}
CPL_PROBES = [{"name": "d_front", "x": 12.0, "y": -1.095, "quantity": "uz"},
              {"name": "d_mid", "x": 9.0, "y": -1.095, "quantity": "uz"},
              {"name": "d_late", "x": 15.0, "y": -1.095, "quantity": "uz"},
              {"name": "ezz_base", "x": 12.0, "y": -1.095, "z": -0.15, "quantity": "ezz", "layer": "base"}]
CPL_WINDOW = {"ahead": 4.0, "behind": 5.0}


def _cpl_case(window: bool, **extra):
    from cosim.config import load_builtin, override

    sets = {"pavement.mesh": CPL_MESH, "run.duration": 0.4, "run.x_start": 8.0, "solver.dt": 5e-5,
            "output.snapshot_times": [], "output.snapshot_planes": [], "output.sample_every": 5,
            "probes": CPL_PROBES, **extra}
    if window:
        sets.setdefault("solver.window", CPL_WINDOW)
    return override(load_builtin("demo"), sets)


def _run_pair(base, cases):
    import xarray as xr

    from cosim.jobs import run_scenario

    out = {}
    for key, scn in cases.items():
        run_scenario(scn, base / str(key), progress=False)
        with xr.open_dataset(base / str(key) / "results.nc") as ds:
            out[key] = ds.load()
    return out


@pytest.mark.slow
def test_coupled_window_matches_full_model(tmp_path):
    """EQ1168G1 at 60 km/h on a class C road (demo scenario: band damping, far field, coupled static start),
    0.4 s over a 30 m box, window 4 m ahead / 5 m behind (61 of 120 columns, 4 shifts): probe histories and
    the truck against the full model. Tolerances (measured in brackets), of each signal's peak: surface
    deflections 2 % [0.6-1.65 %; the largest at the probe 15 m, 1 m ahead of the front axle], base strain
    under the front axle 1.5 % [0.6 %], body vertical acceleration 1e-3 [1e-4], contact forces 1e-4 [< 1e-5].
    ~100 s (two coupled runs)."""
    rough = {"road.roughness": "C"}
    res = _run_pair(tmp_path, {False: _cpl_case(False, **rough), True: _cpl_case(True, **rough)})
    full, win = res[False], res[True]
    assert full["step"].size == win["step"].size
    for name, tol in (("probe_d_front", 0.02), ("probe_d_mid", 0.02), ("probe_d_late", 0.02),
                      ("probe_ezz_base", 0.015), ("cg_az", 1e-3), ("contact_force", 1e-4)):
        a, b = np.asarray(full[name].values, float), np.asarray(win[name].values, float)
        assert np.max(np.abs(a - b)) <= tol * np.max(np.abs(a)), name
    assert float(win["energy_window_transfer"].values[-1]) != 0.0  # the window did move
    assert np.all(np.abs(win["energy_balance_error_rel"].values) < 1e-9)


@pytest.mark.integration
def test_coupled_window_resume_bit_identical(tmp_path):
    """A windowed coupled run stopped after its first shift and resumed from its checkpoint gives the
    uninterrupted windowed results bit for bit (window position, background and static reference are in
    the state; the coupling renews its grid). No static start (the cheap variant: the start is tested above)."""
    import xarray as xr

    from cosim.jobs import resume_run, run_scenario

    extra = {"run.duration": 0.13, "static.enabled": False, "solver.window": {"ahead": 4.0, "behind": 3.0}}
    ref = _run_pair(tmp_path, {"ref": _cpl_case(True, **extra)})["ref"]
    scn = _cpl_case(True, **extra, **{"checkpoint.every": 1000})
    run_scenario(scn, tmp_path / "r", progress=False, stop_after_steps=2100)
    resume_run(tmp_path / "r", progress=False)
    with xr.open_dataset(tmp_path / "r" / "results.nc") as r:
        assert float(r["energy_window_transfer"].values[-1]) != float(r["energy_window_transfer"].values[0])
        for v in ("contact_force", "cg_az", "probe_d_front", "probe_d_late", "probe_ezz_base", "pavement_load",
                  "energy_window_transfer"):
            assert np.array_equal(r[v].values, ref[v].values), v


def test_scenario_window_errors_name_the_key():
    from cosim.build import build_simulation
    from cosim.config import ScenarioError

    with pytest.raises(ScenarioError, match=r"solver.window.ahead = 0.0: must be a finite number > 0"):
        _cpl_case(True, **{"solver.window": {"ahead": 0.0, "behind": 3.0}})
    with pytest.raises(ScenarioError, match=r"solver.window.behind.*missing required key"):
        _cpl_case(True, **{"solver.window": {"ahead": 2.0}})
    with pytest.raises(ScenarioError, match=r"solver.window.*unknown key"):
        _cpl_case(True, **{"solver.window": {"ahead": 2.0, "behind": 2.0, "front": 1.0}})
    with pytest.raises(ScenarioError, match=r"solver.window needs a mesh uniform along x"):
        build_simulation(_cpl_case(True, **{"pavement.mesh": dict(CPL_MESH, fine_x=[[5.0, 12.0]])}))
    with pytest.raises(ScenarioError, match=r"solver.window: .*needs \d+ element columns"):
        build_simulation(_cpl_case(True, **{"solver.window": {"ahead": 20.0, "behind": 8.0}}))
    with pytest.raises(ScenarioError, match=r"solver.window.behind=3 m must be >= 5.38 m: the far field's pole"):
        build_simulation(_cpl_case(True, **{"pavement.mesh": dict(CPL_MESH, soil_extension=2.69),
                                            "solver.window": {"ahead": 6.0, "behind": 3.0}}))
    with pytest.raises(ScenarioError, match=r"solver.window: needs pavement.boundary"):
        build_simulation(_cpl_case(True, **{"pavement.boundary": "fixed"}))


def test_wall_time_estimate_counts_the_window_elements():
    """The run-length guard (run.max_hours) estimates a windowed run from the elements it steps, not the full
    mesh: the same closed form as a full run (cosim.runner.estimate_wall_seconds) with the window's count."""
    from cosim.build import build_simulation
    from cosim.runner import check_run_budget, estimate_wall_seconds

    sim = build_simulation(_cpl_case(True, **{"static.enabled": False}))
    n_win, n_full = sim.pavement.mesh.n_elements, sim.mesh.n_elements
    assert n_win < n_full
    assert check_run_budget(sim) == estimate_wall_seconds(sim.n_steps, n_win, sim.pavement.threads)
