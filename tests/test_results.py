"""Results files: layout and metadata, incremental flushing, crash safety, truncation for resume.

The crash tests kill a writer process with SIGKILL (or make its writes fail
with a file-size limit) and read the file back with :func:`read_results`
(the file plus its pending parts): the reference is the data the child
reported as flushed (exact equality; nothing is computed, so no tolerance).
"""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from cosim.results import DEFAULT_ENERGIES, ProbeInfo, ResultsWriter, read_results, truncate_results

ROOT = Path(__file__).resolve().parents[1]

X = np.linspace(0.0, 16.0, 9)
Y = np.linspace(-2.0, 2.0, 5)


def make_writer(path, **kw) -> ResultsWriter:
    return ResultsWriter(
        path,
        contact_names=["front_left", "front_right", "rear_left_outer"],
        vehicle_outputs=["cg_z", "cg_az", "pitch", "roll"],
        probes=[ProbeInfo("defl", "uz", x=8.0, y=-1.095, z=0.0),
                ProbeInfo("e_base", "ezz", x=8.0, y=-1.095, z=-0.15, layer="base"),
                ("s13", "sxz")],
        energies=DEFAULT_ENERGIES,
        planes={"surface": (X, Y, 0.0), "base_top": (X, Y, -0.15)},
        snapshot_fields=["uz"],
        title="unit test",
        scenario_toml='title = "unit test"\n',
        attrs={"fingerprint": "abc", "dt": 1e-5},
        **kw,
    )


def sample(i: int) -> dict:
    t = 1e-3 * i
    return {"cg_z": -1e-3 * i, "cg_az": np.sin(i), "pitch": 1e-4 * i, "roll": -1e-5 * i,
            "contact_force": np.array([1.0, 2.0, 3.0]) * i, "contact_x": np.array([t, t, t - 5.6]),
            "contact_y": np.array([0.97, -0.97, 1.095]), "probe_defl": -1e-5 * i, "probe_e_base": -1e-6 * i,
            "probe_s13": 1e3 * i}


def test_layout_metadata_and_values(tmp_path):
    p = tmp_path / "r.nc"
    with make_writer(p) as w:
        for i in range(250):
            w.append(1e-3 * i, sample(i), step=10 * i)
            if i % 50 == 0:
                w.append_energy(1e-3 * i, {"kinetic": i, "strain": 2.0 * i, "energy_balance_error": 0.1})
        w.write_snapshot("surface", 0.1, "uz", np.arange(45.0).reshape(5, 9))
        w.write_snapshot("base_top", 0.1, "sxz", -np.arange(45.0).reshape(5, 9))
        w.write_snapshot("surface", 0.2, "uz", 2 * np.arange(45.0).reshape(5, 9))
    ds = xr.open_dataset(p)
    try:
        assert ds.sizes["time"] == 250 and ds.sizes["contact"] == 3 and ds.sizes["energy_time"] == 5
        assert ds.sizes["snapshot_time"] == 2
        np.testing.assert_array_equal(ds["time"].values, 1e-3 * np.arange(250))
        np.testing.assert_array_equal(ds["step"].values, 10 * np.arange(250))
        assert ds["step"].dtype == np.int64
        np.testing.assert_array_equal(ds["contact_force"].values[7], [7.0, 14.0, 21.0])
        np.testing.assert_array_equal(ds["probe_e_base"].values, -1e-6 * np.arange(250))
        assert list(ds["contact"].values) == ["front_left", "front_right", "rear_left_outer"]
        np.testing.assert_array_equal(ds["energy_strain"].values, 2.0 * np.arange(0, 250, 50))
        assert np.all(np.isnan(ds["energy_damping"].values))       # never given -> NaN
        np.testing.assert_array_equal(ds["snap_surface_uz"].values[1], 2 * np.arange(45.0).reshape(5, 9))
        assert np.all(np.isnan(ds["snap_base_top_uz"].values))      # created up front, never written
        np.testing.assert_array_equal(ds["snap_base_top_sxz"].values[0], -np.arange(45.0).reshape(5, 9))
        assert np.all(np.isnan(ds["snap_base_top_sxz"].values[1]))  # no sxz at t = 0.2
        assert ds["snap_surface_uz"].dims == ("snapshot_time", "y", "x")
        np.testing.assert_array_equal(ds["x"].values, X)
        # CF-style attributes on every variable
        for name, v in ds.variables.items():
            assert "long_name" in v.attrs, name
            if name != "contact":
                assert "units" in v.attrs, name
        assert ds["probe_defl"].attrs["units"] == "m" and ds["probe_e_base"].attrs["units"] == "1"
        assert ds["probe_s13"].attrs["units"] == "Pa" and ds["energy_kinetic"].attrs["units"] == "J"
        assert ds["cg_az"].attrs["units"] == "m s-2" and ds["contact_force"].attrs["units"] == "N"
        assert ds["probe_e_base"].attrs["layer"] == "base" and ds["probe_e_base"].attrs["z"] == -0.15
        assert ds["snap_base_top_sxz"].attrs["z"] == -0.15
        for a in ("title", "software", "scenario", "sign_convention", "Conventions", "fingerprint"):
            assert a in ds.attrs, a
        assert "positive in tension" in ds.attrs["sign_convention"]
        assert ds.attrs["scenario"] == 'title = "unit test"\n'
    finally:
        ds.close()


