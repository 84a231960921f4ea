"""Implicit static solution of the layered brick mesh.

Solves ``K u = f_ext`` on a :class:`~pavement.mesh.LayeredMesh` with the brick
element of :mod:`pavement.element` (incompatible modes by default) and returns
the displacement and the support reactions. The static state is the initial
state (hand-over) of a dynamic explicit run.

Workflow::

    >>> from pavement.mesh import preset_mesh
    >>> from pavement.materials import table1_layers
    >>> import numpy as np
    >>> mesh = preset_mesh("tiny")
    >>> f = np.zeros((3,) + mesh.node_shape)
    >>> f[2, -1, 2, 8] = -1e4                       # 10 kN down on one surface node
    >>> res = solve_static(mesh, table1_layers(), f)
    >>> bool(res.u[2, -1, 2, 8] < 0)
    True
    >>> bool(abs(res.reactions[2].sum() - 1e4) < 1e-6 * 1e4)   # reactions balance the load
    True

Several loads on the same mesh and materials (the coupled static iteration): set up once with
:class:`StaticSolver`, which keeps the stiffness and the LU factors / AMG hierarchy::

    >>> solver = StaticSolver(mesh, table1_layers())
    >>> r1 = solver.solve(f)
    >>> r2 = solver.solve(2 * f, x0=r1.u)            # x0: warm start of CG (ignored by direct)
    >>> bool(np.allclose(r2.u, 2 * r1.u, rtol=0, atol=1e-9 * abs(r1.u).max()))
    True

Degrees of freedom
------------------
The public ordering (``assemble_stiffness``, ``f_ext``, ``u``) is the ravel of
``(3, nnz, nny, nnx)``: ``dof = c * n_nodes + node`` with
``node = (k * nny + j) * nnx + i`` (component-major, x fastest), the layout of
every nodal field in the package. Internally the solver works node-major
(``dof = 3 * node + c``, 3x3 blocks, scipy BSR), which is what block AMG wants;
:func:`assemble_stiffness` converts.

Assembly
--------
On a tensor-product mesh the element stiffness of brick ``(i, j, k)`` is::

    K_e = sum_{d <= e}  c_de(h) * A_de[layer(k)],
    c_xx = hy hz / hx,  c_yy = hx hz / hy,  c_zz = hx hy / hz,  c_xy = hz,  c_xz = hy,  c_yz = hx

where the six 24x24 matrices ``A_de = sum_m w_m G_md^T D_m G_me (+ transpose
for d != e)`` per layer come from splitting the element's strain operator
``S_m = sum_d G_md / h_d`` by axis (exact; :func:`pavement.element.brick_stiffness`
is the reference). A numba kernel builds every node's 3x3 block row of the
27-point stencil straight into the BSR arrays (no COO triplets): the sparsity
pattern is known in advance, so memory is the matrix itself
(~ 27 * 9 * 12 bytes = 2.9 kB per node).

Boundary conditions
-------------------
Homogeneous Dirichlet constraints (named sets, see :func:`boundary_mask`) are
imposed symmetrically: constrained rows and columns are zeroed and the
diagonal entry kept, with zero right-hand side. Reactions are
``R = K_full u - f_ext`` at the constrained dofs (the force the supports exert
on the pavement; zero elsewhere).

Solvers
-------
``method="direct"``: SuperLU (scipy ``splu``) with a geometric nested-dissection
order of the grid (:func:`nested_dissection`) and diagonal pivoting; insensitive
to element shape, but its time and memory grow like n^2 and n^(4/3)
(65 000 dofs: 18 s, 1.1 GB of factors). ``method="amg-cg"``: conjugate gradients
preconditioned by a symmetric V(1,1) cycle on pyamg's smoothed-aggregation
hierarchy (built on the BSR matrix, block size 3, strength theta = 0, the six
rigid-body modes as near-null space, zeroed at constrained dofs). The cycle
itself is ours (numba): symmetric block Gauss-Seidel, on the fine level in the
8-colour parity order of the grid (parallel, race free, the same iterates
for any thread count; on this shared 2-core machine 1.8x faster than a
sequential sweep when idle and 2.6x slower when loaded: ``pavement.amg.FINE_SMOOTHER``
selects the sequential one or a timing-based choice, which is not
reproducible between processes), lexicographic below, exact coarsest solve; CG's vector operations are numba kernels too, because BLAS
threads spinning between calls slowed numba's threads 3-fold on 2 cores.
Iterations grow with the element aspect ratio of the tensor-product grading
(measured to rtol 1e-8: Model 1 preset 59-71, the 1e6-element Model 2 preset
41, graded deep validation boxes with aspect ratios up to ~60: ~500).
``method="auto"`` picks ``direct`` up to :data:`DIRECT_MAX_DOFS` dofs, and for
strongly anisotropic meshes of moderate size (see :func:`solve_static`).

Setup reuse
-----------
:class:`StaticSolver` keeps the assembled stiffness and the LU factors or the
AMG hierarchy (with the fine-level sweep order picked at its setup) for any
number of loads, and starts CG from a given ``x0``; :func:`solve_static` is a
one-shot wrapper around it. In the coupled static start of a run (three
solves whose contact forces change by ~1e-4) this saves two setups and, with
the previous solution as ``x0``, most iterations of the last two solves
(Model 1: 67, 27 and 2 iterations instead of 3 x 67).
"""

