"""Builders of small test FMUs with known analytic behaviour (PythonFMU / PythonFMU3).

Quarter cars, coordinates from the reference configuration (springs
unstressed, undeformed tyre's lowest point at ``z = 0``, the wheel's lowest
point = the unsprung displacement ``z_u``)::

    m_s z_s'' = -k_s (z_s - z_u) - c_s (z_s' - z_u') - m_s g
    m_u z_u'' =  k_s (z_s - z_u) + c_s (z_s' - z_u') - m_u g + F

``"motion"`` FMU (causality a, contains its tyre): inputs ``tyre.z``,
``tyre.vz`` (surface height / velocity, held over a step), output ``tyre.fz``
= ``F = max(0, k_t d + c_t d')`` for ``d = z_r - z_u > 0`` (else 0; the law of
:func:`cosim.tyre.tyre_force`), evaluated from the current state and inputs.

``"force"`` FMU (causality b, no tyre): input ``tyre.fz`` = ``F`` (held over
a step), outputs ``tyre.z`` = ``z_u``, ``tyre.vz`` = ``z_u'`` and
``wheel_centre_z`` = ``z_u + radius``.

Both integrate with classical RK4 in ``ceil(dt / h_max)`` equal sub-steps
and refuse (return ``False`` -> ``fmi2Discard``) steps longer than the
parameter ``max_step``. Outputs: ``cg_z`` = ``z_s``, ``cg_vz``, ``cg_az``,
``wheel_z`` = ``z_u`` (absolute, from the reference configuration) and the
Integer ``n_steps``. Parameters ``ms, mu, ks, cs, kt, ct, g, h_max,
max_step, radius`` and the initial state ``zs0, zu0, vs0, vu0``.
"""

from __future__ import annotations

import shutil
import textwrap
import zipfile
from pathlib import Path

__all__ = [
    "CAR_A",
    "CAR_B",
    "quarter_car_source",
    "quarter_car_me_source",
    "STIFF",
    "stiff_euler_source",
    "build_test_fmu",
    "copy_without_binary",
    "copy_as_model_exchange_only",
    "copy_without_interfaces",
    "copy_without_model_description",
    "write_not_a_zip",
]

CAR_A = dict(ms=2400.0, mu=320.0, ks=4.0e5, cs=1.5e4, kt=1.0e6, ct=2.0e3)
"""Quarter car A (about the EQ1168G1 front corner)."""

CAR_B = dict(ms=1500.0, mu=200.0, ks=2.5e5, cs=8.0e3, kt=8.0e5, ct=1.5e3)
"""Quarter car B (different masses and springs), for the swapping test."""

_DYNAMICS = """
    def _tyre(self, zu, vu):
        d = self.zr - zu
        if d <= 0.0:
            return 0.0
        return max(0.0, self.kt * d + self.ct * (self.vr - vu))

    def _force(self, zu, vu):
        return {force_expr}

    def _rhs(self, zs, zu, vs, vu):
        fs = self.ks * (zs - zu) + self.cs * (vs - vu)
        return vs, vu, (-fs - self.ms * self.g) / self.ms, (fs - self.mu * self.g + self._force(zu, vu)) / self.mu

    def _acc_s(self):
        return self._rhs(self.zs, self.zu, self.vs, self.vu)[2]

    def exit_initialization_mode(self):
        self.zs, self.zu, self.vs, self.vu = self.zs0, self.zu0, self.vs0, self.vu0

    def do_step(self, current_time, step_size):
        if step_size > self.max_step:
            return False
        n = max(1, int(math.ceil(step_size / self.h_max - 1e-9)))
        h = step_size / n
        x = (self.zs, self.zu, self.vs, self.vu)
        for _ in range(n):
            k1 = self._rhs(*x)
            k2 = self._rhs(*[a + 0.5 * h * b for a, b in zip(x, k1)])
            k3 = self._rhs(*[a + 0.5 * h * b for a, b in zip(x, k2)])
            k4 = self._rhs(*[a + h * b for a, b in zip(x, k3)])
            x = tuple(a + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4))
        self.zs, self.zu, self.vs, self.vu = x
        self.n_steps += 1
        {time_update}
        return True
"""


