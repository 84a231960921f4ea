"""FMI vehicles (FMI 2.0 and 3.0; co-simulation, or model exchange with CVODE) through FMPy.

This is the FMU adapter; with :mod:`vehicle_models.fmu_description` (the
opening checks) and :mod:`vehicle_models.fmu_inspect` (the inspection and its
TOML template) it is the only code on the import side that speaks FMI: value
references, ``doStep``, ``getFMUstate`` and the model-description names stay
here. Everything else in vpcosim sees a :class:`~vehicle_models.interfaces.VehicleModel`.

Workflow
--------
>>> from vehicle_models.fmu_vehicle import FmuVehicle, ContactMap, inspect_fmu
>>> print(inspect_fmu("truck.fmu"))                     # doctest: +SKIP
>>> car = FmuVehicle("car.fmu", causality="motion",     # doctest: +SKIP
...                  contacts=[ContactMap("tyre", input_z="tyre.z", input_vz="tyre.vz",
...                                       output_force="tyre.fz")],
...                  outputs={"cg_z": "cg_z"}, speed=20.0)
>>> car.initialize(0.0)                                  # doctest: +SKIP
>>> fz = car.static_equilibrium(np.zeros(1))             # doctest: +SKIP

Causalities (see :mod:`vehicle_models.interfaces`)
--------------------------------------------------
``"motion"`` (FMU causality a: the FMU contains its tyres)
    Per contact: input ``input_z`` (surface height under the contact [m]),
    optional input ``input_vz`` (its vertical velocity [m/s]) and output
    ``output_force`` (contact force [N], positive up). :meth:`FmuVehicle.contact_forces`
    reads the force *after* the surface inputs were set, so an FMU with direct
    feedthrough (force computed from its state at the start of the step and the
    current inputs, as the FMUs of :mod:`cosim.fmu_export`) returns the force
    at ``t_n``; an FMU that only updates outputs in ``doStep`` returns the
    force of the end of the previous step (one step of lag).
``"force"`` (FMU causality b: the tyres live in the coupling)
    Per contact: input ``input_force`` (contact force on the tyre [N], positive
    up), output ``output_z`` and optional output ``output_vz``. The coupling
    needs the *undeformed tyre's lowest point*: if the FMU reports a wheel
    centre, give ``z_offset = -radius`` (the contact height is
    ``output_z + z_offset``). Without ``output_vz`` the velocity is the
    backward difference of the last two communication points (first order,
    lagging half a step). The tyre law, stiffness and damping come from the
    :class:`ContactMap` entries (:meth:`FmuVehicle.tyres`).

Communication step
------------------
The master calls ``step(t, dt)`` with ``dt`` the pavement's explicit step, or
an integer multiple of it (the :attr:`FmuVehicle.step_multiple` hint says
which multiple the FMU is happy with). Inputs are held constant over a
communication step (zero-order hold): the FMU sees the surface motion, or the
contact force, of ``t_n`` until ``t_n + dt``. This delays the input by about
``dt/2``: the response error is first order in ``dt``. Measured
(``tests/test_fmu.py::test_zoh_communication_step_error``, quarter car on a
5 mm / 3 Hz road, max body-displacement error relative to its amplitude):
"motion" FMU 3.0e-2, 1.5e-2, 7.5e-3, 3.8e-3 at dt = 4, 2, 1, 0.5 ms (observed
order 1.00), i.e. about 1.5e-4 at the pavement step 2e-5 s; "force" FMU with
the tyre force held 2.0e-2 ... 2.4e-3 (order 1.00); free response through the
held tyre force 9.1e-3 ... 1.1e-3 (order 1.01). A "motion" FMU on a surface
that does not move sees constant inputs: no hold error at all.

Model-exchange-only FMUs
------------------------
An FMU with a model-exchange but no co-simulation interface is integrated
between communication points by CVODE (FMPy's ``fmpy.sundials``, BDF,
relative tolerance ``me_rtol``, absolute ``me_rtol`` x the state nominals),
with the inputs held as for a co-simulation FMU and FMI events handled as
FMPy's ``simulate_fmu`` does (:mod:`vehicle_models.fmu_me`, where the
accuracy is stated). An FMU with both interfaces runs as co-simulation
unless ``interface="model-exchange"``.

Static equilibrium
------------------
``equilibrium="settle"`` (default): the FMU is run on the fixed surface with
its own damping (causality "motion") or through the tyre springs of the
coupling, tyre damping included (causality "force"), until the contact
forces vary by less than ``settle_tol`` (relative) over a window of
``settle_window`` seconds, at most ``settle_time`` seconds. The settling
step is ``settle_step`` if given; else the run's communication step
(:meth:`FmuVehicle.set_communication_step`, which the coupled run calls: a
stiff FMU whose own solver is only stable at small steps settles at the step
the run will use); before the run's step is known, the FMU's
default-experiment step (at most 1 ms), halved after each divergence (or,
there only, a force spread that does not shrink by 30 % over four windows)
down to 1 us. Divergence (a non-finite force, a force 1e4 x the first
window's, the force spread doubling over three windows in a row, or the FMU
failing a step) is an :class:`FmuError` naming the step used where no smaller one may
be tried. The FMU's clock runs on meanwhile: the FMU time is the master
time plus the time spent settling (irrelevant for autonomous vehicle
models; a time-dependent FMU sees the shift).
``equilibrium="initial"``: the FMU starts at rest by itself (the FMUs written
by :func:`cosim.fmu_export.export_vehicle_fmu` solve their static equilibrium
in ``exitInitializationMode`` from the surface inputs set during
initialization). Every :meth:`FmuVehicle.static_equilibrium` call then
re-instantiates the FMU with the new surface inputs at the start time, and
settles further only if ``settle_time > 0`` was given explicitly.

Outputs
-------
With ``outputs_from="static"`` (default) every mapped output is reported as
its change from its value at the end of the last
:meth:`FmuVehicle.static_equilibrium` (for a coupled run: the coupled static
state on the pavement), as the built-in vehicles report ``cg_z``, ``pitch``
and their axle outputs; before any static equilibrium, and with
``outputs_from="fmu"``, the FMU's values as they are.

Checkpoints
-----------
:meth:`FmuVehicle.get_state` uses ``getFMUstate`` (+ ``serializeFMUstate``
where ``canSerializeFMUstate``: the state is then a byte array that can be
stored and restored into another instance of the same FMU). Without
``canGetAndSetFMUstate`` it raises ``FmuError("... this FMU cannot be
checkpointed (canGetAndSetFMUstate=false)")``.

Instances
---------
Each :class:`FmuVehicle` extracts its own copy of the FMU, so two instances of
one FMU in one process keep separate states even when the FMU says
``canBeInstantiatedOnlyOncePerProcess``.
"""

