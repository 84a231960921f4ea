"""Output folders of runs: refuse to mix runs, give every run an identity.

A ``cosim run`` writes into one folder ``--out D``. This module decides what
may happen to ``D`` before anything is written and records who the folder
belongs to:

* ``D`` must be a folder path (``""`` is refused: it would mean the current
  folder), must not be an existing file or lie below one, and its parent must
  be writable.
* A non-empty ``D`` is refused unless ``overwrite=True``; then its old
  contents are **moved aside** to a sibling folder ``D.replaced-<UTC time>``
  (nothing is deleted) and the log says where they went. The one file that
  does not count is the scenario file being run when it lies in ``D``
  (``cosim run D/scenario.toml --out D``): it is left where it is.
* The resolved scenario copy is written as ``scenario.toml``, unless that is
  the user's own scenario file, which is never overwritten: then the copy is
  ``scenario.resolved.toml``.
* ``run.json`` (written first) holds the run's identity: a random
  ``run_id``, the scenario fingerprint, the name of the resolved scenario
  file and the creation time. ``run.key`` (mode 0600) holds a random per-run
  key that signs the run's checkpoints (HMAC-SHA256, see
  :mod:`cosim.checkpoint`). ``cosim resume D`` uses only checkpoints whose
  run id, fingerprint and signature match.

>>> import tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp()) / "out"
>>> ident = start_run_dir(d, fingerprint="ab" * 32)
>>> read_identity(d).run_id == ident.run_id, ident.scenario_file
(True, 'scenario.toml')
"""

from __future__ import annotations

import datetime as _dt
import json
import logging
import os
import secrets
from dataclasses import dataclass
from pathlib import Path

logger = logging.getLogger(__name__)

__all__ = ["RunIdentity", "OutDirError", "check_out_dir", "start_run_dir", "read_identity", "IDENTITY", "KEY",
           "SCENARIO", "SCENARIO_RESOLVED", "resolved_scenario_name"]

IDENTITY = "run.json"
KEY = "run.key"
SCENARIO = "scenario.toml"
SCENARIO_RESOLVED = "scenario.resolved.toml"


class OutDirError(ValueError):
    """An output folder that cannot be used (exists with other contents, is a file, empty name, ...)."""


@dataclass(frozen=True)
class RunIdentity:
    """Who an output folder belongs to.

    Attributes
    ----------
    run_id : str
        Random 128-bit hex id written when the run starts.
    fingerprint : str
        SHA-256 hex of the resolved scenario (:func:`cosim.config.scenario_fingerprint`).
    scenario_file : str
        Name (in the folder) of the resolved scenario copy.
    created : str
        ISO 8601 UTC time the run started.
    key : bytes
        Per-run key for the checkpoint signatures (32 bytes; empty when ``run.key`` is missing).
    """

    run_id: str
    fingerprint: str
    scenario_file: str
    created: str
    key: bytes = b""


def check_out_dir(out: str | os.PathLike, *, overwrite: bool = False, scenario_path: str | os.PathLike | None = None,
                  create: bool = False) -> Path:
    """Check that ``out`` can receive a new run (nothing is changed, except that ``create`` makes the folder).

    Parameters
    ----------
    out : path
        The ``--out`` folder.
    overwrite : bool
        Allow a non-empty folder (its contents will be moved aside by :func:`start_run_dir`).
    scenario_path : path, optional
        The scenario file being run; when it lies in ``out`` it does not count as contents.
    create : bool
        Create ``out`` (and its parents) now, so that a read-only or otherwise unusable
        place fails before any long work (``OSError``).

    Returns
    -------
    Path
        ``out`` as a path.

    Raises
    ------
    OutDirError
        Empty name, ``out`` (or a parent) is a file, or ``out`` is not empty without ``overwrite``.
    """
    if str(out).strip() == "":
        raise OutDirError("--out '' is not a folder name; give the output folder explicitly (e.g. --out results)")
    d = Path(out)
    for p in (d, *d.parents):
        if p.exists() and not p.is_dir():
            what = "is" if p == d else f"lies below {p}, which is"
            raise OutDirError(f"--out {d}: {what} an existing file, not a folder")
    if d.is_dir():
        others = _contents(d, scenario_path)
        if others and not overwrite:
            shown = ", ".join(sorted(p.name for p in others)[:5]) + (", ..." if len(others) > 5 else "")
            raise OutDirError(f"--out {d}: the folder is not empty ({len(others)} entries: {shown}); choose a new"
                              " folder, or pass --overwrite to move the old contents aside to"
                              f" {d.name}.replaced-<time>/")
    if create:
        d.mkdir(parents=True, exist_ok=True)
    return d


def _contents(d: Path, scenario_path: str | os.PathLike | None) -> list[Path]:
    keep = _same_file_in(d, scenario_path)
    return [p for p in d.iterdir() if keep is None or not _samefile(p, keep)]


