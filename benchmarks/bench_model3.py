"""Model 3 as a scenario builds it: step cost, memory and the projected 12 s crossing, damping before/after.

Builds the paper's Model 3 (mesh preset ``model3``: 200 m x 10 m x 2.69 m,
644 000 elements, Table 1, absorbing boundary) with the EQ1168G1 truck at
60 km/h exactly as ``cosim run`` does (:func:`cosim.build.build_simulation`),
then times ``--steps`` coupled explicit steps (:meth:`cosim.master.Coupling.step`:
exchange + truck + pavement) for each damping, in ONE process, in interleaved
rounds (every case sees the same machine load):

* ``band``     the default: 2 % over 2-100 Hz by 3 relaxation mechanisms per
               layer (:mod:`pavement.damping`), histories in single precision;
* ``rayleigh`` the former default, 2 % Rayleigh damping exact at 2 and 100 Hz
               (its ``beta K`` term shortens the stable step ~5x);
* ``none``     undamped, for the cost of the damping itself;
* ``band_global`` the default damping with ``solver.dt_estimate = "global"``
               (the mesh's own highest frequency instead of the element bound);
* ``band_sc2``, ``band_sc4``, ``band_sc6`` the default damping with
               multi-time-stepping (``solver.subcycling = "auto"``, ``max_ratio`` 2, 4, 6);
* ``band_window``, ``band_sc4_window`` the default damping (without, with
               subcycling ``max_ratio`` 4) on a moving active window 10 m ahead of the
               front axle and 12 m behind the rear one (``[solver.window]``,
               :mod:`pavement.window`): only its elements are stepped.

Element-steps/s count the work actually done: with subcycling a fine step
computes ``plan.cost`` of the ``nz`` element slabs (each coarse slab once per
its group's step), so it is ``elements x cost / nz`` element-steps, with a window
of the window's elements. Bytes per element are per element of the full model.

For each it prints the time step, wall time, coupled steps/s, pavement
element-steps/s, the time split, the bytes per element (the solver's arrays;
every NumPy array the built simulation holds, traced by :mod:`tracemalloc`;
and the process's peak RSS, which includes Python, numba/LLVM and Exudyn)
and the projected wall time of the 12 s crossing (200 m at 60 km/h) =
12 s / dt x the measured wall time per coupled step. The runs start from the
truck's rigid-road wheel loads on an undeformed pavement (no static state):
the cost of a step does not depend on it. The machine is shared: the load
average is printed after each round, the per-round ratios with the summary.

``--full`` instead runs the whole crossing with the default damping through
:func:`cosim.jobs.run_scenario` (static initial state, results file, probes):
the front axle from x = 0 (the rear axle on a rigid approach) to the end of
the mesh, about 12 s of simulated time; hours of wall time on 2 cores.

Usage::

    python benchmarks/bench_model3.py [--steps 300] [--rounds 5] [--threads 0] [--cases band,rayleigh,none,band_global]
    python benchmarks/bench_model3.py --cases band,band_window,band_sc4,band_sc4_window
    python benchmarks/bench_model3.py --full --out model3-run [--window 5.5,5.5]
"""

from __future__ import annotations

import argparse
import gc
import math
import os
import resource
import sys
import time
import tracemalloc
from pathlib import Path


sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_coupled import start_from_wheel_loads  # noqa: E402
from cosim.build import build_simulation  # noqa: E402
from cosim.config import load_builtin, override  # noqa: E402

SPEED_KMH = 60.0
CROSSING_S = 200.0 / (SPEED_KMH / 3.6)  # the truck crossing the 200 m Model 3 [s]
CASES = {
    "band": {"pavement.damping": "band"},
    "band_global": {"pavement.damping": "band", "solver.dt_estimate": "global"},
    "rayleigh": {"pavement.damping": "rayleigh"},
    "none": {"pavement.damping_ratio": 0.0},
    "band_sc2": {"pavement.damping": "band", "solver.subcycling": "auto", "solver.max_ratio": 2},
    "band_sc4": {"pavement.damping": "band", "solver.subcycling": "auto", "solver.max_ratio": 4},
    "band_sc6": {"pavement.damping": "band", "solver.subcycling": "auto", "solver.max_ratio": 6},
    "band_window": {"pavement.damping": "band", "solver.window": {"ahead": 10.0, "behind": 12.0}},
    "band_sc4_window": {"pavement.damping": "band", "solver.subcycling": "auto", "solver.max_ratio": 4,
                        "solver.window": {"ahead": 10.0, "behind": 12.0}},
}


