"""Per-case metrics of a study, computed from one run's ``results.nc``.

Every metric is a plain float (NaN where it does not apply) so that a study's
summary can hold one value per case. Names, units and meaning:

==============================  ======  ===============================================================
metric                          units   meaning
==============================  ======  ===============================================================
``deflection_<probe>``          m       ``uz`` probes: peak surface deflection ``max(-u_z)`` (positive down)
``overlap_<probe>``             1       ``uz`` probes: deflection minimum between the front- and the
                                        rear-axle peak over the rear peak (NaN unless both axles cross
                                        the probe's ``x`` within the run)
``peak_<probe>``                by qty  other probes, the value a pavement engineer reads (strains and
                                        stresses positive in tension): horizontal strains ``exx``,
                                        ``eyy`` (asphalt bottom: fatigue) their largest *tension*;
                                        ``ezz`` (base / subgrade top: rutting) its largest
                                        *compression* (most negative value); any other quantity the
                                        signed value of largest magnitude
``cg_z_range``                  m       mass-centre vertical displacement range ``max - min``
``cg_az_rms``                   m/s^2   RMS of the mass-centre vertical acceleration
``cg_az_wk_rms``                m/s^2   ISO 2631-1 W_k-weighted RMS of it (:mod:`cosim.iso2631`)
``cg_az_wk_crest``              1       crest factor of the weighted acceleration (peak / RMS)
``dlc_<contact>``               1       dynamic load coefficient of a tyre: std / mean of its force
``energy_balance_error``        1       largest ``|energy_balance_error_rel|`` over the run
==============================  ======  ===============================================================

The body acceleration is the vehicle's mass centre, not a seat: the weighted
value compares cases; it is not a seat comfort rating.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike

from cosim.iso2631 import crest_factor, wk_filter

__all__ = ["case_metrics", "pass_overlap", "axle_crossing_times", "dynamic_load_coefficient", "metric_units",
           "QUANTITY_UNITS", "probe_quantities", "peak_value",
           "METRICS_VERSION"]

#: bump when a metric's definition changes: finished cases recorded with another version get their
#: metrics recomputed from their (checksum-verified) results file, without running again
METRICS_VERSION = 2

QUANTITY_UNITS = {"u": "m", "v": "m s-1", "e": "1", "s": "Pa"}
_FIXED_UNITS = {"cg_z_range": "m", "cg_az_rms": "m s-2", "cg_az_wk_rms": "m s-2", "cg_az_wk_crest": "1",
                "energy_balance_error": "1", "wall_time": "s"}


def metric_units(name: str, quantity: str | None = None) -> str:
    """Units of a metric by name (``quantity``: the probe quantity of ``peak_*`` metrics)."""
    if name in _FIXED_UNITS:
        return _FIXED_UNITS[name]
    if name.startswith("deflection_"):
        return "m"
    if name.startswith(("overlap_", "dlc_")):
        return "1"
    if name.startswith("peak_") and quantity:
        return QUANTITY_UNITS.get(quantity[0], "")
    return ""


def dynamic_load_coefficient(force: ArrayLike) -> float:
    """Standard deviation over mean of a tyre force history (n,) [-]; NaN for a zero mean."""
    f = np.asarray(force, float)
    m = float(np.mean(f)) if f.size else 0.0
    return float(np.std(f) / m) if m != 0 else math.nan


def axle_crossing_times(t: ArrayLike, contact_x: ArrayLike, x_probe: float) -> list[float]:
    """Times at which each axle passes ``x_probe``, front axle first.

    Parameters
    ----------
    t : array (n,)
        Sample times [s].
    contact_x : array (n, n_contacts)
        Longitudinal tyre positions [m]; tyres with the same initial ``x`` (to 1 mm) form one axle.
    x_probe : float
        Probe position [m].

    Returns
    -------
    list of float
        One time per axle (front = largest ``x`` first) [s]; NaN where that axle does not reach
        ``x_probe`` within the samples (or does not move forward).
    """
    t = np.asarray(t, float)
    cx = np.asarray(contact_x, float)
    if cx.ndim != 2 or cx.shape[0] < 2:
        return []
    x0 = cx[0]
    groups: list[list[int]] = []
    for j in np.argsort(-x0, kind="stable"):
        if groups and abs(x0[groups[-1][0]] - x0[j]) < 1e-3:
            groups[-1].append(int(j))
        else:
            groups.append([int(j)])
    out = []
    for g in groups:
        x = cx[:, g[0]]
        if not (np.all(np.diff(x) > 0) and x[0] <= x_probe <= x[-1]):
            out.append(math.nan)
        else:
            out.append(float(np.interp(x_probe, x, t)))
    return out


def pass_overlap(t: ArrayLike, d: ArrayLike, t_front: float, t_rear: float) -> float:
    """Overlap of two axle passes in a response history.

    The front peak is the largest ``d`` before the midpoint ``(t_front + t_rear)/2``, the rear peak
    the largest after it; the overlap is the smallest ``d`` between the two peak times over the rear
    peak (1: no recovery between the axles; 0: full recovery).

    Parameters
    ----------
    t, d : array (n,)
        Sample times [s] and the response, positive in the loaded sense (deflection ``-u_z``).
    t_front, t_rear : float
        Times at which the front and the rear axle pass the probe [s].
    """
    t = np.asarray(t, float)
    d = np.asarray(d, float)
    if not (math.isfinite(t_front) and math.isfinite(t_rear) and t_rear > t_front):
        return math.nan
    mid = 0.5 * (t_front + t_rear)
    before, after = np.flatnonzero(t <= mid), np.flatnonzero(t >= mid)
    if before.size == 0 or after.size == 0:
        return math.nan
    i_f = before[np.argmax(d[before])]
    i_r = after[np.argmax(d[after])]
    peak = d[i_r]
    if not peak > 0:
        return math.nan
    return float(np.min(d[i_f:i_r + 1]) / peak)


def peak_value(v: ArrayLike, quantity: str) -> float:
    """The peak of a probe history (n,) as the metrics table defines it for ``quantity``; NaN if empty."""
    v = np.asarray(v, float)
    if v.size == 0:
        return math.nan
    if quantity in ("exx", "eyy"):
        return float(np.max(v))
    if quantity == "ezz":
        return float(np.min(v))
    return float(v[np.argmax(np.abs(v))])


def case_metrics(ds) -> dict[str, float]:
    """The metrics of one run (module docstring) from its results dataset.

    Parameters
    ----------
    ds : xarray.Dataset
        A ``results.nc`` (:func:`cosim.results.read_results`).

    Returns
    -------
    dict
        Metric name -> value (floats; NaN where not applicable). ``peak_*`` metrics carry the probe
        quantity in ``ds[probe].attrs["quantity"]``.
    """
    t = np.asarray(ds["time"].values, float)
    out: dict[str, float] = {}
    cx = np.asarray(ds["contact_x"].values, float) if "contact_x" in ds else None
    for name in ds.data_vars:
        if not str(name).startswith("probe_"):
            continue
        probe = str(name)[len("probe_"):]
        v = np.asarray(ds[name].values, float)
        q = str(ds[name].attrs.get("quantity", ""))
        if q == "uz":
            d = -v
            out[f"deflection_{probe}"] = float(np.max(d)) if d.size else math.nan
            times = axle_crossing_times(t, cx, float(ds[name].attrs.get("x", math.nan))) if cx is not None else []
            out[f"overlap_{probe}"] = pass_overlap(t, d, times[0], times[-1]) if len(times) >= 2 else math.nan
        else:
            out[f"peak_{probe}"] = peak_value(v, q)
    if "cg_z" in ds:
        z = np.asarray(ds["cg_z"].values, float)
        out["cg_z_range"] = float(np.ptp(z)) if z.size else math.nan
    if "cg_az" in ds:
        a = np.asarray(ds["cg_az"].values, float)
        out["cg_az_rms"] = float(np.sqrt(np.mean(a * a))) if a.size else math.nan
        fs = 1.0 / float(np.median(np.diff(t))) if t.size > 2 else math.nan
        if math.isfinite(fs) and fs > 200.0:
            aw = wk_filter(a, fs)
            out["cg_az_wk_rms"] = float(np.sqrt(np.mean(aw * aw)))
            out["cg_az_wk_crest"] = crest_factor(aw)
        else:  # sampled too coarsely for the 100 Hz band limit
            out["cg_az_wk_rms"] = out["cg_az_wk_crest"] = math.nan
    if "contact_force" in ds:
        f = np.asarray(ds["contact_force"].values, float)
        for j, c in enumerate(ds["contact"].values):
            out[f"dlc_{c}"] = dynamic_load_coefficient(f[:, j])
    if "energy_balance_error_rel" in ds:
        e = np.asarray(ds["energy_balance_error_rel"].values, float)
        e = e[np.isfinite(e)]
        out["energy_balance_error"] = float(np.max(np.abs(e))) if e.size else math.nan
    return out


def probe_quantities(ds) -> Mapping[str, str]:
    """Probe name -> quantity of a results dataset."""
    return {str(n)[6:]: str(ds[n].attrs.get("quantity", "")) for n in ds.data_vars if str(n).startswith("probe_")}

