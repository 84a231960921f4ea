"""One self-describing results file per run (NetCDF4/HDF5, readable by xarray).

>>> import xarray as xr                                     # doctest: +SKIP
>>> ds = read_results("run/results.nc")                     # doctest: +SKIP
>>> ds["probe_defl_outer"].plot()                           # doctest: +SKIP

Variables (CF-style: every variable has ``units`` and ``long_name``)
--------------------------------------------------------------------
Dimensions ``time``, ``energy_time`` and ``snapshot_time`` are unlimited.

=============================  ==============================  =====================================
variable                       dimensions                      meaning [units]
=============================  ==============================  =====================================
``time``                       (time)                          simulated time of a sample [s]
``step``                       (time)                          pavement step index of the sample (-1: not given)
``<output>``                   (time)                          vehicle outputs named by the vehicle, e.g.
                                                               ``cg_z`` [m], ``cg_vz`` [m s-1],
                                                               ``cg_az`` [m s-2], ``pitch``, ``roll`` [rad]
                                                               (``cg_z``, ``pitch``, ``roll``: from the
                                                               static equilibrium)
``contact``                    (contact)                       contact-point names (string coordinate)
``contact_force``              (time, contact)                 vertical force of the pavement on each tyre,
                                                               positive up [N]
``contact_force_x``            (time, contact)                 longitudinal force of the pavement on each
                                                               tyre, positive along the travel (+x;
                                                               braking and rolling resistance give < 0) [N]
``contact_x``, ``contact_y``   (time, contact)                 contact-point position [m]
``surface_z``, ... (declared)  (time, contact)                 other per-contact series, e.g. surface height
                                                               under the tyre [m]
``pavement_load`` (declared)   (time)                          other scalar series [N]
``probe_<name>``               (time)                          probe value; attributes ``quantity``, ``x``,
                                                               ``y``, ``z``, ``layer``; units by quantity
                                                               (``u*`` m, ``vz`` m s-1, ``e*`` 1, ``s*`` Pa)
``energy_time``                (energy_time)                   time of an energy sample [s]
``energy_<name>``              (energy_time)                   energy terms [J]: ``kinetic``, ``strain``,
                                                               ``external_work``, ``damping``, ``absorbed``,
                                                               ``balance_error``
``snapshot_time``              (snapshot_time)                 time of a field snapshot [s]
``x``, ``y``                   (x), (y)                        snapshot grid [m] (shared by all planes when
                                                               they have the same grid, otherwise
                                                               ``x_<plane>``, ``y_<plane>`` per plane)
``snap_<plane>_<field>``       (snapshot_time, y, x)           field on a horizontal plane (``surface``,
                                                               ``base_top``, ...); attribute ``z`` [m];
                                                               NaN where a snapshot lacks that field
=============================  ==============================  =====================================

Global attributes: ``title``, ``software`` (vpcosim version), ``Conventions``,
``sign_convention``, ``scenario`` (the resolved scenario TOML), ``created``,
and whatever the caller adds. Energies have their own time axis because they
are computed every ``solver.energy_every`` steps, samples every
``output.sample_every`` steps.

Writing, flushing and crashes
-----------------------------
:class:`ResultsWriter` buffers samples in memory. A *flush* never modifies
``results.nc``: it writes the buffered rows as one new *part*,
``results.nc.parts/part_<n>.npz`` (an uncompressed NumPy archive written to a
temporary name, ``fsync``\\ ed and renamed into place), so a flush that fails
half-way (disk full, a file-size limit, a kill) leaves every earlier flush
intact. Every ``merge_every`` flushes, and on :meth:`~ResultsWriter.close`,
the parts are *merged* into ``results.nc`` by copy-on-write: the file is
copied to ``results.nc.merging``, the parts are appended to the copy, the copy
is ``fsync``\\ ed and renamed over ``results.nc``, then the parts are removed.
A failing merge leaves ``results.nc`` and the parts as they were. Merging is
idempotent (rows already in the file, by time, are skipped), so a kill between
the rename and the removal of the parts loses and duplicates nothing.

So at every moment ``results.nc`` is a complete, consistent NetCDF file (it
lags the run by at most ``merge_every`` flushes), and ``results.nc`` plus its
parts hold every sample up to the last successful flush.
:func:`read_results` (and ``cosim plot``) merge pending parts on the fly (into
a temporary copy), so they always see everything flushed; ``cosim resume``
merges them into the file. A flush that cannot write raises
:class:`ResultsWriteError` (an ``OSError``) naming the path and the cause
("disk full", "file too large"); the rows stay buffered.

A flush happens at least every ``flush_seconds`` of wall time (checked at each
:meth:`~ResultsWriter.append`), when ``max_buffer_rows`` rows are waiting, and
on :meth:`~ResultsWriter.flush` / :meth:`~ResultsWriter.close`. A part costs
about a millisecond; a merge copies the file once (measured in
``tests/test_results.py::test_flush_cost``). HDF5 file locking is switched off
for this process (``HDF5_USE_FILE_LOCKING=FALSE``, unless the environment sets
it; :func:`pavement.runtime.configure`) so that a reader holding the file open does not make a merge fail.

Resuming (``cosim resume``): :meth:`ResultsWriter.reopen` merges the parts,
optionally discarding every record after a given time (the time of the
checkpoint), which rewrites the file through a temporary copy and an atomic
rename.
"""

from __future__ import annotations

import datetime as _dt
import errno
import json
import logging
import math
import os
import re
import shutil
import time as _time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pavement import runtime

runtime.configure()  # HDF5_USE_FILE_LOCKING=FALSE before netCDF4 opens a file (see pavement.runtime)

import numpy as np  # noqa: E402
from numpy.typing import ArrayLike, NDArray  # noqa: E402

logger = logging.getLogger(__name__)

__all__ = [
    "ResultsWriter",
    "ResultsWriteError",
    "write_error",
    "fsync_dir",
    "fsync_path",
    "merge_parts",
    "pending_parts",
    "ProbeInfo",
    "PlaneGrid",
    "read_results",
    "truncate_results",
    "quantity_units",
    "quantity_long_name",
    "SIGN_CONVENTION",
    "DEFAULT_ENERGIES",
]

