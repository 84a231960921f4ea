"""Time the static solver: assembly, setup and solves of the Model 1 preset, optionally a ~1e6-element mesh.

Usage::

    python benchmarks/bench_static.py                    # Model 1 preset (one rear tyre load)
    python benchmarks/bench_static.py --reuse            # + setup vs per-solve time of a StaticSolver
                                                         #   and the coupled static start before/after
    python benchmarks/bench_static.py --preset small --reuse   # the same on a smaller mesh (quicker)
    python benchmarks/bench_static.py --large            # also the Model 2 preset (~1.02e6 elements)

Timings on a shared machine vary with its load, and with ``--smoother auto`` (the default, as in
production) each setup times the colour and the lexicographic fine-level sweep and keeps the faster
at that moment (they differ 2-3x per iteration and slightly in iterations); ``--smoother
lexicographic`` (or ``colour``) fixes it for like-for-like comparisons, ``--repeat`` alternates the
coupled-start variants.

Prints the mesh size, assembly / AMG setup / solve times, CG iterations, the relative residual
and the peak resident memory of the process (``resource.getrusage``). The first solve in a
process also loads the cached numba kernels (a few seconds), so a warm-up solve on a tiny mesh
runs first.

``--reuse`` adds:

* one :class:`pavement.static.StaticSolver`: assembly, setup, and per-solve times of a cold solve
  of the tyre load, a cold solve of a second load (the tyre moved 1 m), and a warm-started solve
  of the tyre load 0.1 % heavier (what a coupled static iteration does);
* the coupled static start of a run (``Coupling.static_equilibrium``, the EQ1168G1 truck of the
  demo scenario parked on this mesh, dynamic moduli): "before" with a fresh ``solve_static`` per
  call (assembly and setup every time), "after" with ``cosim.build.static_solver`` (one setup,
  warm starts), and the largest differences of their results.
"""

from __future__ import annotations

import argparse
import math
import resource
import time

import numpy as np

from pavement import amg
from pavement.contact import Patches, patch_weights, spread
from pavement.materials import table1_layers
from pavement.mesh import preset_mesh
from pavement.static import StaticSolver, assemble_stiffness, solve_static

WHEELBASE = 5.6  # EQ1168G1, front axle to rear axle [m]


def _tyre_load(mesh, x: float, y: float, scale: float = 1.0) -> np.ndarray:
    F = 2.0 / 3.0 * 16000 * 9.81 / 4 * scale
    a = math.sqrt(F / (math.pi * 0.7e6))
    f = np.zeros(mesh.node_shape[1:])
    spread(patch_weights(mesh, Patches(x, y, 2 * a, 2 * a, "ellipse")), [-F], f)
    return f


def _peak_gib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20


def _load_x(mesh) -> float:
    (x0, x1), _, _ = mesh.bounds
    return 0.0 if x0 < -0.5 < 0.5 < x1 else 0.5 * (x0 + x1)  # Model 1: under the rear axle


def bench(name: str, method: str = "auto") -> dict:
    mesh = preset_mesh(name)
    layers = table1_layers()
    f = _tyre_load(mesh, _load_x(mesh), 0.95)
    t = time.perf_counter()
    K = assemble_stiffness(mesh, layers)
    t_csr = time.perf_counter() - t
    nnz = K.nnz
    del K
    t = time.perf_counter()
    res = solve_static(mesh, layers, f, method=method)
    t_all = time.perf_counter() - t
    info = res.info
    w = -res.u[2, -1].min()
    print(
        f"{name}: {mesh.n_elements} elements, {info['n_dofs']} dofs, K nnz {nnz:.3e} | "
        f"component-major CSR assembly {t_csr:.2f} s | solve_static ({info['method']}): "
        f"assemble {info['t_assemble']:.2f} s, setup {info['t_setup']:.2f} s, solve {info['t_solve']:.2f} s, "
        f"total {t_all:.2f} s, {info['iterations']} iterations, residual {info['residual']:.1e} | "
        f"max deflection {w * 1e3:.4f} mm | memory estimate {info['mem_estimate'] / 2**30:.2f} GiB, "
        f"peak RSS so far {_peak_gib():.2f} GiB",
        flush=True,
    )
    return info


