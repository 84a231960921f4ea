"""Process-wide runtime settings, in one place, applied by :func:`configure`.

Three settings change how this process behaves, not what it computes; each
must be in place before the library it tunes first starts:

``OMP_WAIT_POLICY=PASSIVE`` (environment, unless already set)
    libgomp's default policy spins; on an oversubscribed machine (other
    processes on the cores) a 2-thread explicit step then ran 2.7x *slower*
    than 1 thread (measured: 22 vs 60 M element-steps/s); with ``PASSIVE`` it
    degrades to the 1-thread speed. Read when numba first starts its OpenMP
    pool. An explicit user setting wins.
LLVM options :data:`LLVM_OPTIONS` (``llvmlite.binding.set_option``)
    LLVM refuses to vectorise the explicit kernels with its default limits on
    runtime alias checks (numba cannot mark arrays non-aliasing); raising them
    doubled the speed. They apply to code compiled afterwards, so they must be
    set before any kernel of :mod:`pavement.kernels` compiles. ``cache=True``
    code compiled without them is not vectorised; the cache is keyed on the
    source, so clear ``__pycache__`` if in doubt.
``HDF5_USE_FILE_LOCKING=FALSE`` (environment, unless already set)
    The results writer (:mod:`cosim.results`) closes its file between flushes
    so other programs can read it during a run; without this, a reader holding
    the file open made a flush fail.

Who calls it: :mod:`pavement.kernels` at import (before anything of it can
compile, so the solvers :class:`pavement.explicit.ExplicitSolver`,
:mod:`pavement.viscoelastic` and :mod:`pavement.static`, which import it, are
always configured), :mod:`cosim.results` at import (before netCDF4/HDF5 opens
a file) and the command line (:func:`cosim.cli.main`) first thing. It is
idempotent: later calls change nothing.

>>> from pavement import runtime
>>> runtime.configure()
>>> runtime.configured()
True

:func:`available_memory` is the one memory probe (``MemAvailable``) of the
package's pre-flight checks.
"""

from __future__ import annotations

import logging
import os

logger = logging.getLogger(__name__)

__all__ = ["LLVM_OPTIONS", "available_memory", "configure", "configured"]

#: LLVM options for the vectorised explicit kernels (see the module docstring)
LLVM_OPTIONS = ("-runtime-memory-check-threshold=1000", "-vectorize-memory-check-threshold=1000")

_done = False


def configure() -> None:
    """Apply the process-wide settings of the module docstring (idempotent)."""
    global _done
    if _done:
        return
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    os.environ.setdefault("HDF5_USE_FILE_LOCKING", "FALSE")
    import llvmlite.binding as llvm

    for opt in LLVM_OPTIONS:
        llvm.set_option("", opt)
    _done = True
    logger.debug("runtime configured: OMP_WAIT_POLICY=%s, HDF5_USE_FILE_LOCKING=%s, LLVM %s",
                 os.environ["OMP_WAIT_POLICY"], os.environ["HDF5_USE_FILE_LOCKING"], " ".join(LLVM_OPTIONS))


def configured() -> bool:
    """Whether :func:`configure` has run in this process."""
    return _done


def available_memory() -> int:
    """MemAvailable of this machine [bytes] (``/proc/meminfo``; a large number if unknown)."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:  # pragma: no cover - non-Linux
        pass
    return 1 << 40
