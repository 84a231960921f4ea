"""Paper-style figures from a results file (matplotlib, Agg; no pyplot state).

>>> from cosim.plot import plot_results                    # doctest: +SKIP
>>> for p in plot_results("run/results.nc", "run/figures"): # doctest: +SKIP
...     print(p.name)

Each figure is drawn only when its data are in the file; a missing variable
is skipped with a log line. Conventions on the plots, the same in every
figure: *deflection* ``w = -u_z`` in mm is positive down and **drawn
downward** (the deflection axis is inverted, so a basin looks like a basin);
strains are in microstrain with the project's sign (tension positive,
**compression negative**); stresses in MPa, tension positive; ``S13`` is
``sigma_xz``. Lines that may overlap (symmetric tyres, probes) differ in
colour, line style and marker; legends sit outside the axes so that they
cover no data and no note; terms that are zero throughout (e.g. the energy
absorbed by a fixed boundary) are left out and named in a note.

=====================================  ===============================================  ============
file                                   content                                          paper
=====================================  ===============================================  ============
``fig08_deflection_nephogram.png``     surface deflection field at the snapshot of      Fig. 8
                                       largest deflection, and the basin along x
``fig10_base_top_vertical_strain.png`` ``ezz`` probes below the surface (base top)      Fig. 10
``fig11_surface_deflection.png``       ``uz`` probes at the surface, as deflection      Fig. 11
``fig12_surface_vertical_strain.png``  ``ezz`` probes at the surface                    Fig. 12
``fig13_s13_surface.png``              ``snap_surface_sxz``                             Fig. 13
``fig14_s13_base_top.png``             ``snap_base_top_sxz``                            Fig. 14
``fig15_cg_displacement.png``          ``cg_z`` in mm                                   Fig. 15
``fig16_cg_acceleration.png``          ``cg_az`` in m/s^2                               Fig. 16
``contact_forces.png``                 ``contact_force`` per contact in kN
``energy_balance.png``                 ``energy_*`` terms in J
``probes_<quantity>.png``              other probe quantities (``exx``, ``sxz``, ...)
``static_basin.png``                   ``cosim static``: deflection field and basin
                                       with the layered-theory values at the tyres
``static_strains.png``                 ``cosim static``: critical strains and probes,
                                       FE against layered theory (table)
=====================================  ===============================================  ============
"""

from __future__ import annotations

import logging
import os
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

logger = logging.getLogger(__name__)

__all__ = ["plot_results", "plot_static", "is_static_file", "line_style", "math_symbol"]

_STRAIN_LABEL = r"$\mu\varepsilon$"
_SIGN_NOTE = "tension +, compression −"
_DEFLECTION_LABEL = r"deflection $w = -u_z$ [mm] (down +)"
_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b", "#e377c2",
            "#7f7f7f", "#bcbd22", "#000000", "#aec7e8", "#98df8a", "#ff9896")
_STYLES = ("-", "--", "-.", ":")
_MARKERS = ("o", "s", "^", "v", "D", "x", "+", "*", "<", ">", "p", "h", "1", "2")


