"""Command line: ``cosim run | resume | static | demo | presets | plot | inspect-fmu | export-fmu | layered``.

Every command runs inside one error boundary (:func:`main`): an expected
failure prints one message naming the cause (``cosim: <what>: <why>``) and
returns one of :data:`EXIT_CODES`; the traceback is shown only with
``--debug``. A closed pipe (``cosim inspect-fmu x.fmu | head``) ends the
command quietly.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from pathlib import Path

logger = logging.getLogger("cosim")

#: Exit status of ``cosim`` -> meaning (also in ``cosim --help`` and the README).
EXIT_CODES = {
    0: "success",
    1: "internal error (a bug: rerun with --debug and report the traceback)",
    2: "invalid input: scenario, arguments, --out folder, FMU, missing input file",
    3: "the run failed: numerical instability, no usable checkpoint",
    4: "file system: disk full, file too large, permission denied, read-only folder",
    5: "out of memory",
    130: "interrupted (Ctrl-C); 'cosim resume DIR' continues from the last checkpoint",
    141: "output pipe closed early (quiet)",
    143: "terminated (SIGTERM): stopped like Ctrl-C, results flushed; 'cosim resume DIR' continues",
}


#: the exit codes as a help epilog (the dict above is the one definition)
EXIT_EPILOG = ("exit codes:\n" + "\n".join(f"  {k:>3}  {v}" for k, v in EXIT_CODES.items())
               + '\n\noptions that take a value starting with "-" (negative coordinates) need "=": '
               "--load=-0.16,0,26160,0.7e6\n")


def parse_set(items: list[str] | None) -> dict:
    """``["run.speed_kmh=80", 'title="x"']`` -> ``{"run.speed_kmh": 80, "title": "x"}``.

    Each value is read as a TOML value (numbers, booleans, arrays, quoted strings); a value that is
    not valid TOML is taken as a plain string, so ``--set road.roughness=C`` works unquoted. The
    scenario is then re-validated as a whole, so a bad key or value is reported like one in the file.
    """
    import tomllib

    out: dict = {}
    for item in items or ():
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ValueError(f"--set {item!r}: expected KEY=VALUE with a dotted scenario key, e.g. run.speed_kmh=80")
        try:
            value = tomllib.loads(f"v = {text.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = text.strip()
        out[key] = value
    return out


def load_with_overrides(source, items: list[str] | None):
    """A scenario (or its TOML path) with ``--set`` overrides applied and the whole re-validated."""
    from cosim.config import Scenario, ScenarioError, load_scenario, override

    changes = parse_set(items)
    if isinstance(source, Scenario):
        scn, base = source, None
    else:
        scn, base = load_scenario(source), Path(source).resolve().parent
    if not changes:
        return scn
    # speed/duration come in exclusive groups: setting one removes the others
    for group in (("run.speed", "run.speed_kmh", "run.speed_profile", "run.speed_profile_kmh"),
                  ("run.duration", "run.distance")):
        set_ = [k for k in group if k in changes]
        if len(set_) == 1:
            for k in group:
                if k not in changes:
                    changes[k] = None
    try:
        return override(scn, changes, base_dir=base)
    except ScenarioError as exc:
        raise ScenarioError(exc.errors, f"{'the scenario' if base is None else source} with --set") from None


def _setup_logging(args) -> None:
    level = logging.WARNING if getattr(args, "quiet", False) else (logging.DEBUG if getattr(args, "verbose", False) else logging.INFO)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr)


def _cmd_run(args) -> int:
    from cosim.jobs import run_scenario

    s = run_scenario(load_with_overrides(args.scenario, args.set), args.out, progress=not args.quiet,
                     overwrite=args.overwrite, scenario_path=args.scenario)
    print(f"{s.status}: {s.steps} steps, t = {s.time:.5f} s, wall {s.wall:.1f} s -> {Path(args.out) / 'results.nc'}")
    return 0 if s.status == "finished" else 130


def _cmd_demo(args) -> int:
    from cosim.jobs import run_scenario

    from cosim.config import load_builtin

    scn = load_with_overrides(load_builtin("demo"), args.set)
    s = run_scenario(scn, args.out, progress=not args.quiet, overwrite=args.overwrite)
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
    from cosim.static_report import STATIC_FILE, static_analysis

    rep = static_analysis(load_with_overrides(args.scenario, args.set), args.out, scenario_path=args.scenario)
    print(rep.table())
    if not args.no_plot:
        from cosim.plot import plot_static

        files = plot_static(Path(args.out) / STATIC_FILE, Path(args.out) / "figures")
        print(f"{len(files)} figures in {Path(args.out) / 'figures'}")
    return 0


def _cmd_presets(args) -> int:
    from cosim.placement import preset_table

    print(preset_table(args.speed_kmh))
    return 0


def _cmd_plot(args) -> int:
    from cosim.plot import plot_results

    d = Path(args.dir)
    path = d
    if d.is_dir():
        path = next((d / n for n in ("results.nc", "static.nc") if (d / n).exists()), d / "results.nc")
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file (a folder of 'cosim run' or 'cosim static', or a .nc file)")
    files = plot_results(path, Path(args.out) if args.out else path.parent / "figures")
    for f in files:
        print(f)
    if not files:
        print(f"cosim: error: {path} holds nothing to draw (see the log for what was skipped)", file=sys.stderr)
        return 2
    return 0


def _cmd_inspect(args) -> int:
    from vehicle_models.fmu_vehicle import inspect_fmu

    text = inspect_fmu(args.fmu)
    print(text)
    return 0


def _cmd_export(args) -> int:
    from cosim.fmu_export import export_vehicle_fmu

    path = export_vehicle_fmu(vehicle=args.vehicle, out=args.out, load=args.load, fmi=args.fmi)
    print(path)
    return 0


def _cmd_layered(args) -> int:
    from pavement.layered_elastic import main as le_main

    return int(le_main(args.rest, prog="cosim layered") or 0)


def _cmd_sweep(args) -> int:
    from cosim.study import StudyError
    from cosim.sweep import run_study

    try:
        from cosim.study import load_study

        study = load_study(args.study, parse_set(args.set)) if args.set else args.study
        ds = run_study(study, args.out, scheduler=args.scheduler, workers=args.workers, threads=args.threads,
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
    p = argparse.ArgumentParser(prog="cosim", description="Direct vehicle-pavement coupled dynamic simulation (vpcosim)",
                                epilog=EXIT_EPILOG,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"vpcosim {__import__('cosim').__version__}")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar, warnings only (also after the command)")
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging (also after the command)")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def common(sp):
        # SUPPRESS: given after the command they set the flag, absent they keep "cosim -q ..."'s value
        sp.add_argument("-q", "--quiet", action="store_true", default=argparse.SUPPRESS, help="no progress bar, warnings only")
        sp.add_argument("-v", "--verbose", action="store_true", default=argparse.SUPPRESS, help="debug logging")
        sp.add_argument("--debug", action="store_true", help="show the traceback of an error")

    def overrides(sp):
        sp.add_argument("--set", action="append", metavar="KEY=VALUE",
                        help="override a scenario value by its dotted key (repeatable), validated like the file, e.g."
                        " --set run.speed_kmh=80 --set road.roughness=C")

    r = sub.add_parser("run", help="run a scenario file", epilog=EXIT_EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    r.add_argument("scenario", help="scenario TOML file (see cosim/scenarios/demo.toml)")
    r.add_argument("--out", required=True, help="output folder (new or empty, see --overwrite; created once the "
                   "scenario passed every check)")
    r.add_argument("--overwrite", action="store_true",
                   help="reuse a non-empty --out: its old contents are moved to OUT.replaced-<time>/")
    overrides(r)
    common(r)
    r.set_defaults(execute=_cmd_run)

    d = sub.add_parser("demo", help="run the built-in default scenario (EQ1168G1 at 60 km/h, Table 1 pavement)")
    d.add_argument("--out", default="demo-results", help="output folder [demo-results]")
    d.add_argument("--no-plot", action="store_true", help="skip the figures")
    d.add_argument("--overwrite", action="store_true",
                   help="reuse a non-empty --out: its old contents are moved to OUT.replaced-<time>/")
    overrides(d)
    common(d)
    d.set_defaults(execute=_cmd_demo)

    rs = sub.add_parser("resume", help="continue a killed run from its last checkpoint")
    rs.add_argument("dir", help="output folder of the run")
    common(rs)
    rs.set_defaults(execute=_cmd_resume)

    st = sub.add_parser("static", help="the vehicle at rest: deflections, critical strains and probes against"
                        " layered elastic theory")
    st.add_argument("scenario", help="scenario TOML file (run.duration is irrelevant at rest)")
    st.add_argument("--out", required=True, help="output folder: static.nc, static_table.txt, figures/")
    st.add_argument("--no-plot", action="store_true", help="skip the figures")
    overrides(st)
    common(st)
    st.set_defaults(execute=_cmd_static)

    ps = sub.add_parser("presets", help="the mesh presets: size, elements, nodes, longest run for the default truck")
    ps.add_argument("--speed-kmh", type=float, default=60.0, help="speed for the longest-run column [km/h] (default 60)")
    common(ps)
    ps.set_defaults(execute=_cmd_presets)

    pl = sub.add_parser("plot", help="paper-style figures from a results file or folder (cosim run or cosim static)")
    pl.add_argument("dir", help="output folder of cosim run / cosim static, or a results.nc / static.nc file")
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
    fe.add_argument("--fmi", type=int, default=2, choices=[2, 3], help="FMI version: 2 (pythonfmu) or 3 (pythonfmu3) [2]")
    common(fe)
    fe.set_defaults(execute=_cmd_export)

    sw = sub.add_parser("sweep", help="run a parameter study (study TOML: base scenario + axes) on Dask")
    sw.add_argument("study", help="study TOML file, or a built-in study name (speed, roughness)")
    sw.add_argument("--out", required=True, help="output folder (cases/<case-id>/, summary.nc, summary.csv)")
    sw.add_argument("--scheduler", default=None, help="address of a running Dask scheduler [a local cluster]")
    sw.add_argument("--workers", type=int, default=None, help="local cluster: worker processes [min(cases, cores)]")
    sw.add_argument("--threads", type=int, default=None, help="local cluster: numba threads per worker [cores // workers]")
    sw.add_argument("--retry-failed", action="store_true", help="run cases recorded as failed again")
    sw.add_argument("--set", action="append", metavar="KEY=VALUE",
                    help="fix a scenario value in every case by its dotted key (repeatable; added to the study's"
                    " [set]; not an axis key), e.g. --set road.roughness=C")
    common(sw)
    sw.set_defaults(execute=_cmd_sweep)

    ps = sub.add_parser("plot-sweep", help="figures of a study: each metric against the first numeric axis")
    ps.add_argument("dir", help="study output folder (or its summary.nc)")
    ps.add_argument("--out", default=None, help="figure folder [DIR/figures]")
    common(ps)
    ps.set_defaults(execute=_cmd_plot_sweep)

    le = sub.add_parser("layered", help="multilayer linear elastic (Burmister) responses (cosim layered --help)",
                        add_help=False)
    le.add_argument("rest", nargs=argparse.REMAINDER)
    le.set_defaults(execute=_cmd_layered)
    return p


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status (:data:`EXIT_CODES`)."""
    from pavement import runtime

    runtime.configure()  # process-wide settings first (pavement.runtime)
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    terminated: list[int] = []

    def on_sigterm(signum, frame):  # noqa: ARG001 - SIGTERM stops a run like Ctrl-C: results flushed, temp files gone
        terminated.append(signum)
        raise KeyboardInterrupt

    previous = _set_sigterm(on_sigterm)
    try:
        rc = guarded(lambda: _dispatch([a for a in argv if a != "--debug"] if argv[:1] in (["layered"], ["--debug"])
                                        else argv), debug)
    finally:
        _set_sigterm(previous)
    return 143 if terminated else rc