from __future__ import annotations

import logging
import resource
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from pavement import amg, runtime
from pavement.amg import AmgLevel, VCycle, pcg
from pavement.element import MONOMIAL_WEIGHTS, monomial_constitutive, strain_operators
from pavement.farfield import FarField, add_block_diagonal, add_to_bsr
from pavement.farfield import far_field as build_far_field
from pavement.materials import Layer, MaterialArrays, material_arrays
from pavement.mesh import LayeredMesh
from pavement.static_kernels import assemble_bsr_kernel, bsr_to_cm_csr_kernel, row_products_kernel

__all__ = [
    "BOUNDARIES",
    "DIRECT_MAX_DOFS",
    "StaticResult",
    "StaticSolver",
    "assemble_bsr",
    "assemble_stiffness",
    "axis_matrices",
    "boundary_mask",
    "estimate_memory",
    "max_aspect_ratio",
    "nested_dissection",
    "rigid_body_modes",
    "solve_static",
    "to_component_major",
    "to_node_major",
]

logger = logging.getLogger(__name__)

#: named boundary condition sets (see :func:`boundary_mask`)
BOUNDARIES = ("farfield", "table2", "table2_roller", "bottom_fixed_only", "none")
#: ``method="auto"`` uses the direct solver up to this many dofs (measured crossover, see module doc)
DIRECT_MAX_DOFS = 8_000
#: ... and also up to ANISOTROPIC_DIRECT_MAX_DOFS dofs when the largest element aspect ratio exceeds
#: ANISOTROPIC_ASPECT (AMG-CG iterations grow with it: 131 784 dofs at aspect 300 took 1667
#: iterations / 405 s against 71 s direct; Model 1, aspect 24, takes 59 iterations / 10 s)
ANISOTROPIC_ASPECT = 40.0
ANISOTROPIC_DIRECT_MAX_DOFS = 200_000


_PAIRS = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))  # order of the six axis matrices


# --------------------------------------------------------------------------------------------------
# element matrices split by axis
# --------------------------------------------------------------------------------------------------
def axis_operators() -> NDArray[np.float64]:
    """``G`` (3, 7, 6, 24): per-axis parts of the strain operator, ``S_m = sum_d G[d, m] / h_d``."""
    G = np.zeros((3, 7, 6, 24))
    with np.errstate(divide="ignore"):
        for d in range(3):
            h = [np.inf, np.inf, np.inf]
            h[d] = 1.0
            G[d] = strain_operators(*h)
    return G


def axis_matrices(lam: NDArray, mu: NDArray, formulation: str = "incompatible") -> NDArray[np.float64]:
    """The six per-layer 24x24 matrices ``A[L, p]`` with ``K_e = sum_p c_p(h) A[L, p]``.

    Parameters
    ----------
    lam, mu : array_like (n_layers,)
        Lamé parameters [Pa].
    formulation : {"incompatible", "full"}
        Element formulation (see :mod:`pavement.element`).

    Returns
    -------
    ndarray (n_layers, 6, 24, 24)
        Pair order ``xx, yy, zz, xy, xz, yz``; coefficients ``c = (hy hz/hx, hx hz/hy,
        hx hy/hz, hz, hy, hx)`` [m] give the stiffness [N/m]. Element dofs node-major.
    """
    lam = np.atleast_1d(np.asarray(lam, dtype=float))
    mu = np.atleast_1d(np.asarray(mu, dtype=float))
    G = axis_operators()
    out = np.zeros((lam.size, 6, 24, 24))
    for L in range(lam.size):
        Dm = monomial_constitutive(float(lam[L]), float(mu[L]), formulation)
        for p, (d, e) in enumerate(_PAIRS):
            A = np.zeros((24, 24))
            for m in range(7):
                A += MONOMIAL_WEIGHTS[m] * G[d, m].T @ Dm[m] @ G[e, m]
            out[L, p] = A if d == e else A + A.T
    return out


# --------------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------------
def _materials(mesh: LayeredMesh, layers: Sequence[Layer] | MaterialArrays, analysis: str) -> MaterialArrays:
    if isinstance(layers, MaterialArrays):
        mat = layers
    else:
        if analysis not in ("static", "dynamic"):
            raise ValueError(f"analysis={analysis!r} must be 'static' or 'dynamic'")
        mat = material_arrays(list(layers), analysis)
    nL = mat.lam.size
    if mesh.slab_layer.min() < 0 or mesh.slab_layer.max() >= nL:
        raise ValueError(
            f"mesh.slab_layer uses layer indices {int(mesh.slab_layer.min())}..{int(mesh.slab_layer.max())} "
            f"but only {nL} layers were given"
        )
    return mat


def _row_degrees(n: int) -> NDArray[np.int64]:
    d = np.full(n, 3, dtype=np.int64)
    d[0] -= 1
    d[-1] -= 1
    return d


def _bsr_indptr(mesh: LayeredMesh) -> NDArray:
    nnz_, nny, nnx = mesh.node_shape
    deg = (_row_degrees(nnz_)[:, None, None] * _row_degrees(nny)[None, :, None] * _row_degrees(nnx)[None, None, :]).ravel()
    indptr = np.zeros(deg.size + 1, dtype=np.int64)
    np.cumsum(deg, out=indptr[1:])
    return indptr