def bench_reuse(name: str, method: str = "auto") -> dict:
    """Setup vs per-solve time of one StaticSolver on preset ``name``."""
    mesh = preset_mesh(name)
    x = _load_x(mesh)
    t = time.perf_counter()
    solver = StaticSolver(mesh, table1_layers(), method=method)
    solver.setup()
    t_ready = time.perf_counter() - t
    rows = []

    def timed(label, f, x0=None):
        t = time.perf_counter()
        r = solver.solve(f, x0=x0)
        rows.append((label, time.perf_counter() - t, r.info["iterations"]))
        return r

    first = timed("tyre load, cold", _tyre_load(mesh, x, 0.95))
    timed("tyre moved 1 m, cold", _tyre_load(mesh, x + 1.0, 0.95))
    timed("tyre load +0.1 %, warm start", _tyre_load(mesh, x, 0.95, 1.001), x0=first.u)
    print(f"{name} StaticSolver ({solver.method}): assembly {solver.t_assemble:.2f} s, setup {solver.t_setup:.2f} s "
          f"(ready after {t_ready:.2f} s); per solve: "
          + "; ".join(f"{lab} {dt:.2f} s ({it} iterations)" for lab, dt, it in rows), flush=True)
    return {"t_assemble": solver.t_assemble, "t_setup": solver.t_setup, "solves": rows}


def bench_coupled_start(name: str, repeat: int = 1) -> dict:
    """The coupled static start of a run on preset ``name``: fresh solve_static per call vs one StaticSolver.

    The two variants alternate ``repeat`` times; the fastest of each is reported.
    """
    from cosim.build import build_simulation
    from cosim.config import load_builtin, override
    from cosim.build import static_solver

    mesh = preset_mesh(name)
    (x0, x1), _, _ = mesh.bounds
    # Model 1 is graded fine under the parked truck: front axle at x = 5.6 m, rear axle at 0
    x_start = 5.6 if name == "model1" else 0.5 * (x0 + x1) + 0.5 * WHEELBASE
    scn = override(load_builtin("demo"), {"pavement.mesh": {"preset": name}, "run.x_start": x_start, "run.duration": 1e-3,
                                          "output.snapshot_times": []})

    def fresh(sim, log):
        def solve(f):
            r = solve_static(sim.mesh, sim.layers, f, boundary="table2", analysis="dynamic",
                             formulation=sim.scenario.solver.formulation)
            log.append(r.info["iterations"])
            return r.u, r.reactions
        return solve

    def reused(sim, log):
        inner = static_solver(sim, "dynamic")
        solver_solve = inner.solver.solve

        def logged(f, x0=None):
            r = solver_solve(f, x0=x0)
            log.append(r.info["iterations"])
            return r
        inner.solver.solve = logged  # record the iterations of each solve
        return inner

    out: dict = {}
    for _ in range(repeat):
        for label, make in (("before", fresh), ("after", reused)):
            sim = build_simulation(scn)
            log: list = []
            t = time.perf_counter()
            res = sim.coupling.static_equilibrium(make(sim, log), tol=scn.static.tolerance, max_iterations=scn.static.max_iterations)
            dt = time.perf_counter() - t
            if label not in out or dt < out[label][0]:
                out[label] = (dt, log, res)
            del sim
    (tb, nb, rb), (ta, na, ra) = out["before"], out["after"]
    du = np.abs(ra.u - rb.u).max() / np.abs(rb.u).max()
    df = np.abs(ra.forces - rb.forces).max() / np.abs(rb.forces).max()
    print(f"{name} coupled static start ({mesh.n_elements} elements, {len(nb)} solves, {rb.iterations} coupling iterations): "
          f"best of {repeat}: before (solve_static per call) {tb:.1f} s (CG iterations {nb}), "
          f"after (one StaticSolver, warm starts) {ta:.1f} s (CG iterations {na}; {tb / ta:.2f}x faster) | "
          f"max |u_after - u_before| / max|u| {du:.1e}, contact forces {df:.1e} relative", flush=True)
    return {"before_s": tb, "after_s": ta, "iterations_before": nb, "iterations_after": na, "du": du, "df": df}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="model1", help="mesh preset of the main benchmark (default model1)")
    ap.add_argument("--large", action="store_true", help="also solve the ~1e6-element Model 2 preset")
    ap.add_argument("--method", default="auto", choices=["auto", "direct", "amg-cg"])
    ap.add_argument("--reuse", action="store_true",
                    help="also time a reusable StaticSolver (setup vs per solve) and the coupled static start before/after")
    ap.add_argument("--smoother", default="auto", choices=["auto", "colour", "lexicographic"],
                    help="fine-level Gauss-Seidel order (auto: timed at each setup; fix it for like-for-like timings)")
    ap.add_argument("--repeat", type=int, default=1, help="alternate the coupled-start variants this many times (best reported)")
    args = ap.parse_args()
    amg.FINE_SMOOTHER = args.smoother
    # warm-up: load the numba caches
    tiny = preset_mesh("tiny")
    solve_static(tiny, table1_layers(), _tyre_load(tiny, 1.0, 0.5), method="amg-cg")
    solve_static(tiny, table1_layers(), _tyre_load(tiny, 1.0, 0.5), method="direct")
    bench(args.preset, args.method)
    if args.reuse:
        bench_reuse(args.preset, args.method)
        bench_coupled_start(args.preset, args.repeat)
    if args.large:
        bench("model2", "amg-cg")


if __name__ == "__main__":
    main()
