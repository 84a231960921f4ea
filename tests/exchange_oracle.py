"""The contact exchange written in NumPy: the specification the compiled exchange is tested against.

:class:`NumpyCoupling` is a :class:`cosim.master.Coupling` whose :meth:`exchange`
does the steps of the master's module docstring with NumPy and the public
operators of :mod:`pavement.contact` (``weights``, ``sample``, ``spread``),
:meth:`cosim.master.Coupling.patches` (:meth:`cosim.tyre.PatchModel.dimensions`), :func:`cosim.tyre.tyre_force` and
:class:`cosim.road.TabulatedRoad`'s ``lookup`` (of each contact's wheel track), one readable line per
step. The compiled :func:`cosim.exchange.exchange` must give the same numbers
operation by operation (``tests/test_coupling.py``). Time stepping, static state
and checkpoints are the production ones (inherited).
"""

from __future__ import annotations

import numpy as np

from cosim.master import Coupling
from cosim.tyre import longitudinal_forces, tyre_force
from pavement.contact import Patches


class NumpyCoupling(Coupling):
    """:class:`cosim.master.Coupling` with the exchange in NumPy (test oracle; same constructor)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.hist = np.zeros((2, self.n_contacts))  # FE surface heights under the patches at t_{n-1}, t_{n-2}
        self.levels = 0

    def exchange(self) -> None:
        if self._exchanged == self.n:
            return
        n, veh, tyre = self.n, self.vehicle, self.tyre
        on_step = n % self.k == 0
        # 1. contact points; 2. patches from the force predicted at t_n (lagged one step)
        f_size = np.maximum(2.0 * self.f_now - self.f_prev, 0.0) if n > 1 else self.f_now.copy()
        xy, length, width, on_fe = self.patches(self.time, f_size)
        weights = None
        if on_fe.any():
            pm = self.patch_model
            weights = self.contact.weights(Patches(xy[on_fe, 0], xy[on_fe, 1], length[on_fe], width[on_fe],
                                                   shape=pm.shape, profile=pm.profile))
        # 3. surface motion: P @ u_z, its BDF2 rate, plus the roughness
        w = np.zeros(self.n_contacts)
        if weights is not None:
            w[on_fe] = self.contact.sample(weights, self.pavement.surface_uz())
        h = self.hist
        if self.levels >= 2:
            vz = (3.0 * w - 4.0 * h[0] + h[1]) / (2.0 * self.dt)
        elif self.levels == 1:
            vz = (w - h[0]) / self.dt
        else:
            vz = np.zeros(self.n_contacts)
        h[1] = h[0]
        h[0] = w
        self.levels = min(self.levels + 1, 2)
        zs = w.copy()
        road_z = np.zeros(self.n_contacts)
        prof = self._profile
        t = self.time
        speed = self.speed if prof is None else prof.speed(t)
        if self.road is not None:  # each contact on the road table's row of its wheel track
            road_z, slope = self.road.lookup(xy[:, 0], self.track)
            zs += road_z
            vz += speed * slope
        # 4. contact forces
        if self._force_causality:
            z, vzt = veh.contact_motion()
            f = tyre_force(zs - np.asarray(z), vz - np.asarray(vzt), tyre.stiffness, tyre.damping)
        else:
            if on_step:
                veh.set_surface_motion(zs, vz)
            f = np.asarray(veh.contact_forces(), dtype=float)
        if n > 0 or self._exchanged is not None:
            self.f_prev[:] = self.f_now
        self.f_now[:] = f
        if self._longitudinal:  # longitudinal forces: rolling resistance while rolling, m a shared by the normal loads
            ma = 0.0 if prof is None else self._mass * prof.acceleration(t)
            self.f_x[:] = longitudinal_forces(f, ma, self._rolling if speed > 0.0 else 0.0)
        self.xy[...] = xy
        self.surface_z[:], self.surface_vz[:], self.road_z[:] = zs, vz, road_z
        self.patch_length[:], self.patch_width[:] = length, width
        # 5. -F on the pavement (P^T), the (extrapolated) force on the vehicle
        fs = self.pavement.f_surface
        fs[...] = 0.0
        if self._shear:
            self.pavement.f_surface_xy[0] = 0.0
        if weights is not None:
            self.contact.spread(weights, -f[on_fe], fs)
            if self._shear:  # the tangential traction by the same weights
                self.contact.spread(weights, -self.f_x[on_fe], self.pavement.f_surface_xy[0])
        if self._force_causality:
            if on_step:
                if self.options.extrapolate and n > 0 and self.k == 1:
                    self.f_vehicle[:] = np.maximum(1.5 * f - 0.5 * self.f_prev, 0.0)
                else:
                    self.f_vehicle[:] = f
                veh.set_contact_forces(self.f_vehicle)
        else:
            self.f_vehicle[:] = f
        self._exchanged = n
