"""Crash-safe checkpoints: atomic, checksummed ``.npz`` files (no pickle).

>>> import numpy as np, tempfile
>>> d = tempfile.mkdtemp()
>>> p = save_checkpoint(d, 100, {"pavement": {"u": np.zeros(3)}, "t": 0.01})
>>> step, state = load_latest_checkpoint(d)
>>> step, state["t"], state["pavement"]["u"].tolist()
(100, 0.01, [0.0, 0.0, 0.0])

Format
------
One file per checkpoint, ``ckpt_<step:012d>_<sha256>.npz``, where ``<sha256>``
is the SHA-256 (hex) of the whole file's bytes. The file is an uncompressed
NumPy ``.npz`` archive: nested dicts are flattened to member names joined by
``/`` (``pavement/u``); a member ``__meta__`` (JSON, as ``uint8``) records the
step, the format version and the kind of every entry (array, Python scalar
``int``/``float``/``bool``/``str``/``None``, or dict), so the state round-trips
exactly (arrays bit for bit with dtype and shape; NumPy scalars such as
``np.int64(3)`` come back as the Python scalar of the same value). Arrays of dtype ``object`` are refused (they would need pickle);
loading uses ``allow_pickle=False``.

Atomicity: the archive is written to a temporary file in the same folder
(``.ckpt_tmp_*``), ``fsync``\\ ed, hashed, renamed over its final name
(``os.replace``), and the folder is ``fsync``\\ ed. A crash leaves either the
previous checkpoints untouched or a stray temporary file, which is ignored
(and removed by the next successful save). After a save, only the newest
``keep`` checkpoints that verify are kept.

Loading verifies the checksum; if the newest checkpoint is corrupted or
truncated, a warning names it and the previous good one is used.

Origin and validity
-------------------
The SHA-256 in the name protects integrity, not origin. Two optional
arguments bind a checkpoint to its run:

* ``run_id``: stored in ``__meta__``; :func:`load_latest_checkpoint` with a
  ``run_id`` skips (with a warning) checkpoints of any other run, and a save
  prunes only checkpoints of its own run.
* ``key``: a per-run secret (``run.key`` of the output folder); the member
  ``__hmac__`` holds HMAC-SHA256 over ``__meta__`` and every member's bytes in
  archive order. Loading with a ``key`` refuses checkpoints without a
  signature or with a wrong one (hand-made files, files of another run).

``validate`` (a callable ``(step, state)`` raising ``ValueError``) checks the
content against the run that loads it: :func:`check_state_against` compares
names, dtypes and shapes with a template state of the run and checks that
every number is finite. A checkpoint that fails is skipped like a corrupted
one, and the error names the entry.
"""

from __future__ import annotations

import hashlib
import hmac as _hmac
import io
import json
import logging
import os
import re
import tempfile
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

logger = logging.getLogger(__name__)

__all__ = ["save_checkpoint", "load_latest_checkpoint", "load_checkpoint", "list_checkpoints",
           "CheckpointError", "CheckpointWriteError", "check_state_against", "checkpoint_run_id"]

FORMAT_VERSION = 1
_NAME = re.compile(r"^ckpt_(\d{12})_([0-9a-f]{64})\.npz$")
_TMP_PREFIX = ".ckpt_tmp_"
_META = "__meta__"
_HMAC = "__hmac__"


class CheckpointError(RuntimeError):
    """No usable checkpoint (none found, or every one failed verification)."""


class CheckpointWriteError(OSError):
    """A checkpoint could not be written (disk full, file-size limit, ...); the message names the path."""


# --------------------------------------------------------------------------- flatten
def _flatten(state: Mapping[str, Any], prefix: str, arrays: dict[str, np.ndarray], kinds: dict[str, Any]) -> None:
    for k, v in state.items():
        if not isinstance(k, str) or not k or "/" in k or "#" in k or k == _META:
            raise ValueError(f"checkpoint key {prefix + str(k)!r}: keys must be non-empty strings without '/' or '#'")
        key = prefix + k
        if isinstance(v, Mapping):
            kinds[key] = "dict"
            _flatten(v, key + "/", arrays, kinds)
        elif v is None:
            kinds[key] = "none"
        elif isinstance(v, (bool, np.bool_)):
            kinds[key] = "bool"
            arrays[key] = np.asarray(bool(v))
        elif isinstance(v, (int, np.integer)):
            kinds[key] = "int"
            kinds[key + "#value"] = int(v)  # exact, whatever its size
        elif isinstance(v, (float, np.floating)) and not isinstance(v, np.ndarray):
            kinds[key] = "float"
            arrays[key] = np.asarray(float(v), dtype=np.float64)
        elif isinstance(v, str):
            kinds[key] = "str"
            arrays[key] = np.asarray(v, dtype=np.str_)
        else:
            a = np.asarray(v)
            if a.dtype == object:
                raise ValueError(f"checkpoint entry {key!r} has dtype object (would need pickle); use numeric arrays")
            kinds[key] = "array"
            arrays[key] = a