def quarter_car_source(class_name: str, causality: str, *, fmi: int = 2, **params: float) -> str:
    """Python source of a quarter-car slave class.

    Parameters
    ----------
    class_name : str
        Class (= FMI model) name; use a distinct one per distinct FMU, since
        PythonFMU imports the slave module by name into the running process.
    causality : {"motion", "force"}
    fmi : {2, 3}
        PythonFMU (FMI 2.0) or PythonFMU3 (FMI 3.0).
    **params : float
        Defaults of ``ms, mu, ks, cs, kt, ct`` (and ``g, h_max, max_step,
        radius, zs0, zu0, vs0, vu0``).
    """
    p = dict(CAR_A)
    p.update(g=9.81, h_max=2.5e-4, max_step=1.0, radius=0.5, zs0=0.0, zu0=0.0, vs0=0.0, vu0=0.0)
    p.update(params)
    if fmi == 2:
        base = "Fmi2Slave"
        head = (
            "from pythonfmu import Fmi2Slave, Fmi2Causality as C, Fmi2Variability as V, Real as Float, Integer as Int\n"
        )
        time_reg = ""
        time_update = ""
    else:
        base = "Fmi3Slave"  # PythonFMU3 finds the class by this literal base name
        head = (
            "from pythonfmu3 import Fmi3Slave, Fmi3Causality as C, Fmi3Variability as V, "
            "Float64 as Float, Int32 as Int\n"
        )
        time_reg = (
            "        self.time = 0.0\n"
            '        self.register_variable(Float("time", causality=C.independent, variability=V.continuous))\n'
        )
        time_update = "self.time = current_time + step_size"
    names = ", ".join(repr(k) for k in p)
    init_params = "\n".join(f"        self.{k} = {float(v)!r}" for k, v in p.items())
    if causality == "motion":
        io = textwrap.dedent("""\
            self.register_variable(Float("tyre.z", causality=C.input, start=0.0, getter=lambda: self.zr, setter=lambda v: setattr(self, "zr", v)), nested=False)
            self.register_variable(Float("tyre.vz", causality=C.input, start=0.0, getter=lambda: self.vr, setter=lambda v: setattr(self, "vr", v)), nested=False)
            self.register_variable(Float("tyre.fz", causality=C.output, getter=lambda: self._tyre(self.zu, self.vu)), nested=False)
            """)
        force_expr = "self._tyre(zu, vu)"
        desc = "test quarter car containing its tyre (causality motion)"
    elif causality == "force":
        io = textwrap.dedent("""\
            self.register_variable(Float("tyre.fz", causality=C.input, start=0.0, getter=lambda: self.f_in, setter=lambda v: setattr(self, "f_in", v)), nested=False)
            self.register_variable(Float("tyre.z", causality=C.output, getter=lambda: self.zu), nested=False)
            self.register_variable(Float("tyre.vz", causality=C.output, getter=lambda: self.vu), nested=False)
            self.register_variable(Float("wheel_centre_z", causality=C.output, getter=lambda: self.zu + self.radius))
            """)
        force_expr = "self.f_in"
        desc = "test quarter car without tyre (causality force)"
    else:
        raise ValueError(f"causality = {causality!r} is not one of ['force', 'motion']")
    io = textwrap.indent(io, "        ")
    return (
        "import math\n" + head + "\n\n"
        f"class {class_name}({base}):\n"
        f"    description = {desc!r}\n\n"
        "    def __init__(self, **kwargs):\n"
        "        super().__init__(**kwargs)\n"
        f"{init_params}\n"
        "        self.zr = 0.0\n        self.vr = 0.0\n        self.f_in = 0.0\n"
        "        self.zs = 0.0\n        self.zu = 0.0\n        self.vs = 0.0\n        self.vu = 0.0\n"
        "        self.n_steps = 0\n"
        f"{time_reg}"
        f"        for name in ({names}):\n"
        "            self.register_variable(Float(name, causality=C.parameter, variability=V.fixed))\n"
        f"{io}"
        '        self.register_variable(Float("cg_z", causality=C.output, getter=lambda: self.zs))\n'
        '        self.register_variable(Float("cg_vz", causality=C.output, getter=lambda: self.vs))\n'
        '        self.register_variable(Float("cg_az", causality=C.output, getter=self._acc_s))\n'
        '        self.register_variable(Float("wheel_z", causality=C.output, getter=lambda: self.zu))\n'
        '        self.register_variable(Int("n_steps", causality=C.output, variability=V.discrete))\n'
        '        for name in ("zs", "zu", "vs", "vu"):\n'
        "            self.register_variable(Float(name, causality=C.local))\n"
        + _DYNAMICS.format(force_expr=force_expr, time_update=time_update)
    )


