"""`cosim static`: probes, critical strains and plane fields against layered theory; placement warnings; presets.

The quick tests use a coarse 9 m mesh (0.2 m elements, ~8 s per static solve), so they check the
plumbing and the physics that does not depend on the mesh size: which interface side a probe reads,
the sign of the strains, that the layered-theory columns are the Burmister solver's values at those
points, that the warning fires where the measured error is large. The accuracy against layered
theory on a real mesh, and the measured edge error, are the slow tests at the end.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from scenario_text import coarse_truck

from cosim.config import ScenarioError, load_builtin, load_scenario, override

STATIC_SCENARIO = """
title = "coarse static"
""" + coarse_truck("fixed") + """[run]
speed_kmh = 60.0
duration = 5.0          # far beyond the mesh end: irrelevant at rest
x_start = 7.0
[output]
snapshot_planes = ["surface", "base_top"]
snapshot_fields = ["uz", "ezz", "sxz"]
[[probes]]
name = "defl"
x = 1.4
y = -1.095
quantity = "uz"
[[probes]]
name = "ezz_base_top"
x = 1.4
y = -1.095
z = -0.15
layer = "base"
quantity = "ezz"
[[probes]]
name = "exx_ac_bottom"
x = 1.4
y = -1.095
z = -0.15
layer = "asphalt"
quantity = "exx"
[[probes]]
name = "exx_base_top"
x = 1.4
y = -1.095
z = -0.15
layer = "base"
quantity = "exx"
[[probes]]
name = "szz_mid_base"
x = 1.4
y = -1.095
z = -0.3
quantity = "szz"
"""


@pytest.fixture(scope="module")
def static_run(tmp_path_factory):
    from cosim.static_report import static_analysis

    d = tmp_path_factory.mktemp("static")
    path = d / "coarse.toml"
    path.write_text(STATIC_SCENARIO)
    rep = static_analysis(path, d / "out")
    return load_scenario(path), rep, d / "out"


def test_duration_is_irrelevant_at_rest(static_run):
    """The scenario's 5 s at 60 km/h would drive off the 9 m mesh: a run refuses it, the static analysis
    (same file) ran and wrote its files."""
    from cosim.build import build_simulation

    scn, rep, out = static_run
    with pytest.raises(ScenarioError, match=r"run\.duration"):
        build_simulation(scn)
    assert {"static.nc", "static_table.txt", "scenario.toml"} <= {p.name for p in out.iterdir()}
    assert abs(rep.forces.sum() - 16000 * 9.81) < 1e-6 * 16000 * 9.81


def test_probes_against_layered_theory(static_run):
    """Every probe has an FE value and both layered-theory values, and those are the Burmister solver's
    at the probe, on the side of the interface the probe's ``layer`` names (exact: the same call).

    Physics that holds on any mesh: under a tyre the base top is compressed vertically
    (e_zz < 0) and the asphalt bottom stretched horizontally (e_xx > 0), while the base top just below
    the interface is far less stretched than the stiff asphalt above it (the horizontal strain jumps
    across the bonded interface: the layer's side matters)."""
    from pavement.layered_elastic import CircularLoad, ElasticLayer, layered_response

    scn, rep, _ = static_run
    rows = {r.name: r for r in rep.probes}
    assert list(rows) == [p.name for p in scn.probes]
    for r in rows.values():
        assert np.isfinite([r.fe, r.let, r.let_rigid]).all(), r
    # independent layered-theory call: half-space column
    from cosim.build import build_simulation
    from cosim.static_report import at_rest_scenario

    sim = build_simulation(at_rest_scenario(scn))
    layers = [ElasticLayer(ly.E_static, ly.nu, ly.thickness) for ly in sim.layers[:-1]]
    layers.append(ElasticLayer(sim.layers[-1].E_static, sim.layers[-1].nu, None))
    xy = np.asarray(sim.vehicle.contact_xy(0.0))
    loads = [CircularLoad.from_force(x, y, f, 0.7e6) for (x, y), f in zip(xy, rep.forces)]
    p = [[1.4, -1.095, -0.15]]
    above = layered_response(layers, loads, p, interface_side="above")
    below = layered_response(layers, loads, p, interface_side="below")
    assert rows["exx_ac_bottom"].let == pytest.approx(above.strain[0, 0], rel=1e-12)
    assert rows["exx_base_top"].let == pytest.approx(below.strain[0, 0], rel=1e-12)
    assert rows["ezz_base_top"].let == pytest.approx(below.strain[0, 2], rel=1e-12)
    assert rows["defl"].let == pytest.approx(layered_response(layers, loads, [[1.4, -1.095, 0.0]]).displacement[0, 2],
                                             rel=1e-12)
    # signs (FE and theory) and the strain jump across the interface
    assert rows["ezz_base_top"].fe < 0 and rows["ezz_base_top"].let < 0
    assert rows["exx_ac_bottom"].fe > 0 and rows["exx_ac_bottom"].let > 0
    assert rows["exx_ac_bottom"].fe > 2 * rows["exx_base_top"].fe
    assert rows["szz_mid_base"].fe < 0 and rows["defl"].fe < 0
    # the rigid base at the mesh depth is stiffer than the half-space: smaller deflection
    assert abs(rows["defl"].let_rigid) < abs(rows["defl"].let)


def test_critical_strains_pick_the_worst_tyre(static_run):
    """The critical rows are the most tensile horizontal / most compressive vertical strain over the tyre
    centres (checked against an independent ProbeSet evaluation at every centre)."""
    from pavement.response import ProbeSet

    import xarray as xr

    scn, rep, out = static_run
    names = [r.name for r in rep.critical]
    assert names == ["asphalt_bottom_exx", "asphalt_bottom_eyy", "base_top_ezz", "subgrade_top_ezz"]
    with xr.open_dataset(out / "static.nc") as ds:
        cx, cy = ds.contact_x.values, ds.contact_y.values
    from cosim.build import build_simulation
    from cosim.static_report import at_rest_scenario

    sim = build_simulation(at_rest_scenario(scn))
    for r in rep.critical:
        assert r.where in rep.contact_names
        assert r.let < 0 if r.quantity == "ezz" else r.let > 0
    # the base-top vertical strain at every centre, from a fresh static solve of the same scenario
    from cosim.jobs import static_solver

    res = sim.coupling.static_equilibrium(static_solver(sim, "static"), tol=scn.static.tolerance)
    ps = ProbeSet(sim.mesh, sim.layers, np.column_stack([cx, cy, np.full(cx.size, -0.15)]), layer="base",
                  analysis="static")
    ezz = ps.strain(res.u)[:, 2]
    row = next(r for r in rep.critical if r.name == "base_top_ezz")
    assert row.fe == pytest.approx(ezz.min(), rel=1e-9)
    assert row.where == rep.contact_names[int(np.argmin(ezz))]


def test_static_file_has_plane_fields_and_labels(static_run):
    """static.nc holds the plane fields of output.snapshot_planes x snapshot_fields with units and long
    names; the surface u_z plane equals minus the stored deflection (same nodes, same state, 1e-15 m)."""
    import xarray as xr

    scn, rep, out = static_run
    with xr.open_dataset(out / "static.nc") as ds:
        for plane in scn.output.snapshot_planes:
            for f in scn.output.snapshot_fields:
                v = ds[f"plane_{plane}_{f}"]
                assert v.dims == ("y", "x") and np.isfinite(v.values).all()
                assert v.attrs["units"] == {"u": "m", "e": "1", "s": "Pa"}[f[0]] and len(v.attrs["long_name"]) > 10
        assert np.max(np.abs(ds.plane_surface_uz.values + ds.deflection.values)) < 1e-15
        for name, v in ds.variables.items():
            if v.dtype.kind == "f":
                assert "units" in v.attrs, name
            assert "long_name" in v.attrs, name
    text = (out / "static_table.txt").read_text()
    for word in ("critical strains", "probes", "exx_ac_bottom", "LET rigid", "LET half-space"):
        assert word in text


def test_cosim_plot_draws_the_static_figures(static_run, tmp_path):
    """`cosim plot` on a static folder draws the basin and the strain table (it wrote nothing before)."""
    _, _, out = static_run
    r = subprocess.run([sys.executable, "-m", "cosim", "plot", str(out), "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    names = sorted(p.name for p in tmp_path.glob("*.png"))
    assert names == ["static_basin.png", "static_strains.png"]
    assert all(p.stat().st_size > 10_000 for p in tmp_path.glob("*.png"))


def test_cosim_static_command(tmp_path):
    """`cosim static DIR/scenario.toml --out DIR --set ...` prints the tables (with the probes) and draws both
    figures; the user's own file in DIR is not overwritten by the resolved (overridden) copy."""
    (tmp_path / "o").mkdir()
    p = tmp_path / "o" / "scenario.toml"
    user_text = "# the user's own comments\n" + STATIC_SCENARIO
    p.write_text(user_text)
    r = subprocess.run([sys.executable, "-m", "cosim", "-q", "static", str(p), "--out", str(tmp_path / "o"),
                        "--set", "run.x_start=7.2"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "critical strains" in r.stdout and "exx_ac_bottom" in r.stdout and "2 figures" in r.stdout
    assert {f.name for f in (tmp_path / "o" / "figures").iterdir()} == {"static_basin.png", "static_strains.png"}
    assert p.read_text() == user_text
    assert 'x_start = 7.2' in (tmp_path / "o" / "scenario.resolved.toml").read_text()


def test_refused_static_creates_no_folder(tmp_path):
    """A tyre beyond the mesh at rest is refused before any output exists."""
    from cosim.static_report import static_analysis

    p = tmp_path / "off.toml"
    p.write_text(STATIC_SCENARIO.replace("x_start = 7.0", "x_start = 12.0"))
    with pytest.raises(ScenarioError, match=r"run\.x_start"):
        static_analysis(p, tmp_path / "out")
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------------------- placement


def test_edge_error_table_and_interpolation():
    """The tables hold the measured points; between them the error is interpolated, beyond them clipped."""
    from cosim.placement import EDGE_ERROR_TABLE, EDGE_WARN_DISTANCE, edge_error

    assert edge_error(0.083) == pytest.approx(67.2)
    assert edge_error(0.0) == pytest.approx(67.2)
    assert edge_error(0.433) == pytest.approx(0.5 * (52.0 + 30.7))
    assert 3.0 < edge_error(EDGE_WARN_DISTANCE) < 7.0  # the warning distance is where it falls to ~5 %
    assert all(a[0] < b[0] for a, b in zip(EDGE_ERROR_TABLE, EDGE_ERROR_TABLE[1:]))


def test_warning_near_the_mesh_start_and_none_mid_mesh(caplog):
    """The demo's rear axle stands 0.4 m from the mesh start (patch edge 0.28 m): warned with the measured
    +52 %; the same truck mid-way on a 30 m mesh, 8 m wide, is not warned."""
    import logging

    from cosim.build import build_simulation
    from cosim.placement import edge_warnings

    scn = override(load_builtin("demo"), {"pavement.mesh.preset": "tiny", "pavement.mesh.length": 16.0, "pavement.mesh.width": 4.0,
                                          "run.duration": 0.01, "output.snapshot_times": []})
    with caplog.at_level(logging.WARNING, logger="cosim.placement"):
        w = edge_warnings(build_simulation(scn))
    rear = [m for m in w if "rear_left_outer" in m]
    assert len(rear) == 1 and "0.28 m from the mesh start" in rear[0] and "+52 %" in rear[0] and "at rest" in rear[0]
    assert "rear_left_outer" in caplog.text
    mid = override(scn, {"pavement.mesh.length": 30.0, "pavement.mesh.width": 8.0, "run.x_start": 15.0})
    assert edge_warnings(build_simulation(mid)) == []


def test_warning_at_the_end_of_the_run():
    """A run whose front tyres end 0.5 m before the mesh end is warned 'at the end of the run'."""
    from cosim.build import build_simulation
    from cosim.placement import edge_warnings

    scn = override(load_builtin("demo"), {"pavement.mesh.preset": "tiny", "pavement.mesh.length": 30.0,
                                          "pavement.mesh.width": 8.0, "run.x_start": 15.0, "run.speed_kmh": 36.0,
                                          "run.duration": (30.0 - 0.5 - 0.1165 - 15.0) / 10.0,
                                          "output.snapshot_times": []})
    w = edge_warnings(build_simulation(scn))
    assert len(w) == 1 and "front_left" in w[0] and "end x = 30 m at the end of the run" in w[0], w


def test_presets_listing_matches_the_path_check():
    """`cosim presets`: the longest run it lists for a preset is what the scenario check accepts: 0.1 %
    shorter passes, 1 % longer is refused with run.duration (the check is independent code in cosim.build)."""
    from cosim.build import build_simulation
    from cosim.placement import truck_footprint, preset_rows

    rows = {r.name: r for r in preset_rows()}
    assert rows["tiny"].travel_fit < 0  # 4 m is shorter than the truck
    assert rows["demo"].elements == 12 * 42 * 160  # 12 slabs; 8 m wide: 42 lateral elements (fine band |y| < 1.35 m)
    span, back = truck_footprint()
    v = 60 / 3.6
    t = rows["small"].travel_fit / v
    base = {"pavement.mesh.preset": "small", "run.x_start": back + 1e-6, "output.snapshot_times": []}
    build_simulation(override(load_builtin("demo"), {**base, "run.duration": 0.999 * t}))
    with pytest.raises(ScenarioError, match=r"run\.duration"):
        build_simulation(override(load_builtin("demo"), {**base, "run.duration": 1.01 * t}))
    r = subprocess.run([sys.executable, "-m", "cosim", "presets", "--speed-kmh", "60"], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert "does not fit" in r.stdout and f"{t:.3f}" in r.stdout and "80,640" in r.stdout


# ---------------------------------------------------------------------------- slow validations


@pytest.mark.slow
def test_measured_edge_error_on_small(tmp_path):
    """The issue's measurement: on `small` with the rear axle 0.2 m from the mesh start, the rear-tyre
    deflections are 60-66 % above layered theory (rigid base); the warning states +67 % (tolerance: the
    table's 67.2 % comes from `demo`, `small` measured 66.2 %; both within 60-70 %)."""
    from cosim.static_report import static_analysis

    # measured with the paper's fixed supports (the rigid-base column is that model's reference)
    scn = override(load_builtin("demo"), {"pavement.mesh.preset": "small", "run.x_start": 5.8, "run.duration": 0.001,
                                          "output.snapshot_times": [], "probes": [], "pavement.boundary": "fixed"})
    rep = static_analysis(scn, tmp_path / "out")
    ex = 100 * (rep.fe_deflection / rep.let_rigid_deflection - 1)
    rear = [i for i, n in enumerate(rep.contact_names) if n.startswith("rear")]
    assert np.all((ex[rear] > 58) & (ex[rear] < 70)), ex
    assert any("+67 %" in w for w in rep.warnings)


@pytest.mark.slow
def test_static_strains_mid_mesh_against_layered_theory(tmp_path):
    """`demo` mesh (0.1 m elements in plan, about the tyre radius a = 0.109 m; 0.05 m at the surface), truck
    mid-way: FE against layered theory on a rigid base. Measured (2026-12-17): deflections -1.9 to +4.2 %
    (the mesh's own error; tolerance 6 %), asphalt-bottom exx +8.4 %, eyy -2.7 %, subgrade-top ezz -9.8 %
    (tolerance 15 %), and the base-top vertical strain -35 %: strains converge linearly with the element
    size and this mesh has h ~ a (README: -9 to -10 % at h = a/4 on Model 1), so the test pins that known
    coarse-mesh error between -45 and -25 % rather than pretending the demo mesh resolves it."""
    from cosim.static_report import static_analysis

    # the fixed supports at the mesh depth: the rigid-base layered column is exactly that model's reference
    scn = override(load_builtin("demo"), {"run.x_start": 10.8, "run.duration": 0.001, "output.snapshot_times": [],
                                          "pavement.boundary": "fixed"})
    rep = static_analysis(scn, tmp_path / "out")
    assert np.all(np.abs(rep.fe_deflection / rep.let_rigid_deflection - 1) < 0.06)
    rel = {r.name: r.fe / r.let_rigid - 1 for r in rep.critical}
    for name in ("asphalt_bottom_exx", "asphalt_bottom_eyy", "subgrade_top_ezz"):
        assert abs(rel[name]) < 0.15, (name, rel[name])
    assert -0.45 < rel["base_top_ezz"] < -0.25, rel
