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
``v`` in those slabs): no separate force pass. Otherwise the separate pass is
used.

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

__all__ = ["MaxwellBranches", "viscoelastic_slabs"]

logger = logging.getLogger(__name__)


def viscoelastic_slabs(mesh: LayeredMesh, layers: Sequence[Layer]) -> tuple[int, int] | None:
    """Slab range ``[ka, kb)`` spanning every viscoelastic element slab, or ``None`` if there is none."""
    ve = np.array([layers[int(li)].viscoelastic for li in mesh.slab_layer], dtype=bool)
    if not ve.any():
        return None
    ks = np.nonzero(ve)[0]
    return int(ks[0]), int(ks[-1]) + 1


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

    def __init__(self, mesh: LayeredMesh, layers: Sequence[Layer], formulation: str, plane_factors) -> None:
        region = viscoelastic_slabs(mesh, layers)
        if region is None:
            raise ValueError("no viscoelastic layer in the mesh (no Layer with prony terms)")
        self.ka, self.kb = region
        ka, kb = region
        tau, g_layer, ginf_layer = prony_table(layers)
        sl = mesh.slab_layer[ka:kb].astype(np.int64)
        self.tau = tau
        self.g = np.ascontiguousarray(g_layer[sl])
        self.g_inf = np.ascontiguousarray(ginf_layer[sl])
        m = tau.size
        nnz, nny, nnx = mesh.node_shape
        npr = kb - ka + 1
        # force passes: gamma (P, m) combination of the histories, scale (P, nslab) of the slab moduli
        ve_rows = self.g[self.g.sum(axis=1) > 0]
        gamma0 = ve_rows[0] / ve_rows[0].sum()
        proportional = all(np.allclose(row, row.sum() * gamma0, rtol=1e-13, atol=0.0) for row in ve_rows)
        if proportional:
            gamma = gamma0[None, :]
            scale = self.g.sum(axis=1)[None, :]
        else:
            gamma = np.eye(m)
            scale = self.g.T.copy()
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
        self.Q = np.zeros((m, 3, npr, nny, nnx))
        self.H = np.zeros((self.n_passes, 3, npr, nny, nnx))
        self.f = np.zeros((3, npr, nny, nnx))
        self._fp = np.zeros((3, npr, nny, nnx))
        self._vold = np.zeros((3, npr, nny, nnx))
        self.work = np.zeros(1)
        self._dt = float("nan")
        self.fused = False
        self._W = np.zeros((3, 1, 1, 1))
        self._beta_w = 0.0
        self._c_w = 0.0
        self._scale0 = scale[0] if self.n_passes == 1 else None
        logger.info("viscoelastic slabs %d..%d (%d node planes), %d relaxation time(s) %s s, %d force pass(es) per step",
                    ka, kb - 1, npr, m, np.array2string(tau, precision=3), self.n_passes)

    def fused_coefficients(self, beta_slabs: NDArray) -> tuple[float, float] | None:
        """``(beta, c)`` of the fused form if every viscoelastic slab shares them, else None.

        ``beta_slabs``: Rayleigh ``beta`` of the region's slabs (nslab,) [s].
        """
        if self.n_passes != 1:
            return None
        ve = self.g.sum(axis=1) > 0
        c = self._scale0[ve] / self.g_inf[ve]
        b = np.asarray(beta_slabs, dtype=float)[ve]
        if np.all(c == c[0]) and np.all(b == b[0]):
            return float(b[0]), float(c[0])
        return None

    def enable_fused(self, W: NDArray, beta: float, c: float) -> None:
        """Write the fused field into ``W`` (3, nnz, nny, nnx) from now on (see the module docstring)."""
        self.fused = True
        self._W = W
        self._beta_w = float(beta)
        self._c_w = float(c)

    def refresh_field(self, v: NDArray) -> None:
        """``W = beta v + c H`` on the region's planes from the current state (fused form)."""
        if self.fused:
            planes = slice(self.ka, self.kb + 1)
            np.multiply(v[:, planes], self._beta_w, out=self._W[:, planes])
            self._W[:, planes] += self._c_w * self.H[0]

    # ------------------------------------------------------------------ stepping
    def set_dt(self, dt: float) -> None:
        """Update factors of the history recursion for step ``dt`` [s]."""
        self._dt = float(dt)
        r = self._dt / self.tau
        self._a = np.exp(-r)
        self._b = -np.expm1(-r) / r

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
        for p in range(self.n_passes):
            self.f += self._pass(self.H[p], self._const[p], self._fp)
        return self.f

    def begin_step(self, v: NDArray) -> None:
        """Keep the region's ``v_{n-1/2}`` (from the mesh velocity ``v``, 3 x nnz x nny x nnx) for the work integral."""
        self._vold[...] = v[:, self.ka:self.kb + 1]

    def update(self, v: NDArray, dt: float) -> None:
        """Advance the histories with the mid-step velocity ``v`` (3, nnz, nny, nnx) of a step ``dt`` [s]."""
        if dt != self._dt:
            self.set_dt(dt)
        _kve.branch_update(self.Q, self._a, self._b, self.gamma, v, self._vold, self.ka, self._dt, self.f, self.H,
                           self.work, 1 if self.fused else 0, self._W, self._beta_w, self._c_w)

    def reset(self) -> None:
        """Relaxed state: zero histories and branch work."""
        self.Q[...] = 0.0
        self.H[...] = 0.0
        self.f[...] = 0.0
        self.work[:] = 0.0

    def _refresh(self) -> None:
        np.einsum("pj,jcknm->pcknm", self.gamma, self.Q, out=self.H)

    # ------------------------------------------------------------------ outputs
    def stored_energy(self) -> float:
        """Energy held by the branches ``1/2 sum_j q_j . K(E g_j) q_j`` [J]."""
        e = 0.0
        for j in range(self.tau.size):
            e += 0.5 * float(np.vdot(self.Q[j], self._pass(self.Q[j], self._const_term[j], self._fp)))
        return e

    def get_state(self) -> dict[str, NDArray]:
        return {"ve_Q": self.Q.copy(), "ve_work": self.work.copy()}

    def set_state(self, state: dict[str, NDArray]) -> None:
        if state["ve_Q"].shape != self.Q.shape:
            raise ValueError(f"state['ve_Q'] has shape {state['ve_Q'].shape}, expected {self.Q.shape}")
        self.Q[...] = state["ve_Q"]
        self.work[:] = state["ve_work"]
        self._refresh()
        if not self.fused:
            self.compute_forces()

    def memory_bytes(self) -> int:
        return int(self.Q.nbytes + self.H.nbytes + self.f.nbytes + self._fp.nbytes + self._vold.nbytes)

    def describe(self) -> str:
        how = "fused into the element pass" if self.fused else f"{self.n_passes} force pass(es) per step"
        return f"{self.tau.size} relaxation time(s) in slabs {self.ka}..{self.kb - 1}, {how}"

