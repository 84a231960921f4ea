"""Throughput of the coupled solver (Exudyn truck + explicit pavement) and a projection to Model 3.

Runs the built-in demo scenario (EQ1168G1 at 60 km/h on the 16 m demo
pavement) for ``--steps`` coupled explicit steps, once with the scenario's
Rayleigh damping (2 % over 2-100 Hz: the stiffness-proportional beta term
lowers the stable step) and once without it, and prints

* coupled steps per second and pavement element-steps per second,
* the time split between pavement, vehicle and coupling (``Coupling.timers``),
* the vehicle + coupling overhead as a fraction of the pavement step,
* a projection of the paper's full Model 3 run (mesh preset ``model3``, the
  truck crossing the 200 m model at 60 km/h: 12 s of simulated time) with and
  without the beta damping: steps = 12 s / stable dt of ``model3`` (from
  :func:`pavement.explicit.stable_time_step` with the scenario's layers), wall
  time = steps x (elements / measured element-steps/s + measured overhead per step).

With ``--model3-steps M`` (default 200, 0 to skip) the coupled Model 3 mesh
itself is built and stepped ``M`` times for its own element rate.

Timings exclude recording (probes, results file) and the static initial
state: the runs start from the vehicle's rigid-road wheel loads on an
undeformed pavement, which does not change the cost of a step. The machines
are shared and noisy; the load average is printed.

With ``--mesh small`` the same scenario (0.1 s long) runs on that mesh
instead of ``demo``: the coupling and vehicle cost per step hardly depends
on the mesh, so small meshes show the overhead fraction at its worst.

Before/after comparison (``--baseline REF``): the coupled demo step and the
exchange cost of this tree and of the commit ``REF`` (exported once with ``git
archive`` into ``--baseline-dir``), measured side by side in one run: ``--rounds``
rounds, each one child process per tree in alternating order (so a change of the
machine's load hits both), each child building the scenario and timing
``--steps`` coupled steps after a warm-up. Medians and per-round ratios are
printed; the first round (numba compiling into each tree's cache) is not counted.

Usage: ``python benchmarks/bench_coupled.py [--steps 3000] [--threads 0] [--model3-steps 200] [--mesh demo]``
or ``python benchmarks/bench_coupled.py --baseline 41a103e [--rounds 5] [--steps 1000] [--mesh demo]``
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from cosim.build import build_simulation  # noqa: E402
from cosim.config import load_builtin, override  # noqa: E402
from pavement.explicit import stable_time_step  # noqa: E402
from pavement.mesh import preset_mesh  # noqa: E402
from tree_compare import export_tree, run_child  # noqa: E402

MODEL3_SECONDS = 200.0 / (60.0 / 3.6)  # the truck crossing the 200 m Model 3 at 60 km/h [s]


def scenario(damping_ratio: float | None, threads: int, mesh_preset: str = "demo"):
    """The demo scenario, optionally without Rayleigh damping / on another mesh preset (no static state)."""
    changes: dict = {"static.enabled": False, "solver.threads": threads, "pavement.mesh": {"preset": mesh_preset},
                     "pavement.damping": "rayleigh"}  # this benchmark's cases; band damping: bench_model3.py
    if damping_ratio is not None:
        changes["pavement.damping_ratio"] = damping_ratio
    if mesh_preset == "small":  # 8 m long: the front axle (x = 6 m at t = 0) leaves it after 0.11 s
        changes["run.duration"] = 0.1
        changes["output.snapshot_times"] = []
    return override(load_builtin("demo"), changes)


def start_from_wheel_loads(sim, warmup: int):
    """Start a built simulation from the vehicle's rigid-road wheel loads (no static state); ``warmup`` steps."""
    c = sim.coupling
    f = np.asarray(sim.vehicle.static_equilibrium(np.zeros(len(sim.vehicle.contact_names))), float)
    c.f_now[:] = f
    c.f_prev[:] = f
    for _ in range(warmup):
        c.step()
    return c


def measure(scn, steps: int, warmup: int = 50) -> dict:
    """Build the coupled simulation, take ``warmup`` steps, then time ``steps`` coupled steps."""
    t0 = time.perf_counter()
    sim = build_simulation(scn)
    build_s = time.perf_counter() - t0
    c = start_from_wheel_loads(sim, warmup)
    for k in c.timers:
        c.timers[k] = 0.0
    t0 = time.perf_counter()
    for _ in range(steps):
        c.step()
    wall = time.perf_counter() - t0
    tm = dict(c.timers)
    n_el = sim.mesh.n_elements
    overhead = tm["vehicle"] + tm["coupling"]
    return {
        "elements": n_el,
        "dt": sim.dt,
        "threads": sim.pavement.threads,
        "build_s": build_s,
        "steps": steps,
        "wall_s": wall,
        "timers_s": tm,
        "steps_per_s": steps / wall,
        "element_steps_per_s": n_el * steps / tm["pavement"],
        "overhead_per_step_s": overhead / steps,
        "overhead_fraction": overhead / tm["pavement"],
        "other_per_step_s": (wall - sum(tm.values())) / steps,
    }


