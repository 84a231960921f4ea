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
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
import os
import re
import tempfile
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

logger = logging.getLogger(__name__)

__all__ = ["save_checkpoint", "load_latest_checkpoint", "load_checkpoint", "list_checkpoints",
           "CheckpointError"]

FORMAT_VERSION = 1
_NAME = re.compile(r"^ckpt_(\d{12})_([0-9a-f]{64})\.npz$")
_TMP_PREFIX = ".ckpt_tmp_"
_META = "__meta__"


class CheckpointError(RuntimeError):
    """No usable checkpoint (none found, or every one failed verification)."""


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
from cosim.results import fsync_dir  # noqa: E402  (one helper for both durable writers)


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


def save_checkpoint(directory: str | os.PathLike, step: int, state: Mapping[str, Any], keep: int = 2) -> Path:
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
        Number of checkpoints to keep (>= 1).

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
    meta = json.dumps({"format": FORMAT_VERSION, "step": step, "kinds": kinds}).encode("utf-8")
    fd, tmpname = tempfile.mkstemp(prefix=_TMP_PREFIX, suffix=".npz", dir=d)
    tmp = Path(tmpname)
    try:
        with os.fdopen(fd, "wb") as f:
            with zipfile.ZipFile(f, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
                _write_member(zf, _META, np.frombuffer(meta, dtype=np.uint8))
                for key, a in arrays.items():
                    _write_member(zf, key, a)
            f.flush()
            os.fsync(f.fileno())
        digest = _sha256_file(tmp)
        final = d / f"ckpt_{step:012d}_{digest}.npz"
        os.replace(tmp, final)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_dir(d)
    logger.info("checkpoint at step %d written to %s", step, final)
    _prune(d, final, keep)
    return final


def _write_member(zf: zipfile.ZipFile, key: str, a: np.ndarray) -> None:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.asanyarray(a), allow_pickle=False)
    zf.writestr(key + ".npy", buf.getvalue())


def _prune(d: Path, newest: Path, keep: int) -> None:
    kept = 1
    for _, p in list_checkpoints(d):
        if p == newest:
            continue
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


def load_checkpoint(path: str | os.PathLike) -> tuple[int, dict[str, Any]]:
    """Load one checkpoint file after verifying its checksum.

    Raises
    ------
    CheckpointError
        If the name is not a checkpoint name, the checksum does not match or the
        archive cannot be read.
    """
    p = Path(path)
    if not _NAME.match(p.name):
        raise CheckpointError(f"{p}: not a checkpoint file name (ckpt_<step>_<sha256>.npz)")
    if not _verify(p):
        raise CheckpointError(f"{p}: checksum mismatch (corrupted or truncated)")
    try:
        with np.load(p, allow_pickle=False) as z:
            meta = json.loads(bytes(z[_META]).decode("utf-8"))
            arrays = {k: z[k] for k in z.files if k != _META}
        if meta.get("format") != FORMAT_VERSION:
            raise CheckpointError(f"{p}: unsupported checkpoint format {meta.get('format')!r}")
        return int(meta["step"]), _unflatten(arrays, meta["kinds"])
    except CheckpointError:
        raise
    except Exception as exc:  # a file that hashes right but does not parse: not ours
        raise CheckpointError(f"{p}: unreadable checkpoint ({type(exc).__name__}: {exc})") from exc


def load_latest_checkpoint(directory: str | os.PathLike) -> tuple[int, dict[str, Any]]:
    """``(step, state)`` of the newest checkpoint that verifies.

    Corrupted or truncated newer ones are skipped with a warning naming them.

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
            return load_checkpoint(p)
        except CheckpointError as exc:
            logger.warning("skipping checkpoint %s: %s; trying the previous one", p.name, exc)
            bad.append(p.name)
    raise CheckpointError(f"no valid checkpoint in {directory}: all {len(bad)} failed verification ({', '.join(bad)})")