def _index_dtype(n: int):
    return np.int32 if n < 2**31 - 1 else np.int64


def to_node_major(f: NDArray) -> NDArray[np.float64]:
    """Component-major ``(3, nnz, nny, nnx)`` (or its ravel) -> node-major flat ``(3 n_nodes,)``."""
    f = np.asarray(f, dtype=float).reshape(3, -1)
    return np.ascontiguousarray(f.T).ravel()


def to_component_major(v: NDArray, node_shape: tuple[int, int, int]) -> NDArray[np.float64]:
    """Node-major flat ``(3 n_nodes,)`` -> component-major ``(3, nnz, nny, nnx)``."""
    return np.ascontiguousarray(np.asarray(v).reshape(-1, 3).T).reshape((3,) + tuple(node_shape))


def boundary_mask(mesh: LayeredMesh, boundary: str | NDArray = "table2") -> NDArray[np.bool_]:
    """Constrained dofs ``(3, nnz, nny, nnx)`` (True = displacement fixed to zero).

    Parameters
    ----------
    mesh : LayeredMesh
    boundary : str or ndarray
        ``"table2"`` (default): bottom face fully fixed (``u_x = u_y = u_z = 0``); x-faces
        ``u_x = 0``, y-faces ``u_y = 0`` (rollers). Table 2 of the paper says "vertical
        displacements are fixed" at the bottom; with the rollers on the sides the two differ only
        near the bottom corners, and a fully fixed bottom is the usual reading of a truncated
        stiff foundation, hence the default (as the lead's brief asks).
        ``"table2_roller"``: the literal Table 2: bottom ``u_z = 0`` only, rollers on the sides.
        ``"bottom_fixed_only"``: bottom fully fixed, sides free.
        ``"farfield"``: no constraint: the infinite elements of :mod:`pavement.farfield` on the
        bottom and the four sides carry the box (the layered half-space).
        ``"none"``: no constraint (singular; only for assembling).
        A boolean array of shape ``(3, nnz, nny, nnx)`` is used as given.

    Returns
    -------
    ndarray of bool (3, nnz, nny, nnx)
    """
    shape = (3,) + mesh.node_shape
    if not isinstance(boundary, str):
        m = np.asarray(boundary, dtype=bool)
        if m.shape != shape:
            raise ValueError(f"boundary mask has shape {m.shape}, expected {shape}")
        return m
    if boundary not in BOUNDARIES:
        raise ValueError(f"boundary={boundary!r} unknown; choose one of {BOUNDARIES} or pass a mask {shape}")
    m = np.zeros(shape, dtype=bool)
    if boundary in ("table2", "bottom_fixed_only"):
        m[:, 0] = True
    if boundary == "table2_roller":
        m[2, 0] = True
    if boundary in ("table2", "table2_roller"):
        m[0, :, :, 0] = m[0, :, :, -1] = True
        m[1, :, 0, :] = m[1, :, -1, :] = True
    return m


def rigid_body_modes(mesh: LayeredMesh) -> NDArray[np.float64]:
    """The six rigid-body modes, node-major ``(3 n_nodes, 6)`` (3 translations, 3 rotations)."""
    Z, Y, X = np.meshgrid(mesh.z, mesh.y, mesh.x, indexing="ij")
    X = (X - X.mean()).ravel()
    Y = (Y - Y.mean()).ravel()
    Z = (Z - Z.mean()).ravel()
    n = X.size
    B = np.zeros((n, 3, 6))
    B[:, 0, 0] = B[:, 1, 1] = B[:, 2, 2] = 1.0
    B[:, 1, 3], B[:, 2, 3] = -Z, Y  # rotation about x
    B[:, 0, 4], B[:, 2, 4] = Z, -X  # about y
    B[:, 0, 5], B[:, 1, 5] = -Y, X  # about z
    return B.reshape(3 * n, 6)


def nested_dissection(node_shape: tuple[int, int, int], leaf: int = 64) -> NDArray[np.int64]:
    """Geometric nested-dissection order of the nodes of a structured grid.

    Recursively splits the index box across its longest side by a one-node-thick plane; the
    two halves come first, the separator last. With symmetric diagonal pivoting this keeps the
    LU fill of the 27-point stencil near the 3-D optimum O(n^(4/3)) (measured: 2.5x less fill
    and time than SuperLU's MMD on our meshes).

    Returns
    -------
    ndarray of int (n_nodes,)
        ``order[q]`` = node index eliminated q-th.
    """
    idx = np.arange(int(np.prod(node_shape)), dtype=np.int64).reshape(node_shape)
    out: list[NDArray] = []
    stack = [(idx, 0)]
    # iterative post-order: (box, state) with state 0 = split, 1 = emit separator
    while stack:
        box, sep = stack.pop()
        if sep is not None and not isinstance(sep, int):
            out.append(sep)
            continue
        if box.size <= leaf:
            out.append(box.ravel())
            continue
        ax = int(np.argmax(box.shape))
        mid = box.shape[ax] // 2
        sl = [slice(None)] * 3
        sl[ax] = slice(0, mid)
        left = box[tuple(sl)]
        sl[ax] = slice(mid + 1, None)
        right = box[tuple(sl)]
        sl[ax] = slice(mid, mid + 1)
        s = box[tuple(sl)].ravel()
        stack.append((None, s))
        if right.size:
            stack.append((right, 0))
        if left.size:
            stack.append((left, 0))
    return np.concatenate(out)