def report(name: str, m: dict) -> None:
    tm = m["timers_s"]
    tot = sum(tm.values())
    print(f"\n{name}: {m['elements']} elements, dt = {m['dt']:.4g} s, {m['threads']} thread(s), {m['steps']} steps"
          f" (build {m['build_s']:.1f} s)")
    print(f"  coupled steps/s            {m['steps_per_s']:10.1f}   ({1e3 / m['steps_per_s']:.3f} ms/step)")
    print(f"  pavement element-steps/s   {m['element_steps_per_s'] / 1e6:10.2f} M")
    print("  time split                 " + ", ".join(f"{k} {v:.3f} s ({100 * v / tot:.1f} %)" for k, v in tm.items()))
    n, pav = m["steps"], tm["pavement"]
    print(f"  coupling (exchange)        {1e6 * tm['coupling'] / n:10.1f} us/step = "
          f"{100 * tm['coupling'] / pav:.1f} % of the pavement step (target < 5 %)")
    print(f"  vehicle (its own step)     {1e6 * tm['vehicle'] / n:10.1f} us/step = {100 * tm['vehicle'] / pav:.1f} %")
    print(f"  vehicle + coupling         {1e6 * m['overhead_per_step_s']:10.1f} us/step = "
          f"{100 * m['overhead_fraction']:.1f} % of the pavement step")
    print(f"  outside the timers         {1e6 * m['other_per_step_s']:10.1f} us/step (Python loop)")


#: one measurement in a child process, with only the API both trees share (build, step, exchange, timers)
_CHILD = """
import json, sys, time
sys.path.insert(0, {tree!r})
import numpy as np
from cosim.build import build_simulation
from cosim.config import load_builtin, override
scn = override(load_builtin("demo"), {{"static.enabled": False, "solver.threads": {threads},
                                      "pavement.mesh": {{"preset": {mesh!r}}}, "probes": [],
                                      "output.snapshot_times": []}})
sim = build_simulation(scn)
c = sim.coupling
f = np.asarray(sim.vehicle.static_equilibrium(np.zeros(len(sim.vehicle.contact_names))), float)
c.f_now[:] = f
c.f_prev[:] = f
for _ in range(50):
    c.step()
step, exch, pav, veh, alone = [], [], [], [], []
for _ in range({batches}):
    t0, e0, p0, v0 = time.perf_counter(), c.timers["coupling"], c.timers["pavement"], c.timers["vehicle"]
    for _ in range({steps}):
        c.step()
    step.append((time.perf_counter() - t0) / {steps})
    exch.append((c.timers["coupling"] - e0) / {steps})
    pav.append((c.timers["pavement"] - p0) / {steps})
    veh.append((c.timers["vehicle"] - v0) / {steps})
for _ in range({batches}):  # the exchange alone, warm: repeated at the same step
    t0 = time.perf_counter()
    for _ in range(1000):
        c._exchanged = None
        c.exchange()
    alone.append((time.perf_counter() - t0) / 1000)
print("RESULT " + json.dumps({{"step": step, "exchange": exch, "pavement": pav, "vehicle": veh, "exchange_alone": alone,
                               "elements": sim.mesh.n_elements}}))
"""


def measure_tree(tree: Path, steps: int, threads: int, mesh: str, batches: int = 5) -> dict:
    """Per-step times [s] of ``batches`` batches of ``steps`` coupled demo steps with the code of ``tree``
    (a child process): ``step`` (whole coupled step), ``exchange`` (its exchange, ``Coupling.timers``),
    ``exchange_alone`` (1000 exchanges repeated at one step, warm caches)."""
    return run_child(tree, _CHILD.format(tree=str(tree), threads=threads, mesh=mesh, steps=steps, batches=batches))