STIFF = dict(m=500.0, f=120.0, zeta=0.04)
"""The stiff test FMU: natural frequency 120 Hz, damping ratio 4 %."""


def stiff_euler_source(class_name: str, *, m: float, f: float, zeta: float, default_step: float = 2e-3) -> str:
    """A stiff, lightly damped one-mass FMU with a fixed-step forward-Euler solver (PythonFMU, FMI 2.0).

    The failure mode of a tool-exported FMU whose internal solver takes one
    explicit Euler step per communication step (as OpenModelica's default
    co-simulation solver does): the mass ``m`` on a bilateral spring-damper
    ``k = m (2 pi f)^2``, ``c = 2 zeta sqrt(k m)`` to the surface input::

        m z'' = F - m g,   F = k (z_r - z) + c (v_r - v)   (output ``tyre.fz``, force on the mass)

    Forward Euler is stable only for ``h < 2 zeta / omega`` (1.06e-4 s for
    120 Hz, 4 %). Inputs ``tyre.z``, ``tyre.vz``; outputs ``tyre.fz``,
    ``cg_z`` = ``z``; parameters ``m, k, c, g, z0, v0``. The default
    experiment's step is ``default_step`` (an OpenModelica export writes one).
    """
    w = 2.0 * 3.141592653589793 * f
    k = m * w * w
    c = 2.0 * zeta * (k * m) ** 0.5
    return textwrap.dedent(f"""\
        from pythonfmu import Fmi2Slave, Fmi2Causality as C, Fmi2Variability as V, Real
        from pythonfmu.default_experiment import DefaultExperiment


        class {class_name}(Fmi2Slave):
            description = "stiff lightly damped mass, forward Euler at the communication step"
            default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size={default_step!r})

            def __init__(self, **kwargs):
                super().__init__(**kwargs)
                self.m, self.k, self.c, self.g = {m!r}, {k!r}, {c!r}, 9.81
                self.z0, self.v0 = 0.0, 0.0
                self.z, self.v, self.zr, self.vr = 0.0, 0.0, 0.0, 0.0
                for name in ("m", "k", "c", "g", "z0", "v0"):
                    self.register_variable(Real(name, causality=C.parameter, variability=V.fixed))
                self.register_variable(Real("tyre.z", causality=C.input, start=0.0, getter=lambda: self.zr, setter=lambda x: setattr(self, "zr", x)), nested=False)
                self.register_variable(Real("tyre.vz", causality=C.input, start=0.0, getter=lambda: self.vr, setter=lambda x: setattr(self, "vr", x)), nested=False)
                self.register_variable(Real("tyre.fz", causality=C.output, getter=self._force), nested=False)
                self.register_variable(Real("cg_z", causality=C.output, getter=lambda: self.z))

            def _force(self):
                return self.k * (self.zr - self.z) + self.c * (self.vr - self.v)

            def exit_initialization_mode(self):
                self.z, self.v = self.z0, self.v0

            def do_step(self, current_time, step_size):
                a = self._force() / self.m - self.g
                self.z, self.v = self.z + step_size * self.v, self.v + step_size * a
                return True
        """)


