"""Opening checks of an FMU: is it an FMU, with a co-simulation binary for this platform, valid?

Shared by the adapter (:mod:`vehicle_models.fmu_vehicle`) and the inspection
(:mod:`vehicle_models.fmu_inspect`); FMI names stay verbatim here. Every
problem is an :class:`FmuError` naming the file and what to do.
"""

from __future__ import annotations

import logging
import os
import zipfile
from pathlib import Path
from typing import Any

logger = logging.getLogger(__name__)

__all__ = ["FmuError", "REAL_TYPES", "WARNED_ONCE", "binary_names", "interface_of", "check_platform", "fmu_label",
           "open_model_description", "validate_fmu_file", "variable_listing"]


class FmuError(ValueError):
    """A problem with an FMU or its mapping onto the vehicle protocol."""


def fmu_label(path: Path) -> str:
    return f"FMU '{path}'"


def open_model_description(path: str | os.PathLike) -> tuple[Path, Any]:
    """Check that ``path`` is an FMU and read its model description (no schema validation)."""
    p = Path(path)
    if not p.exists():
        raise FmuError(f"{fmu_label(p)} does not exist")
    if p.is_dir():
        raise FmuError(f"{fmu_label(p)} is a directory; give the .fmu file (a zip archive)")
    if not zipfile.is_zipfile(p):
        raise FmuError(f"{fmu_label(p)} is not an FMU: it is not a zip archive")
    with zipfile.ZipFile(p) as zf:
        names = set(zf.namelist())
    if "modelDescription.xml" not in names:
        raise FmuError(f"{fmu_label(p)} is not an FMU: the archive contains no modelDescription.xml")
    from fmpy import read_model_description

    try:
        md = read_model_description(str(p), validate=False)
    except Exception as exc:  # fmpy raises plain Exceptions for malformed XML
        raise FmuError(f"{fmu_label(p)}: modelDescription.xml cannot be read: {exc}") from exc
    return p, md


def binary_names(path: Path, md: Any) -> tuple[list[str], bool]:
    """Binary platform folders in the archive and whether C sources are present."""
    with zipfile.ZipFile(path) as zf:
        names = zf.namelist()
    folders = sorted(
        {n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2 and not n.endswith("/")}
    )
    sources = any(n.startswith("sources/") and n.endswith(".c") for n in names)
    return folders, sources


def interface_of(path: Path, md: Any, choice: str = "auto") -> Any:
    """The interface FmuVehicle drives: ``choice`` "auto" takes co-simulation where present, else model
    exchange (CVODE); "co-simulation" / "model-exchange" insist on one.

    Raises
    ------
    FmuError
        If the FMU has neither, or not the one asked for.
    """
    have = {"co-simulation": md.coSimulation, "model-exchange": md.modelExchange}
    if choice in have:
        if have[choice] is None:
            present = [k for k, v in have.items() if v is not None]
            raise FmuError(
                f"{fmu_label(path)} (model '{md.modelName}', FMI {md.fmiVersion}) has no {choice} interface "
                f"(interface = {choice!r}); it has: {present or 'none'}"
            )
        return have[choice]
    if md.coSimulation is not None:
        return md.coSimulation
    if md.modelExchange is not None:
        return md.modelExchange
    raise FmuError(
        f"{fmu_label(path)} (model '{md.modelName}', FMI {md.fmiVersion}) has neither a co-simulation nor a "
        "model-exchange interface"
    )


def check_platform(path: Path, md: Any, choice: str = "auto") -> None:
    import fmpy

    iface = interface_of(path, md, choice)
    ident = iface.modelIdentifier
    folder = fmpy.platform_tuple if md.fmiVersion.startswith("3") else fmpy.platform
    binary = f"binaries/{folder}/{ident}{fmpy.sharedLibraryExtension}"
    with zipfile.ZipFile(path) as zf:
        names = set(zf.namelist())
    if binary in names:
        return
    folders, sources = binary_names(path, md)
    src = " It ships C sources: compile a binary with fmpy.util.compile_platform_binary()." if sources else ""
    kind = "co-simulation" if iface is md.coSimulation else "model-exchange"
    raise FmuError(
        f"{fmu_label(path)} has no {kind} binary for this platform: expected {binary}; "
        f"binaries present for: {folders or 'none'}.{src}"
    )


WARNED_ONCE: set[tuple[str, int, int]] = set()
"""Files (path, size, mtime) whose validation warning was logged in this process."""


def validate_fmu_file(path: Path, *, strict: bool = False) -> list[str]:
    """FMPy's validation problems of an FMU: warnings, or errors with ``strict``.

    The checks that make an FMU unusable (not a zip, unreadable
    ``modelDescription.xml``, no binary for this platform, mapped variables
    missing or of the wrong causality or type) are the adapter's own and
    always errors. Everything else FMPy's ``validate_fmu`` reports (naming
    conventions, missing ``InitialUnknowns``, schema details) leaves the FMU
    usable: it is logged as one warning per file and process (listing every
    problem) and returned.

    Parameters
    ----------
    path : Path
        The ``.fmu`` file.
    strict : bool
        Raise instead of warning (``[vehicle.fmu] strict = true``).

    Returns
    -------
    list of str
        The problems (empty: valid).

    Raises
    ------
    FmuError
        With ``strict`` and any problem.
    """
    from fmpy.validation import validate_fmu

    try:
        problems = [str(p) for p in validate_fmu(str(path))]
    except Exception as exc:  # noqa: BLE001 - FMPy's validator itself failed: report it like a problem
        problems = [f"FMPy's validator could not run: {exc}"]
    if not problems:
        return problems
    listing = "\n  - ".join(problems)
    if strict:
        raise FmuError(
            f"{fmu_label(path)} fails FMPy's validation ({len(problems)} problem(s)); "
            f"[vehicle.fmu] strict = true makes them errors:\n  - {listing}"
        )
    st = path.stat()
    key = (str(path.resolve()), st.st_size, st.st_mtime_ns)
    if key not in WARNED_ONCE:
        WARNED_ONCE.add(key)
        logger.warning(
            "%s: FMPy's validation reports %d problem(s) that leave the FMU usable (strict = true makes "
            "them errors):\n  - %s", fmu_label(path), len(problems), listing
        )
    return problems


REAL_TYPES = {"Real", "Float64"}


def variable_listing(md: Any) -> str:
    by = {"input": [], "output": [], "parameter": []}
    for v in md.modelVariables:
        if v.causality in by:
            by[v.causality].append(f"{v.name} ({v.type})")
    return "; ".join(f"{k}s: {', '.join(val) if val else '(none)'}" for k, val in by.items())