def model3_scenario(threads: int, changes: dict, full: bool = False):
    """The demo scenario on the ``model3`` mesh (no static state unless ``full``)."""
    base = {"solver.threads": threads, "pavement.mesh": {"preset": "model3"}, "output.snapshot_times": []}
    if full:
        wheelbase, margin = 5.6, 0.35  # front axle to rear axle [m]; patch half-length + clearance at the far end
        base.update({"run.x_start": 0.0, "run.approach": wheelbase + 1.0,
                     "run.duration": (200.0 - margin) / (SPEED_KMH / 3.6), "checkpoint.every": 200_000})
    else:
        base["static.enabled"] = False
    base.update(changes)
    return override(load_builtin("demo"), base)


def _load() -> str:
    return "/".join(f"{x:.2f}" for x in os.getloadavg())


def warm_up(name: str, threads: int) -> None:
    """Imports and compiled kernels of a case, on the small mesh: kept out of the traced memory and the timing."""
    changes = {k: v for k, v in CASES[name].items() if k != "solver.window"}  # the small mesh is shorter than a window
    scn = override(model3_scenario(threads, changes), {"pavement.mesh": {"preset": "small"}, "run.duration": 0.1})
    start_from_wheel_loads(build_simulation(scn), 3)


def build_case(name: str, threads: int, warmup: int):
    """Build a case as a scenario does (memory traced), start it from the wheel loads, take ``warmup`` steps."""
    warm_up(name, threads)
    scn = model3_scenario(threads, CASES[name])
    gc.collect()
    tracemalloc.start()
    t0 = time.perf_counter()
    sim = build_simulation(scn)
    build_s = time.perf_counter() - t0
    traced, traced_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    c = start_from_wheel_loads(sim, warmup)
    n_el = sim.mesh.n_elements
    solver = getattr(sim.pavement, "solver", sim.pavement)  # a moving window's own solver
    info = {
        "name": name, "elements": n_el, "stepped": solver.mesh.n_elements, "dt": sim.dt, "threads": sim.pavement.threads, "build_s": build_s,
        "solver_B": sim.pavement.memory_bytes() / n_el, "traced_B": traced / n_el, "traced_peak_B": traced_peak / n_el,
        "rss_MiB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "fused": None if sim.pavement.viscoelastic is None else sim.pavement.viscoelastic.describe(),
        "plan": sim.pavement.subcycling_plan, "nz": sim.mesh.shape[0],
        "steps": 0, "wall_s": 0.0, "rounds": [], "timers": {k: 0.0 for k in c.timers},
    }
    return sim, info


def time_round(sim, info: dict, steps: int) -> None:
    """``steps`` coupled steps of one case; wall time and the coupling's timers added to ``info``."""
    c = sim.coupling
    t_before = dict(c.timers)
    t0 = time.perf_counter()
    for _ in range(steps):
        c.step()
    wall = time.perf_counter() - t0
    for k in c.timers:
        info["timers"][k] += c.timers[k] - t_before[k]
    info["steps"] += steps
    info["wall_s"] += wall
    info["rounds"].append(wall / steps)


def finish(sim, info: dict) -> dict:
    sim.pavement.check_health()
    n_el = info["elements"]
    tm = info["timers"]
    info["per_step_s"] = info["wall_s"] / info["steps"]
    st = info["stepped"]
    work = st if info["plan"] is None else st * info["plan"].cost / info["nz"]  # element-steps per fine step
    info["work_per_step"] = work
    info["element_steps_per_s"] = work * info["steps"] / tm["pavement"]
    info["coupled_element_steps_per_s"] = work * info["steps"] / info["wall_s"]
    info["crossing_steps"] = math.ceil(CROSSING_S / info["dt"])
    info["projection_s"] = info["crossing_steps"] * info["per_step_s"]
    info["best_projection_s"] = info["crossing_steps"] * min(info["rounds"])
    return info


def report(m: dict) -> None:
    tm = m["timers"]
    tot = m["wall_s"]
    print(f"\n[{m['name']}] {m['elements']} elements ({m['stepped']} stepped, {m['work_per_step']:.0f} element-steps "
          f"per step), dt = {m['dt']:.4g} s, {m['threads']} thread(s), build {m['build_s']:.1f} s; "
          f"{m['fused'] or 'no branch histories'}")
    if m["plan"] is not None:
        p = m["plan"]
        print(f"  subcycling: groups from node planes {p.first_plane}, steps {p.ratio} x dt, slabs {p.slabs}: "
              f"{p.cost:.2f} of {m['nz']} slabs per step (x{m['nz'] / p.cost:.2f} fewer element-steps)")
    print(f"  {m['steps']} coupled steps in {len(m['rounds'])} rounds: {tot:.2f} s wall = {1e3 * m['per_step_s']:.2f} ms/step"
          f" (rounds {', '.join(f'{1e3 * r:.1f}' for r in m['rounds'])} ms)")
    print(f"  pavement {m['element_steps_per_s'] / 1e6:.1f} M element-steps/s; coupled step "
          f"{m['coupled_element_steps_per_s'] / 1e6:.1f} M element-steps/s; split "
          + ", ".join(f"{k} {100 * v / tot:.1f} %" for k, v in tm.items())
          + f", Python loop {100 * (tot - sum(tm.values())) / tot:.1f} %")
    print(f"  memory: solver arrays {m['solver_B']:.0f} B/element; all arrays of the built simulation "
          f"{m['traced_B']:.0f} B/element (build peak {m['traced_peak_B']:.0f}); process peak RSS {m['rss_MiB']:.0f} MiB")
    print(f"  projection: {CROSSING_S:.1f} s / dt = {m['crossing_steps']} steps x {1e3 * m['per_step_s']:.2f} ms"
          f" = {m['projection_s'] / 60:.1f} min ({m['projection_s'] / 3600:.2f} h); at the best round "
          f"{m['best_projection_s'] / 60:.1f} min")


