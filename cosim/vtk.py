"""VTK export of pavement fields for ParaView (needs ``meshio``: ``pip install vpcosim[vtk]``).

With ``[output] vtk = true`` a run writes, at every ``output.snapshot_times``
entry, one ``fields_<step>.vtu`` (unstructured grid of the whole mesh) and
keeps ``fields.pvd`` (a ParaView time collection listing every file with its
simulated time) up to date, so ParaView opens the run as one time series:
``File > Open > fields.pvd``.

Contents of each ``.vtu`` (SI units, z up, tension positive)
-------------------------------------------------------------
==================  ==========  ====================================================================
array               where       meaning
==================  ==========  ====================================================================
``displacement``    points      nodal displacement ``(u_x, u_y, u_z)`` [m] (downward deflection:
                                ``u_z < 0``; *Warp By Vector* shows the deformed shape)
``velocity``        points      nodal velocity [m/s]
``strain``          cells       tensor strain at the element centre [-], 6 components in ParaView's
                                symmetric-tensor order ``xx, yy, zz, xy, yz, xz`` (tensor shear:
                                ``e_xz = gamma_xz / 2``)
``stress``          cells       Cauchy stress at the element centre [Pa], same order; viscoelastic
                                layers include their Maxwell branch stresses
``layer``           cells       layer index (0 = top) of the element
==================  ==========  ====================================================================

The element-centre strain is the one-point (reduced-integration) strain of
the brick: at the centre the incompatible modes contribute nothing, so it
equals :class:`pavement.response.ProbeSet` evaluated at the centre (tested).
"""

from __future__ import annotations

import logging
import os
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

logger = logging.getLogger(__name__)

__all__ = ["write_vtk", "VtkSeries", "centre_strain", "centre_stress", "render_section", "PARAVIEW_ORDER"]

PARAVIEW_ORDER = ("xx", "yy", "zz", "xy", "yz", "xz")
"""Component order of the 6-component ``strain`` and ``stress`` cell arrays (ParaView's symmetric tensor)."""

_VOIGT = ("xx", "yy", "zz", "yz", "xz", "xy")  # order of pavement.response / layered_elastic


def _meshio():
    try:
        import meshio
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError("VTK output needs meshio: pip install 'vpcosim[vtk]'") from exc
    return meshio


def centre_strain(mesh, u: NDArray) -> NDArray[np.float64]:
    """Tensor strain at every element centre, Voigt ``xx, yy, zz, yz, xz, xy``.

    Parameters
    ----------
    mesh : pavement.mesh.LayeredMesh
    u : ndarray (3, nnz, nny, nnx)
        Nodal displacement (or any nodal vector field) [m].

    Returns
    -------
    ndarray (nz, ny, nx, 6)
        Strain [-], tension positive, tensor shear.
    """
    u = np.asarray(u, float)
    if u.shape != (3,) + mesh.node_shape:
        raise ValueError(f"u has shape {u.shape}, expected {(3,) + mesh.node_shape}")

    def avg(a, axes):  # mean over the two node planes of each listed axis (1: z, 2: y, 3: x)
        for ax in axes:
            a = 0.5 * (np.take(a, range(0, a.shape[ax] - 1), axis=ax) + np.take(a, range(1, a.shape[ax]), axis=ax))
        return a

    gx = avg(np.diff(u, axis=3), (1, 2)) / mesh.dx[None, None, None, :]
    gy = avg(np.diff(u, axis=2), (1, 3)) / mesh.dy[None, None, :, None]
    gz = avg(np.diff(u, axis=1), (2, 3)) / mesh.dz[None, :, None, None]
    e = np.empty(mesh.shape + (6,))
    e[..., 0] = gx[0]
    e[..., 1] = gy[1]
    e[..., 2] = gz[2]
    e[..., 3] = 0.5 * (gz[1] + gy[2])
    e[..., 4] = 0.5 * (gz[0] + gx[2])
    e[..., 5] = 0.5 * (gy[0] + gx[1])
    return e