def _unflatten(arrays: Mapping[str, np.ndarray], kinds: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, kind in kinds.items():
        if key.endswith("#value"):
            continue
        parts = key.split("/")
        node = out
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        last = parts[-1]
        if kind == "dict":
            node.setdefault(last, {})
        elif kind == "none":
            node[last] = None
        elif kind == "int":
            node[last] = int(kinds[key + "#value"])
        elif kind == "bool":
            node[last] = bool(arrays[key][()])
        elif kind == "float":
            node[last] = float(arrays[key][()])
        elif kind == "str":
            node[last] = str(arrays[key][()])
        elif kind == "array":
            node[last] = arrays[key]
        else:
            raise ValueError(f"unknown entry kind {kind!r} for {key!r}")
    return out


# --------------------------------------------------------------------------- files
from cosim.results import fsync_dir, write_error  # noqa: E402  (one helper for both durable writers)


def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def list_checkpoints(directory: str | os.PathLike) -> list[tuple[int, Path]]:
    """``(step, path)`` of every checkpoint file by name (unverified), newest (highest step) first."""
    d = Path(directory)
    if not d.is_dir():
        return []
    out = []
    for p in d.iterdir():
        m = _NAME.match(p.name)
        if m and p.is_file():
            out.append((int(m.group(1)), p))
    out.sort(key=lambda sp: (sp[0], sp[1].stat().st_mtime), reverse=True)
    return out


def _verify(path: Path) -> bool:
    m = _NAME.match(path.name)
    if not m:
        return False
    try:
        return _sha256_file(path) == m.group(2)
    except OSError:
        return False


def save_checkpoint(directory: str | os.PathLike, step: int, state: Mapping[str, Any], keep: int = 2, *,
                    run_id: str | None = None, key: bytes | None = None) -> Path:
    """Write a checkpoint atomically and keep only the newest ``keep`` good ones.

    Parameters
    ----------
    directory : path
        Checkpoint folder (created if needed).
    step : int
        Step index (>= 0) the state belongs to.
    state : mapping
        Nested dicts of arrays and Python scalars (``int``, ``float``,
        ``bool``, ``str``, ``None``).
    keep : int
        Number of checkpoints of this run to keep (>= 1).
    run_id : str, optional
        Identity of the run (stored; only this run's older checkpoints are pruned).
    key : bytes, optional
        Per-run secret: the checkpoint is signed with HMAC-SHA256.

    Returns
    -------
    Path
        The new checkpoint file.
    """
    if isinstance(step, bool) or not isinstance(step, (int, np.integer)) or step < 0 or step >= 10**12:
        raise ValueError(f"step={step!r} must be an integer in [0, 1e12)")
    if isinstance(keep, bool) or not isinstance(keep, (int, np.integer)) or keep < 1:
        raise ValueError(f"keep={keep!r} must be an integer >= 1")
    if not isinstance(state, Mapping):
        raise ValueError(f"state must be a mapping, got {type(state).__name__}")
    step = int(step)
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, np.ndarray] = {}
    kinds: dict[str, Any] = {}
    _flatten(state, "", arrays, kinds)
    meta = json.dumps({"format": FORMAT_VERSION, "step": step, "run_id": run_id, "kinds": kinds}).encode("utf-8")
    mac = _hmac.new(key, digestmod="sha256") if key else None
    fd, tmpname = tempfile.mkstemp(prefix=_TMP_PREFIX, suffix=".npz", dir=d)
    tmp = Path(tmpname)
    try:
        with os.fdopen(fd, "wb") as f:
            with zipfile.ZipFile(f, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
                _write_member(zf, _META, np.frombuffer(meta, dtype=np.uint8), mac)
                for k, a in arrays.items():
                    _write_member(zf, k, a, mac)
                if mac is not None:
                    _write_member(zf, _HMAC, np.frombuffer(mac.digest(), dtype=np.uint8), None)
            f.flush()
            os.fsync(f.fileno())
        digest = _sha256_file(tmp)
        final = d / f"ckpt_{step:012d}_{digest}.npz"
        os.replace(tmp, final)
    except BaseException as exc:
        tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError) and not isinstance(exc, CheckpointWriteError):
            raise write_error(tmp, exc, "checkpoint: cannot write", CheckpointWriteError) from exc
        raise
    fsync_dir(d)
    logger.info("checkpoint at step %d written to %s", step, final)
    _prune(d, final, keep, run_id)
    return final