def run_full(threads: int, out_dir: str, window: tuple[float, float] | None = None) -> int:
    from cosim.jobs import run_scenario

    changes = dict(CASES["band"])
    if window is not None:
        changes["solver.window"] = {"ahead": window[0], "behind": window[1]}
    scn = model3_scenario(threads, changes, full=True)
    where = "the whole mesh" if window is None else f"a moving window {window[0]:g} m ahead / {window[1]:g} m behind"
    print(f"full Model 3 crossing: {scn.duration_s:.2f} s simulated, default damping, {where}, {threads} thread(s), "
          f"load {_load()}", flush=True)
    t0 = time.perf_counter()
    summary = run_scenario(scn, out_dir)
    wall = time.perf_counter() - t0
    print(f"wall time {wall:.0f} s = {wall / 60:.1f} min; load {_load()}; peak RSS "
          f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB\n{summary}")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=300, help="timed coupled steps per case (default 300)")
    ap.add_argument("--warmup", type=int, default=20, help="untimed steps first (default 20)")
    ap.add_argument("--rounds", type=int, default=5, help="interleaved timing rounds over the cases (default 5)")
    ap.add_argument("--threads", type=int, default=0, help="pavement threads (0: all cores)")
    ap.add_argument("--cases", default="band,rayleigh,none,band_global,band_sc4",
                    help="comma-separated subset of " + ",".join(CASES))
    ap.add_argument("--full", action="store_true", help="run the whole crossing (default damping) instead")
    ap.add_argument("--out", default="model3-run", help="output folder of --full")
    ap.add_argument("--window", default=None, metavar="AHEAD,BEHIND",
                    help="--full on a moving active window [m] (solver.window), e.g. 5.5,5.5")
    a = ap.parse_args(argv)
    if a.full:
        win = None if a.window is None else tuple(float(x) for x in a.window.split(","))
        if win is not None and len(win) != 2:
            ap.error("--window takes AHEAD,BEHIND in metres, e.g. 5.5,5.5")
        return run_full(a.threads, a.out, win)
    cases = [c.strip() for c in a.cases.split(",") if c.strip()]
    bad = [c for c in cases if c not in CASES]
    if bad or a.steps < 1:
        raise SystemExit(f"--cases must name {sorted(CASES)} (got {bad}); --steps >= 1 (got {a.steps})")
    print(f"Model 3 benchmark: {os.cpu_count()} CPUs, load average {_load()}")
    built = {c: build_case(c, a.threads, a.warmup) for c in cases}
    # interleaved rounds: on a shared machine every case sees the same load
    per_round = max(1, a.steps // a.rounds)
    for r in range(a.rounds):
        for c in cases:
            time_round(*built[c], per_round)
        print(f"round {r + 1}/{a.rounds} done, load {_load()}", flush=True)
    res = {c: finish(*built[c]) for c in cases}
    for m in res.values():
        report(m)
    if "band" in res:
        b = res["band"]
        print("\nsummary (same process, same machine state as printed above):")
        for other in ("rayleigh", "none", "band_global", "band_sc2", "band_sc4", "band_sc6", "band_window",
                      "band_sc4_window"):
            if other in res:
                o = res[other]
                ratios = sorted(rb / ro for rb, ro in zip(b["rounds"], o["rounds"], strict=True))
                print(f"  band vs {other}: step cost x{b['per_step_s'] / o['per_step_s']:.3f} (coupled step; per round"
                      f" median x{ratios[len(ratios) // 2]:.3f}, range {ratios[0]:.3f}-{ratios[-1]:.3f}), "
                      f"x{o['element_steps_per_s'] / b['element_steps_per_s']:.3f} (pavement step); dt x"
                      f"{b['dt'] / o['dt']:.3f}; crossing {b['projection_s'] / 60:.1f} min vs {o['projection_s'] / 60:.1f} min"
                      f" (other / band x{o['projection_s'] / b['projection_s']:.2f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
