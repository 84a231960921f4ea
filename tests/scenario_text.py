"""Scenario text shared by the tests: the coarse 9 m truck model (0.2 m elements, ~6 500 elements).

``coarse_truck(boundary)`` gives the ``[pavement]``, ``[pavement.mesh]`` and ``[vehicle]`` tables; a
test adds its title, ``[run]``, ``[output]`` and probes.
"""

COARSE_TRUCK = """[pavement]
layers_preset = "table1"
boundary = "BOUNDARY"
[pavement.mesh]
length = 9.0
width = 4.0
h_fine = 0.2
h_max = 0.6
growth = 1.4
fine_y = [[-1.4, 1.4]]
[vehicle]
kind = "exudyn"
model = "truck"
"""


def coarse_truck(boundary: str = "absorbing") -> str:
    """The coarse truck-on-Table-1 tables with the given ``pavement.boundary``."""
    return COARSE_TRUCK.replace("BOUNDARY", boundary)
