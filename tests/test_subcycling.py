"""Multi-time-stepping of the explicit solver (``subcycling="auto"``, pavement.explicit / pavement.kernels).

Each test states its reference and tolerance. The references are the single-rate solver (the same mesh
at the fine step everywhere) and closed forms (impedance reflection and transmission of a plane wave).
"""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from pavement.explicit import ExplicitSolver, subcycling_plan
from pavement.materials import Layer, table1_layers
from pavement.mesh import LayeredMesh, preset_mesh

ROOT = Path(__file__).resolve().parents[1]


# ---------------------------------------------------------------------------
# the plan
# ---------------------------------------------------------------------------
def _brute_force_cost(slab_dt, dt, max_ratio, max_groups):
    """Cheapest cost by enumerating every interface set and every ratio tuple (no nesting shortcuts)."""
    nz = slab_dt.size
    best = float(nz)
    for ng in range(2, max_groups + 1):
        for cut in itertools.combinations(range(1, nz), ng - 1):
            fp = (0,) + cut
            ends = list(cut) + [nz]
            slabs = [(max(p - 1, 0), e) for p, e in zip(fp, ends)]
            for rs in itertools.product(range(1, max_ratio + 1), repeat=ng):
                if rs[-1] != 1 or any(rs[g] <= rs[g + 1] or rs[g] % rs[g + 1] for g in range(ng - 1)):
                    continue
                if any(r * dt > slab_dt[a:b].min() * (1 + 1e-12) for r, (a, b) in zip(rs, slabs)):
                    continue
                best = min(best, sum((b - a) / r for r, (a, b) in zip(rs, slabs)))
    return best


def test_plan_is_cheapest_and_feasible():
    """subcycling_plan against a brute force over all interface sets and ratio tuples (exact to 1e-12), and its
    groups satisfy the stability bound of every slab they compute."""
    rng = np.random.default_rng(3)
    for trial in range(6):
        nz = int(rng.integers(4, 9))
        slab_dt = np.sort(rng.uniform(1.0, 9.0, nz))[::-1].copy()  # stiff (short steps) on top, as pavements
        if trial % 2:
            rng.shuffle(slab_dt)
        dt = float(slab_dt.min())
        p = subcycling_plan(slab_dt, dt, max_ratio=6, max_groups=3)
        assert abs(p.cost - _brute_force_cost(slab_dt, dt, 6, 3)) < 1e-12
        assert p.ratio[-1] == 1 and p.first_plane[0] == 0
        for r, (a, b) in zip(p.ratio, p.slabs):
            assert r * dt <= slab_dt[a:b].min() * (1 + 1e-12)
    # nothing to gain: one group
    assert subcycling_plan(np.full(5, 1.0), 1.0).groups == 1
    with pytest.raises(ValueError, match="max_ratio"):
        subcycling_plan(np.ones(3), 1.0, max_ratio=0)


def test_model3_plan_numbers():
    """The Model 3 slab steps (far field included, as measured on the built scenario) give 3 groups at
    ratios 4/2/1 with the default max_ratio, 9.5 of 16 slabs per step on one thread (1.68x fewer
    element-steps)."""
    slab_dt = 0.9 * np.array([1.755e-04, 1.754e-04, 1.748e-04, 1.748e-04, 1.747e-04, 1.742e-04, 1.734e-04, 1.722e-04,
                              6.143e-05, 5.785e-05, 5.619e-05, 5.396e-05, 4.776e-05, 3.782e-05, 3.142e-05, 2.574e-05])
    p = subcycling_plan(slab_dt, float(slab_dt.min()), max_ratio=4)
    assert p.first_plane == (0, 8, 12) and p.ratio == (4, 2, 1)
    assert p.slabs == ((0, 8), (7, 12), (11, 16)) and p.cost == pytest.approx(9.5)
    # on 2 threads each group splits into 2 slab blocks: the plan balances them (5 slabs on the busiest thread
    # per fine step instead of 5.5; the single-rate step has 8)
    p2 = subcycling_plan(slab_dt, float(slab_dt.min()), max_ratio=4, threads=2)
    assert p2.first_plane == (0, 8, 11) and p2.ratio == (4, 2, 1) and p2.span == pytest.approx(5.0)


# ---------------------------------------------------------------------------
# a plane wave through the rate interface
# ---------------------------------------------------------------------------
RHO, NU = 2000.0, 0.3


def _p_layer(name, c):
    """Layer with P-wave speed ``c`` in a laterally constrained column (M = rho c^2)."""
    M = RHO * c * c
    E = M * (1 + NU) * (1 - 2 * NU) / (1 - NU)
    return Layer(name, 1.0, E=E, E_static=E, nu=NU, rho=RHO)