def centre_stress(mesh, layers: Sequence, u: NDArray, branches: NDArray | None = None,
                  analysis: str = "dynamic") -> NDArray[np.float64]:
    """Cauchy stress at every element centre [Pa], Voigt ``xx, yy, zz, yz, xz, xy``, shape (nz, ny, nx, 6).

    Parameters
    ----------
    layers : sequence of pavement.materials.Layer
        Materials indexed by ``mesh.slab_layer``.
    branches : ndarray (m, 3, npr, nny, nnx), optional
        Maxwell branch histories of the viscoelastic slabs (``ExplicitSolver.viscoelastic.Q``);
        with them a viscoelastic layer's stress is ``D(E) (g_inf e(u) + sum_j g_j e(q_j))``.
        Without them (or with ``analysis="static"``) every layer is elastic with its modulus.
    analysis : {"dynamic", "static"}
        Modulus set (dynamic ``E`` or compressive ``E_static``).
    """
    from pavement.materials import material_arrays, prony_table
    from pavement.viscoelastic import viscoelastic_slabs

    e = centre_strain(mesh, u)
    mat = material_arrays(list(layers), analysis)
    L = mesh.slab_layer
    region = viscoelastic_slabs(mesh, list(layers)) if analysis == "dynamic" else None
    if region is not None and branches is not None:
        ka, kb = region
        _, g, g_inf = prony_table(list(layers))
        Q = np.asarray(branches, float)
        nny, nnx = mesh.node_shape[1:]
        sub = type(mesh)(x=mesh.x, y=mesh.y, z=mesh.z[ka:kb + 1], slab_layer=mesh.slab_layer[ka:kb],
                         layer_names=mesh.layer_names)
        if Q.shape[1:] != (3, kb - ka + 1, nny, nnx):
            raise ValueError(f"branches has shape {Q.shape}, expected (m, 3, {kb - ka + 1}, {nny}, {nnx})")
        ew = g_inf[L[ka:kb]][:, None, None, None] * e[ka:kb]
        for j in range(Q.shape[0]):
            ew += g[L[ka:kb], j][:, None, None, None] * centre_strain(sub, Q[j])
        e[ka:kb] = ew
    lam = mat.lam[L][:, None, None]
    mu = mat.mu[L][:, None, None]
    s = np.empty_like(e)
    tr = e[..., 0] + e[..., 1] + e[..., 2]
    for c in range(3):
        s[..., c] = lam * tr + 2.0 * mu * e[..., c]
    for c in range(3, 6):
        s[..., c] = 2.0 * mu * e[..., c]
    return s


def _paraview(a: NDArray) -> NDArray:
    return a.reshape(-1, 6)[:, [_VOIGT.index(c) for c in PARAVIEW_ORDER]]


def write_vtk(path: str | os.PathLike, mesh, u: NDArray, v: NDArray | None = None, *, layers: Sequence | None = None,
              branches: NDArray | None = None, analysis: str = "dynamic") -> None:
    """Write the mesh with nodal displacement, velocity and element-centre strain/stress as a ``.vtu`` file.

    Parameters
    ----------
    path : path
        Output file (``.vtu``).
    mesh : pavement.mesh.LayeredMesh
    u, v : ndarray (3, nnz, nny, nnx)
        Nodal displacement [m] and velocity [m/s].
    layers : sequence of Layer, optional
        Materials; without them no ``stress`` array is written.
    branches, analysis
        As for :func:`centre_stress`.
    """
    meshio = _meshio()
    nnz, nny, nnx = mesh.node_shape
    Z, Y, X = np.meshgrid(mesh.z, mesh.y, mesh.x, indexing="ij")
    points = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    nid = np.arange(points.shape[0]).reshape(nnz, nny, nnx)
    n0 = nid[:-1, :-1, :-1]
    # VTK hexahedron order: bottom face counter-clockwise, then top face
    cells = np.stack([n0, nid[:-1, :-1, 1:], nid[:-1, 1:, 1:], nid[:-1, 1:, :-1],
                      nid[1:, :-1, :-1], nid[1:, :-1, 1:], nid[1:, 1:, 1:], nid[1:, 1:, :-1]], axis=-1).reshape(-1, 8)
    layer = np.broadcast_to(mesh.slab_layer[:, None, None], n0.shape).ravel().astype(np.int32)
    point_data = {"displacement": np.asarray(u, float).reshape(3, -1).T}
    if v is not None:
        point_data["velocity"] = np.asarray(v, float).reshape(3, -1).T
    cell_data = {"layer": [layer], "strain": [_paraview(centre_strain(mesh, u))]}
    if layers is not None:
        cell_data["stress"] = [_paraview(centre_stress(mesh, layers, u, branches, analysis))]
    meshio.write(os.fspath(path), meshio.Mesh(points, [("hexahedron", cells)], point_data=point_data,
                                              cell_data=cell_data))
    logger.info("wrote %s (%d cells)", path, cells.shape[0])


