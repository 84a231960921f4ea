"""The fused explicit step (pavement.kernels.explicit_steps, through ExplicitSolver.step) against a NumPy oracle.

One small graded box with every update path of the single-rate step switched on at once: absorbing
boundary (dashpots and springs), the static reactions of a preloaded start as constant boundary forces,
Rayleigh mass and stiffness damping, band damping (fused Maxwell histories, whose field ``w`` replaces the
velocity in the viscoelastic slabs), constant nodal forces, tangential and normal surface forces, and energy
tracking. The oracle writes the same model as whole-field NumPy expressions: the element forces of
:func:`pavement.kernels.internal_forces_numpy` (the vectorised closed form, no loops, chunks, buffers or
argument groups) and the update formula of :func:`pavement.kernels.coef_update` on every node. It guards
the plumbing of the kernels' argument groups: a group member passed to the wrong place changes the numbers
far above round-off.
"""

from __future__ import annotations

import numpy as np

from pavement.damping import band_damped_layer
from pavement.explicit import ExplicitSolver
from pavement.kernels import internal_forces_numpy
from pavement.materials import Layer, table1_layers
from pavement.mesh import layered_mesh


def _layers():
    """Table 1's asphalt and base band-damped (2 %, 2-100 Hz), the lower layers with Rayleigh alpha and beta."""
    t1 = table1_layers()[:4]
    out = [band_damped_layer(ly, 0.02, 2.0, 100.0) for ly in t1[:2]]
    for ly in t1[2:]:
        out.append(Layer(ly.name, ly.thickness, E=ly.E, E_static=ly.E_static, nu=ly.nu, rho=ly.rho, alpha=3.0,
                         beta=2e-5))
    return out


class Oracle:
    """The same step in NumPy: ``v <- free ((m - h) v + dt f) / (m + h)``, ``u <- u + dt v`` on every node with
    ``f = f_ext + f_b - K u - K_beta x - k_s (u - u_ref)``, ``h = dt/2 (c_alpha + c_d)`` (``c_d = k_s = f_b = 0``
    inside, where this is the interior update ``qa v + qb/(Lx Ly) (f_ext - f_int)`` rearranged), ``x = w`` in
    the viscoelastic slabs and ``v`` elsewhere, then the Maxwell histories ``q_j <- a_j q_j + (b_j dt) v``,
    ``w <- beta_w v + c_w sum_j gamma_j q_j`` on the viscoelastic planes (:func:`pavement.kernels.history_rows`)."""

    def __init__(self, s: ExplicitSolver, f_ext: np.ndarray):
        self.s = s
        nnz, nny, nnx = s.mesh.node_shape
        mxy = s._mxy.reshape(nny, nnx)[None]
        self.m = s._mz[:, None, None] * mxy
        self.ca = s._cz[:, None, None] * mxy
        self.free, self.cd, self.ks, self.fb, self.ur = (s._boundary_field(i) for i in range(5))
        self.f = f_ext.copy()
        self.f[:, -1] += np.concatenate([s.f_surface_xy, s.f_surface[None]])
        self.u, self.v = s.u.copy(), s.v.copy()
        ve = s.viscoelastic
        self.planes = slice(ve.ka, ve.ka + ve.Q.shape[2])
        self.q = ve.Q.astype(float)
        self.w = np.zeros_like(self.u)
        self.w[:, self.planes] = s._wfield[:, self.planes]
        self.a, self.hb, self.g = ve._a, ve._hb, np.asarray(ve.gamma[0], float)
        self.beta_w, self.c_w = ve._beta_w, ve._c_w
        on_w = s._use_w
        self.bv = np.where(on_w, 0.0, s._beta_k)
        self.bw = np.where(on_w, s._beta_k, 0.0)

    def _K(self, x, scale):
        """``sum_k K_k(scale_k lam_k, scale_k mu_k) x`` [N]: one slab at a time (the element forces are linear in
        the moduli; slabs with ``scale_k = 0`` add nothing)."""
        m, s = self.s.mesh, self.s
        out = np.zeros_like(x)
        for k in np.nonzero(np.broadcast_to(scale, s._lam.shape))[0]:
            sk = float(np.broadcast_to(scale, s._lam.shape)[k])
            out[:, k:k + 2] += internal_forces_numpy(x[:, k:k + 2], m.dx, m.dy, m.dz[k:k + 1], sk * s._lam[k:k + 1],
                                                     sk * s._mu[k:k + 1], s.formulation)
        return out

    def step(self):
        s, dt = self.s, self.s.dt
        fi = self._K(self.u, 1.0) + self._K(self.v, self.bv) + self._K(self.w, self.bw)
        f = self.f + self.fb - fi - self.ks * (self.u - self.ur)
        h = 0.5 * dt * (self.ca + self.cd)
        self.v = self.free * (((self.m - h) * self.v + dt * f) / (self.m + h))
        self.u = self.u + dt * self.v
        vp = self.v[:, self.planes]
        self.q = self.a[:, None, None, None, None] * self.q + self.hb[:, None, None, None, None] * vp[None]
        self.w[:, self.planes] = self.beta_w * vp + self.c_w * np.einsum("j,jcknm->cknm", self.g, self.q)


