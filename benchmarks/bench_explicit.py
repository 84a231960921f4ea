"""Benchmark of the explicit solver: element-steps per second, memory, NumPy baseline.

Usage::

    python benchmarks/bench_explicit.py            # full run (3 meshes, a few minutes)
    python benchmarks/bench_explicit.py --quick    # short run

Element-steps/s = elements x steps / wall seconds of ``ExplicitSolver.step``
(internal forces + central-difference update + boundaries + damping, with and
without energy tracking), best of several repeats. The NumPy baseline is the
same closed-form kernel vectorised over all elements
(:func:`pavement.kernels.internal_forces_numpy`) plus a vectorised update,
measured in the same run on the same mesh. The viscoelastic line runs the
same mesh with the asphalt of :func:`pavement.materials.table1_viscoelastic_layers`
(3 Prony terms; Maxwell branch forces of the asphalt slabs each step) and
prints its ratio to the elastic run of the same settings. The machine is
shared: the load average is printed with the results.

Before/after comparison (``--baseline REF``): the step of this tree and of the
commit ``REF`` (exported once with ``git archive`` into ``--baseline-dir``), side
by side in one run: ``--rounds`` rounds, each one child process per tree in
alternating order (so a change of the machine's load hits both). Each child
builds the 80 x 40 x 54 box once per case (fixed boundary, energy off; absorbing
boundary, energy on; the viscoelastic asphalt; band damping with subcycling),
takes ``--steps`` steps per batch (5 batches) and times the internal-force pass
alone (:meth:`ExplicitSolver.internal_forces`: the element kernel over every
slab, no update). It also hashes the final state, so the table says whether
both trees computed the same bits. The minimum over batches is the robust
estimate of a cost on a loaded machine (load only adds time); the median is
printed beside it. The first round (numba compiling into each tree's cache) is
not counted.

Usage: ``python benchmarks/bench_explicit.py --baseline 133ad84 [--rounds 5] [--steps 20] [--threads 1]``
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from pavement import kernels as K  # noqa: E402
from pavement import runtime  # noqa: E402
from pavement.explicit import ExplicitSolver  # noqa: E402
from pavement.materials import table1_layers, table1_viscoelastic_layers  # noqa: E402
from pavement.mesh import LayeredMesh, layered_mesh, preset_mesh  # noqa: E402
from tree_compare import export_tree, run_child  # noqa: E402

NAMES = ("asphalt", "base", "subbase", "subgrade")


def box_80x40x54() -> LayeredMesh:
    """PERFORMANCE.md's box: 80 x 40 x 54 bricks of 0.05 m, Table 1 layers, 2.7 m deep."""
    z = np.linspace(-2.7, 0.0, 55)
    zc = 0.5 * (z[1:] + z[:-1])
    tops = np.array([0.0, -0.15, -0.49, -0.69])
    sl = np.clip(np.searchsorted(-tops, -zc) - 1, 0, 3).astype(np.int64)
    return LayeredMesh(x=np.linspace(0.0, 4.0, 81), y=np.linspace(-1.0, 1.0, 41), z=z, slab_layer=sl, layer_names=NAMES)


def graded_170k() -> LayeredMesh:
    """Graded 10 m x 4 m x 2.69 m box, 0.05 m in the wheel paths (~1.5e5 elements)."""
    return layered_mesh(10.0, 4.0, (0.15, 0.34, 0.2, 2.0), NAMES, h_fine=0.05, h_max=0.4, growth=1.25,
                        fine_y=[(-1.3, -0.6), (0.6, 1.3)])


def graded_1m() -> LayeredMesh:
    """The ``model2`` preset (80 m x 5 m, ~1.0e6 elements)."""
    return preset_mesh("model2")


