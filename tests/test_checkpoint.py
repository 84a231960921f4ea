"""Checkpoints: exact round trip, checksum fallback, atomicity, pruning.

References are the saved objects themselves (exact equality, bit for bit).
"""

from __future__ import annotations

import logging
import os

import numpy as np
import pytest

from cosim.checkpoint import (
    CheckpointError,
    list_checkpoints,
    load_checkpoint,
    load_latest_checkpoint,
    save_checkpoint,
)


def state(k: int) -> dict:
    rng = np.random.default_rng(k)
    return {
        "pavement": {
            "u": rng.standard_normal((3, 4, 5, 6)),
            "v": rng.standard_normal((3, 4, 5, 6)).astype(np.float32),
            "flags": rng.integers(0, 2, 7).astype(bool),
            "step": np.int64(k),
            "nested": {"deep": {"a": np.arange(5, dtype=np.int16)}, "empty": {}},
        },
        "vehicle": {"q": rng.standard_normal(9), "fz": np.asarray(1.5)},
        "t": 0.1 * k + 1e-17,
        "n": 2**70 + k,
        "name": "run é ✓",
        "done": False,
        "nothing": None,
        "fortran": np.asfortranarray(rng.standard_normal((3, 2))),
    }


def assert_same(a, b):
    assert type(a) is type(b) or (isinstance(a, np.ndarray) and isinstance(b, np.ndarray)), (a, b)
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            assert_same(a[k], b[k])
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape
        np.testing.assert_array_equal(a, b)
    else:
        assert a == b


def test_round_trip_exact(tmp_path):
    s = state(3)
    p = save_checkpoint(tmp_path, 300, s)
    step, back = load_latest_checkpoint(tmp_path)
    assert step == 300
    expect = dict(s)
    expect["pavement"] = dict(s["pavement"], step=3)  # numpy integer scalars come back as int
    assert_same(back, expect)
    assert back["pavement"]["u"].tobytes() == s["pavement"]["u"].tobytes()
    assert p.name.startswith("ckpt_000000000300_") and p.suffix == ".npz"


def test_keep_prunes_old_ones(tmp_path):
    for k in range(5):
        save_checkpoint(tmp_path, 100 * k, state(k), keep=2)
    assert [s for s, _ in list_checkpoints(tmp_path)] == [400, 300]
    step, back = load_latest_checkpoint(tmp_path)
    assert step == 400 and back["t"] == state(4)["t"]


def test_resaving_a_step_replaces_it(tmp_path):
    save_checkpoint(tmp_path, 100, state(1), keep=3)
    save_checkpoint(tmp_path, 100, state(2), keep=3)
    assert [s for s, _ in list_checkpoints(tmp_path)] == [100]
    assert load_latest_checkpoint(tmp_path)[1]["t"] == state(2)["t"]


