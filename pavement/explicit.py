"""Explicit (central-difference) dynamics of the layered pavement box.

Scheme
------
Lumped mass (``rho V / 8`` per element corner), state ``u`` at ``t_n`` and
``v`` at ``t_{n-1/2}``; one step is::

    f_int = K (u_n + beta v_{n-1/2})                    (beta per layer)
    (m + h) v_{n+1/2} = (m - h) v_{n-1/2} + dt (f_ext + f_b - f_int - k_s (u_n - u_ref))
    u_{n+1} = u_n + dt v_{n+1/2},          h = dt/2 (alpha m + c_d)

* Stiffness-proportional damping ``beta K`` is evaluated inside the
  internal-force kernel on ``u_n + beta v_{n-1/2}``, i.e. with the *lagged*
  half-step velocity. This lowers the stable step to
  ``dt <= (2/omega)(sqrt(1 + xi^2) - xi)``, ``xi = beta omega / 2``.
* Mass-proportional damping ``alpha M`` and the boundary dashpots ``c_d`` use
  the mid-step velocity ``(v_{n-1/2} + v_{n+1/2})/2``; with a diagonal mass
  this is still an explicit update and it never limits the time step.
* ``k_s``: optional boundary springs (absorbing boundary), ``f_b``: constant
  boundary forces (static reactions, see :meth:`ExplicitSolver.set_initial_state`).

Boundaries (``boundary=``)
--------------------------
``"fixed"``   the paper's Table 2: lateral sides have their normal displacement
              fixed (x-faces ``u_x = 0``, y-faces ``u_y = 0``), the bottom is
              fixed in all components (default, ``bottom="all"``) or only
              vertically (``bottom="vertical"``, the paper's wording).
``"farfield"`` the layered half-space (default of the scenarios): the mapped infinite
              elements of :mod:`pavement.farfield` on the bottom and the four sides
              carry slowly changing loads as the half-space does (their stiffness
              ``K_far`` acts on the boundary nodes every step, ``f_b - K_far u``),
              and Lysmer dashpots there (as below) absorb the outgoing waves.
``"absorbing"`` Lysmer-Kuhlemeyer dashpots on the sides and bottom, normal
              ``rho c_p A`` and tangential ``rho c_s A`` with the nodal
              tributary area ``A`` (per layer where a node is shared), plus
              (default) springs ``k_n = G A / R``, ``k_t = G A / (2 R)``
              (viscoelastic boundary; ``R`` = distance to the centre of the
              surface unless ``spring_radius`` is given). The springs stop the
              rigid drift of the box under a net dynamic load and act on
              ``u - u_ref`` (anchored at the initial state).

Viscoelastic layers
-------------------
Layers with Prony terms (:class:`pavement.materials.Layer` ``prony``) get
generalised Maxwell branches (:mod:`pavement.viscoelastic`): the main kernel
runs with their long-term moduli and, in those slabs, on ``u + W`` with the
branch field ``W = beta v + c H`` of the nodal histories (fused form; when
the viscoelastic slabs differ in ``beta`` or ``g / g_inf`` the branch forces
are added as minus external forces from a separate pass instead), and the
histories are advanced after each step (in the fused form inside it, node row
by node row after the update). ``E`` of such a layer is the instantaneous modulus, which
sets the stable step. Frequency-band damping (:mod:`pavement.damping`) is such
branches on the elastic layers: it damps without shortening the step as
``beta K`` does. A run starts fully relaxed (zero histories), so its
initial static state is the one of the long-term moduli.

Multi-time-stepping (``subcycling="auto"``)
------------------------------------------
The thin stiff asphalt slabs set ``dt``; the soil slabs below could take
several times longer steps. :func:`subcycling_plan` splits the z-slabs into
up to :data:`MAX_GROUPS` contiguous rate groups (coarsest at the bottom) whose
steps are integer multiples of ``dt`` (each a multiple of the next, at most
``max_ratio``) within every element bound of the group's slabs, and picks the
cheapest. Interface: nodal partition of Belytschko, Yen & Mullen (1979), the
interface node plane in the finer group; the finer group computes the slab
below its lowest plane too, with the coarse plane under it moving linearly
in time over the coarse step (:func:`pavement.kernels.subcycled_steps`; the
whole cycle runs in the compiled kernel). Between a coarse group's steps its
planes in :attr:`ExplicitSolver.u` hold the end of its current step
(:meth:`ExplicitSolver.synchronized_u` gives every node at :attr:`time`). The
far field is evaluated once per coarsest cycle. The scheme is not
unconditionally energy-stable: undamped, it is weakly unstable at some
ratios (measured in docs/subcycling.md: ratio 7 on the tiny mesh grows the
energy 4x in 10^5 steps, ratio 4 close to its bound 1.2x; ratios 2-3 stayed
within 0.4 %), so it is off by default and ``max_ratio`` defaults to 4 in the
scenarios.

Energies
--------
ABAQUS-like, see :meth:`ExplicitSolver.energies`. The path integrals are
accumulated each step with the mid-step velocity, which makes them exactly
consistent with the scheme; kinetic and strain energy are computed on demand.

Example
-------
>>> from pavement.mesh import preset_mesh
>>> from pavement.materials import table1_layers
>>> s = ExplicitSolver(preset_mesh("tiny"), table1_layers()[:4], boundary="absorbing")
>>> s.f_surface[3, 4] = -1e4          # N on one surface node, downward
>>> s.step(200)                        # 200 steps of s.dt
>>> bool(s.surface_uz()[3, 4] < 0) and abs(s.energies()["balance_error_rel"]) < 1e-9
True
"""

from __future__ import annotations

import itertools
import logging
import math
from dataclasses import dataclass
from collections.abc import Sequence

import numba
import numpy as np
from numpy.typing import NDArray

from pavement import kernels as _k
from pavement import farfield as _ff
from pavement.element import brick_stiffness
from pavement.materials import Layer, material_arrays
from pavement.mesh import LayeredMesh, tributary
from pavement.viscoelastic import MaxwellBranches, branch_passes, fused_form, region_weights, viscoelastic_slabs

__all__ = ["InstabilityError", "ExplicitSolver", "stable_time_step", "element_omega_max", "MIN_PARALLEL_ELEMENTS",
           "SubcyclingPlan", "subcycling_plan", "SUBCYCLING", "MAX_GROUPS"]

logger = logging.getLogger(__name__)

_BOUNDARIES = ("fixed", "absorbing", "farfield")
_FORMULATIONS = ("incompatible", "full")
_N_BUF = 8  # force-part planes per thread block
#: Meshes smaller than this run on one thread: a parallel region costs a few
#: microseconds on an idle machine and milliseconds on an oversubscribed one.
MIN_PARALLEL_ELEMENTS = 20_000
#: Thread blocks (contiguous slab ranges) per thread. More blocks handed out
#: dynamically did not help on an oversubscribed machine (measured), and each
#: block adds a shared plane finished serially.
BLOCKS_PER_THREAD = 1
#: Elements per row chunk of the fused pass (whole element rows, at least one):
#: a chunk's node rows are updated while their data are still in cache.
CHUNK_ELEMENTS = 4096


class InstabilityError(RuntimeError):
    """The explicit solution blew up (NaN/inf or runaway energy).

    Attributes
    ----------
    step : int
        Steps taken when detected.
    time : float
        Simulated time [s].
    node : tuple of int
        Worst node ``(i, j, k)`` (grid indices along x, y, z).
    layer : str
        Layer of the element slab at (or, for the surface, below) that node.
    stable_dt : float
        The solver's stable time step [s].
    """

    def __init__(self, message: str, *, step: int, time: float, node: tuple[int, int, int], layer: str, stable_dt: float):
        super().__init__(message)
        self.step = step
        self.time = time
        self.node = node
        self.layer = layer
        self.stable_dt = stable_dt


# ---------------------------------------------------------------------------
# time step
# ---------------------------------------------------------------------------
def element_omega_max(hx: float, hy: float, hz: float, lam: float, mu: float, rho: float, formulation: str = "incompatible") -> float:
    """Highest natural frequency [rad/s] of one free brick with lumped mass ``rho V/8``.

    Exact (eigenvalue of :func:`pavement.element.brick_stiffness`). By the
    element eigenvalue theorem the mesh's ``omega_max`` does not exceed the
    largest element value.
    """
    K = brick_stiffness(hx, hy, hz, lam, mu, formulation)
    lmax = float(np.linalg.eigvalsh(K)[-1])
    return math.sqrt(lmax / (rho * hx * hy * hz / 8.0))


def _slab_critical_dt(mesh: LayeredMesh, layers: Sequence[Layer], formulation: str, kappa: float = 0.0) -> NDArray[np.float64]:
    """Critical step per element slab [s] (no safety factor)."""
    if formulation not in _FORMULATIONS:
        raise ValueError(f"formulation={formulation!r} must be one of {_FORMULATIONS}")
    mat = material_arrays(layers, "dynamic")
    hx, hy = float(mesh.dx.min()), float(mesh.dy.min())
    dz = mesh.dz
    cache: dict[tuple[float, int], float] = {}
    out = np.empty(dz.size)
    for k, (h, li) in enumerate(zip(dz, mesh.slab_layer, strict=True)):
        key = (float(h), int(li))
        if key not in cache:
            # omega_e grows monotonically with 1/hx, 1/hy, 1/hz (docs/element.md), so the
            # slab's worst element is the one with the smallest dx and dy.
            w = element_omega_max(hx, hy, float(h), float(mat.lam[li]), float(mat.mu[li]), float(mat.rho[li]), formulation)
            w = math.sqrt(w * w + kappa)
            xi = 0.5 * float(mat.beta[li]) * w
            cache[key] = 2.0 / w * (math.sqrt(1.0 + xi * xi) - xi)
        out[k] = cache[key]
    return out


def stable_time_step(mesh: LayeredMesh, layers: Sequence[Layer], safety: float = 0.9, formulation: str = "incompatible") -> float:
    """Stable central-difference time step of a mesh [s].

    ``safety * min_e (2/omega_e)(sqrt(1 + xi_e^2) - xi_e)`` with the exact
    highest frequency ``omega_e`` of each brick (lumped mass) and
    ``xi_e = beta_e omega_e / 2`` (stiffness-proportional damping with the
    lagged velocity). Dashpots and mass damping do not lower it.

    Parameters
    ----------
    mesh : LayeredMesh
    layers : sequence of Layer
        Indexed by ``mesh.slab_layer``; dynamic moduli are used.
    safety : float
        Factor in (0, 1].
    formulation : {"incompatible", "full"}
    """
    if not (0.0 < safety <= 1.0):
        raise ValueError(f"safety={safety!r} must be in (0, 1]")
    _check_layers(mesh, layers)
    return safety * float(_slab_critical_dt(mesh, layers, formulation).min())


