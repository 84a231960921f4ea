"""Figures from a synthetic results file: the expected PNGs are written, non-empty; absent data are skipped."""

from __future__ import annotations

import logging

import numpy as np

from cosim.plot import plot_results
from cosim.results import DEFAULT_ENERGIES, ProbeInfo, ResultsWriter

EXPECTED = {
    "fig08_deflection_nephogram.png",
    "fig10_base_top_vertical_strain.png",
    "fig11_surface_deflection.png",
    "fig12_surface_vertical_strain.png",
    "fig13_s13_surface.png",
    "fig14_s13_base_top.png",
    "fig15_cg_displacement.png",
    "fig16_cg_acceleration.png",
    "contact_forces.png",
    "energy_balance.png",
    "probes_exx.png",
    "probes_sxz.png",
}


def synthetic(path):
    x = np.linspace(0.0, 16.0, 33)
    y = np.linspace(-2.0, 2.0, 17)
    probes = [ProbeInfo("defl_outer", "uz", x=8.0, y=-1.095, z=0.0),
              ProbeInfo("ezz_surface", "ezz", x=8.0, y=-1.095, z=0.0, layer="asphalt"),
              ProbeInfo("ezz_base_top", "ezz", x=8.0, y=-1.095, z=-0.15, layer="base"),
              ProbeInfo("s13_base_top", "sxz", x=8.0, y=-1.095, z=-0.15, layer="base"),
              ProbeInfo("exx_asphalt_bottom", "exx", x=8.0, y=-1.095, z=-0.15, layer="asphalt")]
    with ResultsWriter(path, contact_names=["fl", "fr", "rlo", "rli", "rri", "rro"],
                       vehicle_outputs=["cg_z", "cg_az", "pitch", "roll"], probes=probes,
                       energies=DEFAULT_ENERGIES, planes={"surface": (x, y, 0.0), "base_top": (x, y, -0.15)},
                       snapshot_fields=["uz", "sxz"], title="synthetic") as w:
        v = 60 / 3.6
        for i in range(200):
            t = 0.5 * i / 199
            xf, xr = 6.0 + v * t, 0.4 + v * t
            bump = lambda xa: np.exp(-((8.0 - xa) / 0.4) ** 2)  # noqa: E731
            w.append(t, {
                "cg_z": -2e-3 * (1 - np.cos(20 * t)), "cg_az": 0.8 * np.sin(20 * t), "pitch": 0.0, "roll": 0.0,
                "contact_force": np.array([26e3, 26e3, 26e3, 26e3, 26e3, 26e3]) * (1 + 0.05 * np.sin(30 * t)),
                "contact_x": np.array([xf, xf, xr, xr, xr, xr]),
                "contact_y": np.array([0.97, -0.97, 1.095, 0.765, -0.765, -1.095]),
                "probe_defl_outer": -4e-4 * (0.5 * bump(xf) + bump(xr)),
                "probe_ezz_surface": -80e-6 * bump(xr), "probe_ezz_base_top": -40e-6 * bump(xr),
                "probe_s13_base_top": 0.1e6 * np.gradient([bump(xr - 0.01), bump(xr + 0.01)])[0],
                "probe_exx_asphalt_bottom": 30e-6 * bump(xr),
            }, step=i)
            if i % 20 == 0:
                w.append_energy(t, {"external_work": 10.0 * t, "kinetic": 2.0 * t, "strain": 7.0 * t,
                                    "damping": 0.5 * t, "absorbed": 0.5 * t, "balance_error": 1e-3 * t})
        X, Y = np.meshgrid(x, y)
        for t in (0.12, 0.456):
            xr = 0.4 + v * t
            uz = -5e-4 * np.exp(-((X - xr) ** 2 + (np.abs(Y) - 0.93) ** 2) / 0.1)
            w.write_snapshot("surface", t, "uz", uz)
            w.write_snapshot("surface", t, "sxz", 0.08e6 * (X - xr) * np.exp(-((X - xr) ** 2) / 0.1))
            w.write_snapshot("base_top", t, "sxz", 0.12e6 * (X - xr) * np.exp(-((X - xr) ** 2) / 0.2))


def test_all_figures_written(tmp_path):
    nc = tmp_path / "results.nc"
    synthetic(nc)
    files = plot_results(nc, tmp_path / "fig")
    names = {p.name for p in files}
    assert names == EXPECTED
    for p in files:
        data = p.read_bytes()
        assert p.stat().st_size > 5000 and data[:8] == b"\x89PNG\r\n\x1a\n", p