SIGN_CONVENTION = (
    "SI units. Axes: x longitudinal (direction of travel), y lateral (left), z up; pavement surface z = 0, "
    "pavement at z < 0. Displacements positive along the axes (downward deflection: u_z < 0). Stresses and "
    "strains positive in tension (vertical compression: e_zz < 0, s_zz < 0); tensor strains (e_xz = gamma_xz/2); "
    "S13 of the paper is s_xz. contact_force: vertical force of the pavement on a tyre, positive up."
)

DEFAULT_ENERGIES = ("kinetic", "strain", "external_work", "damping", "absorbed", "balance_error")

_ENERGY_LONG_NAMES = {
    "kinetic": "kinetic energy of the pavement",
    "strain": "strain energy of the pavement (long-term part in viscoelastic layers)",
    "external_work": "work done on the pavement by the contact loads, applied forces and boundary reactions",
    "damping": "energy dissipated by material damping (Rayleigh, band-damping mechanisms, viscoelastic creep)",
    "damping_alpha": "energy dissipated by mass-proportional Rayleigh damping",
    "damping_beta": "energy dissipated by stiffness-proportional Rayleigh damping",
    "damping_viscoelastic": "energy dissipated by viscoelastic creep of the Prony branches",
    "viscoelastic_stored": "energy stored in the viscoelastic Prony branches",
    "far_field": "energy transferred to the far field (infinite elements): stored there or radiated",
    "absorbed": "energy absorbed by the boundary dashpots",
    "internal_work": "work of the internal and boundary-spring forces",
    "initial": "energy of the reference (static) state",
    "total": "total energy: kinetic + strain + viscoelastic stored + damping + absorbed + far field",
    "window_transfer": "energy brought in by the shifts of a moving window (pavement.window): content entering less leaving",
    "balance_error": "energy balance error: total - external_work - initial",
    "balance_error_rel": "energy balance error relative to the largest energy so far",
}

_VEHICLE_OUTPUTS = {
    "cg_z": ("m", "vertical displacement of the vehicle body mass centre from its static equilibrium"),
    "cg_vz": ("m s-1", "vertical velocity of the vehicle body mass centre"),
    "cg_az": ("m s-2", "vertical acceleration of the vehicle body mass centre"),
    "pitch": ("rad", "body pitch angle about +y from its static equilibrium (positive nose down)"),
    "roll": ("rad", "body roll angle about +x from its static equilibrium (positive left side up)"),
    "unsprung_z": ("m", "vertical displacement of the unsprung mass from its static equilibrium"),
    "front_axle_z": ("m", "vertical displacement of the front axle from its static equilibrium"),
    "rear_axle_z": ("m", "vertical displacement of the rear axle from its static equilibrium"),
    "front_axle_roll": ("rad", "front axle roll angle about +x from its static equilibrium (positive left side up)"),
    "rear_axle_roll": ("rad", "rear axle roll angle about +x from its static equilibrium (positive left side up)"),
}

_CONTACT_SERIES = {
    "contact_force": ("N", "vertical force of the pavement on the tyre, positive up"),
    "contact_force_x": ("N", "longitudinal force of the pavement on the tyre, positive along the travel (+x; "
                              "braking and rolling resistance negative; the pavement receives minus it)"),
    "contact_x": ("m", "x of the contact point"),
    "contact_y": ("m", "y of the contact point"),
    "surface_z": ("m", "surface height under the contact (pavement displacement plus roughness)"),
    "road_z": ("m", "road roughness height under the contact (its wheel track; surface_z minus the pavement displacement)"),
    "surface_vz": ("m s-1", "vertical surface velocity under the contact"),
    "tyre_deflection": ("m", "tyre compression z_surface - z_tyre"),
    "patch_length": ("m", "contact patch length along x"),
    "patch_width": ("m", "contact patch width along y"),
}

_SCALAR_SERIES = {
    "pavement_load": ("N", "total vertical force of the tyres on the pavement surface, positive up "
                           "(= -sum of contact_force; a truck's weight gives a negative value)"),
    "wall_time": ("s", "wall-clock time since the start of the run"),
}

_QUANTITY_LONG = {
    "u": "displacement", "v": "velocity", "e": "strain", "s": "stress",
}
_COMPONENT_WORDS = {
    "x": "along x", "y": "along y", "z": "vertical (z)",
    "xx": "normal xx (longitudinal)", "yy": "normal yy (lateral)", "zz": "normal zz (vertical)",
    "xy": "shear xy", "xz": "shear xz", "yz": "shear yz",
}

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_RESERVED = {"time", "step", "contact", "energy_time", "snapshot_time", "x", "y"}


def quantity_units(quantity: str) -> str:
    """UDUNITS string of a probe/snapshot quantity (``uz`` -> ``m``, ``ezz`` -> ``1``, ``sxz`` -> ``Pa``)."""
    q = quantity.lower()
    if q.startswith("u"):
        return "m"
    if q.startswith("v"):
        return "m s-1"
    if q.startswith("e"):
        return "1"
    if q.startswith("s"):
        return "Pa"
    return "1"


def quantity_long_name(quantity: str) -> str:
    """Words for a probe/snapshot quantity: ``uz`` -> "vertical (z) displacement u_z", ``exz`` -> "shear xz
    strain e_xz (tensor, tension positive)"."""
    q = quantity.lower()
    kind = _QUANTITY_LONG.get(q[:1])
    comp = q[1:]
    if kind is None or comp not in _COMPONENT_WORDS:
        return quantity
    text = f"{_COMPONENT_WORDS[comp]} {kind} {q[0]}_{comp}"
    if kind == "strain":
        text += " (tensor, tension positive)"
    elif kind == "stress":
        text += " (tension positive)"
    return text


@dataclass(frozen=True)
class ProbeInfo:
    """What a probe records (``quantity`` as in :data:`cosim.config.PROBE_QUANTITIES`)."""

    name: str
    quantity: str
    units: str | None = None
    x: float = math.nan
    y: float = math.nan
    z: float = math.nan
    layer: str = ""


@dataclass(frozen=True)
class PlaneGrid:
    """Grid of a horizontal snapshot plane: node coordinates ``x (nx,)``, ``y (ny,)`` and its ``z`` [m]."""

    x: NDArray[np.float64]
    y: NDArray[np.float64]
    z: float = math.nan