from __future__ import annotations

import inspect
import logging
import math
import os
import shutil
import tempfile
import weakref
from collections.abc import Mapping, Sequence
from ctypes import c_double, c_uint32
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .fmu_description import (
    REAL_TYPES,
    FmuError,
    interface_of,
    check_platform,
    fmu_label,
    open_model_description,
    validate_fmu_file,
    variable_listing,
)
from .fmu_inspect import inspect_fmu  # noqa: F401  (re-exported: the inspection lives in fmu_inspect)
from .fmu_options import FMU_OPTIONS, OPTION_NAMES, check_options, describe_option
from .interfaces import Causality, TyreSet

__all__ = ["FmuError", "ContactMap", "FmuVehicle", "inspect_fmu", "config_keys", "fmu_vehicle_from_config"]

logger = logging.getLogger(__name__)


# --------------------------------------------------------------------------- mapping
@dataclass(frozen=True)
class ContactMap:
    """How one contact point of the vehicle maps onto FMU variables.

    Attributes
    ----------
    name : str
        Our contact name (unique within the vehicle).
    x_offset, y_offset : float
        Contact position relative to the vehicle reference point ``(x0 +
        speed t, y0)`` [m].
    input_z, input_vz, output_force : str or None
        Causality "motion": FMU input for the surface height [m], optional
        input for its velocity [m/s], FMU output of the contact force [N].
    input_force, output_z, output_vz : str or None
        Causality "force": FMU input for the contact force [N], FMU output of
        the tyre's lowest-point height [m] (see ``z_offset``), optional output
        of its velocity [m/s].
    z_offset : float
        Added to ``output_z`` to get the undeformed tyre's lowest point [m]
        (``-radius`` when the FMU reports the wheel centre).
    stiffness, damping : float
        Tyre law parameters [N/m], [N s/m] used by the coupling (causality
        "force"; required > 0 stiffness there).
    pressure : float
        Inflation pressure [Pa] (contact patch area ``fz / pressure``).
    width : float
        Tread width [m].
    """

    name: str
    x_offset: float = 0.0
    y_offset: float = 0.0
    input_z: str | None = None
    input_vz: str | None = None
    output_force: str | None = None
    input_force: str | None = None
    output_z: str | None = None
    output_vz: str | None = None
    z_offset: float = 0.0
    stiffness: float = 0.0
    damping: float = 0.0
    pressure: float = 0.7e6
    width: float = 0.22

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"ContactMap.name = {self.name!r} must be a non-empty string")
        for f in ("x_offset", "y_offset", "z_offset"):
            v = getattr(self, f)
            if not math.isfinite(float(v)) or abs(float(v)) > 1e3:
                raise ValueError(f"ContactMap({self.name!r}).{f} = {v!r} is outside the allowed range [-1000, 1000] m")
        for f, hi in (("stiffness", 1e10), ("damping", 1e8)):
            v = float(getattr(self, f))
            if not (math.isfinite(v) and 0.0 <= v <= hi):
                raise ValueError(f"ContactMap({self.name!r}).{f} = {v!r} is outside the allowed range [0, {hi:g}]")
        for f, hi in (("pressure", 1e8), ("width", 5.0)):
            v = float(getattr(self, f))
            if not (math.isfinite(v) and 0.0 < v <= hi):
                raise ValueError(f"ContactMap({self.name!r}).{f} = {v!r} is outside the allowed range (0, {hi:g}]")


_MOTION_FIELDS = ("input_z", "input_vz", "output_force")
_FORCE_FIELDS = ("input_force", "output_z", "output_vz")


class _Diverged(Exception):
    """Settling diverged (internal: the message says how)."""


# --------------------------------------------------------------------------- fast real I/O
class _RealIO:
    """Pre-built value-reference and value buffers for repeated get/set of doubles."""

    def __init__(self, fmu: Any, fmi3: bool, vrs: Sequence[int]) -> None:
        self.n = len(vrs)
        self._vr = (c_uint32 * max(self.n, 1))(*vrs)
        self._buf = (c_double * max(self.n, 1))()
        self.values = np.ctypeslib.as_array(self._buf)[: self.n]
        c = fmu.component
        if fmi3:
            getf, setf = fmu.fmi3GetFloat64, fmu.fmi3SetFloat64
            n = self.n
            self._get = lambda: getf(c, self._vr, n, self._buf, n)
            self._set = lambda: setf(c, self._vr, n, self._buf, n)
        else:
            getf, setf = fmu.fmi2GetReal, fmu.fmi2SetReal
            n = self.n
            self._get = lambda: getf(c, self._vr, n, self._buf)
            self._set = lambda: setf(c, self._vr, n, self._buf)

    def get(self) -> NDArray[np.float64]:
        if self.n:
            self._get()
        return self.values.copy()

    def set(self, values: NDArray[np.float64]) -> None:
        if self.n:
            self.values[:] = values
            self._set()


