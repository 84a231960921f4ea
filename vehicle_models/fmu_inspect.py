"""Inspection of an FMU for the vehicle protocol: :func:`inspect_fmu` lists its interface and writes a
ready ``[vehicle.fmu]`` TOML template (``cosim inspect-fmu``).
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path
from typing import Any

from .fmu_description import REAL_TYPES, binary_names, open_model_description
from .fmu_options import template_lines

__all__ = ["inspect_fmu"]


def _fmt(value: Any) -> str:
    if value is None:
        return "-"
    return str(value)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    try:
        return repr(float(value))
    except (TypeError, ValueError):
        return '"' + str(value).replace('"', '\\"') + '"'


def _toml_key(name: str) -> str:
    """A TOML key: bare if it is a plain identifier, else quoted (a bare dotted key would nest tables)."""
    return name if name.replace("-", "_").isidentifier() else '"' + name.replace('"', '\\"') + '"'


def _toml_start(v: Any) -> str:
    if v.start is None:
        return "..."
    if v.type == "Boolean":
        return "true" if str(v.start).lower() in ("true", "1") else "false"
    if v.type in ("Integer", "Enumeration") or v.type.startswith(("Int", "UInt")):
        return str(int(v.start))
    if v.type == "String":
        return '"' + str(v.start).replace('"', '\\"') + '"'
    return _toml_value(v.start)


def _documentation(p: Path, name: str) -> str | None:
    """A text file of the FMU's ``documentation/`` folder, or ``None``."""
    with zipfile.ZipFile(p) as zf:
        try:
            return zf.read(f"documentation/{name}").decode("utf-8", "replace")
        except KeyError:
            return None


def inspect_fmu(path: str | os.PathLike) -> str:
    """Describe an FMU and propose a ``[vehicle.fmu]`` mapping to start from.

    Lists the FMI version, model name, interfaces (co-simulation / model
    exchange), platforms, default experiment, inputs, outputs and parameters
    (with start values and units), the run-time requirements an FMU states in
    its ``documentation/requirements.txt``, FMPy's validation problems and a TOML
    template. Contacts are guessed from the naming convention of
    :mod:`cosim.fmu_export` (``<contact>.z``, ``<contact>.vz`` inputs and
    ``<contact>.fz`` outputs for causality "motion"; ``<contact>.fz`` inputs
    and ``<contact>.z`` / ``<contact>.vz`` outputs for "force";
    ``<contact>.x_offset`` / ``.y_offset`` constants give the positions).

    Raises
    ------
    FmuError
        If the file is missing or not an FMU.
    """
    import fmpy
    from fmpy.validation import validate_fmu

    p, md = open_model_description(path)
    lines = [f"FMU: {p}", f"FMI version: {md.fmiVersion}", f"model name: {md.modelName}"]
    if md.description:
        lines.append(f"description: {md.description}")
    if md.generationTool:
        lines.append(f"generation tool: {md.generationTool}")
    interfaces = []
    if md.coSimulation is not None:
        cs = md.coSimulation
        interfaces.append(
            f"co-simulation (modelIdentifier {cs.modelIdentifier}; variable step "
            f"{str(bool(cs.canHandleVariableCommunicationStepSize)).lower()}; get/set state "
            f"{str(bool(cs.canGetAndSetFMUstate)).lower()}; serialize state {str(bool(cs.canSerializeFMUstate)).lower()})"
        )
    if md.modelExchange is not None:
        interfaces.append(f"model exchange (modelIdentifier {md.modelExchange.modelIdentifier})")
    lines.append("interfaces: " + ("; ".join(interfaces) if interfaces else "none"))
    try:
        plats = fmpy.supported_platforms(str(p))
    except Exception:  # a broken archive listing is reported, not fatal here
        plats = []
    folders, _ = binary_names(p, md)
    lines.append(
        f"platforms: {', '.join(plats) or 'none'} (binaries/: {', '.join(folders) or 'none'}; "
        f"this platform: {fmpy.platform_tuple if md.fmiVersion.startswith('3') else fmpy.platform})"
    )
    de = md.defaultExperiment
    if de is not None:
        lines.append(
            f"default experiment: start {_fmt(de.startTime)}, stop {_fmt(de.stopTime)}, "
            f"step {_fmt(de.stepSize)}, tolerance {_fmt(de.tolerance)}"
        )
    else:
        lines.append("default experiment: none")
    req = _documentation(p, "requirements.txt")
    if req:
        lines.append("requirements (documentation/requirements.txt):")
        lines += [f"  {line}" for line in req.strip().splitlines()]
    problems = validate_fmu(str(p))
    lines.append("validation: " + ("ok" if not problems else (
        f"{len(problems)} problem(s) (warnings: the FMU stays usable; [vehicle.fmu] strict = true makes them errors)")))
    lines += [f"  - {pr}" for pr in problems]

    def unit(v: Any) -> str:
        u = v.unit or (
            v.declaredType.unit
            if getattr(v, "declaredType", None) is not None and hasattr(v.declaredType, "unit")
            else None
        )
        return f" [{u}]" if u else ""

    groups = {
        "inputs": ("input",),
        "outputs": ("output",),
        "parameters": ("parameter", "calculatedParameter", "structuralParameter"),
    }
    for title, cz in groups.items():
        vs = [v for v in md.modelVariables if v.causality in cz]
        lines.append(f"{title} ({len(vs)}):")
        for v in vs:
            start = f" start={v.start}" if v.start is not None else ""
            desc = f"  -- {v.description}" if v.description else ""
            lines.append(f"  {v.name}: {v.type}{unit(v)}{start} ({v.variability or 'continuous'}){desc}")
    lines.append("")
    lines.append(_toml_template(p, md))
    return "\n".join(lines)