def _preloaded(track_energy=True):
    """The solver on a small graded box, started off equilibrium from a preloaded state; returns it and f_ext."""
    mesh = layered_mesh(1.6, 1.0, (0.15, 0.34, 0.2, 0.5), h_fine=0.12, h_max=0.3, growth=1.3)
    s = ExplicitSolver(mesh, _layers(), boundary="absorbing", threads=1, track_energy=track_energy)
    ve = s.viscoelastic
    assert ve is not None and ve.fused and s._use_w.any() and (s._beta_k[~s._use_w] > 0).any()
    assert s.springs and s.subcycling_plan is None
    rng = np.random.default_rng(11)
    nnz, nny, nnx = mesh.node_shape
    fz = np.zeros((nny, nnx))
    fz[nny // 2 - 1:nny // 2 + 2, nnx // 2 - 1:nnx // 2 + 2] = -4e4
    s.f_surface = fz
    s.f_surface_xy = rng.uniform(-3e3, 3e3, (2, nny, nnx))
    f_ext = np.zeros(s.u.shape)
    f_ext[2] = rng.uniform(-50.0, 0.0, s.u.shape[1:])
    u0 = 1e-5 * rng.standard_normal(s.u.shape)
    s.set_initial_state(u0, f_ext)  # static reactions of u0 become the boundary forces f_b
    s.v[...] = 1e-4 * rng.standard_normal(s.v.shape)
    s.u[...] = u0 + 1e-6 * rng.standard_normal(s.u.shape)  # off equilibrium, springs anchored at u0
    ve.refresh_field(s.v)
    return s, f_ext


def _assert_matches(s, oracle):
    """u, v and the histories equal the oracle's to 1e-10 of their largest value."""
    for name, got, ref in (("u", s.u, oracle.u), ("v", s.v, oracle.v), ("q", s.viscoelastic.Q, oracle.q)):
        scale = np.abs(ref).max()
        assert scale > 0 and np.abs(got - ref).max() < 1e-10 * scale, name


def test_fused_step_with_every_single_rate_feature_matches_the_numpy_oracle():
    """40 steps from a preloaded, moving start: u, v and the histories of the solver equal the oracle's to
    round-off (1e-10 of the largest value: the kernels sum the same terms in another order, the oracle runs
    the beta term as separate passes of the element forces, which are linear in the moduli). The start is
    off equilibrium (random u and v), so every term is active from the first step, and the check that
    each term matters keeps the test meaningful: dropping the beta pass of either field, the springs, the
    static boundary forces or the dashpots moves the result by more than 1e-6."""
    s, f_ext = _preloaded()
    oracle = Oracle(s, f_ext)
    assert np.abs(oracle.fb).max() > 0 and np.abs(oracle.ks).max() > 0 and np.abs(oracle.cd).max() > 0
    for _ in range(40):
        oracle.step()
    s.step(40)
    _assert_matches(s, oracle)
    assert np.abs(s._eacc).max() > 0  # the energy increments were accumulated on the way

    # the comparison tests the plumbing only if each term matters: dropping one (one step from the same
    # state) changes v by far more than the tolerance above
    base = Oracle(s, f_ext)
    base.step()
    for name in ("bv", "bw", "ks", "fb", "cd"):
        o = Oracle(s, f_ext)
        setattr(o, name, 0.0 * getattr(o, name))
        o.step()
        assert np.abs(o.v - base.v).max() > 1e-6 * np.abs(base.v).max(), name


def test_replaced_arrays_reach_the_kernel():
    """The argument groups hold the solver's arrays: what replaces an array (a new ``dt`` with its update
    factors, new constant forces, energy tracking switched) must reach the next step (a stale group would
    step with the old ``dt`` or forces: far off the oracle, or leave ``eacc`` unchanged)."""
    s, f_ext = _preloaded(track_energy=False)
    s.step(3)
    assert not np.abs(s._eacc).any()  # tracking off: nothing accumulated
    s.dt = 0.6 * s.dt
    f_ext = 2.0 * f_ext
    s.f_ext = f_ext
    s.track_energy = True
    oracle = Oracle(s, f_ext)
    for _ in range(10):
        oracle.step()
    s.step(10)
    _assert_matches(s, oracle)
    assert np.abs(s._eacc).max() > 0