@pytest.mark.parametrize("damage", ["truncate", "flip", "empty"])
def test_corrupted_newest_falls_back(tmp_path, caplog, damage):
    save_checkpoint(tmp_path, 100, state(1), keep=3)
    newest = save_checkpoint(tmp_path, 200, state(2), keep=3)
    data = newest.read_bytes()
    if damage == "truncate":
        newest.write_bytes(data[: len(data) // 2])
    elif damage == "flip":
        i = len(data) // 3
        newest.write_bytes(data[:i] + bytes([data[i] ^ 0x01]) + data[i + 1:])
    else:
        newest.write_bytes(b"")
    with caplog.at_level(logging.WARNING, logger="cosim.checkpoint"):
        step, back = load_latest_checkpoint(tmp_path)
    assert step == 100
    assert_same(back["vehicle"], state(1)["vehicle"])
    assert newest.name in caplog.text
    with pytest.raises(CheckpointError, match="checksum"):
        load_checkpoint(newest)


def test_no_valid_checkpoint(tmp_path):
    with pytest.raises(CheckpointError, match="no checkpoint"):
        load_latest_checkpoint(tmp_path)
    p = save_checkpoint(tmp_path, 1, state(1))
    p.write_bytes(b"garbage")
    with pytest.raises(CheckpointError, match="no valid checkpoint"):
        load_latest_checkpoint(tmp_path)
    with pytest.raises(CheckpointError, match="no checkpoint"):
        load_latest_checkpoint(tmp_path / "does-not-exist")


def test_leftover_temp_file_is_ignored(tmp_path):
    """A crash between writing the temporary file and the rename leaves a stray temp: ignored, then cleaned."""
    save_checkpoint(tmp_path, 100, state(1))
    stray = tmp_path / ".ckpt_tmp_abc123.npz"
    stray.write_bytes(b"half a checkpoint")
    # also a file that looks like a newer checkpoint but was never renamed into place properly
    step, _ = load_latest_checkpoint(tmp_path)
    assert step == 100
    save_checkpoint(tmp_path, 200, state(2))
    assert not stray.exists()
    assert load_latest_checkpoint(tmp_path)[0] == 200


def test_crash_during_write_leaves_previous(tmp_path, monkeypatch):
    """Simulate a crash inside the write: the previous checkpoint stays, no partial file gets a final name."""
    save_checkpoint(tmp_path, 100, state(1))
    before = sorted(os.listdir(tmp_path))

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        save_checkpoint(tmp_path, 200, state(2))
    monkeypatch.undo()
    assert sorted(os.listdir(tmp_path)) == before
    assert load_latest_checkpoint(tmp_path)[0] == 100


def test_bad_inputs(tmp_path):
    with pytest.raises(ValueError, match="dtype object"):
        save_checkpoint(tmp_path, 1, {"x": np.array([1, "a", None], dtype=object)})
    with pytest.raises(ValueError, match="without '/'"):
        save_checkpoint(tmp_path, 1, {"a/b": 1.0})
    with pytest.raises(ValueError, match="step"):
        save_checkpoint(tmp_path, -1, {})
    with pytest.raises(ValueError, match="keep"):
        save_checkpoint(tmp_path, 1, {}, keep=0)
    assert list_checkpoints(tmp_path) == []


# ---------------------------------------------------------------------------- origin and validation
KEY = bytes(range(32))


def test_run_id_and_signature_select_the_runs_own_checkpoints(tmp_path, caplog):
    """Checkpoints of another run (a later step, a valid checksum) are skipped by run id and by signature;
    a hand-made file with a correct SHA-256 name but no signature is refused when a key is given."""
    save_checkpoint(tmp_path, 100, state(1), run_id="mine", key=KEY)
    save_checkpoint(tmp_path, 300, state(3), run_id="other", key=b"x" * 32)   # another run, newer
    # pruning kept the other run's file (not ours to prune) and ours
    assert sorted(s for s, _ in list_checkpoints(tmp_path)) == [100, 300]
    with caplog.at_level(logging.WARNING, logger="cosim.checkpoint"):
        step, back = load_latest_checkpoint(tmp_path, run_id="mine", key=KEY)
    assert step == 100 and back["t"] == state(1)["t"]
    assert "signature does not match" in caplog.text
    step, _ = load_latest_checkpoint(tmp_path, run_id="mine")                  # by run id alone
    assert step == 100
    unsigned = save_checkpoint(tmp_path / "u", 500, state(5), run_id="mine")  # the right name, no HMAC
    with pytest.raises(CheckpointError, match="not signed"):
        load_checkpoint(unsigned, key=KEY)
    with pytest.raises(CheckpointError, match="belongs to run 'mine'"):
        load_checkpoint(unsigned, run_id="someone")
    signed = save_checkpoint(tmp_path / "s", 500, state(5), run_id="mine", key=KEY)
    assert load_checkpoint(signed, key=KEY)[0] == 500


def test_tampered_member_with_recomputed_name_fails_the_signature(tmp_path):
    """Rewriting a member and renaming the file to its new SHA-256 passes the checksum, not the HMAC."""
    import hashlib
    import zipfile

    p = save_checkpoint(tmp_path, 100, state(1), run_id="r", key=KEY)
    forged = tmp_path / "forged.npz"
    with zipfile.ZipFile(p) as src, zipfile.ZipFile(forged, "w", compression=zipfile.ZIP_STORED) as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "t.npy":
                import io

                buf = io.BytesIO()
                np.lib.format.write_array(buf, np.asarray(99.0))
                data = buf.getvalue()
            dst.writestr(info.filename, data)
    digest = hashlib.sha256(forged.read_bytes()).hexdigest()
    final = tmp_path / f"ckpt_{100:012d}_{digest}.npz"
    forged.rename(final)
    p.unlink()
    assert load_checkpoint(final)[1]["t"] == 99.0                   # integrity alone is satisfied
    with pytest.raises(CheckpointError, match="signature does not match"):
        load_checkpoint(final, key=KEY)


def test_check_state_against_names_the_entry():
    from cosim.checkpoint import check_state_against

    tmpl = {"pavement": {"u": np.zeros((3, 2, 2, 2)), "time": np.array(0.0)}, "meta": {"step": 0, "name": "a"},
            "vehicle": {"blob": np.zeros(5, np.uint8)}}
    good = {"pavement": {"u": np.ones((3, 2, 2, 2)), "time": np.array(1.0)}, "meta": {"step": 7, "name": "b"},
            "vehicle": {"blob": np.zeros(9, np.uint8)}}
    check_state_against(good, tmpl, variable_length=lambda n: n.startswith("vehicle/"))
    cases = [
        ({"pavement": {"u": np.ones((3, 2, 2, 2), np.float32), "time": np.array(1.0)}}, "'pavement/u' has dtype float32"),
        ({"pavement": {"u": np.ones((3, 2, 2, 3)), "time": np.array(1.0)}}, "'pavement/u' has shape"),
        ({"pavement": {"u": np.full((3, 2, 2, 2), np.nan), "time": np.array(1.0)}}, "non-finite"),
        ({"pavement": {"u": np.ones((3, 2, 2, 2))}}, "'pavement/time' is missing"),
        ({"extra": 1}, "'extra' is not part"),
        ({"meta": {"step": 1.5, "name": "b"}}, "'meta/step' is a float"),
    ]
    for change, msg in cases:
        bad = dict(good, **change)
        with pytest.raises(ValueError, match=msg):
            check_state_against(bad, tmpl, variable_length=lambda n: n.startswith("vehicle/"))
    with pytest.raises(ValueError, match="'vehicle/blob' has shape"):
        check_state_against(good, tmpl)                              # byte blobs fixed unless allowed
