"""An FMU vehicle in a worker process: a crashing FMU gives an error, not a dead run.

:class:`IsolatedFmuVehicle` is a :class:`~vehicle_models.interfaces.VehicleModel`
that takes the keyword arguments of :class:`~vehicle_models.fmu_vehicle.FmuVehicle`
and runs the real ``FmuVehicle`` in a separate Python process (the *worker*).
The FMU's binary is loaded only there, so a segmentation fault, an ``abort()``,
an ``os._exit`` or a heap corruption inside the FMU ends the worker, and the
parent raises :class:`~vehicle_models.fmu_description.FmuError` naming the
signal (or exit status), the call that was running and the last lines the
worker wrote to stderr. The run's results flushed so far and its checkpoints
stay where they are (``cosim resume`` continues from the last checkpoint).

The parent builds a second ``FmuVehicle`` from the same arguments without ever
instantiating it: it runs every opening check (model description, mapping,
start values) in the parent, before the worker starts, and answers the
FMI-free questions (contact names and offsets, tyres, speed, step multiple).

Protocol
--------
One Unix stream socket pair; every request gets one reply, in order. A request
is a header ``(op, inputs_dirty, length)`` and a payload: raw float64 values
for the per-step operations (``step``, the contact forces, the outputs; the
inputs last set travel with them, so a step costs one message each way), a
pickle for the rare ones (initialize, static equilibrium, get/set state,
terminate). ``step`` does not wait for its reply: the worker's ``doStep`` runs
while the parent steps the pavement, and the reply (for causality ``"force"``
the new contact motion) is read at the next call. The numbers that cross are
float64 bytes, so an isolated vehicle gives results bit-identical to the
in-process one, and a checkpoint (the FMU's serialized state as bytes) written
by either resumes in either.

Cost (``python benchmarks/bench_fmu.py --isolation``, interleaved with the in-process
FMU): one round trip per coupled step (causality "motion": the contact forces;
"force": the step's reply, read after the pavement step) plus one one-way
message. Measured on the shared 2-core machine at load average 8: +0.38-0.53 ms
per coupled step of the exported truck on the 6 480-element test mesh; a bare
socket round trip costs 27 us at load 3.6. It is a fixed cost per step: 1-3 %
of a paper-size coupled step (17-27 ms).

Temporary files
---------------
The parent owns one folder ``vpcosim_fmu_iso_*`` in the temporary directory;
the worker extracts the FMU inside it and writes its log there. The parent
removes it on :meth:`IsolatedFmuVehicle.terminate`, when the object is
collected, at interpreter exit and after a worker crash; the worker removes it
itself when its parent goes away (end of file on the socket: the parent was
killed, e.g. by SIGKILL or an unhandled SIGTERM) or when it is terminated by
SIGTERM. The worker ignores SIGINT: Ctrl-C in a terminal reaches the whole
process group, and the parent decides (it stops the run and keeps the results).
"""

from __future__ import annotations

import json
import logging
import os
import pickle
import shutil
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import weakref
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .fmu_description import FmuError, fmu_label
from .interfaces import CausalityError, TyreSet

__all__ = ["IsolatedFmuVehicle", "worker_main", "TEMP_PREFIX"]

logger = logging.getLogger(__name__)

#: prefix of the parent-owned temporary folder of one isolated FMU vehicle
TEMP_PREFIX = "vpcosim_fmu_iso_"
_LOG = "worker.log"

# requests: header (op, inputs dirty, payload length); replies: header (status, payload length)
_REQ = struct.Struct("<BBI")
_REP = struct.Struct("<BI")
OP_INIT, OP_CALL, OP_STEP, OP_FORCES, OP_OUTPUTS, OP_QUIT = 1, 2, 3, 4, 5, 6
_OK, _ERR = 0, 1
_OP_NAMES = {OP_INIT: "start", OP_CALL: "call", OP_STEP: "doStep", OP_FORCES: "contact forces",
             OP_OUTPUTS: "outputs", OP_QUIT: "terminate"}