# --------------------------------------------------------------------------- the vehicle
class FmuVehicle:
    """A co-simulation FMU as a :class:`~vehicle_models.interfaces.VehicleModel`.

    Parameters
    ----------
    path : str or PathLike
        The ``.fmu`` file (FMI 2.0 or 3.0, co-simulation, binary for this platform).
    causality : {"motion", "force"}
        See the module docstring.
    contacts : sequence of ContactMap
        One entry per contact point, in the order of ``contact_names``.
    outputs : mapping, optional
        ``{our name: FMU variable}`` for :meth:`outputs` (e.g. ``cg_z``,
        ``cg_az``, ``pitch``, ``roll``); Real/Float64 variables of causality
        output, local, parameter or calculatedParameter.
    start_values : mapping, optional
        ``{FMU variable: value}`` set before initialization (parameters,
        inputs, or variables with ``initial`` exact/approx).
    speed : float
        Travel speed [m/s] (contact x positions are kinematic: ``x0 + speed t
        + x_offset``).
    speed_profile : vehicle_models.travel.SpeedProfile, optional
        Prescribed ``v(t)`` instead of ``speed`` (contacts at ``x0 + distance(t) + x_offset``).
        An FMU has no longitudinal-force or acceleration input in the mapping: it gets no
        braking pitch (the pavement still gets the longitudinal tyre forces).
    x0, y0 : float
        Reference-point position at ``t = 0`` [m].
    **options
        The FMU-vehicle options of :data:`vehicle_models.fmu_options.FMU_OPTIONS`
        (the ``[vehicle.fmu]`` keys of a scenario; values checked there):

{options}

    Raises
    ------
    FmuError
        Before any run, for: a missing file, a file that is not a zip or has
        no ``modelDescription.xml``, an FMU without co-simulation interface or
        without a binary for this platform, FMPy validation problems with
        ``strict=True`` (else they are warnings), a mapped
        variable that does not exist (the message lists the FMU's inputs,
        outputs and parameters), of the wrong causality, type or
        variability, a contact mapping incomplete for the causality.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        causality: Causality,
        contacts: Sequence[ContactMap],
        outputs: Mapping[str, str] | None = None,
        start_values: Mapping[str, Any] | None = None,
        speed: float = 0.0,
        x0: float = 0.0,
        y0: float = 0.0,
        speed_profile: Any = None,
        **options: Any,
    ) -> None:
        if causality not in ("motion", "force"):
            raise ValueError(f"FmuVehicle causality = {causality!r} is not one of ['force', 'motion']")
        for name, v, lo, hi in (("speed", speed, -100.0, 100.0), ("x0", x0, -1e6, 1e6), ("y0", y0, -1e6, 1e6)):
            if not (math.isfinite(float(v)) and lo <= float(v) <= hi):
                raise ValueError(f"FmuVehicle {name} = {v!r} is outside the allowed range [{lo:g}, {hi:g}]")
        opts = check_options(options)
        #: the keywords this vehicle was built from (a worker process can build the same one from them)
        self.keywords: dict[str, Any] = dict(
            path=str(path), causality=causality, contacts=tuple(contacts), outputs=dict(outputs or {}),
            start_values=dict(start_values or {}), speed=float(speed), x0=float(x0), y0=float(y0),
            speed_profile=speed_profile, **opts
        )
        equilibrium = opts["equilibrium"]
        settle_time = opts["settle_time"]
        if settle_time is None:
            settle_time = 30.0 if equilibrium == "settle" else 0.0
        contacts = list(contacts)
        if not contacts:
            raise ValueError("FmuVehicle contacts is empty: give at least one ContactMap")
        names = [c.name for c in contacts]
        if len(set(names)) != len(names):
            raise ValueError(f"FmuVehicle contacts have duplicate names: {names}")

        self.path, self._md = open_model_description(path)
        self.causality: Causality = causality
        self.contact_names: tuple[str, ...] = tuple(names)
        self.contacts: tuple[ContactMap, ...] = tuple(contacts)
        self.speed, self.x0, self.y0 = float(speed), float(x0), float(y0)
        self.speed_profile = speed_profile  # a vehicle_models.travel.SpeedProfile or None
        if speed_profile is not None:
            self.speed = speed_profile.speed(0.0)
        self.step_multiple = int(opts["step_multiple"])
        self.equilibrium = equilibrium
        self.settle_time = float(settle_time)
        self.settle_step: float | None = opts["settle_step"]
        self.settle_tol, self.settle_window = float(opts["settle_tol"]), float(opts["settle_window"])
        self.outputs_from: str = opts["outputs_from"]
        self.strict = bool(opts["strict"])
        self.fmu_logging = bool(opts["fmu_logging"])
        self.me_rtol = float(opts["me_rtol"])
        self.instance_name = opts["instance_name"] or self._md.modelName
        #: the run's communication step [s] (:meth:`set_communication_step`; ``None`` until the run sets it)
        self.communication_step: float | None = None

        md = self._md
        self.interface: str = opts["interface"]
        iface = interface_of(self.path, md, self.interface)
        #: driven through model exchange, integrated with CVODE between communication points (:mod:`.fmu_me`)
        self.model_exchange = iface is md.modelExchange
        check_platform(self.path, md, self.interface)
        #: FMPy's validation problems (warnings; errors with ``strict``)
        self.validation_problems: tuple[str, ...] = tuple(validate_fmu_file(self.path, strict=self.strict))
        self.fmi3 = md.fmiVersion.startswith("3")
        cs = iface
        self.model_name: str = md.modelName
        self.can_checkpoint = bool(cs.canGetAndSetFMUstate)
        self.can_serialize = bool(cs.canSerializeFMUstate)
        self.variable_step = self.model_exchange or bool(cs.canHandleVariableCommunicationStepSize)
        self._vars = {v.name: v for v in md.modelVariables}

        # ----- contact mapping
        n = len(contacts)
        if causality == "motion":
            wrong = [(c.name, f) for c in contacts for f in _FORCE_FIELDS if getattr(c, f)]
            if wrong:
                raise FmuError(
                    f"{self._label()}: causality 'motion' contacts map {wrong} (fields of causality 'force')"
                )
            self._in_z = [
                self._real(c.input_z, f"contacts[{i}].input_z", "input", required=True) for i, c in enumerate(contacts)
            ]
            vz = [self._real(c.input_vz, f"contacts[{i}].input_vz", "input") for i, c in enumerate(contacts)]
            self._in_vz_idx = [i for i, v in enumerate(vz) if v is not None]
            self._in_vz = [v for v in vz if v is not None]
            self._out_f = [
                self._real(c.output_force, f"contacts[{i}].output_force", "output", required=True)
                for i, c in enumerate(contacts)
            ]
        else:
            wrong = [(c.name, f) for c in contacts for f in _MOTION_FIELDS if getattr(c, f)]
            if wrong:
                raise FmuError(
                    f"{self._label()}: causality 'force' contacts map {wrong} (fields of causality 'motion')"
                )
            self._in_f = [
                self._real(c.input_force, f"contacts[{i}].input_force", "input", required=True)
                for i, c in enumerate(contacts)
            ]
            self._out_z = [
                self._real(c.output_z, f"contacts[{i}].output_z", "output", required=True)
                for i, c in enumerate(contacts)
            ]
            vz = [self._real(c.output_vz, f"contacts[{i}].output_vz", "output") for i, c in enumerate(contacts)]
            if any(v is not None for v in vz) and not all(v is not None for v in vz):
                raise FmuError(f"{self._label()}: map output_vz for all contacts or for none")
            self._out_vz = [v for v in vz if v is not None]
            for c in contacts:
                if c.stiffness <= 0.0:
                    raise ValueError(
                        f"ContactMap({c.name!r}).stiffness = {c.stiffness!r} must be > 0 for causality 'force' (the tyre law lives in the coupling)"
                    )
        self._z_offset = np.array([c.z_offset for c in contacts])
        self._tyres = TyreSet(
            stiffness=np.array([c.stiffness for c in contacts], dtype=float),
            damping=np.array([c.damping for c in contacts], dtype=float),
            pressure=np.array([c.pressure for c in contacts], dtype=float),
            width=np.array([c.width for c in contacts], dtype=float),
        )
        self._offsets = np.array([[c.x_offset, c.y_offset] for c in contacts], dtype=float)

        # ----- named outputs and start values
        self._output_names = tuple((outputs or {}).keys())
        self._out_named = [
            self._real(var, f"outputs[{key!r}]", ("output", "local", "parameter", "calculatedParameter"), required=True)
            for key, var in (outputs or {}).items()
        ]
        self._start_values = [self._start(name, value) for name, value in (start_values or {}).items()]

        # ----- run-time state
        self._fmu: Any = None
        self._unzip_dir: str | None = None
        self._offset = 0.0  # FMU time - master time [s]
        self._t_fmu = 0.0  # the FMU's current communication point [s]
        self._start_time = 0.0
        self._dt_fixed: float | None = None
        self._surface = np.zeros(n)  # last surface inputs (motion)
        self._surface_vz = np.zeros(n)
        self._forces = np.zeros(n)  # last force inputs (force)
        self._z = np.zeros(n)  # contact heights after the last step (force)
        self._vz = np.zeros(n)
        self._handles: list[Any] = []
        self._in_step_mode = False
        self._me: Any = None  # the CVODE stepper of a model-exchange FMU
        self._errors: list[str] = []  # error messages the FMU logged since the last instantiation
        self._out_ref = np.zeros(len(self._out_named))  # mapped outputs at the last static equilibrium

    # ------------------------------------------------------------------ mapping helpers
    def _label(self) -> str:
        return fmu_label(self.path)

    def _real(
        self, name: str | None, what: str, causality: str | tuple[str, ...], *, required: bool = False
    ) -> int | None:
        """Value reference of a scalar Real/Float64 variable of the expected causality."""
        if not name:
            if required:
                raise FmuError(f"{self._label()}: {what} is required for causality '{self.causality}'")
            return None
        v = self._vars.get(name)
        if v is None:
            raise FmuError(
                f"{self._label()}: variable {name!r} ({what}) does not exist in the FMU. {variable_listing(self._md)}"
            )
        allowed = (causality,) if isinstance(causality, str) else causality
        if v.causality not in allowed:
            raise FmuError(
                f"{self._label()}: variable {name!r} ({what}) has causality {v.causality!r}; it must be "
                f"{' or '.join(repr(a) for a in allowed)}. {variable_listing(self._md)}"
            )
        if v.type not in REAL_TYPES:
            raise FmuError(
                f"{self._label()}: variable {name!r} ({what}) is of type {v.type}; it must be "
                f"{'Float64' if self.fmi3 else 'Real'}"
            )
        if getattr(v, "dimensions", None):
            raise FmuError(f"{self._label()}: variable {name!r} ({what}) is an array; map scalar variables")
        if "input" in allowed and v.variability in ("constant", "fixed", "tunable"):
            raise FmuError(
                f"{self._label()}: input {name!r} ({what}) has variability {v.variability!r}; "
                "it must be continuous or discrete"
            )
        return int(v.valueReference)

    def _start(self, name: str, value: Any) -> tuple[str, int, Any]:
        v = self._vars.get(name)
        if v is None:
            raise FmuError(
                f"{self._label()}: start_values names {name!r}, which does not exist in the FMU. {variable_listing(self._md)}"
            )
        settable = v.causality in ("parameter", "input", "structuralParameter") or v.initial in ("exact", "approx")
        if not settable or v.variability == "constant":
            raise FmuError(
                f"{self._label()}: start value for {name!r} (causality {v.causality!r}, variability "
                f"{v.variability!r}) cannot be set; only parameters, inputs and variables with "
                "initial='exact'/'approx' that are not constant can"
            )
        t = v.type
        try:
            if t in ("Real", "Float64", "Float32"):
                value = float(value)
            elif t in ("Integer", "Enumeration") or t.startswith(("Int", "UInt")):
                if isinstance(value, bool) or int(value) != value:
                    raise TypeError
                value = int(value)
            elif t == "Boolean":
                if not isinstance(value, (bool, np.bool_)):
                    raise TypeError
                value = bool(value)
            elif t == "String":
                if not isinstance(value, str):
                    raise TypeError
            else:
                raise FmuError(f"{self._label()}: start value for {name!r}: variables of type {t} are not supported")
        except (TypeError, ValueError) as exc:
            raise FmuError(f"{self._label()}: start value {value!r} for {name!r} does not fit its type {t}") from exc
        return t, int(v.valueReference), value

    # ------------------------------------------------------------------ FMI lifecycle
    def _instantiate(self, start_time: float, surface_z: NDArray[np.float64] | None = None) -> None:
        """Instantiate, set start values (and surface inputs), initialize at ``start_time``."""
        from fmpy import extract

        self._free_instance()
        if self._unzip_dir is None:
            self._unzip_dir = str(extract(str(self.path), unzipdir=tempfile.mkdtemp(prefix="vpcosim_fmu_")))
            # the extracted copy goes with this object even if terminate() is never called
            self._cleanup = weakref.finalize(self, shutil.rmtree, self._unzip_dir, True)
        md = self._md
        common = dict(
            guid=md.guid,
            unzipDirectory=self._unzip_dir,
            modelIdentifier=interface_of(self.path, md, self.interface).modelIdentifier,
            instanceName=self.instance_name,
        )
        self._errors = []
        try:
            fmu = self._new_instance(common, start_time, self.fmu_logging)
        except Exception as exc:
            if not self.fmu_logging and not self._errors:  # ask again with logging on, for the FMU's reason
                try:
                    self._new_instance(common, start_time, True).freeInstance()
                except Exception:  # noqa: BLE001 - expected: it fails again, now saying why
                    pass
            said = "; the FMU says: " + " | ".join(self._errors) if self._errors else ""
            raise FmuError(f"{self._label()}: instantiation failed: {exc}{said}") from exc
        self._fmu = fmu
        try:
            self._set_start_values()
            if self.fmi3:
                fmu.enterInitializationMode(startTime=start_time)
            else:
                fmu.enterInitializationMode()
            self._build_io()
            if self.causality == "motion" and surface_z is not None:
                self._surface[:] = surface_z
                self._surface_vz[:] = 0.0
                self._set_surface()
            elif self.causality == "force":
                self._io_in.set(self._forces)
            fmu.exitInitializationMode()
            if self.model_exchange:
                from .fmu_me import MeStepper, initialize_model_exchange

                self._me = MeStepper(fmu, md, start_time, self.me_rtol, self._held_inputs,
                                     initialize_model_exchange(fmu, self.fmi3))
        except Exception as exc:
            self._free_instance()
            if isinstance(exc, FmuError):
                raise
            raise FmuError(f"{self._label()}: initialization failed: {exc}") from exc
        self._in_step_mode = True
        self._start_time = float(start_time)
        self._offset = 0.0
        self._t_fmu = float(start_time)
        if self.causality == "force":
            self._z = self._read_z()
            self._vz = self._io_vz.get() if self._io_vz.n else np.zeros(len(self.contacts))

    def _new_instance(self, common: dict, start_time: float, logging_on: bool) -> Any:
        if self.fmi3:
            from fmpy.fmi3 import FMU3Model, FMU3Slave

            fmu = (FMU3Model if self.model_exchange else FMU3Slave)(**common)
            fmu.instantiate(loggingOn=logging_on, logMessage=self._fmi3_log)
        else:
            from fmpy.fmi2 import FMU2Model, FMU2Slave

            fmu = (FMU2Model if self.model_exchange else FMU2Slave)(**common)
            fmu.instantiate(callbacks=self._fmi2_callbacks(), loggingOn=logging_on)
            fmu.setupExperiment(startTime=start_time)
        return fmu

    # FMU log messages -> the Python logger (FMPy's default callbacks print)
    _LOG_LEVELS = (logging.DEBUG, logging.WARNING, logging.WARNING, logging.ERROR, logging.ERROR, logging.DEBUG)

    def _fmu_log(self, status: int, category: bytes | None, message: bytes | None) -> None:
        level = self._LOG_LEVELS[status] if 0 <= status < len(self._LOG_LEVELS) else logging.ERROR
        if level == logging.DEBUG and self.fmu_logging:
            level = logging.INFO
        text = (message or b"").decode("utf-8", "replace")
        cat = (category or b"").decode("utf-8", "replace")
        if level >= logging.ERROR:
            self._errors.append(" ".join(text.split())[:500])
        logger.log(level, "%s [%s] %s", self._label(), cat, text)

    def _fmi3_log(self, _env: Any, status: int, category: bytes, message: bytes) -> None:
        self._fmu_log(int(status), category, message)

    def _fmi2_callbacks(self) -> Any:
        from fmpy.fmi2 import (
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )
        from fmpy.fmi2 import calloc as fmi_calloc
        from fmpy.fmi2 import free as fmi_free

        def log(_component: Any, _instance: bytes, status: int, category: bytes, message: bytes) -> None:
            self._fmu_log(int(status), category, message)

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(log)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmi_calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(fmi_free)
        try:  # FMPy's proxy formats the variadic message before it reaches Python
            from ctypes import byref

            from fmpy.logging import addLoggerProxy

            addLoggerProxy(byref(cb))
        except Exception:  # noqa: BLE001 - without the proxy the unformatted message is logged
            logger.debug("FMPy logger proxy not available", exc_info=True)
        self._log_callback = cb  # kept alive as long as the instance
        return cb

    def _set_start_values(self) -> None:
        fmu = self._fmu
        for t, vr, value in self._start_values:
            if t in ("Real", "Float64"):
                (fmu.setFloat64 if self.fmi3 else fmu.setReal)([vr], [value])
            elif t == "Float32":
                fmu.setFloat32([vr], [value])
            elif t == "Boolean":
                fmu.setBoolean([vr], [value])
            elif t == "String":
                fmu.setString([vr], [value])
            elif self.fmi3:
                getattr(fmu, "set" + ("Int64" if t == "Enumeration" else t))([vr], [value])
            else:
                fmu.setInteger([vr], [value])

    def _build_io(self) -> None:
        f, v3 = self._fmu, self.fmi3
        if self.causality == "motion":
            self._io_in = _RealIO(f, v3, self._in_z)
            self._io_in_vz = _RealIO(f, v3, self._in_vz)
            self._io_out = _RealIO(f, v3, self._out_f)
        else:
            self._io_in = _RealIO(f, v3, self._in_f)
            self._io_out = _RealIO(f, v3, self._out_z)
            self._io_vz = _RealIO(f, v3, self._out_vz)
        self._io_named = _RealIO(f, v3, self._out_named)

    def _free_instance(self) -> None:
        if self._fmu is None:
            return
        fmu, self._fmu = self._fmu, None
        self._me = None  # the solver goes before the instance it calls
        for h in self._handles:
            try:
                fmu.freeFMUState(h)
            except Exception:  # the instance goes anyway
                logger.debug("freeFMUstate failed", exc_info=True)
        self._handles.clear()
        try:
            if self._in_step_mode:
                fmu.terminate()
        except Exception:
            logger.warning("%s: terminate() failed", self._label(), exc_info=True)
        finally:
            self._in_step_mode = False
            try:
                fmu.freeInstance()
            except Exception:
                logger.warning("%s: freeInstance() failed", self._label(), exc_info=True)

    def _ensure(self) -> None:
        if self._fmu is None:
            self._instantiate(self._start_time)

    # ------------------------------------------------------------------ exchange helpers
    def _set_surface(self) -> None:
        self._io_in.set(self._surface)
        if self._io_in_vz.n:
            self._io_in_vz.set(self._surface_vz[self._in_vz_idx])

    def _held_inputs(self) -> NDArray[np.float64]:
        """The inputs held over the next step (a change restarts a model-exchange FMU's solver)."""
        if self.causality == "motion":
            return np.concatenate([self._surface, self._surface_vz])
        return self._forces.copy()

    def _read_z(self) -> NDArray[np.float64]:
        return self._io_out.get() + self._z_offset

    # ------------------------------------------------------------------ VehicleModel protocol
    def initialize(self, start_time: float) -> None:
        """Extract, instantiate and initialize the FMU at ``start_time`` [s].

        On an instance that is already running (e.g. after
        :meth:`static_equilibrium`) only the clock is re-based: master time
        ``start_time`` maps onto the FMU's current time and the state is kept.
        Call :meth:`terminate` first for a fresh start.
        """
        if self._fmu is not None:
            self._offset = self._t_fmu - float(start_time)
            self._start_time = float(start_time)
            logger.debug("%s: clock re-based to master t=%g (FMU t=%g)", self._label(), start_time, self._t_fmu)
            return
        logger.info(
            "%s: FMI %s co-simulation, model %r, causality %r",
            self._label(),
            self._md.fmiVersion,
            self.model_name,
            self.causality,
        )
        self._instantiate(float(start_time))

    def contact_offsets(self) -> NDArray[np.float64]:
        """Contact points relative to the reference point ``(x0 + speed t, y0)``, ``(n, 2)`` [m] (a copy).

        ``contact_xy(t)`` is ``offsets + (x0 + speed t, y0)``: the coupling's compiled exchange
        computes the points itself from these constants.
        """
        return self._offsets.copy()

    def contact_xy(self, t: float) -> NDArray[np.float64]:
        xy = self._offsets.copy()
        sp = self.speed_profile
        xy[:, 0] += self.x0 + (self.speed * t if sp is None else sp.distance(t))
        xy[:, 1] += self.y0
        return xy

    def tyres(self) -> TyreSet:
        return self._tyres

    def contact_motion(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(z, vz) of each undeformed tyre's lowest point [m], [m/s] (causality ``"force"``)."""
        if self.causality != "force":
            raise FmuError(
                f"{self._label()}: contact_motion() is for causality 'force'; this vehicle has causality 'motion'"
            )
        self._ensure()
        return self._z.copy(), self._vz.copy()

    def set_contact_forces(self, fz: NDArray[np.float64]) -> None:
        """Contact forces [N], positive up, held over the next step (causality ``"force"``)."""
        if self.causality != "force":
            raise FmuError(
                f"{self._label()}: set_contact_forces() is for causality 'force'; this vehicle has causality 'motion'"
            )
        self._ensure()
        self._forces[:] = np.asarray(fz, dtype=float).reshape(-1)
        self._io_in.set(self._forces)

    def set_surface_motion(self, z: NDArray[np.float64], vz: NDArray[np.float64]) -> None:
        """Surface height [m] and velocity [m/s] under each contact, held over the next step (causality ``"motion"``)."""
        if self.causality != "motion":
            raise FmuError(
                f"{self._label()}: set_surface_motion() is for causality 'motion'; this vehicle has causality 'force'"
            )
        self._ensure()
        self._surface[:] = np.asarray(z, dtype=float).reshape(-1)
        self._surface_vz[:] = np.asarray(vz, dtype=float).reshape(-1)
        self._set_surface()

    def contact_forces(self) -> NDArray[np.float64]:
        """Contact forces [N]: the FMU's outputs (motion) or the forces last set (force)."""
        if self.causality == "force":
            return self._forces.copy()
        self._ensure()
        return self._io_out.get()

    def step(self, t: float, dt: float) -> None:
        """Advance from ``t`` to ``t + dt`` [s] with the inputs last set (zero-order hold)."""
        self._ensure()
        dt = float(dt)
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"FmuVehicle.step dt = {dt!r} must be a positive finite step [s]")
        self._check_dt(dt)
        self._do_step(t + self._offset, dt)

    def _check_dt(self, dt: float) -> None:
        if not self.variable_step:
            if self._dt_fixed is None:
                self._dt_fixed = dt
            elif abs(dt - self._dt_fixed) > 1e-12 * self._dt_fixed:
                raise FmuError(
                    f"{self._label()}: communication step {dt!r} s differs from the first one "
                    f"({self._dt_fixed!r} s) and the FMU cannot handle variable communication step sizes "
                    "(canHandleVariableCommunicationStepSize=false); use one step size throughout "
                    "(settle_step included)"
                )

    def _do_step(self, tc: float, dt: float) -> None:
        """``doStep`` from the FMU time ``tc`` [s]; refresh the contact motion (causality "force")."""
        fmu = self._fmu
        try:
            if self.model_exchange:
                self._me.advance(tc, dt)
            elif self.fmi3:
                _event, terminate, early, last = fmu.doStep(tc, dt)
                if terminate:
                    raise FmuError(f"{self._label()}: doStep(t={tc!r}, dt={dt!r}) asked to terminate the simulation")
                if early and last < tc + dt * (1.0 - 1e-12):
                    raise FmuError(f"{self._label()}: doStep(t={tc!r}, dt={dt!r}) returned early at t={last!r}")
            else:
                fmu.doStep(tc, dt)
        except FmuError:
            raise
        except Exception as exc:
            status = getattr(exc, "status", None)
            fixed = getattr(self._md.coSimulation, "fixedInternalStepSize", None)
            de = self._md.defaultExperiment
            hint = []
            if status == 2:
                hint.append("the FMU discarded the step (fmiDiscard): it refuses this communication step size")
            hint.append(f"canHandleVariableCommunicationStepSize={str(self.variable_step).lower()}")
            if fixed:
                hint.append(f"fixedInternalStepSize={fixed}")
            if de is not None and de.stepSize:
                hint.append(f"default experiment stepSize={de.stepSize}")
            raise FmuError(
                f"{self._label()}: doStep(currentCommunicationPoint={tc!r}, communicationStepSize={dt!r}) "
                f"failed: {exc}; {'; '.join(hint)}"
            ) from exc
        self._t_fmu = tc + dt
        if self.causality == "force":
            z = self._read_z()
            self._vz = self._io_vz.get() if self._io_vz.n else (z - self._z) / dt
            self._z = z

    def set_communication_step(self, dt: float) -> None:
        """The run's communication step [s]: the default settling step from now on.

        The coupled run calls this once the pavement's step is known
        (``dt * step_multiple``). An FMU that cannot handle variable
        communication steps and has already stepped with another step is
        re-instantiated at the next :meth:`static_equilibrium`.
        """
        dt = float(dt)
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"FmuVehicle communication step = {dt!r} must be a positive finite step [s]")
        self.communication_step = dt
        if not self.variable_step and self._dt_fixed is not None and abs(self._dt_fixed - dt) > 1e-12 * dt:
            self._free_instance()
            self._dt_fixed = None

    def static_equilibrium(self, surface_z: NDArray[np.float64]) -> NDArray[np.float64]:
        """Bring the vehicle to rest on the fixed surface and return the contact forces [N].

        See the module docstring for the two methods (``equilibrium``) and
        the settling step. The mapped outputs at the state reached are the
        reference of :meth:`outputs` (``outputs_from = "static"``).

        Raises
        ------
        FmuError
            If settling diverges (the message names the step used) or does
            not settle within ``settle_time``.
        """
        s = np.asarray(surface_z, dtype=float).reshape(-1)
        if s.shape != (len(self.contacts),):
            raise ValueError(f"surface_z has shape {s.shape}, expected ({len(self.contacts)},)")
        if self.equilibrium == "initial":
            self._instantiate(self._start_time, s if self.causality == "motion" else None)
        else:
            self._ensure()
        if self.causality == "motion":
            self.set_surface_motion(s, np.zeros_like(s))
        if self.settle_time > 0.0:
            self._settle_adaptive(s)
        f = self._forces_on(s)
        if self.causality == "force":
            self.set_contact_forces(f)
        self._out_ref[:] = 0.0
        if self.outputs_from == "static":
            self._out_ref[:] = self._io_named.get()
        return f

    def _forces_on(self, s: NDArray[np.float64]) -> NDArray[np.float64]:
        if self.causality == "motion":
            return self._io_out.get()
        from .tyre_law import tyre_force

        t = self._tyres
        return np.asarray(tyre_force(s - self._z, -self._vz, t.stiffness, t.damping), dtype=float)

    def settle_steps(self) -> tuple[float, bool]:
        """The first settling step [s] and whether smaller ones may be tried after a divergence.

        ``settle_step`` if given (fixed); else the run's communication step
        (fixed: the run itself steps with it); else, before the run's step is
        known, the FMU's default-experiment step capped at 1 ms (or 1 ms), halved
        on divergence down to 1 us.
        """
        if self.settle_step is not None:
            return float(self.settle_step), False
        if self.communication_step is not None:
            return float(self.communication_step), False
        de = self._md.defaultExperiment
        h = 1e-3
        if de is not None and de.stepSize:
            try:
                h = min(h, float(de.stepSize))
            except (TypeError, ValueError):
                pass
        return h, True

    def _settle_adaptive(self, s: NDArray[np.float64]) -> None:
        h, adaptive = self.settle_steps()
        while True:
            try:
                self._settle(s, h, adaptive)
                return
            except _Diverged as exc:
                if not adaptive or h / 2.0 < 1e-6:
                    how = (
                        "settle_step given" if self.settle_step is not None
                        else "the run's communication step" if self.communication_step is not None
                        else "halved down to 1 us"
                    )
                    raise FmuError(
                        f"{self._label()}: settling on the fixed surface diverged with settle step {h:.6g} s "
                        f"({how}): {exc}. The FMU is not stable at this communication step: give a smaller "
                        "settle_step (and a run step the FMU is stable at), add damping, or use "
                        "equilibrium = 'initial' for an FMU that starts at rest"
                    ) from None
                logger.info("%s: settling diverged at step %.3g s (%s); retrying at %.3g s", self._label(), h, exc, h / 2)
                h /= 2.0
                self._settle_restart(s)

    def _settle_restart(self, s: NDArray[np.float64]) -> None:
        """A retry starts from a fresh instance (an FMU's own saved state need not hold all of it)."""
        self._instantiate(self._start_time, s if self.causality == "motion" else None)
        self._dt_fixed = None
        if self.causality == "motion":
            self.set_surface_motion(s, np.zeros_like(s))

    def _settle(self, s: NDArray[np.float64], dt: float, adaptive: bool = False) -> None:
        n_total = int(math.ceil(self.settle_time / dt - 1e-9))
        n_window = max(2, int(math.ceil(self.settle_window / dt - 1e-9)))
        f_lo = np.full(len(self.contacts), np.inf)
        f_hi = -f_lo
        spread = math.inf
        first_peak = None  # largest |F| of the first window [N]
        growing = 0
        last_spread = math.inf
        spreads: list[float] = []
        peak = 0.0
        f = self._forces_on(s)
        for k in range(1, n_total + 1):
            if self.causality == "force":
                self.set_contact_forces(f)
            self._check_dt(dt)
            try:
                self._do_step(self._t_fmu, dt)
            except FmuError as exc:
                raise _Diverged(f"the FMU failed at t = {k * dt:.4g} s of settling: {exc}") from None
            self._offset += dt  # the master clock stands still while the FMU clock runs on
            f = self._forces_on(s)
            if not np.all(np.isfinite(f)):
                raise _Diverged(f"contact force {f.tolist()} N is not finite after {k * dt:.4g} s")
            np.minimum(f_lo, f, out=f_lo)
            np.maximum(f_hi, f, out=f_hi)
            peak = max(peak, float(np.max(np.abs(f))))
            if first_peak is not None and peak > 1e4 * max(first_peak, 1.0):
                raise _Diverged(
                    f"contact force grew to {peak:.3e} N, 1e4 x the {first_peak:.3e} N of the first "
                    f"{n_window * dt:.3g} s, after {k * dt:.4g} s"
                )
            if k % n_window == 0:
                if first_peak is None:
                    first_peak = peak
                scale = max(float(np.max(np.abs(f))), 1e-300)
                spread = float(np.max(f_hi - f_lo)) / scale
                if spread <= self.settle_tol:
                    logger.info(
                        "%s: settled in %.3f s at step %.3g s (force spread %.2e over %.3f s)",
                        self._label(),
                        k * dt,
                        dt,
                        spread,
                        n_window * dt,
                    )
                    return
                growing = growing + 1 if spread > 2.0 * last_spread and spread > 1e-3 else 0
                if growing >= 3:
                    raise _Diverged(
                        f"the force spread over {n_window * dt:.3g} s windows doubled 3 times in a row "
                        f"(now {spread:.3e} of the force) after {k * dt:.4g} s"
                    )
                last_spread = spread
                spreads.append(spread)
                if adaptive and len(spreads) >= 5 and spread > 0.7 * spreads[-5]:
                    raise _Diverged(
                        f"the force spread did not shrink ({spreads[-5]:.3e} -> {spread:.3e} of the force over "
                        f"4 windows of {n_window * dt:.3g} s) after {k * dt:.4g} s"
                    )
                f_lo[:] = np.inf
                f_hi[:] = -np.inf
        raise FmuError(
            f"{self._label()}: did not settle on the fixed surface within settle_time={self.settle_time} s "
            f"at settle step {dt:.6g} s (relative force spread {spread:.3e} over the last {n_window * dt:.3f} s "
            f"> settle_tol={self.settle_tol:g}); increase settle_time, add damping, or use an FMU that starts "
            "at rest (equilibrium = 'initial')"
        )

    def outputs(self) -> dict[str, float]:
        """Mapped scalar outputs ``{our name: value}`` [SI]."""
        self._ensure()
        return dict(zip(self._output_names, (self._io_named.get() - self._out_ref).tolist(), strict=True))

    def get_state(self) -> dict[str, NDArray[np.float64]]:
        """FMU state (serialized bytes as ``uint8`` where possible) plus the adapter's own state."""
        if not self.can_checkpoint:
            raise FmuError(f"{self._label()}: this FMU cannot be checkpointed (canGetAndSetFMUstate=false)")
        self._ensure()
        fmu = self._fmu
        handle = fmu.getFMUState()  # FMPy gives FMI 2 slaves the FMI 3 method names as aliases
        if self.can_serialize:
            data = fmu.serializeFMUState(handle)
            fmu.freeFMUState(handle)
            fmu_state = np.frombuffer(data, dtype=np.uint8).copy()
            kind = 1.0
        else:
            self._handles.append(handle)
            fmu_state = np.empty(1, dtype=object)  # an opaque in-process handle (no serialization)
            fmu_state[0] = handle
            kind = 0.0
        return {
            "fmu_state": fmu_state,
            "serialized": np.array([kind]),
            "guid": np.frombuffer(self._md.guid.encode(), dtype=np.uint8).copy(),
            "offset": np.array([self._offset]),
            "t_fmu": np.array([self._t_fmu]),
            "start_time": np.array([self._start_time]),
            "surface": np.stack([self._surface, self._surface_vz]),
            "forces": self._forces.copy(),
            "z": np.stack([self._z, self._vz]),
            "out_ref": self._out_ref.copy(),
        }

    def set_state(self, state: dict[str, NDArray[np.float64]]) -> None:
        """Restore a state from :meth:`get_state` (of this or another instance of the same FMU)."""
        if not self.can_checkpoint:
            raise FmuError(f"{self._label()}: this FMU cannot be checkpointed (canGetAndSetFMUstate=false)")
        guid = bytes(np.asarray(state["guid"], dtype=np.uint8)).decode()
        if guid != self._md.guid:
            raise FmuError(
                f"{self._label()}: the checkpoint belongs to another FMU (guid {guid!r}, this FMU {self._md.guid!r})"
            )
        self._ensure()
        fmu = self._fmu
        if float(state["serialized"][0]) == 1.0:
            data = bytes(np.asarray(state["fmu_state"], dtype=np.uint8))
            h = fmu.deserializeFMUState(data)
            fmu.setFMUState(h)
            fmu.freeFMUState(h)
        else:
            h = state["fmu_state"][0]
            if not any(h is x for x in self._handles):
                raise FmuError(
                    f"{self._label()}: the checkpoint holds an FMU state handle of another instance; "
                    "this FMU cannot serialize its state (canSerializeFMUstate=false)"
                )
            fmu.setFMUState(h)
        self._offset = float(state["offset"][0])
        self._t_fmu = float(state["t_fmu"][0])
        self._start_time = float(state["start_time"][0])
        self._surface[:], self._surface_vz[:] = np.asarray(state["surface"], dtype=float)
        self._forces[:] = np.asarray(state["forces"], dtype=float)
        self._z[:], self._vz[:] = np.asarray(state["z"], dtype=float)
        if "out_ref" in state:
            self._out_ref[:] = np.asarray(state["out_ref"], dtype=float)
        if self.causality == "motion":
            self._set_surface()
        else:
            self._io_in.set(self._forces)
        if self.model_exchange:
            self._me.reset(self._t_fmu)

    def terminate(self) -> None:
        """Terminate and free the FMU instance, delete the extracted files."""
        self._free_instance()
        if self._unzip_dir is not None:
            self._cleanup()
            self._unzip_dir = None

    def __enter__(self) -> FmuVehicle:
        return self

    def __exit__(self, *exc: object) -> None:
        self.terminate()

    def __repr__(self) -> str:
        return (
            f"FmuVehicle({str(self.path)!r}, causality={self.causality!r}, FMI {self._md.fmiVersion}, "
            f"contacts={list(self.contact_names)})"
        )