def _set_sigterm(handler):
    """Install a SIGTERM handler (main thread only; elsewhere nothing changes); returns the previous one."""
    import signal
    import threading

    if handler is None or threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGTERM, handler)


def _dispatch(argv: list[str]) -> int:
    if argv[:1] == ["layered"]:  # the Burmister CLI parses its own options
        from pavement.layered_elastic import main as le_main

        return int(le_main(argv[1:], prog="cosim layered") or 0)
    parser = build_parser()
    args = parser.parse_args(argv)
    _setup_logging(args)
    return args.execute(args)


def guarded(fn, debug: bool) -> int:
    """The error boundary: one message and an exit status per kind of failure (traceback with ``debug``)."""
    from cosim.config import ScenarioError

    try:
        rc = fn()
        sys.stdout.flush()  # a closed pipe shows here, not at interpreter exit
        return rc
    except BrokenPipeError:
        _quiet_stdout()
        return 141
    except KeyboardInterrupt:
        print("cosim: interrupted", file=sys.stderr)
        return 130
    except BaseException as exc:  # noqa: BLE001 - the boundary
        if isinstance(exc, SystemExit):
            raise
        code, what = _classify(exc, ScenarioError)
        if debug:
            import traceback

            traceback.print_exc()
        if isinstance(exc, ScenarioError):
            print(f"cosim: invalid scenario:\n{exc}", file=sys.stderr)
        else:
            hint = "" if debug or code != 1 else " (rerun with --debug for the traceback)"
            print(f"cosim: {what}: {_one_line(exc)}{hint}", file=sys.stderr)
        return code