def test_per_plane_grids_when_they_differ(tmp_path):
    p = tmp_path / "r.nc"
    with ResultsWriter(p, planes={"surface": (X, Y), "base_top": (X[:4], Y)}) as w:
        w.write_snapshot("surface", 0.0, "uz", np.zeros((5, 9)))
        w.write_snapshot("base_top", 0.0, "uz", np.ones((5, 4)))
    ds = read_results(p)
    assert ds["snap_surface_uz"].dims == ("snapshot_time", "y_surface", "x_surface")
    assert ds["snap_base_top_uz"].shape == (1, 5, 4)


def test_input_errors(tmp_path):
    w = make_writer(tmp_path / "r.nc")
    w.append(0.0, sample(0))
    with pytest.raises(ValueError, match="greater than the previous"):
        w.append(0.0, sample(1))
    with pytest.raises(KeyError, match="probe_nope"):
        w.append(1.0, {"probe_nope": 1.0})
    with pytest.raises(ValueError, match="contact_force has shape"):
        w.append(1.0, {"contact_force": [1.0, 2.0]})
    with pytest.raises(ValueError, match="expected \\(ny, nx\\)"):
        w.write_snapshot("surface", 0.0, "uz", np.zeros((9, 5)))
    with pytest.raises(KeyError, match="plane"):
        w.write_snapshot("subgrade_top", 0.0, "uz", np.zeros((5, 9)))
    w.close()
    with pytest.raises(RuntimeError, match="closed"):
        w.append(5.0, {})
    with pytest.raises(ValueError, match="not allowed"):
        ResultsWriter(tmp_path / "x.nc", vehicle_outputs=["time"])


class FakeClock:
    """A hand-set wall clock for :class:`ResultsWriter` (its ``clock`` argument) [s]."""

    def __init__(self) -> None:
        self.now = 1024.0

    def __call__(self) -> float:
        return self.now


def test_auto_flush_by_wall_time_and_readable_while_running(tmp_path):
    """A flush happens at the first append at least ``flush_seconds`` after the last flush, not before.

    The wall clock is injected (the writer's ``clock``), so a loaded machine that takes longer than
    ``flush_seconds`` between two lines cannot flush early: the test is exact, not timing-based.
    """
    clock = FakeClock()
    p = tmp_path / "r.nc"
    w = make_writer(p, flush_seconds=0.0625, clock=clock)  # binary-exact times: no round-off
    clock.now += 0.0625 - 2.0**-20                     # just below the interval: no flush yet
    w.append(0.0, sample(0))
    assert read_results(p).sizes["time"] == 0          # buffered only
    assert w.flush_count == 0
    clock.now += 2.0**-20                              # flush_seconds since the file was created
    w.append(1e-3, sample(1))                          # triggers the flush
    ds = read_results(p)                               # the writer is still open
    assert ds.sizes["time"] == 2
    assert w.flush_count == 1
    w.append(2e-3, sample(2))                          # the interval restarted at that flush: buffered
    assert read_results(p).sizes["time"] == 2
    clock.now += 0.0625
    w.append(3e-3, sample(3))                          # exactly flush_seconds later: flushed
    assert read_results(p).sizes["time"] == 4
    w.close()
    assert read_results(p).sizes["time"] == 4


def test_flush_cost(tmp_path):
    """Wall time of one flush (open 'a', write ~25 variables, close, fsync): reported, not a physics check.

    Bound: 1 s per flush (a pathological regression detector; measured ~5-10 ms here).
    """
    p = tmp_path / "r.nc"
    w = make_writer(p)
    for k in range(20):
        for i in range(100 * k, 100 * k + 100):
            w.append(1e-3 * i, sample(i))
        w.flush()
    w.close()
    per_flush = w.flush_wall_seconds / w.flush_count
    print(f"results flush: {1e3 * per_flush:.2f} ms per flush ({w.flush_count} flushes)")
    assert per_flush < 1.0
    assert read_results(p).sizes["time"] == 2000