def quarter_car_me_source(class_name: str, **params: float) -> str:
    """The "motion" quarter car of :func:`quarter_car_source` as a model-exchange-only FMU (PythonFMU3).

    The same equations (module docstring) with the states ``zs, zu, vs, vu``
    left to the importer's integrator; inputs ``tyre.z``, ``tyre.vz``,
    outputs ``tyre.fz``, ``cg_z``, ``wheel_z``; parameters ``ms, mu, ks, cs,
    kt, ct, g`` and the initial state ``zs0, zu0``.
    """
    p = dict(CAR_A)
    p.update(g=9.81, zs0=0.0, zu0=0.0)
    p.update(params)
    init_params = "\n".join(f"        self.{k} = {float(v)!r}" for k, v in p.items())
    names = ", ".join(repr(k) for k in p)
    return (
        "from pythonfmu3 import Fmi3Causality as C, Fmi3Initial as I, Fmi3SlaveBase, Fmi3Variability as V, "
        "Float64, ModelExchange\n\n\n"
        f"class {class_name}(Fmi3SlaveBase, ModelExchange):\n"
        "    description = 'test quarter car containing its tyre, model exchange only'\n\n"
        "    def __init__(self, **kwargs):\n"
        "        super().__init__(**kwargs)\n"
        "        self.time = 0.0\n"
        f"{init_params}\n"
        "        self.zr, self.vr = 0.0, 0.0\n"
        "        self.zs, self.zu, self.vs, self.vu = 0.0, 0.0, 0.0, 0.0\n"
        "        self.d_zs, self.d_zu, self.d_vs, self.d_vu = 0.0, 0.0, 0.0, 0.0\n"
        '        self.register_variable(Float64("time", causality=C.independent, variability=V.continuous))\n'
        "        for name in ('zs', 'zu', 'vs', 'vu'):  # value references 1..4\n"
        "            self.register_variable(Float64(name, causality=C.local, variability=V.continuous, start=0.0, initial=I.exact))\n"
        "        for i, name in enumerate(('d_zs', 'd_zu', 'd_vs', 'd_vu')):\n"
        "            self.register_variable(Float64(name, causality=C.local, variability=V.continuous, derivative=i + 1))\n"
        f"        for name in ({names}):\n"
        "            self.register_variable(Float64(name, causality=C.parameter, variability=V.fixed))\n"
        '        self.register_variable(Float64("tyre.z", causality=C.input, variability=V.continuous, start=0.0, getter=lambda: self.zr, setter=lambda v: setattr(self, "zr", v)), nested=False)\n'
        '        self.register_variable(Float64("tyre.vz", causality=C.input, variability=V.continuous, start=0.0, getter=lambda: self.vr, setter=lambda v: setattr(self, "vr", v)), nested=False)\n'
        '        self.register_variable(Float64("tyre.fz", causality=C.output, variability=V.continuous, getter=lambda: self._tyre(self.zu, self.vu)), nested=False)\n'
        '        self.register_variable(Float64("cg_z", causality=C.output, variability=V.continuous, getter=lambda: self.zs))\n'
        '        self.register_variable(Float64("wheel_z", causality=C.output, variability=V.continuous, getter=lambda: self.zu))\n\n'
        "    def exit_initialization_mode(self):\n"
        "        self.zs, self.zu, self.vs, self.vu = self.zs0, self.zu0, 0.0, 0.0\n\n"
        "    def _tyre(self, zu, vu):\n"
        "        d = self.zr - zu\n"
        "        return 0.0 if d <= 0.0 else max(0.0, self.kt * d + self.ct * (self.vr - vu))\n\n"
        "    def get_continuous_state_derivatives(self):\n"
        "        fs = self.ks * (self.zs - self.zu) + self.cs * (self.vs - self.vu)\n"
        "        self.d_zs, self.d_zu = self.vs, self.vu\n"
        "        self.d_vs = (-fs - self.ms * self.g) / self.ms\n"
        "        self.d_vu = (fs - self.mu * self.g + self._tyre(self.zu, self.vu)) / self.mu\n"
        "        return [self.d_zs, self.d_zu, self.d_vs, self.d_vu]\n"
    )