def _write_member(zf: zipfile.ZipFile, key: str, a: np.ndarray, mac=None) -> None:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.asanyarray(a), allow_pickle=False)
    data = buf.getvalue()
    if mac is not None:
        _mac_member(mac, key + ".npy", data)
    zf.writestr(key + ".npy", data)


def _mac_member(mac, name: str, data: bytes) -> None:
    """Feed one member (name and bytes, length-prefixed so that no two layouts collide) to the HMAC."""
    nb = name.encode("utf-8")
    mac.update(len(nb).to_bytes(8, "little") + nb + len(data).to_bytes(8, "little"))
    mac.update(data)


def _check_signature(p: Path, key: bytes) -> None:
    mac = _hmac.new(key, digestmod="sha256")
    stored = None
    with zipfile.ZipFile(p) as zf:
        for info in zf.infolist():
            data = zf.read(info)
            if info.filename == _HMAC + ".npy":
                stored = np.lib.format.read_array(io.BytesIO(data), allow_pickle=False).tobytes()
            else:
                _mac_member(mac, info.filename, data)
    if stored is None:
        raise CheckpointError(f"{p}: not signed (no {_HMAC}); it was not written by this run")
    if not _hmac.compare_digest(stored, mac.digest()):
        raise CheckpointError(f"{p}: signature does not match this run's key; it was not written by this run")


