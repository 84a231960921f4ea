"""Command line: ``cosim run | resume | static | demo | plot | inspect-fmu | export-fmu | layered``.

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
}


def _setup_logging(args) -> None:
    level = logging.WARNING if getattr(args, "quiet", False) else (logging.DEBUG if getattr(args, "verbose", False) else logging.INFO)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr)


def _cmd_run(args) -> int:
    from cosim.jobs import run_scenario

    s = run_scenario(args.scenario, args.out, progress=not args.quiet, overwrite=args.overwrite)
    print(f"{s.status}: {s.steps} steps, t = {s.time:.5f} s, wall {s.wall:.1f} s -> {Path(args.out) / 'results.nc'}")
    return 0 if s.status == "finished" else 130


def _cmd_demo(args) -> int:
    from cosim.config import load_builtin
    from cosim.jobs import run_scenario

    scn = load_builtin("demo")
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

    text = inspect_fmu(args.fmu)
    print(text)
    return 0


def _cmd_export(args) -> int:
    from cosim.fmu_export import export_vehicle_fmu

    path = export_vehicle_fmu(vehicle=args.vehicle, out=args.out, load=args.load)
    print(path)
    return 0


def _cmd_layered(args) -> int:
    from pavement.layered_elastic import main as le_main

    return int(le_main(args.rest) or 0)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="cosim", description="Direct vehicle-pavement coupled dynamic simulation (vpcosim)",
                                epilog="exit status:\n" + "\n".join(f"  {k:>3}  {v}" for k, v in EXIT_CODES.items()),
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"vpcosim {__import__('cosim').__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    def common(sp):
        sp.add_argument("-q", "--quiet", action="store_true", help="no progress bar, warnings only")
        sp.add_argument("-v", "--verbose", action="store_true", help="debug logging")
        sp.add_argument("--debug", action="store_true", help="show the traceback of an error")

    r = sub.add_parser("run", help="run a scenario file")
    r.add_argument("scenario", help="scenario TOML file")
    r.add_argument("--out", required=True, help="output folder (new or empty; see --overwrite)")
    r.add_argument("--overwrite", action="store_true",
                   help="reuse a non-empty --out: its old contents are moved to OUT.replaced-<time>/")
    common(r)
    r.set_defaults(execute=_cmd_run)

    d = sub.add_parser("demo", help="run the built-in default scenario (EQ1168G1 at 60 km/h, Table 1 pavement)")
    d.add_argument("--out", default="demo-results", help="output folder [demo-results]")
    d.add_argument("--no-plot", action="store_true", help="skip the figures")
    d.add_argument("--overwrite", action="store_true",
                   help="reuse a non-empty --out: its old contents are moved to OUT.replaced-<time>/")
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

    le = sub.add_parser("layered", help="multilayer linear elastic (Burmister) responses", add_help=False)
    le.add_argument("rest", nargs=argparse.REMAINDER)
    le.set_defaults(execute=_cmd_layered)
    return p


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status (:data:`EXIT_CODES`)."""
    from pavement import runtime

    runtime.configure()  # process-wide settings first (pavement.runtime)
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    return _guarded(lambda: _dispatch([a for a in argv if a != "--debug"] if argv[:1] in (["layered"], ["--debug"])
                                      else argv), debug)


def _dispatch(argv: list[str]) -> int:
    if argv[:1] == ["layered"]:  # the Burmister CLI parses its own options
        from pavement.layered_elastic import main as le_main

        return int(le_main(argv[1:]) or 0)
    args = build_parser().parse_args(argv)
    _setup_logging(args)
    return args.execute(args)


def _guarded(fn, debug: bool) -> int:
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
