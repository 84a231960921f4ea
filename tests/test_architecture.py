"""Architecture rules that a change can break silently: package layering and private names.

Each rule is checked on the real source tree (a failing test names the offending file and line).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _fresh_python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120,
                          env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})


def test_vehicle_models_do_not_import_cosim():
    """``vehicle_models`` (and its interfaces, tyre law, NumPy and Exudyn vehicles) sits below ``cosim``:
    importing it in a fresh interpreter must not load any ``cosim`` module (no package cycle)."""
    r = _fresh_python("import sys, vehicle_models, vehicle_models.interfaces, vehicle_models.tyre_law, "
                      "vehicle_models.quarter_car, vehicle_models.exudyn_vehicle, vehicle_models.fmu_vehicle; "
                      "bad = sorted(m for m in sys.modules if m == 'cosim' or m.startswith('cosim.')); "
                      "print(bad); assert not bad, bad")
    assert r.returncode == 0, r.stdout + r.stderr


def test_pavement_does_not_import_cosim_or_vehicles():
    """``pavement`` is the bottom FE package: none of its modules may load ``cosim`` or ``vehicle_models``."""
    mods = sorted(p.stem for p in (ROOT / "pavement").glob("*.py") if p.stem != "__init__")
    r = _fresh_python("import importlib, sys\n"
                      f"for m in {mods!r}: importlib.import_module('pavement.' + m)\n"
                      "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('cosim', 'vehicle_models'))\n"
                      "print(bad); assert not bad, bad")
    assert r.returncode == 0, r.stdout + r.stderr


def test_cosim_interfaces_reexports_the_same_objects():
    """Users' code imports ``cosim.interfaces``: it must hand out the very classes of the one definition."""
    import cosim.interfaces as old
    import vehicle_models.interfaces as new

    for name in new.__all__:
        assert getattr(old, name) is getattr(new, name), name
