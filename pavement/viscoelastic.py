"""Viscoelastic layers in the explicit solver: generalised Maxwell branches on the element forces.

Model
-----
A layer with Prony terms (:class:`pavement.materials.Layer`, ``prony``) has
the relaxation modulus ``E(t) = E (g_inf + sum_j g_j exp(-t/tau_j))`` at a
constant Poisson's ratio. Its stress is the hereditary integral

    sigma(t) = D(E g_inf) eps(t) + sum_j D(E g_j) int_0^t exp(-(t-s)/tau_j) d eps(s)

With a constant Poisson's ratio the element's (condensed, incompatible-mode)
stiffness is linear in ``E``: ``K_e(E) = E K_e(1)``. The element force is
therefore ``K_e(E g_inf) u_e + sum_j K_e(E g_j) q_{j,e}`` where ``q_j`` is the
exponentially faded history of the *nodal* displacement increments, ``q_j(t)
= int exp(-(t-s)/tau_j) du(s)``: convolution in time commutes with the gather
of element nodes, so the histories are nodal fields (3 per node and
relaxation time) on the node planes of the viscoelastic slabs only, not per
element or integration point. This is exact for the linear model, not an
approximation of it.

Time stepping (central differences, ``du = u_{n+1} - u_n = dt v_{n+1/2}``)::

    q_j <- exp(-dt/tau_j) q_j + tau_j/dt (1 - exp(-dt/tau_j)) du

exact for a displacement linear over the step and unconditionally stable; the
stable step is the one of the instantaneous modulus ``E`` (the explicit
solver computes it with ``E``). The main kernel of :mod:`pavement.kernels`
runs with the long-term moduli ``E g_inf`` in the viscoelastic slabs; the
branch forces ``sum_j K(E g_j) q_j`` are either folded into it (fused form,
below) or computed here by the same internal-force kernel on the region's
planes and applied as (minus) external nodal forces (separate form). When all viscoelastic layers share the same
*normalised* series (one asphalt mix, or several with proportional weights),
one force pass on ``H = sum_j gamma_j q_j`` serves all terms.

Fused form: when moreover every viscoelastic slab has the same ratio
``c = (sum_j g_j) / g_inf`` and the same Rayleigh ``beta``, the branch force
is folded into the main element pass, ``K(E g_inf) (u + beta v) + K(E sum g) H
= K(E g_inf) (u + W)`` with the nodal field ``W = beta v + c H`` on the
region's planes (:func:`pavement.kernels.explicit_steps` reads ``W`` instead of
``v`` in those slabs): no separate force pass. Without Rayleigh ``beta`` in
those slabs any per-slab ``c_k`` fuses too (``W = H``, the slab's factor
``c_k``): this is the case of frequency-band damping (:mod:`pavement.damping`),
whose mechanisms are such branches on every layer. In the fused form the
histories are advanced inside the explicit step, node row by node row right
after the central-difference update (:func:`pavement.kernels.history_rows`),
so they cost no extra pass over the mesh; only ``Q`` (optionally in single
precision) and ``W`` are stored. Otherwise the separate pass is used.

The state at the start of a run (``q_j = 0``) is the fully relaxed one: the
static initial state must then be solved with the long-term moduli
(:meth:`pavement.materials.Layer.long_term`).

Energy: the work done on the branches is accumulated each step; the energy
they store is ``1/2 sum_j q_j . K(E g_j) q_j``; the difference is the
viscous (creep) dissipation, reported by
:meth:`pavement.explicit.ExplicitSolver.energies` as ``damping_viscoelastic``.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from pavement import kernels as _k
from pavement import kernels_ve as _kve
from pavement.materials import Layer, lame_parameters, prony_table
from pavement.mesh import LayeredMesh

__all__ = ["MaxwellBranches", "viscoelastic_slabs", "branch_passes", "fused_form", "region_weights"]

logger = logging.getLogger(__name__)


def viscoelastic_slabs(mesh: LayeredMesh, layers: Sequence[Layer]) -> tuple[int, int] | None:
    """Slab range ``[ka, kb)`` spanning every viscoelastic element slab, or ``None`` if there is none."""
    ve = np.array([layers[int(li)].viscoelastic for li in mesh.slab_layer], dtype=bool)
    if not ve.any():
        return None
    ks = np.nonzero(ve)[0]
    return int(ks[0]), int(ks[-1]) + 1


def branch_passes(g: NDArray) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Force passes of the branch weights ``g`` (nslab, m): ``gamma`` (P, m) and ``scale`` (P, nslab).

    Pass ``p`` acts on ``H_p = sum_j gamma[p, j] q_j`` with the slab moduli
    scaled by ``scale[p]``: one pass (``P = 1``) when the slabs' series are
    proportional, else one per relaxation time.
    """
    m = g.shape[1]
    ve_rows = g[g.sum(axis=1) > 0]
    gamma0 = ve_rows[0] / ve_rows[0].sum()
    if all(np.allclose(row, row.sum() * gamma0, rtol=1e-13, atol=0.0) for row in ve_rows):
        return gamma0[None, :], g.sum(axis=1)[None, :]
    return np.eye(m), g.T.copy()


