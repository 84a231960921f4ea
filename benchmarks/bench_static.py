"""Time the static solver: assembly and solve of the Model 1 preset, optionally a ~1e6-element mesh.

Usage::

    python benchmarks/bench_static.py            # Model 1 preset (one rear tyre load)
    python benchmarks/bench_static.py --large    # also the Model 2 preset (~1.02e6 elements)

Prints the mesh size, assembly / AMG setup / solve times, CG iterations, the relative residual
and the peak resident memory of the process (``resource.getrusage``). The first solve in a
process also loads the cached numba kernels (a few seconds), so a warm-up solve on a tiny mesh
runs first.
"""

from __future__ import annotations

import argparse
import math
import resource
import time

import numpy as np

from pavement.contact import Patches, patch_weights, spread
from pavement.materials import table1_layers
from pavement.mesh import preset_mesh
from pavement.static import assemble_stiffness, solve_static


def _tyre_load(mesh, x: float, y: float) -> np.ndarray:
    F = 2.0 / 3.0 * 16000 * 9.81 / 4
    a = math.sqrt(F / (math.pi * 0.7e6))
    f = np.zeros(mesh.node_shape[1:])
    spread(patch_weights(mesh, Patches(x, y, 2 * a, 2 * a, "ellipse")), [-F], f)
    return f


def _peak_gib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20


def bench(name: str, method: str = "auto") -> dict:
    mesh = preset_mesh(name)
    layers = table1_layers()
    (x0, x1), _, _ = mesh.bounds
    x_load = 0.0 if x0 < -0.5 < 0.5 < x1 else 0.5 * (x0 + x1)  # Model 1: under the rear axle
    f = _tyre_load(mesh, x_load, 0.95)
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--large", action="store_true", help="also solve the ~1e6-element Model 2 preset")
    ap.add_argument("--method", default="auto", choices=["auto", "direct", "amg-cg"])
    args = ap.parse_args()
    # warm-up: load the numba caches
    tiny = preset_mesh("tiny")
    solve_static(tiny, table1_layers(), _tyre_load(tiny, 1.0, 0.5), method="amg-cg")
    solve_static(tiny, table1_layers(), _tyre_load(tiny, 1.0, 0.5), method="direct")
    bench("model1", args.method)
    if args.large:
        bench("model2", "amg-cg")


if __name__ == "__main__":
    main()
