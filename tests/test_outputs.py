"""What a run writes, as a new user meets it: labels of every results variable, ParaView files, CLI details.

One short coupled run (coarse 9 m mesh, ~100 explicit steps, ParaView output on) serves the tests that
read its files; the element-centre strain and stress of the VTK export are checked against the
independent probe code (:class:`pavement.response.ProbeSet`), which evaluates the element's full
strain operator including the incompatible modes.
"""

from __future__ import annotations

import json
import logging
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from scenario_text import coarse_truck

from cosim.config import ScenarioError, load_scenario, scenario_from_dict

RUN_SCENARIO = """
title = "labels run"
""" + coarse_truck("absorbing") + """[run]
speed_kmh = 60.0
duration = 0.004
x_start = 7.0
[solver]
energy_every = 20
[output]
sample_every = 5
snapshot_times = [0.002, 0.004]
snapshot_planes = ["surface", "base_top"]
snapshot_fields = ["uz", "sxz"]
vtk = true
[[probes]]
name = "defl"
x = 4.0
y = -1.095
quantity = "uz"
[[probes]]
name = "ezz_base"
x = 4.0
y = -1.095
z = -0.15
layer = "base"
quantity = "ezz"
[[probes]]
name = "s13"
x = 4.0
y = -1.095
z = -0.15
layer = "base"
quantity = "sxz"
"""