def _check_layers(mesh: LayeredMesh, layers: Sequence[Layer]) -> None:
    if len(layers) == 0 or int(mesh.slab_layer.max()) >= len(layers):
        raise ValueError(f"layers has {len(layers)} entries but mesh.slab_layer refers to layer {int(mesh.slab_layer.max())}")


def _plane_slab_sum(per_slab: NDArray) -> NDArray:
    """Node-plane sums of half the per-slab quantity ``per_slab * dz`` (already multiplied)."""
    t = np.zeros(per_slab.size + 1)
    t[:-1] += 0.5 * per_slab
    t[1:] += 0.5 * per_slab
    return t


#: values of ``subcycling=``
SUBCYCLING = ("off", "auto")
#: most rate groups :func:`subcycling_plan` forms (each interface costs one slab computed twice)
MAX_GROUPS = 3


@dataclass(frozen=True)
class SubcyclingPlan:
    """Rate groups of multi-time-step integration (coarsest, i.e. bottom, first).

    Attributes
    ----------
    first_plane : tuple of int (G,)
        Lowest node plane of each group; group ``g`` owns node planes
        ``first_plane[g] .. first_plane[g + 1] - 1`` (the top group up to the surface).
    ratio : tuple of int (G,)
        Step of each group in fine steps, each a multiple of the next, the top group's 1.
    slabs : tuple of (int, int) (G,)
        Element slabs ``[a, b)`` each group computes: those touching its planes.
    cost : float
        Element slabs computed per fine step (the single-rate step computes ``nz``).
    span : float
        Slabs per fine step on the busiest thread (a group's slabs are split into
        ``threads`` contiguous blocks): the wall-time measure the plan minimises.
    """

    first_plane: tuple[int, ...]
    ratio: tuple[int, ...]
    slabs: tuple[tuple[int, int], ...]
    cost: float
    span: float = 0.0

    @property
    def groups(self) -> int:
        return len(self.ratio)

    def speedup(self, nz: int) -> float:
        """Element-steps saved: ``nz / cost``."""
        return nz / self.cost


def _group_slabs(first_plane: Sequence[int], nz: int) -> tuple[tuple[int, int], ...]:
    ends = list(first_plane[1:]) + [nz]
    return tuple((max(p - 1, 0), e) for p, e in zip(first_plane, ends, strict=True))


def _span(n: int, threads: int) -> int:
    """Slabs of the busiest of ``threads`` blocks of ``n`` slabs (:func:`_blocks`)."""
    kb = _blocks(n, threads)
    return int(np.diff(kb).max())


def subcycling_plan(slab_dt: NDArray, dt: float, max_ratio: int = 8, max_groups: int = MAX_GROUPS,
                    threads: int = 1) -> SubcyclingPlan:
    """The cheapest partition of the element slabs into rate groups.

    Group ``g`` may step ``ratio[g] dt`` where that does not exceed the
    stable step of every slab it computes (``slab_dt``, already including
    the safety factor); ratios are integers, each a multiple of the one
    above (nested cycles), at most ``max_ratio``, and decrease upwards
    (the interface plane belongs to the finer, upper group). Exhaustive over
    the interface planes (at most ``max_groups - 1`` of them) and the nested
    ratio chains; it minimises the slabs per fine step of the busiest thread
    (each group is split into ``threads`` blocks), then the total (the
    interface slabs count twice).

    Parameters
    ----------
    slab_dt : ndarray (nz,)
        Stable step of each element slab [s] (safety included).
    dt : float
        Fine (global) step [s].
    max_ratio : int
        Largest step ratio, >= 1 (1: a single group).
    max_groups : int
        Most groups, >= 1.
    threads : int
        Thread blocks per group (>= 1).

    Returns
    -------
    SubcyclingPlan
        One group (ratio 1) where nothing is gained.

    >>> p = subcycling_plan(np.array([4.0, 4.0, 4.0, 1.0, 1.0]), 1.0)
    >>> p.first_plane, p.ratio, p.slabs, p.cost
    ((0, 3), (4, 1), ((0, 3), (2, 5)), 3.75)
    >>> subcycling_plan(np.array([4.0, 4.0, 4.0, 1.0, 1.0]), 1.0, threads=2).span
    2.25
    """
    slab_dt = np.asarray(slab_dt, dtype=float)
    nz = slab_dt.size
    if not (isinstance(max_ratio, (int, np.integer)) and max_ratio >= 1):
        raise ValueError(f"max_ratio={max_ratio!r} must be an integer >= 1")
    if not (isinstance(max_groups, (int, np.integer)) and max_groups >= 1):
        raise ValueError(f"max_groups={max_groups!r} must be an integer >= 1")
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"dt={dt!r} must be > 0 s")
    # the top group steps dt whatever its slabs' element bound says (dt_estimate="global" may exceed it);
    # a coarser group needs ratio x dt within every element bound of its slabs
    allowed = np.maximum(np.floor(slab_dt / dt * (1.0 + 1e-12)).astype(int), 1)
    if not (isinstance(threads, (int, np.integer)) and threads >= 1):
        raise ValueError(f"threads={threads!r} must be an integer >= 1")
    best = SubcyclingPlan((0,), (1,), ((0, nz),), float(nz), float(_span(nz, threads)))
    for ng in range(2, min(max_groups, nz) + 1):
        for cut in itertools.combinations(range(1, nz), ng - 1):
            fp = (0,) + cut
            slabs = _group_slabs(fp, nz)
            cap = [min(int(allowed[a:b].min()), int(max_ratio)) for a, b in slabs]
            # nested chains from the top (ratio 1) down, each a strict multiple of the one above
            n_top = slabs[-1][1] - slabs[-1][0]
            chains = [((1,), float(n_top), float(_span(n_top, threads)))] if cap[-1] >= 1 else []
            for g in range(ng - 2, -1, -1):
                n = slabs[g][1] - slabs[g][0]
                sp = _span(n, threads)
                nxt = []
                for rs, c, w in chains:
                    r0 = rs[0]
                    for r in range(2 * r0, cap[g] + 1, r0):
                        nxt.append(((r,) + rs, c + n / r, w + sp / r))
                chains = nxt
            for rs, c, w in chains:
                if w < best.span - 1e-12 or (abs(w - best.span) <= 1e-12 and c < best.cost - 1e-12):
                    best = SubcyclingPlan(fp, rs, slabs, c, w)
    return best


def _blocks(nz: int, threads: int) -> NDArray[np.int64]:
    """Slab ranges of the thread blocks (``BLOCKS_PER_THREAD`` per thread)."""
    nb = 1 if threads <= 1 else max(1, min(BLOCKS_PER_THREAD * threads, nz))
    return np.round(np.linspace(0, nz, nb + 1)).astype(np.int64)


