"""Pavement finite-element module: layered brick meshes, (visco)elastic materials, explicit and
static solvers, layered elastic theory, contact load/sample operators and response recovery.

Heavy submodules are imported lazily so ``import pavement`` stays fast.
"""

from pavement.materials import Layer, lame_parameters, p_wave_speed, table1_layers, table1_viscoelastic_layers
from pavement.mesh import LayeredMesh, layered_mesh, preset_mesh

__all__ = [
    "Layer",
    "LayeredMesh",
    "layered_mesh",
    "preset_mesh",
    "table1_layers",
    "table1_viscoelastic_layers",
    "lame_parameters",
    "p_wave_speed",
]
