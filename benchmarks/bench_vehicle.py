"""Per-step cost of the vehicle models as the coupling master drives them.

Prints microseconds per coupling step for each vehicle:

* ``step``: ``set_contact_forces`` + ``step`` (the vehicle's own cost);
* ``round trip``: ``contact_motion`` + tyre law + ``set_contact_forces`` + ``step``
  (what the master pays on the vehicle side each explicit step);
* ``outputs``: one ``outputs()`` call.

Each figure is the best of three repetitions (shared machines are noisy).

Usage: ``python benchmarks/bench_vehicle.py [n_steps] [dt]`` (defaults 20000, 2e-5 s).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim.tyre import tyre_force  # noqa: E402
from vehicle_models import QuarterCar  # noqa: E402
from vehicle_models.exudyn_vehicle import ExudynHalfTruck, ExudynQuarterCar, ExudynTruck  # noqa: E402


def bench(make, n: int, dt: float, repeat: int = 3) -> tuple[float, float, float]:
    """Best of ``repeat`` timings (the machines are shared and noisy) of n steps each."""
    v = make()
    v.initialize(0.0)
    f0 = v.static_equilibrium(np.zeros(len(v.contact_names)))
    tyres = v.tyres()
    k, c = tyres.stiffness, tyres.damping
    zs = np.zeros(len(v.contact_names))
    t_step = t_trip = t_out = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        for i in range(n):
            v.set_contact_forces(f0)
            v.step(i * dt, dt)
        t_step = min(t_step, (time.perf_counter() - t0) / n)

        t0 = time.perf_counter()
        for i in range(n):
            z, vz = v.contact_motion()
            v.set_contact_forces(tyre_force(zs - z, -vz, k, c))
            v.step(i * dt, dt)
        t_trip = min(t_trip, (time.perf_counter() - t0) / n)

        m = max(1, n // 10)
        t0 = time.perf_counter()
        for _ in range(m):
            v.outputs()
        t_out = min(t_out, (time.perf_counter() - t0) / m)
    v.terminate()
    return t_step, t_trip, t_out


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 20000
    dt = float(sys.argv[2]) if len(sys.argv) > 2 else 2e-5
    cases = {
        "QuarterCar (NumPy, RK4)": QuarterCar,
        "ExudynQuarterCar (Mass1D, RK44)": ExudynQuarterCar,
        "ExudynQuarterCar (generic, RK44)": lambda: ExudynQuarterCar(formulation="generic"),
        "ExudynQuarterCar (Mass1D, ExplicitMidpoint)": lambda: ExudynQuarterCar(integrator="ExplicitMidpoint"),
        "ExudynHalfTruck (RK44)": ExudynHalfTruck,
        "ExudynTruck (RK44)": ExudynTruck,
        "ExudynTruck (ExplicitMidpoint)": lambda: ExudynTruck(integrator="ExplicitMidpoint"),
    }
    print(f"{n} steps, dt = {dt:g} s; microseconds per step")
    print(f"{'vehicle':46s} {'step':>8s} {'round trip':>11s} {'outputs':>8s}")
    for name, make in cases.items():
        s, r, o = bench(make, n, dt)
        print(f"{name:46s} {s * 1e6:8.2f} {r * 1e6:11.2f} {o * 1e6:8.2f}")


if __name__ == "__main__":
    main()