def test_absent_variables_are_skipped(tmp_path, caplog):
    nc = tmp_path / "results.nc"
    with ResultsWriter(nc, vehicle_outputs=["cg_z"]) as w:
        for i in range(10):
            w.append(0.01 * i, {"cg_z": -1e-3 * i})
    with caplog.at_level(logging.INFO, logger="cosim.plot"):
        files = plot_results(nc, tmp_path / "fig")
    assert [p.name for p in files] == ["fig15_cg_displacement.png"]
    assert "snap_surface_uz" in caplog.text and "Fig. 11 skipped" in caplog.text


def _captured_figures(monkeypatch, nc, out):
    """Run plot_results keeping every Figure it saves: {file name: Figure}."""
    import cosim.plot as cp

    figs = {}
    real = cp.save_figure

    def keep(fig, out_dir, name, written):
        figs[name] = fig
        real(fig, out_dir, name, written)

    monkeypatch.setattr(cp, "save_figure", keep)
    plot_results(nc, out)
    return figs


def test_figures_as_a_reviewer_reads_them(tmp_path, monkeypatch):
    """What a journal reviewer checks, on every figure: no text outside the figure (clipped labels), no
    legend over an axes (over data, notes or peaks), every pair of lines in an axes distinguishable by at
    least two of colour / line style / marker, units in every title, math text for symbols, deflection
    drawn downward wherever it appears, and no energy term that is zero throughout drawn as a line."""
    nc = tmp_path / "results.nc"
    synthetic(nc)
    figs = _captured_figures(monkeypatch, nc, tmp_path / "fig")
    assert set(figs) == EXPECTED
    for name, fig in figs.items():
        fig.canvas.draw()
        r = fig.canvas.get_renderer()
        fb = fig.bbox
        tb = fig.get_tightbbox(r).transformed(fig.dpi_scale_trans)  # every drawn artist, in pixels
        assert tb.x0 >= fb.x0 - 1 and tb.x1 <= fb.x1 + 1 and tb.y0 >= fb.y0 - 1 and tb.y1 <= fb.y1 + 1, (name, tb, fb)
        axes = [a for a in fig.axes if a.get_visible() and a.get_label() != "<colorbar>"]
        for leg in fig.legends + [a.get_legend() for a in axes if a.get_legend()]:
            lb = leg.get_window_extent(r)
            for a in axes:
                assert not lb.overlaps(a.get_window_extent(r)), (name, "legend over an axes")
        for a in axes:
            styles = [(ln.get_color(), ln.get_linestyle(), ln.get_marker()) for ln in a.get_lines()
                      if not ln.get_label().startswith("_")]
            for i in range(len(styles)):
                for j in range(i + 1, len(styles)):
                    same = sum(p == q for p, q in zip(styles[i], styles[j]))
                    assert same <= 1, (name, styles[i], styles[j])
            assert "$" in a.get_ylabel() or a.get_ylabel() in ("energy [J]", "balance error [J]"), (name, a.get_ylabel())
        title = fig.get_suptitle() or axes[0].get_title()
        assert "[" in title and "]" in title, (name, title)
    for name, k in (("fig08_deflection_nephogram.png", 1), ("fig11_surface_deflection.png", 0)):
        assert figs[name].axes[k].yaxis_inverted(), name
    six = [ln for ln in figs["contact_forces.png"].axes[0].get_lines()]
    assert len(six) == 6


def test_energy_figure_leaves_out_zero_and_bookkeeping_terms(tmp_path, monkeypatch):
    """A fixed boundary absorbs nothing: 'absorbed' is not drawn but named; the bookkeeping terms are
    not drawn; the balance error has its own panel."""
    nc = tmp_path / "results.nc"
    with ResultsWriter(nc, vehicle_outputs=["cg_z"], energies=list(DEFAULT_ENERGIES) + ["initial", "total"]) as w:
        for i in range(5):
            t = 0.01 * i
            w.append(t, {"cg_z": 0.0})
            w.append_energy(t, {"external_work": 10.0 * t, "kinetic": 2.0 * t, "strain": 7.0 * t + 3.0, "damping": t,
                                "absorbed": 0.0, "balance_error": 1e-9 * t, "initial": 3.0, "total": 10 * t + 3.0})
    figs = _captured_figures(monkeypatch, nc, tmp_path / "fig")
    fig = figs["energy_balance.png"]
    top, bottom = fig.axes[:2]
    labels = [ln.get_label() for ln in top.get_lines()]
    assert labels == ["kinetic", "strain", "external work", "damping (total)"]
    assert "absorbed by the boundary" in top.get_title() and "initial (static state) 3 J" in top.get_title()
    assert bottom.get_ylabel() == "balance error [J]" and len(bottom.get_lines()) == 1