class VtkSeries:
    """``fields_<step>.vtu`` files plus the ParaView collection ``fields.pvd`` listing them with their times.

    An existing ``fields.pvd`` in ``out_dir`` is read first, so a resumed run extends it (a file
    written again for the same step replaces its entry).

    Parameters
    ----------
    out_dir : path
        Folder of the files.
    mesh, layers
        As for :func:`write_vtk`.
    name : str
        Stem of the files (``fields``).
    """

    def __init__(self, out_dir: str | os.PathLike, mesh, layers: Sequence | None = None, name: str = "fields") -> None:
        self.out_dir = Path(out_dir)
        self.mesh = mesh
        self.layers = layers
        self.name = name
        self.entries: dict[str, float] = {}
        pvd = self.pvd_path
        if pvd.exists():
            for ds in ET.parse(pvd).getroot().iter("DataSet"):
                self.entries[ds.get("file")] = float(ds.get("timestep"))

    @property
    def pvd_path(self) -> Path:
        return self.out_dir / f"{self.name}.pvd"

    def write(self, step: int, t: float, u: NDArray, v: NDArray | None = None, branches: NDArray | None = None) -> Path:
        """Write the fields of step ``step`` at time ``t`` [s] and update the collection; returns the ``.vtu`` path."""
        path = self.out_dir / f"{self.name}_{int(step):09d}.vtu"
        write_vtk(path, self.mesh, u, v, layers=self.layers, branches=branches)
        self.entries[path.name] = float(t)
        self._write_pvd()
        return path

    def _write_pvd(self) -> None:
        root = ET.Element("VTKFile", type="Collection", version="0.1", byte_order="LittleEndian")
        coll = ET.SubElement(root, "Collection")
        for f, t in sorted(self.entries.items(), key=lambda kv: kv[1]):
            ET.SubElement(coll, "DataSet", timestep=repr(t), group="", part="0", file=f)
        tmp = self.pvd_path.with_suffix(".pvd.tmp")
        ET.ElementTree(root).write(tmp, xml_declaration=True, encoding="utf-8")
        os.replace(tmp, self.pvd_path)


def render_section(vtu: str | os.PathLike, out_png: str | os.PathLike, *, y: float, array: str = "strain",
                   component: str = "zz", depth: float = 1.0, scale: float = 1e6, unit: str = r"$\mu\varepsilon$") -> Path:
    """Picture of a cell field of a ``.vtu`` file on the vertical section nearest ``y``, read back with meshio.

    Parameters
    ----------
    vtu : path
        A file written by :func:`write_vtk`.
    out_png : path
        The PNG to write.
    y : float
        Lateral position of the x-z section [m] (the cells whose y-range contains it).
    array, component : str
        Cell array (``strain``, ``stress``) and component in :data:`PARAVIEW_ORDER`.
    depth : float
        Depth shown below the surface [m].
    scale, unit : float, str
        Display factor and unit label (default microstrain).

    Returns
    -------
    Path
        ``out_png``.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    m = _meshio().read(os.fspath(vtu))
    pts = m.points
    cells = m.cells_dict["hexahedron"]
    vals = m.cell_data_dict[array]["hexahedron"][:, PARAVIEW_ORDER.index(component)] * scale
    lo, hi = pts[cells].min(axis=1), pts[cells].max(axis=1)
    sel = (lo[:, 1] <= y) & (hi[:, 1] > y) & (hi[:, 2] > -depth - 1e-9)
    xs = np.unique(np.concatenate([lo[sel, 0], hi[sel, 0]]))
    zs = np.unique(np.concatenate([lo[sel, 2], hi[sel, 2]]))
    grid = np.full((zs.size - 1, xs.size - 1), np.nan)
    grid[np.searchsorted(zs, lo[sel, 2]), np.searchsorted(xs, lo[sel, 0])] = vals[sel]
    fig = Figure(figsize=(8.5, 3.6), dpi=120, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    vmax = float(np.nanmax(np.abs(grid))) or 1.0
    pc = ax.pcolormesh(xs, zs, grid, cmap="RdBu_r", vmin=-vmax, vmax=vmax, shading="flat")
    sym = {"strain": r"\varepsilon", "stress": r"\sigma"}.get(array, array)
    label = f"${sym}_{{{component}}}$ [{unit}]"
    fig.colorbar(pc, ax=ax, label=label, fraction=0.05, pad=0.02)
    ax.set_xlabel(r"$x$ [m] (direction of travel)")
    ax.set_ylabel(r"$z$ [m] (up)")
    ax.set_title(f"{Path(vtu).name}: {array} {label} on the section $y$ = {y:g} m (tension +)", fontsize="medium")
    fig.savefig(out_png)
    return Path(out_png)