def _described(names: Sequence[str] | Mapping[str, Any], known: Mapping[str, tuple[str, str]],
               what: str) -> dict[str, tuple[str, str]]:
    """name -> (units, long_name) from names (known units) or a mapping to units or (units, long_name)."""
    out: dict[str, tuple[str, str]] = {}
    if isinstance(names, Mapping):
        for k, v in names.items():
            if isinstance(v, str):
                out[str(k)] = (v, known.get(k, ("", f"{what} {k}"))[1])
            else:
                out[str(k)] = (str(v[0]), str(v[1]))
    else:
        for k in names:
            out[str(k)] = known.get(k, ("1", f"{what} {k}"))
    return out


def _as_probe(p: Any) -> ProbeInfo:
    if isinstance(p, ProbeInfo):
        return p
    if isinstance(p, Mapping):
        return ProbeInfo(**p)
    if isinstance(p, (tuple, list)):
        return ProbeInfo(*p)
    # a cosim.config.ProbeConfig or anything with the same attributes
    return ProbeInfo(name=p.name, quantity=p.quantity, x=float(p.x), y=float(p.y), z=float(p.z),
                     layer=getattr(p, "layer", None) or "")


def _as_plane(v: Any) -> PlaneGrid:
    if isinstance(v, PlaneGrid):
        return v
    if isinstance(v, Mapping):
        return PlaneGrid(np.asarray(v["x"], float), np.asarray(v["y"], float), float(v.get("z", math.nan)))
    x, y, *rest = v
    return PlaneGrid(np.asarray(x, float), np.asarray(y, float), float(rest[0]) if rest else math.nan)


def _software_version() -> str:
    try:
        from importlib.metadata import version

        return f"vpcosim {version('vpcosim')}"
    except Exception:  # not installed: running from a source tree
        pass
    try:
        import cosim

        return f"vpcosim {cosim.__version__}"
    except Exception:
        return "vpcosim (unknown version)"


