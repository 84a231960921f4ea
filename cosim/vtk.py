"""Optional VTK export of pavement fields for ParaView (needs ``meshio``: ``pip install vpcosim[vtk]``)."""

from __future__ import annotations

import logging
import os

import numpy as np

logger = logging.getLogger(__name__)

__all__ = ["write_vtk"]


def write_vtk(path: str | os.PathLike, mesh, u: np.ndarray, v: np.ndarray | None = None) -> None:
    """Write the mesh with nodal displacement (and velocity) as an unstructured VTK file.

    Parameters
    ----------
    path : path
        Output file (``.vtu``).
    mesh : pavement.mesh.LayeredMesh
    u, v : ndarray (3, nnz, nny, nnx)
        Nodal displacement [m] and velocity [m/s].
    """
    try:
        import meshio
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError("VTK output needs meshio: pip install 'vpcosim[vtk]'") from exc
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
    meshio.write(os.fspath(path), meshio.Mesh(points, [("hexahedron", cells)], point_data=point_data,
                                              cell_data={"layer": [layer]}))
    logger.info("wrote %s (%d cells)", path, cells.shape[0])
