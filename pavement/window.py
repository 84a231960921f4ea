"""A moving active window: the explicit solver computes only where the vehicle is.

A truck crossing a long pavement (the paper's Model 3: 200 m) disturbs only a few tens of metres
around it at any time. :class:`MovingWindow` steps an :class:`~pavement.explicit.ExplicitSolver`
on a sub-mesh covering ``[x_rear - behind, x_front + ahead]`` (plus a hysteresis of one shift) and
keeps the rest of the pavement as a *background* displacement field of the full mesh (24 bytes per
node): the static initial state ahead of the window, the state the window left behind it (frozen).

Shift
-----
The full mesh must be uniform along x (every element column the same length ``h``), so the
window's constants are translation invariant and a shift by ``s`` whole columns is a re-indexing
(:meth:`ExplicitSolver.shift_columns`): the state moves ``s`` node columns back, the ``s`` columns
leaving behind are written into the background, the ``s`` entering ahead come from it at rest
(``v = 0``, relaxed branch histories). The window shifts once the rear contact has moved ``s``
columns (hysteresis), ``s`` a multiple of the far field's coarse cell (:attr:`ExplicitSolver.shift_quantum`)
so that its cells stay aligned with the physical grid. The inner solver keeps the coordinates of
its first position; :attr:`mesh` has the current ones, and everything addressed in x (the far
field's pole, :meth:`shift_to`) is translated by :attr:`offset`.

Window ends
-----------
The cut planes ``x = x_a, x_b`` carry the inner solver's own boundary (``boundary="farfield"``: the
infinite elements of the x-ends and Lysmer dashpots; ``"absorbing"``: the dashpots). After every
shift the boundary constants are re-derived (:meth:`ExplicitSolver.set_static_reference`): with the
far field from the unloaded state (they vanish: the boundary forces are the far field's own
``-K_far u``, as in a full model whose static start is an equilibrium of the same far field, and the
x-end elements at the cut planes act as a half-space beyond them); with dashpots from the static
background ``u_s``, which stays an equilibrium, its dynamic part ``u - u_s`` seeing the dashpots.
The bottom and the y sides are those of the full model. Measured against the full model in
``tests/test_window.py`` and docs/window.md.

Outputs outside the window
--------------------------
:meth:`full_u` composes the background and the window: a point the window has left keeps the value
it had when it left (frozen); a point ahead keeps its static value until the window reaches it.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from pavement import farfield as _ff
from pavement.explicit import ExplicitSolver
from pavement.materials import Layer
from pavement.mesh import LayeredMesh

__all__ = ["MovingWindow", "window_columns", "full_far_field_operator", "UNIFORM_RTOL"]

logger = logging.getLogger(__name__)

#: relative tolerance of the uniform x spacing a window needs
UNIFORM_RTOL = 1e-9
_BOUNDARIES = ("farfield", "absorbing")


def _uniform_h(mesh: LayeredMesh) -> float:
    dx = mesh.dx
    h = float(dx.mean())
    if not np.all(np.abs(dx - h) <= UNIFORM_RTOL * h):
        raise ValueError(f"solver.window needs a mesh uniform along x (every element column the same length); "
                         f"this one has dx from {float(dx.min()):.6g} to {float(dx.max()):.6g} m (mesh x fine "
                         f"region must cover the whole length)")
    return h


def window_columns(h: float, ahead: float, behind: float, span: float, quantum: int) -> int:
    """Element columns of a window [-]: ``ahead + span + behind`` in columns of ``h`` [m], plus one shift.

    Parameters
    ----------
    h : float
        Element column length [m].
    ahead, behind : float
        Lengths ahead of the front contact and behind the rear contact [m].
    span : float
        Distance from the rear to the front contact [m].
    quantum : int
        Columns of one shift (the hysteresis).
    """
    return int(math.ceil((ahead + behind + span) / h - 1e-9)) + int(quantum)


def full_far_field_operator(full_mesh: LayeredMesh, layers: Sequence[Layer], pole: tuple[float, float] | None = None,
                            fraction: float = _ff.COARSE_FRACTION):
    """``op(ub (nb, 3)) -> K_far ub (nb, 3)`` [N]: the explicit far field a full-mesh solver would have.

    For the static start of a windowed run (:class:`pavement.static.StaticSolver`,
    ``far_field_operator=``): the same coarse far field, pole and long-term moduli as
    :meth:`ExplicitSolver.far_field_operator` of an :class:`ExplicitSolver` on ``full_mesh``, without
    building that solver (nodes: ``far_field(full_mesh).boundary_nodes()``).
    """
    p0 = _ff.default_pole(full_mesh) if pole is None else (float(pole[0]), float(pole[1]))
    px = _ff.clamp_pole(full_mesh, p0[0])
    ffc = _ff.CoarseFarField.of(full_mesh, tuple(ly.long_term() for ly in layers), p0[1], fraction)
    mats = ffc.matrices(px)

    def op(ub):
        return -ffc.forces(np.asarray(ub).T, mats=mats).T

    return op


class MovingWindow:
    """An explicit solver on a window of a long, x-uniform mesh, moving with the load.

    Parameters
    ----------
    full_mesh : LayeredMesh
        The whole pavement; uniform along x.
    layers : sequence of Layer
        Materials (as :class:`~pavement.explicit.ExplicitSolver`).
    ahead, behind : float
        Least length kept ahead of the front contact and behind the rear contact [m], > 0.
    x_front, x_rear : float
        Initial x of the front-most and rear-most contacts [m] (``x_rear <= x_front``); their
        distance is the span of the window.
    boundary : {"farfield", "absorbing"}
        Boundary of the full model (bottom, y sides) and of the window's cut planes (module docstring).
    shift : int, optional
        Columns per shift (default :attr:`ExplicitSolver.shift_quantum`, the far field's coarse cell);
        must be a multiple of it.
    **solver_kw
        Further :class:`~pavement.explicit.ExplicitSolver` arguments (``dt``, ``safety``, ``threads``,
        ``subcycling``, ``history_dtype``, ``track_energy``, ``far_field_fraction``, ...). ``springs``
        need ``spring_radius`` (a spring radius measured from the window's centre would move with it).

    Attributes
    ----------
    solver : ExplicitSolver
        The window's solver (its own coordinates: those of the first position).
    i0 : int
        Index of the window's first node column in the full mesh.
    background : ndarray (3, nnz, nny, nnx_full)
        Displacement [m] of the full mesh outside the window (static ahead, frozen behind).
    shifts : int
        Shifts made since construction.
    """

    def __init__(self, full_mesh: LayeredMesh, layers: Sequence[Layer], *, ahead: float, behind: float,
                 x_front: float, x_rear: float, boundary: str = "farfield", shift: int | None = None,
                 **solver_kw) -> None:
        for name, val in (("ahead", ahead), ("behind", behind)):
            if not (isinstance(val, (int, float)) and val > 0 and math.isfinite(val)):
                raise ValueError(f"solver.window.{name}={val!r} must be > 0 m")
        if boundary not in _BOUNDARIES:
            raise ValueError(f"a moving window needs boundary in {_BOUNDARIES} (its cut planes absorb), got {boundary!r}")
        if not (x_rear <= x_front):
            raise ValueError(f"x_rear={x_rear!r} must be <= x_front={x_front!r} m")
        if solver_kw.get("springs", True) and boundary == "absorbing" and solver_kw.get("spring_radius") is None:
            raise ValueError("a moving window with boundary='absorbing' needs springs=False or a spring_radius "
                             "(the default radius is measured from the box centre, which would move with the window)")
        h = _uniform_h(full_mesh)
        self.full_mesh = full_mesh
        self.h = h
        self.ahead, self.behind = float(ahead), float(behind)
        self.span = float(x_front - x_rear)
        nx = full_mesh.shape[2]
        if shift is not None and not (isinstance(shift, (int, np.integer)) and shift >= 1):
            raise ValueError(f"shift={shift!r} must be an integer >= 1 (element columns)")
        # the far field's coarse x spacing (at most half the depth) from a short probe window: cheap to build
        n_probe = min(nx, 4 * int(math.ceil(0.5 * full_mesh.depth / h)) + 2)
        quantum = ExplicitSolver(self._sub_mesh(0, n_probe), layers, boundary=boundary,
                                 **dict(solver_kw, threads=1, dt=None)).shift_quantum
        q = quantum if shift is None else int(shift)
        if q % quantum:
            raise ValueError(f"shift={shift!r} must be a multiple of the far field's coarse cell ({quantum} columns)")
        nwc = window_columns(h, self.ahead, self.behind, self.span, q)
        if nwc > nx:
            raise ValueError(f"solver.window: ahead + behind + the vehicle's span ({self.ahead:g} + {self.behind:g} + "
                             f"{self.span:g} m) plus one shift needs {nwc} element columns of {h:g} m; the mesh has "
                             f"{nx} ({nx * h:g} m)")
        i0 = self._start_column(x_rear, nwc)
        sub = self._sub_mesh(i0, nwc)
        if boundary == "farfield" and nwc < nx:
            # the far field keeps its pole this far from the window's ends (pavement.farfield.pole_range): the
            # load centroid, between the rear and the front contact, must lie in that range
            margin = _ff.pole_range(sub)[0] - float(sub.x[0])
            for name, val in (("ahead", self.ahead), ("behind", self.behind)):
                if val < margin - 1e-9:
                    raise ValueError(f"solver.window.{name}={val:g} m must be >= {margin:g} m: the far field's pole (the "
                                     f"load centroid) must stay max(depth, half width) = {margin:g} m from the window's ends")
        solver = ExplicitSolver(sub, layers, boundary=boundary, **solver_kw)
        if solver.shift_quantum != quantum:
            raise AssertionError(f"far-field coarse spacing {solver.shift_quantum} of the window differs from the "
                                 f"probe's {quantum}")
        self.solver = solver
        solver.moving = True
        self.quantum = q
        self.n_columns = nwc
        self.i0 = i0
        self._x_local0 = float(sub.x[0])
        self.shifts = 0
        #: reference of the boundary constants after a shift: "unloaded" (far field) or "static" (dashpots)
        self.reference = "unloaded" if boundary == "farfield" else "static"
        #: entering columns take the extrapolated velocity too (else they enter at rest)
        self.fill_velocity = True
        nnz, nny, nnx = full_mesh.node_shape
        self.background = np.zeros((3, nnz, nny, nnx))
        self._us = np.zeros(solver.u.shape)            # static background in the window
        self._fs_full = np.zeros((3, nny, nnx))         # static surface loads of the full mesh
        self._v_full = self._q_full = None               # output buffers (full_v, full_branches), on first use
        logger.info("moving window: %d of %d element columns (%.2f of %.2f m), shift %d columns (%.3g m), "
                    "first node column %d", nwc, nx, nwc * h, nx * h, q, q * h, i0)

    # ------------------------------------------------------------------ geometry
    def _start_column(self, x_rear: float, nwc: int) -> int:
        nx = self.full_mesh.shape[2]
        i = int(math.floor((x_rear - self.behind - float(self.full_mesh.x[0])) / self.h + 1e-9))
        return int(min(max(i, 0), nx - nwc))

    def _sub_mesh(self, i0: int, nwc: int) -> LayeredMesh:
        m = self.full_mesh
        return LayeredMesh(x=np.ascontiguousarray(m.x[i0:i0 + nwc + 1]), y=m.y, z=m.z, slab_layer=m.slab_layer,
                           layer_names=m.layer_names)

    @property
    def mesh(self) -> LayeredMesh:
        """The window's mesh at its current position (coordinates of the full mesh)."""
        return self._sub_mesh(self.i0, self.n_columns)

    @property
    def offset(self) -> float:
        """x of the current window minus x of the inner solver's coordinates [m]."""
        return float(self.full_mesh.x[self.i0]) - self._x_local0

    @property
    def x_range(self) -> tuple[float, float]:
        """x of the window's first and last node columns [m]."""
        return float(self.full_mesh.x[self.i0]), float(self.full_mesh.x[self.i0 + self.n_columns])

    def columns(self) -> slice:
        """The window's node columns in the full mesh."""
        return slice(self.i0, self.i0 + self.n_columns + 1)

    # ------------------------------------------------------------------ the solver's interface
    @property
    def dt(self) -> float:
        return self.solver.dt

    @dt.setter
    def dt(self, value: float) -> None:
        self.solver.dt = value

    @property
    def stable_dt(self) -> float:
        return self.solver.stable_dt

    @property
    def critical_dt(self) -> float:
        return self.solver.critical_dt

    @property
    def time(self) -> float:
        return self.solver.time

    @property
    def n_steps(self) -> int:
        return self.solver.n_steps

    @property
    def u(self) -> NDArray[np.float64]:
        """The window's displacement (3, nnz, nny, nnx_window) [m] (see :meth:`full_u`)."""
        return self.solver.u

    @property
    def v(self) -> NDArray[np.float64]:
        return self.solver.v

    @property
    def layers(self):
        return self.solver.layers

    @property
    def boundary(self) -> str:
        return self.solver.boundary

    @property
    def threads(self) -> int:
        return self.solver.threads

    @property
    def far_field(self):
        return self.solver.far_field

    @property
    def viscoelastic(self):
        return self.solver.viscoelastic

    @property
    def subcycling_plan(self):
        return self.solver.subcycling_plan

    @property
    def cycle_phase(self) -> int:
        return self.solver.cycle_phase

    @property
    def track_energy(self) -> bool:
        return self.solver.track_energy

    @property
    def f_surface(self) -> NDArray[np.float64]:
        """Vertical surface nodal forces of the window (nny, nnx_window) [N] (view)."""
        return self.solver.f_surface

    @f_surface.setter
    def f_surface(self, value: NDArray) -> None:
        self.solver.f_surface = value

    @property
    def f_surface_xy(self) -> NDArray[np.float64]:
        return self.solver.f_surface_xy

    @f_surface_xy.setter
    def f_surface_xy(self, value: NDArray) -> None:
        self.solver.f_surface_xy = value

    @property
    def far_field_pole(self) -> float | None:
        """x of the far field's pole [m] in the full mesh's coordinates (None without a far field)."""
        p = self.solver.far_field_pole
        return None if p is None else p + self.offset

    @far_field_pole.setter
    def far_field_pole(self, x: float) -> None:
        self.solver.far_field_pole = float(x) - self.offset

    def far_field_operator(self):
        return self.solver.far_field_operator()

    def surface_uz(self) -> NDArray[np.float64]:
        return self.solver.surface_uz()

    def synchronized_u(self) -> NDArray[np.float64]:
        return self.solver.synchronized_u()

    def step(self, n: int = 1) -> None:
        """``n`` explicit steps of the window (no shift: call :meth:`shift_to` between steps)."""
        self.solver.step(n)

    def check_health(self) -> None:
        self.solver.check_health()

    def energies(self) -> dict[str, float]:
        """The window solver's energies (:meth:`ExplicitSolver.energies`); ``window_transfer`` is what
        the shifts brought in (content entering less content leaving, and the re-based reactions)."""
        return self.solver.energies()

    def memory_bytes(self) -> int:
        """Bytes of the window solver and the background arrays."""
        extra = sum(a.nbytes for a in (self._v_full, self._q_full) if a is not None)
        return int(self.solver.memory_bytes() + self.background.nbytes + self._us.nbytes + self._fs_full.nbytes + extra)

    # ------------------------------------------------------------------ state
    def set_initial_state(self, u0: NDArray, f_const: NDArray | None = None) -> None:
        """Start from a static state of the **full** mesh, ``u0`` (3, nnz, nny, nnx_full) [m], at rest.

        ``u0`` must be in equilibrium with the window's current surface loads (nothing is loaded
        outside the window); it becomes the background, and its window part the window's initial
        state (:meth:`ExplicitSolver.set_initial_state`).
        """
        if f_const is not None:
            raise ValueError("a moving window takes no constant nodal forces (f_const); they would not move with it")
        u0 = np.asarray(u0, dtype=float)
        if u0.shape != self.background.shape:
            raise ValueError(f"u0 must be a state of the full mesh, shape {self.background.shape}, got {u0.shape}")
        self.background[...] = u0
        cols = self.columns()
        self._fs_full[...] = 0.0
        self._fs_full[:2, :, cols] = self.solver.f_surface_xy
        self._fs_full[2, :, cols] = self.solver.f_surface
        self._us[...] = u0[..., cols]
        self.solver.set_initial_state(self._us.copy())

    def full_u(self) -> NDArray[np.float64]:
        """Displacement of the full mesh [m]: the background with the window's current state in it.

        The window's columns of :attr:`background` are not otherwise used (what enters comes from
        ahead of the window, what leaves is written at the shift), so the window's state is written
        into them in place and the background itself is returned (valid until the next step).
        """
        self.background[..., self.columns()] = self.solver.synchronized_u()
        return self.background

    def full_v(self) -> NDArray[np.float64]:
        """Velocity of the full mesh [m/s] at ``t_{n-1/2}``: the window's, 0 outside (a buffer, valid until the next step)."""
        if self._v_full is None:
            self._v_full = np.zeros(self.background.shape)
        self._v_full[...] = 0.0
        self._v_full[..., self.columns()] = self.solver.v
        return self._v_full

    def full_branches(self) -> NDArray | None:
        """Branch histories ``Q`` of the full mesh (relaxed, 0, outside the window), or None without branches."""
        ve = self.solver.viscoelastic
        if ve is None:
            return None
        shape = ve.Q.shape[:-1] + (self.background.shape[-1],)
        if self._q_full is None:
            self._q_full = np.zeros(shape, dtype=ve.Q.dtype)
        self._q_full[...] = 0.0
        self._q_full[..., self.columns()] = ve.Q
        return self._q_full

    def shift_to(self, x_front: float, x_rear: float) -> int:
        """Move the window for contacts at ``x_front`` (front-most) and ``x_rear`` (rear-most) [m].

        Shifts by whole multiples of :attr:`quantum` columns once the rear contact is that far past
        the window's position (hysteresis); at the mesh ends the window stops (the last shift may be
        shorter). Waits while subcycled groups are between cycles. Returns the columns shifted (0: none).
        """
        want = self._start_column(float(x_rear), self.n_columns)
        d = want - self.i0
        at_end = want in (0, self.full_mesh.shape[2] - self.n_columns)
        if d == 0 or (abs(d) < self.quantum and not at_end) or self.solver.cycle_phase != 0:
            return 0
        s = int(math.copysign((abs(d) // self.quantum) * self.quantum, d)) if abs(d) >= self.quantum else d
        if abs(s) >= self.n_columns + 1:
            raise ValueError(f"the contacts moved {abs(s)} columns at once, more than the window's {self.n_columns}: "
                             f"call shift_to every step")
        self._shift(s, 0.5 * (float(x_front) + float(x_rear)))
        return s

    def _shift(self, s: int, x_load: float) -> None:
        sv = self.solver
        pole = self.far_field_pole
        nw = self.n_columns + 1
        a, b = self.i0, self.i0 + nw
        if s > 0:
            leave, enter = slice(a, a + s), slice(b, b + s)
            self.background[..., leave] = sv.synchronized_u()[..., :s]
        else:
            leave, enter = slice(b + s, b), slice(a + s, a)
            self.background[..., leave] = sv.synchronized_u()[..., s:]
        u_fill, v_fill = self._extrapolate(s, x_load)
        sv.shift_columns(s, u_fill, v_fill if self.fill_velocity else None)
        static = self.background[..., enter]
        self._us[...] = np.roll(self._us, -s, axis=-1)
        if s > 0:
            self._us[..., nw - s:] = static
        else:
            self._us[..., :-s] = static
        self.i0 += s
        self.shifts += 1
        if pole is not None:  # the same physical pole in the new frame, before the far field's constants are derived
            self.far_field_pole = pole
        # one reference field for every boundary node (re-deriving only the ends and moving the interior's
        # constants left a seam: 1.5 % drift of a static state). With the far field: the unloaded state, so
        # that the boundary forces are the far field's own, -K_far u, as in a full model whose static start
        # is in equilibrium with the same far field (its constant forces vanish); holding the start's
        # reactions instead held the start's deflection basin at the rear cut (15-22 % of the peak
        # deflection at the probes, docs/window.md). Dashpots: the static background's reactions.
        if self.reference == "unloaded":
            sv.set_static_reference(np.zeros_like(self._us), np.zeros((3,) + self._us.shape[2:]))
        else:
            sv.set_static_reference(self._us, self._fs_full[..., self.columns()])

    def _extrapolate(self, s: int, x_load: float) -> tuple[NDArray, NDArray]:
        """State of the ``|s|`` entering node columns: the background plus the end plane's deviation from
        its static reference (``u - u_s``, and ``v``) decaying as ``d / r``.

        ``d`` is the end plane's distance from the load, ``r`` the column's: the decay of the far
        field's mapped elements along their rays (1/r, Boussinesq). Called before the shift.
        """
        sv = self.solver
        u = sv.synchronized_u()
        nw = self.n_columns + 1
        end = nw - 1 if s > 0 else 0
        x = self.full_mesh.x
        xe = float(x[self.i0 + end])
        d = max(abs(xe - x_load), self.h)
        j = np.arange(1, abs(s) + 1) if s > 0 else np.arange(abs(s), 0, -1)
        f = d / (d + j * self.h)
        ge = self.i0 + end  # the end plane's column in the full mesh
        enter = slice(ge + 1, ge + 1 + s) if s > 0 else slice(ge + s, ge)
        dev = u[..., end:end + 1] - self._us[..., end:end + 1]
        return self.background[..., enter] + dev * f, sv.v[..., end:end + 1] * f

    def columns_of(self, field: NDArray) -> NDArray:
        """The window's node columns of a full-mesh field (..., nnx_full) (a view)."""
        return field[..., self.columns()]

    def pad(self, field: NDArray) -> NDArray[np.float64]:
        """A window field (..., nnx_window) placed into zeros of the full mesh's columns (..., nnx_full)."""
        field = np.asarray(field, dtype=float)
        out = np.zeros(field.shape[:-1] + (self.full_mesh.node_shape[2],))
        out[..., self.columns()] = field
        return out

    def get_state(self) -> dict[str, NDArray]:
        """The window solver's state, the window position, the background and the static reference."""
        st = self.solver.get_state()
        st.update({"window_i0": np.array(self.i0), "window_shifts": np.array(self.shifts),
                   "window_background": self.background.copy(), "window_us": self._us.copy(),
                   "window_fs": self._fs_full.copy(), "window_columns": np.array(self.n_columns)})
        return st

    def set_state(self, state: dict[str, NDArray]) -> None:
        """Restore :meth:`get_state` (same full mesh and window settings): bit-identical continuation."""
        if "window_i0" not in state:
            raise ValueError("state has no moving-window entries ('window_i0'): it was saved without solver.window")
        if int(state["window_columns"]) != self.n_columns:
            raise ValueError(f"state was saved with a window of {int(state['window_columns'])} columns, "
                             f"this one has {self.n_columns}")
        i0 = int(state["window_i0"])
        # the inner solver's constants do not depend on the position (uniform x): only the pole's frame does
        self.i0 = i0
        self.shifts = int(state["window_shifts"])
        self.background[...] = state["window_background"]
        self._us[...] = state["window_us"]
        self._fs_full[...] = state["window_fs"]
        self.solver.set_state(state)