def _samefile(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def _same_file_in(d: Path, scenario_path: str | os.PathLike | None) -> Path | None:
    """The scenario file if it lies directly in ``d``."""
    if scenario_path is None:
        return None
    s = Path(scenario_path)
    try:
        if s.exists() and _samefile(s.resolve().parent, d.resolve()):
            return s
    except OSError:
        return None
    return None


def resolved_scenario_name(out: str | os.PathLike, scenario_path: str | os.PathLike | None) -> str:
    """Name of the resolved scenario copy in ``out``: ``scenario.toml``, or ``scenario.resolved.toml`` when
    ``out/scenario.toml`` is the user's scenario file (never overwritten)."""
    user = _same_file_in(Path(out), scenario_path)
    return SCENARIO_RESOLVED if user is not None and user.name == SCENARIO else SCENARIO


def start_run_dir(out: str | os.PathLike, *, fingerprint: str, overwrite: bool = False,
                  scenario_path: str | os.PathLike | None = None) -> RunIdentity:
    """Prepare ``out`` for a new run and write its identity (``run.json``, ``run.key``).

    Checks as :func:`check_out_dir`; with ``overwrite`` the old contents (all
    but the scenario file being run) are moved to ``<out>.replaced-<UTC time>``.

    Returns
    -------
    RunIdentity
        The new run's identity; ``scenario_file`` is where the resolved scenario goes.
    """
    d = check_out_dir(out, overwrite=overwrite, scenario_path=scenario_path)
    d.mkdir(parents=True, exist_ok=True)
    others = _contents(d, scenario_path)
    if others:
        d = d.resolve()  # "--out ." has no name to put ".replaced-..." after
        if not d.name:
            raise OutDirError(f"--out {out}: cannot move the contents of {d} aside (no parent); choose a new folder")
        stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%dT%H%M%S")
        aside = d.with_name(f"{d.name}.replaced-{stamp}")
        k = 1
        while aside.exists():
            aside = d.with_name(f"{d.name}.replaced-{stamp}-{k}")
            k += 1
        aside.mkdir()
        for p in others:
            os.replace(p, aside / p.name)
        logger.warning("--overwrite: the previous contents of %s (%d entries) were moved to %s", d, len(others), aside)
    scenario_file = resolved_scenario_name(d, scenario_path)
    if scenario_file == SCENARIO_RESOLVED:
        logger.info("%s is the scenario being run; the resolved copy goes to %s", d / SCENARIO, d / SCENARIO_RESOLVED)
    key = secrets.token_bytes(32)
    ident = RunIdentity(run_id=secrets.token_hex(16), fingerprint=fingerprint, scenario_file=scenario_file,
                        created=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"), key=key)
    _write_private(d / KEY, key.hex().encode("ascii"))
    _write_atomic(d / IDENTITY, json.dumps({"run_id": ident.run_id, "fingerprint": fingerprint,
                                            "scenario_file": scenario_file, "created": ident.created},
                                           indent=2).encode("utf-8"))
    logger.info("run %s in %s", ident.run_id, d)
    return ident


def read_identity(out: str | os.PathLike) -> RunIdentity:
    """The identity of the run in ``out`` (``run.json`` and ``run.key``).

    Raises
    ------
    FileNotFoundError
        ``out`` holds no run (no ``run.json``).
    OutDirError
        ``run.json`` is damaged.
    """
    d = Path(out)
    p = d / IDENTITY
    if not p.exists():
        raise FileNotFoundError(f"{d}: no {IDENTITY} here; is this the output folder of a 'cosim run'?")
    try:
        info = json.loads(p.read_text(encoding="utf-8"))
        run_id, fp, sf, created = (str(info[k]) for k in ("run_id", "fingerprint", "scenario_file", "created"))
    except (ValueError, KeyError, TypeError) as exc:
        raise OutDirError(f"{p}: damaged run identity ({type(exc).__name__}: {exc})") from exc
    if sf not in (SCENARIO, SCENARIO_RESOLVED):
        raise OutDirError(f"{p}: scenario_file={sf!r} must be {SCENARIO!r} or {SCENARIO_RESOLVED!r}")
    key = b""
    kp = d / KEY
    if kp.exists():
        try:
            key = bytes.fromhex(kp.read_text(encoding="ascii").strip())
        except ValueError as exc:
            raise OutDirError(f"{kp}: damaged run key ({exc})") from exc
    return RunIdentity(run_id=run_id, fingerprint=fp, scenario_file=sf, created=created, key=key)


def _write_atomic(path: Path, data: bytes, mode: int = 0o644) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, mode)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _write_private(path: Path, data: bytes) -> None:
    _write_atomic(path, data, mode=0o600)