def max_aspect_ratio(mesh: LayeredMesh) -> float:
    """Largest edge ratio ``max(h) / min(h)`` over the bricks of the tensor-product mesh."""
    dx, dy, dz = mesh.dx, mesh.dy, mesh.dz
    # for each pair of axes the extreme ratio is attained by independent extremes
    r = max(dx.max() / dy.min(), dy.max() / dx.min(), dx.max() / dz.min(), dz.max() / dx.min(),
            dy.max() / dz.min(), dz.max() / dy.min())
    return float(max(r, 1.0))


def estimate_memory(mesh: LayeredMesh, method: str) -> int:
    """Estimated peak memory [bytes] of :func:`solve_static` with ``method`` (``direct``/``amg-cg``).

    BSR matrix: 76 bytes per 3x3 block. ``direct`` adds two CSR/CSC copies (12 bytes per entry)
    and the SuperLU factors, about ``40 n_dofs^(4/3)`` entries with the nested dissection order
    (measured 37 n^(4/3) at 65 000 and at 131 784 dofs), counted at 20 bytes per entry (measured
    peak RSS 5.5 GiB at 131 784 dofs, estimate 5.3 GiB). ``amg-cg`` adds the
    smoothed-aggregation hierarchy and its setup temporaries, measured at about 2.6x the fine
    matrix, plus CG vectors (1e6 elements: estimate 7.7 GiB, measured peak RSS 7.0 GiB).
    """
    indptr = _bsr_indptr(mesh)
    nnzb = int(indptr[-1])
    n = 3 * mesh.n_nodes
    mat = 76 * nnzb
    if method == "direct":
        fill = 20.0 * 40.0 * n ** (4.0 / 3.0)
        return int(mat + 2 * 12 * 9 * nnzb + fill)
    return int(mat * 3.6 + 20 * 8 * n)


# --------------------------------------------------------------------------------------------------
# assembly
# --------------------------------------------------------------------------------------------------
def assemble_bsr(
    mesh: LayeredMesh,
    layers: Sequence[Layer] | MaterialArrays,
    analysis: str = "static",
    formulation: str = "incompatible",
    fixed: NDArray | None = None,
) -> sp.bsr_matrix:
    """Global stiffness as a node-major BSR matrix (3x3 blocks) [N/m].

    Parameters
    ----------
    mesh : LayeredMesh
    layers : sequence of Layer or MaterialArrays
        Materials indexed by ``mesh.slab_layer``.
    analysis : {"static", "dynamic"}
        Which modulus (``E_static`` or ``E``); ignored for MaterialArrays.
    formulation : {"incompatible", "full"}
    fixed : ndarray of bool (3, nnz, nny, nnx), optional
        Constrained dofs: their rows and columns are zeroed, diagonal kept.

    Returns
    -------
    scipy.sparse.bsr_matrix (3 n_nodes, 3 n_nodes)
        ``dof = 3 * node + c``.
    """
    mat = _materials(mesh, layers, analysis)
    A6 = axis_matrices(mat.lam, mat.mu, formulation)
    indptr = _bsr_indptr(mesh)
    nnzb = int(indptr[-1])
    N = mesh.n_nodes
    fx = np.zeros((N, 3), dtype=np.uint8)
    if fixed is not None:
        fx[:] = np.asarray(fixed, dtype=bool).reshape(3, N).T
    indices = np.empty(nnzb, dtype=np.int64)
    data = np.empty((nnzb, 3, 3))
    assemble_bsr_kernel(mesh.x, mesh.y, mesh.z, mesh.slab_layer.astype(np.int64), A6, fx, indptr, indices, data)
    it = _index_dtype(max(nnzb, N))
    return sp.bsr_matrix((data, indices.astype(it), indptr.astype(it)), shape=(3 * N, 3 * N))


def assemble_stiffness(
    mesh: LayeredMesh,
    layers: Sequence[Layer] | MaterialArrays,
    analysis: str = "static",
    formulation: str = "incompatible",
) -> sp.csr_matrix:
    """Global stiffness [N/m] as CSR in the package's component-major dof order, no constraints.

    ``dof = c * n_nodes + (k * nny + j) * nnx + i``; rows have sorted column indices.
    See :func:`assemble_bsr` for the parameters.
    """
    K = assemble_bsr(mesh, layers, analysis, formulation)
    N = mesh.n_nodes
    bindptr = K.indptr.astype(np.int64)
    deg = np.diff(bindptr)
    rowlen = np.tile(3 * deg, 3)
    indptr = np.zeros(3 * N + 1, dtype=np.int64)
    np.cumsum(rowlen, out=indptr[1:])
    nnz = int(indptr[-1])
    indices = np.empty(nnz, dtype=np.int64)
    data = np.empty(nnz)
    bsr_to_cm_csr_kernel(bindptr, K.indices.astype(np.int64), K.data, N, indptr, indices, data)
    it = _index_dtype(max(nnz, 3 * N))
    return sp.csr_matrix((data, indices.astype(it), indptr.astype(it)), shape=(3 * N, 3 * N))