def _patch_load(s: ExplicitSolver) -> None:
    nnz, nny, nnx = s.mesh.node_shape
    s.f_surface[nny // 2 - 2:nny // 2 + 2, nnx // 2 - 2:nnx // 2 + 2] = -0.7e6 * 0.05 * 0.05


def time_solver(mesh, threads, track, steps, repeats, boundary="fixed", layers=None):
    layers = table1_layers()[:4] if layers is None else layers
    s = ExplicitSolver(mesh, layers, boundary=boundary, threads=threads, track_energy=track)
    _patch_load(s)
    s.step(2)  # compile / warm up
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        s.step(steps)
        best = min(best, time.perf_counter() - t0)
    return mesh.n_elements * steps / best, s.memory_bytes() / mesh.n_elements, s


class NumpyReference:
    """Central difference with the NumPy kernel: fixed boundaries by masks, no damping."""

    def __init__(self, s: ExplicitSolver):
        self.s = s
        self.u = np.zeros_like(s.u)
        self.v = np.zeros_like(s.v)
        self.free = s._boundary_field(0)
        m = s._mz[:, None, None] * s._mxy.reshape(s.u.shape[2:])[None]
        self.dt_m = s.dt / m
        self.f_ext = np.zeros_like(s.u)
        self.f_ext[2, -1] = s.f_surface
        self.mesh = s.mesh

    def forces(self):
        return K.internal_forces_numpy(self.u, self.mesh.dx, self.mesh.dy, self.mesh.dz, self.s._lam, self.s._mu)

    def step(self, n):
        for _ in range(n):
            f = self.forces()
            self.v += self.dt_m * (self.f_ext - f)
            self.v *= self.free
            self.u += self.s.dt * self.v


def time_numpy(s: ExplicitSolver, steps: int, repeats: int):
    ref = NumpyReference(s)
    ref.step(1)
    best_step = best_force = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        ref.step(steps)
        best_step = min(best_step, time.perf_counter() - t0)
        t0 = time.perf_counter()
        for _ in range(steps):
            ref.forces()
        best_force = min(best_force, time.perf_counter() - t0)
    n = s.mesh.n_elements
    return n * steps / best_step, n * steps / best_force


def time_numba_forces(s: ExplicitSolver, steps: int, repeats: int):
    u = np.random.default_rng(0).standard_normal(s.u.shape) * 1e-6
    out = np.empty_like(u)
    s.internal_forces(u, out=out)
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(steps):
            s.internal_forces(u, out=out)
        best = min(best, time.perf_counter() - t0)
    return s.mesh.n_elements * steps / best


#: one measurement in a child process, with only the API both trees share (ExplicitSolver, step, internal_forces)
_CHILD = """
import hashlib, json, sys, time
sys.path.insert(0, {tree!r})
import numpy as np
from cosim.config import load_builtin
from pavement.explicit import ExplicitSolver
from pavement.materials import table1_layers, table1_viscoelastic_layers
from pavement.mesh import LayeredMesh
z = np.linspace(-2.7, 0.0, 55)
zc = 0.5 * (z[1:] + z[:-1])
sl = np.clip(np.searchsorted(-np.array([0.0, -0.15, -0.49, -0.69]), -zc) - 1, 0, 3).astype(np.int64)
mesh = LayeredMesh(x=np.linspace(0.0, 4.0, 81), y=np.linspace(-1.0, 1.0, 41), z=z, slab_layer=sl,
                   layer_names=("asphalt", "base", "subbase", "subgrade"))
cases = {{"fixed": (table1_layers()[:4], "fixed", False, "off"),
          "absorbing+energy": (table1_layers()[:4], "absorbing", True, "off"),
          "viscoelastic": (table1_viscoelastic_layers()[:4], "absorbing", True, "off"),
          "band (subcycling auto)": (load_builtin("demo").pavement.build_layers(), "absorbing", True, "auto")}}
out = {{}}
for name, (layers, boundary, track, sc) in cases.items():
    s = ExplicitSolver(mesh, layers, boundary=boundary, threads={threads}, track_energy=track, subcycling=sc)
    nnz, nny, nnx = mesh.node_shape
    s.f_surface[nny // 2 - 2:nny // 2 + 2, nnx // 2 - 2:nnx // 2 + 2] = -0.7e6 * 0.05 * 0.05
    s.step(2)
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        s.step({steps})
        times.append((time.perf_counter() - t0) / {steps})
    m = hashlib.sha256(s.u.tobytes() + s.v.tobytes()).hexdigest()[:12]
    out[name] = {{"step": times, "hash": m}}
u = np.random.default_rng(0).standard_normal(s.u.shape) * 1e-6
f = np.empty_like(u)
s.internal_forces(u, out=f)
times = []
for _ in range(5):
    t0 = time.perf_counter()
    for _ in range({steps}):
        s.internal_forces(u, out=f)
    times.append((time.perf_counter() - t0) / {steps})
out["internal forces"] = {{"step": times, "hash": hashlib.sha256(f.tobytes()).hexdigest()[:12]}}
print("RESULT " + json.dumps({{"cases": out, "elements": mesh.n_elements}}))
"""


def measure_tree(tree: Path, steps: int, threads: int) -> dict:
    """Per-step times [s] of 5 batches of ``steps`` steps per case with the code of ``tree`` (a child process)."""
    return run_child(tree, _CHILD.format(tree=str(tree), threads=threads, steps=steps))


def compare(ref: str, base_dir: Path, rounds: int, steps: int, threads: int) -> dict:
    """Side-by-side timing of this tree and of commit ``ref``; prints and returns per case
    ``(min before, min after, median before, median after, same bits)``."""
    here = Path(__file__).resolve().parents[1]
    trees = {"before": export_tree(ref, base_dir), "after": here}
    data: dict[str, dict[str, list]] = {k: {} for k in trees}
    hashes: dict[str, dict[str, str]] = {k: {} for k in trees}
    print(f"load average {os.getloadavg()}, {os.cpu_count()} CPUs, {threads} thread(s); before = {ref} "
          f"({trees['before']}), after = {here}")
    for r in range(rounds + 1):
        order = ("before", "after") if r % 2 == 0 else ("after", "before")
        for name in order:
            m = measure_tree(trees[name], steps, threads)
            tag = "warm-up (not counted)" if r == 0 else f"round {r}"
            print(f"  {tag:22s} {name:6s}: " + ", ".join(f"{c} {1e3 * min(v['step']):.2f} ms" for c, v in m["cases"].items())
                  + f"  (load {os.getloadavg()[0]:.2f})", flush=True)
            for c, v in m["cases"].items():
                hashes[name][c] = v["hash"]
                if r > 0:
                    data[name].setdefault(c, []).extend(v["step"])
    out = {}
    print(f"\nover {rounds} rounds x 5 batches ({steps} steps each, {m['elements']} elements, per step):")
    for c in data["before"]:
        b, a = data["before"][c], data["after"][c]
        same = hashes["before"][c] == hashes["after"][c]
        out[c] = (min(b), min(a), float(np.median(b)), float(np.median(a)), same)
        print(f"  {c:17s} min: before {1e3 * min(b):8.3f} ms, after {1e3 * min(a):8.3f} ms, after/before "
              f"{min(a) / min(b):6.3f};  median: before {1e3 * np.median(b):8.3f} ms, after {1e3 * np.median(a):8.3f} ms,"
              f" after/before {np.median(a) / np.median(b):6.3f};  same bits: {'yes' if same else 'NO'}")
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="short run: two meshes of ~1.7e5 elements, fewer steps")
    ap.add_argument("--baseline", default=None, help="git commit to compare with, side by side (e.g. 133ad84)")
    ap.add_argument("--baseline-dir", default="/tmp/vpcosim-baseline", help="where the baseline tree is exported")
    ap.add_argument("--rounds", type=int, default=5, help="rounds of the comparison (default 5)")
    ap.add_argument("--steps", type=int, default=20, help="steps per batch of the comparison (default 20)")
    ap.add_argument("--threads", type=int, default=1, help="threads of the comparison (default 1)")
    args = ap.parse_args(argv)
    if args.baseline:
        if args.rounds < 1 or args.steps < 1 or args.threads < 1:
            raise SystemExit(f"--rounds={args.rounds}, --steps={args.steps}, --threads={args.threads}: each must be >= 1")
        compare(args.baseline, Path(args.baseline_dir) / args.baseline, args.rounds, args.steps, args.threads)
        return
    steps, repeats = (20, 3) if args.quick else (50, 5)
    meshes = [("box 80x40x54", box_80x40x54()), ("graded 10x4 m", graded_170k())]
    if not args.quick:
        meshes.append(("graded model2", graded_1m()))
    maxthr = numba.config.NUMBA_NUM_THREADS
    print(f"numba {numba.__version__}, threading layer after first run below, {maxthr} threads available, "
          f"load average {os.getloadavg()[0]:.2f}")
    print(f"LLVM options: {' '.join(runtime.LLVM_OPTIONS)}")
    results = {}
    for name, mesh in meshes:
        nz, ny, nx = mesh.shape
        print(f"\n== {name}: {mesh.n_elements} elements (nx, ny, nz) = ({nx}, {ny}, {nz}); "
              f"estimate {ExplicitSolver.estimate_memory(mesh, 2) / mesh.n_elements:.0f} B/element")
        row = {}
        for threads in (1, 2) if maxthr >= 2 else (1,):
            for track in (False, True):
                rate, bpe, s = time_solver(mesh, threads, track, steps, repeats)
                row[(threads, track)] = rate
                print(f"  threads={threads} energy={'on ' if track else 'off'}  {rate / 1e6:7.1f} M element-steps/s"
                      f"   {bpe:5.0f} B/element   load {os.getloadavg()[0]:.2f}")
        for threads in (1, 2) if maxthr >= 2 else (1,):
            rate, bpe, sv = time_solver(mesh, threads, True, steps, repeats, layers=table1_viscoelastic_layers()[:4])
            ve = sv.viscoelastic
            print(f"  threads={threads} energy=on  viscoelastic asphalt ({ve.tau.size} terms, slabs {ve.ka}..{ve.kb - 1}"
                  f" of {nz}): {rate / 1e6:7.1f} M element-steps/s = {rate / row[(threads, True)]:.2f} x elastic"
                  f"   load {os.getloadavg()[0]:.2f}")
        fr = time_numba_forces(s, max(steps // 5, 2), repeats)
        nsteps_np = max(2, steps // 10)
        np_step, np_force = time_numpy(s, nsteps_np, 2 if args.quick else 3)
        best = max(row.values())
        print(f"  internal forces only (numba, {s.threads} threads): {fr / 1e6:.1f} M element-passes/s")
        print(f"  NumPy reference: step {np_step / 1e6:.2f} M/s, forces {np_force / 1e6:.2f} M/s;"
              f"  numba/NumPy: full step x{best / np_step:.0f}, forces x{fr / np_force:.0f}")
        results[name] = row
    print(f"\nthreading layer: {numba.threading_layer()}; peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB;"
          f" load average {os.getloadavg()[0]:.2f}")
    if "graded model2" in results and maxthr >= 2:
        r_small = max(results["graded 10x4 m"][(2, False)], results["box 80x40x54"][(2, False)])
        r_big = results["graded model2"][(2, False)]
        print(f"2 threads, 1e6 elements vs ~1.7e5: {r_big / r_small:.0%}")
    print(f"cache: explicit_steps hits {dict(K.explicit_steps.stats.cache_hits)!s:.80}")


if __name__ == "__main__":
    main()
