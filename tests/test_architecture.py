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


#: module-level private names used across modules on purpose, with the reason (each one is a debt to pay)
ALLOWED_PRIVATE: set[tuple[str, str]] = set()  # (file, "module._name") pairs allowed, each with its reason


def _private_uses(path: Path) -> list[tuple[int, str]]:
    """``(line, "module._name")`` for every private module-level name ``path`` takes from another module:
    ``from m import _x``, ``import m._x``, ``m._x`` on an imported module ``m`` (also via ``from p import m``
    and ``import m as a``), and ``monkeypatch.setattr(m, "_x", ...)``. Dunder names are not private."""
    import ast

    def private(name: str) -> bool:
        return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))

    def is_module(dotted: str) -> bool:
        base = ROOT.joinpath(*dotted.split("."))
        return base.with_suffix(".py").exists() or (base / "__init__.py").exists()

    tree = ast.parse(path.read_text(), str(path))
    here = ".".join(path.relative_to(ROOT).with_suffix("").parts)
    pkg = here.rsplit(".", 1)[0]
    modules: dict[str, str] = {}  # local name -> dotted module
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if any(private(p) for p in a.name.split(".")):
                    found.append((node.lineno, a.name))
                modules[a.asname or a.name.split(".")[0]] = a.name if a.asname else a.name.split(".")[0]
        elif isinstance(node, ast.ImportFrom):
            src = node.module or ""
            if node.level:
                src = ".".join(pkg.split(".")[: len(pkg.split(".")) - node.level + 1] + ([src] if src else []))
            if any(private(p) for p in src.split(".")):
                found.append((node.lineno, src))
            for a in node.names:
                if private(a.name):
                    found.append((node.lineno, f"{src}.{a.name}"))
                elif is_module(f"{src}.{a.name}" if src else a.name):
                    modules[a.asname or a.name] = f"{src}.{a.name}" if src else a.name
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in modules \
                and private(node.attr):
            found.append((node.lineno, f"{modules[node.value.id]}.{node.attr}"))
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "setattr" \
                and len(node.args) >= 2 and isinstance(node.args[0], ast.Name) and node.args[0].id in modules \
                and isinstance(node.args[1], ast.Constant) and isinstance(node.args[1].value, str) \
                and private(node.args[1].value):
            found.append((node.lineno, f"{modules[node.args[0].id]}.{node.args[1].value}"))
    return sorted(set(found))


def test_no_private_name_imported_across_modules():
    """No module of cosim/, pavement/, vehicle_models/, tests/, benchmarks/ or examples/ uses another module's
    ``_private`` name (what another module needs is public where it belongs); exceptions are listed
    with their reason in ``ALLOWED_PRIVATE``."""
    bad = []
    for top in ("cosim", "pavement", "vehicle_models", "tests", "benchmarks", "examples"):
        for path in sorted((ROOT / top).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            for line, name in _private_uses(path):
                if (rel, name) not in ALLOWED_PRIVATE:
                    bad.append(f"{rel}:{line}: {name}")
    assert not bad, "private names used across modules:\n" + "\n".join(bad)


def test_private_name_check_catches_each_form(tmp_path, monkeypatch):
    """The checker itself: each import form of a private name is reported (else the test above proves nothing)."""
    src = ("import pavement.kernels as K\nfrom pavement import static\nfrom pavement.element import _X\n"
           "a = K._LLVM\nb = static._y\nmonkeypatch.setattr(static, '_Z', 1)\nc = K.public\n")
    path = ROOT / "tests" / "_probe_private_check.py"
    try:
        path.write_text(src)
        names = [n for _, n in _private_uses(path)]
    finally:
        path.unlink()
    assert names == ["pavement.element._X", "pavement.kernels._LLVM", "pavement.static._y", "pavement.static._Z"]


def test_runtime_settings_are_applied_by_configure_and_respect_the_environment():
    """``pavement.runtime.configure`` (called on import of the kernels) sets the process-wide defaults,
    and an explicit environment setting wins (fresh interpreters: the settings are process-global)."""
    code = ("import os, pavement.explicit, pavement.runtime as r; import llvmlite.binding as llvm; "
            "print(os.environ['OMP_WAIT_POLICY'], os.environ['HDF5_USE_FILE_LOCKING'], r.configured())")
    r = _fresh_python(code)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["PASSIVE", "FALSE", "True"]
    env_code = "import os; os.environ['OMP_WAIT_POLICY'] = 'ACTIVE'; " + code
    r = _fresh_python(env_code)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["ACTIVE", "FALSE", "True"]


def test_cosim_package_docstring_runs():
    """The data-flow example at the top of ``cosim/__init__.py`` (scenario -> build -> static start -> master
    loop -> run with recorder and results) is a doctest that runs, and every example line passes."""
    import doctest

    import cosim

    res = doctest.testmod(cosim, optionflags=doctest.ELLIPSIS)
    assert res.attempted >= 10 and res.failed == 0, res


def test_runtime_and_tyre_law_doctests_run():
    """The examples in the docstrings of ``pavement.runtime`` and ``vehicle_models.tyre_law`` run."""
    import doctest

    import pavement.runtime
    import vehicle_models.tyre_law

    for mod in (pavement.runtime, vehicle_models.tyre_law):
        res = doctest.testmod(mod)
        assert res.attempted >= 1 and res.failed == 0, (mod.__name__, res)


def test_fmu_slave_is_a_real_module_and_the_exported_script():
    """The exported FMU's slave is the importable module ``cosim.fmu_slave`` (a pythonfmu ``Fmi2Slave``), and
    ``cosim.fmu_export`` copies exactly that file into the FMU."""
    from pythonfmu import Fmi2Slave  # a test dependency (pyproject [test])

    import cosim.fmu_export as fe
    import cosim.fmu_slave as slave

    assert issubclass(slave.VpcosimVehicle, Fmi2Slave)
    assert fe.SLAVE_SOURCE_PATH.resolve() == Path(slave.__file__).resolve()


#: most arguments a numba kernel may take: beyond it, group them (tuples of arrays, see pavement.kernels)
MAX_KERNEL_ARGS = 15
#: kernels allowed above the limit for now, with the reason (each one is a debt to pay; an entry at or below
#: the limit fails the test too, so the list cannot go stale)
ALLOWED_LONG_KERNELS: dict[tuple[str, str], str] = {
    ("pavement/farfield.py", "pre_step"): "the far field's own module, grouped by its owner (issue 10 follow-up)",
}


def _kernel_arg_counts(path: Path) -> list[tuple[int, str, int]]:
    """``(line, name, number of arguments)`` of every numba-compiled function of ``path``: functions decorated
    with ``njit``/``jit`` (bare, called, or as ``numba.njit``) and module functions wrapped as
    ``njit(...)(f)``. Every argument counts (positional, keyword-only, ``*args``, ``**kwargs``)."""
    import ast

    def is_jit(node) -> bool:
        f = node.func if isinstance(node, ast.Call) else node
        name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", None)
        return name in ("njit", "jit")

    def count(fn) -> int:
        a = fn.args
        return len(a.posonlyargs) + len(a.args) + len(a.kwonlyargs) + (a.vararg is not None) + (a.kwarg is not None)

    tree = ast.parse(path.read_text(), str(path))
    defs = {n.name: n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef) and any(is_jit(d) for d in node.decorator_list):
            out.append((node.lineno, node.name, count(node)))
        # njit(...)(f): a call whose callee is a jit call, applied to a function defined here
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Call) and is_jit(node.func) and node.args \
                and isinstance(node.args[0], ast.Name) and node.args[0].id in defs:
            out.append((node.lineno, node.args[0].id, count(defs[node.args[0].id])))
    return sorted(set(out))