# --------------------------------------------------------------------------------------------------
# solve
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class StaticResult:
    """Result of :func:`solve_static` and :meth:`StaticSolver.solve`.

    Attributes
    ----------
    u : ndarray (3, nnz, nny, nnx)
        Nodal displacement [m].
    reactions : ndarray (3, nnz, nny, nnx)
        Support reactions [N]: force the constraints exert on the pavement (non-zero only at
        constrained dofs); ``reactions + f_ext`` sums to zero over the mesh.
    info : dict
        ``method``, ``n_dofs``, ``n_free``, ``iterations``, ``residual`` (relative true residual
        ``|f - K u| / |f|`` on free dofs), ``t_assemble``, ``t_setup``, ``t_solve``, ``t_total``
        [s], ``mem_estimate`` and ``peak_rss`` [bytes], ``boundary``, ``analysis``, ``formulation``,
        ``max_aspect_ratio``, ``reused`` (an earlier solve of the same :class:`StaticSolver` paid
        assembly and setup) and ``warm_start`` (CG started from a given ``x0``).
    """

    u: NDArray[np.float64]
    reactions: NDArray[np.float64]
    info: dict = field(default_factory=dict)


def _as_force(mesh: LayeredMesh, f_ext: NDArray) -> NDArray[np.float64]:
    f = np.asarray(f_ext, dtype=float)
    shape = (3,) + mesh.node_shape
    if f.shape == shape:
        return f
    if f.shape == mesh.node_shape[1:]:
        full = np.zeros(shape)
        full[2, -1] = f
        return full
    raise ValueError(f"f_ext has shape {f.shape}; expected {shape} or surface vertical forces {mesh.node_shape[1:]}")


