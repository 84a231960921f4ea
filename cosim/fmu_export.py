"""Export our Exudyn vehicles as FMI 2.0 (PythonFMU) or FMI 3.0 (PythonFMU3) co-simulation FMUs.

>>> from cosim.fmu_export import export_vehicle_fmu, exported_fmu_vehicle
>>> path = export_vehicle_fmu("eq1168g1", out="truck.fmu", load="standard")   # doctest: +SKIP
>>> truck = exported_fmu_vehicle(path, speed=20.0)                           # doctest: +SKIP

``pythonfmu`` / ``pythonfmu3`` are imported only inside :func:`export_vehicle_fmu`
(optional dependencies, ``pip install vpcosim[export]``).

What the exported FMU is
------------------------
A PythonFMU slave (``resources/vpcosim_vehicle_slave.py``, FMI 3.0:
``vpcosim_vehicle_slave3.py``; the logic in :mod:`cosim.fmu_slave_core`, the
vehicle definition in ``resources/vehicle.json``) wrapping
:class:`vehicle_models.exudyn_vehicle.ExudynTruck`, ``ExudynHalfTruck`` or
``ExudynQuarterCar`` built from the :mod:`vehicle_models.params` presets. It
has causality (a) = our ``"motion"``: it contains the tyres.

Variable naming convention (``<c>`` = contact name, e.g. ``front_left``):

=========================  ==========  ===========================================
``<c>.z``                  input       surface height under the contact [m]
``<c>.vz``                 input       surface vertical velocity [m/s]
``<c>.fz``                 output      contact force on the tyre [N], positive up
``cg_z`` ``cg_vz``         output      body mass centre from its static position [m], [m/s]
``cg_az``                  output      body vertical acceleration [m/s^2]
``pitch`` ``roll``         output      body angles from the static state [rad] (0 for planar models)
``front_axle_z`` ...       output      further outputs of the Exudyn vehicle
``<c>.x_offset`` ``.y_offset``  output, constant  contact position from the reference point [m]
``<c>.pressure`` ``.width``     output, constant  tyre inflation pressure [Pa], tread width [m]
``<c>.stiffness`` ``.damping``  parameter, fixed  tyre law [N/m], [N s/m]
``max_substep``            parameter   longest internal Exudyn step [s] (default 1e-4)
``extrapolate``            parameter   midpoint force extrapolation (default true)
``equilibrium_at_init``    parameter   start at rest on the initial surface (default true)
=========================  ==========  ===========================================

The reference point is the front axle on the vehicle centreline (the
quarter car's contact itself); :func:`vehicle_models.fmu_vehicle.inspect_fmu`
turns the constants into the ``[[vehicle.fmu.contacts]]`` template and
:func:`exported_fmu_vehicle` into a ready :class:`FmuVehicle`. Travel speed
does not enter the FMU: longitudinal positions are kinematic in the master.

Exchange inside ``doStep`` (the same as the master's with an in-process
vehicle of causality ``"force"``): the contact force ``F_n =
cosim.tyre.tyre_force(z - z_tyre, vz - vz_tyre, k, c)`` is evaluated from the
wheel state at the start of the communication step and the surface inputs,
and is what ``<c>.fz`` reports (direct feedthrough: reading ``<c>.fz`` after
setting the inputs gives ``F_n``). The Exudyn model is driven with
``max(1.5 F_n - 0.5 F_{n-1}, 0)`` (``F_n`` at the first step; ``F_n`` always
when ``extrapolate`` is false), held over the step, which is split into
``ceil(step / max_substep)`` equal Exudyn steps. With ``equilibrium_at_init``
the FMU solves its exact static equilibrium on the surface heights set
during initialization mode (``exitInitializationMode``): it starts at rest
(use ``FmuVehicle(..., equilibrium="initial")``). The FMU can get, set and
serialize its state (JSON of the Exudyn state).

Run-time requirements
---------------------
Written into the FMU as ``documentation/requirements.txt`` (Python version,
packages and their versions at export; :func:`requirements_text`) and shown
by ``cosim inspect-fmu``. Without vpcosim or exudyn in the host Python the
FMU fails to instantiate with an ``ImportError`` naming what is missing
(FmuVehicle's error quotes it; PythonFMU3 0.3.4 prints it and then crashes the
host process when vpcosim itself is missing, a bug of its binary).
Every Real/Float64 variable carries its SI unit (:func:`unit_of`, with the
``UnitDefinitions``) and a description.
PythonFMU's binary (``binaries/linux64/*.so``, ``binaries/win64/*.dll``)
embeds no interpreter: it uses the Python C API of the process that loads it.
Loaded by FMPy (or anything else running in Python) it uses that Python; in
a non-Python tool, ``libpython3.X`` of a matching Python must be loadable
(e.g. on the library path / preloaded), as PythonFMU documents. That Python
must have vpcosim, Exudyn and NumPy installed (the FMU imports
``vehicle_models.exudyn_vehicle`` and ``cosim.tyre``; it carries only its
slave script and parameters). Platforms: those PythonFMU ships binaries for
(Linux x86-64, Windows x86-64) where Exudyn is installed.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import shutil
import tempfile
import zipfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

import numpy as np
from numpy.typing import NDArray

logger = logging.getLogger(__name__)

__all__ = [
    "VEHICLES",
    "export_vehicle_fmu",
    "vehicle_from_spec",
    "exported_fmu_vehicle",
    "compare_with_in_process",
    "add_initial_unknowns",
    "add_units",
    "unit_of",
    "requirements_text",
]

VEHICLES = ("eq1168g1", "half_truck", "quarter_car")
"""Vehicles :func:`export_vehicle_fmu` can export."""

SLAVE_MODULE = "vpcosim_vehicle_slave"
"""Module name of the slave script inside every exported FMU (the same code in all of them)."""


# --------------------------------------------------------------------------- params <-> JSON
def _to_json(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        d = {f.name: _to_json(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
        d["__type__"] = type(obj).__name__
        return d
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    return obj


def _from_json(obj: Any) -> Any:
    if isinstance(obj, dict) and "__type__" in obj:
        from vehicle_models import params as P

        cls = getattr(P, obj["__type__"])
        return cls(**{k: _from_json(v) for k, v in obj.items() if k != "__type__"})
    return obj


def _params_for(vehicle: str, load: str, suspension: str, params: Any, overrides: dict[str, Any]) -> Any:
    from vehicle_models import params as P

    if vehicle not in VEHICLES:
        raise ValueError(f"export_vehicle_fmu vehicle = {vehicle!r} is not one of {list(VEHICLES)}")
    if params is None:
        if vehicle == "eq1168g1":
            params = P.eq1168g1(load, suspension=suspension)
        elif vehicle == "half_truck":
            params = P.half_truck(P.eq1168g1(load, suspension=suspension))
        else:
            if load != "standard" or suspension != "realistic":
                raise ValueError("quarter_car: load/suspension presets do not apply; pass params= or overrides")
            params = P.quarter_car_default()
    expected = {"eq1168g1": P.TruckParams, "half_truck": P.HalfTruckParams, "quarter_car": P.QuarterCarParams}[vehicle]
    if not isinstance(params, expected):
        raise ValueError(
            f"export_vehicle_fmu params is a {type(params).__name__}; vehicle {vehicle!r} needs {expected.__name__}"
        )
    if overrides:
        names = {f.name for f in dataclasses.fields(params)}
        bad = sorted(set(overrides) - names)
        if bad:
            raise ValueError(
                f"export_vehicle_fmu overrides {bad} are not fields of {type(params).__name__}: {sorted(names)}"
            )
        params = dataclasses.replace(params, **overrides)
    return params


def vehicle_from_spec(spec: dict[str, Any], *, speed: float = 0.0, x0: float = 0.0, y0: float = 0.0) -> Any:
    """The in-process Exudyn vehicle an exported FMU wraps (``spec`` = its ``vehicle.json``)."""
    from vehicle_models import exudyn_vehicle as ev

    params = _from_json(spec["params"])
    cls = {"eq1168g1": ev.ExudynTruck, "half_truck": ev.ExudynHalfTruck, "quarter_car": ev.ExudynQuarterCar}[
        spec["vehicle"]
    ]
    return cls(params, speed=speed, x0=x0, y0=y0, integrator=spec["integrator"])


# --------------------------------------------------------------------------- the slave script
#: the slave scripts: real modules (:mod:`cosim.fmu_slave`, :mod:`cosim.fmu_slave3`), copied verbatim into each FMU
SLAVE_SOURCE_PATH = Path(__file__).with_name("fmu_slave.py")
SLAVE3_SOURCE_PATH = Path(__file__).with_name("fmu_slave3.py")

#: SI units of the exported variables, by name (``<contact>.<field>`` by field)
UNITS = {"z": "m", "vz": "m/s", "fz": "N", "x_offset": "m", "y_offset": "m", "pressure": "Pa", "width": "m",
         "stiffness": "N/m", "damping": "N.s/m", "max_substep": "s", "cg_z": "m", "cg_vz": "m/s",
         "cg_az": "m/s2", "pitch": "rad", "roll": "rad", "time": "s"}
_BASE_UNITS = {"m": {"m": 1}, "m/s": {"m": 1, "s": -1}, "m/s2": {"m": 1, "s": -2}, "N": {"kg": 1, "m": 1, "s": -2},
               "Pa": {"kg": 1, "m": -1, "s": -2}, "N/m": {"kg": 1, "s": -2}, "N.s/m": {"kg": 1, "s": -1},
               "rad": {"rad": 1}, "s": {"s": 1}}


def unit_of(name: str) -> str | None:
    """The SI unit of an exported variable (``None``: dimensionless or a flag)."""
    if name in UNITS:
        return UNITS[name]
    field = name.rsplit(".", 1)[-1]
    if field in UNITS and "." in name:
        return UNITS[field]
    if name.endswith("_z"):
        return "m"
    if name.endswith(("_roll", "_pitch")):
        return "rad"
    return None


def requirements_text(fmi: int) -> str:
    """What the host of an exported FMU needs (written to ``documentation/requirements.txt``)."""
    import platform
    import sys
    from importlib.metadata import PackageNotFoundError, version

    def ver(pkg: str) -> str:
        try:
            return version(pkg)
        except PackageNotFoundError:
            return "?"

    py = f"{sys.version_info.major}.{sys.version_info.minor}"
    fmu_pkg = "pythonfmu" if fmi == 2 else "pythonfmu3"
    return (
        "vpcosim vehicle FMU: run-time requirements\n"
        f"FMI version: {'2.0' if fmi == 2 else '3.0'} (co-simulation)\n"
        f"Python: {py} (the FMU uses the Python C API of the process that loads it; built with "
        f"{platform.python_implementation()} {platform.python_version()})\n"
        "Python packages in that interpreter:\n"
        f"  vpcosim >= {ver('vpcosim')}\n"
        f"  exudyn >= {ver('exudyn')}\n"
        f"  numpy >= {ver('numpy')}\n"
        f"  {fmu_pkg} >= {ver(fmu_pkg)}\n"
        "Platforms: those the PythonFMU binaries cover (Linux x86-64, Windows x86-64) where exudyn installs.\n"
        "Without vpcosim or exudyn the FMU fails to instantiate with an ImportError naming the missing package.\n"
    )


# --------------------------------------------------------------------------- model-description fixes
def _rewrite_fmu(fmu: Path, edit_root: Callable[[ET.Element], None], extra: dict[str, bytes] | None = None) -> None:
    """Rewrite an FMU in place: ``edit_root`` changes the parsed model description; ``extra`` adds files."""
    with zipfile.ZipFile(fmu) as zf:
        entries = [(i, zf.read(i.filename)) for i in zf.infolist()]
    md_entry = next(e for e in entries if e[0].filename == "modelDescription.xml")
    root = ET.fromstring(md_entry[1])
    edit_root(root)
    ET.indent(root)
    xml = b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8")
    extra = dict(extra or {})
    tmp = fmu.with_suffix(".tmp.fmu")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as out:
        for info, data in entries:
            if info.filename in extra:
                continue
            out.writestr(info.filename, xml if info.filename == "modelDescription.xml" else data)
        for name, data in extra.items():
            out.writestr(name, data)
    os.replace(tmp, fmu)


def add_initial_unknowns(fmu: str | os.PathLike) -> None:
    """Add the ``ModelStructure/InitialUnknowns`` that PythonFMU omits (FMI 2.0).

    FMI 2.0 requires every output with ``initial`` calculated (the default)
    and every calculated parameter to be listed there; PythonFMU 0.7 writes
    none, so FMPy's ``validate_fmu`` reports its FMUs. The archive is
    rewritten in place with the corrected ``modelDescription.xml``.
    """

    def edit(root: ET.Element) -> None:
        variables = root.find("ModelVariables")
        unknowns = []
        for idx, sv in enumerate(variables.findall("ScalarVariable"), start=1):
            caus = sv.get("causality", "local")
            init = sv.get("initial")
            if (
                caus == "output" and init in (None, "calculated", "approx") and sv.get("variability") != "constant"
            ) or caus == "calculatedParameter":
                unknowns.append(idx)
        structure = root.find("ModelStructure")
        if structure is None:
            structure = ET.SubElement(root, "ModelStructure")
        old = structure.find("InitialUnknowns")
        if old is not None:
            structure.remove(old)
        if unknowns:
            iu = ET.SubElement(structure, "InitialUnknowns")
            for idx in unknowns:
                ET.SubElement(iu, "Unknown", attrib={"index": str(idx)})

    fmu = Path(fmu)
    with zipfile.ZipFile(fmu) as zf:
        if ET.fromstring(zf.read("modelDescription.xml")).get("fmiVersion", "").startswith("3"):
            return
    _rewrite_fmu(fmu, edit)


def add_units(root: ET.Element) -> None:
    """Put the SI unit of :func:`unit_of` on every exported Real/Float64 variable, with its definition."""
    fmi3 = root.get("fmiVersion", "").startswith("3")
    used = set()
    variables = root.find("ModelVariables")
    if fmi3:
        items = [(v.get("name"), v) for v in variables if v.tag == "Float64"]
    else:
        items = [(sv.get("name"), sv.find("Real")) for sv in variables.findall("ScalarVariable")]
    for name, el in items:
        u = unit_of(name or "")
        if el is not None and u is not None:
            el.set("unit", u)
            used.add(u)
    if not used:
        return
    old = root.find("UnitDefinitions")
    if old is not None:
        root.remove(old)
    defs = ET.Element("UnitDefinitions")
    for u in sorted(used):
        ET.SubElement(ET.SubElement(defs, "Unit", {"name": u}), "BaseUnit", {k: str(v) for k, v in _BASE_UNITS[u].items()})
    # schema order: (CoSimulation|ModelExchange)*, UnitDefinitions, TypeDefinitions, LogCategories, ...
    kids = list(root)
    pos = max((i for i, k in enumerate(kids) if k.tag in ("ModelExchange", "CoSimulation", "ScheduledExecution")),
              default=-1) + 1
    root.insert(pos, defs)


# --------------------------------------------------------------------------- export
def export_vehicle_fmu(
    vehicle: str = "eq1168g1",
    out: str | os.PathLike = "truck.fmu",
    load: str = "standard",
    *,
    params: Any = None,
    suspension: str = "realistic",
    integrator: str = "RK44",
    max_substep: float = 1.0e-4,
    extrapolate: bool = True,
    equilibrium_at_init: bool = True,
    model_name: str | None = None,
    default_step: float = 2.0e-5,
    fmi: int = 2,
    **overrides: Any,
) -> Path:
    """Write one of our Exudyn vehicles as an FMI 2.0 or 3.0 co-simulation FMU.

    Parameters
    ----------
    vehicle : {"eq1168g1", "half_truck", "quarter_car"}
        :class:`~vehicle_models.exudyn_vehicle.ExudynTruck`,
        ``ExudynHalfTruck`` or ``ExudynQuarterCar``.
    out : path
        The ``.fmu`` file to write (parent folders are created).
    load : {"standard", "overload"}
        Load case of the EQ1168G1 presets (trucks only).
    params : TruckParams, HalfTruckParams or QuarterCarParams, optional
        Explicit parameters instead of the preset.
    suspension : {"realistic", "paper"}
        Preset suspension (trucks only).
    integrator : str
        Exudyn explicit integrator (default ``"RK44"``).
    max_substep : float
        Default of the FMU parameter ``max_substep`` [s].
    extrapolate : bool
        Default of the FMU parameter ``extrapolate``.
    equilibrium_at_init : bool
        Default of the FMU parameter ``equilibrium_at_init``.
    model_name : str, optional
        FMI model name / identifier (default ``vpcosim_<vehicle>_<load>``).
    default_step : float
        Default experiment step size [s].
    fmi : {2, 3}
        FMI version: PythonFMU (2.0) or PythonFMU3 (3.0); the variables, their
        SI units and descriptions are the same, FMI 3.0 adds ``time``.
    **overrides
        Fields of the parameter dataclass to replace (``dataclasses.replace``),
        e.g. ``sprung_mass=3000.0`` for the quarter car.

    Returns
    -------
    Path
        The FMU written.
    """
    if fmi not in (2, 3):
        raise ValueError(f"export_vehicle_fmu fmi = {fmi!r} is not one of [2, 3]")
    try:
        if fmi == 2:
            from pythonfmu import FmuBuilder
        else:
            from pythonfmu3 import FmuBuilder
    except ImportError as exc:  # optional dependency
        need = "pythonfmu" if fmi == 2 else "pythonfmu3"
        raise ImportError(f"export_vehicle_fmu(fmi={fmi}) needs {need}: pip install 'vpcosim[export]'") from exc
    from vehicle_models.exudyn_vehicle import EXPLICIT_INTEGRATORS

    if integrator not in EXPLICIT_INTEGRATORS:
        raise ValueError(f"export_vehicle_fmu integrator = {integrator!r} is not one of {list(EXPLICIT_INTEGRATORS)}")
    if not (1e-7 <= max_substep <= 0.1):
        raise ValueError(
            f"export_vehicle_fmu max_substep = {max_substep!r} is outside the allowed range [1e-07, 0.1] s"
        )
    if not (1e-7 <= default_step <= 0.1):
        raise ValueError(
            f"export_vehicle_fmu default_step = {default_step!r} is outside the allowed range [1e-07, 0.1] s"
        )
    p = _params_for(vehicle, load, suspension, params, overrides)
    system = p.linear_system()
    name = model_name or (f"vpcosim_{vehicle}_{load}" if vehicle != "quarter_car" else "vpcosim_quarter_car")
    if not name.isidentifier():
        raise ValueError(f"export_vehicle_fmu model_name = {name!r} must be a valid identifier")
    probe = vehicle_from_spec({"vehicle": vehicle, "params": _to_json(p), "integrator": integrator})
    output_keys = list(probe.outputs().keys())
    probe.terminate()
    descriptions = {
        "cg_z": "body mass-centre vertical displacement from its static position [m]",
        "cg_vz": "body mass-centre vertical velocity [m/s]",
        "cg_az": "body mass-centre vertical acceleration [m/s^2]",
        "pitch": "body pitch from its static equilibrium [rad], positive nose down",
        "roll": "body roll from its static equilibrium [rad], positive left side up",
    }
    for key in output_keys:  # the axle outputs of the Exudyn vehicles
        if key not in descriptions:
            part = key.rsplit("_", 1)[0].replace("_", " ")
            descriptions[key] = (f"{part} vertical displacement from its static position [m]" if key.endswith("_z")
                                 else f"{part} roll from the static equilibrium [rad]" if key.endswith("_roll")
                                 else f"{key.replace('_', ' ')} (Exudyn vehicle output)")
    tyres = system.tyres
    spec = {
        "vehicle": vehicle,
        "model_name": name,
        "description": (
            f"vpcosim {vehicle} ({getattr(p, 'name', vehicle)}, load {load}) Exudyn vehicle with its "
            f"tyres (causality motion: inputs <contact>.z/.vz, outputs <contact>.fz); "
            f"total mass {system.total_mass:g} kg"
        ),
        "params": _to_json(p),
        "integrator": integrator,
        "contacts": list(system.contact_names),
        "x_offset": system.contact_offsets[:, 0].tolist(),
        "y_offset": system.contact_offsets[:, 1].tolist(),
        "stiffness": np.asarray(tyres.stiffness, float).tolist(),
        "damping": np.asarray(tyres.damping, float).tolist(),
        "pressure": np.asarray(tyres.pressure, float).tolist(),
        "width": np.asarray(tyres.width, float).tolist(),
        "outputs": output_keys,
        "output_descriptions": descriptions,
        "max_substep": float(max_substep),
        "extrapolate": bool(extrapolate),
        "equilibrium_at_init": bool(equilibrium_at_init),
        "default_step": float(default_step),
        "total_mass": float(system.total_mass),
        "gravity": float(system.gravity),
    }
    out = Path(out)
    if out.suffix != ".fmu":
        raise ValueError(f"export_vehicle_fmu out = {str(out)!r} must end in .fmu")
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="vpcosim_export_") as tmp:
        tmp = Path(tmp)
        module = SLAVE_MODULE if fmi == 2 else SLAVE_MODULE + "3"
        script = tmp / f"{module}.py"
        script.write_text((SLAVE_SOURCE_PATH if fmi == 2 else SLAVE3_SOURCE_PATH).read_text(encoding="utf-8"),
                          encoding="utf-8")
        spec_file = tmp / "vehicle.json"
        spec_file.write_text(json.dumps(spec, indent=1), encoding="utf-8")
        options = dict(needsExecutionTool="true", canHandleVariableCommunicationStepSize="true")
        if fmi == 2:
            options.update(canGetAndSetFMUstate="true", canSerializeFMUstate="true")
        else:
            options.update(canGetAndSetFMUState="true", canSerializeFMUState="true")
        built = Path(FmuBuilder.build_FMU(script, dest=tmp / "build", project_files=[spec_file], **options))
        add_initial_unknowns(built)
        _rewrite_fmu(built, add_units, {"documentation/requirements.txt": requirements_text(fmi).encode()})
        shutil.move(str(built), out)
    logger.info("exported %s (%d contacts, %g kg) to %s", vehicle, len(system.contact_names), system.total_mass, out)
    return out


# --------------------------------------------------------------------------- loading back
def _read_spec(path: str | os.PathLike) -> dict[str, Any]:
    with zipfile.ZipFile(path) as zf:
        try:
            return json.loads(zf.read("resources/vehicle.json"))
        except KeyError as exc:
            raise ValueError(f"FMU '{path}' was not written by export_vehicle_fmu (no resources/vehicle.json)") from exc


def exported_fmu_vehicle(
    path: str | os.PathLike, *, speed: float = 0.0, x0: float = 0.0, y0: float = 0.0, **kwargs: Any
):
    """An :class:`~vehicle_models.fmu_vehicle.FmuVehicle` mapped onto an FMU from :func:`export_vehicle_fmu`.

    Contacts, offsets, tyre pressure/width/stiffness/damping and the outputs
    follow the naming convention of this module; ``equilibrium="initial"``
    (the FMU starts at rest). ``kwargs`` go to :class:`FmuVehicle`.
    """
    from vehicle_models.fmu_vehicle import ContactMap, FmuVehicle

    spec = _read_spec(path)
    contacts = [
        ContactMap(
            c,
            x_offset=spec["x_offset"][i],
            y_offset=spec["y_offset"][i],
            input_z=f"{c}.z",
            input_vz=f"{c}.vz",
            output_force=f"{c}.fz",
            stiffness=spec["stiffness"][i],
            damping=spec["damping"][i],
            pressure=spec["pressure"][i],
            width=spec["width"][i],
        )
        for i, c in enumerate(spec["contacts"])
    ]
    kwargs.setdefault("equilibrium", "initial")
    return FmuVehicle(
        path,
        causality="motion",
        contacts=contacts,
        outputs={k: k for k in spec["outputs"]},
        speed=speed,
        x0=x0,
        y0=y0,
        **kwargs,
    )


def compare_with_in_process(
    path: str | os.PathLike,
    *,
    n_steps: int = 2000,
    dt: float = 2.0e-5,
    surface: Callable[[float, NDArray[np.float64]], tuple[NDArray[np.float64], NDArray[np.float64]]] | None = None,
    outputs: Sequence[str] = ("cg_z", "cg_az", "pitch", "roll"),
) -> dict[str, Any]:
    """Run an exported FMU (through FmuVehicle) and its in-process Exudyn vehicle side by side.

    Both see the same prescribed surface ``surface(t, xy) -> (z, vz)`` (rigid
    road; default: flat ``z = 0``) with the master's exchange for each
    causality: the in-process vehicle gets ``tyre_force`` from its contact
    motion (midpoint-extrapolated as the master does when the FMU's
    ``extrapolate`` is true), the FMU computes it inside.

    Returns
    -------
    dict
        ``time`` (n_steps+1,), ``fz_fmu``/``fz_ref`` (n_steps, n_c) the contact
        forces ``F_n`` of each step, ``static_fmu``/``static_ref`` (n_c,),
        ``out_fmu``/``out_ref`` {name: (n_steps+1,)}, ``max_rel_force`` (max
        |diff| / max |fz_ref|), ``max_abs_output`` {name: max |diff|}.
    """
    from cosim.tyre import tyre_force

    spec = _read_spec(path)
    fmu = exported_fmu_vehicle(path)
    ref = vehicle_from_spec(spec)
    n_c = len(spec["contacts"])
    if surface is None:

        def surface(t, xy):  # noqa: ARG001 - the flat rigid road
            return np.zeros(len(xy)), np.zeros(len(xy))

    try:
        fmu.initialize(0.0)
        ref.initialize(0.0)
        z0, _ = surface(0.0, ref.contact_xy(0.0))
        f_fmu = fmu.static_equilibrium(z0)
        f_ref = ref.static_equilibrium(z0)
        ts = np.arange(n_steps + 1) * dt
        fz_fmu = np.zeros((n_steps, n_c))
        fz_ref = np.zeros((n_steps, n_c))
        out_fmu = {k: np.zeros(n_steps + 1) for k in outputs}
        out_ref = {k: np.zeros(n_steps + 1) for k in outputs}

        def record(i: int) -> None:
            of, orf = fmu.outputs(), ref.outputs()
            for k in outputs:
                out_fmu[k][i] = of[k]
                out_ref[k][i] = orf[k]

        record(0)
        k_t, c_t = np.asarray(ref.tyres().stiffness), np.asarray(ref.tyres().damping)
        f_prev = np.asarray(f_ref, dtype=float)
        for n in range(n_steps):
            t = ts[n]
            zs, vzs = surface(t, ref.contact_xy(t))
            fmu.set_surface_motion(zs, vzs)
            fz_fmu[n] = fmu.contact_forces()  # F_n from the FMU (feedthrough)
            z, vz = ref.contact_motion()
            f = tyre_force(zs - z, vzs - vz, k_t, c_t)
            fz_ref[n] = f
            fv = np.maximum(1.5 * f - 0.5 * f_prev, 0.0) if spec["extrapolate"] and n > 0 else f
            ref.set_contact_forces(fv)
            f_prev = f
            fmu.step(t, dt)
            ref.step(t, dt)
            record(n + 1)
    finally:
        fmu.terminate()
        ref.terminate()
    scale = max(float(np.max(np.abs(fz_ref))), 1e-300)
    return {
        "time": ts,
        "static_fmu": np.asarray(f_fmu),
        "static_ref": np.asarray(f_ref),
        "fz_fmu": fz_fmu,
        "fz_ref": fz_ref,
        "out_fmu": out_fmu,
        "out_ref": out_ref,
        "max_rel_force": float(np.max(np.abs(fz_fmu - fz_ref))) / scale,
        "max_abs_output": {k: float(np.max(np.abs(out_fmu[k] - out_ref[k]))) for k in outputs},
    }