def build_test_fmu(
    source: str, module_name: str, dest: str | Path, *, fmi: int = 2, fix_structure: bool = True, **options: str
) -> Path:
    """Write ``source`` as ``<module_name>.py`` and build it into an FMU in ``dest``.

    Parameters
    ----------
    source : str
        Slave source (:func:`quarter_car_source`).
    module_name : str
        Script stem = the module PythonFMU imports at run time (distinct per distinct FMU).
    fmi : {2, 3}
        PythonFMU or PythonFMU3.
    fix_structure : bool
        Add the ``InitialUnknowns`` PythonFMU omits (FMI 2; else FMPy's validation fails).
    **options : str
        Model options (``canGetAndSetFMUstate="true"``, ...); by default the
        FMU can get, set and serialize its state and handles variable steps.
    """
    dest = Path(dest)
    src_dir = dest / f"src_{module_name}"
    src_dir.mkdir(parents=True, exist_ok=True)
    script = src_dir / f"{module_name}.py"
    script.write_text(source, encoding="utf-8")
    if fmi == 2:
        from pythonfmu import FmuBuilder

        opts = dict(
            needsExecutionTool="false",
            canHandleVariableCommunicationStepSize="true",
            canGetAndSetFMUstate="true",
            canSerializeFMUstate="true",
        )
    else:
        from pythonfmu3 import FmuBuilder

        opts = dict(
            needsExecutionTool="false",
            canHandleVariableCommunicationStepSize="true",
            canGetAndSetFMUState="true",
            canSerializeFMUState="true",
        )
    opts.update(options)
    out_dir = dest / module_name
    out_dir.mkdir(exist_ok=True)
    path = Path(FmuBuilder.build_FMU(script, dest=out_dir, **opts))
    if fmi == 2 and fix_structure:
        from cosim.fmu_export import add_initial_unknowns

        add_initial_unknowns(path)
    return path


def _rewrite(src: Path, dst: Path, keep=lambda name: True, edit=lambda name, data: data) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            if keep(info.filename):
                zout.writestr(info.filename, edit(info.filename, zin.read(info.filename)))
    return dst


def copy_without_binary(src: Path, dst: Path) -> Path:
    """The FMU without its Linux/macOS binaries (only the Windows DLL stays)."""
    return _rewrite(src, dst, keep=lambda n: not (n.startswith("binaries/") and not n.startswith("binaries/win")))


def copy_as_model_exchange_only(src: Path, dst: Path) -> Path:
    """The FMI 2.0 FMU with its ``<CoSimulation>`` element renamed ``<ModelExchange>``."""

    def edit(name: str, data: bytes) -> bytes:
        if name != "modelDescription.xml":
            return data
        text = data.decode()
        for attr in ("canHandleVariableCommunicationStepSize", "canInterpolateInputs"):
            text = text.replace(f'{attr}="true"', "").replace(f'{attr}="false"', "")
        return text.replace("<CoSimulation", "<ModelExchange").encode()

    return _rewrite(src, dst, edit=edit)


def copy_without_interfaces(src: Path, dst: Path) -> Path:
    """The FMI 2.0 FMU with its ``<CoSimulation>`` element renamed (neither CS nor ME left)."""

    def edit(name: str, data: bytes) -> bytes:
        return data.replace(b"<CoSimulation", b"<Unknown") if name == "modelDescription.xml" else data

    return _rewrite(src, dst, edit=edit)


def copy_without_model_description(src: Path, dst: Path) -> Path:
    """A zip with the FMU's files but no ``modelDescription.xml``."""
    return _rewrite(src, dst, keep=lambda n: n != "modelDescription.xml")


def write_not_a_zip(dst: Path) -> Path:
    """A file with the .fmu suffix that is not a zip archive."""
    dst.write_text("this is not an FMU\n")
    return dst


def copy_fmu(src: Path, dst: Path) -> Path:
    shutil.copy2(src, dst)
    return dst