def fused_form(g: NDArray, g_inf: NDArray, beta_slabs: NDArray) -> tuple[float, float, NDArray[np.float64]] | None:
    """``(beta_w, c_w, factor)`` of the fused form for weights ``g`` (nslab, m), or None (see :meth:`MaxwellBranches.fused_coefficients`)."""
    gamma, scale = branch_passes(g)
    if gamma.shape[0] != 1:
        return None
    ve = g.sum(axis=1) > 0
    c = scale[0][ve] / g_inf[ve]
    b = np.asarray(beta_slabs, dtype=float)[ve]
    if np.all(b == 0.0):
        factor = np.ones(ve.size)
        factor[ve] = c
        return 0.0, 1.0, factor
    if np.all(c == c[0]) and np.all(b == b[0]):
        return float(b[0]), float(c[0]), np.ones(ve.size)
    return None


def region_weights(mesh: LayeredMesh, layers: Sequence[Layer]) -> tuple[NDArray, NDArray, NDArray] | None:
    """``(tau, g, g_inf)`` of the slabs of :func:`viscoelastic_slabs` (``g`` (nslab, m)), or None."""
    region = viscoelastic_slabs(mesh, layers)
    if region is None:
        return None
    tau, g_layer, ginf_layer = prony_table(layers)
    sl = mesh.slab_layer[region[0]:region[1]].astype(np.int64)
    return tau, np.ascontiguousarray(g_layer[sl]), np.ascontiguousarray(ginf_layer[sl])