def test_no_numba_kernel_takes_more_than_15_arguments():
    """Every numba kernel of cosim/, pavement/ and vehicle_models/ takes at most ``MAX_KERNEL_ARGS`` arguments
    (long lists are grouped into documented tuples: see ``pavement.kernels``, *Argument groups*); the failure
    names each function, its file and line, and its count. Listed exceptions must still be above the limit."""
    bad, stale, seen = [], [], 0
    for top in ("cosim", "pavement", "vehicle_models"):
        for path in sorted((ROOT / top).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            for line, name, n in _kernel_arg_counts(path):
                seen += 1
                allowed = (rel, name) in ALLOWED_LONG_KERNELS
                if n > MAX_KERNEL_ARGS and not allowed:
                    bad.append(f"{rel}:{line}: {name} takes {n} arguments (at most {MAX_KERNEL_ARGS})")
                elif allowed and n <= MAX_KERNEL_ARGS:
                    stale.append(f"{rel}: {name} takes {n} arguments now: remove it from ALLOWED_LONG_KERNELS")
    assert seen > 40, seen  # the scan found the kernels (else it proves nothing)
    assert not bad, "numba kernels with too many arguments (group them):\n" + "\n".join(bad)
    assert not stale, "\n".join(stale)


def test_kernel_argument_counter_catches_each_form():
    """The counter itself: decorated (bare, called, ``numba.njit``, ``jit``) and wrapped (``njit(...)(f)``) kernels
    are found with their full argument count; plain functions are not."""
    args16 = ", ".join(f"a{i}" for i in range(14))
    src = (f"import numba\nfrom numba import njit, jit\n@njit\ndef k1({args16}, b, c):\n    pass\n"
           f"@njit(cache=True)\ndef k2(x, *args, y=1, **kw):\n    pass\n@numba.njit(parallel=True)\ndef k3(x):\n    pass\n"
           f"@jit(nopython=True)\ndef k4(x, y):\n    pass\ndef plain({args16}, b, c, d):\n    pass\n"
           "def wrapped(p, q, r):\n    pass\nk5 = njit(inline='always')(wrapped)\n")
    path = ROOT / "tests" / "_probe_kernel_args.py"
    try:
        path.write_text(src)
        found = [(name, n) for _, name, n in _kernel_arg_counts(path)]
    finally:
        path.unlink()
    assert sorted(found) == [("k1", 16), ("k2", 4), ("k3", 1), ("k4", 2), ("wrapped", 3)]
