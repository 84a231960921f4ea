"""Mapped infinite elements: the layered half-space beyond the modelled box.

The box of :mod:`pavement.mesh` is truncated at its bottom and its four sides. Fixed supports there
(the paper's Table 2) make the pavement 24-50 % too stiff against layered elastic theory; the paper's
own model had infinite elements below its foundation. This module gives every boundary face of the
box one such element.

Element
-------
A boundary face ``F`` (bottom, or one of the four sides) spans the semi-infinite frustum swept by the
rays from a *pole* ``P`` (a point of the surface plane ``z = 0`` inside the box, by default the centre
of the surface) through ``F``::

    x(A, B, t) = P + (X_F(A, B) - P) t,     t in [1, inf)
    u(A, B, t) = sum_q N_q(A, B) u_q / t

``N_q`` are the bilinear shape functions of the face and ``u_q`` its four nodes' displacements (no
extra unknowns; the displacement vanishes at infinity). This is the mapped infinite element with the
``1/r`` decay of the far field of a surface load on an elastic half-space (Boussinesq; Zienkiewicz,
Emson & Bettess 1983; ABAQUS CIN3D8). The faces of one pole fit together without gaps or overlaps
(every ray from ``P`` leaves the box through exactly one face), neighbouring elements share their
edge rays, so the far field is conforming; side faces keep the free surface ``z = 0`` (their top edge
stays in it). Each element has the material of the brick it is attached to.

Stiffness
---------
For an axis-aligned face with in-plane axes ``a, b``, normal axis ``n`` and normal offset
``d = X_n - P_n`` the displacement gradient is ``t^-2 G u`` with, per face node ``q``, the vector ::

    g_q = ( dN_q/dA,  dN_q/dB,  -(N_q + (A - P_a) dN_q/dA + (B - P_b) dN_q/dB) / d )   on (a, b, n)

and the volume element is ``t^2 |d| dA dB dt``. The ray integral is ``int_1^inf t^-2 dt = 1``, so ::

    K_F = |d| int_F  G^T D G  dA dB

exactly; the integrand is a polynomial of degree <= 2 in each face coordinate, so 2 x 2 Gauss points
integrate it exactly (:func:`face_stiffness` is the NumPy reference, :func:`add_forces` the
matrix-free kernel used by the explicit solver). ``K_F`` is symmetric positive definite on the face's
12 dofs: the far field alone supports the box (no constraint is needed).

Usage
-----
>>> from pavement.mesh import preset_mesh
>>> from pavement.materials import table1_layers
>>> mesh = preset_mesh("tiny")
>>> ff = far_field(mesh, table1_layers(), "static")
>>> ff.n_faces == 16 * 5 + 2 * 16 * 7 + 2 * 5 * 7
True
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numba import njit
from numpy.typing import NDArray

from pavement.materials import Layer, MaterialArrays, material_arrays
from pavement.mesh import LayeredMesh, tributary

logger = logging.getLogger(__name__)

__all__ = [
    "FACE_SETS",
    "FarField",
    "far_field",
    "face_stiffness",
    "stiffness_matrix",
    "add_to_bsr",
    "add_block_diagonal",
    "add_forces",
    "default_pole",
    "CoarseFarField",
    "combine_cells",
    "coarse_forces",
    "pole_range",
    "clamp_pole",
    "load_centroid",
    "centroid_x",
    "coarse_lines",
    "contrast_interfaces",
    "condense",
    "boundary_masses",
    "interface_step_cost",
    "pre_step",
    "post_step",
]

#: the five truncation faces of the box: bottom, y = y_min, y = y_max, x = x_min, x = x_max
FACE_SETS = ("bottom", "y0", "y1", "x0", "x1")

_G = 1.0 / math.sqrt(3.0)
_SXI = np.array([-1.0, 1.0, -1.0, 1.0])
_SETA = np.array([-1.0, -1.0, 1.0, 1.0])


@dataclass(frozen=True)
class FarField:
    """Infinite elements of one mesh, pole and material set (flat arrays, one row per face).

    Attributes
    ----------
    nodes : ndarray of int64 (nf, 4)
        Flat node indices ``(k * nny + j) * nnx + i`` of each face's corners in the order
        ``(A0 B0, A1 B0, A0 B1, A1 B1)``.
    axes : ndarray of int64 (nf, 3)
        Global axes ``(a, b, n)`` (0 = x, 1 = y, 2 = z): in-plane ``a``, ``b`` and the face normal.
    geom : ndarray (nf, 5)
        ``hA, hB`` (face sizes [m]), ``A_c - P_a, B_c - P_b`` (face centre relative to the pole [m])
        and ``d = X_n - P_n`` (signed normal offset of the face from the pole [m]).
    lame : ndarray (nf, 2)
        ``lambda, mu`` of the element [Pa].
    pole : tuple of float
        ``(x, y, z)`` of the pole [m] (``z = 0``).
    sets : tuple of str
        Faces that carry elements (a subset of :data:`FACE_SETS`).
    node_shape : tuple of int
        ``(nnz, nny, nnx)`` of the mesh.
    """

    nodes: NDArray[np.int64]
    axes: NDArray[np.int64]
    geom: NDArray[np.float64]
    lame: NDArray[np.float64]
    pole: tuple[float, float, float]
    sets: tuple[str, ...]
    node_shape: tuple[int, int, int]

    @property
    def n_faces(self) -> int:
        return int(self.nodes.shape[0])

    def boundary_nodes(self) -> NDArray[np.int64]:
        """Sorted flat indices of the nodes the far field acts on."""
        return np.unique(self.nodes)

    def describe(self) -> str:
        return (f"{self.n_faces} infinite elements on {', '.join(self.sets)}; pole at "
                f"({self.pole[0]:.3f}, {self.pole[1]:.3f}, 0) m")


def default_pole(mesh: LayeredMesh) -> tuple[float, float]:
    """Centre of the surface ``(x, y)`` [m]: the default pole."""
    return (0.5 * float(mesh.x[0] + mesh.x[-1]), 0.5 * float(mesh.y[0] + mesh.y[-1]))


def far_field(
    mesh: LayeredMesh,
    layers: Sequence[Layer] | MaterialArrays,
    analysis: str = "static",
    *,
    pole: tuple[float, float] | None = None,
    sets: Sequence[str] = FACE_SETS,
    _unchecked: bool = False,
) -> FarField:
    """Build the infinite elements of ``mesh``.

    Parameters
    ----------
    mesh : LayeredMesh
    layers : sequence of Layer or MaterialArrays
        Materials indexed by ``mesh.slab_layer``.
    analysis : {"static", "dynamic"}
        Which modulus (``E_static`` or ``E``); ignored for MaterialArrays.
    pole : (float, float), optional
        ``(x, y)`` of the pole on the surface [m], strictly inside the box's plan; default: the centre
        of the surface. Put it at the centroid of the load for a parked load (per-face poles along the road
        were measured 15-47 % too stiff, docs/farfield.md).
    sets : sequence of str
        Faces that get elements (default all five of :data:`FACE_SETS`).

    Returns
    -------
    FarField
    """
    mat = layers if isinstance(layers, MaterialArrays) else material_arrays(layers, analysis)
    unknown = [s for s in sets if s not in FACE_SETS]
    if unknown or not sets:
        raise ValueError(f"far-field face sets {list(sets)!r} must be a non-empty subset of {FACE_SETS}")
    if isinstance(pole, str):
        raise ValueError(f"pole={pole!r} must be (x, y) [m] or None")
    if pole is None:
        px, py = default_pole(mesh)
    else:
        px, py = float(pole[0]), float(pole[1])
    (x0, x1), (y0, y1), _ = mesh.bounds
    # every ray from the pole must leave the box outward through a face that carries an element
    inside = {"x0": px > x0, "x1": px < x1, "y0": py > y0, "y1": py < y1, "bottom": True}
    bad = [name for name in sets if not inside[name]]
    if not _unchecked and (bad or not (x0 <= px <= x1 and y0 <= py <= y1)):
        raise ValueError(f"far-field pole ({px!r}, {py!r}) must lie inside the surface [{x0}, {x1}] x [{y0}, {y1}] m, "
                         f"strictly inside for the faces with elements (offending: {bad})")
    x, y, z = mesh.x, mesh.y, mesh.z
    nnz, nny, nnx = mesh.node_shape
    sl = mesh.slab_layer
    lam_s, mu_s = mat.lam[sl], mat.mu[sl]
    nodes, axes, geom, lame = [], [], [], []

    def add(idx00, step_a, step_b, a_coord, b_coord, a, b, n, alpha_pa, alpha_pb, d, lam, mu):
        # idx00: (nb_, na_) flat index of the A0 B0 corner of each face
        q = np.stack([idx00, idx00 + step_a, idx00 + step_b, idx00 + step_a + step_b], axis=-1).reshape(-1, 4)
        ha, hb = np.diff(a_coord), np.diff(b_coord)
        ac, bc = 0.5 * (a_coord[1:] + a_coord[:-1]), 0.5 * (b_coord[1:] + b_coord[:-1])
        HA, HB = np.meshgrid(ha, hb)
        AC, BC = np.meshgrid(ac - alpha_pa, bc - alpha_pb)
        nf = q.shape[0]
        nodes.append(q)
        axes.append(np.tile(np.array([a, b, n], dtype=np.int64), (nf, 1)))
        geom.append(np.column_stack([HA.ravel(), HB.ravel(), AC.ravel(), BC.ravel(), np.full(nf, d)]))
        lame.append(np.column_stack([np.broadcast_to(lam, HA.shape).ravel(), np.broadcast_to(mu, HA.shape).ravel()]))

    if "bottom" in sets:
        jj, ii = np.meshgrid(np.arange(nny - 1), np.arange(nnx - 1), indexing="ij")
        add(jj * nnx + ii, 1, nnx, x, y, 0, 1, 2, px, py, float(z[0]), lam_s[0], mu_s[0])
    for name, j in (("y0", 0), ("y1", nny - 1)):
        if name in sets:
            kk, ii = np.meshgrid(np.arange(nnz - 1), np.arange(nnx - 1), indexing="ij")
            add((kk * nny + j) * nnx + ii, 1, nny * nnx, x, z, 0, 2, 1, px, 0.0, float(y[j]) - py,
                lam_s[:, None], mu_s[:, None])
    for name, i in (("x0", 0), ("x1", nnx - 1)):
        if name in sets:
            kk, jj = np.meshgrid(np.arange(nnz - 1), np.arange(nny - 1), indexing="ij")
            add((kk * nny + jj) * nnx + i, nnx, nny * nnx, y, z, 1, 2, 0, py, 0.0, float(x[i]) - px,
                lam_s[:, None], mu_s[:, None])
    return FarField(
        nodes=np.ascontiguousarray(np.concatenate(nodes), dtype=np.int64),
        axes=np.ascontiguousarray(np.concatenate(axes)),
        geom=np.ascontiguousarray(np.concatenate(geom)),
        lame=np.ascontiguousarray(np.concatenate(lame)),
        pole=(px, py, 0.0),
        sets=tuple(s for s in FACE_SETS if s in sets),
        node_shape=mesh.node_shape,
    )


def _gradients(ff: FarField) -> tuple[NDArray, NDArray]:
    """``g`` (nf, 4 gauss points, 4 nodes, 3 global axes) and the weights ``w`` (nf,)."""
    hA, hB, aA, aB, d = ff.geom.T
    nf = ff.n_faces
    g = np.zeros((nf, 4, 4, 3))
    gp = [(-_G, -_G), (_G, -_G), (-_G, _G), (_G, _G)]
    rows = np.arange(nf)
    for p, (xi, eta) in enumerate(gp):
        N = 0.25 * (1 + _SXI * xi) * (1 + _SETA * eta)  # (4,)
        NA = (0.5 * _SXI * (1 + _SETA * eta))[None, :] / hA[:, None]  # (nf, 4)
        NB = (0.5 * _SETA * (1 + _SXI * xi))[None, :] / hB[:, None]
        alA = (aA + 0.5 * xi * hA)[:, None]
        alB = (aB + 0.5 * eta * hB)[:, None]
        Gn = -(N[None, :] + alA * NA + alB * NB) / d[:, None]
        for col, val in ((0, NA), (1, NB), (2, Gn)):
            g[rows, p, :, ff.axes[:, col]] = val
    w = np.abs(d) * hA * hB / 4.0
    return g, w


def face_stiffness(ff: FarField) -> NDArray[np.float64]:
    """Element matrices ``(nf, 12, 12)`` [N/m], dof ``3 q + c`` (face node ``q``, component ``c``).

    NumPy reference of the element (2 x 2 Gauss points, exact for this element).
    """
    g, w = _gradients(ff)
    lam, mu = ff.lame[:, 0], ff.lame[:, 1]
    # K[qi, rj] = sum_p w (lam g_qi g_rj + mu g_qj g_ri + mu delta_ij g_q . g_r)
    t1 = np.einsum("fpqi,fprj->fqirj", g, g)
    t2 = np.einsum("fpqj,fpri->fqirj", g, g)
    dot = np.einsum("fpqk,fprk->fqr", g, g)
    K = lam[:, None, None, None, None] * t1 + mu[:, None, None, None, None] * t2
    K += mu[:, None, None, None, None] * dot[:, :, None, :, None] * np.eye(3)[None, None, :, None, :]
    K *= w[:, None, None, None, None]
    return K.reshape(-1, 12, 12)


def stiffness_matrix(ff: FarField) -> sp.csr_matrix:
    """Assembled far-field stiffness [N/m], component-major dofs ``c * n_nodes + node`` (CSR)."""
    n_nodes = int(np.prod(ff.node_shape))
    Ke = face_stiffness(ff)
    dof = (np.arange(3)[None, None, :] * n_nodes + ff.nodes[:, :, None]).reshape(-1, 12)
    rows = np.repeat(dof, 12, axis=1).ravel()
    cols = np.tile(dof, (1, 12)).ravel()
    K = sp.coo_matrix((Ke.ravel(), (rows, cols)), shape=(3 * n_nodes, 3 * n_nodes)).tocsr()
    K.sum_duplicates()
    return K


@njit(cache=True)
def _block_position(indptr, indices, row, col):
    """Index of block column ``col`` in block row ``row`` of a BSR matrix with sorted indices (binary search)."""
    a, b = indptr[row], indptr[row + 1]
    while a < b:
        m = (a + b) // 2
        if indices[m] < col:
            a = m + 1
        else:
            b = m
    return a


@njit(cache=True)
def _add_blocks_kernel(nodes, Ke, fixed, indptr, indices, data):
    nf = nodes.shape[0]
    for f in range(nf):
        for q in range(4):
            rq = nodes[f, q]
            for r in range(4):
                cr = nodes[f, r]
                a = _block_position(indptr, indices, rq, cr)
                for i in range(3):
                    if fixed[rq, i]:
                        continue
                    for j in range(3):
                        if not fixed[cr, j]:
                            data[a, i, j] += Ke[f, 3 * q + i, 3 * r + j]


def add_to_bsr(A: sp.bsr_matrix, ff: FarField, fixed: NDArray | None = None) -> None:
    """Add the far-field stiffness in place to a node-major BSR stiffness (3 x 3 blocks, 27-point pattern).

    The face couplings lie inside the brick stencil, so the pattern does not change.

    Parameters
    ----------
    A : scipy.sparse.bsr_matrix (3 n_nodes, 3 n_nodes)
        Node-major stiffness with sorted block indices (:func:`pavement.static.assemble_bsr`).
    ff : FarField
    fixed : ndarray of bool (3, nnz, nny, nnx), optional
        Constrained dofs (e.g. symmetry planes): their rows and columns get no far-field entries, so
        the constraints of ``A`` stay intact.
    """
    if A.blocksize != (3, 3) or not A.has_sorted_indices:
        raise ValueError("add_to_bsr needs a BSR matrix with 3x3 blocks and sorted indices")
    n_nodes = A.shape[0] // 3
    fx = np.zeros((n_nodes, 3), dtype=np.bool_) if fixed is None else np.ascontiguousarray(np.asarray(fixed, bool).reshape(3, n_nodes).T)
    _add_blocks_kernel(ff.nodes, face_stiffness(ff), fx, A.indptr.astype(np.int64), A.indices.astype(np.int64), A.data)


@njit(cache=True)
def _add_diag_kernel(nodes, diag, indptr, indices, data):
    for b in range(nodes.size):
        n = nodes[b]
        pos = _block_position(indptr, indices, n, n)
        for c in range(3):
            data[pos, c, c] += diag[b, c]


def add_block_diagonal(A: sp.bsr_matrix, nodes: NDArray, diag: NDArray) -> None:
    """Add ``diag`` (nb, 3) [N/m] to the diagonal of the 3 x 3 blocks of ``nodes`` in a node-major BSR matrix."""
    if A.blocksize != (3, 3) or not A.has_sorted_indices:
        raise ValueError("add_block_diagonal needs a BSR matrix with 3x3 blocks and sorted indices")
    _add_diag_kernel(np.asarray(nodes, np.int64), np.ascontiguousarray(diag, dtype=float), A.indptr.astype(np.int64),
                     A.indices.astype(np.int64), A.data)


@njit(cache=True, fastmath=False)
def add_forces(u, nodes, axes, geom, lame, out):
    """``out -= K_far u`` (matrix-free, 2 x 2 Gauss points per face).

    Parameters
    ----------
    u : ndarray (3, n_nodes)
        Nodal displacements [m], component-major (a reshaped ``(3, nnz, nny, nnx)`` field).
    nodes, axes, geom, lame : ndarray
        The :class:`FarField` arrays.
    out : ndarray (3, n_nodes)
        Nodal forces [N] to which the far-field forces are added.
    """
    g = 1.0 / math.sqrt(3.0)
    sxi = (-1.0, 1.0, -1.0, 1.0)
    seta = (-1.0, -1.0, 1.0, 1.0)
    uq = np.empty((4, 3))
    gq = np.empty((4, 3))
    H = np.empty((3, 3))
    fq = np.empty((4, 3))
    for f in range(nodes.shape[0]):
        hA = geom[f, 0]
        hB = geom[f, 1]
        aA = geom[f, 2]
        aB = geom[f, 3]
        d = geom[f, 4]
        lam = lame[f, 0]
        mu = lame[f, 1]
        ia = axes[f, 0]
        ib = axes[f, 1]
        inn = axes[f, 2]
        w = abs(d) * hA * hB * 0.25
        for q in range(4):
            for c in range(3):
                uq[q, c] = u[c, nodes[f, q]]
                fq[q, c] = 0.0
        for p in range(4):
            xi = g * sxi[p]
            eta = g * seta[p]
            alA = aA + 0.5 * xi * hA
            alB = aB + 0.5 * eta * hB
            for q in range(4):
                N = 0.25 * (1.0 + sxi[q] * xi) * (1.0 + seta[q] * eta)
                NA = 0.5 * sxi[q] * (1.0 + seta[q] * eta) / hA
                NB = 0.5 * seta[q] * (1.0 + sxi[q] * xi) / hB
                gq[q, ia] = NA
                gq[q, ib] = NB
                gq[q, inn] = -(N + alA * NA + alB * NB) / d
            for i in range(3):
                for j in range(3):
                    s = 0.0
                    for q in range(4):
                        s += uq[q, i] * gq[q, j]
                    H[i, j] = s
            tr = H[0, 0] + H[1, 1] + H[2, 2]
            for q in range(4):
                for i in range(3):
                    s = lam * tr * gq[q, i]
                    for j in range(3):
                        s += mu * (H[i, j] + H[j, i]) * gq[q, j]
                    fq[q, i] += w * s
        for q in range(4):
            for c in range(3):
                out[c, nodes[f, q]] -= fq[q, c]


# --------------------------------------------------------------------------------------------------
# explicit dynamics: the far field seen through patch averages of the boundary displacement
# --------------------------------------------------------------------------------------------------
#: coarse spacing of the explicit far field as a fraction of the faces' pole distance |d|
COARSE_FRACTION = 0.5


def coarse_lines(coords: NDArray, h: float, forced: Sequence[int] = ()) -> NDArray[np.int64]:
    """Indices of a subset of the node lines ``coords`` (both ends kept) about ``h`` [m] apart.

    The ``forced`` line indices are kept too; the spacing rule applies between consecutive kept ones.
    """
    coords = np.asarray(coords, dtype=float)
    stops = sorted({0, coords.size - 1} | {int(i) for i in forced if 0 < int(i) < coords.size - 1})
    keep = [0]
    for s0, s1 in zip(stops[:-1], stops[1:]):
        for i in range(s0 + 1, s1):
            if coords[i] - coords[keep[-1]] >= h - 1e-12 and coords[s1] - coords[i] >= 0.5 * h:
                keep.append(i)
        keep.append(s1)
    return np.array(keep, dtype=np.int64)


def contrast_interfaces(mesh: LayeredMesh, mat: MaterialArrays, ratio: float) -> NDArray[np.int64]:
    """Node lines ``k`` (along z) between slabs whose shear moduli differ by more than ``ratio``."""
    mu = np.asarray(mat.mu, dtype=float)[mesh.slab_layer]
    k = np.arange(1, mu.size)
    c = np.maximum(mu[k], mu[k - 1]) / np.minimum(mu[k], mu[k - 1])
    return k[c > ratio].astype(np.int64)


def _interp_1d(n_fine: int, lines: NDArray, coords: NDArray):
    """Per fine line: (coarse index lo, weight lo, coarse index hi, weight hi) of linear interpolation."""
    lo = np.clip(np.searchsorted(lines, np.arange(n_fine), side="right") - 1, 0, lines.size - 2)
    x0, x1 = coords[lines[lo]], coords[lines[lo + 1]]
    t = (coords - x0) / (x1 - x0)
    return lo, 1.0 - t, lo + 1, t


def pole_range(mesh: LayeredMesh) -> tuple[float, float]:
    """Interval of pole positions ``x`` [m] a moving pole is kept in.

    The pole stays at least ``min(max(depth, half width), length / 2)`` from the x-ends: an element
    whose pole comes close to its face is ``|d|^-1`` stiff and would shorten the stable step.
    """
    (x0, x1), (y0, y1), _ = mesh.bounds
    margin = min(max(mesh.depth, 0.5 * (y1 - y0)), 0.5 * (x1 - x0))
    return (x0 + margin, x1 - margin)


def clamp_pole(mesh: LayeredMesh, x: float) -> float:
    """``x`` [m] clamped into :func:`pole_range`."""
    lo, hi = pole_range(mesh)
    return float(min(max(float(x), lo), hi))


def load_centroid(xy: NDArray, forces: NDArray) -> tuple[float, float]:
    """Force-weighted centroid ``(x, y)`` [m] of contact points ``xy`` (n, 2) with forces ``forces`` (n,) [N]."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    w = np.maximum(np.asarray(forces, dtype=float).ravel(), 0.0)
    if w.sum() <= 0:
        return (float(xy[:, 0].mean()), float(xy[:, 1].mean()))
    return (float(w @ xy[:, 0] / w.sum()), float(w @ xy[:, 1] / w.sum()))