FmuVehicle.__doc__ = (FmuVehicle.__doc__ or "").replace(
    "{options}",
    "\n".join(f"        ``{o.name}`` ({describe_option(o)}{'' if o.default is None else f'; default {o.default!r}'}): "
              f"{o.doc}" for o in FMU_OPTIONS),
)


# --------------------------------------------------------------------------- config
def config_keys() -> tuple[str, ...]:
    """The keys of a ``[vehicle.fmu]`` table :func:`fmu_vehicle_from_config` takes.

    Derived from the :class:`FmuVehicle` signature (``path`` and its named
    keywords) and :data:`~vehicle_models.fmu_options.FMU_OPTIONS`: no list of its own.
    """
    named = [
        p.name
        for p in inspect.signature(FmuVehicle.__init__).parameters.values()
        if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and p.name != "self"
    ]
    return (*named, *OPTION_NAMES)


def fmu_vehicle_from_config(section: Mapping[str, Any], base_dir: str | os.PathLike | None = None) -> FmuVehicle:
    """Build an :class:`FmuVehicle` from a ``[vehicle.fmu]`` table (a plain mapping).

    The scenario loader (``cosim.config``) validates the same keys with ranges
    before any run; this is the path for a table read without it.

    Parameters
    ----------
    section : mapping
        The parsed TOML table: :func:`config_keys` (``contacts`` an array of
        tables with :class:`ContactMap` fields). Unknown keys are errors.
    base_dir : path, optional
        Directory a relative ``path`` is resolved against (the scenario file's).
    """
    allowed_keys = config_keys()
    unknown = sorted(set(section) - set(allowed_keys))
    if unknown:
        raise ValueError(f"[vehicle.fmu] has unknown key(s) {unknown}; allowed: {sorted(allowed_keys)}")
    if "path" not in section or "causality" not in section or "contacts" not in section:
        raise ValueError("[vehicle.fmu] needs 'path', 'causality' and [[vehicle.fmu.contacts]]")
    allowed = {f.name for f in fields(ContactMap)}
    contacts = []
    for i, c in enumerate(section["contacts"]):
        bad = sorted(set(c) - allowed)
        if bad:
            raise ValueError(f"[[vehicle.fmu.contacts]] #{i} has unknown key(s) {bad}; allowed: {sorted(allowed)}")
        contacts.append(ContactMap(**c))
    kw = {k: v for k, v in section.items() if k not in ("path", "contacts")}
    path = Path(section["path"])
    if base_dir is not None and not path.is_absolute():
        path = Path(base_dir) / path
    return FmuVehicle(path, contacts=contacts, **kw)