def checkpoint_run_id(path: str | os.PathLike) -> str | None:
    """The run id stored in a checkpoint (``None`` when it has none or cannot be read)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            return json.loads(bytes(z[_META]).decode("utf-8")).get("run_id")
    except Exception:  # noqa: BLE001 - unreadable: no run id
        return None


def _prune(d: Path, newest: Path, keep: int, run_id: str | None = None) -> None:
    kept = 1
    for _, p in list_checkpoints(d):
        if p == newest:
            continue
        if run_id is not None and checkpoint_run_id(p) not in (run_id, None):
            continue  # another run's checkpoint: not ours to prune
        if kept < keep and _verify(p) and int(_NAME.match(p.name).group(1)) != int(_NAME.match(newest.name).group(1)):
            kept += 1
            continue
        try:
            p.unlink()
        except OSError as exc:  # pragma: no cover - permissions
            logger.warning("could not remove old checkpoint %s: %s", p, exc)
    for p in d.glob(_TMP_PREFIX + "*"):
        try:
            p.unlink()
        except OSError:  # pragma: no cover
            pass


def load_checkpoint(path: str | os.PathLike, *, run_id: str | None = None, key: bytes | None = None,
                    validate: Callable[[int, dict[str, Any]], None] | None = None) -> tuple[int, dict[str, Any]]:
    """Load one checkpoint file after verifying its checksum (and origin and content when asked).

    Parameters
    ----------
    path : path
        A ``ckpt_<step>_<sha256>.npz`` file.
    run_id : str, optional
        Refuse a checkpoint of another run.
    key : bytes, optional
        Refuse a checkpoint whose HMAC-SHA256 signature is missing or wrong.
    validate : callable ``(step, state)``, optional
        Raises ``ValueError`` (or ``KeyError``) for content that does not fit the run.

    Raises
    ------
    CheckpointError
        If the name is not a checkpoint name, the checksum does not match, the
        archive cannot be read, or it fails the run id, signature or validation.
    """
    p = Path(path)
    if not _NAME.match(p.name):
        raise CheckpointError(f"{p}: not a checkpoint file name (ckpt_<step>_<sha256>.npz)")
    if not _verify(p):
        raise CheckpointError(f"{p}: checksum mismatch (corrupted or truncated)")
    try:
        if key:
            _check_signature(p, key)
        with np.load(p, allow_pickle=False) as z:
            meta = json.loads(bytes(z[_META]).decode("utf-8"))
            arrays = {k: z[k] for k in z.files if k not in (_META, _HMAC)}
        if meta.get("format") != FORMAT_VERSION:
            raise CheckpointError(f"{p}: unsupported checkpoint format {meta.get('format')!r}")
        if run_id is not None and meta.get("run_id") != run_id:
            raise CheckpointError(f"{p}: belongs to run {meta.get('run_id')!r}, not to run {run_id!r}")
        step = meta["step"]
        if isinstance(step, bool) or not isinstance(step, int) or not 0 <= step < 10**12:
            raise CheckpointError(f"{p}: step={step!r} must be an integer in [0, 1e12)")
        name_step = int(_NAME.match(p.name).group(1))
        if step != name_step:
            raise CheckpointError(f"{p}: step {step} inside differs from step {name_step} in the name")
        state = _unflatten(arrays, meta["kinds"])
    except CheckpointError:
        raise
    except Exception as exc:  # a file that hashes right but does not parse: not ours
        raise CheckpointError(f"{p}: unreadable checkpoint ({type(exc).__name__}: {exc})") from exc
    if validate is not None:
        try:
            validate(step, state)
        except (ValueError, KeyError, TypeError) as exc:
            raise CheckpointError(f"{p}: does not fit this run: {exc}") from exc
    return step, state


def load_latest_checkpoint(directory: str | os.PathLike, *, run_id: str | None = None, key: bytes | None = None,
                           validate: Callable[[int, dict[str, Any]], None] | None = None,
                           ) -> tuple[int, dict[str, Any]]:
    """``(step, state)`` of the newest checkpoint that verifies (see :func:`load_checkpoint` for the options).

    Corrupted or truncated newer ones, and with ``run_id``/``key``/``validate``
    those of other runs or that do not fit, are skipped with a warning naming them.

    Raises
    ------
    CheckpointError
        If there is no checkpoint or none is valid.
    """
    cands = list_checkpoints(directory)
    if not cands:
        raise CheckpointError(f"no checkpoint found in {directory}")
    bad = []
    for _, p in cands:
        try:
            return load_checkpoint(p, run_id=run_id, key=key, validate=validate)
        except CheckpointError as exc:
            logger.warning("skipping checkpoint %s: %s; trying the previous one", p.name, exc)
            bad.append(f"{p.name}: {str(exc).removeprefix(str(p) + ': ')}")
    raise CheckpointError(f"no valid checkpoint in {directory}: all {len(bad)} were refused ({'; '.join(bad)})")


def check_state_against(state: Mapping[str, Any], template: Mapping[str, Any], *, prefix: str = "",
                        variable_length: Callable[[str], bool] | None = None) -> None:
    """Check a loaded state entry by entry against a template state of the run that loads it.

    Every name of the template must be present and no other; arrays must have
    the template's dtype and shape (1-D ``uint8`` byte blobs for which
    ``variable_length(name)`` is true may differ in length); Python scalars
    must have the template's type; floating-point arrays and floats must be
    finite. Ranges that depend on the run (step counters) are checked by the
    caller.

    Raises
    ------
    ValueError
        Naming the first entry that does not fit.
    """
    for k in template:
        if k not in state:
            raise ValueError(f"entry {prefix + k!r} is missing")
    for k, v in state.items():
        name = prefix + str(k)
        if k not in template:
            raise ValueError(f"entry {name!r} is not part of this run's state")
        t = template[k]
        if isinstance(t, Mapping):
            if not isinstance(v, Mapping):
                raise ValueError(f"entry {name!r} must be a table, got {type(v).__name__}")
            check_state_against(v, t, prefix=name + "/", variable_length=variable_length)
            continue
        if isinstance(t, np.ndarray) or isinstance(v, np.ndarray):
            if not isinstance(v, np.ndarray):
                raise ValueError(f"entry {name!r} must be an array, got {type(v).__name__}")
            ta = np.asarray(t)
            if v.dtype != ta.dtype:
                raise ValueError(f"entry {name!r} has dtype {v.dtype}, this run has {ta.dtype}")
            vl = variable_length is not None and variable_length(name) and v.dtype == np.uint8 and v.ndim == 1 == ta.ndim
            if v.shape != ta.shape and not vl:
                raise ValueError(f"entry {name!r} has shape {v.shape}, this run has {ta.shape}")
            if v.dtype.kind in "fc" and not np.isfinite(v).all():
                raise ValueError(f"entry {name!r} holds {int(np.count_nonzero(~np.isfinite(v)))} non-finite values")
            continue
        if type(v) is not type(t) and not (t is None or v is None):
            raise ValueError(f"entry {name!r} is a {type(v).__name__}, this run has a {type(t).__name__}")
        if isinstance(v, float) and not np.isfinite(v):
            raise ValueError(f"entry {name!r} = {v!r} is not finite")
