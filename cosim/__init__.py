"""vpcosim's coupling master, scenarios, command line and results.

The whole data flow, scenario -> build -> static start -> master loop -> recorder -> results
(the README's "Architecture" section names the file owning each step)::

    >>> import tempfile
    >>> from cosim.config import load_builtin, override
    >>> from cosim.build import build_simulation, static_solver
    >>> small = {"length": 9.0, "width": 4.0, "h_fine": 0.3, "h_max": 0.6, "growth": 1.4, "fine_y": [[-1.4, 1.4]]}
    >>> scn = override(load_builtin("demo"), {"pavement.mesh": small, "vehicle.kind": "quarter_car",
    ...                                       "vehicle.model": "quarter_car", "run.x_start": 6.5,
    ...                                       "run.duration": 0.002, "probes": [], "output.snapshot_times": []})
    >>> sim = build_simulation(scn)                                   # the typed run object (cosim.build)
    >>> start = sim.coupling.static_equilibrium(static_solver(sim, "dynamic"))   # coupled static start
    >>> for _ in range(sim.n_steps):                                  # master loop (cosim.master):
    ...     sim.coupling.step()                                       # exchange, vehicle step, pavement step
    >>> c = sim.coupling                                              # action = reaction at t_n:
    >>> bool(abs(c.pavement_load_total() + c.f_now.sum()) < 1e-9 * c.f_now.sum())
    True
    >>> from cosim.jobs import run_scenario                           # the same + recorder -> results.nc
    >>> run_scenario(scn, tempfile.mkdtemp(), progress=False).status
    'finished'

On the command line: ``cosim run SCENARIO --out DIR``.
"""

__version__ = "0.1.0"