def test_truncate_and_reopen_for_resume(tmp_path):
    p = tmp_path / "r.nc"
    with make_writer(p) as w:
        for i in range(100):
            w.append(1e-3 * i, sample(i), step=i)
            if i % 10 == 0:
                w.append_energy(1e-3 * i, {"kinetic": float(i)})
        for t in (0.02, 0.05, 0.08):
            w.write_snapshot("surface", t, "uz", np.full((5, 9), t))
    # resume from t = 0.05 (sample 50): records after it are discarded
    w2 = ResultsWriter.reopen(p, truncate_after=0.05)
    assert w2.n_samples == 51 and w2.last_time == 0.05
    with pytest.raises(ValueError, match="greater"):
        w2.append(0.05, sample(50))
    for i in range(51, 70):
        w2.append(1e-3 * i, sample(i), step=i)
    w2.append_energy(0.06, {"kinetic": -1.0})
    w2.write_snapshot("surface", 0.065, "uz", np.full((5, 9), 7.0))
    w2.close()
    ds = read_results(p)
    np.testing.assert_array_equal(ds["time"].values, 1e-3 * np.arange(70))
    np.testing.assert_array_equal(ds["step"].values, np.arange(70))
    np.testing.assert_array_equal(ds["cg_z"].values, -1e-3 * np.arange(70))
    np.testing.assert_array_equal(ds["energy_time"].values, [0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06])
    np.testing.assert_array_equal(ds["energy_kinetic"].values, [0, 10, 20, 30, 40, 50, -1])
    np.testing.assert_array_equal(ds["snapshot_time"].values, [0.02, 0.05, 0.065])
    assert ds["snap_surface_uz"].values[2, 0, 0] == 7.0
    assert ds.attrs["scenario"] == 'title = "unit test"\n' and ds["contact"].values.tolist()[0] == "front_left"
    assert ds["probe_e_base"].attrs["layer"] == "base"
    # the instance method does the same on an open writer
    w3 = ResultsWriter.reopen(p)
    w3.truncate_after(0.01)
    w3.append(0.0105, sample(3))
    w3.close()
    ds = read_results(p)
    assert ds.sizes["time"] == 12 and ds["time"].values[-1] == 0.0105 and ds.sizes["snapshot_time"] == 0


def test_truncate_results_to_nothing(tmp_path):
    p = tmp_path / "r.nc"
    with make_writer(p) as w:
        w.append(1.0, sample(1))
    truncate_results(p, 0.5)
    ds = read_results(p)
    assert ds.sizes["time"] == 0 and "snap_surface_uz" in ds


