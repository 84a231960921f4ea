"""Scenario text shared by the FMU-isolation, FMU-range and chatter tests: a 3 m x 2 m Table 1 box of
0.25 m elements (336 elements), no static start, and the one-contact mapping of a "motion" quarter-car
FMU (``tyre.z``, ``tyre.vz`` in, ``tyre.fz`` out: the test cars of :mod:`fmu_helpers` and the quarter car
of ``cosim export-fmu``). No braces: the tests ``str.format`` their own parts around these."""

TINY_PAVEMENT = """[pavement]
layers_preset = "table1"
boundary = "absorbing"
[pavement.mesh]
length = 3.0
width = 2.0
h_fine = 0.25
h_max = 0.6
growth = 1.4
[static]
enabled = false
"""

QC_CONTACT = """[[vehicle.fmu.contacts]]
name = "tyre"
x_offset = 0.0
y_offset = 0.0
input_z = "tyre.z"
input_vz = "tyre.vz"
output_force = "tyre.fz"
"""