def _wave(subcycling, c1=600.0, c2=200.0, h=0.05, L1=5.0, L2=6.0):
    """Hann force pulse at the top of a 1-D column (fixed lateral normal displacements: only u_z moves):
    stiff layer ``c1`` over soft ``c2``; velocity histories at 3 m depth (A, layer 1) and 2 m below the
    interface (B, layer 2)."""
    n1, n2 = int(round(L1 / h)), int(round(L2 / h))
    mesh = LayeredMesh(x=np.array([0.0, h]), y=np.array([0.0, h]), z=np.linspace(-(L1 + L2), 0.0, n1 + n2 + 1),
                       slab_layer=np.where(np.arange(n1 + n2) >= n2, 0, 1).astype(np.int64), layer_names=("top", "bot"))
    s = ExplicitSolver(mesh, [_p_layer("top", c1), _p_layer("bot", c2)], subcycling=subcycling, threads=1)
    T = 20 * h / c2  # 20 elements per pulse length in the soft layer
    kA, kB = n1 + n2 - int(round(3.0 / h)), n2 - int(round(2.0 / h))
    n = int((L1 / c1 + 2.0 / c2 + T + 0.002) / s.dt)
    vA, vB, uB, t = (np.empty(n) for _ in range(4))
    for i in range(n):
        tm = s.time + 0.5 * s.dt
        s.f_surface[...] = -250.0 * np.sin(np.pi * tm / T) ** 2 if tm < T else 0.0
        s.step(1)
        vA[i], vB[i] = s.v[2, kA, 0, 0], s.v[2, kB, 0, 0]
        uB[i] = s.synchronized_u()[2, kB, 0, 0]
        t[i] = s.time
    split = 0.5 * ((3.0 / c1 + T) + (2 * L1 - 3.0) / c1)  # between the incident and the reflected pulse at A
    inc = vA[t < split][np.argmax(np.abs(vA[t < split]))]
    ref = vA[t >= split][np.argmax(np.abs(vA[t >= split]))]
    tra = vB[np.argmax(np.abs(vB))]
    return s, ref / inc, tra / inc, uB


def test_wave_through_rate_interface():
    """Plane P wave from a stiff layer (c1 = 600 m/s) into a soft one (c2 = 200 m/s, same density) where the
    rate interface is (ratio 3). Exact: reflected/incident particle velocity (Z1 - Z2)/(Z1 + Z2) = 0.5,
    transmitted 2 Z1/(Z1 + Z2) = 1.5. Single-rate and subcycled both within 1 % of that (measured: 0.4 % and
    0.6 %; the dispersion of 20 elements per pulse), and the transmitted displacement history within 0.5 % of
    the single-rate one (peak-normalised; measured 0.2 %)."""
    s0, r0, t0, u0 = _wave("off")
    s1, r1, t1, u1 = _wave("auto")
    assert s0.subcycling_plan is None
    assert s1.subcycling_plan.ratio == (3, 1) and s1.subcycling_plan.first_plane == (0, 120)
    for r, t in ((r0, t0), (r1, t1)):
        assert abs(r / 0.5 - 1) < 0.01 and abs(t / 1.5 - 1) < 0.01
    assert np.abs(u1 - u0).max() < 0.005 * np.abs(u0).max()