class MaxwellBranches:
    """Branch histories and forces of the viscoelastic slabs of an explicit model.

    Parameters
    ----------
    mesh : LayeredMesh
    layers : sequence of Layer
        Materials indexed by ``mesh.slab_layer``; ``E`` is the instantaneous modulus.
    formulation : {"incompatible", "full"}
    plane_factors : tuple of 4 ndarray (nny * nnx,)
        ``ex_r, ex_h, ey_r, ey_h`` of the explicit solver (size factors of the plane positions).
    dtype : {numpy.float64, numpy.float32}
        Storage of the histories ``Q`` (arithmetic is double either way). Single
        precision halves their memory and traffic; it rounds each history to
        6e-8 relative, i.e. the branch stresses (a fraction ``sum g`` of the
        stress) to about ``6e-8 sum g`` of the stress.

    Attributes
    ----------
    ka, kb : int
        The viscoelastic slabs ``[ka, kb)``; the histories live on node planes ``ka .. kb``.
    tau : ndarray (m,)
        Relaxation times [s].
    Q : ndarray (m, 3, kb - ka + 1, nny, nnx)
        Branch histories ``q_j`` [m].
    g : ndarray (nslab, m)
        Weights ``g_j`` of each slab of the region (0 in elastic slabs inside it).
    g_inf : ndarray (nslab,)
        Long-term fractions of the region's slabs.
    n_passes : int
        Internal-force passes per step (1 for proportional series).
    """

    def __init__(self, mesh: LayeredMesh, layers: Sequence[Layer], formulation: str, plane_factors,
                 dtype: type = np.float64) -> None:
        region = viscoelastic_slabs(mesh, layers)
        if region is None:
            raise ValueError("no viscoelastic layer in the mesh (no Layer with prony terms)")
        self.ka, self.kb = region
        ka, kb = region
        tau, self.g, self.g_inf = region_weights(mesh, layers)
        sl = mesh.slab_layer[ka:kb].astype(np.int64)
        self.tau = tau
        m = tau.size
        nnz, nny, nnx = mesh.node_shape
        npr = kb - ka + 1
        gamma, scale = branch_passes(self.g)
        self.gamma = np.ascontiguousarray(gamma)
        self.n_passes = int(gamma.shape[0])
        E0 = np.array([layers[int(li)].E for li in sl])
        nu = np.array([layers[int(li)].nu for li in sl])
        lam1, mu1 = lame_parameters(E0, nu)
        c1, c2, muf = _k.formulation_constants(lam1, mu1, formulation)
        # per pass: the constants are homogeneous of degree 1 in E (scale 0 in elastic slabs is exact zero)
        self._const = [tuple(np.ascontiguousarray(a * scale[p]) for a in (lam1, mu1, c1, c2, muf))
                       for p in range(self.n_passes)]
        # per relaxation time (energies): K(E g_j)
        self._const_term = [tuple(np.ascontiguousarray(a * self.g[:, j]) for a in (lam1, mu1, c1, c2, muf))
                            for j in range(m)]
        dz = mesh.dz[ka:kb]
        self._rz = np.ascontiguousarray(0.25 / dz)
        self._hz = np.ascontiguousarray(dz, dtype=float)
        self._beta0 = np.zeros(kb - ka)
        self._pf = tuple(np.ascontiguousarray(a) for a in plane_factors)
        if np.dtype(dtype) not in (np.dtype(np.float64), np.dtype(np.float32)):
            raise ValueError(f"dtype={dtype!r} must be numpy.float64 or numpy.float32")
        self.Q = np.zeros((m, 3, npr, nny, nnx), dtype=dtype)
        # fields of the separate form (dropped by enable_fused, which needs none of them)
        self.H = np.zeros((self.n_passes, 3, npr, nny, nnx))
        self.f = np.zeros((3, npr, nny, nnx))
        self._vold = np.zeros((3, npr, nny, nnx))
        self.work = np.zeros(1)
        self._dt = float("nan")
        self._a = self._hb = np.zeros(m)
        self.fused = False
        self._W = np.zeros((3, 1, 1, 1))
        self._beta_w = 0.0
        self._c_w = 0.0
        self._scale0 = scale[0] if self.n_passes == 1 else None
        logger.info("viscoelastic slabs %d..%d (%d node planes), %d relaxation time(s) %s s, %d force pass(es) per step",
                    ka, kb - 1, npr, m, np.array2string(tau, precision=3), self.n_passes)

    def fused_coefficients(self, beta_slabs: NDArray) -> tuple[float, float, NDArray[np.float64]] | None:
        """``(beta_w, c_w, factor)`` of the fused form, or None where it does not apply.

        The element pass of viscoelastic slab ``k`` then computes
        ``K(E g_inf)(u + factor[k] W)`` with ``W = beta_w v + c_w H``:

        * Rayleigh ``beta = 0`` in every viscoelastic slab: ``W = H`` and
          ``factor[k] = c_k = (sum_j g_j / g_inf)_k`` (any ``c_k``: frequency-band
          damping, :mod:`pavement.damping`, gives every layer the same series);
        * else, when all share ``beta`` and ``c``: ``W = beta v + c H``, ``factor = 1``.

        ``beta_slabs``: Rayleigh ``beta`` of the region's slabs (nslab,) [s];
        ``factor`` has that shape (1 in the region's elastic slabs, unused).
        """
        return fused_form(self.g, self.g_inf, beta_slabs)

    def enable_fused(self, W: NDArray, beta: float, c: float) -> None:
        """Write the fused field ``W = beta v + c H`` into ``W`` (3, nnz, nny, nnx) from now on.

        The histories are then advanced inside the explicit step
        (:func:`pavement.kernels.history_rows` via :meth:`kernel_args`); the
        fields of the separate form (``H``, ``f``) are released.
        """
        self.fused = True
        self._W = W
        self._beta_w = float(beta)
        self._c_w = float(c)
        self.H = None
        self.f = None
        self._vold = None

    def kernel_args(self) -> tuple:
        """The ``hist`` argument of :func:`pavement.kernels.explicit_steps` (fused form)."""
        return (True, self.Q, self._a, self._hb, np.ascontiguousarray(self.gamma[0]), self.ka, self._beta_w, self._c_w,
                self._W)

    def refresh_field(self, v: NDArray) -> None:
        """``W = beta v + c H`` on the region's planes from the current state (fused form)."""
        if self.fused:
            planes = slice(self.ka, self.kb + 1)
            H = np.einsum("j,jcknm->cknm", self.gamma[0], self.Q.astype(float, copy=False))
            np.multiply(v[:, planes], self._beta_w, out=self._W[:, planes])
            self._W[:, planes] += self._c_w * H

    # ------------------------------------------------------------------ stepping
    def set_dt(self, dt: float) -> None:
        """Update factors of the history recursion for step ``dt`` [s]."""
        self._dt = float(dt)
        r = self._dt / self.tau
        self._a = np.exp(-r)
        self._b = -np.expm1(-r) / r
        self._hb = -self.tau * np.expm1(-r)  # b dt

    def _pass(self, field: NDArray, const, out: NDArray) -> NDArray:
        lam, mu, c1, c2, muf = const
        ex_r, ex_h, ey_r, ey_h = self._pf
        _k.internal_forces(field, field, self._beta0, ex_r, ex_h, ey_r, ey_h, self._rz, self._hz, lam, mu, c1, c2, muf, out)
        return out

    def compute_forces(self) -> NDArray[np.float64]:
        """Branch forces ``f = sum_j K(E g_j) q_j`` [N] of the current histories into :attr:`f`, (3, npr, nny, nnx)."""
        if self.n_passes == 1:
            return self._pass(self.H[0], self._const[0], self.f)
        self.f[...] = 0.0
        fp = np.empty_like(self.f)
        for p in range(self.n_passes):
            self.f += self._pass(self.H[p], self._const[p], fp)
        return self.f

    def begin_step(self, v: NDArray) -> None:
        """Keep the region's ``v_{n-1/2}`` (from the mesh velocity ``v``, 3 x nnz x nny x nnx) for the work integral."""
        self._vold[...] = v[:, self.ka:self.kb + 1]

    def update(self, v: NDArray, dt: float) -> None:
        """Advance the histories with the mid-step velocity ``v`` (3, nnz, nny, nnx) of a step ``dt`` [s]."""
        if dt != self._dt:
            self.set_dt(dt)
        if self.fused:  # the explicit step does this itself; here for callers outside it
            npl = v.shape[2] * v.shape[3]
            for kp in range(self.ka, self.kb + 1):
                _k.history_rows(v, kp, 0, npl, self.Q, self._a, self._hb, np.ascontiguousarray(self.gamma[0]), self.ka,
                                self._beta_w, self._c_w, self._W)
            return
        _kve.branch_update(self.Q, self._a, self._b, self.gamma, v, self._vold, self.ka, self._dt, self.f, self.H,
                           self.work, 1 if self.fused else 0, self._W, self._beta_w, self._c_w)

    def reset(self) -> None:
        """Relaxed state: zero histories and branch work."""
        self.Q[...] = 0.0
        if not self.fused:
            self.H[...] = 0.0
            self.f[...] = 0.0
        self.work[:] = 0.0

    def _refresh(self) -> None:
        if not self.fused:
            np.einsum("pj,jcknm->pcknm", self.gamma, self.Q.astype(float, copy=False), out=self.H)

    # ------------------------------------------------------------------ outputs
    def stored_energy(self) -> float:
        """Energy held by the branches ``1/2 sum_j q_j . K(E g_j) q_j`` [J]."""
        e = 0.0
        fp = np.empty(self.Q.shape[1:])  # transient: one field of the region
        for j in range(self.tau.size):
            q = np.ascontiguousarray(self.Q[j], dtype=float)
            e += 0.5 * float(np.vdot(q, self._pass(q, self._const_term[j], fp)))
        return e

    def get_state(self) -> dict[str, NDArray]:
        """Histories and branch work (fused form: also the region's ``W``, so a restart is bit-identical)."""
        out = {"ve_Q": self.Q.copy(), "ve_work": self.work.copy()}
        if self.fused:
            out["ve_W"] = self._W[:, self.ka:self.kb + 1].copy()
        return out

    def set_state(self, state: dict[str, NDArray], v: NDArray | None = None) -> None:
        """Restore :meth:`get_state`; ``v`` (the solver's velocity) rebuilds ``W`` where the state has none."""
        if state["ve_Q"].shape != self.Q.shape:
            raise ValueError(f"state['ve_Q'] has shape {state['ve_Q'].shape}, expected {self.Q.shape}")
        self.Q[...] = state["ve_Q"]
        self.work[:] = state["ve_work"]
        self._refresh()
        if self.fused:
            if "ve_W" in state:
                self._W[:, self.ka:self.kb + 1] = state["ve_W"]
            elif v is not None:
                self.refresh_field(v)
        else:
            self.compute_forces()

    def memory_bytes(self) -> int:
        """Bytes of the branch arrays (the fused field ``W`` belongs to the solver)."""
        return int(sum(a.nbytes for a in (self.Q, self.H, self.f, self._vold) if a is not None))

    def describe(self) -> str:
        how = "fused into the element pass" if self.fused else f"{self.n_passes} force pass(es) per step"
        return f"{self.tau.size} relaxation time(s) in slabs {self.ka}..{self.kb - 1}, {how}"