#: exceptions re-raised in the parent with their own type (others become FmuError)
_KEEP_TYPES = {"FmuError": FmuError, "ValueError": ValueError, "CausalityError": CausalityError,
               "TypeError": TypeError}

_BOOT = ("import sys, json; sys.path[:0] = json.loads(sys.argv[1]); "
         "from vehicle_models.fmu_worker import worker_main; worker_main(sys.argv[2:])")


class _Handle:
    """A state handle of an FMU that cannot serialize its state: it lives in the worker (``index``)."""

    def __init__(self, index: int) -> None:
        self.index = index


# --------------------------------------------------------------------------- the parent's proxy
class IsolatedFmuVehicle:
    """:class:`~vehicle_models.fmu_vehicle.FmuVehicle` run in a worker process.

    Parameters
    ----------
    path : str or PathLike
        The ``.fmu`` file.
    **kwargs
        The keyword arguments of :class:`~vehicle_models.fmu_vehicle.FmuVehicle`
        (``causality``, ``contacts``, ``outputs``, ``start_values``, ``speed``, ...).

    Raises
    ------
    FmuError
        Everything ``FmuVehicle`` refuses (checked in the parent, before the
        worker starts); a worker that cannot start or dies (the message names the
        signal or exit status, the call and the worker's last stderr lines).

    Notes
    -----
    The worker starts at the first call that needs the FMU (``initialize``,
    ``static_equilibrium``, ``get_state``, ...). It inherits the environment
    and ``sys.path`` of the parent, so an FMU that imports Python packages
    (PythonFMU slaves) finds the same ones.
    """

    def __init__(self, path: str | os.PathLike, **kwargs: Any) -> None:
        from .fmu_vehicle import FmuVehicle

        desc = FmuVehicle(path, **kwargs)  # every opening check, in this process; never instantiated here
        self._desc = desc
        self._kwargs = dict(kwargs)
        self.path = desc.path
        self.causality = desc.causality
        self.contact_names: tuple[str, ...] = desc.contact_names
        self.contacts = desc.contacts
        self.speed, self.x0, self.y0 = desc.speed, desc.x0, desc.y0
        self.step_multiple = desc.step_multiple
        self.speed_profile = desc.speed_profile
        self.model_name = desc.model_name
        self.can_checkpoint = desc.can_checkpoint
        self.can_serialize = desc.can_serialize
        self.output_names: tuple[str, ...] = tuple((kwargs.get("outputs") or {}).keys())
        n = len(self.contact_names)
        self._n = n
        self._force = self.causality == "force"
        self._inputs = np.zeros(n if self._force else 2 * n)  # forces, or surface z then vz
        self._dirty = False
        self._z = np.zeros(n)
        self._vz = np.zeros(n)
        self._tv = np.zeros(2)  # (t, dt) of a step request
        self._proc: subprocess.Popen | None = None
        self._sock: socket.socket | None = None
        self._tmp: str | None = None
        self._rx = bytearray()
        self._pending: list[tuple[int, str]] = []  # requests sent whose replies are unread: (op, what)
        self._unanswered: str | None = None  # a step sent without a reply since the last reply read
        self._dead: str | None = None
        self._finalizer: weakref.finalize | None = None
        self._comm_step: float | None = None

    def __getattr__(self, name: str) -> Any:
        """The FmuVehicle's public settings (``keywords``, ``settle_time``, ``instance_name``, ...) from the
        parent's copy; its methods are not forwarded (they would load the FMU in this process)."""
        if name.startswith("_") or "_desc" not in self.__dict__:
            raise AttributeError(name)
        value = getattr(self._desc, name)
        if callable(value):
            raise AttributeError(f"{type(self).__name__} has no method {name!r} (the FMU runs in the worker)")
        return value

    # ------------------------------------------------------------------ process
    def _label(self) -> str:
        return fmu_label(self.path)

    @property
    def worker_pid(self) -> int | None:
        """Process id of the running worker (``None`` before it started or after it ended)."""
        return None if self._proc is None else self._proc.pid

    @property
    def temp_dir(self) -> str | None:
        """The parent-owned temporary folder of the worker (``None`` when there is none)."""
        return self._tmp

    def _start(self) -> None:
        if self._dead is not None:
            raise FmuError(self._dead)
        if self._proc is not None:
            return
        tmp = tempfile.mkdtemp(prefix=TEMP_PREFIX)
        parent_sock, child_sock = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        paths = [p for p in sys.path if isinstance(p, str) and p and os.path.isdir(p)]
        try:
            with open(os.path.join(tmp, _LOG), "wb") as log:
                proc = subprocess.Popen(
                    [sys.executable, "-X", "faulthandler", "-c", _BOOT, json.dumps(paths), str(child_sock.fileno()),
                     tmp],
                    stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT, pass_fds=(child_sock.fileno(),),
                    close_fds=True)
        except OSError as exc:
            parent_sock.close()
            shutil.rmtree(tmp, ignore_errors=True)
            raise FmuError(f"{self._label()}: the FMU worker process could not be started: {exc}") from exc
        finally:
            child_sock.close()
        self._proc, self._sock, self._tmp = proc, parent_sock, tmp
        self._finalizer = weakref.finalize(self, _shutdown, proc, parent_sock, tmp)
        with open(os.path.join(tmp, "worker.pid"), "w") as f:  # for the operator (and the tests)
            f.write(f"{proc.pid}\n")
        logger.info("%s: FMU isolated in worker process %d", self._label(), proc.pid)
        try:
            self._call_raw(OP_INIT, pickle.dumps((str(self.path), self._kwargs)), "start")
            if self._comm_step is not None:
                self._call("set_communication_step", self._comm_step)
        except BaseException:
            self._close(kill=True)  # a worker without its vehicle is of no use
            raise

    # ------------------------------------------------------------------ messaging
    def _send(self, op: int, payload: bytes, what: str, *, reply: bool = True) -> None:
        sock = self._sock
        try:
            sock.sendall(_REQ.pack(op, 1 if self._dirty else 0, len(payload)) + payload)
        except OSError as exc:  # the worker is gone (EPIPE, ECONNRESET)
            self._died(what, exc)
        self._dirty = False
        if reply:
            self._pending.append((op, what))
        else:
            self._unanswered = what

    def _recv_reply(self) -> tuple[int, int, bytes, str]:
        """Read the oldest outstanding reply: (op, status, payload, what)."""
        rx = self._rx
        need = _REP.size
        while True:
            if len(rx) >= need:
                status, length = _REP.unpack_from(rx)
                if len(rx) >= _REP.size + length:
                    payload = bytes(rx[_REP.size:_REP.size + length])
                    del rx[:_REP.size + length]
                    op, what = self._pending.pop(0)
                    if self._unanswered is not None:
                        if status == _ERR:  # the error of the step sent without a reply comes first
                            what = f"{self._unanswered} (reported at the next call, {what})"
                        self._unanswered = None
                    return op, status, payload, what
                need = _REP.size + length
            try:
                data = self._sock.recv(max(65536, need - len(rx)))
            except OSError as exc:
                self._died(self._pending[0][1], exc)
            if not data:
                self._died(self._pending[0][1], None)
            rx += data

    def _reply(self) -> bytes:
        """The oldest reply's payload; a worker-side exception is raised here."""
        op, status, payload, what = self._recv_reply()
        if status == _OK:
            if op == OP_STEP and self._force:
                zv = np.frombuffer(payload, dtype=np.float64)
                self._z[:] = zv[:self._n]
                self._vz[:] = zv[self._n:]
            return payload
        name, message = pickle.loads(payload)
        cls = _KEEP_TYPES.get(name)
        if cls is None:
            raise FmuError(f"{self._label()}: {what} failed in the FMU worker: {name}: {message}")
        raise cls(message)

    def _sync(self) -> None:
        """Read every outstanding reply (a step sent without waiting), raising its error if it failed."""
        while self._pending:
            self._reply()

    def _call_raw(self, op: int, payload: bytes, what: str) -> bytes:
        self._sync()
        self._send(op, payload, what)
        return self._reply()

    def _call(self, method: str, *args: Any) -> Any:
        """A method of the worker's FmuVehicle (the pending inputs are applied first)."""
        self._start()
        payload = pickle.dumps((method, args, self._inputs if self._dirty else None), protocol=pickle.HIGHEST_PROTOCOL)
        return pickle.loads(self._call_raw(OP_CALL, payload, method))

    def _died(self, what: str, exc: BaseException | None) -> None:
        """The worker ended without answering: collect how, clean up, raise FmuError."""
        if self._unanswered is not None:
            what = f"{self._unanswered} or the call after it ({what})"
            self._unanswered = None
        proc = self._proc
        try:
            rc = proc.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            rc = proc.wait()
        if rc < 0:
            try:
                sig = signal.Signals(-rc)
                how = f"was killed by signal {sig.name} ({signal.strsignal(sig) or sig.name})"
            except ValueError:
                how = f"was killed by signal {-rc}"
        else:
            how = f"exited with status {rc} without answering"
        tail = _log_tail(self._tmp)
        log_text = _read_log(self._tmp)
        if log_text:
            logger.error("%s: FMU worker output:\n%s", self._label(), log_text)
        self._close(kill=True)
        msg = (f"{self._label()}: the FMU worker process {how} during {what}"
               f"{f' (socket: {exc})' if exc is not None else ''}; the FMU crashed (the run's results flushed so far"
               " and its checkpoints are kept)")
        if tail:
            msg += f"; its last output: {tail}"
        self._dead = msg
        raise FmuError(msg)

    def _close(self, *, kill: bool = False) -> None:
        fin, self._finalizer = self._finalizer, None
        proc, sock, tmp = self._proc, self._sock, self._tmp
        self._proc = self._sock = self._tmp = None
        self._pending.clear()
        self._unanswered = None
        self._rx.clear()
        if fin is not None:
            fin.detach()
        if proc is not None:
            _shutdown(proc, sock, tmp, kill=kill)

    # ------------------------------------------------------------------ VehicleModel
    def initialize(self, start_time: float) -> None:
        """Start the worker (once) and initialize its FMU at ``start_time`` [s] (see ``FmuVehicle.initialize``)."""
        self._call("initialize", float(start_time))

    def contact_offsets(self) -> NDArray[np.float64]:
        """Contact points relative to the reference point, ``(n, 2)`` [m] (a copy)."""
        return self._desc.contact_offsets()

    def contact_xy(self, t: float) -> NDArray[np.float64]:
        """Contact-point positions at ``t``, ``(n, 2)`` [m]."""
        return self._desc.contact_xy(t)

    def tyres(self) -> TyreSet:
        return self._desc.tyres()

    def contact_motion(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(z, vz) of each undeformed tyre's lowest point after the last step [m], [m/s] (causality ``"force"``)."""
        if not self._force:
            raise FmuError(f"{self._label()}: contact_motion() is for causality 'force'; this vehicle has causality "
                           "'motion'")
        if self._proc is None:
            self._start()
            self._z[:], self._vz[:] = self._call("contact_motion")
        self._sync()
        return self._z.copy(), self._vz.copy()

    def set_contact_forces(self, fz: NDArray[np.float64]) -> None:
        """Contact forces [N], positive up, held over the next step (sent with the next request)."""
        if not self._force:
            raise FmuError(f"{self._label()}: set_contact_forces() is for causality 'force'; this vehicle has "
                           "causality 'motion'")
        self._inputs[:] = np.asarray(fz, dtype=float).reshape(-1)
        self._dirty = True

    def set_surface_motion(self, z: NDArray[np.float64], vz: NDArray[np.float64]) -> None:
        """Surface height [m] and velocity [m/s] under each contact, held over the next step (causality ``"motion"``)."""
        if self._force:
            raise FmuError(f"{self._label()}: set_surface_motion() is for causality 'motion'; this vehicle has "
                           "causality 'force'")
        n = self._n
        self._inputs[:n] = np.asarray(z, dtype=float).reshape(-1)
        self._inputs[n:] = np.asarray(vz, dtype=float).reshape(-1)
        self._dirty = True

    def contact_forces(self) -> NDArray[np.float64]:
        """Contact forces [N]: the FMU's outputs (motion) or the forces last set (force)."""
        if self._force:
            return self._inputs.copy()
        self._start()
        self._sync()
        self._send(OP_FORCES, self._inputs.tobytes(), "contact forces")
        return np.frombuffer(self._reply(), dtype=np.float64).copy()

    def step(self, t: float, dt: float) -> None:
        """Send ``doStep(t, dt)`` with the inputs last set; the reply is read at the next call."""
        self._start()
        self._sync()
        tv = self._tv
        tv[0], tv[1] = t, dt
        # causality "force": the reply brings the new contact motion (read at the next call); "motion": no
        # reply at all (an error of this step is the reply to the next request)
        self._send(OP_STEP, tv.tobytes() + self._inputs.tobytes(), f"doStep(t={float(t)!r}, dt={float(dt)!r})",
                   reply=self._force)

    def set_communication_step(self, dt: float) -> None:
        """The run's communication step [s] (``FmuVehicle.set_communication_step``), here and in the worker."""
        self._desc.set_communication_step(dt)  # checks the value; nothing is instantiated here
        if self._proc is not None:
            self._call("set_communication_step", float(dt))
        else:
            self._comm_step = float(dt)  # handed over when the worker starts

    def static_equilibrium(self, surface_z: NDArray[np.float64]) -> NDArray[np.float64]:
        f = np.asarray(self._call("static_equilibrium", np.asarray(surface_z, dtype=float)), dtype=float)
        if self._force:  # the worker's FmuVehicle set these forces as its inputs
            self._inputs[:] = f
            self._z[:], self._vz[:] = self._call("contact_motion")
        else:
            n = self._n
            self._inputs[:n] = np.asarray(surface_z, dtype=float).reshape(-1)
            self._inputs[n:] = 0.0
        return f

    def outputs(self) -> dict[str, float]:
        """Mapped scalar outputs ``{our name: value}`` [SI]."""
        self._start()
        self._sync()
        self._send(OP_OUTPUTS, self._inputs.tobytes(), "outputs")
        values = np.frombuffer(self._reply(), dtype=np.float64)
        return dict(zip(self.output_names, values.tolist(), strict=True))

    def get_state(self) -> dict[str, NDArray[np.float64]]:
        """The worker's FmuVehicle state (serialized FMU state as ``uint8`` bytes)."""
        state = self._call("get_state")
        h = state.get("fmu_state")
        if isinstance(h, np.ndarray) and h.dtype == np.int64 and float(state["serialized"][0]) == 0.0:
            wrapped = np.empty(1, dtype=object)  # an in-worker handle: not storable, like the in-process one
            wrapped[0] = _Handle(int(h[0]))
            state["fmu_state"] = wrapped
        return state

    def set_state(self, state: dict[str, NDArray[np.float64]]) -> None:
        """Restore a state of :meth:`get_state` (or of an in-process ``FmuVehicle`` of the same FMU)."""
        st = dict(state)
        h = st.get("fmu_state")
        if isinstance(h, np.ndarray) and h.dtype == object and h.size == 1:
            if not isinstance(h[0], _Handle):
                raise FmuError(f"{self._label()}: the checkpoint holds an FMU state handle of another process; "
                               "this FMU cannot serialize its state (canSerializeFMUstate=false)")
            st["fmu_state"] = np.array([h[0].index], dtype=np.int64)
        self._call("set_state", st)
        forces = np.asarray(st["forces"], dtype=float)
        surface = np.asarray(st["surface"], dtype=float)
        if self._force:
            self._inputs[:] = forces
            z = np.asarray(st["z"], dtype=float)
            self._z[:], self._vz[:] = z[0], z[1]
        else:
            self._inputs[:self._n], self._inputs[self._n:] = surface[0], surface[1]
        self._dirty = False

    def terminate(self) -> None:
        """Terminate the worker's FMU, end the worker and delete the temporary folder."""
        if self._proc is not None and self._dead is None:
            try:
                self._sync()
                self._send(OP_QUIT, b"", "terminate")
                self._reply()
            except FmuError as exc:
                logger.warning("%s", exc)
        self._close()

    def __enter__(self) -> IsolatedFmuVehicle:
        return self

    def __exit__(self, *exc: object) -> None:
        self.terminate()

    def __repr__(self) -> str:
        return (f"IsolatedFmuVehicle({str(self.path)!r}, causality={self.causality!r}, "
                f"contacts={list(self.contact_names)}, worker={self.worker_pid})")


def _read_log(tmp: str | None, limit: int = 20000) -> str:
    if tmp is None:
        return ""
    try:
        with open(os.path.join(tmp, _LOG), "rb") as f:
            f.seek(0, os.SEEK_END)
            size = f.tell()
            f.seek(max(0, size - limit))
            return f.read().decode(errors="replace").strip()
    except OSError:
        return ""


def _log_tail(tmp: str | None, lines: int = 3, chars: int = 400) -> str:
    """The worker's last output lines, joined with " | " (at most ``chars`` characters)."""
    text = [ln.strip() for ln in _read_log(tmp).splitlines() if ln.strip()]
    # faulthandler's stack dump follows its one-line diagnosis: show the diagnosis and the innermost frame
    fatal = [i for i, ln in enumerate(text) if ln.startswith("Fatal Python error")]
    if fatal:
        i = fatal[-1]
        frames = [ln for ln in text[i:] if ln.startswith("File ")]
        tail = [text[i]] + frames[:1]
    else:
        tail = text[-lines:]
    out = " | ".join(tail)
    return out if len(out) <= chars else "..." + out[-chars:]


def _shutdown(proc: subprocess.Popen, sock: socket.socket | None, tmp: str | None, kill: bool = False) -> None:
    """End the worker (closing the socket is its signal to finish) and delete the temporary folder."""
    try:
        if sock is not None:
            sock.close()
        if kill and proc.poll() is None:
            proc.kill()
        try:
            proc.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


# --------------------------------------------------------------------------- the worker
def _recv_exact(sock: socket.socket, n: int) -> bytes | None:
    buf = bytearray()
    while len(buf) < n:
        data = sock.recv(n - len(buf))
        if not data:
            return None
        buf += data
    return bytes(buf)


def worker_main(argv: Sequence[str]) -> None:
    """Entry point of the worker process: ``argv = [socket fd, temporary folder]``."""
    fd, tmp = int(argv[0]), argv[1]
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle

    def on_term(signum, frame):  # noqa: ARG001
        raise SystemExit(128 + signum)

    signal.signal(signal.SIGTERM, on_term)
    tempfile.tempdir = tmp  # FmuVehicle extracts into the parent-owned folder
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    sock = socket.socket(fileno=fd)
    vehicle = None
    handles: list[Any] = []
    try:
        vehicle = _serve(sock, handles)
    finally:
        try:
            if vehicle is not None:
                vehicle.terminate()
        finally:
            sock.close()
            shutil.rmtree(tmp, ignore_errors=True)


def _serve(sock: socket.socket, handles: list[Any]):
    """Answer requests until the parent says quit or goes away; returns the vehicle to terminate."""
    from .fmu_vehicle import FmuVehicle

    vehicle = None
    force = False
    n = 0
    deferred: bytes | None = None  # the error of a step that was not to be answered (causality "motion")
    while True:
        head = _recv_exact(sock, _REQ.size)
        if head is None:  # the parent is gone
            return vehicle
        op, dirty, length = _REQ.unpack(head)
        payload = _recv_exact(sock, length) if length else b""
        if payload is None:
            return vehicle
        if deferred is not None and op != OP_QUIT:
            if op != OP_STEP or force:
                sock.sendall(_REP.pack(_ERR, len(deferred)) + deferred)
                deferred = None
            continue  # nothing runs after a failed step until the parent has heard of it
        try:
            if op == OP_INIT:
                path, kwargs = pickle.loads(payload)
                vehicle = FmuVehicle(path, **kwargs)
                force = vehicle.causality == "force"
                n = len(vehicle.contact_names)
                out = b""
            elif op == OP_STEP:
                v = np.frombuffer(payload, dtype=np.float64)
                if dirty:
                    _apply_inputs(vehicle, force, n, v[2:])
                vehicle.step(float(v[0]), float(v[1]))
                if force:
                    z, vz = vehicle.contact_motion()
                    out = z.tobytes() + vz.tobytes()
                else:
                    out = b""
            elif op == OP_FORCES:
                if dirty:
                    _apply_inputs(vehicle, force, n, np.frombuffer(payload, dtype=np.float64))
                out = np.asarray(vehicle.contact_forces(), dtype=np.float64).tobytes()
            elif op == OP_OUTPUTS:
                if dirty:
                    _apply_inputs(vehicle, force, n, np.frombuffer(payload, dtype=np.float64))
                out = np.array(list(vehicle.outputs().values()), dtype=np.float64).tobytes()
            elif op == OP_CALL:
                method, args, inputs = pickle.loads(payload)
                if inputs is not None:
                    _apply_inputs(vehicle, force, n, inputs)
                out = pickle.dumps(_call(vehicle, handles, method, args), protocol=pickle.HIGHEST_PROTOCOL)
            elif op == OP_QUIT:
                if vehicle is not None:
                    vehicle.terminate()
                sock.sendall(_REP.pack(_OK, 0))
                return None
            else:
                raise ValueError(f"unknown request {op}")
        except Exception as exc:  # noqa: BLE001 - every error goes back to the parent
            err = pickle.dumps((type(exc).__name__, str(exc)))
            if op == OP_STEP and not force:
                deferred = err
            else:
                sock.sendall(_REP.pack(_ERR, len(err)) + err)
            continue
        if op != OP_STEP or force:
            sock.sendall(_REP.pack(_OK, len(out)) + out)


def _apply_inputs(vehicle, force: bool, n: int, v) -> None:
    if force:
        vehicle.set_contact_forces(np.asarray(v[:n], dtype=float))
    else:
        vehicle.set_surface_motion(np.asarray(v[:n], dtype=float), np.asarray(v[n:2 * n], dtype=float))


def _call(vehicle, handles: list[Any], method: str, args: tuple) -> Any:
    if method == "get_state":
        state = vehicle.get_state()
        h = state["fmu_state"]
        if h.dtype == object:  # an in-process handle: keep it here, hand out its index
            handles.append(h[0])
            state["fmu_state"] = np.array([len(handles) - 1], dtype=np.int64)
        return state
    if method == "set_state":
        state = dict(args[0])
        if float(state["serialized"][0]) == 0.0:
            i = int(np.asarray(state["fmu_state"])[0])
            if not 0 <= i < len(handles):
                raise FmuError("the FMU state handle is not one of this worker's")
            wrapped = np.empty(1, dtype=object)
            wrapped[0] = handles[i]
            state["fmu_state"] = wrapped
        vehicle.set_state(state)
        return None
    if method not in ("initialize", "static_equilibrium", "contact_motion", "set_communication_step"):
        raise ValueError(f"method {method!r} is not served by the FMU worker")
    return getattr(vehicle, method)(*args)