def compare(ref: str, base_dir: Path, rounds: int, steps: int, threads: int, mesh: str) -> dict:
    """Side-by-side timing of this tree and of commit ``ref``; prints and returns the minima and medians.

    On a loaded machine the minimum over batches is the robust estimate of a cost (load only adds
    time); the median is printed beside it.
    """
    here = Path(__file__).resolve().parents[1]
    base = export_tree(ref, base_dir)
    trees = {"before": base, "after": here}
    keys = ("step", "exchange", "exchange_alone", "pavement", "vehicle")
    data: dict[str, dict[str, list]] = {k: {q: [] for q in keys} for k in trees}
    print(f"load average {os.getloadavg()}, {os.cpu_count()} CPUs; before = {ref} ({base}), after = {here}")
    for r in range(rounds + 1):
        order = ("before", "after") if r % 2 == 0 else ("after", "before")
        for name in order:
            m = measure_tree(trees[name], steps, threads, mesh)
            tag = "warm-up (not counted)" if r == 0 else f"round {r}"
            print(f"  {tag:22s} {name:6s}: step min {1e6 * min(m['step']):8.1f} us, exchange min "
                  f"{1e6 * min(m['exchange']):6.2f} us, exchange alone min {1e6 * min(m['exchange_alone']):6.2f} us,"
                  f" pavement min {1e6 * min(m['pavement']):8.1f} us, vehicle min {1e6 * min(m['vehicle']):6.2f} us"
                  f"  (load {os.getloadavg()[0]:.2f})", flush=True)
            if r > 0:
                for k in data[name]:
                    data[name][k] += m[k]
    out = {}
    print(f"\nover {rounds} rounds x 5 batches ({steps} steps each, mesh {mesh}, {m['elements']} elements):")
    for key in keys:
        b, a = data["before"][key], data["after"][key]
        out[key] = (min(b), min(a), float(np.median(b)), float(np.median(a)))
        print(f"  {key:15s} min: before {1e6 * min(b):9.2f} us, after {1e6 * min(a):9.2f} us, after/before "
              f"{min(a) / min(b):6.3f};  median: before {1e6 * np.median(b):9.2f} us, after {1e6 * np.median(a):9.2f} us,"
              f" after/before {np.median(a) / np.median(b):6.3f}")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=3000, help="coupled steps per measurement (default 3000)")
    ap.add_argument("--threads", type=int, default=0, help="pavement threads (0: all cores)")
    ap.add_argument("--model3-steps", type=int, default=200, help="steps on the Model 3 mesh itself (0: skip)")
    ap.add_argument("--mesh", default="demo", help="mesh preset of the measured scenario (default demo)")
    ap.add_argument("--baseline", default=None, help="git commit to compare with, side by side (e.g. 41a103e)")
    ap.add_argument("--baseline-dir", default="/tmp/vpcosim-baseline", help="where the baseline tree is exported")
    ap.add_argument("--rounds", type=int, default=5, help="rounds of the comparison (default 5)")
    a = ap.parse_args(argv)
    if a.steps < 1:
        raise SystemExit(f"--steps={a.steps} must be >= 1")
    if a.baseline:
        if a.rounds < 1:
            raise SystemExit(f"--rounds={a.rounds} must be >= 1")
        compare(a.baseline, Path(a.baseline_dir) / a.baseline, a.rounds, a.steps, a.threads, a.mesh)
        return 0
    print(f"load average {os.getloadavg()}, {os.cpu_count()} CPUs")

    base = load_builtin("demo")
    cases = {"with Rayleigh beta (damping_ratio 0.02)": None, "without Rayleigh damping (damping_ratio 0)": 0.0}
    demo = {}
    for name, zeta in cases.items():
        demo[name] = measure(scenario(zeta, a.threads, a.mesh), a.steps)
        report(f"{a.mesh}, {name}", demo[name])

    m3 = {}
    if a.model3_steps > 0:
        for name, zeta in cases.items():
            m3[name] = measure(scenario(zeta, a.threads, "model3"), a.model3_steps, warmup=10)
            report(f"model3, {name}", m3[name])

    mesh3 = preset_mesh("model3")
    n3 = mesh3.n_elements
    print(f"\nprojection: Model 3 ({n3} elements), {MODEL3_SECONDS:.1f} s of simulated time (200 m at 60 km/h)")
    for name, zeta in cases.items():
        scn = scenario(zeta, a.threads)
        layers = scn.pavement.build_layers()
        dt3 = stable_time_step(mesh3, layers, safety=scn.solver.safety, formulation=scn.solver.formulation)
        steps3 = math.ceil(MODEL3_SECONDS / dt3)
        d = demo[name]
        rates = [(f"{a.mesh} rate", d["element_steps_per_s"], d["overhead_per_step_s"])]
        if name in m3:
            rates.append(("model3 rate", m3[name]["element_steps_per_s"], m3[name]["overhead_per_step_s"]))
            dt_solver = m3[name]["dt"]
            extra = f" (the solver's dt with the absorbing springs: {dt_solver:.4g} s -> {math.ceil(MODEL3_SECONDS / dt_solver)} steps)"
        else:
            extra = ""
        print(f"  {name}: stable dt {dt3:.4g} s -> {steps3} steps{extra}")
        for label, rate, ovh in rates:
            per_step = n3 / rate + ovh
            wall = steps3 * per_step
            print(f"    at the {label} ({rate / 1e6:.1f} M element-steps/s + {1e6 * ovh:.0f} us/step overhead):"
                  f" {wall:.0f} s = {wall / 3600:.2f} h")
    print(f"\n(threads: {demo[next(iter(cases))]['threads']}; base scenario damping_ratio {base.pavement.damping_ratio})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