# variable -> (units, a regular expression its long_name must match)
LABELS = {
    "time": ("s", r"^simulated time$"),
    "step": ("1", r"time-step index"),
    "cg_z": ("m", r"vertical displacement of the vehicle body mass centre from its static equilibrium"),
    "cg_vz": ("m s-1", r"vertical velocity of the vehicle body"),
    "cg_az": ("m s-2", r"vertical acceleration of the vehicle body"),
    "pitch": ("rad", r"pitch angle .*positive nose down"),
    "roll": ("rad", r"roll angle .*positive left side up"),
    "front_axle_z": ("m", r"vertical displacement of the front axle"),
    "rear_axle_z": ("m", r"vertical displacement of the rear axle"),
    "front_axle_roll": ("rad", r"front axle roll angle"),
    "rear_axle_roll": ("rad", r"rear axle roll angle"),
    "pavement_load": ("N", r"force of the tyres on the pavement.*positive up.*-sum of contact_force"),
    "contact": (None, r"contact point name"),
    "contact_force": ("N", r"force of the pavement on the tyre, positive up"),
    "contact_force_x": ("N", r"^longitudinal force of the pavement on the tyre, positive along the travel \(\+x"),
    "contact_x": ("m", r"x of the contact point"),
    "contact_y": ("m", r"y of the contact point"),
    "surface_z": ("m", r"surface height under the contact"),
    "road_z": ("m", r"^road roughness height under the contact \(its wheel track; surface_z minus the pavement"),
    "probe_defl": ("m", r"^vertical \(z\) displacement u_z at probe defl$"),
    "probe_ezz_base": ("1", r"^normal zz \(vertical\) strain e_zz \(tensor, tension positive\) at probe"),
    "probe_s13": ("Pa", r"^shear xz stress s_xz \(tension positive\) at probe"),
    "energy_time": ("s", r"time of the energy sample"),
    "energy_kinetic": ("J", r"^kinetic energy of the pavement$"),
    "energy_strain": ("J", r"^strain energy of the pavement"),
    "energy_external_work": ("J", r"^work done on the pavement"),
    "energy_damping": ("J", r"dissipated by material damping"),
    "energy_damping_alpha": ("J", r"mass-proportional Rayleigh damping"),
    "energy_damping_beta": ("J", r"stiffness-proportional Rayleigh damping"),
    "energy_damping_viscoelastic": ("J", r"viscoelastic creep"),
    "energy_viscoelastic_stored": ("J", r"stored in the viscoelastic"),
    "energy_absorbed": ("J", r"absorbed by the boundary dashpots"),
    "energy_far_field": ("J", r"^energy transferred to the far field"),
    "energy_internal_work": ("J", r"work of the internal"),
    "energy_initial": ("J", r"energy of the reference \(static\) state"),
    "energy_total": ("J", r"^total energy: kinetic \+ strain"),
    "energy_balance_error": ("J", r"^energy balance error: total - external_work - initial$"),
    "energy_balance_error_rel": ("1", r"relative to the largest energy"),
    "snapshot_time": ("s", r"time of the field snapshot"),
    "x": ("m", r"x of the snapshot grid"),
    "y": ("m", r"y of the snapshot grid"),
    "snap_surface_uz": ("m", r"^vertical \(z\) displacement u_z on plane surface$"),
    "snap_surface_sxz": ("Pa", r"^shear xz stress s_xz .* on plane surface$"),
    "snap_base_top_uz": ("m", r"on plane base_top$"),
    "snap_base_top_sxz": ("Pa", r"on plane base_top$"),
}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """`cosim -q run` (quiet before the subcommand) with a --set override and redirected stderr."""
    d = tmp_path_factory.mktemp("outputs")
    scn = d / "run.toml"
    scn.write_text(RUN_SCENARIO.replace("duration = 0.004", "duration = 0.5"))  # --set brings it back
    out = d / "run"
    r = subprocess.run([sys.executable, "-m", "cosim", "-q", "run", str(scn), "--out", str(out),
                        "--set", "run.duration=0.004"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    return out, r


@pytest.mark.integration
def test_every_variable_labelled(run_dir):
    """Every variable of results.nc has the units and the long name of the table above (an unlisted
    variable fails too, so the table stays complete), no long name is a bare code name, and
    pavement_load holds what its name says: the tyres push the pavement down, -m g at t = 0."""
    import xarray as xr

    out, _ = run_dir
    with xr.open_dataset(out / "results.nc", decode_times=False) as ds:
        names = set(ds.variables)
        # energy_far_field exists only with boundary = "farfield"; every other listed variable must be there
        optional = {"energy_far_field"}
        assert names <= set(LABELS) and set(LABELS) - names <= optional, (sorted(names - set(LABELS)),
                                                                          sorted(set(LABELS) - names))
        for name in names:
            units, pattern = LABELS[name]
            a = ds[name].attrs
            assert a.get("units") == units, (name, a.get("units"))
            assert re.search(pattern, a["long_name"]), (name, a["long_name"])
            assert not re.search(r"\benergy [a-z]+_[a-z]+", a["long_name"]), (name, a["long_name"])
        f0 = float(ds.pavement_load.isel(time=0))
        assert f0 == pytest.approx(-16000 * 9.81, rel=1e-6)
        assert f0 == pytest.approx(-float(ds.contact_force.isel(time=0).sum()), rel=1e-12)


@pytest.mark.integration
def test_quiet_run_and_redirected_progress(run_dir):
    """`cosim -q run` works (the flag before the subcommand) and prints no progress; with the progress on
    and stderr redirected (not a terminal) the log has no carriage returns."""
    from cosim.progress import SimProgress

    _, r = run_dir
    assert "\r" not in r.stderr and "progress" not in r.stderr
    import io

    buf = io.StringIO()
    handler = logging.StreamHandler(buf)
    log = logging.getLogger("cosim.runner")
    log.addHandler(handler)
    old = log.level
    log.setLevel(logging.INFO)
    try:
        p = SimProgress(0.5, enabled=True, stream=buf)
        assert not p.tty
        for k in range(1, 101):
            p.update(0.005 * k, step=k)
        p.close()
    finally:
        log.removeHandler(handler)
        log.setLevel(old)
    lines = buf.getvalue().splitlines()
    assert "\r" not in buf.getvalue()
    assert len(lines) == 9 and "t = 0.0500 / 0.5000 s (10 %)" in lines[0] and "(90 %)" in lines[-1], lines


@pytest.mark.integration
def test_paraview_collection(run_dir):
    """vtk = true: one .vtu per snapshot time and fields.pvd listing them with their times; every .vtu
    holds displacement, velocity, strain, stress and layer of the right sizes."""
    import meshio

    out, _ = run_dir
    vtus = sorted(out.glob("fields_*.vtu"))
    assert len(vtus) == 2
    root = ET.parse(out / "fields.pvd").getroot()
    sets = list(root.iter("DataSet"))
    assert root.get("type") == "Collection" and [d.get("file") for d in sets] == [p.name for p in vtus]
    times = [float(d.get("timestep")) for d in sets]
    assert times == pytest.approx([0.002, 0.004], abs=4e-5)  # the nearest step (dt ~ 4e-5 s)
    m = meshio.read(vtus[-1])
    n_cells = len(m.cells_dict["hexahedron"])
    assert set(m.point_data) == {"displacement", "velocity"}
    assert {"strain", "stress", "layer"} <= set(m.cell_data)
    assert m.cell_data_dict["strain"]["hexahedron"].shape == (n_cells, 6)
    assert np.isfinite(m.cell_data_dict["stress"]["hexahedron"]).all()
    assert m.point_data["displacement"][:, 2].min() < 0  # loaded: deflected downwards


def test_vtk_true_without_snapshot_times_is_an_error():
    """Before, vtk = true without snapshot times wrote nothing, silently."""
    import tomllib

    d = tomllib.loads(RUN_SCENARIO)
    d["output"]["snapshot_times"] = []
    with pytest.raises(ScenarioError, match=r"output\.vtk.*snapshot_times"):
        scenario_from_dict(d)


def _graded_mesh():
    from pavement.mesh import layered_mesh

    return layered_mesh((0.0, 1.2), (-0.5, 0.4), [0.1, 0.3, 0.5], ["asphalt", "base", "subgrade"], h_fine=0.1,
                        h_max=0.3, growth=1.5, fine_x=[(0.3, 0.5)], fine_y=[(-0.1, 0.1)])


def test_centre_strain_and_stress_equal_the_probe_code():
    """Element-centre strain/stress of the VTK export = ProbeSet at the element centres (the full strain
    operator with the condensed incompatible modes, which vanish at the centre), for a random field on
    a graded mesh: 1e-12 relative. Viscoelastic layers: with random branch histories the stress is the
    probe code's D(E)(g_inf e(u) + sum g_j e(q_j)), same tolerance."""
    from pavement.materials import Layer
    from pavement.response import ProbeSet

    from cosim.vtk import centre_strain, centre_stress

    mesh = _graded_mesh()
    rng = np.random.default_rng(3)
    u = rng.standard_normal((3,) + mesh.node_shape) * 1e-4
    layers = [Layer("asphalt", 0.1, E=3e9, E_static=1.2e9, nu=0.35, rho=2400.0, prony=((0.3, 0.01), (0.2, 0.1))),
              Layer("base", 0.3, E=1.5e9, E_static=1.5e9, nu=0.3, rho=2200.0),
              Layer("subgrade", 0.5, E=60e6, E_static=60e6, nu=0.4, rho=1900.0)]
    xc = 0.5 * (mesh.x[1:] + mesh.x[:-1])
    yc = 0.5 * (mesh.y[1:] + mesh.y[:-1])
    zc = 0.5 * (mesh.z[1:] + mesh.z[:-1])
    Z, Y, X = np.meshgrid(zc, yc, xc, indexing="ij")
    pts = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    e = centre_strain(mesh, u).reshape(-1, 6)
    ps = ProbeSet(mesh, layers, pts, analysis="dynamic")
    assert np.max(np.abs(e - ps.strain(u))) < 1e-12 * np.max(np.abs(e))
    ka, kb = 0, int(np.count_nonzero(mesh.slab_layer == 0))
    Q = rng.standard_normal((2, 3, kb - ka + 1) + mesh.node_shape[1:]) * 1e-4
    s = centre_stress(mesh, layers, u, Q).reshape(-1, 6)
    ref = ps.stress(u, Q)
    assert np.max(np.abs(s - ref)) < 1e-12 * np.max(np.abs(ref))


def test_vtk_series_extends_on_resume(tmp_path):
    """A second VtkSeries in the same folder (a resumed run) keeps the earlier entries, and a step written
    again replaces its entry instead of duplicating it."""
    from pavement.materials import table1_layers

    from cosim.vtk import VtkSeries, render_section

    mesh = _graded_mesh()
    layers = table1_layers()[:3]
    u = np.zeros((3,) + mesh.node_shape)
    u[2] = -1e-4 * np.exp(-((mesh.x[None, None, :] - 0.4) ** 2) / 0.01) * (1 + mesh.z[:, None, None])
    a = VtkSeries(tmp_path, mesh, layers)
    a.write(10, 0.001, u)
    a.write(20, 0.002, u)
    b = VtkSeries(tmp_path, mesh, layers)
    b.write(20, 0.002, u)
    b.write(30, 0.003, u)
    sets = [(d.get("file"), float(d.get("timestep"))) for d in ET.parse(tmp_path / "fields.pvd").getroot().iter("DataSet")]
    assert sets == [("fields_000000010.vtu", 0.001), ("fields_000000020.vtu", 0.002), ("fields_000000030.vtu", 0.003)]
    png = render_section(tmp_path / "fields_000000030.vtu", tmp_path / "s.png", y=0.0)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


# ---------------------------------------------------------------------------- CLI details


def _cosim(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "cosim", *args], capture_output=True, text=True, timeout=timeout)


def test_set_overrides_are_validated_like_the_file(tmp_path):
    """--set values are TOML values, re-validated with the whole scenario: a typo names the key (with a
    suggestion), an out-of-range value its range; exit code 2, no folder created, no traceback."""
    from cosim.cli import load_with_overrides, parse_set

    assert parse_set(["run.speed_kmh=80", "road.roughness=C", "output.snapshot_times=[0.1, 0.2]", 'title="a b"']) == {
        "run.speed_kmh": 80, "road.roughness": "C", "output.snapshot_times": [0.1, 0.2], "title": "a b"}
    p = tmp_path / "run.toml"
    p.write_text(RUN_SCENARIO)
    scn = load_with_overrides(p, ["run.speed=10", "run.distance=0.05"])  # the exclusive partners are dropped
    assert scn.speed_ms == 10.0 and scn.duration_s == pytest.approx(0.005)
    r = _cosim("run", str(p), "--out", str(tmp_path / "o"), "--set", "run.speeed=3", "--set", "run.duration=-1")
    assert r.returncode == 2 and not (tmp_path / "o").exists()
    assert "run.speeed" in r.stderr and "did you mean 'speed'" in r.stderr and "run.duration = -1" in r.stderr
    assert "with --set" in r.stderr and "Traceback" not in r.stderr


def test_layered_cli_help_formats_and_errors():
    """`cosim layered`: its own usage name, the negative-number rule and --interface-side in the help,
    CSV and JSON output that parse back to the table's numbers, errors without numpy reprs."""
    r = _cosim("layered", "--help")
    assert r.returncode == 0 and r.stdout.startswith("usage: cosim layered")
    text = " ".join(r.stdout.split())
    assert "--load=-0.16" in text and "layer below (default) or above" in text
    args = ["layered", "--layers", "3e9,0.35,0.15;80e6,0.4", "--load=-0.1,0,26160,0.7e6", "--points", "0,0,0;0,0,-0.15"]
    csv = _cosim(*args, "--format", "csv")
    js = _cosim(*args, "--format", "json")
    assert csv.returncode == 0 and js.returncode == 0, csv.stderr + js.stderr
    head, *rows = csv.stdout.strip().splitlines()
    assert head.split(",")[:6] == ["x", "y", "z", "ux", "uy", "uz"] and len(rows) == 2
    pts = json.loads(js.stdout)["points"]
    assert [float(v) for v in rows[1].split(",")[:-1]] == pytest.approx([pts[1][c] for c in head.split(",")[:-1]],
                                                                        rel=1e-9, abs=1e-30)
    assert pts[1]["ezz"] < 0 and pts[0]["uz"] < 0
    bad = _cosim("layered", "--layers", "3e9,0.35,0.15;80e6,0.4", "--load", "0,0,26160,0.7e6", "--points", "0,0,0.1")
    assert bad.returncode == 2 and "np.float64" not in bad.stderr and "z=0.1" in bad.stderr


def test_help_documents_exit_codes_and_commands():
    r = _cosim("--help")
    assert r.returncode == 0
    for word in ("presets", "static", "exit codes", "130", "--load=-0.16"):
        assert word in r.stdout
    r = _cosim("run", "--help")
    assert "--set KEY=VALUE" in r.stdout and "exit codes" in r.stdout


@pytest.mark.integration
def test_resume_of_a_finished_run_does_no_work(run_dir):
    """`cosim resume` on a finished run returns at once and leaves results.nc untouched."""
    out, _ = run_dir
    before = (out / "results.nc").stat().st_mtime_ns, (out / "results.nc").read_bytes()
    r = _cosim("resume", str(out), "-q")
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("finished:") and ", wall 0.0 s" in r.stdout
    assert ((out / "results.nc").stat().st_mtime_ns, (out / "results.nc").read_bytes()) == before


@pytest.mark.integration
def test_stop_after_steps_is_not_finished(tmp_path):
    """A run stopped early by stop_after_steps records status "stopped" (it was "finished")."""
    from cosim.jobs import run_scenario

    p = tmp_path / "run.toml"
    p.write_text(RUN_SCENARIO.replace("vtk = true", "vtk = false"))
    s = run_scenario(load_scenario(p), tmp_path / "o", progress=False, stop_after_steps=20)
    assert s.status == "stopped" and s.steps == 20
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["status"] == "stopped"


def test_plot_with_nothing_to_draw_fails(tmp_path):
    """`cosim plot` on a file without drawable data exits 2 with a message (it exited 0 with no figure)."""
    from cosim.results import ResultsWriter

    with ResultsWriter(tmp_path / "results.nc", vehicle_outputs=["cg_z"]):
        pass
    r = _cosim("plot", str(tmp_path))
    assert r.returncode == 2 and "nothing to draw" in r.stderr
    assert _cosim("plot", str(tmp_path / "missing")).returncode == 2


def test_refused_run_leaves_no_folder(tmp_path):
    """The README's failure: a run that does not fit the mesh is refused before its folder exists."""
    from cosim.config import load_builtin, override
    from cosim.jobs import run_scenario

    scn = override(load_builtin("demo"), {"run.speed_kmh": 80.0})  # 0.55 s at 80 km/h: off the 16 m mesh
    with pytest.raises(ScenarioError, match=r"run\.duration"):
        run_scenario(scn, tmp_path / "run80")
    assert not os.path.exists(tmp_path / "run80")