def _toml_template(p: Path, md: Any) -> str:
    ins = {v.name: v for v in md.modelVariables if v.causality == "input"}
    outs = {v.name: v for v in md.modelVariables if v.causality == "output"}
    params = [v for v in md.modelVariables if v.causality == "parameter"]

    def split(name: str) -> tuple[str, str] | None:
        return tuple(name.rsplit(".", 1)) if "." in name else None  # type: ignore[return-value]

    # contacts in the FMU's own order (the order of its input variables)
    motion = list(
        dict.fromkeys(split(n)[0] for n in ins if split(n) and split(n)[1] == "z" and f"{split(n)[0]}.fz" in outs)
    )
    force = list(
        dict.fromkeys(split(n)[0] for n in ins if split(n) and split(n)[1] == "fz" and f"{split(n)[0]}.z" in outs)
    )
    causality = "motion" if motion or not force else "force"
    names = motion if causality == "motion" else force
    generated = (md.description or "").startswith("vpcosim") or "vpcosim" in (md.generationTool or "")
    lines = [
        "# --- mapping template for the scenario file (edit before use) ---",
        "# travel speed and start position come from [run] (speed, x_start, lateral_offset)",
        "[vehicle]",
        'kind = "fmu"',
        "",
        "[vehicle.fmu]",
        f'path = "{p.name}"',
        f'causality = "{causality}"   # "motion": the FMU contains its tyres; "force": the tyres live in the coupling',
        "# FMU-vehicle options (vehicle_models.fmu_options; commented: the default):",
        *template_lines({"equilibrium": '"initial"'} if generated else None),
        "",
        "[vehicle.fmu.outputs]",
    ]
    known = ("cg_z", "cg_vz", "cg_az", "pitch", "roll")
    mapped = [k for k in known if k in outs]
    lines += [f'{k} = "{k}"' for k in mapped]
    others = [
        n
        for n, v in outs.items()
        if n not in mapped
        and v.variability != "constant"
        and v.type in REAL_TYPES
        and not (split(n) and split(n)[0] in names)
    ]
    lines += [f'{_toml_key(n)} = "{n}"' for n in others]
    lines += ["", "[vehicle.fmu.start_values]"]
    lines += [f"# {_toml_key(v.name)} = {_toml_start(v)}" for v in params]

    def const(name: str) -> float:
        v = outs.get(name) or next((x for x in md.modelVariables if x.name == name), None)
        try:
            return float(v.start) if v is not None and v.start is not None else 0.0
        except (TypeError, ValueError):
            return 0.0

    if not names:
        lines += [
            "",
            "[[vehicle.fmu.contacts]]   # one table per contact point",
            'name = "contact0"',
            "x_offset = 0.0",
            "y_offset = 0.0",
            f'input_z = "..."        # inputs: {", ".join(ins) or "(none)"}',
            'input_vz = "..."       # optional',
            f'output_force = "..."   # outputs: {", ".join(outs) or "(none)"}',
            "# causality 'force' instead: input_force, output_z, output_vz (optional), z_offset, stiffness, damping",
            "pressure = 7.0e5",
            "width = 0.22",
        ]
    for c in names:
        lines += [
            "",
            "[[vehicle.fmu.contacts]]",
            f'name = "{c}"',
            f"x_offset = {const(c + '.x_offset')!r}",
            f"y_offset = {const(c + '.y_offset')!r}",
        ]
        if causality == "motion":
            lines.append(f'input_z = "{c}.z"')
            lines.append(f'input_vz = "{c}.vz"' if f"{c}.vz" in ins else "# input_vz = ...")
            lines.append(f'output_force = "{c}.fz"')
        else:
            lines.append(f'input_force = "{c}.fz"')
            lines.append(f'output_z = "{c}.z"')
            lines.append(
                f'output_vz = "{c}.vz"' if f"{c}.vz" in outs else "# output_vz = ...  (else finite difference)"
            )
            lines += [
                "# z_offset = 0.0   # -radius if output_z is the wheel centre [m]",
                f"stiffness = {const(c + '.stiffness') or 1.0e6!r}   # tyre law of the coupling [N/m]",
                f"damping = {const(c + '.damping') or 2.0e3!r}",
            ]
        pressure = const(c + ".pressure") or 7.0e5
        width = const(c + ".width") or 0.22
        lines += [f"pressure = {pressure!r}", f"width = {width!r}"]
    return "\n".join(lines)
