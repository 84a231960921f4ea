"""Command line: ``cosim run | resume | static | demo | plot | inspect-fmu | export-fmu | layered``."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

logger = logging.getLogger("cosim")


def _setup_logging(args) -> None:
    level = logging.WARNING if getattr(args, "quiet", False) else (logging.DEBUG if getattr(args, "verbose", False) else logging.INFO)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr)


def _cmd_run(args) -> int:
    from cosim.jobs import run_scenario

    s = run_scenario(args.scenario, args.out, progress=not args.quiet)
    print(f"{s.status}: {s.steps} steps, t = {s.time:.5f} s, wall {s.wall:.1f} s -> {Path(args.out) / 'results.nc'}")
    return 0 if s.status == "finished" else 130


def _cmd_demo(args) -> int:
    from cosim.config import load_builtin
    from cosim.jobs import run_scenario

    scn = load_builtin("demo")
    s = run_scenario(scn, args.out, progress=not args.quiet)
    print(f"{s.status}: {s.steps} steps, t = {s.time:.5f} s, wall {s.wall:.1f} s -> {Path(args.out) / 'results.nc'}")
    if s.status == "finished" and not args.no_plot:
        from cosim.plot import plot_results

        files = plot_results(Path(args.out) / "results.nc", Path(args.out) / "figures")
        print(f"{len(files)} figures in {Path(args.out) / 'figures'}")
    return 0 if s.status == "finished" else 130


def _cmd_resume(args) -> int:
    from cosim.jobs import resume_run

    s = resume_run(args.dir, progress=not args.quiet)
    print(f"{s.status}: {s.steps} steps, t = {s.time:.5f} s, wall {s.wall:.1f} s")
    return 0 if s.status == "finished" else 130


def _cmd_static(args) -> int:
    from cosim.jobs import static_analysis

    rep = static_analysis(args.scenario, args.out)
    print(rep.table())
    return 0


def _cmd_plot(args) -> int:
    from cosim.plot import plot_results

    d = Path(args.dir)
    path = d / "results.nc" if d.is_dir() else d
    files = plot_results(path, Path(args.out) if args.out else path.parent / "figures")
    for f in files:
        print(f)
    return 0


def _cmd_inspect(args) -> int:
    from vehicle_models.fmu_vehicle import inspect_fmu

    print(inspect_fmu(args.fmu))
    return 0


def _cmd_export(args) -> int:
    from cosim.fmu_export import export_vehicle_fmu

    path = export_vehicle_fmu(vehicle=args.vehicle, out=args.out, load=args.load)
    print(path)
    return 0


def _cmd_layered(args) -> int:
    from pavement.layered_elastic import main as le_main

    return int(le_main(args.rest) or 0)


def _cmd_sweep(args) -> int:
    from cosim.study import StudyError
    from cosim.sweep import run_study

    try:
        ds = run_study(args.study, args.out, scheduler=args.scheduler, workers=args.workers, threads=args.threads,
                       retry_failed=args.retry_failed, progress=not args.quiet,
                       on_dashboard=lambda link: print(f"Dask dashboard: {link}", file=sys.stderr))
    except StudyError as exc:
        print(f"cosim: invalid study:\n{exc}", file=sys.stderr)
        return 2
    failed = [str(c) for c, s in zip(ds["case_id"].values.ravel() if "case_id" in ds else ds["case"].values,
                                      ds["status"].values.ravel()) if s != "finished"]
    print(f"{ds.attrs['cases_run']} cases run, {ds.attrs['cases_skipped']} already done or recorded failed;"
          f" {len(failed)} failed -> {Path(args.out) / 'summary.nc'}")
    for c in failed:
        print(f"  failed: {c}: see {Path(args.out) / 'cases' / c / 'case.json'}")
    return 1 if failed else 0


def _cmd_plot_sweep(args) -> int:
    from cosim.sweep import plot_sweep

    for f in plot_sweep(args.dir, args.out):
        print(f)
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="cosim", description="Direct vehicle-pavement coupled dynamic simulation (vpcosim)")
    p.add_argument("--version", action="version", version=f"vpcosim {__import__('cosim').__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    def common(sp):
        sp.add_argument("-q", "--quiet", action="store_true", help="no progress bar, warnings only")
        sp.add_argument("-v", "--verbose", action="store_true", help="debug logging")

    r = sub.add_parser("run", help="run a scenario file")
    r.add_argument("scenario", help="scenario TOML file")
    r.add_argument("--out", required=True, help="output folder")
    common(r)
    r.set_defaults(execute=_cmd_run)

    d = sub.add_parser("demo", help="run the built-in default scenario (EQ1168G1 at 60 km/h, Table 1 pavement)")
    d.add_argument("--out", default="demo-results", help="output folder [demo-results]")
    d.add_argument("--no-plot", action="store_true", help="skip the figures")
    common(d)
    d.set_defaults(execute=_cmd_demo)

    rs = sub.add_parser("resume", help="continue a killed run from its last checkpoint")
    rs.add_argument("dir", help="output folder of the run")
    common(rs)
    rs.set_defaults(execute=_cmd_resume)

    st = sub.add_parser("static", help="the vehicle at rest: deflection basin and layered-elastic comparison")
    st.add_argument("scenario")
    st.add_argument("--out", required=True)
    common(st)
    st.set_defaults(execute=_cmd_static)

    pl = sub.add_parser("plot", help="paper-style figures from a results file or folder")
    pl.add_argument("dir")
    pl.add_argument("--out", default=None, help="figure folder [DIR/figures]")
    common(pl)
    pl.set_defaults(execute=_cmd_plot)

    fi = sub.add_parser("inspect-fmu", help="list an FMU's variables and print a scenario mapping template")
    fi.add_argument("fmu")
    common(fi)
    fi.set_defaults(execute=_cmd_inspect)

    fe = sub.add_parser("export-fmu", help="export one of our Exudyn vehicles as a co-simulation FMU")
    fe.add_argument("--vehicle", default="eq1168g1", choices=["eq1168g1", "half_truck", "quarter_car"])
    fe.add_argument("--load", default="standard", choices=["standard", "overload"])
    fe.add_argument("--out", required=True)
    common(fe)
    fe.set_defaults(execute=_cmd_export)

    sw = sub.add_parser("sweep", help="run a parameter study (study TOML: base scenario + axes) on Dask")
    sw.add_argument("study", help="study TOML file, or a built-in study name (speed, roughness)")
    sw.add_argument("--out", required=True, help="output folder (cases/<case-id>/, summary.nc, summary.csv)")
    sw.add_argument("--scheduler", default=None, help="address of a running Dask scheduler [a local cluster]")
    sw.add_argument("--workers", type=int, default=None, help="local cluster: worker processes [min(cases, cores)]")
    sw.add_argument("--threads", type=int, default=None, help="local cluster: numba threads per worker [cores // workers]")
    sw.add_argument("--retry-failed", action="store_true", help="run cases recorded as failed again")
    common(sw)
    sw.set_defaults(execute=_cmd_sweep)

    ps = sub.add_parser("plot-sweep", help="figures of a study: each metric against the first numeric axis")
    ps.add_argument("dir", help="study output folder (or its summary.nc)")
    ps.add_argument("--out", default=None, help="figure folder [DIR/figures]")
    common(ps)
    ps.set_defaults(execute=_cmd_plot_sweep)

    le = sub.add_parser("layered", help="multilayer linear elastic (Burmister) responses", add_help=False)
    le.add_argument("rest", nargs=argparse.REMAINDER)
    le.set_defaults(execute=_cmd_layered)
    return p


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["layered"]:  # the Burmister CLI parses its own options
        from pavement.layered_elastic import main as le_main

        return int(le_main(argv[1:]) or 0)
    parser = build_parser()
    args = parser.parse_args(argv)
    _setup_logging(args)
    from cosim.config import ScenarioError

    try:
        return args.execute(args)
    except ScenarioError as exc:
        print(f"cosim: invalid scenario:\n{exc}", file=sys.stderr)
        return 2
    except (FileNotFoundError, ValueError) as exc:
        print(f"cosim: error: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:  # InstabilityError, checkpoint errors: a diagnosis, not a traceback
        print(f"cosim: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        print("cosim: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
