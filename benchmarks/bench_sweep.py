"""Cost of running studies on Dask: scheduling overhead per case, workers x threads, shipped studies.

Parts (``--part``, default ``overhead threads``):

``overhead``
    ``--cases`` tiny cases (the test study's coarse 2 310-element box, 0.01 s) on a LocalCluster of
    one worker x 1 thread, after a throwaway case has warmed the worker (imports, kernel cache);
    against the same cases run one after another in this process. Overhead per case = (study wall
    - sum of the alone walls) / cases; it includes the driver's validation, checksums, metrics and
    the summary. The cluster start-up and the first case's worker warm-up are printed apart.
``threads``
    ``--cases`` cases of the shipped speed study's 21 420-element mesh, ``--duration`` s each (static
    start + explicit steps), on 2 workers x 1 numba thread and on 1 worker x 2 threads, each after a
    warm-up case; wall time of the study and whether both summaries are identical.
``estimate``
    The full shipped studies' cost from a short run of one of their cases: measured static start and
    seconds per explicit step, times each case's step count (distance / speed / dt).
``reduced``
    The shipped studies on the coarse test mesh (2 310 elements) over their full distances: every
    case and the summary (``--out DIR/<study>``).

The machine is shared and noisy: the load average is printed with each part; compare variants of one
run only.

Usage: ``python benchmarks/bench_sweep.py [--part overhead threads estimate reduced] [--cases 6] [--out DIR]``
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim.config import override  # noqa: E402
from cosim.study import load_study, study_from_dict  # noqa: E402

#: the tests' coarse box (tests/test_sweep.py): 2 310 elements
TINY_MESH = {"preset": "demo", "width": 4.0, "x_range": [0.0, 13.0], "h_fine": 0.25, "h_max": 1.0, "h_surface": 0.15,
             "h_max_z": 1.0, "growth": 1.5, "fine_x": [[5.5, 7.5]]}


def load() -> str:
    return "load average %.2f %.2f %.2f (2 cores)" % os.getloadavg()


def study_with(name: str, changes: dict, axes: dict | None = None):
    """A shipped study with extra [set] changes (and optionally other axes), validated."""
    import tomllib
    from importlib import resources

    with resources.as_file(resources.files("cosim.scenarios") / "studies" / f"{name}.toml") as p:
        data = tomllib.loads(p.read_text())
    data["set"] = {**data.get("set", {}), **changes}
    if axes is not None:
        data["axes"] = axes
    return study_from_dict(data, source=f"{name} (modified)")


def part_overhead(args) -> dict:
    from cosim.jobs import run_scenario
    from cosim.sweep import run_study, start_local_cluster

    st = tiny_study_cases(args.cases)
    tmp = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    try:
        run_scenario(st.cases[0].scenario, tmp / "warm", progress=False)  # this process: imports, kernels
        alone = []
        for c in st.cases:
            t0 = time.perf_counter()
            run_scenario(c.scenario, tmp / "alone" / c.case_id, progress=False)
            alone.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        client, cluster = start_local_cluster(1, 1, None)
        t_start = time.perf_counter() - t0
        try:
            warm = tiny_study_cases(1, speed0=11.0)
            t0 = time.perf_counter()
            run_study(warm, tmp / "warm_study", client=client, progress=False)
            t_warm = time.perf_counter() - t0
            t0 = time.perf_counter()
            ds = run_study(st, tmp / "study", client=client, progress=False)
            t_study = time.perf_counter() - t0
            task = float(ds["wall_time"].sum())
            recs = [json.loads((tmp / "study" / "cases" / c.case_id / "case.json").read_text()) for c in st.cases]
            run_in_worker = sum(r["run_s"] for r in recs)
        finally:
            client.close()
            cluster.close()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    res = {"cases": len(st.cases), "alone_s": alone, "alone_mean_s": sum(alone) / len(alone), "cluster_start_s": t_start,
           "first_case_on_fresh_worker_s": t_warm, "study_s": t_study,
           "overhead_per_case_s": (t_study - sum(alone)) / len(alone), "task_sum_s": task,
           "scheduling_per_case_s": (t_study - task) / len(alone), "run_in_worker_sum_s": run_in_worker,
           "task_extras_per_case_s": (task - run_in_worker) / len(alone), "load": load()}
    print(f"[overhead] {load()}")
    print(f"  {len(alone)} tiny cases alone in this process: {sum(alone):.2f} s ({res['alone_mean_s']:.2f} s each)")
    print(f"  on 1 warm worker: {t_study:.2f} s -> overhead {res['overhead_per_case_s']:+.2f} s per case, of which"
          f" {res['scheduling_per_case_s']:.2f} s outside the task (the task: run + metrics + checksum, {task:.2f} s in all)")
    print(f"  of the task: the run itself {run_in_worker:.2f} s in all ({run_in_worker / len(alone):.2f} s per case,"
          f" alone {res['alone_mean_s']:.2f} s), metrics + checksum + records {res['task_extras_per_case_s']:.3f} s per case")
    print(f"  LocalCluster start {t_start:.1f} s; first case on a fresh worker {t_warm:.1f} s (imports, kernel cache)")
    return res


def tiny_study_cases(n: int, speed0: float = 20.0):
    """``n`` tiny cases (the tests' box, 0.01 s each) at speeds ``speed0, speed0 + 5, ...`` km/h."""
    sets = {"pavement.mesh": TINY_MESH, "pavement.damping_ratio": 0.0, "run.duration": 0.01, "run.x_start": 6.0,
            "output.snapshot_times": [], "probes": [{"name": "defl", "x": 6.5, "y": -1.095, "quantity": "uz"}]}
    return study_from_dict({"base": "builtin:demo", "set": sets,
                            "axes": {"run.speed_kmh": [speed0 + 5.0 * i for i in range(n)]}})


def part_threads(args) -> dict:
    from cosim.sweep import run_study, start_local_cluster

    def study(speeds):
        return study_from_dict({"base": "builtin:demo", "unset": ["run.duration"],
                                "set": {**dict(load_study("speed").fixed), "run.distance": None,
                                        "run.duration": args.duration, "checkpoint.every": 0},
                                "axes": {"run.speed_kmh": speeds}})

    st = study([30.0 + 10.0 * i for i in range(args.cases)])
    warm = study([25.0])
    res = {"load_before": load(), "cases": len(st.cases), "duration_s": args.duration}
    summaries = {}
    tmp = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    try:
        for w, t in args.configs:
            client, cluster = start_local_cluster(w, t, None)
            try:
                run_study(warm, tmp / f"warm{w}", client=client, progress=False)
                t0 = time.perf_counter()
                summaries[(w, t)] = run_study(st, tmp / f"s{w}x{t}", client=client, progress=False)
                res[f"{w}x{t}_s"] = time.perf_counter() - t0
            finally:
                client.close()
                cluster.close()
            print(f"[threads] {w} workers x {t} threads: {len(st.cases)} cases in {res[f'{w}x{t}_s']:.1f} s ({load()})")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    a, b = (summaries[c] for c in args.configs[:2])
    names = [v for v in a.data_vars if a[v].dtype.kind == "f" and v != "wall_time" and not a[v].isnull().all()]
    same = all(bool((a[v] == b[v]).all()) for v in names)
    rel = max(float((abs(a[v] - b[v]) / abs(a[v]).max()).max()) for v in names)
    res["identical_metrics"] = same
    res["max_relative_difference"] = rel
    res["speedup_2x1_over_1x2"] = res["1x2_s"] / res["2x1_s"] if "1x2_s" in res and "2x1_s" in res else None
    if res["speedup_2x1_over_1x2"] is not None:
        print(f"  2x1 is {res['speedup_2x1_over_1x2']:.2f}x the throughput of 1x2")
    print(f"  metrics identical: {same} (largest difference {rel:.2g} of a metric's largest value)")
    return res


def part_estimate(args) -> dict:
    """Seconds per step and static start on the full mesh, extrapolated to every case of both studies."""
    from cosim.build import build_simulation
    from cosim.jobs import run_scenario

    res = {"load": load()}
    tmp = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    try:
        sp = load_study("speed")
        probe = override(sp.cases[4].scenario, {"run.distance": None, "run.duration": 0.02, "checkpoint.every": 0})
        run_scenario(probe, tmp / "warm", progress=False)
        s = run_scenario(probe, tmp / "probe", progress=False)
        info = json.loads((tmp / "probe" / "summary.json").read_text())
        per_step = s.wall / max(1, s.steps)
        static = float(info["static"]["wall_s"])
        res.update(per_step_s=per_step, static_s=static, elements=info["elements"], dt=info["dt"])
        print(f"[estimate] {info['elements']} elements, dt {info['dt']:.3g} s: {per_step * 1e3:.2f} ms per coupled step,"
              f" static start {static:.1f} s ({load()})")
        for name in ("speed", "roughness"):
            st = load_study(name)
            total = 0.0
            for c in st.cases:
                sim = build_simulation(c.scenario, check_memory=False)
                total += static + sim.n_steps * per_step
            res[f"{name}_cpu_s"] = total
            print(f"  {name}: {len(st.cases)} cases, {total / 3600:.2f} core-hours at this step rate"
                  f" ({total / 3600 / 2:.2f} h on 2 workers)")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return res


def part_reduced(args) -> dict:
    from cosim.sweep import run_study

    out = Path(args.out or tempfile.mkdtemp(prefix="bench_sweep_reduced_"))
    res = {"load_before": load(), "out": str(out)}
    for name in ("speed", "roughness"):
        st = study_with(name, {"pavement.mesh": TINY_MESH, "checkpoint.every": 5000})
        t0 = time.perf_counter()
        ds = run_study(st, out / name, progress=False, dashboard_address=None)
        res[f"{name}_s"] = time.perf_counter() - t0
        print(f"[reduced] {name}: {len(st.cases)} cases in {res[name + '_s']:.0f} s -> {out / name} ({load()})")
        keep = [v for v in ("deflection_defl_outer", "overlap_defl_outer", "peak_exx_asphalt_bottom", "peak_ezz_base_top",
                            "cg_z_range", "cg_az_wk_rms", "cg_az_wk_crest", "dlc_rear_right_outer") if v in ds]
        print(ds[keep].to_dataframe().to_string(float_format=lambda x: f"{x:.4g}"))
    return res


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--part", nargs="+", default=["overhead", "threads"],
                   choices=["overhead", "threads", "estimate", "reduced"])
    p.add_argument("--cases", type=int, default=6)
    p.add_argument("--duration", type=float, default=0.1, help="threads part: simulated seconds per case")
    p.add_argument("--configs", nargs="+", default=["2x1", "1x2"], help="threads part: WORKERSxTHREADS, in run order")
    p.add_argument("--out", default=None, help="reduced part: output folder; also writes bench_sweep.json there")
    args = p.parse_args(argv)
    args.configs = [tuple(int(x) for x in c.split("x")) for c in args.configs]
    res = {}
    for part in args.part:
        res[part] = globals()[f"part_{part}"](args)
    if args.out:
        Path(args.out).mkdir(parents=True, exist_ok=True)
        (Path(args.out) / "bench_sweep.json").write_text(json.dumps(res, indent=2, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
