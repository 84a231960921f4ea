"""Scenario text shared by the tests: the coarse 9 m truck model (0.2 m elements, ~6 500 elements).

``coarse_truck(boundary)`` gives the ``[pavement]``, ``[pavement.mesh]`` and ``[vehicle]`` tables; a
test adds its title, ``[run]``, ``[output]`` and probes. ``coarse_pavement(boundary)`` gives the
pavement tables alone (the FMU-vehicle tests add their own ``[vehicle]``).
"""

COARSE_PAVEMENT = """[pavement]
layers_preset = "table1"
boundary = "BOUNDARY"
[pavement.mesh]
length = 9.0
width = 4.0
h_fine = 0.2
h_max = 0.6
growth = 1.4
fine_y = [[-1.4, 1.4]]
"""

COARSE_TRUCK = COARSE_PAVEMENT + """[vehicle]
kind = "exudyn"
model = "truck"
"""


def coarse_pavement(boundary: str = "absorbing") -> str:
    """The coarse Table 1 pavement tables (``[pavement]``, ``[pavement.mesh]``) alone, for another vehicle."""
    return COARSE_PAVEMENT.replace("BOUNDARY", boundary)


def coarse_truck(boundary: str = "absorbing") -> str:
    """The coarse truck-on-Table-1 tables with the given ``pavement.boundary``."""
    return COARSE_TRUCK.replace("BOUNDARY", boundary)