#: the offset of a coarse cell from the moving pole is clipped to CAP times the cell's pole distance
CAP = 3.0
#: coarse z lines are kept at every interface where the shear modulus jumps by more than this factor
INTERFACE_CONTRAST = 4.0
#: the interface lines are kept where they shorten the explicit step by at most this fraction
INTERFACE_STEP_COST = 0.03
#: pole positions at which each cell's condensed matrix is tabulated (linear interpolation between them)
N_TABLE = 33
#: bubble modes of a coarse cell, condensed out: (1 - s_a^2)^pa (1 - s_b^2)^pb for each (pa, pb)
BUBBLES = ((1, 0), (0, 1), (1, 1))


@dataclass(frozen=True)
class CoarseFarField:
    """The far field of the explicit solver: infinite elements on a coarse boundary grid, moving pole.

    Why coarse: the exact element of :class:`FarField` is ``|d| k^2`` stiff against a boundary
    pattern of wavenumber ``k`` (it assumes every pattern persists along its rays to infinity),
    where the half-space is ``k`` stiff. On a thin stiff row (3 GPa asphalt, 0.04 m, 8 m from the
    pole) that made the explicit step 5-14x shorter. Here the far field sees the boundary through
    averages over coarse cells of about ``COARSE_FRACTION * |d|``: coarse node lines are a subset of
    the mesh lines (the same along an edge two faces share, so the coarse field is continuous over
    the boundary), ``P`` interpolates bilinearly from them, ``D = diag(P^T 1)``. A coarse cell's
    element matrix is the exact far-field stiffness of its fine faces for fields bilinear on the cell
    (Galerkin ``P_C^T K_F P_C`` summed over its faces: the layers' materials are kept; with the
    bubble modes condensed out, see below). The force on
    the fine nodes is ``f = -P D^-1 K_c D^-1 P^T u``: ``S = P D^-1 P^T`` is a symmetric average
    (``S 1 = 1``), so the operator is ``S^T K S`` (symmetric positive semi-definite, blind to
    patterns shorter than a cell: the bricks carry those, the dashpots absorb them).

    Why a moving pole: the elements are accurate when the pole is near the load (a pole 4 m from a
    tyre made the static deflection 9 % low), so for a travelling load the pole follows it along
    ``x``. A cell's matrix depends on its offset from the pole ``a = x_c - p_x`` (bottom, y-faces;
    clipped to ``+-CAP |d|``: far from the load the far field carries little, and an unclipped offset
    of 100 m made those cells stiff enough to shorten the step) or on its normal offset ``|d|``
    (x-ends, kept in ``[margin, CAP margin]``, see :func:`pole_range`); it is tabulated at
    :data:`N_TABLE` offsets and :meth:`matrices` interpolates linearly (a convex combination of
    positive semi-definite matrices stays so; 17 points were 0.8 % stiffer than the exact offset).

    Why not plain bilinear cells (issue 9): the whole truck on the speed study's 4 m wide layout,
    tyres 0.9 m from the sides, made the coarse far field 13 % (rear axle over the probe) and 27 %
    (mid-wheelbase) stiffer than the exact elements. Nearly all of it came from the side faces, and
    it is locking: a coarse cell spanning the stiff bound layers (2.5-5 GPa) and the soil (80 MPa)
    forces a through-thickness strain into the stiff layers that the real field puts in the soil, and
    a bilinear cell across a bending plate carries parasitic shear. Two cures: coarse z lines at every
    interface where the shear modulus jumps more than :data:`INTERFACE_CONTRAST` (kept only where
    they shorten the step by at most :data:`INTERFACE_STEP_COST`: a thin stiff top cell raises the
    far field's largest eigenvalue), and the cell's bubble modes :data:`BUBBLES`
    (``1 - s_a^2``, ``1 - s_b^2`` and their product on the cell's local coordinates) condensed out of
    its Galerkin matrix (:func:`condense`), which only lowers the energy and so cannot shorten the
    step. The cell is then no stiffer than the exact elements for fields bilinear on it (it is
    softer by what the bubbles relax).

    Attributes
    ----------
    bnodes : ndarray of int64 (nb,)
        Flat indices of the far-field nodes (sorted).
    P_idx, P_w : ndarray (nb, 4)
        ``P`` in ELL form: the (up to) 4 coarse nodes of each far-field node and their weights
        (padding: weight 0).
    PT_indptr, PT_indices, PT_w : ndarray
        ``D^-1 P^T`` as CSR (nc, nb) (the restriction, read as a gather).
    slot : ndarray of int64 (nb, 4)
        Where each node's boundary force lives in the explicit solver's coefficient groups:
        ``(group, a, b, c)`` with group 0 bottom ``[3, :, a]``, 1 y-rows ``[a, b, 3, :, c]``, 2 x-ends
        ``[a, b, c, 3, :]``.
    dinv : ndarray (nc,)
        ``1 / (P^T 1)``.
    cells : ndarray of int64 (ncell, 4)
        Coarse corner nodes of each cell.
    kind : ndarray of int64 (ncell,)
        0: bottom or y-face cell, 1: x = x_min end, 2: x = x_max end.
    xc, lim : ndarray (ncell,)
        Cell centre ``x`` [m] (kind 0) and the clip of its offset (kind 0) or the upper bound of
        ``|d|`` (kinds 1, 2) [m].
    terms : ndarray (ncell, N_TABLE, 12, 12)
        Each cell's condensed matrix [N/m] (dof ``3 q + c``, corner ``q``) at :data:`N_TABLE` offsets
        from the pole, evenly spaced over ``[-lim, lim]`` (kind 0) or ``[margin, lim]`` (x-ends).
    n_coarse : int
    lines : tuple of ndarray
        Coarse line indices along x, y, z.
    x_ends : tuple of float
        ``x`` of the x-end faces [m].
    margin : float
        Smallest ``|d|`` of the x-end cells [m].
    """

    bnodes: NDArray[np.int64]
    P_idx: NDArray[np.int64]
    P_w: NDArray[np.float64]
    PT_indptr: NDArray[np.int64]
    PT_indices: NDArray[np.int64]
    PT_w: NDArray[np.float64]
    slot: NDArray[np.int64]
    dinv: NDArray[np.float64]
    cells: NDArray[np.int64]
    kind: NDArray[np.int64]
    xc: NDArray[np.float64]
    lim: NDArray[np.float64]
    terms: NDArray[np.float64]
    n_coarse: int
    lines: tuple
    x_ends: tuple[float, float]
    margin: float

    @property
    def n_nodes(self) -> int:
        return int(self.bnodes.size)

    @property
    def n_cells(self) -> int:
        return int(self.cells.shape[0])

    @property
    def kernel_arrays(self) -> tuple:
        """``(bnodes, P_idx, P_w, PT_indptr, PT_indices, PT_w, slot, dinv, cells)``: the ``op`` of :func:`pre_step`."""
        return (self.bnodes, self.P_idx, self.P_w, self.PT_indptr, self.PT_indices, self.PT_w, self.slot, self.dinv,
                self.cells)

    @classmethod
    def of(cls, mesh: LayeredMesh, layers, pole_y: float | None = None, fraction: float = COARSE_FRACTION,
           cap: float = CAP, interfaces: bool | None = None) -> CoarseFarField:
        """Coarse far field of ``mesh`` (dynamic moduli of ``layers``) with cells of ``fraction * |d|``.

        Parameters
        ----------
        mesh : LayeredMesh
        layers : sequence of Layer or MaterialArrays
        pole_y : float, optional
            The fixed ``y`` of the pole [m] (default the centreline of the mesh).
        fraction : float
            Cell size as a fraction of the faces' pole distance.
        cap : float
            Clip of a cell's offset from the moving pole, in pole distances.
        interfaces : bool, optional
            Coarse z lines also at the interfaces of contrasting layers (:data:`INTERFACE_CONTRAST`).
            Default (None): where they shorten the explicit step by at most :data:`INTERFACE_STEP_COST`
            (estimated from the far field's largest eigenvalue against the bricks' stable step).
        """
        if interfaces is None:
            with_lines = cls.of(mesh, layers, pole_y, fraction, cap, interfaces=True)
            if np.array_equal(with_lines.lines[2], cls._z_lines(mesh, fraction, pole_y)) or isinstance(layers, MaterialArrays):
                return with_lines  # no contrast interface adds a line (or no layers to estimate the step with)
            without = cls.of(mesh, layers, pole_y, fraction, cap, interfaces=False)
            cost = interface_step_cost(mesh, layers, with_lines, without)
            logger.info("explicit far field: interface lines cost %.1f %% of the step (%s)", 100 * cost,
                        "kept" if cost <= INTERFACE_STEP_COST else "dropped")
            return with_lines if cost <= INTERFACE_STEP_COST else without
        if not (fraction >= 0 and math.isfinite(fraction)):
            raise ValueError(f"fraction={fraction!r} must be >= 0")
        if not (cap > 0 and math.isfinite(cap)):
            raise ValueError(f"cap={cap!r} must be > 0")
        mat = layers if isinstance(layers, MaterialArrays) else material_arrays(layers, "dynamic")
        x, y, z = mesh.x, mesh.y, mesh.z
        pxc, pyc = default_pole(mesh)
        py = pyc if pole_y is None else float(pole_y)
        lo_p, hi_p = pole_range(mesh)
        margin = lo_p - float(x[0])
        dist = {"bottom": -float(z[0]), "y0": py - float(y[0]), "y1": float(y[-1]) - py}
        if min(dist.values()) <= 0:
            raise ValueError(f"pole y={py!r} must lie strictly inside the mesh's y range")
        hx = fraction * min(dist.values())
        hy = fraction * min(dist["bottom"], margin)
        hz = fraction * min(dist["y0"], dist["y1"], margin)
        # coarse z lines also at every interface of strongly contrasting layers: a coarse cell across
        # the stiff layers and the soil below locks (the field is nearly uniform through the stiff layers
        # and strained in the soft ones), measured 5-10 % stiff for the whole truck (docs/farfield.md)
        kinks = contrast_interfaces(mesh, mat, INTERFACE_CONTRAST) if interfaces else ()
        L = {0: coarse_lines(x, hx), 1: coarse_lines(y, hy), 2: coarse_lines(z, hz, kinks)}
        coords = {0: x, 1: y, 2: z}
        nnz, nny, nnx = mesh.node_shape
        ncx, ncy = L[0].size, L[1].size
        lo_of = {ax: np.clip(np.searchsorted(L[ax], np.arange(coords[ax].size), side="right") - 1, 0, L[ax].size - 2)
                 for ax in range(3)}
        # the faces, with a pole at (pxc, py): only their cell membership and local geometry are used here
        ff = far_field(mesh, mat, "dynamic", pole=(pxc, py))
        nodes = ff.nodes
        kk, rem = np.divmod(nodes[:, 0], nny * nnx)
        jj, ii = np.divmod(rem, nnx)
        fine_idx = {0: ii, 1: jj, 2: kk}
        a_ax, b_ax, n_ax = ff.axes[:, 0], ff.axes[:, 1], ff.axes[:, 2]
        nf = ff.n_faces
        # cell (lo index along a and b) and local bilinear weights of the face corners
        ca = np.empty(nf, dtype=np.int64)
        cb = np.empty(nf, dtype=np.int64)
        ta = np.empty((nf, 2))
        tb = np.empty((nf, 2))
        for ax in range(3):
            for which, cc, tt in ((a_ax, ca, ta), (b_ax, cb, tb)):
                sel = which == ax
                fi = fine_idx[ax][sel]
                lo = lo_of[ax][fi]
                c0 = coords[ax][L[ax][lo]]
                c1 = coords[ax][L[ax][lo + 1]]
                cc[sel] = lo
                tt[sel, 0] = (coords[ax][fi] - c0) / (c1 - c0)
                tt[sel, 1] = (coords[ax][fi + 1] - c0) / (c1 - c0)
        # coarse lattice index of the 4 cell corners
        side = np.where(n_ax == 2, 0, np.where(n_ax == 1, np.where(jj == 0, 0, ncy - 1), np.where(ii == 0, 0, ncx - 1)))
        corners = np.empty((nf, 4), dtype=np.int64)
        for q, (da, db) in enumerate(((0, 0), (1, 0), (0, 1), (1, 1))):
            A = ca + da
            B = cb + db
            corners[:, q] = np.where(
                n_ax == 2, B * ncx + A,                                   # bottom: (x, y), kc = 0
                np.where(n_ax == 1, (B * ncy + side) * ncx + A,           # y-faces: (x, z)
                         (B * ncy + A) * ncx + side))                     # x-ends: (y, z)
        used, inv = np.unique(corners, return_inverse=True)
        corners = inv.reshape(nf, 4).astype(np.int64)
        nc = used.size
        # local interpolation: fine corner r of the face <- coarse corner q of its cell
        W = np.zeros((nf, 4, 4))
        for r, (ra, rb) in enumerate(((0, 0), (1, 0), (0, 1), (1, 1))):
            wa = (1.0 - ta[:, ra], ta[:, ra])
            wb = (1.0 - tb[:, rb], tb[:, rb])
            for q, (qa, qb) in enumerate(((0, 0), (1, 0), (0, 1), (1, 1))):
                W[:, r, q] = wa[qa] * wb[qb]
        # P (fine boundary node <- coarse node): the same weight from every face holding the node
        bn, finv = np.unique(nodes, return_inverse=True)
        finv = finv.reshape(nf, 4)
        rows = np.repeat(finv[:, :, None], 4, axis=2).ravel()
        cols = np.repeat(corners[:, None, :], 4, axis=1).ravel()
        vals = W.ravel()
        keep = vals > 1e-14
        key = rows[keep] * nc + cols[keep]
        key, first = np.unique(key, return_index=True)
        P = sp.csr_matrix((vals[keep][first], (key // nc, key % nc)), shape=(bn.size, nc))
        dinv = 1.0 / np.asarray(P.sum(axis=0)).ravel()
        # cells: one per (face set, cell) pair
        cell_key = np.where(n_ax == 2, 0, np.where(n_ax == 1, 1 + (jj != 0), 3 + (ii != 0))) * (10**12) + corners[:, 0] * 10**6 + corners[:, 3]
        ukey, cell_of = np.unique(cell_key, return_inverse=True)
        ncell = ukey.size
        cells = np.zeros((ncell, 4), dtype=np.int64)
        cells[cell_of] = corners
        kind = np.zeros(ncell, dtype=np.int64)
        kind[cell_of] = np.where(n_ax == 0, np.where(ii == 0, 1, 2), 0)
        # the cell's bubble modes, condensed out (they cost no stable step: condensation only lowers the
        # energy; a bilinear cell spanning the stiff layers locks in their bending, docs/farfield.md)
        sa = 2.0 * ta - 1.0
        sb = 2.0 * tb - 1.0
        nmode = 4 + len(BUBBLES)
        Wx = np.zeros((nf, 4, nmode))
        Wx[:, :, :4] = W
        for r, (ra, rb) in enumerate(((0, 0), (1, 0), (0, 1), (1, 1))):
            for m_, (pa, pb) in enumerate(BUBBLES):
                Wx[:, r, 4 + m_] = (1.0 - sa[:, ra] ** 2) ** pa * (1.0 - sb[:, rb] ** 2) ** pb
        # the condensed matrix of every cell, tabulated over its clipped offset from the pole
        is_x = a_ax == 0
        xe = n_ax == 0
        xl = coords[0][L[0][ca[is_x]]]
        xh = coords[0][L[0][ca[is_x] + 1]]
        xcell = np.zeros(ncell)  # cell centre x (kind 0) from the coarse lines
        xcell[cell_of[is_x]] = 0.5 * (xl + xh)
        dface = np.abs(ff.geom[:, 4])
        lim = np.zeros(ncell)
        lim[cell_of] = np.where(xe, cap * margin, cap * dface)
        xf = ff.geom[:, 2] + pxc  # face centre x for the a = x faces
        sgn = np.sign(ff.geom[:, 4])
        lim_f = lim[cell_of]
        terms = np.zeros((ncell, N_TABLE, 12, 12))
        nx_ = Wx.shape[2]
        for j, sj in enumerate(np.linspace(0.0, 1.0, N_TABLE)):
            g = ff.geom.copy()
            # kind 0: the cell's offset from the pole a = xc - px in [-lim, lim]
            a = (2.0 * sj - 1.0) * lim_f
            g[is_x, 2] = (xf[is_x] - xcell[cell_of[is_x]]) + a[is_x]
            # x-ends: |d| in [margin, lim] with the sign of the face
            g[xe, 4] = sgn[xe] * (margin + sj * (lim_f[xe] - margin))
            Kc = np.zeros((ncell, 3 * nx_, 3 * nx_))
            for s0 in range(0, nf, 20_000):
                sl = slice(s0, s0 + 20_000)
                sub = FarField(nodes[sl], ff.axes[sl], g[sl], ff.lame[sl], ff.pole, ff.sets, ff.node_shape)
                Ke = face_stiffness(sub).reshape(-1, 4, 3, 4, 3)
                Wl = Wx[sl]
                np.add.at(Kc, cell_of[sl], np.einsum("frq,fricj,fcs->fqisj", Wl, Ke, Wl, optimize=True)
                          .reshape(-1, 3 * nx_, 3 * nx_))
            terms[:, j] = condense(Kc, 12)
        P.sort_indices()
        cnt = np.diff(P.indptr)
        if cnt.max() > 4:
            raise AssertionError("a far-field node interpolates from more than 4 coarse nodes")
        P_idx = np.zeros((bn.size, 4), dtype=np.int64)
        P_w = np.zeros((bn.size, 4))
        r = np.repeat(np.arange(bn.size), cnt)
        pos = np.arange(P.nnz) - P.indptr[r]
        P_idx[:, :] = P.indices[P.indptr[:-1]][:, None]
        P_idx[r, pos] = P.indices
        P_w[r, pos] = P.data
        kb, remb = np.divmod(bn, nny * nnx)
        jb, ib = np.divmod(remb, nnx)
        slot = np.zeros((bn.size, 4), dtype=np.int64)
        g1 = (kb > 0) & ((jb == 0) | (jb == nny - 1))
        g2 = (kb > 0) & ~g1
        slot[:, 0] = np.where(kb == 0, 0, np.where(g1, 1, 2))
        slot[:, 1] = np.where(kb == 0, remb, kb)
        slot[:, 2] = np.where(g1, np.where(jb == 0, 0, 1), jb)
        slot[:, 3] = np.where(g1, ib, np.where(ib == 0, 0, 1))
        slot[~(g1 | g2), 2:] = 0
        R = (sp.diags(dinv) @ P.T).tocsr()
        R.sort_indices()
        return cls(bnodes=bn.astype(np.int64), P_idx=P_idx, P_w=P_w, PT_indptr=R.indptr.astype(np.int64),
                   PT_indices=R.indices.astype(np.int64), PT_w=R.data.astype(float), slot=slot, dinv=dinv, cells=cells, kind=kind, xc=xcell, lim=lim, terms=terms,
                   n_coarse=int(nc), lines=(L[0], L[1], L[2]), x_ends=(float(x[0]), float(x[-1])), margin=float(margin))

    @staticmethod
    def _z_lines(mesh: LayeredMesh, fraction: float, pole_y: float | None) -> NDArray[np.int64]:
        """Coarse z lines without the interface lines (the spacing rule of :meth:`of`)."""
        (x0, x1), (y0, y1), _ = mesh.bounds
        py = 0.5 * (y0 + y1) if pole_y is None else float(pole_y)
        margin = pole_range(mesh)[0] - x0
        return coarse_lines(mesh.z, fraction * min(py - y0, y1 - py, margin))

    def matrices(self, px: float) -> NDArray[np.float64]:
        """Cell matrices ``(ncell, 12, 12)`` [N/m] for the pole at ``x = px`` [m]."""
        out = np.empty((self.n_cells, 12, 12))
        combine_cells(self.terms, self.kind, self.xc, self.lim, float(px), self.x_ends[0], self.x_ends[1],
                      self.margin, out)
        return out

    def forces(self, ub: NDArray, px: float | None = None, mats: NDArray | None = None) -> NDArray[np.float64]:
        """``-P D^-1 K_c D^-1 P^T ub`` (3, nb) [N] for far-field-node displacements ``ub`` (3, nb) [m]."""
        if mats is None:
            mats = self.matrices(0.5 * sum(self.x_ends) if px is None else px)
        out = np.zeros((self.n_nodes, 3))
        work = np.zeros((2, self.n_coarse, 3))
        coarse_forces(np.ascontiguousarray(np.asarray(ub, dtype=float).T), self.P_idx, self.P_w, self.PT_indptr,
                      self.PT_indices, self.PT_w, self.dinv, self.cells, mats, work, out)
        return out.T

    def omega2_max(self, masses: NDArray, px: float, iterations: int = 60) -> float:
        """Largest eigenvalue of ``M^-1 S^T K S`` (fine far-field node masses ``masses`` (nb,) [kg]) [1/s^2].

        Lanczos on ``M^-1/2 S^T K S M^-1/2`` with the pole at ``px``; the largest Ritz value approaches
        the eigenvalue from below, the caller adds a margin.
        """
        mats = self.matrices(px)
        rm = 1.0 / np.sqrt(np.asarray(masses, dtype=float))
        q = np.random.default_rng(7).standard_normal((3, self.n_nodes))
        q /= np.linalg.norm(q)
        alpha, beta = [], []
        q_prev = np.zeros_like(q)
        b = 0.0
        for _ in range(min(iterations, 3 * self.n_coarse)):
            w = -self.forces(q * rm, mats=mats) * rm - b * q_prev
            a = float(np.vdot(q, w))
            w -= a * q
            b = float(np.linalg.norm(w))
            alpha.append(a)
            beta.append(b)
            if b <= 1e-12 * abs(a):
                break
            q_prev, q = q, w / b
        m = len(alpha)
        T = np.diag(alpha) + np.diag(beta[: m - 1], 1) + np.diag(beta[: m - 1], -1)
        return float(np.linalg.eigvalsh(T)[-1])


def condense(K: NDArray, n: int) -> NDArray[np.float64]:
    """Static condensation ``K_pp - K_pq K_qq^+ K_qp`` of the dofs after the first ``n`` (stack (nc, m, m)).

    The pseudo-inverse drops bubble modes a cell cannot represent (no fine node inside it along
    their direction, so they vanish at every node: zero rows and columns).
    """
    if K.shape[1] == n:
        return K.copy()
    Kpp, Kpq, Kqq = K[:, :n, :n], K[:, :n, n:], K[:, n:, n:]
    scale = np.maximum(np.abs(np.diagonal(Kqq, axis1=1, axis2=2)).max(axis=1), 1e-300)[:, None, None]
    Kqq_inv = np.linalg.pinv(Kqq / scale, rcond=1e-10, hermitian=True) / scale
    out = Kpp - Kpq @ Kqq_inv @ np.swapaxes(Kpq, 1, 2)
    return 0.5 * (out + np.swapaxes(out, 1, 2))


def boundary_masses(mesh: LayeredMesh, layers, nodes: NDArray) -> NDArray[np.float64]:
    """Lumped masses [kg] of the flat node indices ``nodes`` (each brick's mass in eighths to its corners)."""
    mat = layers if isinstance(layers, MaterialArrays) else material_arrays(layers, "dynamic")
    rho = np.asarray(mat.rho, dtype=float)[mesh.slab_layer]
    mz, lx, ly = tributary(rho * mesh.dz), tributary(mesh.dx), tributary(mesh.dy)
    nny, nnx = mesh.y.size, mesh.x.size
    k, rem = np.divmod(np.asarray(nodes, dtype=np.int64), nny * nnx)
    j, i = np.divmod(rem, nnx)
    return mz[k] * ly[j] * lx[i]


def interface_step_cost(mesh: LayeredMesh, layers, a: CoarseFarField, b: CoarseFarField) -> float:
    """Relative shortening of the explicit stable step by far field ``a`` against ``b`` (>= 0 when ``a`` costs).

    ``omega^2`` of the bricks (:func:`pavement.explicit.stable_time_step` without safety) plus each far
    field's largest eigenvalue (mid pole), the same sum the explicit solver's step uses.
    """
    from pavement.explicit import stable_time_step

    lay = layers if not isinstance(layers, MaterialArrays) else None
    if lay is None:
        raise ValueError("interface_step_cost needs the layers, not MaterialArrays")
    w2 = (2.0 / stable_time_step(mesh, lay, safety=1.0)) ** 2
    px = 0.5 * sum(pole_range(mesh))
    ka = a.omega2_max(boundary_masses(mesh, lay, a.bnodes), px)
    kb = b.omega2_max(boundary_masses(mesh, lay, b.bnodes), px)
    return float(1.0 - math.sqrt((w2 + kb) / (w2 + ka)))


@njit(cache=True)
def combine_cells(terms, kind, xc, lim, px, x0, x1, margin, out):
    """Cell matrices for the pole at ``px`` (see :class:`CoarseFarField`) into ``out`` (ncell, 12, 12).

    Linear interpolation in each cell's table ``terms[c]`` (nt, 12, 12) over its clipped offset
    from the pole (kind 0: ``xc - px`` in ``[-lim, lim]``; x-ends: ``|d|`` in ``[margin, lim]``).
    """
    nt = terms.shape[1]
    for c in range(terms.shape[0]):
        if kind[c] == 0:
            a = min(max(xc[c] - px, -lim[c]), lim[c])
            s = 0.5 * (a / lim[c] + 1.0) if lim[c] > 0.0 else 0.5
        else:
            d = px - x0 if kind[c] == 1 else x1 - px
            d = min(max(d, margin), lim[c])
            s = (d - margin) / (lim[c] - margin) if lim[c] > margin else 0.0
        s *= nt - 1
        j = min(int(s), nt - 2)
        w = s - j
        for r in range(12):
            for q in range(12):
                out[c, r, q] = (1.0 - w) * terms[c, j, r, q] + w * terms[c, j + 1, r, q]


@njit(cache=True, fastmath=True)
def _restrict(ub, PT_indptr, PT_indices, PT_w, v):
    """``v = D^-1 P^T ub`` (a gather per coarse node) with ``ub`` (nb, 3) and ``v`` (nc, 3), node-major."""
    for c in range(v.shape[0]):
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        for e in range(PT_indptr[c], PT_indptr[c + 1]):
            b = PT_indices[e]
            p = PT_w[e]
            s0 += p * ub[b, 0]
            s1 += p * ub[b, 1]
            s2 += p * ub[b, 2]
        v[c, 0] = s0
        v[c, 1] = s1
        v[c, 2] = s2


@njit(cache=True, fastmath=True)
def _cell_forces(v, dinv, cells, mats, fc):
    """``fc = D^-1 K_c v`` (node-major (nc, 3)) from the cell matrices."""
    fc[:, :] = 0.0
    x = np.empty(12)
    for cell in range(cells.shape[0]):
        for q in range(4):
            n = cells[cell, q]
            x[3 * q] = v[n, 0]
            x[3 * q + 1] = v[n, 1]
            x[3 * q + 2] = v[n, 2]
        for r in range(12):
            s = 0.0
            for t in range(12):
                s += mats[cell, r, t] * x[t]
            fc[cells[cell, r // 3], r % 3] += s
    for c in range(fc.shape[0]):
        d = dinv[c]
        fc[c, 0] *= d
        fc[c, 1] *= d
        fc[c, 2] *= d


@njit(cache=True, fastmath=True, inline="always")
def _interp_node(fc, P_idx, P_w, b):
    """``(P fc)[b]`` as three floats: far-field node ``b`` interpolated from its (up to) 4 coarse nodes."""
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    for e in range(4):
        c = P_idx[b, e]
        p = P_w[b, e]
        s0 += p * fc[c, 0]
        s1 += p * fc[c, 1]
        s2 += p * fc[c, 2]
    return s0, s1, s2


@njit(cache=True, fastmath=True)
def _prolong(fc, P_idx, P_w, out):
    """``out -= P fc`` (node-major (nb, 3))."""
    for b in range(out.shape[0]):
        s0, s1, s2 = _interp_node(fc, P_idx, P_w, b)
        out[b, 0] -= s0
        out[b, 1] -= s1
        out[b, 2] -= s2


@njit(cache=True)
def coarse_forces(ub, P_idx, P_w, PT_indptr, PT_indices, PT_w, dinv, cells, mats, work, out):
    """``out -= P D^-1 K_c D^-1 P^T ub`` (see :class:`CoarseFarField`).

    ``ub``, ``out`` (nb, 3) node-major [m], [N]; ``work`` (2, nc, 3) scratch.
    """
    _restrict(ub, PT_indptr, PT_indices, PT_w, work[0])
    _cell_forces(work[0], dinv, cells, mats, work[1])
    _prolong(work[1], P_idx, P_w, out)


@njit(cache=True, fastmath=True)
def _prolong_to_slots(fc, P_idx, P_w, slot, fb0, fff, bot_coef, yrow_coef, xend_coef):
    """``fff = -P fc`` (node-major (nb, 3)) and ``fb0 + fff`` into each node's boundary force slot."""
    for b in range(fff.shape[0]):
        s0, s1, s2 = _interp_node(fc, P_idx, P_w, b)
        fff[b, 0] = -s0
        fff[b, 1] = -s1
        fff[b, 2] = -s2
        g = slot[b, 0]
        a = slot[b, 1]
        bb = slot[b, 2]
        cc = slot[b, 3]
        if g == 0:
            for c in range(3):
                bot_coef[3, c, a] = fb0[b, c] + fff[b, c]
        elif g == 1:
            for c in range(3):
                yrow_coef[a, bb, 3, c, cc] = fb0[b, c] + fff[b, c]
        else:
            for c in range(3):
                xend_coef[a, bb, cc, 3, c] = fb0[b, c] + fff[b, c]


@njit(cache=True)
def pre_step(u, op, mats, work, fb0, ub, fff, coef):
    """Far-field forces of the current displacement written into the boundary force slots.

    ``ub <- u`` at the far-field nodes, ``fff <- -P D^-1 K_c D^-1 P^T ub`` and ``f_b <- fb0 + fff``
    in the solver's boundary coefficient arrays (slot 3; see :func:`pavement.kernels.coef_update`),
    the prolongation and the slot writes in one pass.

    Parameters
    ----------
    u : ndarray (3, n_nodes)
        Displacement at ``t_n`` [m] (flat view of the solver's field).
    op : tuple of ndarray
        :attr:`CoarseFarField.kernel_arrays`: ``(bnodes, P_idx, P_w, PT_indptr, PT_indices, PT_w, slot,
        dinv, cells)``.
    mats : ndarray (ncell, 12, 12)
        The cell matrices for the current pole [N/m] (:func:`combine_cells`).
    work : ndarray (2, nc, 3)
        Scratch.
    fb0 : ndarray (nb, 3)
        Constant boundary forces (static reactions) of the far-field nodes [N].
    ub, fff : ndarray (nb, 3)
        Outputs: displacement at ``t_n`` [m] and far-field force [N] of the far-field nodes.
    coef : tuple of ndarray
        The solver's boundary coefficient groups ``(bot_coef, yrow_coef, xend_coef)``.
    """
    bnodes, P_idx, P_w, PT_indptr, PT_indices, PT_w, slot, dinv, cells = op
    bot_coef, yrow_coef, xend_coef = coef
    for b in range(bnodes.size):
        n = bnodes[b]
        ub[b, 0] = u[0, n]
        ub[b, 1] = u[1, n]
        ub[b, 2] = u[2, n]
    _restrict(ub, PT_indptr, PT_indices, PT_w, work[0])
    _cell_forces(work[0], dinv, cells, mats, work[1])
    _prolong_to_slots(work[1], P_idx, P_w, slot, fb0, fff, bot_coef, yrow_coef, xend_coef)


@njit(cache=True)
def post_step(u, bnodes, fff, ub, ub_prev, work):
    """Work of the far-field forces over the step just taken, paired as the scheme's energies.

    ``work[0] += fff . (u_{n+1} - u_{n-1}) / 2`` (the mid-step velocity pairing of
    :func:`pavement.kernels.coef_update`), then ``ub_prev <- ub`` (``u_n``); arrays (nb, 3).
    """
    w = 0.0
    for b in range(bnodes.size):
        n = bnodes[b]
        for c in range(3):
            w += fff[b, c] * (u[c, n] - ub_prev[b, c])
            ub_prev[b, c] = ub[b, c]
    work[0] += 0.5 * w


@njit(cache=True)
def centroid_x(xy, forces, fallback):
    """Force-weighted mean ``x`` [m] of contact points ``xy`` (n, 2) (forces < 0 count as 0); ``fallback`` if none."""
    sw = 0.0
    sx = 0.0
    for i in range(forces.size):
        w = forces[i] if forces[i] > 0.0 else 0.0
        sw += w
        sx += w * xy[i, 0]
    return sx / sw if sw > 0.0 else fallback