class StaticSolver:
    """Static solver of one mesh, material set and constraint set, reusable for many loads.

    The constructor checks the memory estimate and assembles the constrained stiffness once; the
    first :meth:`solve` with a non-zero load (or :meth:`setup`) builds the AMG hierarchy or the
    sparse LU factors, which later solves reuse. The coupled static iteration of
    :meth:`cosim.master.Coupling.static_equilibrium` solves the same pavement for ~3 surface loads
    that differ by ~1e-4: on Model 1 the reused setup and the warm starts (67, 27 and 2 CG
    iterations instead of 3 x 67) make that start 2.2-2.4x faster, e.g. 41 s -> 17 s
    (``benchmarks/bench_static.py --reuse``).

    Parameters
    ----------
    mesh : LayeredMesh
    layers : sequence of Layer or MaterialArrays
        Materials indexed by ``mesh.slab_layer`` (e.g. :func:`pavement.materials.table1_layers`).
    boundary : str or ndarray
        Constraint set, see :func:`boundary_mask` (default ``"table2"``).
    analysis : {"static", "dynamic"}
        Modulus used: ``E_static`` (Table 1 compressive modulus, default) or ``E``.
    formulation : {"incompatible", "full"}
    method : {"auto", "direct", "amg-cg"}
        ``auto``: direct up to :data:`DIRECT_MAX_DOFS` dofs, and up to
        :data:`ANISOTROPIC_DIRECT_MAX_DOFS` when the largest element aspect ratio exceeds
        :data:`ANISOTROPIC_ASPECT` and the factors fit in half the available memory;
        AMG-preconditioned CG otherwise. The choice is in :attr:`method`.
    rtol : float
        Relative residual ``|f - K u| / |f|`` for ``amg-cg`` (default 1e-8).
    maxiter : int
        CG iteration limit; exceeding it raises ``RuntimeError``.
    check_memory : bool
        Refuse (``MemoryError``) when the estimate exceeds 90 % of MemAvailable.
    pole : (float, float), optional
        Pole of the infinite elements (``boundary="farfield"``), see :func:`pavement.farfield.far_field`.
    far_field : FarField, optional
        Infinite elements to add (e.g. on some faces only, with symmetry constraints in ``boundary``);
        ``boundary="farfield"`` builds the default one (all five faces, no constraint).
    far_field_operator : callable, optional
        ``op(ub (nb, 3)) -> K ub (nb, 3)`` [N] on the far-field nodes (``far_field.boundary_nodes()``,
        node-major): replaces the exact infinite elements in the operator, e.g. the coarse far field
        of an explicit run (:meth:`pavement.explicit.ExplicitSolver.far_field_operator`), so that the
        static start is the equilibrium of the dynamic model. Solved by CG preconditioned by the
        AMG hierarchy or the LU factors of the exact one.

    Attributes
    ----------
    method : str
        ``"direct"`` or ``"amg-cg"``.
    t_assemble, t_setup : float
        Wall time [s] of the assembly (constructor) and of the factorization / AMG setup (0 until
        it ran).
    n_solves : int
        Number of :meth:`solve` calls so far.

    Notes
    -----
    The solver keeps the stiffness and the hierarchy (``amg-cg``, about 3.6x the fine matrix) or
    the LU factors (``direct``, see :func:`estimate_memory`) until it is garbage collected; drop
    it when the solves are done.

    Examples
    --------
    >>> from pavement.mesh import preset_mesh
    >>> from pavement.materials import table1_layers
    >>> mesh = preset_mesh("tiny")
    >>> solver = StaticSolver(mesh, table1_layers())
    >>> f = np.zeros(mesh.node_shape[1:])
    >>> f[2, 8] = -1e4                                   # vertical force on one surface node [N]
    >>> r1 = solver.solve(f)
    >>> r2 = solver.solve(1.1 * f, x0=r1.u)              # same setup, warm start (CG only)
    >>> bool(np.allclose(r2.u, 1.1 * r1.u, rtol=1e-6, atol=1e-6 * abs(r1.u).max()))
    True
    """

    def __init__(
        self,
        mesh: LayeredMesh,
        layers: Sequence[Layer] | MaterialArrays,
        *,
        boundary: str | NDArray = "table2",
        analysis: str = "static",
        formulation: str = "incompatible",
        method: str = "auto",
        rtol: float = 1e-8,
        maxiter: int = 2000,
        check_memory: bool = True,
        pole: tuple[float, float] | None = None,
        far_field: FarField | None = None,
        far_field_operator: Callable | None = None,
    ) -> None:
        t0 = time.perf_counter()
        if method not in ("auto", "direct", "amg-cg"):
            raise ValueError(f"method={method!r} must be 'auto', 'direct' or 'amg-cg'")
        if not (0 < rtol < 1):
            raise ValueError(f"rtol={rtol!r} must be in (0, 1)")
        mask = boundary_mask(mesh, boundary)
        if isinstance(boundary, str) and boundary == "none":
            raise ValueError("boundary='none' leaves the stiffness singular; choose a constraint set")
        N = mesh.n_nodes
        n = 3 * N
        avail = runtime.available_memory()
        aspect = max_aspect_ratio(mesh)
        if method == "auto":
            if n <= DIRECT_MAX_DOFS or aspect > ANISOTROPIC_ASPECT and n <= ANISOTROPIC_DIRECT_MAX_DOFS and estimate_memory(mesh, "direct") < 0.5 * avail:
                method = "direct"
            else:
                method = "amg-cg"
        est = estimate_memory(mesh, method)
        if check_memory and est > 0.9 * avail:
            raise MemoryError(
                f"static solve of {mesh.n_elements} elements ({n} dofs) with method={method!r} needs about "
                f"{est / 2**30:.1f} GiB but only {avail / 2**30:.1f} GiB are available (MemAvailable); "
                "use a coarser mesh or method='amg-cg'"
            )
        logger.info("static solver: %d elements, %d dofs, method %s, memory estimate %.2f GiB", mesh.n_elements, n, method, est / 2**30)
        mat = _materials(mesh, layers, analysis)
        self.mesh = mesh
        self.method = method
        self.rtol = float(rtol)
        self.maxiter = int(maxiter)
        self._mask = mask
        self._fixed_nm = to_node_major(mask) > 0.5
        self._A = assemble_bsr(mesh, mat, analysis, formulation, fixed=mask)
        #: the infinite elements (``boundary="farfield"``), else None
        if far_field is None and isinstance(boundary, str) and boundary == "farfield":
            far_field = build_far_field(mesh, mat, analysis, pole=pole)
        self.far_field: FarField | None = far_field
        if far_field is not None:
            if far_field.node_shape != mesh.node_shape:
                raise ValueError(f"far_field is for nodes {far_field.node_shape}, the mesh has {mesh.node_shape}")
        self._ff_op = far_field_operator
        if far_field_operator is not None:
            if far_field is None:
                raise ValueError("far_field_operator needs boundary='farfield' or a far_field")
            # A (the preconditioner's matrix) gets the operator lumped to its response to uniform translations:
            # the exact elements there are |d| k^2 stiff at short wavelengths where the operator is blind, which
            # made CG take 5x the iterations of an exact-element solve (small preset: 281 against 57; with this lumped diagonal 137)
            bn = far_field.boundary_nodes()
            diag = np.zeros((bn.size, 3))
            for c in range(3):
                e = np.zeros((bn.size, 3))
                e[:, c] = 1.0
                diag[:, c] = np.asarray(far_field_operator(e))[:, c]
            diag = np.maximum(diag, 0.0)
            diag[mask.reshape(3, N).T[bn]] = 0.0
            self._ff_bn = bn
            self._ff_diag = diag
            add_block_diagonal(self._A, bn, diag)
        elif far_field is not None:
            add_to_bsr(self._A, far_field, fixed=mask)
        # reactions: full (unconstrained) rows of the constrained nodes
        self._A6 = axis_matrices(mat.lam, mat.mu, formulation)
        cn = mask.reshape(3, N).any(axis=0)
        if self.far_field is not None:
            cn[self.far_field.boundary_nodes()] = True
        self._cnodes = np.nonzero(cn)[0].astype(np.int64)
        self._slab_layer = mesh.slab_layer.astype(np.int64)
        self._est = est
        self._aspect = aspect
        self._meta = {"boundary": boundary if isinstance(boundary, str) else "mask", "analysis": analysis,
                      "formulation": formulation}
        self._ready = False
        self._lu = self._perm = self._vcyc = self._fine = None
        self.t_assemble = time.perf_counter() - t0
        self.t_setup = 0.0
        self.n_solves = 0
        self._t_pending = self.t_assemble  # charged to the first solve's info

    def _matvec(self, x: NDArray) -> NDArray:
        """The operator ``K x`` (node-major), with the far-field operator in place of the exact far field if given."""
        y = self._fine.matvec(x) if self._fine is not None else self._A @ x
        if self._ff_op is not None:
            xb = x.reshape(-1, 3)[self._ff_bn]
            corr = self._ff_op(xb) - self._ff_diag * xb
            y = y.copy() if y is x else y
            y.reshape(-1, 3)[self._ff_bn] += corr
        return y

    @property
    def n_dofs(self) -> int:
        """Number of degrees of freedom (constrained ones included)."""
        return self._A.shape[0]

    def setup(self) -> float:
        """Build the LU factors (``direct``) or the AMG hierarchy (``amg-cg``) if not done yet.

        Called by the first :meth:`solve` with a non-zero load; call it earlier to time it apart.

        Returns
        -------
        float
            The setup wall time [s] spent in this call (0 when already set up).
        """
        if self._ready:
            return 0.0
        t0 = time.perf_counter()
        A = self._A
        if self.method == "direct":
            perm = (3 * nested_dissection(self.mesh.node_shape)[:, None] + np.arange(3)).ravel()
            Kc = A.tocsr()[perm][:, perm].tocsc()
            self._lu = spla.splu(Kc, permc_spec="NATURAL", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
            self._perm = perm
            del Kc
            logger.info("SuperLU (nested dissection order): %d factor entries", self._lu.L.nnz + self._lu.U.nnz)
        else:
            import pyamg

            B = rigid_body_modes(self.mesh)
            B[self._fixed_nm] = 0.0
            opts = {"symmetry": "hermitian", "strength": ("symmetric", {"theta": 0.0}), "max_coarse": 1000, "improve_candidates": None}
            opts.update(amg.AMG_OPTIONS)
            # pyamg draws random start vectors (spectral-radius estimates of the smoothers) from NumPy's
            # global generator: seed it for the setup so the solve is reproducible, then restore it
            rng_state = np.random.get_state()
            np.random.seed(20240601)
            try:
                ml = pyamg.smoothed_aggregation_solver(A, B=B, coarse_solver="splu", **opts)
            finally:
                np.random.set_state(rng_state)
            self._vcyc = VCycle(ml, self.mesh.node_shape)
            self._fine = self._vcyc.levels[0] if self._vcyc.levels else AmgLevel(A)
            logger.info("AMG hierarchy: %d levels, operator complexity %.2f", len(ml.levels), ml.operator_complexity())
            del ml
        self._ready = True
        dt = time.perf_counter() - t0
        self.t_setup += dt
        logger.info("static solver setup (%s): %.2f s", self.method, dt)
        return dt

    def solve(self, f_ext: NDArray, x0: NDArray | None = None) -> StaticResult:
        """Static displacement and reactions under nodal loads.

        Parameters
        ----------
        f_ext : ndarray (3, nnz, nny, nnx) or (nny, nnx)
            External nodal forces [N]; a ``(nny, nnx)`` array is the vertical force on the surface
            nodes (as written by :func:`pavement.contact.spread`), negative = downward.
        x0 : ndarray (3, nnz, nny, nnx), optional
            Start displacement [m] of CG (``amg-cg``), typically the solution of a nearby load;
            its constrained dofs are taken as zero. Ignored by ``direct``.

        Returns
        -------
        StaticResult
            ``info`` as for :func:`solve_static`; ``t_assemble`` and ``t_setup`` are the assembly
            and setup time charged to this solve (the first solve carries them, later ones report
            0), ``t_total`` includes them, and ``reused`` tells whether an earlier solve paid them.
        """
        t0 = time.perf_counter()
        mesh = self.mesh
        f = _as_force(mesh, f_ext)
        N = mesh.n_nodes
        n = 3 * N
        fixed_nm = self._fixed_nm
        b = to_node_major(f)
        b[fixed_nm] = 0.0
        bnorm = float(np.linalg.norm(b))
        iterations = 0
        t_setup = 0.0
        if bnorm == 0.0:
            x = np.zeros(n)
            t2 = t3 = time.perf_counter()
        else:
            t_setup = self.setup()
            t2 = time.perf_counter()
            if self.method == "direct":
                x = np.empty(n)
                x[self._perm] = self._lu.solve(b[self._perm])
            else:
                xs = None
                if x0 is not None:
                    x0 = np.asarray(x0, dtype=float)
                    if x0.shape != (3,) + mesh.node_shape:
                        raise ValueError(f"x0 has shape {x0.shape}; expected {(3,) + mesh.node_shape}")
                    xs = to_node_major(x0)
                    xs[fixed_nm] = 0.0
                x, iterations, ok = pcg(self._matvec, self._vcyc.apply, b, self.rtol, self.maxiter, xs)
                if not ok:
                    raise RuntimeError(f"AMG-CG did not reach rtol={self.rtol:g} in {self.maxiter} iterations")
            if self._ff_op is not None and self.method == "direct":
                # CG on the operator with the coarse far field, preconditioned by the exact one's factors
                def lu_apply(r):
                    z = np.empty(n)
                    z[self._perm] = self._lu.solve(r[self._perm])
                    return z
                x, iterations, ok = pcg(self._matvec, lu_apply, b, self.rtol, self.maxiter, x)
                if not ok:
                    raise RuntimeError(f"CG with the coarse far field did not reach rtol={self.rtol:g} in {self.maxiter} iterations")
            t3 = time.perf_counter()
        res = float(np.linalg.norm(b - self._matvec(x)) / bnorm) if bnorm > 0 else 0.0
        x[fixed_nm] = 0.0
        u = to_component_major(x, mesh.node_shape)

        # reactions R = K_full u - f at the constrained nodes
        cnodes = self._cnodes
        Ku = np.empty((cnodes.size, 3))
        row_products_kernel(cnodes, mesh.x, mesh.y, mesh.z, self._slab_layer, self._A6, x.reshape(N, 3), Ku)
        R = np.zeros((N, 3))
        R[cnodes] = Ku - f.reshape(3, N).T[cnodes]
        keep = self._mask.reshape(3, N).T.copy()
        if self.far_field is not None:
            keep[self.far_field.boundary_nodes()] = True
        R *= keep
        reactions = np.ascontiguousarray(R.T).reshape((3,) + mesh.node_shape)
        t4 = time.perf_counter()
        t_assemble, self._t_pending = self._t_pending, 0.0
        reused = self.n_solves > 0
        self.n_solves += 1
        info = {
            "method": self.method, "n_dofs": n, "n_free": int(n - fixed_nm.sum()), "iterations": iterations, "residual": res,
            "t_assemble": t_assemble, "t_setup": t_setup, "t_solve": t3 - t2, "t_total": t4 - t0 + t_assemble,
            "mem_estimate": self._est, "peak_rss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
            **self._meta, "max_aspect_ratio": self._aspect, "reused": reused, "warm_start": x0 is not None and self.method == "amg-cg",
        }
        logger.info(
            "static solve done: %s, %d iterations, residual %.2e, assemble %.2f s, setup %.2f s, solve %.2f s%s",
            self.method, iterations, res, t_assemble, t_setup, info["t_solve"], " (reused setup)" if reused else "",
        )
        return StaticResult(u=u, reactions=reactions, info=info)


def solve_static(
    mesh: LayeredMesh,
    layers: Sequence[Layer] | MaterialArrays,
    f_ext: NDArray,
    *,
    boundary: str | NDArray = "table2",
    analysis: str = "static",
    formulation: str = "incompatible",
    method: str = "auto",
    rtol: float = 1e-8,
    maxiter: int = 2000,
    check_memory: bool = True,
    pole: tuple[float, float] | None = None,
    far_field: FarField | None = None,
) -> StaticResult:
    """Static displacement and reactions of the layered box under nodal loads (one-shot).

    Sets up a :class:`StaticSolver` and solves once; for several loads on the same mesh and
    materials use the solver object, which keeps the assembly and the factorization / AMG
    hierarchy between solves.

    Parameters
    ----------
    mesh : LayeredMesh
    layers : sequence of Layer or MaterialArrays
        Materials indexed by ``mesh.slab_layer`` (e.g. :func:`pavement.materials.table1_layers`).
    f_ext : ndarray (3, nnz, nny, nnx) or (nny, nnx)
        External nodal forces [N]; a ``(nny, nnx)`` array is the vertical force on the surface
        nodes (as written by :func:`pavement.contact.spread`), negative = downward.
    boundary : str or ndarray
        Constraint set, see :func:`boundary_mask` (default ``"table2"``).
    analysis : {"static", "dynamic"}
        Modulus used: ``E_static`` (Table 1 compressive modulus, default) or ``E``.
    formulation : {"incompatible", "full"}
    method : {"auto", "direct", "amg-cg"}
        ``auto``: direct up to :data:`DIRECT_MAX_DOFS` dofs, and up to
        :data:`ANISOTROPIC_DIRECT_MAX_DOFS` when the largest element aspect ratio exceeds
        :data:`ANISOTROPIC_ASPECT` and the factors fit in half the available memory;
        AMG-preconditioned CG otherwise.
    rtol : float
        Relative residual ``|f - K u| / |f|`` for ``amg-cg`` (default 1e-8).
    maxiter : int
        CG iteration limit; exceeding it raises ``RuntimeError``.
    check_memory : bool
        Refuse (``MemoryError``) when the estimate exceeds 90 % of MemAvailable.
    pole : (float, float), optional
        Pole of the infinite elements (``boundary="farfield"``), see :func:`pavement.farfield.far_field`.
    far_field : FarField, optional
        Infinite elements to add, see :class:`StaticSolver`.

    Returns
    -------
    StaticResult
    """
    if method not in ("auto", "direct", "amg-cg"):
        raise ValueError(f"method={method!r} must be 'auto', 'direct' or 'amg-cg'")
    if not (0 < rtol < 1):
        raise ValueError(f"rtol={rtol!r} must be in (0, 1)")
    _as_force(mesh, f_ext)  # reject a bad load before assembling
    solver = StaticSolver(mesh, layers, boundary=boundary, analysis=analysis, formulation=formulation, method=method,
                          rtol=rtol, maxiter=maxiter, check_memory=check_memory, pole=pole, far_field=far_field)
    return solver.solve(f_ext)
