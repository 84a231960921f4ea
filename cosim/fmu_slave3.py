"""vpcosim vehicle FMU slave, FMI 3.0: :func:`cosim.fmu_export.export_vehicle_fmu` (``fmi=3``) copies this module verbatim.

A pythonfmu3 ``Fmi3Slave`` over :class:`cosim.fmu_slave_core.VehicleSlaveCore` (the same variables as
the FMI 2.0 slave, plus the independent variable ``time``); at run time it needs the host Python to have
vpcosim, exudyn and pythonfmu3 (the FMU's ``documentation/requirements.txt``), and says so if one is missing.
"""
try:
    from cosim.fmu_slave_core import VehicleSlaveCore
except ImportError as exc:  # the host Python lacks vpcosim: say what the FMU needs
    raise ImportError(
        "this vpcosim vehicle FMU needs vpcosim (with exudyn and numpy) in the Python that loads it: "
        "pip install vpcosim; see documentation/requirements.txt in the FMU"
    ) from exc
from pythonfmu3 import Boolean, Fmi3Causality, Fmi3Initial, Fmi3Slave, Fmi3Variability, Float64
from pythonfmu3.default_experiment import DefaultExperiment


class VpcosimVehicle3(VehicleSlaveCore, Fmi3Slave):
    C, V, I, REAL, BOOLEAN = Fmi3Causality, Fmi3Variability, Fmi3Initial, Float64, Boolean

    def __init__(self, **kwargs):
        Fmi3Slave.__init__(self, **kwargs)
        self.time = 0.0
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous, description="time [s]"))
        self.setup_vehicle(DefaultExperiment)

    def do_step(self, current_time, step_size):
        self.advance(current_time, step_size)
        self.time = current_time + step_size
        return True