# ---------------------------------------------------------------------------
# solver
# ---------------------------------------------------------------------------
class ExplicitSolver:
    """Central-difference solver on a :class:`~pavement.mesh.LayeredMesh`.

    Parameters
    ----------
    mesh : LayeredMesh
    layers : sequence of Layer
        Materials indexed by ``mesh.slab_layer`` (dynamic moduli, Rayleigh
        ``alpha, beta`` per layer).
    boundary : {"fixed", "absorbing", "farfield"}
        See the module docstring.
    formulation : {"incompatible", "full"}
        Element of :mod:`pavement.element`.
    safety : float
        Time-step safety factor in (0, 1].
    dt : float, optional
        Time step [s]; default ``stable_dt``. A value above ``stable_dt``
        raises ``ValueError``.
    track_energy : bool
        Accumulate the energy path integrals each step (small cost).
    threads : int, optional
        numba threads for the steps (default: numba's current setting);
        meshes below :data:`MIN_PARALLEL_ELEMENTS` elements use one. Results
        are bit-identical for any thread count.
    bottom : {"all", "vertical"}
        Fixed bottom: all components (default) or the vertical only
        (``boundary="fixed"`` only).
    springs : bool
        Viscoelastic springs on the absorbing boundary (default True).
    spring_radius : float, optional
        ``R`` of the springs [m]; default: each node's distance to the centre
        of the surface.
    pole : (float, float), optional
        Pole of the infinite elements (``boundary="farfield"``) on the surface [m]; default the
        centre of the surface (see :func:`pavement.farfield.far_field`).
    far_field_fraction : float
        Patch size of the explicit far field as a fraction of the pole distance of the faces
        (:class:`pavement.farfield.SmoothedFarField`); 0 uses the exact element stiffness (short
        stable step).
    dt_estimate : {"element", "global"}
        ``"element"`` (default): the rigorous element bound of
        :func:`stable_time_step` (18-30 % below the true limit on large
        meshes). ``"global"``: the mesh's own ``omega_max`` by 160 Lanczos
        steps with the solver's kernel (ABAQUS' "global estimator"),
        increased by 1 % against the iteration's underestimate: a 1.3-1.4x
        longer stable step for 160 internal-force passes at construction.
        It uses the instantaneous moduli of viscoelastic (and band-damped) layers.
    history_dtype : {"float64", "float32"}
        Storage of the Maxwell-branch histories and, in the fused form, of the
        branch field ``W`` (:mod:`pavement.viscoelastic`; band damping,
        :mod:`pavement.damping`, is such branches). ``"float32"`` halves their
        memory and traffic and rounds the branch terms to 6e-8 relative; the
        arithmetic stays double. Results are deterministic either way.
    subcycling : {"off", "auto"}
        Multi-time-stepping by rate groups of z-slabs (module docstring), planned
        for the initial ``dt``; "auto" falls back to one rate where nothing is
        gained or the viscoelastic branches are in the separate form.
    max_ratio : int
        Largest step ratio of a group, 1..64.

    Attributes
    ----------
    u, v : ndarray (3, nnz, nny, nnx)
        Displacement at ``t_n`` [m] and velocity at ``t_{n-1/2}`` [m/s]
        (after ``step``: ``u`` at ``time``, ``v`` half a step earlier).
    time : float
        Current time ``t_n`` [s].
    n_steps : int
        Steps taken since construction or :meth:`set_initial_state`.
    """

    def __init__(
        self,
        mesh: LayeredMesh,
        layers: Sequence[Layer],
        *,
        boundary: str = "fixed",
        formulation: str = "incompatible",
        safety: float = 0.9,
        dt: float | None = None,
        track_energy: bool = True,
        threads: int | None = None,
        bottom: str = "all",
        springs: bool = True,
        spring_radius: float | None = None,
        dt_estimate: str = "element",
        pole: tuple[float, float] | None = None,
        far_field_fraction: float = _ff.COARSE_FRACTION,
        history_dtype: str = "float64",
        subcycling: str = "off",
        max_ratio: int = 4,
    ) -> None:
        if boundary not in _BOUNDARIES:
            raise ValueError(f"boundary={boundary!r} must be one of {_BOUNDARIES}")
        if formulation not in _FORMULATIONS:
            raise ValueError(f"formulation={formulation!r} must be one of {_FORMULATIONS}")
        if not (0.0 < safety <= 1.0):
            raise ValueError(f"safety={safety!r} must be in (0, 1]")
        if bottom not in ("all", "vertical"):
            raise ValueError(f"bottom={bottom!r} must be 'all' or 'vertical'")
        if dt_estimate not in ("element", "global"):
            raise ValueError(f"dt_estimate={dt_estimate!r} must be 'element' or 'global'")
        if subcycling not in SUBCYCLING:
            raise ValueError(f"subcycling={subcycling!r} must be one of {SUBCYCLING}")
        if not (isinstance(max_ratio, (int, np.integer)) and 1 <= max_ratio <= 64):
            raise ValueError(f"max_ratio={max_ratio!r} must be an integer in [1, 64]")
        if history_dtype not in ("float64", "float32"):
            raise ValueError(f"history_dtype={history_dtype!r} must be 'float64' or 'float32'")
        if spring_radius is not None and not (spring_radius > 0 and math.isfinite(spring_radius)):
            raise ValueError(f"spring_radius={spring_radius!r} must be > 0 m")
        _check_layers(mesh, layers)
        nmax = numba.config.NUMBA_NUM_THREADS
        if threads is None:
            threads = numba.get_num_threads()
        if not (1 <= int(threads) <= nmax):
            raise ValueError(f"threads={threads!r} must be in [1, {nmax}]")
        self.mesh = mesh
        self.layers = tuple(layers)
        self.boundary = boundary
        self.formulation = formulation
        self.safety = float(safety)
        self._groups = None  # the kernels' argument groups (_pack), built at the end of the construction
        self.track_energy = bool(track_energy)
        self.threads = int(threads)
        self.bottom = bottom
        self.springs = bool(springs) and boundary == "absorbing"
        self.spring_radius = spring_radius
        #: the infinite elements (``boundary="farfield"``), else None
        self.far_field = None
        if boundary == "farfield":
            p0 = _ff.default_pole(mesh) if pole is None else (float(pole[0]), float(pole[1]))
            p0 = (_ff.clamp_pole(mesh, p0[0]), p0[1])
            self.far_field = _ff.far_field(mesh, layers, "dynamic", pole=p0)

        nz, ny, nx = mesh.shape
        nnz, nny, nnx = mesh.node_shape
        npl = nny * nnx
        self._npl = npl
        mat = material_arrays(self.layers, "dynamic")
        sl = mesh.slab_layer
        dx, dy, dz = mesh.dx, mesh.dy, mesh.dz
        # slab constants
        self._lam = np.ascontiguousarray(mat.lam[sl])
        self._mu = np.ascontiguousarray(mat.mu[sl])
        self._rho = np.ascontiguousarray(mat.rho[sl])
        self._alpha = np.ascontiguousarray(mat.alpha[sl])
        self._beta = np.ascontiguousarray(mat.beta[sl])
        # viscoelastic slabs: the main kernel carries the long-term part E g_inf
        self._ve_region = viscoelastic_slabs(mesh, self.layers)
        if self._ve_region is not None:
            ginf = np.array([self.layers[int(li)].g_inf for li in sl])
            self._lam = np.ascontiguousarray(self._lam * ginf)
            self._mu = np.ascontiguousarray(self._mu * ginf)
        c1, c2, muf = _k.formulation_constants(self._lam, self._mu, formulation)
        self._c1, self._c2, self._muf = (np.ascontiguousarray(a) for a in (c1, c2, muf))
        self._rz = 0.25 / dz
        self._hz = np.ascontiguousarray(dz, dtype=float)
        self._beta0 = np.zeros(nz)
        # plane-position size factors, zero in the dummy column i = nx and row j = ny
        ex_r = np.zeros((nny, nnx))
        ex_h = np.zeros((nny, nnx))
        ey_r = np.zeros((nny, nnx))
        ey_h = np.zeros((nny, nnx))
        ex_r[:ny, :nx] = 0.25 / dx[None, :]
        ex_h[:ny, :nx] = dx[None, :]
        ey_r[:ny, :nx] = 0.25 / dy[:, None]
        ey_h[:ny, :nx] = dy[:, None]
        self._ex_r, self._ex_h, self._ey_r, self._ey_h = (a.ravel() for a in (ex_r, ex_h, ey_r, ey_h))
        # lumped mass and alpha damping, separable: m = Lx[i] Ly[j] Mz[k]
        Lx, Ly = tributary(dx), tributary(dy)
        self._Lx, self._Ly = Lx, Ly
        self._mz = _plane_slab_sum(self._rho * dz)
        self._cz = _plane_slab_sum(self._alpha * self._rho * dz)
        mxy = np.outer(Ly, Lx)
        self._mxy = mxy.ravel().copy()
        self._inv_mxy = (1.0 / mxy).ravel()
        ii, jj = np.meshgrid(np.arange(nnx), np.arange(nny))
        side = (((ii == 0) | (ii == nnx - 1)) | ((jj == 0) | (jj == nny - 1))).ravel()
        self._emask = np.where(side, 0.0, 1.0)
        self._emxy = self._emask * self._mxy
        self._ve = (MaxwellBranches(mesh, self.layers, formulation, (self._ex_r, self._ex_h, self._ey_r, self._ey_h),
                                    dtype=np.dtype(history_dtype).type)
                    if self._ve_region is not None else None)
        # boundary coefficients [free, c_d, k_s, f_b, u_ref] x component, per boundary group
        self._bot_coef = np.zeros((5, 3, npl))  # plane 0 (every node)
        self._yrow_coef = np.zeros((nnz, 2, 5, 3, nnx))  # planes >= 1, rows j = 0, nny - 1
        self._xend_coef = np.zeros((nnz, nny, 2, 5, 3))  # planes >= 1, rows 1 .. nny-2, i = 0, nnx - 1
        self._setup_boundary()
        self._ffc = None
        if self.far_field is not None:
            # quasi-static by design: viscoelastic layers carry their long-term modulus in the far field
            self._ffc = _ff.CoarseFarField.of(mesh, tuple(ly.long_term() for ly in self.layers), self.far_field.pole[1],
                                              far_field_fraction)
            self._ff_scratch = np.zeros((2, self._ffc.n_coarse, 3))
            px = self.far_field.pole[0]
            self._ff_pole = np.array([px, px])  # requested x, x of the current cell matrices
            self._ff_data = self._ffc.matrices(px)
            nbf = self._ffc.n_nodes
            self._ff_fb0 = np.zeros((nbf, 3))      # constant boundary forces (static reactions)
            self._ff_ub = np.zeros((nbf, 3))       # u_n at the far-field nodes
            self._ff_ub_prev = np.zeros((nbf, 3))  # u_{n-1}
            self._ff_f = np.zeros((nbf, 3))        # -K_far u_n
            self._ff_work = np.zeros(1)            # work of the far-field forces (counted as W_ext by the kernel)
            self._ff_op = self._ffc.kernel_arrays
            self._ff_coef = (self._bot_coef, self._yrow_coef, self._xend_coef)
        # state and loads
        self.u = np.zeros((3, nnz, nny, nnx))
        self.v = np.zeros((3, nnz, nny, nnx))
        self._fzs = np.zeros((3, npl))  # surface nodal forces x, y, z
        self._fc = np.zeros((3, 1, 1, 1))
        self._has_fc = False
        self._fc0 = None  # the user's constant forces when branch forces share _fc (viscoelastic)
        # viscoelastic branches: fused into the element pass when the slabs share (beta, c), else separate
        self._use_w = np.zeros(nz, dtype=np.bool_)
        self._beta_k = self._beta
        self._wfield = self.v
        self._ve_sep = False
        if self._ve is not None:
            ka, kb = self._ve_region
            coef = self._ve.fused_coefficients(self._beta[ka:kb])
            if coef is not None:
                beta_w, c_w, factor = coef
                # the branch field in the histories' precision (single: half its traffic in the element pass)
                self._wfield = np.zeros(self.u.shape, dtype=history_dtype)
                self._ve.enable_fused(self._wfield, beta_w, c_w)
                ve_slab = np.zeros(nz, dtype=np.bool_)
                ve_slab[ka:kb] = self._ve.g.sum(axis=1) > 0
                self._use_w = ve_slab
                fac = np.ones(nz)
                fac[ka:kb] = factor
                self._beta_k = np.ascontiguousarray(np.where(ve_slab, fac, self._beta))
            else:
                self._ve_sep = True
                self.f_ext = None
            logger.info("viscoelastic branches: %s", self._ve.describe())
        # thread blocks and buffers
        self._kblock = _blocks(nz, self.threads if mesh.n_elements >= MIN_PARALLEL_ELEMENTS else 1)
        self._chunk_rows = max(1, int(round(CHUNK_ELEMENTS / nnx)))
        nb = self._kblock.size - 1
        self._bufs = np.zeros((nb, _N_BUF, 3, npl))
        self._zero_plane = np.zeros((3, npl))
        self._scratch = np.zeros((nb, nny, 2, 6))
        self._no_hist = (False, np.zeros((1, 3, 1, 1, 1)), np.zeros(1), np.zeros(1), np.zeros(1), 0, 0.0, 0.0, self.v)
        self._eacc = np.zeros((nnz, 4))
        # time step
        kappa = self._spring_kappa() + self._far_field_kappa()
        self._slab_dt = _slab_critical_dt(mesh, self.layers, formulation, kappa)
        self.critical_dt = float(self._slab_dt.min())
        self.dt_estimate = dt_estimate
        if dt_estimate == "global":
            w = 1.01 * self._global_omega_max()
            xi = 0.5 * float(self._beta.max()) * w
            self.critical_dt = max(self.critical_dt, 2.0 / w * (math.sqrt(1.0 + xi * xi) - xi))
        self.stable_dt = self.safety * self.critical_dt
        self.time = 0.0
        self.n_steps = 0
        self._e_transfer = 0.0  # energy brought in by moving-window shifts (shift_columns)
        #: a moving window's solver (pavement.window): energies() reports ``window_transfer``
        self.moving = False
        self._dt = 0.0
        self._sc = None  # the SubcyclingPlan in use, else None
        self._sc_phase = 0
        self.subcycling = subcycling
        self.max_ratio = int(max_ratio)
        self.dt = self.stable_dt if dt is None else dt
        if subcycling == "auto":
            self._setup_subcycling()
        self._pack()
        self._reset_energy()
        logger.info(
            "ExplicitSolver: %d elements, boundary=%s, %s, dt=%.3e s (stable %.3e s), %d thread(s), %.1f MiB",
            mesh.n_elements, boundary, formulation, self._dt, self.stable_dt, self.threads, self.memory_bytes() / 2**20,
        )

    # ------------------------------------------------------------------ setup
    def _pack(self) -> None:
        """Build the argument groups of :func:`pavement.kernels.explicit_steps` / ``subcycled_steps``.

        The groups (module docstring of :mod:`pavement.kernels`, *Argument groups*) hold the
        solver's arrays themselves, so in-place changes need nothing; call this again after
        replacing one of them (``dt``, ``f_ext`` and ``track_energy`` do).
        """
        g = {
            "kdamp": (self._beta_k, self._use_w, self._wfield),
            "plane": (self._ex_r, self._ex_h, self._ey_r, self._ey_h),
            "slabs": (self._rz, self._hz, self._lam, self._mu, self._c1, self._c2, self._muf),
            "upd": (self._qa, self._qb, self._mz, self._cz, self._dt),
            "loads": (self._fzs, self._fc, self._has_fc, self._zero_plane),
            "trib": (self._inv_mxy, self._mxy, self._emxy, self._emask),
            "bc": (self._bot_coef, self._yrow_coef, self._xend_coef),
            "work": (self._chunk_rows, self._bufs, self._scratch),
            "energy": (self.track_energy, self._eacc),
        }
        if self._sc is not None:
            g["rates"] = (self._sc_ratio, self._sc_kbf, self._sc_kbo, self._sc_iplane, self._sc_iu0, self._sc_iu1,
                          self._sc_qa, self._sc_qb, self._sc_ha, self._sc_hb)
        self._groups = g

    @property
    def track_energy(self) -> bool:
        """Whether the step accumulates the energy increments (:meth:`energies`)."""
        return self._track_energy

    @track_energy.setter
    def track_energy(self, on: bool) -> None:
        self._track_energy = bool(on)
        if self._groups is not None:
            self._pack()

    def _setup_subcycling(self) -> None:
        """Rate groups for ``subcycling="auto"`` (:func:`subcycling_plan`), planned for the current ``dt``."""
        if self._ve is not None and not self._ve.fused:
            logger.info("subcycling: off (viscoelastic branches in the separate form advance in Python each step)")
            return
        nthr = self._kblock.size - 1
        plan = subcycling_plan(self.safety * self._slab_dt, self._dt, self.max_ratio, threads=nthr)
        if plan.groups == 1:
            logger.info("subcycling: off (no slab group may take a step of 2 dt)")
            return
        nz = self.mesh.shape[0]
        nnz, nny, nnx = self.mesh.node_shape
        kbs = [a + _blocks(b - a, nthr) for a, b in plan.slabs]
        self._sc_kbf = np.ascontiguousarray(np.concatenate(kbs), dtype=np.int64)
        self._sc_kbo = np.cumsum([0] + [k.size for k in kbs]).astype(np.int64)
        self._sc_ratio = np.array(plan.ratio, dtype=np.int64)
        self._sc_iplane = np.array([p - 1 for p in plan.first_plane[1:]], dtype=np.int64)
        self._sc_iu0 = np.zeros((plan.groups - 1, 3, nny, nnx))
        self._sc_iu1 = np.zeros((plan.groups - 1, 3, nny, nnx))
        self._sc_phase = 0
        self._sc = plan
        self._sc_factors()
        if self._groups is not None:
            self._pack()
        logger.info("subcycling: %d groups, node planes from %s, steps %s x dt, slabs %s: %.2f of %d slabs per step "
                    "(x%.2f)", plan.groups, plan.first_plane, plan.ratio, plan.slabs, plan.cost, nz, plan.speedup(nz))

    @property
    def subcycling_plan(self) -> SubcyclingPlan | None:
        """The rate groups in use (``subcycling="auto"`` where it pays), else None."""
        return self._sc

    @property
    def cycle_phase(self) -> int:
        """Fine steps taken in the current cycle of the coarsest group (0: all groups synchronised)."""
        return self._sc_phase

    def _sc_factors(self) -> None:
        """Update factors of every rate group for the current ``dt``."""
        R = self._sc_ratio.astype(float)[:, None]
        h = 0.5 * R * self._dt * self._cz[None, :]
        den = self._mz[None, :] + h
        self._sc_qa = np.ascontiguousarray((self._mz[None, :] - h) / den)
        self._sc_qb = np.ascontiguousarray(R * self._dt / den)
        if self._ve is not None:
            tau = np.asarray(self._ve.tau, dtype=float)[None, :]
            r = R * self._dt / tau
            self._sc_ha = np.ascontiguousarray(np.exp(-r))
            self._sc_hb = np.ascontiguousarray(-tau * np.expm1(-r))
        else:
            self._sc_ha = np.zeros((R.shape[0], 1))
            self._sc_hb = np.zeros((R.shape[0], 1))

    def plane_dt(self) -> NDArray[np.float64]:
        """Time step of each node plane [s], (nnz,): ``dt`` times its rate group's ratio."""
        out = np.full(self.mesh.node_shape[0], self._dt)
        if self._sc is not None:
            fp = list(self._sc.first_plane) + [out.size]
            for g, R in enumerate(self._sc.ratio):
                out[fp[g]:fp[g + 1]] = R * self._dt
        return out

    def synchronized_u(self) -> NDArray[np.float64]:
        """Displacement of every node at :attr:`time` [m], (3, nnz, nny, nnx).

        With subcycling, between the coarse groups' steps (:attr:`cycle_phase` > 0)
        their node planes in :attr:`u` already hold the end of their current step;
        here they are moved back along the step's linear path (the interpolation
        the finer groups use). Otherwise (and always at phase 0) this is :attr:`u`
        itself, not a copy.
        """
        if self._sc is None or self._sc_phase == 0:
            return self.u
        u = self.u.copy()
        fp = list(self._sc.first_plane) + [self.mesh.shape[0] + 1]
        for g, R in enumerate(self._sc.ratio):
            off = self._sc_phase % R
            if off == 0:
                continue
            top = fp[g + 1] - 1 if g < len(self._sc.ratio) - 1 else fp[g + 1]  # interface plane: already in time
            u[:, fp[g]:top] -= ((R - off) * self._dt) * self.v[:, fp[g]:top]
        return u

    def _boundary_nodes(self):
        """Node indices ``(k, j, i)`` of the three boundary groups (bottom, y-face rows, x-face nodes)."""
        nnz, nny, nnx = self.mesh.node_shape
        jb, ib = np.divmod(np.arange(nny * nnx), nnx)
        bottom = (np.zeros_like(jb), jb, ib)
        k, s, i = np.meshgrid(np.arange(1, nnz), np.array([0, nny - 1]), np.arange(nnx), indexing="ij")
        yrows = (k, s, i)
        k, j, s = np.meshgrid(np.arange(1, nnz), np.arange(1, nny - 1), np.array([0, nnx - 1]), indexing="ij")
        xends = (k, j, s)
        return bottom, yrows, xends

    def _group_views(self):
        """Coefficient arrays of the groups as ``(5, 3, ...)`` views matching :meth:`_boundary_nodes`."""
        return (
            self._bot_coef,
            np.moveaxis(self._yrow_coef[1:], (2, 3), (0, 1)),  # (5, 3, nnz-1, 2, nnx)
            np.moveaxis(self._xend_coef[1:, 1:-1], (3, 4), (0, 1)),  # (5, 3, nnz-1, nny-2, 2)
        )

    def _boundary_field(self, idx: int) -> NDArray[np.float64]:
        """Coefficient ``idx`` (0 free, 1 c_d, 2 k_s, 3 f_b, 4 u_ref) as a nodal field; interior: free = 1, else 0."""
        out = np.full(self.u.shape, 1.0 if idx == 0 else 0.0)
        for (k, j, i), view in zip(self._boundary_nodes(), self._group_views(), strict=True):
            out[:, k, j, i] = view[idx]
        return out

    def _scatter_boundary(self, idx: int, field: NDArray) -> None:
        """Set coefficient ``idx`` of every boundary node from a nodal field (3, nnz, nny, nnx)."""
        for (k, j, i), view in zip(self._boundary_nodes(), self._group_views(), strict=True):
            view[idx] = field[:, k, j, i]

    def _coef_values(self, k: NDArray, j: NDArray, i: NDArray) -> NDArray:
        """``(5, 3) + k.shape`` coefficients (free, c_d, k_s, 0, 0) of boundary nodes ``(k, j, i)``."""
        mesh = self.mesh
        nnz, nny, nnx = mesh.node_shape
        out = np.zeros((5, 3) + k.shape)
        on_x = ((i == 0) | (i == nnx - 1)).astype(float)
        on_y = ((j == 0) | (j == nny - 1)).astype(float)
        on_b = (k == 0).astype(float)
        if self.boundary == "fixed":
            out[0, 0] = 1.0 - on_x
            out[0, 1] = 1.0 - on_y
            out[0, 2] = 1.0
            if self.bottom == "all":
                out[0] *= 1.0 - on_b
            else:
                out[0, 2] *= 1.0 - on_b
            return out
        out[0] = 1.0
        rho, lam, mu, dz = self._rho, self._lam, self._mu, mesh.dz
        cp, cs = np.sqrt((lam + 2 * mu) / rho), np.sqrt(mu / rho)
        Zp = _plane_slab_sum(rho * cp * dz)[k]  # rho c_p integrated over the tributary height
        Zs = _plane_slab_sum(rho * cs * dz)[k]
        ax = on_x * self._Ly[j]
        ay = on_y * self._Lx[i]
        ab = on_b * self._Lx[i] * self._Ly[j]
        out[1, 0] = ax * Zp + ay * Zs + ab * rho[0] * cs[0]
        out[1, 1] = ax * Zs + ay * Zp + ab * rho[0] * cs[0]
        out[1, 2] = (ax + ay) * Zs + ab * rho[0] * cp[0]
        if self.springs:
            R = self._spring_R(k, j, i)
            Zg = _plane_slab_sum(mu * dz)[k] / R  # shear modulus x tributary height / R
            gb = ab * mu[0] / R
            kn, kt = 1.0, 0.5
            out[2, 0] = kn * ax * Zg + kt * ay * Zg + kt * gb
            out[2, 1] = kt * ax * Zg + kn * ay * Zg + kt * gb
            out[2, 2] = kt * (ax + ay) * Zg + kn * gb
        return out

    def _setup_boundary(self) -> None:
        for (k, j, i), view in zip(self._boundary_nodes(), self._group_views(), strict=True):
            view[...] = self._coef_values(k, j, i)

    def _spring_R(self, k: NDArray, j: NDArray, i: NDArray) -> NDArray:
        if self.spring_radius is not None:
            return np.full(k.shape, float(self.spring_radius))
        m = self.mesh
        xc, yc = 0.5 * (m.x[0] + m.x[-1]), 0.5 * (m.y[0] + m.y[-1])
        R = np.sqrt((m.x[i] - xc) ** 2 + (m.y[j] - yc) ** 2 + m.z[k] ** 2)
        return np.maximum(R, 1e-3 * max(m.depth, float(m.x[-1] - m.x[0])))

    def _spring_kappa(self) -> float:
        """max k_s / m over the spring nodes [1/s^2] (added to omega^2 in the time step)."""
        if not self.springs:
            return 0.0
        kappa = 0.0
        nnx = self.mesh.node_shape[2]
        for (k, j, i), view in zip(self._boundary_nodes(), self._group_views(), strict=True):
            m = self._mz[k] * self._mxy[j * nnx + i]
            kappa = max(kappa, float((view[2].max(axis=0) / m).max(initial=0.0)))
        return kappa

    def _far_field_kappa(self) -> float:
        """``max eig(M^-1 K_far)`` of the explicit far field over the pole range [1/s^2], 5 % margin.

        Added to omega^2 in the time step; evaluated with the pole at both ends and the middle of
        :func:`pavement.farfield.pole_range` (the x-end terms grow as the pole approaches an end).
        """
        if self.far_field is None:
            return 0.0
        bn = self._ffc.bnodes
        m = self._mz[bn // self._npl] * self._mxy[bn % self._npl]
        lo, hi = _ff.pole_range(self.mesh)
        return 1.05 * max(self._ffc.omega2_max(m, px) for px in (lo, 0.5 * (lo + hi), hi))

    #: the explicit far field's matrix follows its pole once it has moved this far [m]
    POLE_STEP = 0.02

    @property
    def far_field_pole(self) -> float | None:
        """``x`` of the far field's pole [m] (``boundary="farfield"``), else None.

        Set it to the load centroid as the load travels (the coupling master does, every step); it is
        clamped into :func:`pavement.farfield.pole_range`, and the far-field matrix follows once the
        pole has moved :attr:`POLE_STEP` from where the matrix was last built.
        """
        return None if self._ffc is None else float(self._ff_pole[0])

    @far_field_pole.setter
    def far_field_pole(self, x: float) -> None:
        if self._ffc is None:
            raise ValueError("far_field_pole needs boundary='farfield'")
        px = _ff.clamp_pole(self.mesh, x)
        self._ff_pole[0] = px
        if abs(px - self._ff_pole[1]) >= self.POLE_STEP:
            self._ff_pole[1] = px
            self._ffc_update()

    def far_field_operator(self):
        """``op(ub (nb, 3)) -> K_far ub (nb, 3)`` [N]: this solver's far field for the current pole.

        For :class:`pavement.static.StaticSolver` (``far_field_operator=``), so that a static start
        is the equilibrium of this dynamic model's far field (nodes: ``far_field.boundary_nodes()``).
        """
        if self._ffc is None:
            raise ValueError("far_field_operator needs boundary='farfield'")
        mats = self._ff_data.copy()
        ffc = self._ffc

        def op(ub):
            return -ffc.forces(np.asarray(ub).T, mats=mats).T

        return op

    def _ffc_update(self) -> None:
        c = self._ffc
        _ff.combine_cells(c.terms, c.kind, c.xc, c.lim, float(self._ff_pole[1]), c.x_ends[0], c.x_ends[1], c.margin,
                          self._ff_data)

    def _ff_pre(self) -> None:
        _ff.pre_step(self.u.reshape(3, -1), self._ff_op, self._ff_data, self._ff_scratch, self._ff_fb0, self._ff_ub,
                     self._ff_f, self._ff_coef)

    def _ff_post(self) -> None:
        if not self.track_energy:
            return
        _ff.post_step(self.u.reshape(3, -1), self._ffc.bnodes, self._ff_f, self._ff_ub, self._ff_ub_prev, self._ff_work)

    def _global_omega_max(self, iterations: int = 160) -> float:
        """Largest eigenvalue of ``M^-1 (K + K_s)`` on the free dofs by ``iterations`` Lanczos steps [rad/s].

        The largest Ritz value approaches ``omega_max^2`` from below; for a
        Krylov dimension ``m`` the gap is of order ``(spread)/m^2`` at a
        band edge (about 1e-4 relative here), which the 1 % margin of the
        caller covers. Plain three-term recurrence (no reorthogonalisation:
        lost orthogonality only duplicates converged Ritz values, it never
        exceeds the spectrum), so two vectors of memory.
        """
        free = self._boundary_field(0)
        ks = self._boundary_field(2) if self.springs else None
        nnz, nny, nnx = self.mesh.node_shape
        rm = 1.0 / np.sqrt(self._mz[:, None, None] * self._mxy.reshape(nny, nnx)[None])
        scale = free * rm  # M^-1/2 restricted to the free dofs
        out = np.empty(self.u.shape)
        # the instantaneous stiffness: viscoelastic slabs (and band damping) carry E g_inf in the kernel
        # constants, which are homogeneous of degree 1 in E; the branch recursion never adds more than
        # the instantaneous modulus (its increment factor b_j <= 1)
        ginf = np.array([self.layers[int(li)].g_inf for li in self.mesh.slab_layer])
        inst = [np.ascontiguousarray(a / ginf) for a in (self._lam, self._mu, self._c1, self._c2, self._muf)]

        def matvec(x):
            w = x * scale
            _k.internal_forces(w, w, self._beta0, self._ex_r, self._ex_h, self._ey_r, self._ey_h, self._rz,
                               self._hz, *inst, out)
            f = out
            if ks is not None:
                f = f + ks * w
            if self._ffc is not None:
                bn = self._ffc.bnodes
                f = f.copy()
                f.reshape(3, -1)[:, bn] -= self._ffc.forces(w.reshape(3, -1)[:, bn], mats=self._ff_data)
            return f * scale

        m = int(min(iterations, max(2, int(free.sum()))))
        q = np.random.default_rng(12345).standard_normal(self.u.shape) * free
        q /= np.linalg.norm(q)
        alpha, beta = np.zeros(m), np.zeros(m)
        b = 0.0
        q_prev = np.zeros_like(q)
        for it in range(m):
            w = matvec(q) - b * q_prev
            alpha[it] = np.vdot(q, w)
            w -= alpha[it] * q
            b = float(np.linalg.norm(w))
            beta[it] = b
            if b < 1e-12 * abs(alpha[it]):
                m = it + 1
                break
            q_prev, q = q, w / b
        T = np.diag(alpha[:m]) + np.diag(beta[: m - 1], 1) + np.diag(beta[: m - 1], -1)
        return math.sqrt(float(np.linalg.eigvalsh(T)[-1]))

    # ------------------------------------------------------------------ properties
    @property
    def dt(self) -> float:
        """Time step [s]; setting a value above ``stable_dt`` raises ``ValueError``."""
        return self._dt

    @dt.setter
    def dt(self, value: float) -> None:
        value = float(value)
        if not (value > 0 and math.isfinite(value)):
            raise ValueError(f"dt={value!r} must be > 0 s")
        if self._sc is not None and self._sc_phase != 0 and value != self._dt:
            raise ValueError(f"dt can change only between cycles of the subcycled groups (cycle_phase is {self._sc_phase})")
        if value > self.stable_dt * (1.0 + 1e-12):
            raise ValueError(
                f"dt={value:.6g} s exceeds the stable time step {self.stable_dt:.6g} s "
                f"(critical {self.critical_dt:.6g} s times safety {self.safety})"
            )
        self._set_dt_unchecked(value)

    def _set_dt_unchecked(self, value: float) -> None:
        """Set ``dt`` without the stability check (tests of the stability limit only)."""
        self._dt = float(value)
        mz, cz = self._mz, self._cz
        den = mz + 0.5 * self._dt * cz
        self._qa = (mz - 0.5 * self._dt * cz) / den
        self._qb = self._dt / den
        if self._ve is not None:
            self._ve.set_dt(self._dt)
        if self._sc is not None:
            self._sc_factors()
        if self._groups is not None:
            self._pack()

    @property
    def f_surface(self) -> NDArray[np.float64]:
        """External vertical nodal forces on the surface nodes [N], view (nny, nnx).

        Kept until changed; assign in place (``f_surface[...] = F``) or set
        the property (copied).
        """
        nnz, nny, nnx = self.mesh.node_shape
        return self._fzs[2].reshape(nny, nnx)

    @f_surface.setter
    def f_surface(self, value: NDArray) -> None:
        value = np.asarray(value, dtype=float)
        nnz, nny, nnx = self.mesh.node_shape
        if value.shape != (nny, nnx):
            raise ValueError(f"f_surface must have shape {(nny, nnx)}, got {value.shape}")
        self._fzs[2] = value.ravel()

    @property
    def f_surface_xy(self) -> NDArray[np.float64]:
        """External tangential nodal forces on the surface nodes [N], view (2, nny, nnx): x then y.

        Zero unless set (tyre shear: rolling resistance, braking, traction).
        Kept until changed, like :attr:`f_surface`.
        """
        nnz, nny, nnx = self.mesh.node_shape
        return self._fzs[:2].reshape(2, nny, nnx)

    @f_surface_xy.setter
    def f_surface_xy(self, value: NDArray) -> None:
        value = np.asarray(value, dtype=float)
        nnz, nny, nnx = self.mesh.node_shape
        if value.shape != (2, nny, nnx):
            raise ValueError(f"f_surface_xy must have shape {(2, nny, nnx)}, got {value.shape}")
        self._fzs[:2] = value.reshape(2, -1)

    @property
    def f_ext(self) -> NDArray[np.float64] | None:
        """Optional constant external nodal forces (3, nnz, nny, nnx) [N] (e.g. gravity), or None.

        A full array only when given (no memory or bandwidth otherwise). The
        static boundary reactions of :meth:`set_initial_state` are not stored
        here but per boundary node (``f_b`` of the boundary data).
        """
        if self._ve_sep:
            return self._fc0
        return self._fc if self._has_fc else None

    @f_ext.setter
    def f_ext(self, value: NDArray | None) -> None:
        if value is not None:
            value = np.asarray(value, dtype=float)
            if value.shape != self.u.shape:
                raise ValueError(f"f_ext must have shape {self.u.shape}, got {value.shape}")
        if self._ve_sep:
            # the kernel's constant-force array also carries minus the branch forces
            self._fc0 = None if value is None else np.ascontiguousarray(value.copy())
            self._fc = np.zeros(self.u.shape) if value is None else value.copy()
            self._has_fc = True
            self._apply_branch_forces()
        elif value is None:
            self._fc = np.zeros((3, 1, 1, 1))
            self._has_fc = False
        else:
            self._fc = np.ascontiguousarray(value.copy())
            self._has_fc = True
        if self._groups is not None:
            self._pack()

    def _apply_branch_forces(self) -> None:
        """``_fc = f_ext - f_branches`` on the viscoelastic planes (branch forces of the current histories)."""
        ve = self._ve
        f = ve.compute_forces()
        planes = slice(ve.ka, ve.kb + 1)
        if self._fc0 is None:
            np.negative(f, out=self._fc[:, planes])
        else:
            np.subtract(self._fc0[:, planes], f, out=self._fc[:, planes])

    @property
    def viscoelastic(self) -> MaxwellBranches | None:
        """The Maxwell branches of the viscoelastic layers (histories ``Q`` etc.), or None."""
        return self._ve

    # ------------------------------------------------------------------ kernels
    def internal_forces(self, u: NDArray, v: NDArray | None = None, out: NDArray | None = None) -> NDArray[np.float64]:
        """Internal forces ``K u`` (or ``K (u + beta v)`` if ``v`` is given) [N], shape of ``u``.

        With viscoelastic layers ``K`` is the long-term stiffness (the branch
        forces of the histories are :meth:`MaxwellBranches.compute_forces`).
        """
        u = np.ascontiguousarray(u, dtype=float)
        if u.shape != self.u.shape:
            raise ValueError(f"u must have shape {self.u.shape}, got {u.shape}")
        if out is None:
            out = np.empty_like(u)
        if v is None:
            beta, vv = self._beta0, u
        else:
            beta, vv = self._beta, np.ascontiguousarray(v, dtype=float)
        _k.internal_forces(u, vv, beta, self._ex_r, self._ex_h, self._ey_r, self._ey_h, self._rz, self._hz,
                           self._lam, self._mu, self._c1, self._c2, self._muf, out)
        return out

    def step(self, n: int = 1) -> None:
        """Advance ``n`` central-difference steps with the current loads."""
        n = int(n)
        if n < 0:
            raise ValueError(f"n={n} must be >= 0")
        if n == 0:
            return
        prev = numba.get_num_threads()
        numba.set_num_threads(min(self.threads, self._kblock.size - 1))
        try:
            ve = self._ve
            ff = self._ffc is not None
            if self._sc is not None:
                self._sc_run(n, ff)
            elif (ve is None or ve.fused) and not ff:  # fused histories advance inside the step
                self._steps(n)
            elif ve is None or ve.fused:
                for _ in range(n):
                    self._ff_pre()
                    self._steps(1)
                    self._ff_post()
            else:
                for _ in range(n):
                    ve.begin_step(self.v)
                    if ff:
                        self._ff_pre()
                    self._steps(1)
                    if ff:
                        self._ff_post()
                    ve.update(self.v, self._dt)
                    self._apply_branch_forces()
        finally:
            numba.set_num_threads(prev)
        self.n_steps += n
        self.time += n * self._dt

    def _sc_run(self, n: int, ff: bool) -> None:
        """``n`` fine steps of the subcycled groups; the far field is evaluated once per coarsest cycle."""
        if not ff:
            self._sc_steps(n)
            return
        cycle = int(self._sc_ratio[0])
        left = n
        while left > 0:
            if self._sc_phase == 0:
                self._ff_pre()
            k = min(left, cycle - self._sc_phase)
            self._sc_steps(k)
            left -= k
            if self._sc_phase == 0:
                self._ff_post()

    def _sc_steps(self, n: int) -> None:
        g = self._groups
        self._sc_phase = int(_k.subcycled_steps(
            n, self._sc_phase, g["rates"], self.u, self.v, g["kdamp"], g["plane"], g["slabs"], g["upd"], g["loads"],
            g["trib"], g["bc"], g["work"], g["energy"],
            self._ve.kernel_args() if self._ve is not None and self._ve.fused else self._no_hist,
        ))

    def _steps(self, n: int) -> None:
        g = self._groups
        _k.explicit_steps(
            n, self.u, self.v, g["kdamp"], g["plane"], g["slabs"], g["upd"], g["loads"], g["trib"], g["bc"],
            self._kblock, g["work"], g["energy"],
            self._ve.kernel_args() if self._ve is not None and self._ve.fused else self._no_hist,
        )

    # ------------------------------------------------------------------ state
    def set_initial_state(self, u0: NDArray, f_const: NDArray | None = None) -> None:
        """Start the dynamic analysis from a static state ``u0`` with ``v = 0``.

        ``time`` and ``n_steps`` restart at 0 and the energy accounting restarts
        (its reference energy is the strain energy of ``u0``). ``f_const``
        (3, nnz, nny, nnx) [N] becomes :attr:`f_ext` (e.g. gravity). With
        ``boundary="absorbing"`` the reactions of the static state at the
        (formerly fixed) boundary nodes, ``K u0 - f_surface - f_surface_xy - f_const``, are
        applied there as constant forces and the springs are anchored at
        ``u0``, so ``u0`` is an equilibrium of the dynamic model under the
        current ``f_surface``. Viscoelastic branches start relaxed (zero
        histories): ``u0`` should be the static state of the long-term moduli.
        """
        u0 = np.asarray(u0, dtype=float)
        if u0.shape != self.u.shape:
            raise ValueError(f"u0 must have shape {self.u.shape}, got {u0.shape}")
        self._sc_phase = 0
        self.u[...] = u0
        self.v[...] = 0.0
        if self._ve is not None:
            self._ve.reset()
            self._ve.refresh_field(self.v)
        self.f_ext = f_const
        self.set_static_reference(self.u)
        if self._ffc is not None:
            self._ff_ub_prev[...] = self.u.reshape(3, -1)[:, self._ffc.bnodes].T
            self._ff_work[:] = 0.0
        self.time = 0.0
        self.n_steps = 0
        self._e_transfer = 0.0
        self._reset_energy()

    def set_static_reference(self, u0: NDArray, f_surface_static: NDArray | None = None) -> None:
        """Boundary constants that make ``u0`` an equilibrium (absorbing and far-field boundaries).

        The reactions ``K u0 - f_surface - f_ext`` at the boundary nodes become their constant
        forces ``f_b`` (far field: ``fb0 = r + K_far u0``, the far field's own force added each
        step), and the springs are anchored at ``u0``. The state (``u``, ``v``, histories, time,
        energies) is left as it is. :meth:`set_initial_state` calls it with the initial state;
        :mod:`pavement.window` calls it after each shift with the window's part of the static
        background.

        Parameters
        ----------
        u0 : ndarray (3, nnz, nny, nnx)
            Static displacement [m].
        f_surface_static : ndarray (3, nny, nnx), optional
            Surface nodal forces [N] (x, y, z) ``u0`` is in equilibrium with; default the current
            :attr:`f_surface_xy` and :attr:`f_surface`.
        """
        if self.boundary not in ("absorbing", "farfield"):
            return
        u0 = np.ascontiguousarray(u0, dtype=float)
        if u0.shape != self.u.shape:
            raise ValueError(f"u0 must have shape {self.u.shape}, got {u0.shape}")
        nnz, nny, nnx = self.mesh.node_shape
        fs = self._fzs.reshape(3, nny, nnx) if f_surface_static is None else np.asarray(f_surface_static, dtype=float)
        if fs.shape != (3, nny, nnx):
            raise ValueError(f"f_surface_static must have shape {(3, nny, nnx)}, got {fs.shape}")
        r = self.internal_forces(u0)
        r[:, -1] -= fs
        if self.f_ext is not None:
            r -= self.f_ext
        self._scatter_boundary(3, r)
        self._scatter_boundary(4, u0)
        if self._ffc is not None:
            # f_b = fb0 - K_far u: fb0 = r + K_far u0 (~0 when u0 is the far-field static state)
            bn = self._ffc.bnodes
            ub = u0.reshape(3, -1)[:, bn]
            self._ff_fb0[...] = (r.reshape(3, -1)[:, bn] - self._ffc.forces(ub, mats=self._ff_data)).T

    # ------------------------------------------------------------------ moving-window hooks (pavement.window)
    @property
    def shift_quantum(self) -> int:
        """Element columns of the smallest :meth:`shift_columns` that keeps the far field's coarse cells
        aligned with the physical grid (the coarse x-line spacing; 1 without a far field)."""
        if self._ffc is None:
            return 1
        lx = self._ffc.lines[0]
        return int(lx[1] - lx[0]) if lx.size > 2 else 1

    def shift_columns(self, s: int, u_fill: NDArray, v_fill: NDArray | None = None) -> float:
        """Translate the state ``s`` whole element columns: node column ``i + s`` moves to ``i``.

        For a window moving along +x (``s > 0``; ``s < 0`` moves it back) on a mesh uniform along x,
        whose constants are translation invariant. Everything held per node is moved: ``u``, ``v``,
        the branch histories and the fused field ``W``, the surface loads, the far field's ``u_{n-1}``,
        the subcycling interface planes and the boundary constants (``f_b``, ``u_ref``, the far
        field's ``fb0``; the caller re-derives them with :meth:`set_static_reference`). The ``|s|`` entering node columns get
        ``u_fill`` and ``v_fill`` (default at rest), relaxed histories and no surface load. The energy change of the
        solver's content (kinetic + strain + branch-stored) is added to the ``window_transfer`` term
        of :meth:`energies`, so the balance stays closed (with ``track_energy``).

        Parameters
        ----------
        s : int
            Columns, ``0 < |s| < nnx``.
        u_fill : ndarray (3, nnz, nny, |s|)
            Displacement [m] of the entering node columns (the last ``s`` for ``s > 0``, the first
            ``|s|`` for ``s < 0``).
        v_fill : ndarray (3, nnz, nny, |s|), optional
            Their velocity [m/s] (default 0).

        Returns
        -------
        float
            The energy change [J] (0 without ``track_energy``).
        """
        nnz, nny, nnx = self.mesh.node_shape
        s = int(s)
        if not (0 < abs(s) < nnx):
            raise ValueError(f"shift s={s} must satisfy 0 < |s| < {nnx} (node columns)")
        if self._sc is not None and self._sc_phase != 0:
            raise ValueError(f"shift_columns needs synchronised rate groups (cycle_phase is {self._sc_phase})")
        if self.f_ext is not None:
            raise ValueError("shift_columns needs f_ext=None (a constant nodal force field is not translated)")
        u_fill = np.asarray(u_fill, dtype=float)
        if u_fill.shape != (3, nnz, nny, abs(s)):
            raise ValueError(f"u_fill must have shape {(3, nnz, nny, abs(s))}, got {u_fill.shape}")
        e0 = self._content_energy() if self.track_energy else (0.0, 0.0)
        new = slice(nnx - s, nnx) if s > 0 else slice(0, -s)

        def roll(a, fill=0.0):
            a[...] = np.roll(a, -s, axis=-1)
            a[..., new] = fill

        ffu = ffb = None
        if self._ffc is not None:
            ffu = np.zeros((3, nnz * nny * nnx))
            ffu[:, self._ffc.bnodes] = self._ff_ub_prev.T
            ffu = ffu.reshape(3, nnz, nny, nnx)
            ffb = np.zeros((3, nnz * nny * nnx))
            ffb[:, self._ffc.bnodes] = self._ff_fb0.T
            ffb = ffb.reshape(3, nnz, nny, nnx)
        fb, ur = self._boundary_field(3), self._boundary_field(4)
        ve_state = self._ve.get_state() if self._ve is not None else None
        roll(self.u, u_fill)
        roll(self.v, 0.0 if v_fill is None else np.asarray(v_fill, dtype=float))
        roll(fb)
        roll(ur, u_fill)
        self._scatter_boundary(3, fb)
        self._scatter_boundary(4, ur)
        roll(self._fzs.reshape(3, nny, nnx))
        if ffu is not None:
            roll(ffu, u_fill if v_fill is None else u_fill - self._dt * np.asarray(v_fill, dtype=float))
            self._ff_ub_prev[...] = ffu.reshape(3, -1)[:, self._ffc.bnodes].T
            roll(ffb)
            self._ff_fb0[...] = ffb.reshape(3, -1)[:, self._ffc.bnodes].T
        if self._sc is not None:
            roll(self._sc_iu0)
            roll(self._sc_iu1)
        if ve_state is not None:
            roll(ve_state["ve_Q"])
            if "ve_W" in ve_state:
                roll(ve_state["ve_W"])
            self._ve.set_state(ve_state, self.v)
            if self._ve_sep:
                self._apply_branch_forces()
        if not self.track_energy:
            return 0.0
        e1 = self._content_energy()
        de = (e1[0] - e0[0]) + (e1[1] - e0[1])
        self._e_transfer += de
        # the dissipations are derived from the internal work less the stored energies (energies()): the
        # reference moves with the stored energy the shift brought, so they stay what the steps dissipated
        self._se_ref += e1[1] - e0[1]
        return de

    def _content_energy(self) -> tuple[float, float]:
        """Kinetic and stored (strain + branch-stored) energy of the current state [J]."""
        return self._kinetic(), self._strain_shadow() + (0.0 if self._ve is None else self._ve.stored_energy())

    def surface_uz(self) -> NDArray[np.float64]:
        """View (nny, nnx) of the surface nodes' vertical displacement at ``t_n`` [m]."""
        return self.u[2, -1]

    def surface_vz(self) -> NDArray[np.float64]:
        """View (nny, nnx) of the surface nodes' vertical velocity at ``t_{n-1/2}`` [m/s]."""
        return self.v[2, -1]

    def get_state(self) -> dict[str, NDArray]:
        """Copy of everything needed for an exact (bit-for-bit) restart."""
        return {
            "u": self.u.copy(),
            "v": self.v.copy(),
            "time": np.array(self.time),
            "n_steps": np.array(self.n_steps),
            "dt": np.array(self._dt),
            "f_surface": self._fzs[2].copy(),
            "f_surface_xy": self._fzs[:2].copy(),
            "f_ext": np.zeros(0) if self.f_ext is None else self.f_ext.copy(),
            "boundary_coef": np.concatenate([g[3:].ravel() for g in self._group_views()]),
            "eacc": self._eacc.copy(),
            "energy_ref": np.array([self._e0, self._se_ref, self._emax]),
            "energy_transfer": np.array(self._e_transfer),
            **({} if self._ve is None else self._ve.get_state()),
            **({} if self._ffc is None else {"ff_fb0": self._ff_fb0.copy(), "ff_u_prev": self._ff_ub_prev.copy(),
                                             "ff_work": self._ff_work.copy(), "ff_pole": self._ff_pole.copy()}),
            **({} if self._sc is None else {"sc_phase": np.array(self._sc_phase), "sc_plan": self._sc_signature(),
                                            "sc_iu0": self._sc_iu0.copy(), "sc_iu1": self._sc_iu1.copy()}),
        }

    def _sc_signature(self) -> NDArray[np.int64]:
        return np.array(list(self._sc.first_plane) + list(self._sc.ratio), dtype=np.int64)

    def set_state(self, state: dict[str, NDArray]) -> None:
        """Restore a state from :meth:`get_state` (same mesh and settings)."""
        for key in ("u", "v"):
            if state[key].shape != self.u.shape:
                raise ValueError(f"state[{key!r}] has shape {state[key].shape}, expected {self.u.shape}")
        self.u[...] = state["u"]
        self.v[...] = state["v"]
        if (self._sc is None) != ("sc_phase" not in state) or (
                self._sc is not None and not np.array_equal(state["sc_plan"], self._sc_signature())):
            have = "none" if self._sc is None else self._sc_signature().tolist()
            raise ValueError(f"state was saved with subcycling groups {state['sc_plan'].tolist() if 'sc_plan' in state else 'none'}"
                             f", this solver has {have}")
        self.time = float(state["time"])
        self.n_steps = int(state["n_steps"])
        dt = float(state["dt"])
        self._sc_phase = 0
        if dt != self._dt:
            self.dt = dt
        if self._sc is not None:
            self._sc_phase = int(state["sc_phase"])
            self._sc_iu0[...] = state["sc_iu0"]
            self._sc_iu1[...] = state["sc_iu1"]
        self._fzs[2] = state["f_surface"]
        # states written before the tangential surface forces existed carry none
        self._fzs[:2] = state["f_surface_xy"] if "f_surface_xy" in state else 0.0
        if self._ve is not None:
            if "ve_Q" not in state:
                raise ValueError("state has no viscoelastic histories ('ve_Q') but this model has viscoelastic layers")
            self._ve.set_state(state, self.v)
        self.f_ext = state["f_ext"] if state["f_ext"].size else None
        flat = state["boundary_coef"]
        pos = 0
        for g in self._group_views():
            n = g[3:].size
            g[3:] = flat[pos:pos + n].reshape(g[3:].shape)
            pos += n
        self._eacc[...] = state["eacc"]
        self._e0, self._se_ref, self._emax = (float(x) for x in state["energy_ref"])
        # states written before the moving window existed carry no transfer term
        self._e_transfer = float(state["energy_transfer"]) if "energy_transfer" in state else 0.0
        if self._ffc is not None:
            if "ff_fb0" not in state:
                raise ValueError("state has no far-field entries ('ff_fb0') but this model has boundary='farfield'")
            for key, arr in (("ff_fb0", self._ff_fb0), ("ff_u_prev", self._ff_ub_prev), ("ff_work", self._ff_work),
                             ("ff_pole", self._ff_pole)):
                if state[key].shape != arr.shape:
                    raise ValueError(f"state[{key!r}] has shape {state[key].shape}, expected {arr.shape}")
                arr[...] = state[key]
            self._ffc_update()

    # ------------------------------------------------------------------ energies
    def _kinetic(self) -> float:
        nnz = self.u.shape[1]
        v2 = np.einsum("ckp,ckp->kp", self.v.reshape(3, nnz, -1), self.v.reshape(3, nnz, -1))
        return 0.5 * float(self._mz @ (v2 @ self._mxy))

    def _strain_shadow(self) -> float:
        """``1/2 u_{n+1} . K u_n`` (+ springs), the strain energy paired as the scheme conserves it [J].

        ``u_n = u_{n+1} - dt v_{n+1/2}``; ``K u_n`` comes from the kernel with
        ``beta = -dt`` (no extra displacement array). With subcycling ``u_{n+1}``
        is :meth:`synchronized_u` and each node plane pairs with its group's step
        (``u_n = u_{n+1} - R_g dt v``, one transient field).
        """
        u = self.synchronized_u()
        f = np.empty_like(u)
        dtp = self.plane_dt()
        if self._sc is None:
            _k.internal_forces(u, self.v, np.full(self.mesh.shape[0], -self._dt), self._ex_r, self._ex_h, self._ey_r,
                               self._ey_h, self._rz, self._hz, self._lam, self._mu, self._c1, self._c2, self._muf, f)
        else:
            up = u - dtp[None, :, None, None] * self.v
            _k.internal_forces(up, up, self._beta0, self._ex_r, self._ex_h, self._ey_r, self._ey_h, self._rz, self._hz,
                               self._lam, self._mu, self._c1, self._c2, self._muf, f)
            del up
        se = 0.5 * float(np.vdot(u, f))
        del f
        if self.springs:
            for (k, j, i), g in zip(self._boundary_nodes(), self._group_views(), strict=True):
                u1 = u[:, k, j, i]
                d1 = u1 - g[4]
                d0 = u1 - dtp[k] * self.v[:, k, j, i] - g[4]
                se += 0.5 * float(np.sum(g[2] * d1 * d0))
        return se

    def _reset_energy(self) -> None:
        self._eacc[...] = 0.0
        if self._ffc is not None:
            self._ff_work[:] = 0.0
        if self._ve is not None:
            self._ve.work[:] = 0.0
        self._se_ref = self._strain_shadow()
        self._e0 = self._kinetic() + self._se_ref + (0.0 if self._ve is None else self._ve.stored_energy())
        self._emax = abs(self._e0)

    def energies(self) -> dict[str, float]:
        """Energies since the reference state (construction or :meth:`set_initial_state`) [J].

        Keys: ``kinetic`` (``1/2 v M v`` at ``t_{n-1/2}``), ``strain``
        (``1/2 u_n . K u_{n-1}`` plus springs: the pairing the scheme conserves
        exactly), ``external_work`` (surface loads, ``f_ext``, boundary
        reactions), ``far_field`` (``boundary="farfield"`` only: the energy the
        box gave to the far field, stored there or radiated; included in
        ``total``; with a moving pole the far field is a time-varying
        boundary, so it is reported as a transfer, not as strain energy), ``damping`` = ``damping_alpha`` + ``damping_beta``,
        ``absorbed`` (dashpots), ``internal_work`` (work of the internal and
        spring forces), ``initial`` (energy of the reference state), ``total``
        = kinetic + strain + damping + absorbed, ``window_transfer`` (a moving window's
        solver only, :attr:`moving`: the energy change of the content at its shifts,
        :meth:`shift_columns`), ``balance_error`` = total - external_work - initial - window_transfer
        and ``balance_error_rel`` (relative to the
        largest energy seen by this method).

        The work integrals are accumulated each step with the mid-step
        velocity. ``damping_beta`` (stiffness-proportional) is obtained from
        the scheme's exact identity ``internal_work = strain - strain_ref +
        damping_beta``; with ``beta > 0`` the balance therefore checks the
        kinetic/work bookkeeping only, with ``beta = 0`` it also checks that
        the internal forces are conservative. Without ``track_energy`` the
        path integrals are NaN.

        With viscoelastic layers ``strain`` is the long-term part, the
        branches add ``viscoelastic_stored`` (``1/2 sum_j q_j . K(E g_j) q_j``,
        included in ``total``) and ``damping_viscoelastic`` (creep dissipation:
        the work done on the branches less what they store; part of
        ``damping``); the branch work is part of ``internal_work``, not of
        ``external_work``. Like ``damping_beta`` the dissipation comes from
        that identity, so the balance checks the rest of the bookkeeping. In
        the fused form (:mod:`pavement.viscoelastic`) with Rayleigh ``beta > 0``
        the two dissipations are not separable: ``damping_beta`` holds both
        and ``damping_viscoelastic`` is NaN.
        """
        ke = self._kinetic()
        se = self._strain_shadow()
        if self.track_energy:
            wint, wext, dal, dab = (float(x) for x in self._eacc.sum(axis=0))
            # the kernel saw the far-field forces as boundary forces: their work is the far field's, not external
            eff = -float(self._ff_work[0]) if self._ffc is not None else 0.0
            wext += eff
        else:
            wint = wext = dal = dab = eff = float("nan")
        dbeta = (wint - (se - self._se_ref)) if np.any(self._beta > 0) else 0.0
        ve_stored = dve = 0.0
        if self._ve is not None and self._ve.fused:
            # the branch forces are internal forces of the kernel: its internal work holds their work
            ve_stored = self._ve.stored_energy()
            mixed = wint - (se - self._se_ref) - ve_stored
            if np.any(self._beta > 0):
                dbeta, dve = mixed, float("nan")  # not separable: all in damping_beta, see the docstring
            else:
                dbeta, dve = 0.0, mixed
            total = ke + se + dal + dab + ve_stored + mixed
        elif self._ve is not None:
            # the kernel saw minus the branch forces as external forces: move their work to the internal side
            wve = float(self._ve.work[0]) if self.track_energy else float("nan")
            wext += wve
            wint += wve
            ve_stored = self._ve.stored_energy()
            dve = wve - ve_stored
            total = ke + se + dal + dbeta + dab + ve_stored + dve
        else:
            total = ke + se + dal + dbeta + dab
        if self._ffc is not None:
            total += eff
        bal = total - wext - self._e0 - self._e_transfer
        if math.isfinite(total):
            self._emax = max(self._emax, abs(total), abs(wext + self._e0 + self._e_transfer), ke + abs(se))
        rel = abs(bal) / self._emax if self._emax > 0 else 0.0
        return {
            "kinetic": ke,
            "strain": se,
            "external_work": wext,
            "damping": dal + dbeta + (0.0 if math.isnan(dve) else dve),
            "damping_alpha": dal,
            "damping_beta": dbeta,
            "damping_viscoelastic": dve,
            "viscoelastic_stored": ve_stored,
            "absorbed": dab,
            "internal_work": wint,
            "initial": self._e0,
            "total": total,
            "balance_error": bal,
            "balance_error_rel": rel,
            **({"window_transfer": self._e_transfer} if self.moving else {}),
            **({} if self._ffc is None else {"far_field": eff}),
        }

    def check_health(self) -> None:
        """Raise :class:`InstabilityError` on NaN/inf or runaway kinetic energy."""
        bad = ~np.isfinite(self.v) | ~np.isfinite(self.u)
        if bad.any():
            c, k, j, i = (int(a) for a in np.argwhere(bad)[0])
            self._raise_instability("non-finite displacement/velocity", (i, j, k))
        ke = self._kinetic()
        if self.track_energy:
            wext = float(self._eacc[:, 1].sum())
            bound = abs(self._e0) + abs(wext)
            if ke > 10.0 * bound and ke > 0.0:
                vmag = np.sqrt((self.v ** 2).sum(axis=0))
                k, j, i = (int(a) for a in np.unravel_index(int(np.argmax(vmag)), vmag.shape))
                self._raise_instability(f"runaway kinetic energy {ke:.3e} J > 10 x (initial + external work) {bound:.3e} J", (i, j, k))

    def _raise_instability(self, what: str, node: tuple[int, int, int]) -> None:
        i, j, k = node
        slab = min(k, self.mesh.shape[0] - 1)
        li = int(self.mesh.slab_layer[slab])
        names = self.mesh.layer_names
        layer = names[li] if li < len(names) else self.layers[li].name
        msg = (f"explicit solution unstable at step {self.n_steps}, t={self.time:.6g} s: {what}; worst node (i, j, k)="
               f"{node} in layer {layer!r}; dt={self._dt:.6g} s, stable dt={self.stable_dt:.6g} s")
        logger.error(msg)
        raise InstabilityError(msg, step=self.n_steps, time=self.time, node=node, layer=layer, stable_dt=self.stable_dt)

    # ------------------------------------------------------------------ memory
    def memory_bytes(self) -> int:
        """Bytes held by this solver's arrays."""
        total = 0
        seen: set[int] = set()
        for val in self.__dict__.values():
            if isinstance(val, np.ndarray) and id(val) not in seen:  # some attributes alias others
                seen.add(id(val))
                total += val.nbytes
        if self._ve is not None:
            total += self._ve.memory_bytes()
        return int(total)

    @staticmethod
    def estimate_memory(mesh: LayeredMesh, threads: int | None = None, layers: Sequence[Layer] | None = None,
                        history_dtype: str = "float64", subcycling: str = "off") -> int:
        """Bytes :class:`ExplicitSolver` will allocate for ``mesh`` (without ``f_ext``).

        With ``layers`` given, viscoelastic layers (and band damping) add their
        branch histories and one full nodal field: the fused branch field (both
        in ``history_dtype``) or, in the separate form, the branch-force array
        and the combined histories, forces and old velocities of the region.
        ``subcycling="auto"`` adds the interface planes of :data:`MAX_GROUPS` groups (an upper bound).
        """
        nz, ny, nx = mesh.shape
        nnz, nny, nnx = mesh.node_shape
        npl = nny * nnx
        nn = nnz * npl
        if threads is None:
            threads = numba.get_num_threads()
        nb = int(_blocks(nz, int(threads) if mesh.n_elements >= MIN_PARALLEL_ELEMENTS else 1).size - 1)
        b = 8 * (
            2 * 3 * nn              # u, v
            + nb * _N_BUF * 3 * npl  # force-part planes
            + nb * nny * 12          # x-face scratch
            + 3 * npl                # zero plane
            + 12 * npl               # plane-position arrays (incl. the 3 surface-force rows)
            + 15 * (npl + nnz * 2 * nnx + nnz * nny * 2)  # boundary coefficients
            + 16 * nz + 6 * nnz + nnx + nny + 4 * nnz + 3  # slab/plane constants, tributary lengths, energies
        )
        if subcycling == "auto":
            b += 8 * 2 * (MAX_GROUPS - 1) * 3 * npl  # interface planes at the start and end of the coarse steps
        region = None if layers is None else viscoelastic_slabs(mesh, layers)
        if region is not None:
            tau, g, g_inf = region_weights(mesh, layers)
            m = tau.size
            npr = region[1] - region[0] + 1
            beta = material_arrays(layers, "dynamic").beta[mesh.slab_layer[region[0]:region[1]]]
            size = np.dtype(history_dtype).itemsize
            b += size * m * 3 * npr * npl  # Q
            if fused_form(g, g_inf, beta) is None:
                b += 8 * 3 * nn + 8 * (branch_passes(g)[0].shape[0] + 2) * 3 * npr * npl  # f_c; H, f, v_old
            else:
                b += size * 3 * nn  # W
        return int(b)
