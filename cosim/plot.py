"""Paper-style figures from a results file (matplotlib, Agg; no pyplot state).

>>> from cosim.plot import plot_results                    # doctest: +SKIP
>>> for p in plot_results("run/results.nc", "run/figures"): # doctest: +SKIP
...     print(p.name)

Each figure is drawn only when its data are in the file; a missing variable
is skipped with a log line. Conventions on the plots: *deflection* is the
downward displacement ``-u_z`` in mm (positive down); strains are in
microstrain with the project's sign (tension positive, **compression
negative**); stresses in MPa, tension positive; ``S13`` is ``s_xz``.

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

__all__ = ["plot_results"]

_STRAIN_LABEL = "microstrain"
_SIGN_NOTE = "tension +, compression -"


def _new_figure(size: tuple[float, float] = (7.0, 4.0)):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=120, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Any, out_dir: Path, name: str, written: list[Path]) -> None:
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
                 fname: str, written: list[Path], note: str = "") -> None:
    fig = _new_figure()
    ax = fig.add_subplot()
    if note:
        ax.text(0.99, 0.02, note, transform=ax.transAxes, ha="right", va="bottom", fontsize="small", color="0.3")
    t = np.asarray(ds["time"].values, float)
    for p in probes:
        ax.plot(t, scale * np.asarray(ds[p["var"]].values, float), label=_probe_label(p))
    ax.set_xlabel("time t [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    _save(fig, out_dir, fname, written)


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
    fig = _new_figure((8.0, 5.5) if basin else (8.0, 3.6))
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
    fig.colorbar(mesh, ax=ax, label=clabel, shrink=0.9)
    ax.set_xlabel("x [m] (direction of travel)")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="box")
    ax.set_title(f"{title}, t = {t:.3f} s")
    if basin:
        j, i = np.unravel_index(int(np.nanargmax(f)), f.shape)
        ax2.plot(x, f[j, :], "k-")
        ax2.set_xlabel("x [m]")
        ax2.set_ylabel(clabel)
        ax2.set_title(f"deflection basin along x at y = {y[j]:.3f} m (max {f[j, i]:.3f} at x = {x[i]:.2f} m)")
        ax2.invert_yaxis()
        ax2.grid(True, alpha=0.3)
    _save(fig, out_dir, fname, written)


def plot_results(results_path: str | os.PathLike, out_dir: str | os.PathLike) -> list[Path]:
    """Draw the paper-style figures available in a results file.

    Parameters
    ----------
    results_path : path
        A file written by :class:`cosim.results.ResultsWriter`.
    out_dir : path
        Folder for the PNG files (created if needed).

    Returns
    -------
    list of Path
        The files written, in drawing order.
    """
    from cosim.results import read_results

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
        _field_plot(ds, "snap_surface_uz", -1e3, "deflection -u_z [mm] (positive down)",
                    "Surface deflection", out, "fig08_deflection_nephogram.png", written, basin=True,
                    cmap="viridis_r", symmetric=False)
    else:
        logger.info("plot: no snap_surface_uz; Fig. 8 (deflection nephogram) skipped")

    # Fig. 10: vertical strain at the top of the base (ezz below the surface)
    deep_ezz = [p for p in by_q.get("ezz", []) if not at_surface(p)]
    if deep_ezz:
        _time_series(ds, deep_ezz, 1e6, f"vertical strain e_zz [{_STRAIN_LABEL}]",
                     "Vertical strain below the surface (base top)", out, "fig10_base_top_vertical_strain.png",
                     written, note=_SIGN_NOTE)
    else:
        logger.info("plot: no ezz probe below the surface; Fig. 10 skipped")

    # Fig. 11: surface deflection history
    surf_uz = [p for p in by_q.get("uz", []) if at_surface(p)]
    if surf_uz:
        _time_series(ds, surf_uz, -1e3, "deflection -u_z [mm] (positive down)", "Surface deflection",
                     out, "fig11_surface_deflection.png", written)
    else:
        logger.info("plot: no uz probe at the surface; Fig. 11 skipped")

    # Fig. 12: surface vertical strain history
    surf_ezz = [p for p in by_q.get("ezz", []) if at_surface(p)]
    if surf_ezz:
        _time_series(ds, surf_ezz, 1e6, f"vertical strain e_zz [{_STRAIN_LABEL}]",
                     "Vertical strain at the surface", out, "fig12_surface_vertical_strain.png", written,
                     note=_SIGN_NOTE)
    else:
        logger.info("plot: no ezz probe at the surface; Fig. 12 skipped")

    # Figs. 13-14: S13 fields
    for var, title, fname in (("snap_surface_sxz", "S13 = s_xz on the surface", "fig13_s13_surface.png"),
                              ("snap_base_top_sxz", "S13 = s_xz on the top of the base", "fig14_s13_base_top.png")):
        if var in have:
            _field_plot(ds, var, 1e-6, "s_xz [MPa]", title, out, fname, written)
        else:
            logger.info("plot: no %s; %s skipped", var, fname)

    # Figs. 15-16: vehicle mass centre
    t = np.asarray(ds["time"].values, float) if "time" in have else None
    for var, scale, ylabel, title, fname in (
        ("cg_z", 1e3, "vertical displacement z [mm] (up +)", "Vehicle mass-centre displacement",
         "fig15_cg_displacement.png"),
        ("cg_az", 1.0, "vertical acceleration [m/s^2] (up +)", "Vehicle mass-centre acceleration",
         "fig16_cg_acceleration.png"),
    ):
        if var in have and t is not None and np.any(np.isfinite(ds[var].values)):
            fig = _new_figure()
            ax = fig.add_subplot()
            ax.plot(t, scale * np.asarray(ds[var].values, float), "k-")
            ax.set_xlabel("time t [s]")
            ax.set_ylabel(ylabel)
            ax.set_title(title)
            ax.grid(True, alpha=0.3)
            _save(fig, out, fname, written)
        else:
            logger.info("plot: no %s; %s skipped", var, fname)

    # contact forces
    if "contact_force" in have and t is not None:
        fig = _new_figure((7.0, 4.5))
        ax = fig.add_subplot()
        f = np.asarray(ds["contact_force"].values, float)
        names = [str(c) for c in ds["contact"].values] if "contact" in have else [str(i) for i in range(f.shape[1])]
        for i, n in enumerate(names):
            ax.plot(t, 1e-3 * f[:, i], label=n)
        ax.set_xlabel("time t [s]")
        ax.set_ylabel("contact force on the tyre [kN] (up +)")
        ax.set_title("Tyre contact forces")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="x-small", ncol=2)
        _save(fig, out, "contact_forces.png", written)
    else:
        logger.info("plot: no contact_force; contact_forces.png skipped")

    # energy balance
    energies = [v for v in ds.data_vars if str(v).startswith("energy_") and ds[v].attrs.get("units", "J") == "J"]
    if energies and "energy_time" in have:
        fig = _new_figure()
        ax = fig.add_subplot()
        te = np.asarray(ds["energy_time"].values, float)
        for v in energies:
            a = np.asarray(ds[v].values, float)
            if np.any(np.isfinite(a)):
                ax.plot(te, a, "--" if v == "energy_balance_error" else "-", label=str(v)[7:])
        ax.set_xlabel("time t [s]")
        ax.set_ylabel("energy [J]")
        ax.set_title("Pavement energy balance")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
        _save(fig, out, "energy_balance.png", written)
    else:
        logger.info("plot: no energy_* series; energy_balance.png skipped")

    # other probe quantities
    for q, ps in sorted(by_q.items()):
        if q in ("uz", "ezz"):
            ps = [p for p in ps if not (q == "uz" and at_surface(p))]
            if q == "ezz" or not ps:
                continue
        if q.startswith("e"):
            scale, ylabel, note = 1e6, f"strain {q} [{_STRAIN_LABEL}]", _SIGN_NOTE
        elif q.startswith("s"):
            scale, ylabel, note = 1e-6, f"stress {q} [MPa]", _SIGN_NOTE
        elif q.startswith("u"):
            scale, ylabel, note = 1e3, f"displacement {q} [mm]", "positive along the axis"
        else:
            scale, ylabel, note = 1e3, f"velocity {q} [mm/s]", "positive along the axis"
        _time_series(ds, ps, scale, ylabel, f"Probes: {q}", out, f"probes_{q}.png", written, note=note)
    return written