def line_style(i: int, n_points: int) -> dict[str, Any]:
    """Colour, line style and marker of the ``i``-th line: each pair of lines differs in at least two of them,
    markers staggered so that lines lying on top of each other stay distinguishable."""
    every = max(1, n_points // 10)
    return dict(color=_COLOURS[i % len(_COLOURS)], linestyle=_STYLES[i % len(_STYLES)], marker=_MARKERS[i % len(_MARKERS)],
                markevery=(min(i * max(1, every // 6), max(0, n_points - 1)), every), markersize=4, linewidth=1.2,
                markerfacecolor="none")


def math_symbol(quantity: str) -> str:
    """Math text of a quantity: ``uz`` -> ``$u_z$``, ``exx`` -> ``$\\varepsilon_{xx}$``, ``sxz`` -> ``$\\sigma_{xz}$``."""
    q, comp = quantity[:1], quantity[1:]
    base = {"u": "u", "v": "v", "e": r"\varepsilon", "s": r"\sigma"}.get(q)
    if base is None or not comp:
        return quantity
    return f"${base}_{{{comp}}}$"


def _legend_outside(ax: Any, fontsize: str = "small", ncol: int | None = None) -> None:
    """Legend below the axes, outside them: it covers no line, peak or note."""
    handles, labels = ax.get_legend_handles_labels()
    if not handles:
        return
    n = len(handles)
    ncol = ncol or (n if n <= 3 else (3 if n <= 9 else 4))
    ax.figure.legend(handles, labels, loc="outside lower center", ncol=ncol, fontsize=fontsize, frameon=False)


def _new_figure(size: tuple[float, float] = (7.0, 4.0)):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=120, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Any, out_dir: Path, name: str, written: list[Path]) -> None:
    p = out_dir / name
    fig.savefig(p)
    written.append(p)
    logger.info("wrote %s", p)


def _probe_meta(ds: Any) -> list[dict]:
    out = []
    for name, v in ds.data_vars.items():
        if not str(name).startswith("probe_") or v.dims != ("time",):
            continue
        a = v.attrs
        out.append(dict(var=str(name), name=str(a.get("probe_name", str(name)[6:])), quantity=str(a.get("quantity", "")),
                        x=float(a.get("x", np.nan)), y=float(a.get("y", np.nan)), z=float(a.get("z", np.nan)),
                        layer=str(a.get("layer", ""))))
    return out


def _probe_label(p: dict) -> str:
    parts = [p["name"]]
    if np.isfinite(p["x"]) and np.isfinite(p["y"]):
        parts.append(f"x={p['x']:g} m, y={p['y']:g} m")
    if p["layer"]:
        parts.append(p["layer"])
    return ", ".join(parts[:1]) + (f" ({'; '.join(parts[1:])})" if len(parts) > 1 else "")


def _time_series(ds: Any, probes: list[dict], scale: float, ylabel: str, title: str, out_dir: Path,
                 fname: str, written: list[Path], note: str = "", downward: bool = False) -> None:
    fig = _new_figure((8.0, 4.0))
    ax = fig.add_subplot()
    t = np.asarray(ds["time"].values, float)
    for i, p in enumerate(probes):
        ax.plot(t, scale * np.asarray(ds[p["var"]].values, float), label=_probe_label(p), **line_style(i, t.size))
    ax.set_xlabel(r"time $t$ [s]")
    ax.set_ylabel(ylabel)
    fig.suptitle(title + (f" ({note})" if note else ""))
    if downward:
        ax.invert_yaxis()
    ax.grid(True, alpha=0.3)
    _legend_outside(ax)
    save_figure(fig, out_dir, fname, written)


def _pick_snapshot(da: Any) -> int | None:
    a = np.asarray(da.values, float)
    with np.errstate(invalid="ignore"):
        m = np.nanmax(np.abs(a.reshape(a.shape[0], -1)), axis=1) if a.size else np.array([])
    if m.size == 0 or not np.any(np.isfinite(m)):
        return None
    return int(np.nanargmax(m))


def _field_plot(ds: Any, var: str, scale: float, clabel: str, title: str, out_dir: Path, fname: str,
                written: list[Path], basin: bool = False, cmap: str = "RdBu_r", symmetric: bool = True) -> None:
    da = ds[var]
    k = _pick_snapshot(da)
    if k is None:
        logger.info("plot: %s holds no finite values; %s skipped", var, fname)
        return
    ydim, xdim = da.dims[1], da.dims[2]
    x = np.asarray(ds[xdim].values, float)
    y = np.asarray(ds[ydim].values, float)
    f = scale * np.asarray(da.values[k], float)
    t = float(ds[da.dims[0]].values[k])
    fig = _new_figure((8.5, 6.0) if basin else (8.5, 3.8))
    if basin:
        ax, ax2 = fig.subplots(2, 1, height_ratios=[1.6, 1.0])
    else:
        ax = fig.add_subplot()
    vmax = float(np.nanmax(np.abs(f))) if symmetric else None
    kw: dict[str, Any] = dict(shading="auto", cmap=cmap)
    if symmetric and vmax and vmax > 0:
        kw.update(vmin=-vmax, vmax=vmax)
    mesh = ax.pcolormesh(x, y, f, **kw)
    fmax = float(np.nanmax(np.abs(f)))
    if fmax > 0:
        levels = np.linspace(-fmax, fmax, 11) if symmetric else np.linspace(0.0, float(np.nanmax(f)), 6)
        levels = levels[np.abs(levels) > 0.05 * fmax]  # no contour of round-off around zero
        if levels.size:
            try:
                ax.contour(x, y, f, levels=np.sort(levels), colors="k", linewidths=0.4)
            except (ValueError, TypeError):  # degenerate fields
                pass
    fig.colorbar(mesh, ax=ax, label=clabel, shrink=0.9, fraction=0.05, pad=0.02)
    ax.set_xlabel(r"$x$ [m] (direction of travel)")
    ax.set_ylabel(r"$y$ [m]")
    ax.set_aspect("equal", adjustable="box")
    fig.suptitle(f"{title}, $t$ = {t:.3f} s")
    if basin:
        j, i = np.unravel_index(int(np.nanargmax(f)), f.shape)
        _basin_axes(ax2, x, f[j, :], y[j], f[j, i], x[i])
    save_figure(fig, out_dir, fname, written)


def _basin_axes(ax: Any, x: np.ndarray, w: np.ndarray, y_line: float, w_max: float, x_max: float) -> None:
    """Deflection basin ``w(x)`` [mm] drawn downward (inverted axis)."""
    ax.plot(x, w, "k-", label="FE")
    ax.set_xlabel(r"$x$ [m]")
    ax.set_ylabel(r"$w$ [mm] (down +)")
    ax.set_title(rf"basin along $x$ at $y$ = {y_line:.3f} m: max {w_max:.3f} mm at $x$ = {x_max:.2f} m", fontsize="medium")
    ax.invert_yaxis()
    ax.grid(True, alpha=0.3)


_ENERGY_WORDS = {
    "kinetic": "kinetic", "strain": "strain", "external_work": "external work", "damping": "damping (total)",
    "damping_alpha": r"damping, mass-proportional ($\alpha$)", "damping_beta": r"damping, stiffness-proportional ($\beta$)",
    "damping_viscoelastic": "viscoelastic creep", "viscoelastic_stored": "viscoelastic stored",
    "absorbed": "absorbed by the boundary", "internal_work": "internal work", "initial": "initial (static state)",
    "total": "total", "balance_error": "balance error",
}


_ENERGY_BOOKKEEPING = ("initial", "total", "internal_work")


def _energy_figure(ds: Any, energies: list, out: Path, written: list[Path]) -> None:
    """Energy terms [J] (upper panel) and the balance error [J] (lower panel, its own scale).

    Each physical term is drawn once, in its own colour, style and marker; ``damping`` (total) is left
    out when its mass- and stiffness-proportional parts are there; the bookkeeping terms (initial,
    total, internal work) and terms that are zero throughout (e.g. the energy absorbed by a fixed
    boundary) are not drawn but named, with the initial energy's value, in the panel title.
    """
    te = np.asarray(ds["energy_time"].values, float)
    series = {str(v)[7:]: np.asarray(ds[v].values, float) for v in energies}
    series = {k: a for k, a in series.items() if np.any(np.isfinite(a))}
    err = series.pop("balance_error", None)
    skipped = [k for k in _ENERGY_BOOKKEEPING if k in series]
    if "damping_alpha" in series or "damping_beta" in series:
        skipped.append("damping") if "damping" in series else None
    terms = {k: a for k, a in series.items() if k not in skipped}
    top = max((float(np.nanmax(np.abs(a))) for a in terms.values()), default=0.0)
    zero = [k for k, a in terms.items() if not np.nanmax(np.abs(a)) > 1e-12 * top]
    fig = _new_figure((8.0, 5.2))
    ax, ax2 = fig.subplots(2, 1, sharex=True, height_ratios=[2.2, 1.0])
    for i, (k, a) in enumerate((k, a) for k, a in terms.items() if k not in zero):
        ax.plot(te, a, label=_ENERGY_WORDS.get(k, k.replace("_", " ")), **line_style(i, te.size))
    ax.set_ylabel("energy [J]")
    ax.grid(True, alpha=0.3)
    notes = []
    if "initial" in series:
        notes.append(f"initial (static state) {float(series['initial'][0]):.4g} J")
    if zero:
        notes.append("zero throughout: " + ", ".join(_ENERGY_WORDS.get(k, k) for k in zero))
    if notes:
        ax.set_title("; ".join(notes), fontsize="small", color="0.3")
    if err is not None:
        ax2.plot(te, err, color="k", linestyle="-", marker=".", markersize=3)
        ax2.set_ylabel("balance error [J]")
        ax2.set_title("balance error = total − external work − initial", fontsize="small", color="0.3")
        ax2.grid(True, alpha=0.3)
    else:
        ax2.set_visible(False)
    ax2.set_xlabel(r"time $t$ [s]")
    fig.suptitle("Pavement energy balance [J]")
    _legend_outside(ax)
    save_figure(fig, out, "energy_balance.png", written)


def plot_static(static_path: str | os.PathLike, out_dir: str | os.PathLike) -> list[Path]:
    """Figures of a ``cosim static`` result (``static.nc``): the basin and the strain table.

    ``static_basin.png``: the surface deflection field with the tyre centres, and the basin
    along the line of the largest deflection with the layered-theory deflections (rigid base,
    half-space) at the tyres on that line. ``static_strains.png``: the critical strains and
    the probes as a table, FE against both layered-theory columns.
    """
    import xarray as xr

    from cosim.static_report import display_scale

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    with xr.open_dataset(static_path) as ds:
        x, y = np.asarray(ds["x"].values, float), np.asarray(ds["y"].values, float)
        w = 1e3 * np.asarray(ds["deflection"].values, float)
        cx, cy = np.asarray(ds["contact_x"].values, float), np.asarray(ds["contact_y"].values, float)
        fig = _new_figure((8.5, 6.0))
        ax, ax2 = fig.subplots(2, 1, height_ratios=[1.6, 1.0])
        mesh = ax.pcolormesh(x, y, w, shading="auto", cmap="viridis")
        fig.colorbar(mesh, ax=ax, label=r"$w = -u_z$ [mm]", shrink=0.9, fraction=0.05, pad=0.02)
        ax.plot(cx, cy, "w+", markersize=8, label="tyre centres")
        ax.set_xlabel(r"$x$ [m] (direction of travel)")
        ax.set_ylabel(r"$y$ [m]")
        ax.set_aspect("equal", adjustable="box")
        ax.set_title("surface deflection field, + = tyre centres", fontsize="medium")
        fig.suptitle(r"Vehicle at rest: surface deflection $w = -u_z$ [mm] (positive down)")
        j, i = np.unravel_index(int(np.nanargmax(w)), w.shape)
        _basin_axes(ax2, x, w[j, :], y[j], w[j, i], x[i])
        on_line = np.abs(cy - y[j]) <= 0.5 * float(np.min(np.diff(y))) + 1e-9
        if not np.any(on_line):
            on_line = np.abs(cy - y[j]) == np.min(np.abs(cy - y[j]))
        ax2.plot(cx[on_line], 1e3 * ds["let_rigid_deflection"].values[on_line], "s", mfc="none", color="#d62728",
                 label="layered theory, rigid base at the mesh depth")
        ax2.plot(cx[on_line], 1e3 * ds["let_deflection"].values[on_line], "^", mfc="none", color="#1f77b4",
                 label="layered theory, half-space")
        ax2.legend(fontsize="small", loc="upper center", bbox_to_anchor=(0.5, -0.3), ncol=3, frameon=False)
        save_figure(fig, out, "static_basin.png", written)

        rows = []
        for kind in ("critical", "probe"):
            if kind not in ds.dims:
                continue
            for k in range(ds.sizes[kind]):
                q = str(ds[f"{kind}_quantity"].values[k])
                sc = display_scale(q)
                unit = {"u": "mm", "v": "mm/s", "e": "µε", "s": "MPa"}[q[0]]
                fe, lr, lh = (sc * float(ds[f"{kind}_{c}"].values[k]) for c in ("fe", "let_rigid", "let"))
                pct = (lambda a, b: f"{100 * (a - b) / b:+.1f}" if b and np.isfinite(b) else "–")
                rows.append([str(ds[kind].values[k]), str(ds[f"{kind}_where"].values[k]), f"{math_symbol(q)} [{unit}]",
                             f"{fe:.2f}", f"{lr:.2f}", pct(fe, lr), f"{lh:.2f}", pct(fe, lh)])
        if rows:
            fig = _new_figure((9.0, 0.8 + 0.26 * len(rows)))
            ax = fig.add_subplot()
            ax.axis("off")
            cols = ["point", "tyre / position", "quantity", "FE", "LET rigid", "diff [%]", "LET half-space", "diff [%]"]
            tab = ax.table(cellText=rows, colLabels=cols, loc="center", cellLoc="right", colLoc="center")
            tab.auto_set_font_size(False)
            tab.set_fontsize(8)
            tab.auto_set_column_width(list(range(len(cols))))
            fig.suptitle("Vehicle at rest: critical strains and probes, FE against layered elastic theory (LET)\n"
                         "tension +; LET rigid: rigid base at the mesh depth; LET half-space: bottom layer to infinity",
                         fontsize="medium")
            save_figure(fig, out, "static_strains.png", written)
        else:
            logger.info("plot: %s holds no strain table; static_strains.png skipped", static_path)
    return written


def is_static_file(path: str | os.PathLike) -> bool:
    """True for a ``cosim static`` result (``static.nc``)."""
    import xarray as xr

    with xr.open_dataset(path) as ds:
        return ds.attrs.get("product") == "vpcosim static analysis"


def plot_results(results_path: str | os.PathLike, out_dir: str | os.PathLike) -> list[Path]:
    """Draw the paper-style figures available in a results file.

    Parameters
    ----------
    results_path : path
        A file written by :class:`cosim.results.ResultsWriter`, or a ``static.nc`` of
        ``cosim static`` (then :func:`plot_static` draws its two figures).
    out_dir : path
        Folder for the PNG files (created if needed).

    Returns
    -------
    list of Path
        The files written, in drawing order.
    """
    from cosim.results import read_results

    if is_static_file(results_path):
        return plot_static(results_path, out_dir)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ds = read_results(results_path)
    written: list[Path] = []
    have = set(ds.variables)
    probes = _probe_meta(ds)
    by_q: dict[str, list[dict]] = defaultdict(list)
    for p in probes:
        by_q[p["quantity"]].append(p)
    at_surface = (lambda p: np.isfinite(p["z"]) and abs(p["z"]) < 1e-9)

    # Fig. 8: surface deflection field
    if "snap_surface_uz" in have:
        _field_plot(ds, "snap_surface_uz", -1e3, r"$w = -u_z$ [mm]",
                    r"Surface deflection $w = -u_z$ [mm] (positive down)", out, "fig08_deflection_nephogram.png",
                    written, basin=True, cmap="viridis", symmetric=False)
    else:
        logger.info("plot: no snap_surface_uz; Fig. 8 (deflection nephogram) skipped")

    # Fig. 10: vertical strain at the top of the base (ezz below the surface)
    deep_ezz = [p for p in by_q.get("ezz", []) if not at_surface(p)]
    if deep_ezz:
        _time_series(ds, deep_ezz, 1e6, rf"vertical strain $\varepsilon_{{zz}}$ [{_STRAIN_LABEL}]",
                     rf"Vertical strain $\varepsilon_{{zz}}$ [{_STRAIN_LABEL}] below the surface (base top)", out,
                     "fig10_base_top_vertical_strain.png", written, note=_SIGN_NOTE)
    else:
        logger.info("plot: no ezz probe below the surface; Fig. 10 skipped")

    # Fig. 11: surface deflection history
    surf_uz = [p for p in by_q.get("uz", []) if at_surface(p)]
    if surf_uz:
        _time_series(ds, surf_uz, -1e3, _DEFLECTION_LABEL, r"Surface deflection $w = -u_z$ [mm]",
                     out, "fig11_surface_deflection.png", written, note="positive down, drawn downward", downward=True)
    else:
        logger.info("plot: no uz probe at the surface; Fig. 11 skipped")

    # Fig. 12: surface vertical strain history
    surf_ezz = [p for p in by_q.get("ezz", []) if at_surface(p)]
    if surf_ezz:
        _time_series(ds, surf_ezz, 1e6, rf"vertical strain $\varepsilon_{{zz}}$ [{_STRAIN_LABEL}]",
                     rf"Vertical strain $\varepsilon_{{zz}}$ [{_STRAIN_LABEL}] at the surface", out, "fig12_surface_vertical_strain.png",
                     written, note=_SIGN_NOTE)
    else:
        logger.info("plot: no ezz probe at the surface; Fig. 12 skipped")

    # Figs. 13-14: S13 fields
    for var, title, fname in (("snap_surface_sxz", r"S13 = $\sigma_{xz}$ [MPa] on the surface", "fig13_s13_surface.png"),
                              ("snap_base_top_sxz", r"S13 = $\sigma_{xz}$ [MPa] on the top of the base",
                               "fig14_s13_base_top.png")):
        if var in have:
            _field_plot(ds, var, 1e-6, r"$\sigma_{xz}$ [MPa]", title, out, fname, written)
        else:
            logger.info("plot: no %s; %s skipped", var, fname)

    # Figs. 15-16: vehicle mass centre
    t = np.asarray(ds["time"].values, float) if "time" in have else None
    for var, scale, ylabel, title, fname in (
        ("cg_z", 1e3, r"vertical displacement $z$ [mm] (up +)", "Vehicle mass-centre displacement [mm]",
         "fig15_cg_displacement.png"),
        ("cg_az", 1.0, r"vertical acceleration $\ddot z$ [m/s$^2$] (up +)", r"Vehicle mass-centre acceleration [m/s$^2$]",
         "fig16_cg_acceleration.png"),
    ):
        if var in have and t is not None and np.any(np.isfinite(ds[var].values)):
            fig = _new_figure()
            ax = fig.add_subplot()
            ax.plot(t, scale * np.asarray(ds[var].values, float), "k-")
            ax.set_xlabel(r"time $t$ [s]")
            ax.set_ylabel(ylabel)
            fig.suptitle(title)
            ax.grid(True, alpha=0.3)
            save_figure(fig, out, fname, written)
        else:
            logger.info("plot: no %s; %s skipped", var, fname)

    # contact forces
    if "contact_force" in have and t is not None:
        fig = _new_figure((8.0, 4.5))
        ax = fig.add_subplot()
        f = np.asarray(ds["contact_force"].values, float)
        names = [str(c) for c in ds["contact"].values] if "contact" in have else [str(i) for i in range(f.shape[1])]
        for i, n in enumerate(names):
            ax.plot(t, 1e-3 * f[:, i], label=n, **line_style(i, t.size))
        ax.set_xlabel(r"time $t$ [s]")
        ax.set_ylabel(r"contact force $F_z$ on the tyre [kN] (up +)")
        fig.suptitle("Tyre contact forces [kN]")
        ax.grid(True, alpha=0.3)
        _legend_outside(ax)
        save_figure(fig, out, "contact_forces.png", written)
    else:
        logger.info("plot: no contact_force; contact_forces.png skipped")

    # energy balance
    energies = [v for v in ds.data_vars if str(v).startswith("energy_") and ds[v].attrs.get("units", "J") == "J"]
    if energies and "energy_time" in have:
        _energy_figure(ds, energies, out, written)
    else:
        logger.info("plot: no energy_* series; energy_balance.png skipped")

    # other probe quantities
    for q, ps in sorted(by_q.items()):
        if q in ("uz", "ezz"):
            ps = [p for p in ps if not (q == "uz" and at_surface(p))]
            if q == "ezz" or not ps:
                continue
        sym = math_symbol(q)
        if q.startswith("e"):
            scale, ylabel, note, unit = 1e6, f"strain {sym} [{_STRAIN_LABEL}]", _SIGN_NOTE, _STRAIN_LABEL
        elif q.startswith("s"):
            scale, ylabel, note, unit = 1e-6, f"stress {sym} [MPa]", _SIGN_NOTE, "MPa"
        elif q.startswith("u"):
            scale, ylabel, note, unit = 1e3, f"displacement {sym} [mm]", "positive along the axis", "mm"
        else:
            scale, ylabel, note, unit = 1e3, f"velocity {sym} [mm/s]", "positive along the axis", "mm/s"
        _time_series(ds, ps, scale, ylabel, f"Probes: {sym} [{unit}]", out, f"probes_{q}.png", written, note=note)
    return written