def _classify(exc: BaseException, scenario_error: type) -> tuple[int, str]:
    """Exit status and a short name of the kind of failure."""
    from cosim.checkpoint import CheckpointError

    if isinstance(exc, scenario_error):
        return 2, "invalid scenario"
    if isinstance(exc, MemoryError):
        return 5, "out of memory (coarsen the mesh or free memory)"
    if isinstance(exc, (FileNotFoundError, NotADirectoryError, IsADirectoryError)):
        return 2, "error"
    if isinstance(exc, OSError):
        return 4, "file system error"
    if _from_fmpy(exc) or type(exc).__name__ == "FmuError":
        return 2, "invalid FMU"
    if isinstance(exc, CheckpointError):
        return 3, "CheckpointError"
    if isinstance(exc, ValueError):
        return 2, "error"
    if isinstance(exc, RuntimeError):  # InstabilityError and other diagnosed failures of the run
        return 3, type(exc).__name__
    return 1, f"internal error: {type(exc).__name__}"


def _from_fmpy(exc: BaseException) -> bool:
    """Whether the exception was raised inside FMPy (which raises bare ``Exception`` for broken FMUs)."""
    tb = exc.__traceback__
    last = None
    while tb is not None:
        last = tb.tb_frame.f_code.co_filename
        tb = tb.tb_next
    return last is not None and f"{os.sep}fmpy{os.sep}" in last


def _one_line(exc: BaseException) -> str:
    text = str(exc) or type(exc).__name__
    if isinstance(exc, KeyError) and exc.args:
        text = f"missing entry {exc.args[0]!r}"
    return text


def _quiet_stdout() -> None:
    """After a broken pipe: point stdout at /dev/null so that the interpreter's final flush stays quiet."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):
        pass


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