CHILD = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    sys.path.insert(0, {root!r})
    from cosim.results import ResultsWriter
    mode = sys.argv[2]
    w = ResultsWriter(sys.argv[1], contact_names=["a", "b"], vehicle_outputs=["cg_z", "cg_az"],
                      probes=[("d", "uz")], energies=["kinetic"], planes={{"surface": ([0.0, 1.0, 2.0], [0.0, 1.0])}},
                      flush_seconds=1e9 if mode == "once" else 1e-4)
    i = 0
    def put(i):
        w.append(1e-3 * i, {{"cg_z": float(i), "cg_az": -float(i), "contact_force": [i, 2 * i],
                            "probe_d": 0.5 * i}})
    if mode == "once":
        for i in range(1000):
            put(i)
            if i % 100 == 0:
                w.append_energy(1e-3 * i, {{"kinetic": float(i)}})
        w.write_snapshot("surface", 0.5, "uz", np.ones((2, 3)))
        w.flush()
        print("flushed", 1000, flush=True)
        for i in range(1000, 5000):   # buffered, never flushed
            put(i)
        print("buffered", flush=True)
        time.sleep(60)
    else:
        print("started", flush=True)
        while True:                   # flushing all the time: a kill lands inside a flush sometimes
            put(i)
            i += 1
    """
)


def _child(tmp_path: Path, mode: str):
    script = tmp_path / "child.py"
    script.write_text(CHILD.format(root=str(ROOT)), encoding="utf-8")
    nc = tmp_path / f"{mode}.nc"
    proc = subprocess.Popen([sys.executable, str(script), str(nc), mode], stdout=subprocess.PIPE, text=True)
    return proc, nc


def test_sigkill_keeps_everything_up_to_the_last_flush(tmp_path):
    proc, nc = _child(tmp_path, "once")
    try:
        assert proc.stdout.readline().split() == ["flushed", "1000"]
        assert proc.stdout.readline().strip() == "buffered"
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    xr.open_dataset(nc).close()                         # the file itself is a valid NetCDF file
    ds = read_results(nc)                               # with its parts: everything flushed
    try:
        assert ds.sizes["time"] == 1000                 # everything flushed, nothing of the buffer
        np.testing.assert_array_equal(ds["cg_z"].values, np.arange(1000.0))
        np.testing.assert_array_equal(ds["contact_force"].values[:, 1], 2.0 * np.arange(1000))
        np.testing.assert_array_equal(ds["energy_kinetic"].values, np.arange(0.0, 1000, 100))
        np.testing.assert_array_equal(ds["snap_surface_uz"].values, np.ones((1, 2, 3)))
    finally:
        ds.close()


def test_sigkill_during_continuous_flushing_leaves_a_readable_file(tmp_path):
    """Kill at random moments while the child flushes every sample (worst case: inside a flush).

    Requirement: the file opens with xarray and every complete row holds exactly what was written.
    A row of the flush that was interrupted may be missing or NaN-filled; none may hold other values.
    """
    rng = np.random.default_rng(0)
    for _trial in range(4):
        proc, nc = _child(tmp_path, "loop")
        try:
            assert proc.stdout.readline().strip() == "started"
            time.sleep(float(rng.uniform(0.05, 0.4)))
        finally:
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=30)
        xr.open_dataset(nc).close()
        ds = read_results(nc)
        try:
            n = ds.sizes["time"]
            assert n > 0
            t = ds["time"].values
            z = ds["cg_z"].values
            ok = np.isfinite(t)
            np.testing.assert_array_equal(t[ok], 1e-3 * np.flatnonzero(ok))
            good = np.isfinite(z)
            np.testing.assert_array_equal(z[good], np.flatnonzero(good).astype(float))
            assert good[: max(0, n - 1)].all()          # at most the interrupted last flush is incomplete
        finally:
            ds.close()
        nc.unlink()


def test_declared_extra_series_and_non_strict_mode(tmp_path, caplog):
    p = tmp_path / "r.nc"
    w = ResultsWriter(p, contact_names=["a", "b"], vehicle_outputs={"cg_z": "m", "spring": ("N", "spring force")},
                      contact_series=["surface_z"], series=["pavement_load"],
                      energies=["kinetic", "balance_error_rel"], strict=False)
    with caplog.at_level("WARNING", logger="cosim.results"):
        for i in range(3):
            w.append(float(i), {"cg_z": 1.0, "spring": 2.0, "surface_z": [-1e-4, -2e-4], "pavement_load": 5e4,
                                "not_declared": 1.0})
            w.append_energy(float(i), {"kinetic": 1.0, "balance_error_rel": 1e-9, "internal_work": 3.0})
    w.close()
    assert caplog.text.count("not_declared") == 1 and caplog.text.count("energy_internal_work") == 1
    ds = read_results(p)
    assert ds["surface_z"].dims == ("time", "contact") and ds["surface_z"].attrs["units"] == "m"
    np.testing.assert_array_equal(ds["surface_z"].values[2], [-1e-4, -2e-4])
    assert ds["pavement_load"].attrs["units"] == "N" and ds["spring"].attrs["long_name"] == "spring force"
    assert ds["energy_balance_error_rel"].attrs["units"] == "1" and ds["energy_kinetic"].attrs["units"] == "J"
    assert "not_declared" not in ds and "energy_internal_work" not in ds
    w2 = ResultsWriter.reopen(p)                     # roles survive a reopen
    assert "surface_z" in w2.contact_series and "pavement_load" in w2.scalar_series and w2.strict
    w2.append(3.0, {"surface_z": [0.0, 0.0], "pavement_load": 1.0})
    with pytest.raises(KeyError, match="not_declared"):
        w2.append(4.0, {"not_declared": 1.0})
    w2.close()
    assert read_results(p).sizes["time"] == 4


FSIZE_CHILD = textwrap.dedent(
    """
    import resource, signal, sys
    import numpy as np
    sys.path.insert(0, {root!r})
    sys.path.insert(0, {tests!r})
    from test_results import make_writer, sample
    from cosim.results import ResultsWriteError
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)   # writes past the limit fail with EFBIG instead of killing us
    path, mode, limit = sys.argv[1], sys.argv[2], int(sys.argv[3])
    w = make_writer(path, merge_every=1000)
    for i in range(300):
        w.append(1e-3 * i, sample(i), step=i)
        if i % 50 == 0:
            w.append_energy(1e-3 * i, {{"kinetic": float(i)}})
        if i % 100 == 99:
            w.flush()
    w.write_snapshot("surface", 0.25, "uz", np.full((5, 9), 0.25))
    w.flush()
    if mode == "merge":
        w.merge()                          # results.nc now holds everything so far: the limit hits the next merge
    print("flushed", w.n_samples, flush=True)
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.RLIM_INFINITY))
    for i in range(300, 400):
        w.append(1e-3 * i, sample(i), step=i)
    try:
        if mode == "part":
            w.flush()
        else:
            w.close()
        print("no error", flush=True)
    except ResultsWriteError as exc:
        print("error", exc, flush=True)
    """
)


def _write_all(w, lo, hi):
    for i in range(lo, hi):
        w.append(1e-3 * i, sample(i), step=i)
        if i % 50 == 0:
            w.append_energy(1e-3 * i, {"kinetic": float(i)})
        if i == 299:
            w.write_snapshot("surface", 0.25, "uz", np.full((5, 9), 0.25))


@pytest.mark.parametrize("mode", ["part", "merge"])
def test_file_size_limit_during_a_flush_keeps_every_flushed_sample(tmp_path, mode):
    """A real failing write: a child process under RLIMIT_FSIZE (SIGXFSZ ignored, so writes fail with EFBIG).

    ``part``: the limit (4 kB) is below the size of the part being written (~60 kB), so the flush fails
    half-way. ``merge``: the limit (600 kB, above a part, below the copy of the ~750 kB file) makes the
    copy-on-write merge of ``close`` fail. Either way the error names the path and "file too large", the
    file plus its parts hold exactly the samples (and energies, snapshot) flushed before, and a
    reopen without the limit (``cosim resume``) completes a file equal, variable by variable, to one
    written without a fault.
    """
    limit = 4000 if mode == "part" else 600_000
    script = tmp_path / "child.py"
    script.write_text(FSIZE_CHILD.format(root=str(ROOT), tests=str(ROOT / "tests")), encoding="utf-8")
    nc = tmp_path / "r.nc"
    r = subprocess.run([sys.executable, str(script), str(nc), mode, str(limit)], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0] == "flushed 300"
    assert lines[1].startswith("error") and "file too large" in lines[1], lines[1]
    assert (str(tmp_path / "r.nc.parts") if mode == "part" else str(tmp_path / "r.nc.merging")) in lines[1]
    assert not list(tmp_path.glob("*.merging")) and not list((tmp_path / "r.nc.parts").glob(".tmp_*"))
    xr.open_dataset(nc).close()
    ds = read_results(nc)
    n = 300 if mode == "part" else 400                 # close() flushed its last 100 rows as a part, then the merge failed
    np.testing.assert_array_equal(ds["time"].values, 1e-3 * np.arange(n))
    np.testing.assert_array_equal(ds["cg_z"].values, -1e-3 * np.arange(n))
    np.testing.assert_array_equal(ds["contact_force"].values[:, 2], 3.0 * np.arange(n))
    np.testing.assert_array_equal(ds["energy_kinetic"].values, np.arange(0.0, 300, 50))
    np.testing.assert_array_equal(ds["snap_surface_uz"].values, np.full((1, 5, 9), 0.25))
    # resume after the space is back: reopen cut at the last flushed time, write the rest
    w = ResultsWriter.reopen(nc, truncate_after=0.299)
    _write_all(w, 300, 400)
    w.close()
    ref_path = tmp_path / "ref.nc"
    with make_writer(ref_path) as ref:
        _write_all(ref, 0, 400)
    a, b = read_results(nc), read_results(ref_path)
    assert set(a.variables) == set(b.variables)
    for v in a.variables:
        np.testing.assert_array_equal(a[v].values, b[v].values, err_msg=v)
    assert not (tmp_path / "r.nc.parts").exists() or not list((tmp_path / "r.nc.parts").iterdir())


def test_stale_parts_of_an_old_file_are_not_merged_into_a_new_one(tmp_path):
    p = tmp_path / "r.nc"
    w = make_writer(p)
    w.append(0.0, sample(0))
    w.flush()                                          # a part, never merged (the process "died")
    with make_writer(p) as w2:                         # a new file of the same name
        w2.append(5.0, sample(5))
    np.testing.assert_array_equal(read_results(p)["time"].values, [5.0])
