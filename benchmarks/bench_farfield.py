"""Cost of the far field (infinite elements): elements, explicit step, stable step, static solve.

Prints, in one run and on the same machine:

* explicit: the mesh as a scenario builds it with ``boundary = "farfield"`` (the preset plus the
  natural-soil extension) against the bare preset with dashpots (``boundary = "absorbing"``, no
  springs): elements, stable step, wall time per step (interleaved rounds, best of each), the far
  field's own share (its pre/post-step passes), and the cost of simulating one second relative to
  the dashpot model;
* static (``--static``): one solve of the whole truck's six loads with the infinite elements (mesh
  with extension) against the fixed Table 2 supports on the bare preset.

Usage::

    python benchmarks/bench_farfield.py                 # demo mesh, explicit only
    python benchmarks/bench_farfield.py --preset model3 --rounds 3
    python benchmarks/bench_farfield.py --preset model1 --static
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from cosim.config import load_builtin, override
from pavement.explicit import ExplicitSolver
from pavement.materials import table1_layers
from pavement.mesh import preset_mesh


def _explicit(preset: str, steps: int, rounds: int, threads: int | None) -> None:
    scn = override(load_builtin("demo"), {"pavement.mesh.preset": preset, "probes": []})
    m_ff = scn.pavement.build_mesh()
    m_ab = preset_mesh(preset)
    layers = table1_layers()
    t0 = time.perf_counter()
    ff = ExplicitSolver(m_ff, layers, boundary="farfield", track_energy=False, threads=threads)
    t_build = time.perf_counter() - t0
    ab = ExplicitSolver(m_ab, layers, boundary="absorbing", springs=False, track_energy=False, threads=threads)
    for s in (ff, ab):
        s.f_surface[s.f_surface.shape[0] // 2, s.f_surface.shape[1] // 2] = -1e4
        s.step(3)
    best = {"ff": np.inf, "ab": np.inf, "pre": np.inf}
    for _ in range(rounds):
        for key, s in (("ab", ab), ("ff", ff)):
            t = time.perf_counter()
            s.step(steps)
            best[key] = min(best[key], (time.perf_counter() - t) / steps)
        t = time.perf_counter()
        for _ in range(steps):
            ff._ff_pre()
        best["pre"] = min(best["pre"], (time.perf_counter() - t) / steps)
    c = ff._ffc
    print(f"preset {preset}: {m_ab.n_elements} elements bare, {m_ff.n_elements} with the soil extension "
          f"(+{100 * (m_ff.n_elements / m_ab.n_elements - 1):.1f} %); far field: {c.n_nodes} boundary nodes, "
          f"{c.n_coarse} coarse nodes, {c.n_cells} cells; build {t_build:.1f} s")
    print(f"  stable dt: dashpots {ab.stable_dt:.4e} s, far field {ff.stable_dt:.4e} s "
          f"(ratio {ff.stable_dt / ab.stable_dt:.3f})")
    print(f"  step: dashpots {1e3 * best['ab']:.3f} ms ({m_ab.n_elements / best['ab'] / 1e6:.1f} M element-steps/s), "
          f"far field {1e3 * best['ff']:.3f} ms ({m_ff.n_elements / best['ff'] / 1e6:.1f} M element-steps/s); "
          f"far-field pass {1e3 * best['pre']:.3f} ms = {100 * best['pre'] / best['ff']:.1f} % of its step")
    cost = (best["ff"] / ff.stable_dt) / (best["ab"] / ab.stable_dt)
    print(f"  wall time per simulated second: far field / dashpots = {cost:.3f}")


def _static(preset: str) -> None:
    from pavement.static import StaticSolver

    scn = override(load_builtin("demo"), {"pavement.mesh.preset": preset, "probes": []})
    layers = table1_layers()
    for name, mesh, boundary in (("fixed supports, bare preset", preset_mesh(preset), "table2"),
                                 ("infinite elements, with extension", scn.pavement.build_mesh(), "farfield")):
        f = np.zeros(mesh.node_shape[1:])
        j = mesh.y.size // 2
        for xi in (0.0, 5.6):
            i = int(np.argmin(np.abs(mesh.x - xi)))
            f[j - 5:j + 5, i] = -26160.0 / 5
        t = time.perf_counter()
        r = StaticSolver(mesh, layers, boundary=boundary).solve(f)
        print(f"static {preset} ({name}): {mesh.n_elements} elements, {r.info['method']}, {r.info['iterations']} "
              f"iterations, {time.perf_counter() - t:.1f} s (assemble {r.info['t_assemble']:.1f}, setup "
              f"{r.info['t_setup']:.1f}, solve {r.info['t_solve']:.1f})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="demo")
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--static", action="store_true", help="also time the static solve")
    a = ap.parse_args()
    _explicit(a.preset, a.steps, a.rounds, a.threads)
    if a.static:
        _static(a.preset)


if __name__ == "__main__":
    main()
