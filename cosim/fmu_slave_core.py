"""The logic of vpcosim's exported vehicle FMUs, shared by the FMI 2.0 and FMI 3.0 slaves.

:mod:`cosim.fmu_slave` (PythonFMU, FMI 2.0) and :mod:`cosim.fmu_slave3`
(PythonFMU3, FMI 3.0) are the scripts :func:`cosim.fmu_export.export_vehicle_fmu`
copies into an FMU; each is a thin class over :class:`VehicleSlaveCore`,
which the FMU imports from the host's installed vpcosim (the FMU's
``documentation/requirements.txt`` says which). The subclass gives the
variable API of its PythonFMU: ``C``, ``V``, ``I`` (causality, variability,
initial enums), ``REAL`` and ``BOOLEAN`` (variable classes).
"""
import importlib.util
import json
import math
import os

import numpy as np


class VehicleSlaveCore:
    """Contacts, outputs and parameters of one exported Exudyn vehicle (see :mod:`cosim.fmu_export`)."""

    author = "vpcosim"

    def setup_vehicle(self, default_experiment):
        """Read ``resources/vehicle.json``, register the variables (called from the slave's ``__init__``)."""
        if importlib.util.find_spec("exudyn") is None:
            raise ImportError(
                "this vpcosim vehicle FMU needs exudyn in the Python that loads it (pip install exudyn; "
                "see documentation/requirements.txt in the FMU)"
            )
        with open(os.path.join(self.resources, "vehicle.json"), encoding="utf-8") as fh:
            self._spec = json.load(fh)
        spec = self._spec
        self.modelName = spec["model_name"]
        self.description = spec["description"]
        self.default_experiment = default_experiment(start_time=0.0, stop_time=1.0, step_size=spec["default_step"])
        names = spec["contacts"]
        n = len(names)
        self._names = names
        self._surface = np.zeros(n)
        self._surface_vz = np.zeros(n)
        self._k = np.array(spec["stiffness"], dtype=float)
        self._c = np.array(spec["damping"], dtype=float)
        self.max_substep = float(spec["max_substep"])
        self.extrapolate = bool(spec["extrapolate"])
        self.equilibrium_at_init = bool(spec["equilibrium_at_init"])
        self._vehicle = None
        self._f_prev = np.zeros(n)
        self._n_steps = 0
        self._out = None
        self._fz_cache = None
        C, V, I, Real, Boolean = self.C, self.V, self.I, self.REAL, self.BOOLEAN

        def reg(var):
            self.register_variable(var, nested=False)

        for i, c in enumerate(names):
            reg(Real(f"{c}.z", causality=C.input, variability=V.continuous, start=0.0,
                     description="surface height under the contact [m]",
                     getter=lambda i=i: float(self._surface[i]), setter=lambda v, i=i: self._set_surface(i, v)))
            reg(Real(f"{c}.vz", causality=C.input, variability=V.continuous, start=0.0,
                     description="surface vertical velocity under the contact [m/s]",
                     getter=lambda i=i: float(self._surface_vz[i]), setter=lambda v, i=i: self._set_surface_vz(i, v)))
        for i, c in enumerate(names):
            reg(Real(f"{c}.fz", causality=C.output, variability=V.continuous,
                     description="contact force on the tyre [N], positive up (tyre law at the current state and inputs)",
                     getter=lambda i=i: float(self._forces()[i])))
        for key in spec["outputs"]:
            reg(Real(key, causality=C.output, variability=V.continuous, description=spec["output_descriptions"].get(key, ""),
                     getter=lambda key=key: float(self._outputs()[key])))
        for i, c in enumerate(names):
            for field, unit in (("x_offset", "m"), ("y_offset", "m"), ("pressure", "Pa"), ("width", "m")):
                val = float(spec[field][i])
                reg(Real(f"{c}.{field}", causality=C.output, variability=V.constant, initial=I.exact, start=val,
                         description=f"{field} of contact {c} [{unit}]", getter=lambda val=val: val))
        for i, c in enumerate(names):
            reg(Real(f"{c}.stiffness", causality=C.parameter, variability=V.fixed, start=float(self._k[i]),
                     description="tyre stiffness [N/m]",
                     getter=lambda i=i: float(self._k[i]), setter=lambda v, i=i: self._k.__setitem__(i, v)))
            reg(Real(f"{c}.damping", causality=C.parameter, variability=V.fixed, start=float(self._c[i]),
                     description="tyre damping [N s/m]",
                     getter=lambda i=i: float(self._c[i]), setter=lambda v, i=i: self._c.__setitem__(i, v)))
        reg(Real("max_substep", causality=C.parameter, variability=V.fixed, start=self.max_substep,
                 description="longest internal Exudyn step [s]"))
        reg(Boolean("extrapolate", causality=C.parameter, variability=V.fixed, start=self.extrapolate,
                    description="drive the vehicle with max(1.5 F_n - 0.5 F_(n-1), 0)"))
        reg(Boolean("equilibrium_at_init", causality=C.parameter, variability=V.fixed, start=self.equilibrium_at_init,
                    description="solve the static equilibrium on the initial surface inputs"))

    # -- helpers ------------------------------------------------------------
    def _set_surface(self, i, v):
        self._surface[i] = v
        self._fz_cache = None

    def _set_surface_vz(self, i, v):
        self._surface_vz[i] = v
        self._fz_cache = None

    def _veh(self):
        if self._vehicle is None:
            from cosim.fmu_export import vehicle_from_spec

            self._vehicle = vehicle_from_spec(self._spec)
        return self._vehicle

    def _forces(self):
        if self._fz_cache is None:
            from cosim.tyre import tyre_force

            z, vz = self._veh().contact_motion()
            self._fz_cache = np.asarray(tyre_force(self._surface - z, self._surface_vz - vz, self._k, self._c), dtype=float)
        return self._fz_cache

    def _outputs(self):
        if self._out is None:
            self._out = self._veh().outputs()
        return self._out

    # -- FMI ----------------------------------------------------------------
    def exit_initialization_mode(self):
        veh = self._veh()
        veh.initialize(0.0)
        if self.equilibrium_at_init:
            self._f_prev = np.asarray(veh.static_equilibrium(self._surface.copy()), dtype=float)
        self._fz_cache = None
        self._out = None
        self._n_steps = 0

    def advance(self, current_time, step_size):
        """One communication step of the vehicle (the slave's ``do_step``)."""
        veh = self._veh()
        f = self._forces().copy()
        if self.extrapolate and self._n_steps > 0:
            fv = np.maximum(1.5 * f - 0.5 * self._f_prev, 0.0)
        else:
            fv = f
        veh.set_contact_forces(fv)
        n_sub = max(1, int(math.ceil(step_size / self.max_substep - 1e-9)))
        h = step_size / n_sub
        t = current_time
        for k in range(n_sub):
            veh.step(current_time + k * h, h)
        self._f_prev = f
        self._n_steps += 1
        self._fz_cache = None
        self._out = None

    def terminate(self):
        if self._vehicle is not None:
            self._vehicle.terminate()
            self._vehicle = None

    def _get_fmu_state(self):
        st = {k: np.asarray(v).tolist() for k, v in self._veh().get_state().items()}
        return {"vehicle": st, "surface": self._surface.tolist(), "surface_vz": self._surface_vz.tolist(),
                "k": self._k.tolist(), "c": self._c.tolist(), "f_prev": self._f_prev.tolist(),
                "n_steps": self._n_steps, "max_substep": self.max_substep, "extrapolate": self.extrapolate}

    def _set_fmu_state(self, state):
        self._veh().set_state({k: np.asarray(v, dtype=float) for k, v in state["vehicle"].items()})
        self._surface[:] = state["surface"]
        self._surface_vz[:] = state["surface_vz"]
        self._k[:] = state["k"]
        self._c[:] = state["c"]
        self._f_prev[:] = state["f_prev"]
        self._n_steps = int(state["n_steps"])
        self.max_substep = float(state["max_substep"])
        self.extrapolate = bool(state["extrapolate"])
        self._fz_cache = None
        self._out = None