def fsync_path(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


class ResultsWriteError(OSError):
    """A results file or one of its parts could not be written (disk full, file-size limit, permissions).

    The message names the path and the cause; what was flushed before stays readable.
    """


_PART = re.compile(r"^part_(\d{8})\.npz$")


def parts_dir(path: str | os.PathLike) -> Path:
    """Folder of the pending parts of a results file (``results.nc`` -> ``results.nc.parts``)."""
    p = Path(path)
    return p.with_name(p.name + ".parts")


def pending_parts(path: str | os.PathLike) -> list[Path]:
    """Parts of ``path`` not merged yet, oldest first."""
    d = parts_dir(path)
    if not d.is_dir():
        return []
    return sorted((q for q in d.iterdir() if _PART.match(q.name)), key=lambda q: q.name)


def _space_note(path: Path) -> str:
    """Why a write may have failed: free space on the device and the file-size limit."""
    notes = []
    try:
        st = os.statvfs(path.parent if path.parent.exists() else ".")
        notes.append(f"{st.f_bavail * st.f_frsize / 2**20:.1f} MiB free on the device")
    except OSError:
        pass
    try:
        import resource

        soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
        if soft != resource.RLIM_INFINITY:
            notes.append(f"file-size limit {soft} bytes (ulimit -f)")
    except (ImportError, OSError, ValueError):
        pass
    return "; ".join(notes)


def write_error(path: Path, exc: BaseException, what: str, cls: type = ResultsWriteError) -> OSError:
    """An ``OSError`` of class ``cls`` (default :class:`ResultsWriteError`) naming ``path`` and the cause of ``exc``."""
    code = getattr(exc, "errno", None)
    if code is None:  # HDF5 reports a failed write as "NetCDF: HDF error": find the likely cause
        code = _likely_errno(path)
    cause = {errno.ENOSPC: "disk full", errno.EFBIG: "file too large (file-size limit)",
             errno.EDQUOT: "disk quota exceeded", errno.EACCES: "permission denied",
             errno.EROFS: "read-only file system"}.get(code, "")
    cause = f"{cause} ({type(exc).__name__}: {exc})" if cause and not isinstance(exc, OSError) else (
        cause or f"{type(exc).__name__}: {exc}")
    note = _space_note(path)
    err = cls(f"{what} {path}: {cause}" + (f" ({note})" if note else ""))
    err.cause_errno = code  # (``errno``/``filename`` stay unset: they would change ``str(err)``)
    return err


def _is_write_failure(exc: BaseException) -> bool:
    """An OS error, or netCDF4's RuntimeError for a failed HDF5 write."""
    return isinstance(exc, OSError) or (isinstance(exc, RuntimeError) and ("HDF" in str(exc) or "NetCDF" in str(exc)))


def _likely_errno(path: Path) -> int | None:
    """``EFBIG`` when ``path`` reached the file-size limit, ``ENOSPC`` when the device is (nearly) full."""
    try:
        import resource

        soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
        if soft != resource.RLIM_INFINITY and path.exists() and path.stat().st_size >= soft - 2**20:
            return errno.EFBIG
    except (ImportError, OSError, ValueError):
        pass
    try:
        st = os.statvfs(path.parent)
        if st.f_bavail * st.f_frsize < 2**22:
            return errno.ENOSPC
    except OSError:
        pass
    return None


def _write_part(path: Path, seq: int, members: Mapping[str, np.ndarray], fsync: bool) -> Path:
    """Write one part atomically (temporary name, fsync, rename, fsync of the folder)."""
    d = parts_dir(path)
    d.mkdir(exist_ok=True)
    final = d / f"part_{seq:08d}.npz"
    tmp = d / f".tmp_{seq:08d}.npz"
    try:
        with open(tmp, "wb") as f:
            np.savez(f, **members)
            f.flush()
            if fsync:
                os.fsync(f.fileno())
        os.replace(tmp, final)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    if fsync:
        fsync_dir(d)
    return final


def _ensure_snap_var(ds: Any, plane: str, field: str) -> str:
    """The variable ``snap_<plane>_<field>`` of an open dataset, created (NaN-filled) if missing."""
    name = f"snap_{plane}_{field}"
    if name in ds.variables:
        return name
    info = json.loads(ds.snapshot_planes)[plane]
    ydim, xdim = info["ydim"], info["xdim"]
    ny, nx = len(ds.dimensions[ydim]), len(ds.dimensions[xdim])
    v = ds.createVariable(name, "f8", ("snapshot_time", ydim, xdim), fill_value=np.nan, chunksizes=(1, ny, nx))
    v.units = quantity_units(field)
    v.long_name = f"{quantity_long_name(field)} on plane {plane}"
    v.role = "snapshot"
    v.plane = plane
    v.field = field
    v.z = float(info["z"]) if info["z"] is not None else math.nan
    return name


def _last(ds: Any, dim: str) -> float:
    n = len(ds.dimensions[dim]) if dim in ds.dimensions else 0
    return float(ds[dim][n - 1]) if n else -math.inf


def _append_axis(ds: Any, z: Mapping[str, np.ndarray], prefix: str, dim: str) -> None:
    """Append the records of one time axis (members ``<prefix><variable>``) newer than the file's last time."""
    t = z.get(prefix + dim)
    if t is None:
        return
    keep = t > _last(ds, dim)
    if keep.any():
        i0 = len(ds.dimensions[dim])
        sl = slice(i0, i0 + int(keep.sum()))
        for key in z:
            if key.startswith(prefix):
                ds[key[len(prefix):]][sl, ...] = z[key][keep]


def _append_part(ds: Any, z: Mapping[str, np.ndarray]) -> None:
    """Append one part's records to an open dataset, skipping records already there (by time)."""
    _append_axis(ds, z, "r__", "time")
    _append_axis(ds, z, "e__", "energy_time")
    if "s__index" in z:
        index = json.loads(bytes(z["s__index"]).decode("utf-8"))
        times = [float(x) for x in np.asarray(ds["snapshot_time"][:])] if len(ds.dimensions["snapshot_time"]) else []
        for i, (plane, t, field) in enumerate(index):
            idx = next((j for j, ts in enumerate(times) if abs(ts - t) <= 1e-9 * max(1.0, abs(t))), None)
            if idx is None:
                idx = len(times)
                ds["snapshot_time"][idx] = t
                times.append(t)
            ds[_ensure_snap_var(ds, plane, field)][idx, :, :] = z[f"s__{i}"]


def _replace_atomically(target: Path, tmp: Path, write, what: str, fsync: bool) -> None:
    """``write(tmp)``, fsync, rename over ``target``: on failure ``target`` is untouched, ``tmp`` removed and
    a write failure raised as :class:`ResultsWriteError` naming ``tmp`` and the cause."""
    try:
        write(tmp)
        if fsync:
            fsync_path(tmp)
        os.replace(tmp, target)
    except Exception as exc:
        err = write_error(tmp, exc, what) if _is_write_failure(exc) else None
        tmp.unlink(missing_ok=True)
        if err is not None:
            raise err from exc
        raise
    if fsync:
        fsync_dir(target.parent)


def merge_parts(path: str | os.PathLike, dst: str | os.PathLike | None = None, *, fsync: bool = True) -> Path:
    """Merge the pending parts of a results file by copy-on-write.

    Parameters
    ----------
    path : path
        The results file (``results.nc``).
    dst : path, optional
        Write the merged file here and leave ``path`` and its parts alone (readers);
        by default ``path`` is replaced atomically and the parts are removed.
    fsync : bool
        ``fsync`` the merged file and its folder.

    Returns
    -------
    Path
        The merged file (``path`` itself when there was nothing to merge and no ``dst``).

    Raises
    ------
    ResultsWriteError
        The copy could not be written; ``path`` and its parts are unchanged.
    """
    import netCDF4

    path = Path(path)
    parts = pending_parts(path)
    if not parts and dst is None:
        return path
    target = Path(dst) if dst is not None else path

    def write(tmp: Path) -> None:
        shutil.copyfile(path, tmp)
        with netCDF4.Dataset(tmp, "a") as ds:
            for q in parts:
                with np.load(q, allow_pickle=False) as z:
                    _append_part(ds, {k: z[k] for k in z.files})

    _replace_atomically(target, target.with_name(target.name + ".merging"), write, "results: cannot merge into", fsync)
    if dst is None:
        for q in parts:
            q.unlink(missing_ok=True)
        for q in parts_dir(path).glob(".tmp_*.npz"):  # a part whose writer was killed before its rename
            q.unlink(missing_ok=True)
        try:
            parts_dir(path).rmdir()  # empty now (unless a part is being written by another writer)
        except OSError:
            pass
    return target


class ResultsWriter:
    """Incremental writer of a results file (see the module docstring for the layout).

    Parameters
    ----------
    path : path
        File to create (overwritten).
    contact_names : sequence of str
        Names of the contact points (the ``contact`` coordinate).
    vehicle_outputs : sequence of str, or mapping name -> units or (units, long_name)
        Scalar vehicle outputs recorded every sample. Known names (``cg_z``,
        ``cg_vz``, ``cg_az``, ``pitch``, ``roll``) get their units
        automatically; others default to ``"1"``.
    probes : sequence of ProbeInfo, ProbeConfig, dicts or tuples ``(name, quantity[, units])``
        Probe series, written as ``probe_<name>``.
    energies : sequence of str
        Energy terms written as ``energy_<name>`` [J] on the ``energy_time``
        axis (names ending in ``_rel`` are dimensionless).
    contact_series : sequence of str, or mapping name -> units or (units, long_name)
        Per-contact series ``(time, contact)`` besides ``contact_force``,
        ``contact_force_x``, ``contact_x``, ``contact_y`` (known: ``surface_z``, ``road_z``, ``surface_vz``,
        ``tyre_deflection``, ``patch_length``, ``patch_width``).
    series : sequence of str, or mapping
        Other scalar series on ``time`` (known: ``pavement_load`` [N], ``wall_time`` [s]).
    planes : mapping plane name -> PlaneGrid, ``(x, y)`` or ``(x, y, z)``
        Snapshot planes; fields are created on first use by :meth:`write_snapshot`.
    snapshot_fields : sequence of str
        Fields whose variables are created up front (others are added on demand).
    attrs : mapping
        Extra global attributes (str, numbers).
    title, scenario_toml : str
        Global attributes ``title`` and ``scenario``.
    flush_seconds : float
        Longest wall time between flushes [s].
    max_buffer_rows : int
        Flush when this many samples are buffered.
    fsync : bool
        ``fsync`` each part and merged file (survives power loss, ~1 ms).
    merge_every : int
        Merge the parts into the file every this many flushes (>= 1), and on close.
    strict : bool
        Unknown keys given to :meth:`append` / :meth:`append_energy` raise
        ``KeyError`` (default); with ``False`` they are dropped with one
        warning per name.
    clock : callable, optional
        The wall clock of ``flush_seconds`` (``() -> seconds``; default
        :func:`time.monotonic`), e.g. a hand-set clock in tests.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        contact_names: Sequence[str] = (),
        vehicle_outputs: Sequence[str] | Mapping[str, Any] = (),
        probes: Iterable[Any] = (),
        energies: Sequence[str] = (),
        contact_series: Sequence[str] | Mapping[str, Any] = (),
        series: Sequence[str] | Mapping[str, Any] = (),
        planes: Mapping[str, Any] | None = None,
        snapshot_fields: Sequence[str] = (),
        attrs: Mapping[str, Any] | None = None,
        title: str = "",
        scenario_toml: str | None = None,
        flush_seconds: float = 5.0,
        max_buffer_rows: int = 100_000,
        fsync: bool = True,
        strict: bool = True,
        merge_every: int = 12,
        clock: Callable[[], float] | None = None,
    ) -> None:
        self.path = Path(path)
        self._setup_runtime(flush_seconds, max_buffer_rows, fsync, strict, merge_every, clock)
        self.contact_names = tuple(str(c) for c in contact_names)
        self.vehicle_outputs: dict[str, tuple[str, str]] = _described(vehicle_outputs, _VEHICLE_OUTPUTS,
                                                                      "vehicle output")
        self.scalar_series: dict[str, tuple[str, str]] = _described(series, _SCALAR_SERIES, "series")
        cs = {k: _CONTACT_SERIES[k] for k in ("contact_force", "contact_force_x", "contact_x", "contact_y")}
        cs.update(_described(contact_series, _CONTACT_SERIES, "per-contact series"))
        self.contact_series: dict[str, tuple[str, str]] = cs if self.contact_names else {}
        self.probes: tuple[ProbeInfo, ...] = tuple(_as_probe(p) for p in probes)
        self.energies = tuple(str(e) for e in energies)
        self.planes: dict[str, PlaneGrid] = {k: _as_plane(v) for k, v in (planes or {}).items()}
        self._check_names()
        if flush_seconds <= 0 or not math.isfinite(flush_seconds):
            raise ValueError(f"flush_seconds={flush_seconds!r} must be > 0 s")
        self._create(snapshot_fields, dict(attrs or {}), title, scenario_toml)
        self._last_flush = self.clock()  # the flush interval starts when the file is there

    # ------------------------------------------------------------------ set-up
    def _setup_runtime(self, flush_seconds: float, max_buffer_rows: int, fsync: bool, strict: bool = True,
                       merge_every: int = 12, clock: Callable[[], float] | None = None) -> None:
        self.clock = clock or _time.monotonic
        if isinstance(merge_every, bool) or not isinstance(merge_every, int) or merge_every < 1:
            raise ValueError(f"merge_every={merge_every!r} must be an integer >= 1")
        self.merge_every = merge_every
        self._unmerged = 0
        parts = pending_parts(self.path)
        self._seq = 1 + max((int(_PART.match(q.name).group(1)) for q in parts), default=-1)
        self.merge_count = 0
        self.merge_wall_seconds = 0.0
        self.strict = bool(strict)
        self._ignored: set[str] = set()
        self.flush_seconds = float(flush_seconds)
        self.max_buffer_rows = int(max_buffer_rows)
        self.fsync = bool(fsync)
        self._rows: list[tuple[float, int, dict[str, Any]]] = []
        self._energy_rows: list[tuple[float, dict[str, float]]] = []
        self._snaps: list[tuple[str, float, str, NDArray]] = []
        self._last_flush = self.clock()
        self._closed = False
        self.flush_count = 0
        self.flush_wall_seconds = 0.0
        self._n_time = 0
        self._n_energy = 0
        self._snap_times: list[float] = []
        self._last_t = -math.inf
        self._last_te = -math.inf
        self._snap_vars: set[str] = set()

    def _check_names(self) -> None:
        names = (list(self.vehicle_outputs) + list(self.scalar_series) + list(self.contact_series)
                 + [f"probe_{p.name}" for p in self.probes] + [f"energy_{e}" for e in self.energies])
        for n in names:
            if not _NAME.match(n) or n in _RESERVED:
                raise ValueError(f"results variable name {n!r} is not allowed (identifier, not one of {sorted(_RESERVED)})")
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ValueError(f"duplicate results variable names: {sorted(dup)}")
        if len(set(self.contact_names)) != len(self.contact_names):
            raise ValueError(f"duplicate contact names: {self.contact_names}")
        for p in self.planes:
            if not _NAME.match(p):
                raise ValueError(f"snapshot plane name {p!r} must be an identifier")

    def _plane_dims(self, plane: str) -> tuple[str, str]:
        return self._dims_of_plane[plane]

    def _assign_plane_dims(self) -> None:
        grids = list(self.planes.values())
        shared = bool(grids) and all(
            g.x.shape == grids[0].x.shape and g.y.shape == grids[0].y.shape
            and np.array_equal(g.x, grids[0].x) and np.array_equal(g.y, grids[0].y) for g in grids)
        self._dims_of_plane = {p: (("y", "x") if shared else (f"y_{p}", f"x_{p}")) for p in self.planes}

    def _create(self, snapshot_fields: Sequence[str], attrs: dict, title: str, scenario_toml: str | None) -> None:
        import netCDF4

        self.path.parent.mkdir(parents=True, exist_ok=True)
        stale = parts_dir(self.path)
        if stale.exists():  # parts of an earlier file of this name would be merged into the new one
            shutil.rmtree(stale)
        self._seq = 0
        tmp = self.path.with_name(self.path.name + ".creating")
        ds = netCDF4.Dataset(tmp, "w", format="NETCDF4")
        try:
            ds.title = title
            ds.software = _software_version()
            ds.Conventions = "CF-1.10"
            ds.sign_convention = SIGN_CONVENTION
            ds.created = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
            if scenario_toml is not None:
                ds.scenario = scenario_toml
            for k, v in attrs.items():
                ds.setncattr(k, v if isinstance(v, (int, float, np.number, np.ndarray)) else str(v))
            ds.createDimension("time", None)
            self._var(ds, "time", "f8", ("time",), "s", "simulated time", standard_name="time", axis="T",
                      role="time")
            self._var(ds, "step", "i8", ("time",), "1", "pavement time-step index of the sample (-1: not given)",
                      fill=None, role="step")
            for name, (units, long_name) in self.vehicle_outputs.items():
                self._var(ds, name, "f8", ("time",), units, long_name, role="vehicle_output")
            for name, (units, long_name) in self.scalar_series.items():
                self._var(ds, name, "f8", ("time",), units, long_name, role="series")
            if self.contact_names:
                nc = len(self.contact_names)
                ds.createDimension("contact", nc)
                cv = ds.createVariable("contact", str, ("contact",))
                cv.long_name = "contact point name"
                cv.role = "contact"
                for i, c in enumerate(self.contact_names):
                    cv[i] = c
                for name, (units, long_name) in self.contact_series.items():
                    self._var(ds, name, "f8", ("time", "contact"), units, long_name, chunks=(max(1, 4096 // nc), nc),
                              role="contact_series")
            for p in self.probes:
                v = self._var(ds, f"probe_{p.name}", "f8", ("time",), p.units or quantity_units(p.quantity),
                              f"{quantity_long_name(p.quantity)} at probe {p.name}", role="probe")
                v.probe_name = p.name
                v.quantity = p.quantity
                v.x, v.y, v.z = float(p.x), float(p.y), float(p.z)
                v.layer = p.layer
            if self.energies:
                ds.createDimension("energy_time", None)
                self._var(ds, "energy_time", "f8", ("energy_time",), "s", "time of the energy sample", role="time")
                for e in self.energies:
                    rel = e.endswith("_rel")
                    self._var(ds, f"energy_{e}", "f8", ("energy_time",), "1" if rel else "J",
                              _ENERGY_LONG_NAMES.get(e, f"{'relative ' if rel else ''}energy term {e.replace('_', ' ')}"),
                              role="energy")
            if self.planes:
                ds.createDimension("snapshot_time", None)
                self._var(ds, "snapshot_time", "f8", ("snapshot_time",), "s", "time of the field snapshot",
                          role="time")
                self._assign_plane_dims()
                for plane, g in self.planes.items():
                    ydim, xdim = self._dims_of_plane[plane]
                    for dim, arr, axis in ((xdim, g.x, "x"), (ydim, g.y, "y")):
                        if dim not in ds.dimensions:
                            ds.createDimension(dim, arr.size)
                            cv = self._var(ds, dim, "f8", (dim,), "m", f"{axis} of the snapshot grid", fill=None,
                                           role="grid", chunks=None)
                            cv[:] = arr
                ds.snapshot_planes = json.dumps(
                    {p: {"ydim": self._dims_of_plane[p][0], "xdim": self._dims_of_plane[p][1], "z": g.z}
                     for p, g in self.planes.items()})
                for plane in self.planes:
                    for f in snapshot_fields:
                        self._snap_var(ds, plane, f)
        finally:
            ds.close()
        os.replace(tmp, self.path)
        if self.fsync:
            fsync_path(self.path)
            fsync_dir(self.path.parent)

    @staticmethod
    def _var(ds: Any, name: str, dtype: str, dims: tuple, units: str, long_name: str, *,
             fill: Any = np.nan, chunks: tuple | None = (4096,), role: str = "", **extra: Any) -> Any:
        kw: dict[str, Any] = {}
        if fill is not None:
            kw["fill_value"] = fill
        if chunks is not None and any(ds.dimensions[d].isunlimited() for d in dims):
            kw["chunksizes"] = chunks
        v = ds.createVariable(name, dtype, dims, **kw)
        v.units = units
        v.long_name = long_name
        if role:
            v.role = role
        for k, val in extra.items():
            v.setncattr(k, val)
        return v

    def _snap_var(self, ds: Any, plane: str, field: str) -> str:
        name = _ensure_snap_var(ds, plane, field)
        self._snap_vars.add(name)
        return name

    # ------------------------------------------------------------------ resume
    @classmethod
    def reopen(cls, path: str | os.PathLike, *, truncate_after: float | None = None, flush_seconds: float = 5.0,
               max_buffer_rows: int = 100_000, fsync: bool = True, strict: bool = True,
               merge_every: int = 12) -> "ResultsWriter":
        """Open an existing results file to append to it (resume); its pending parts are merged first.

        Parameters
        ----------
        path : path
            A file written by :class:`ResultsWriter`.
        truncate_after : float, optional
            Discard every sample, energy record and snapshot with time ``> t``
            [s] first (the time of the checkpoint the run resumes from).
        """
        path = Path(path)
        if truncate_after is not None:
            truncate_results(path, truncate_after)
        else:
            merge_parts(path, fsync=fsync)
        self = cls.__new__(cls)
        self.path = path
        self._setup_runtime(flush_seconds, max_buffer_rows, fsync, strict, merge_every)
        import netCDF4

        with netCDF4.Dataset(path, "r") as ds:
            self.contact_names = tuple(str(c) for c in ds["contact"][:]) if "contact" in ds.variables else ()
            self.vehicle_outputs = {}
            self.scalar_series = {}
            self.contact_series = {}
            probes, energies, planes = [], [], {}
            for name, v in ds.variables.items():
                role = getattr(v, "role", "")
                if role == "vehicle_output":
                    self.vehicle_outputs[name] = (v.units, v.long_name)
                elif role == "series":
                    self.scalar_series[name] = (v.units, v.long_name)
                elif role == "contact_series":
                    self.contact_series[name] = (v.units, v.long_name)
                elif role == "probe":
                    probes.append(ProbeInfo(v.probe_name, v.quantity, v.units, float(v.x), float(v.y), float(v.z),
                                            str(v.layer)))
                elif role == "energy":
                    energies.append(name[len("energy_"):])
                elif role == "snapshot":
                    self._snap_vars.add(name)
            if "snapshot_planes" in ds.ncattrs():
                for p, d in json.loads(ds.snapshot_planes).items():
                    ydim, xdim = d["ydim"], d["xdim"]
                    planes[p] = (PlaneGrid(np.asarray(ds[xdim][:], float), np.asarray(ds[ydim][:], float),
                                           float(d["z"]) if d["z"] is not None else math.nan), (ydim, xdim))
            self.probes = tuple(probes)
            self.energies = tuple(energies)
            self.planes = {k: g for k, (g, _) in planes.items()}
            self._dims_of_plane = {k: dims for k, (_, dims) in planes.items()}
            self._n_time = len(ds.dimensions["time"])
            if self._n_time:
                self._last_t = float(ds["time"][self._n_time - 1])
            if "energy_time" in ds.dimensions:
                self._n_energy = len(ds.dimensions["energy_time"])
                if self._n_energy:
                    self._last_te = float(ds["energy_time"][self._n_energy - 1])
            if "snapshot_time" in ds.dimensions:
                self._snap_times = [float(t) for t in np.asarray(ds["snapshot_time"][:])]
        return self

    def truncate_after(self, t: float) -> None:
        """Flush, then discard everything recorded after time ``t`` [s] (file rewritten)."""
        self.flush()
        truncate_results(self.path, t)
        fresh = ResultsWriter.reopen(self.path, flush_seconds=self.flush_seconds,
                                     max_buffer_rows=self.max_buffer_rows, fsync=self.fsync, strict=self.strict,
                                     merge_every=self.merge_every)
        self.__dict__.update(fresh.__dict__)

    # ------------------------------------------------------------------ writing
    @property
    def last_time(self) -> float:
        """Time of the last sample appended (buffered or written) [s]; ``-inf`` when none."""
        return self._last_t

    @property
    def n_samples(self) -> int:
        """Samples appended so far (written + buffered)."""
        return self._n_time + len(self._rows)

    def append(self, t: float, values: Mapping[str, float | ArrayLike], step: int | None = None) -> None:
        """Buffer one sample at time ``t`` [s].

        Parameters
        ----------
        t : float
            Simulated time, strictly increasing [s].
        values : mapping
            Variable name -> value: vehicle outputs, scalar ``series`` and
            ``probe_<name>`` (floats), ``contact_force`` / ``contact_x`` /
            ``contact_y`` and the declared ``contact_series`` (arrays
            ``(n_contacts,)``), and optionally ``energy_<name>`` (also
            appended to the energy axis at ``t``). Missing values are written
            as NaN.
        step : int, optional
            Pavement time-step index (stored in ``step``).
        """
        self._check_open()
        t = float(t)
        if not t > self._last_t:
            raise ValueError(f"sample time t={t!r} s must be greater than the previous one ({self._last_t!r} s)")
        row: dict[str, Any] = {}
        energy: dict[str, float] = {}
        for k, v in values.items():
            if k in self.vehicle_outputs or k in self.scalar_series or k in self._probe_vars:
                row[k] = float(v)
            elif k in self.contact_series:
                a = np.asarray(v, dtype=float).reshape(-1)
                if a.shape != (len(self.contact_names),):
                    raise ValueError(f"{k} has shape {a.shape}, expected ({len(self.contact_names)},)")
                row[k] = a.copy()
            elif k.startswith("energy_") and k[len("energy_"):] in self.energies:
                energy[k[len("energy_"):]] = float(v)
            else:
                self._unknown(k)
        self._rows.append((t, -1 if step is None else int(step), row))
        self._last_t = t
        if energy:
            self.append_energy(t, energy)
        self._maybe_flush()

    def append_energy(self, t: float, values: Mapping[str, float]) -> None:
        """Buffer one energy record at time ``t`` [s] (keys: energy names, with or without ``energy_``)."""
        self._check_open()
        t = float(t)
        if not t > self._last_te:
            raise ValueError(f"energy time t={t!r} s must be greater than the previous one ({self._last_te!r} s)")
        rec = {}
        for k, v in values.items():
            name = k[len("energy_"):] if k.startswith("energy_") else k
            if name not in self.energies:
                self._unknown(f"energy_{name}")
                continue
            rec[name] = float(v)
        self._energy_rows.append((t, rec))
        self._last_te = t
        self._maybe_flush()

    def write_snapshot(self, plane: str, t: float, field: str, array2d: ArrayLike) -> None:
        """Buffer a field snapshot ``array2d (ny, nx)`` on ``plane`` at time ``t`` [s].

        Snapshots at the same time (to 1e-9 relative) share one ``snapshot_time`` index.
        """
        self._check_open()
        if plane not in self.planes:
            raise KeyError(f"unknown snapshot plane {plane!r}; known: {list(self.planes)}")
        if not _NAME.match(field):
            raise ValueError(f"snapshot field name {field!r} must be an identifier")
        g = self.planes[plane]
        a = np.asarray(array2d, dtype=float)
        if a.shape != (g.y.size, g.x.size):
            raise ValueError(f"snapshot {plane}/{field} has shape {a.shape}, expected (ny, nx) = {(g.y.size, g.x.size)}")
        self._snaps.append((plane, float(t), field, a.copy()))
        self._maybe_flush()

    def _unknown(self, name: str) -> None:
        if self.strict:
            raise KeyError(f"unknown results variable {name!r}; known: {sorted(self._known_vars)}"
                           " (declare it when creating the writer, or pass strict=False)")
        if name not in self._ignored:
            self._ignored.add(name)
            logger.warning("results: %r is not a declared variable; it is not recorded", name)

    @property
    def _probe_vars(self) -> set[str]:
        return {f"probe_{p.name}" for p in self.probes}

    @property
    def _known_vars(self) -> set[str]:
        return (set(self.vehicle_outputs) | set(self.scalar_series) | set(self.contact_series) | self._probe_vars
                | {f"energy_{e}" for e in self.energies})

    def _maybe_flush(self) -> None:
        if (len(self._rows) >= self.max_buffer_rows
                or self.clock() - self._last_flush >= self.flush_seconds):
            self.flush()

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError(f"results file {self.path} is closed")

    def flush(self) -> None:
        """Write everything buffered as one new part (atomic); merge the parts every ``merge_every`` flushes.

        Raises
        ------
        ResultsWriteError
            The part could not be written (disk full, file-size limit, ...): the
            rows stay buffered and everything flushed before stays readable.
        """
        self._last_flush = self.clock()
        if not (self._rows or self._energy_rows or self._snaps):
            return
        t0 = _time.perf_counter()
        members = self._part_members()
        try:
            _write_part(self.path, self._seq, members, self.fsync)
        except OSError as exc:
            raise write_error(parts_dir(self.path) / f"part_{self._seq:08d}.npz", exc,
                              "results: cannot write") from exc
        self._seq += 1
        self._n_time += len(self._rows)
        self._n_energy += len(self._energy_rows)
        self._rows.clear()
        self._energy_rows.clear()
        self._snaps.clear()
        self._unmerged += 1
        dt = _time.perf_counter() - t0
        self.flush_count += 1
        self.flush_wall_seconds += dt
        logger.debug("flushed results part to %s in %.1f ms (%d samples total)", parts_dir(self.path), 1e3 * dt,
                     self._n_time)
        if self._unmerged >= self.merge_every:
            try:
                self.merge()
            except ResultsWriteError as exc:  # the parts keep the data; retried at the next merge and on close
                logger.warning("%s; the flushed samples stay in %s", exc, parts_dir(self.path))

    def merge(self) -> None:
        """Merge the pending parts into the results file now (copy-on-write, atomic rename)."""
        t0 = _time.perf_counter()
        merge_parts(self.path, fsync=self.fsync)
        self._unmerged = 0
        self.merge_count += 1
        self.merge_wall_seconds += _time.perf_counter() - t0

    def _part_members(self) -> dict[str, np.ndarray]:
        """The buffered records as the arrays of one part (``r__``: samples, ``e__``: energies, ``s__``: snapshots)."""
        m: dict[str, np.ndarray] = {}
        if self._rows:
            n = len(self._rows)
            m["r__time"] = np.array([r[0] for r in self._rows], dtype=np.float64)
            m["r__step"] = np.array([r[1] for r in self._rows], dtype=np.int64)
            for name in list(self.vehicle_outputs) + list(self.scalar_series) + sorted(self._probe_vars):
                m["r__" + name] = np.array([r[2].get(name, np.nan) for r in self._rows], dtype=np.float64)
            nc = len(self.contact_names)
            if nc:
                for name in self.contact_series:
                    block = np.full((n, nc), np.nan)
                    for j, r in enumerate(self._rows):
                        if name in r[2]:
                            block[j] = r[2][name]
                    m["r__" + name] = block
        if self._energy_rows:
            m["e__energy_time"] = np.array([r[0] for r in self._energy_rows], dtype=np.float64)
            for e in self.energies:
                m[f"e__energy_{e}"] = np.array([r[1].get(e, np.nan) for r in self._energy_rows], dtype=np.float64)
        if self._snaps:
            index = [(plane, t, field) for plane, t, field, _ in self._snaps]
            m["s__index"] = np.frombuffer(json.dumps(index).encode("utf-8"), dtype=np.uint8)
            for i, (_, _, _, a) in enumerate(self._snaps):
                m[f"s__{i}"] = a
        return m

    def close(self) -> None:
        """Flush, merge the parts into the file and close (idempotent).

        Raises
        ------
        ResultsWriteError
            The last part or the merge could not be written; what was flushed stays
            readable (:func:`read_results`) and ``cosim resume`` can finish the file.
        """
        if self._closed:
            return
        try:
            self.flush()
            self.merge()
        finally:
            self._closed = True

    def __enter__(self) -> "ResultsWriter":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


# --------------------------------------------------------------------------- truncation, reading
def truncate_results(path: str | os.PathLike, t: float) -> None:
    """Discard every record with time ``> t`` [s] on all time axes of a results file.

    NetCDF cannot shrink an unlimited dimension in place, so the file is
    copied (records up to ``t``) to a temporary file that atomically replaces
    it. Pending parts are merged first.
    """
    path = Path(path)
    merge_parts(path)
    tol = 1e-12 * max(1.0, abs(t))
    _replace_atomically(path, path.with_name(path.name + ".truncating"), lambda tmp: _copy_until(path, tmp, t, tol),
                        "results: cannot rewrite", True)


def _copy_until(path: Path, tmp: Path, t: float, tol: float) -> None:
    """Copy a results file to ``tmp`` keeping the records with time <= ``t + tol`` on every time axis."""
    import netCDF4

    with netCDF4.Dataset(path, "r") as src:
        keep: dict[str, int] = {}
        for dim in ("time", "energy_time", "snapshot_time"):
            if dim in src.dimensions:
                tv = np.asarray(src[dim][:], dtype=float)
                keep[dim] = int(np.count_nonzero(np.isfinite(tv) & (tv <= t + tol)))
                if keep[dim] and not np.all(tv[:keep[dim]] <= t + tol):
                    raise ValueError(f"{path}: {dim} is not increasing; cannot truncate")
        with netCDF4.Dataset(tmp, "w", format="NETCDF4") as dst:
            dst.setncatts({k: src.getncattr(k) for k in src.ncattrs()})
            for name, d in src.dimensions.items():
                dst.createDimension(name, None if d.isunlimited() else len(d))
            for name, v in src.variables.items():
                kw: dict[str, Any] = {}
                attrs = {k: v.getncattr(k) for k in v.ncattrs()}
                if "_FillValue" in attrs:
                    kw["fill_value"] = attrs.pop("_FillValue")
                filt = v.filters() or {}
                if filt.get("zlib"):
                    kw.update(zlib=True, complevel=filt.get("complevel", 4), shuffle=filt.get("shuffle", False))
                ch = v.chunking()
                if isinstance(ch, list):
                    kw["chunksizes"] = ch
                dtype = str if v.dtype is str else v.dtype
                nv = dst.createVariable(name, dtype, v.dimensions, **kw)
                nv.setncatts(attrs)
                sl = tuple(slice(0, keep.get(d, len(src.dimensions[d]))) for d in v.dimensions)
                if v.dtype is str:
                    data = v[:]
                    for i in range(len(data)):
                        nv[i] = data[i]
                    continue
                if all(s.stop > 0 for s in sl) or not sl:
                    nv[sl] = v[sl]


def read_results(path: str | os.PathLike, *, lazy: bool = False):
    """Open a results file as an :class:`xarray.Dataset`.

    With ``lazy=False`` (default) the data are loaded and the file closed at
    once, so a running simulation can keep flushing into it. Pending parts
    (flushed, not merged yet: a running or killed run) are merged into a
    temporary copy first, so the dataset holds every flushed record; the data
    are then always loaded.
    """
    import tempfile

    import xarray as xr

    if pending_parts(path):
        with tempfile.TemporaryDirectory(prefix="vpcosim_read_") as tmpd:
            merged = merge_parts(path, Path(tmpd) / Path(path).name, fsync=False)
            with xr.open_dataset(merged, engine="netcdf4", decode_timedelta=False) as ds:
                return ds.load()
    ds = xr.open_dataset(path, engine="netcdf4", decode_timedelta=False)
    if lazy:
        return ds
    with ds:
        return ds.load()
