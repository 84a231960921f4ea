"""vpcosim's coupling master, scenarios, command line and results.

Data flow (each step is a few lines from Python)::

    from pavement.mesh import preset_mesh
    from pavement.materials import table1_layers
    from pavement.explicit import ExplicitSolver
    from vehicle_models.exudyn_vehicle import ExudynTruck
    from cosim.master import Coupling

    mesh = preset_mesh("demo")                                   # layered graded brick mesh
    pavement = ExplicitSolver(mesh, table1_layers()[:4], boundary="absorbing")
    truck = ExudynTruck(speed=60 / 3.6, x0=7.0)                   # EQ1168G1, 6 tyres
    coupling = Coupling(pavement, contact, truck, patch_model)    # see cosim.build
    coupling.static_equilibrium(static_solve)                     # implicit static initial state
    for _ in range(1000):
        coupling.step()                                           # one explicit coupled step

The whole chain from a scenario file is :func:`cosim.build.build_simulation`
and ``cosim run SCENARIO --out DIR`` on the command line.
"""

__version__ = "0.1.0"
