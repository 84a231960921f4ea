"""vpcosim vehicle FMU slave, FMI 2.0: :func:`cosim.fmu_export.export_vehicle_fmu` copies this module verbatim into each FMU.

A pythonfmu ``Fmi2Slave`` over :class:`cosim.fmu_slave_core.VehicleSlaveCore`; at run time it needs the
host Python to have vpcosim, exudyn and pythonfmu (the FMU's ``documentation/requirements.txt``), and
says so if one is missing. Being a real module, it is imported and linted like the rest of the package
(``tests/test_architecture.py`` imports it).
"""
try:
    from cosim.fmu_slave_core import VehicleSlaveCore
except ImportError as exc:  # the host Python lacks vpcosim: say what the FMU needs
    raise ImportError(
        "this vpcosim vehicle FMU needs vpcosim (with exudyn and numpy) in the Python that loads it: "
        "pip install vpcosim; see documentation/requirements.txt in the FMU"
    ) from exc
from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.default_experiment import DefaultExperiment


class VpcosimVehicle(VehicleSlaveCore, Fmi2Slave):
    C, V, I, REAL, BOOLEAN = Fmi2Causality, Fmi2Variability, Fmi2Initial, Real, Boolean

    def __init__(self, **kwargs):
        Fmi2Slave.__init__(self, **kwargs)
        self.setup_vehicle(DefaultExperiment)

    def do_step(self, current_time, step_size):
        self.advance(current_time, step_size)
        return True
