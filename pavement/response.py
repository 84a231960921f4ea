"""Response recovery: displacements, strains and stresses anywhere in the layered brick mesh.

Build a :class:`ProbeSet` once for a set of points (element index plus a
precomputed 6 x 24 strain operator per point); every output step then costs a
gather and a small mat-vec per point::

    >>> import numpy as np
    >>> from pavement.mesh import preset_mesh
    >>> from pavement.materials import table1_layers
    >>> mesh = preset_mesh("tiny")
    >>> probes = ProbeSet(mesh, table1_layers(), [[1.0, 0.0, 0.0], [1.0, 0.0, -0.15]], layer=[0, 1])
    >>> u = np.zeros((3,) + mesh.node_shape)
    >>> probes.strain(u).shape, probes.stress(u).shape, probes.displacement(u).shape
    ((2, 6), (2, 6), (2, 3))

Conventions
-----------
* Voigt order ``xx, yy, zz, yz, xz, xy``; tension positive.
* **Strains are output with TENSOR shear components** ``e_yz = gamma_yz / 2``
  (as :mod:`pavement.layered_elastic` does), although the element works with
  engineering shear internally. Stresses are plain Cauchy stresses [Pa].
* The strain is the element's own strain field (:func:`pavement.element.brick_strain`),
  including the statically condensed incompatible bubble strains of the
  default ``"incompatible"`` formulation; it is discontinuous across element
  faces (and across layer interfaces, where stresses and strains really jump).
  Displacements are the trilinear interpolation of the nodal values (the
  bubble displacements, zero at the nodes, are left out).
* In a viscoelastic layer (Prony terms, :mod:`pavement.viscoelastic`) the
  stress of a dynamic state also depends on the Maxwell branch histories:
  pass them (``ExplicitSolver.viscoelastic.Q``) to :meth:`ProbeSet.stress`.
  Strains and displacements need only ``u``.
* A point on an element face belongs, along x and y, to the element on the
  larger-coordinate side (the last element for the last node line); along z to
  the element *below* the face (the top slab for ``z = 0``), unless ``layer``
  asks for the element on the side of a given layer, e.g. ``z = -0.15`` with
  ``layer="base"`` (just inside the base) or ``layer="asphalt"`` (bottom of the
  asphalt).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pavement.element import RELAXED, MONOMIALS, constitutive_matrix
from pavement.materials import Layer, MaterialArrays, material_arrays, prony_table
from pavement.mesh import LayeredMesh
from pavement.static import axis_operators
from pavement.viscoelastic import viscoelastic_slabs

__all__ = ["QUANTITIES", "PlaneField", "ProbeSet", "plane_field", "plane_probes"]

#: component names accepted by :func:`plane_field`
QUANTITIES = {
    "displacement": ("ux", "uy", "uz"),
    "strain": ("exx", "eyy", "ezz", "eyz", "exz", "exy"),
    "stress": ("sxx", "syy", "szz", "syz", "sxz", "sxy"),
}


def _materials(layers, analysis: str) -> MaterialArrays:
    if isinstance(layers, MaterialArrays):
        return layers
    if analysis not in ("static", "dynamic"):
        raise ValueError(f"analysis={analysis!r} must be 'static' or 'dynamic'")
    return material_arrays(list(layers), analysis)


def _condensers(lam: float, mu: float, formulation: str) -> NDArray[np.float64]:
    """(7, 6, 6) maps from the compatible to the actual monomial strain (engineering shear)."""
    R = np.repeat(np.eye(6)[None], 7, axis=0)
    if formulation == "incompatible":
        D = constitutive_matrix(lam, mu)
        for m, rel in RELAXED.items():
            rel = list(rel)
            keep = [i for i in range(6) if i not in rel]
            Rm = np.zeros((6, 6))
            Rm[keep, keep] = 1.0
            Rm[np.ix_(rel, keep)] = -np.linalg.solve(D[np.ix_(rel, rel)], D[np.ix_(rel, keep)])
            R[m] = Rm
    elif formulation != "full":
        raise ValueError(f"formulation={formulation!r} must be 'incompatible' or 'full'")
    return R


def _layer_index(mesh: LayeredMesh, layer) -> int:
    if isinstance(layer, str):
        if layer not in mesh.layer_names:
            raise ValueError(f"layer={layer!r} not in mesh.layer_names {mesh.layer_names}")
        return mesh.layer_names.index(layer)
    li = int(layer)
    if li not in {int(v) for v in np.unique(mesh.slab_layer)}:
        raise ValueError(f"layer={layer!r} is not in this mesh (slab layers {sorted(set(mesh.slab_layer.tolist()))})")
    return li


def _locate_axis(grid: NDArray, v: NDArray, name: str) -> NDArray[np.int64]:
    tol = 1e-9 * max(1.0, float(grid[-1] - grid[0]))
    bad = (v < grid[0] - tol) | (v > grid[-1] + tol)
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"probe point {i}: {name}={v[i]!r} m lies outside the mesh [{grid[0]!r}, {grid[-1]!r}]")
    e = np.searchsorted(grid, v, side="right") - 1
    return np.clip(e, 0, grid.size - 2)


class ProbeSet:
    """Response probes at fixed points.

    Parameters
    ----------
    mesh : LayeredMesh
    layers : sequence of Layer or MaterialArrays
        Materials indexed by ``mesh.slab_layer`` (used for the stresses and the bubble strains).
    points : array_like (n, 3)
        Probe coordinates ``x, y, z`` [m] inside the mesh.
    layer : int, str, sequence or None
        Per point (or for all) the layer whose element is taken when the point lies on a layer
        interface or slab face; ``None`` = the element below (see the module docstring).
        A point that does not touch the requested layer raises ``ValueError``.
    analysis : {"static", "dynamic"}
        Modulus set used for the stresses. With ``"dynamic"``, probes in
        viscoelastic layers use the instantaneous modulus on the displacement
        and the branch histories (:meth:`stress`).
    formulation : {"incompatible", "full"}

    Attributes
    ----------
    element : ndarray (n, 3)
        Element indices ``(i, j, k)`` of each probe.
    natural : ndarray (n, 3)
        Natural coordinates ``(xi, eta, zeta)`` in [-1, 1].
    """

    def __init__(
        self,
        mesh: LayeredMesh,
        layers: Sequence[Layer] | MaterialArrays,
        points: NDArray,
        *,
        layer=None,
        analysis: str = "static",
        formulation: str = "incompatible",
    ) -> None:
        P = np.asarray(points, dtype=float)
        if P.ndim == 1:
            P = P[None]
        if P.ndim != 2 or P.shape[1] != 3:
            raise ValueError(f"points must have shape (n, 3), got {P.shape}")
        n = P.shape[0]
        self.mesh = mesh
        self.points = P
        mat = _materials(layers, analysis)
        if mesh.slab_layer.max() >= mat.lam.size:
            raise ValueError(f"mesh uses layer {int(mesh.slab_layer.max())} but only {mat.lam.size} layers were given")
        x, y, z = mesh.x, mesh.y, mesh.z
        ei = _locate_axis(x, P[:, 0], "x")
        ej = _locate_axis(y, P[:, 1], "y")
        _locate_axis(z, P[:, 2], "z")
        ek = np.clip(np.searchsorted(z, P[:, 2], side="left") - 1, 0, z.size - 2)
        if layer is not None:
            lay = [layer] * n if (isinstance(layer, (str, int, np.integer))) else list(layer)
            if len(lay) != n:
                raise ValueError(f"layer has {len(lay)} entries, expected {n} (one per point) or a single layer")
            tol = 1e-9 * max(1.0, mesh.depth)
            for q, lq in enumerate(lay):
                if lq is None:
                    continue
                li = _layer_index(mesh, lq)
                cand = np.nonzero((z[:-1] <= P[q, 2] + tol) & (z[1:] >= P[q, 2] - tol) & (mesh.slab_layer == li))[0]
                if cand.size == 0:
                    raise ValueError(f"probe point {q} (z={P[q, 2]!r} m) does not touch layer {lq!r}")
                ek[q] = cand[np.argmin(np.abs(cand - ek[q]))]
        self.element = np.stack([ei, ej, ek], axis=1)
        hx, hy, hz = mesh.dx[ei], mesh.dy[ej], mesh.dz[ek]
        xi = np.clip(2.0 * (P[:, 0] - x[ei]) / hx - 1.0, -1.0, 1.0)
        eta = np.clip(2.0 * (P[:, 1] - y[ej]) / hy - 1.0, -1.0, 1.0)
        zeta = np.clip(2.0 * (P[:, 2] - z[ek]) / hz - 1.0, -1.0, 1.0)
        self.natural = np.stack([xi, eta, zeta], axis=1)
        L = mesh.slab_layer[ek].astype(np.int64)
        self.layer = L
        self.lam = mat.lam[L]
        self.mu = mat.mu[L]

        # strain operator B (n, 6, 24) = sum_{m,d} val_m / h_d  R_m^L G[d, m]
        G = axis_operators()  # (3, 7, 6, 24)
        vals = np.empty((n, 7))
        for m, (pa, pb, pc) in enumerate(MONOMIALS):
            vals[:, m] = xi**pa * eta**pb * zeta**pc
        invh = np.stack([1.0 / hx, 1.0 / hy, 1.0 / hz], axis=1)
        coef = (vals[:, :, None] * invh[:, None, :]).reshape(n, 21)  # (m, d) pairs
        B = np.empty((n, 6, 24))
        for li in np.unique(L):
            R = _condensers(float(mat.lam[li]), float(mat.mu[li]), formulation)
            H = np.einsum("mij,dmjk->mdik", R, G).reshape(21, 6 * 24)
            sel = L == li
            B[sel] = (coef[sel] @ H).reshape(-1, 6, 24)
        self._B = B

        # gather indices into the component-major ravel of u and trilinear weights
        _, nny, nnx = mesh.node_shape
        N = mesh.n_nodes
        idx = np.empty((n, 24), dtype=np.int64)
        Nw = np.empty((n, 8))
        nodes = np.empty((n, 8), dtype=np.int64)
        for a in range(8):
            bx, by, bz = a & 1, (a >> 1) & 1, (a >> 2) & 1
            nodes[:, a] = ((ek + bz) * nny + (ej + by)) * nnx + (ei + bx)
            Nw[:, a] = 0.125 * (1 + (2 * bx - 1) * xi) * (1 + (2 * by - 1) * eta) * (1 + (2 * bz - 1) * zeta)
            for c in range(3):
                idx[:, 3 * a + c] = c * N + nodes[:, a]
        self._idx = idx
        self._nodes = nodes
        self._N = Nw

        # probes in viscoelastic layers (dynamic states): gather indices into the branch histories
        region = None
        if analysis == "dynamic" and not isinstance(layers, MaterialArrays):
            region = viscoelastic_slabs(mesh, list(layers))
        self._ve = None
        if region is not None:
            ka, kb = region
            _, g, g_inf = prony_table(list(layers))
            sel = np.nonzero(g[L].sum(axis=1) > 0)[0]
            if sel.size:
                npr = kb - ka + 1
                nreg = npr * nny * nnx
                # the element's nodes counted from the region's first plane, in the layout of _idx
                rn = nodes[sel] - ka * nny * nnx
                ridx = (np.arange(3)[None, None, :] * nreg + rn[:, :, None]).reshape(sel.size, 24)
                self._ve = (sel, g_inf[L[sel]], g[L[sel]], ridx, (g.shape[1], 3, npr, nny, nnx))

    def __len__(self) -> int:
        return self.points.shape[0]

    def _gather(self, u: NDArray) -> NDArray[np.float64]:
        u = np.asarray(u)
        if u.shape != (3,) + self.mesh.node_shape:
            raise ValueError(f"u has shape {u.shape}, expected {(3,) + self.mesh.node_shape}")
        return u.reshape(-1)[self._idx]

    def engineering_strain(self, u: NDArray) -> NDArray[np.float64]:
        """Strain with ENGINEERING shear ``gamma`` (n, 6), Voigt ``xx, yy, zz, yz, xz, xy``."""
        return np.einsum("nij,nj->ni", self._B, self._gather(u))

    def strain(self, u: NDArray) -> NDArray[np.float64]:
        """Strain (n, 6) with TENSOR shear (``e_yz = gamma_yz / 2``), tension positive.

        Parameters
        ----------
        u : ndarray (3, nnz, nny, nnx)
            Nodal displacement [m].
        """
        e = self.engineering_strain(u)
        e[:, 3:] *= 0.5
        return e

    @property
    def viscoelastic_points(self) -> NDArray[np.int64]:
        """Indices of the probes in viscoelastic layers (their stresses need the branch histories)."""
        return np.zeros(0, np.int64) if self._ve is None else self._ve[0]

    def stress(self, u: NDArray, branches: NDArray | None = None) -> NDArray[np.float64]:
        """Cauchy stress (n, 6) [Pa], Voigt ``xx, yy, zz, yz, xz, xy``, tension positive.

        Parameters
        ----------
        u : ndarray (3, nnz, nny, nnx)
            Nodal displacement [m].
        branches : ndarray (m, 3, npr, nny, nnx), optional
            Maxwell branch histories of the viscoelastic region
            (``ExplicitSolver.viscoelastic.Q``); required when probes lie in
            viscoelastic layers of a dynamic state, where the stress is
            ``D(E) (g_inf eps(u) + sum_j g_j eps(q_j))``.
        """
        e = self.engineering_strain(u)
        if self._ve is not None:
            sel, ginf, g, ridx, shape = self._ve
            if branches is None:
                raise ValueError(f"probes {sel.tolist()} lie in viscoelastic layers: their stress needs the branch "
                                 "histories (pass branches=ExplicitSolver.viscoelastic.Q)")
            branches = np.asarray(branches)
            if branches.shape != shape:
                raise ValueError(f"branches has shape {branches.shape}, expected {shape}")
            Bq = self._B[sel]
            ew = ginf[:, None] * e[sel]
            flat = branches.reshape(shape[0], -1)
            for j in range(shape[0]):
                ew += g[:, j, None] * np.einsum("nij,nj->ni", Bq, flat[j][ridx])
            e[sel] = ew
        s = np.empty_like(e)
        tr = e[:, 0] + e[:, 1] + e[:, 2]
        lam = self.lam[:, None]
        mu = self.mu[:, None]
        s[:, :3] = lam * tr[:, None] + 2.0 * mu * e[:, :3]
        s[:, 3:] = mu * e[:, 3:]
        return s

    def displacement(self, u: NDArray) -> NDArray[np.float64]:
        """Trilinearly interpolated displacement (n, 3) [m]."""
        u = np.asarray(u)
        if u.shape != (3,) + self.mesh.node_shape:
            raise ValueError(f"u has shape {u.shape}, expected {(3,) + self.mesh.node_shape}")
        U = u.reshape(3, -1)
        return np.einsum("na,cna->nc", self._N, U[:, self._nodes])


@dataclass(frozen=True)
class PlaneField:
    """A quantity on a horizontal plane: ``values[c, j, i]`` at ``(x[i], y[j], z)``.

    ``components`` names the leading axis (e.g. ``("sxx", ..., "sxy")``).
    """

    x: NDArray[np.float64]
    y: NDArray[np.float64]
    z: float
    values: NDArray[np.float64]
    components: tuple[str, ...]

    def __getitem__(self, name: str) -> NDArray[np.float64]:
        """One component ``(ny, nx)`` by name."""
        if name not in self.components:
            raise ValueError(f"component {name!r} not in {self.components}")
        return self.values[self.components.index(name)]


def plane_probes(
    mesh: LayeredMesh,
    layers: Sequence[Layer] | MaterialArrays,
    z: float,
    *,
    layer=None,
    at: str = "centres",
    analysis: str = "static",
    formulation: str = "incompatible",
) -> tuple[ProbeSet, NDArray, NDArray]:
    """A :class:`ProbeSet` on the plane ``z`` (reuse it for every snapshot).

    Parameters
    ----------
    z : float
        Plane height [m] (<= 0).
    at : {"centres", "nodes"}
        Grid of element centres (values are single-element, no averaging) or node lines (each
        value from the element on the larger-coordinate side).
    layer, analysis, formulation
        As for :class:`ProbeSet`.

    Returns
    -------
    probes, xg, yg
        ``len(probes) == yg.size * xg.size``, points ordered with x fastest.
    """
    if at == "centres":
        xg = 0.5 * (mesh.x[1:] + mesh.x[:-1])
        yg = 0.5 * (mesh.y[1:] + mesh.y[:-1])
    elif at == "nodes":
        xg, yg = mesh.x.copy(), mesh.y.copy()
    else:
        raise ValueError(f"at={at!r} must be 'centres' or 'nodes'")
    Y, X = np.meshgrid(yg, xg, indexing="ij")
    pts = np.stack([X.ravel(), Y.ravel(), np.full(X.size, float(z))], axis=1)
    return ProbeSet(mesh, layers, pts, layer=layer, analysis=analysis, formulation=formulation), xg, yg


def plane_field(
    mesh: LayeredMesh,
    layers: Sequence[Layer] | MaterialArrays,
    u: NDArray,
    z: float,
    quantity: str = "stress",
    *,
    layer=None,
    at: str = "centres",
    analysis: str = "static",
    formulation: str = "incompatible",
) -> PlaneField:
    """Snapshot of a quantity on the horizontal plane ``z``.

    Parameters
    ----------
    u : ndarray (3, nnz, nny, nnx)
        Nodal displacement [m].
    quantity : str
        ``"displacement"``, ``"strain"`` (tensor shear), ``"stress"``, or one component
        (``"uz"``, ``"exx"``, ``"szz"``, ... see :data:`QUANTITIES`).
    Other parameters as for :func:`plane_probes`.

    Returns
    -------
    PlaneField
    """
    group = None
    comp = None
    if quantity in QUANTITIES:
        group = quantity
    else:
        for g, names in QUANTITIES.items():
            if quantity in names:
                group, comp = g, quantity
        if group is None:
            allowed = list(QUANTITIES) + [c for v in QUANTITIES.values() for c in v]
            raise ValueError(f"quantity={quantity!r} unknown; choose one of {allowed}")
    probes, xg, yg = plane_probes(mesh, layers, z, layer=layer, at=at, analysis=analysis, formulation=formulation)
    vals = getattr(probes, group)(u)  # (n, ncomp)
    names = QUANTITIES[group]
    vals = vals.T.reshape(len(names), yg.size, xg.size)
    if comp is not None:
        c = names.index(comp)
        vals = vals[c: c + 1]
        names = (comp,)
    return PlaneField(x=xg, y=yg, z=float(z), values=vals, components=tuple(names))