# ---------------------------------------------------------------------------
# energy over 10^5 steps
# ---------------------------------------------------------------------------
def _free_vibration(mesh, layers, max_ratio, blocks=50, steps=2000):
    s = ExplicitSolver(mesh, layers, boundary="fixed", subcycling="auto", max_ratio=max_ratio, threads=1)
    rng = np.random.default_rng(1)
    s.set_initial_state(rng.standard_normal(s.u.shape) * 1e-4 * s._boundary_field(0))
    e0 = s.energies()["total"]
    R = s.subcycling_plan.ratio[0]
    tot = []
    for _ in range(blocks):
        s.step(R * (steps // R))  # sampled where all groups are synchronised
        e = s.energies()
        tot.append((e["kinetic"] + e["strain"]) / e0)
    return s, np.array(tot)


def test_energy_bounded_over_1e5_steps():
    """Undamped free vibration from a random (all-frequency) initial field on the tiny Table 1 mesh, fixed
    boundary, 10^5 fine steps: the energy stays within 1 % of the initial one with no trend (the last tenth's
    maximum within 0.2 % of the first tenth's). Measured at ratios 2-6: within 0.6 %. (At ratio 7 the same
    run grows 4x: the weak instability of the displacement-interpolation interface at some ratios, see
    docs/subcycling.md; max_ratio defaults to 4.)"""
    s, tot = _free_vibration(preset_mesh("tiny"), table1_layers(), max_ratio=4)
    assert s.subcycling_plan.ratio == (4, 1) and s.n_steps == 100_000
    assert np.abs(tot - 1).max() < 0.01
    assert tot[-5:].max() < tot[:5].max() + 0.002


# ---------------------------------------------------------------------------
# restart and threads
# ---------------------------------------------------------------------------
def _band_layers():
    from cosim.config import load_builtin

    return load_builtin("demo").pavement.build_layers()


def _run(s, n0, n1):
    for n in range(n0, n1):
        s.f_surface[...] = 0.0
        s.f_surface[2, 3 + (n // 40) % 6] = -2e4 * np.sin(0.01 * n) ** 2
        s.step(1)


def test_restart_mid_cycle_bit_for_bit():
    """Band damping (fused histories), absorbing boundary, three... two rate groups: a checkpoint taken in the
    middle of a coarse cycle continues bit-identically (u, v, histories, energies)."""
    m = preset_mesh("tiny")
    layers = _band_layers()
    s = ExplicitSolver(m, layers, boundary="absorbing", subcycling="auto", threads=1)
    assert s.subcycling_plan is not None and s.viscoelastic is not None and s.viscoelastic.fused
    _run(s, 0, 101)
    assert s.cycle_phase != 0
    chk = s.get_state()
    _run(s, 101, 250)
    ref = (s.u.copy(), s.v.copy(), s.viscoelastic.Q.copy(), s.energies())
    s2 = ExplicitSolver(m, layers, boundary="absorbing", subcycling="auto", threads=1)
    s2.set_state(chk)
    assert s2.cycle_phase == chk["sc_phase"]
    _run(s2, 101, 250)
    assert np.array_equal(s2.u, ref[0]) and np.array_equal(s2.v, ref[1]) and np.array_equal(s2.viscoelastic.Q, ref[2])
    assert s2.energies() == ref[3]
    s3 = ExplicitSolver(m, layers, boundary="absorbing", threads=1)
    with pytest.raises(ValueError, match="subcycling groups"):
        s3.set_state(chk)
    with pytest.raises(ValueError, match="between cycles"):
        s2.dt = 0.5 * s2.dt


def test_one_vs_two_threads_bit_identical():
    """Subcycled run with band damping on 1 and on 2 threads (a child process with NUMBA_NUM_THREADS=2, the
    parallel threshold lowered so both groups split into 2 blocks): bit-identical u, v and energies."""
    code = textwrap.dedent("""
        import numpy as np, pavement.explicit as ex, sys
        sys.path.insert(0, "tests")
        from test_subcycling import _band_layers, _run
        from pavement.mesh import preset_mesh
        ex.MIN_PARALLEL_ELEMENTS = 0
        out = []
        for th in (2, 1):
            s = ex.ExplicitSolver(preset_mesh("tiny"), _band_layers(), boundary="absorbing", subcycling="auto", threads=th)
            assert s._kblock.size - 1 == th and s.subcycling_plan is not None
            _run(s, 0, 150)
            out.append((s.u.copy(), s.v.copy(), s.energies()))
        ok = np.array_equal(out[0][0], out[1][0]) and np.array_equal(out[0][1], out[1][1]) and out[0][2] == out[1][2]
        print("IDENTICAL" if ok else "DIFFERENT")
    """)
    env = dict(os.environ, NUMBA_NUM_THREADS="2", PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.strip().endswith("IDENTICAL")


# ---------------------------------------------------------------------------
# far field, damping and the single-rate answer
# ---------------------------------------------------------------------------
def test_farfield_band_damped_matches_single_rate():
    """Far field (bottom and sides), band damping, a moving surface load on the small preset: the subcycled
    surface deflection and the synchronised displacement of a node in the coarse group stay within 0.5 % of
    the single-rate histories (peak-normalised), and the run is stable and balanced (energy bookkeeping within
    1 % of the largest energy: the far field is evaluated once per coarse cycle)."""
    m = preset_mesh("small")  # the far field's stiffness limits the tiny mesh's coarse step to 1.7 dt: no gain
    layers = _band_layers()
    hist = {}
    j, i = m.node_shape[1] // 2, m.node_shape[2] // 2
    for sc in ("off", "auto"):
        s = ExplicitSolver(m, layers, boundary="farfield", subcycling=sc, threads=1)
        top, deep = [], []
        for n in range(600):
            s.f_surface[...] = 0.0
            s.f_surface[j, i - 10 + (n // 30)] = -5e4 * min(1.0, n / 100)
            s.step(1)
            top.append(s.u[2, -1, j, i])
            deep.append(s.synchronized_u()[2, 2, j, i])
        hist[sc] = (np.array(top), np.array(deep), s)
    s1 = hist["auto"][2]
    assert s1.subcycling_plan is not None and s1.subcycling_plan.ratio[0] > 1
    for i in (0, 1):
        ref = hist["off"][i]
        assert np.abs(hist["auto"][i] - ref).max() < 0.005 * np.abs(ref).max()
    s1.check_health()
    assert abs(s1.energies()["balance_error_rel"]) < 0.01


def test_validation():
    """Bad options name the argument and the allowed values."""
    m = preset_mesh("tiny")
    with pytest.raises(ValueError, match="subcycling="):
        ExplicitSolver(m, table1_layers(), subcycling="on")
    with pytest.raises(ValueError, match="max_ratio="):
        ExplicitSolver(m, table1_layers(), subcycling="auto", max_ratio=0)
    from cosim.config import ScenarioError, load_builtin, override

    with pytest.raises(ScenarioError, match="solver.subcycling"):
        override(load_builtin("demo"), {"solver.subcycling": "sometimes"})
    with pytest.raises(ScenarioError, match="solver.max_ratio"):
        override(load_builtin("demo"), {"solver.max_ratio": 0})


# ---------------------------------------------------------------------------
# the coupled demo
# ---------------------------------------------------------------------------
def demo_probe_differences(tmp_path, max_ratio=4):
    """Run the built-in demo single-rate and subcycled; peak-normalised max difference of every probe history,
    the plan and the largest energy balance error of the subcycled run."""
    import xarray as xr

    from cosim.build import build_simulation
    from cosim.config import load_builtin, override
    from cosim.jobs import run_scenario

    base = load_builtin("demo")
    out = {}
    for sc in ("off", "auto"):
        scn = override(base, {"solver.subcycling": sc, "solver.max_ratio": max_ratio, "output.snapshot_times": []})
        run_scenario(scn, tmp_path / sc, progress=False)
        with xr.open_dataset(tmp_path / sc / "results.nc") as ds:
            out[sc] = ds.load()
    plan = build_simulation(override(base, {"solver.subcycling": "auto", "solver.max_ratio": max_ratio,
                                            "static.enabled": False})).pavement.subcycling_plan
    diffs = {}
    for p in base.probes:
        x, y = (np.asarray(out[k]["probe_" + p.name].values, float) for k in ("off", "auto"))
        diffs[p.name] = float(np.max(np.abs(y - x)) / np.max(np.abs(x)))
    bal = float(np.nanmax(np.abs(out["auto"].energy_balance_error_rel.values)))
    return diffs, plan, bal


@pytest.mark.slow
def test_coupled_demo_probes_match_single_rate(tmp_path):
    """The built-in demo (truck at 60 km/h, band damping, far field) subcycled (ratio 3 below the base) against
    the single-rate run: every probe history within 0.5 % (peak-normalised, the issue's tolerance) and the
    energy balance within 1 %."""
    diffs, plan, bal = demo_probe_differences(tmp_path)
    assert plan is not None and plan.ratio[0] > 1
    assert max(diffs.values()) < 0.005, diffs
    assert bal < 0.01


def test_probes_read_every_node_at_the_current_time():
    """Mid-cycle the coarse groups' planes of ``u`` hold the end of their step; the recorder's probes (and
    snapshots) read ``synchronized_u()``: a probe in the coarsest group equals the value interpolated back
    to the current time (exactly), not the raw ``u`` (which differs), and a surface probe reads ``u``."""
    from types import SimpleNamespace

    from cosim.build import ProbeRecorder, quantity_values
    from pavement.response import ProbeSet

    m = preset_mesh("tiny")
    layers = table1_layers()
    s = ExplicitSolver(m, layers, boundary="absorbing", subcycling="auto", threads=1)
    plan = s.subcycling_plan
    assert plan is not None and max(plan.ratio) > 1
    _run(s, 0, 101)
    while s.cycle_phase == 0:
        _run(s, 0, 1)
    x, y = float(m.x[m.x.size // 2]), float(m.y[m.y.size // 2])
    deep = SimpleNamespace(name="deep", quantity="uz", x=x, y=y, z=float(m.z[1]) + 1e-9, layer=None)
    top = SimpleNamespace(name="top", quantity="uz", x=x, y=y, z=0.0, layer=None)
    rec = ProbeRecorder(m, layers, [deep, top])
    got = rec.values(s)
    su = s.synchronized_u()
    assert su is not s.u and not np.array_equal(su, s.u)
    for p in (deep, top):
        ps = ProbeSet(m, layers, np.array([[p.x, p.y, p.z]]), analysis="dynamic")
        want = float(quantity_values(ps, su, s.v, ["uz"])[0, 0])
        raw = float(quantity_values(ps, s.u, s.v, ["uz"])[0, 0])
        assert got[p.name] == want
        if p is deep:
            assert raw != want
        else:
            assert raw == want
