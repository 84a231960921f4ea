"""The contact-chatter guard (:mod:`cosim.chatter`, called by :meth:`cosim.master.Coupling.exchange`).

The kernel against force sequences whose trip point follows from the rules in closed form; a
scenario made to chatter (a 1e9 N/m tyre under a wheel of 0.1 kg or 0.05 kg at the 20 us pavement
step: an explicit exchange of a mass m on a spring k with step h is stable only for
m > k h^2 / 4 = 0.1 kg) stops with the diagnosis and keeps its results; normal runs (the default
quarter car on a very rough road, where the wheel may hop) never trip it.
"""

from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cosim import chatter as ch
from tiny_scenario import TINY_PAVEMENT

ROOT = Path(__file__).resolve().parents[1]


def first_trip(forces) -> int:
    """Index of the force at which the guard trips (the first force primes it), or -1."""
    f = np.asarray(forces, dtype=float).reshape(len(forces), -1)
    g = ch.new_guard(f.shape[1])
    ch.prime(g, f[0])
    for k in range(1, len(f)):
        if ch.chatter_update(f[k], g, ch.N_GROWING, ch.N_TOGGLING, ch.N_RUNAWAY) >= 0:
            return k
    return -1


@pytest.mark.parametrize("r", [1.2, 1.02])
def test_growing_alternation_trips_where_the_rules_say(r):
    """``F_k = F0 + A (-r)^k``: the increments alternate from k = 2 on and grow by ``r``; the run reaches
    N_GROWING = 12 at k = 13; its reference amplitude is the increment at its 2nd alternation (k = 3), so
    the growth ``r^(k-3)`` passes GROWTH = 2 at ``k - 3 = ceil(ln 2 / ln r)`` (exactly: r = 1.02 gives
    r^35 = 1.99989 < 2 < r^36); the trip is the later of the two."""
    k = np.arange(200)
    f = 2.0e4 + 10.0 * (-r) ** k
    grow = math.floor(math.log(ch.GROWTH) / math.log(r)) + 1  # smallest j with r^j > 2
    expect = max(ch.N_GROWING + 1, grow + 3)
    assert expect == (13 if r == 1.2 else 39)
    assert first_trip(f) == expect


@pytest.mark.parametrize("r", [1.0, 0.9])
def test_steady_or_decaying_alternation_never_trips(r):
    """An alternation that holds or loses its amplitude (a stable, if oscillatory, exchange) never trips."""
    k = np.arange(2000)
    assert first_trip(2.0e4 + 10.0 * (-r) ** k) == -1


def test_toggling_contact_and_runaway_trip_landing_and_round_off_do_not():
    """0, F, 0, F, ... trips at the 8th toggle (N_TOGGLING); 2.5^k N trips at the 6th step (N_RUNAWAY; 2^k does not: "more than doubled");
    a tyre landing (0 for 10 points, then a force growing linearly: x2, x1.5, ...) and round-off noise of
    1e-10 relative that alternates with growing amplitude (below the 1e-9 |F| + 1e-6 N floor) never trip;
    with several contacts the one that chatters is the one reported."""
    assert first_trip([0.0, 5.0e4] * 20) == ch.N_TOGGLING
    assert first_trip(2.5 ** np.arange(30)) == ch.N_RUNAWAY
    assert first_trip(2.0 ** np.arange(30)) == -1  # exactly doubling is not "more than"
    landing = np.concatenate([np.zeros(10), 3.0e3 * np.arange(1, 500)])
    assert first_trip(landing) == -1
    k = np.arange(500)
    assert first_trip(2.6e4 * (1.0 + 1e-10 * (-1.01) ** np.minimum(k, 100))) == -1
    # leaving the road: a smooth unloading, one jump, then a decaying 0 / F flicker (ISO class G, measured)
    flick = np.concatenate([np.linspace(1515.0, 32.9, 28), [1928.3, 0.0, 2416.5, 0.0, 2267.1, 0.0, 2123.2, 0.0,
                                                            1982.4, 0.0, 1844.7, 0.0, 1710.3, 0.0, 1579.0, 0.0],
                            np.zeros(50)])
    g = ch.new_guard(1)
    ch.prime(g, np.array([2.6e4]))  # the static load of this tyre
    assert all(ch.chatter_update(np.array([x]), g, ch.N_GROWING, ch.N_TOGGLING, ch.N_RUNAWAY) < 0 for x in flick)
    two = np.stack([np.full(40, 2.0e4), [0.0, 5.0e4] * 20], axis=1)
    g = ch.new_guard(2)
    ch.prime(g, two[0])
    hits = [ch.chatter_update(two[j], g, ch.N_GROWING, ch.N_TOGGLING, ch.N_RUNAWAY) for j in range(1, 40)]
    assert hits[ch.N_TOGGLING - 1] == 1 and max(hits[:ch.N_TOGGLING - 1]) == -1


SCENARIO = """title = "chatter"
""" + TINY_PAVEMENT + """[solver]
dt = 2.0e-5
[vehicle]
kind = "quarter_car"
[vehicle.params]
{params}
[road]
roughness = "{road}"
[run]
speed_kmh = 36.0
duration = {duration}
x_start = 1.0
[output]
sample_every = 1
"""


def write(d: Path, params: str, road: str = "none", duration: float = 0.004) -> Path:
    p = d / "chatter.toml"
    p.write_text(SCENARIO.format(params=params, road=road, duration=duration))
    return p


@pytest.mark.integration
def test_chattering_scenario_stops_with_the_diagnosis_and_keeps_its_results(tmp_path):
    """``cosim run`` of the 0.1 kg wheel on a 1e9 N/m tyre: exit 3, one line naming the tyre, the step
    frequency 1/(2 dt) = 25 kHz, the tyre stiffness and the mass limit k h^2/4 = 0.1 kg; results.nc holds
    every sample up to the trip (sample_every = 1: steps 0..12, the guard trips at the exchange of step
    13 as the kernel test's r > 1 sequences predict for an alternation from the start)."""
    from cosim.results import read_results

    scn = write(tmp_path, 'unsprung_mass = 0.1\n"tyre.stiffness" = 1.0e9')
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "cosim", "run", str(scn), "--out", str(out), "-q"],
                       capture_output=True, text=True, timeout=300, env=_env())
    assert r.returncode == 3, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("cosim:")]
    assert len(lines) == 1, r.stderr
    msg = lines[0]
    assert msg.startswith("cosim: ChatterError: contact chatter: tyre 'tyre'"), msg
    for part in ("2.5e+04 Hz", "tyre stiffness 1e+09 N/m", "k h^2 / 4 = 0.1 kg", "the results up to here are kept"):
        assert part in msg, (part, msg)
    assert "Traceback" not in r.stderr
    ds = read_results(out / "results.nc")
    steps = np.rint(ds["time"].values / float(ds.attrs["dt"])).astype(int)
    assert list(steps) == list(range(13))
    f = ds["contact_force"].values[:, 0]
    assert np.all(np.diff(f)[1:] * np.diff(f)[:-1] < 0)  # the recorded forces do alternate


def test_runaway_is_stopped_in_process(tmp_path):
    """The 0.05 kg wheel: the force grows 27-fold per step without changing sign (no alternation); the
    runaway rule stops it at the 6th doubling, long before the pavement's health check (every 100 steps)
    would report NaN at some node."""
    from cosim.chatter import ChatterError
    from cosim.jobs import run_scenario

    scn = write(tmp_path, 'unsprung_mass = 0.05\n"tyre.stiffness" = 1.0e9')
    with pytest.raises(ChatterError, match="more than doubled at 6 communication points") as e:
        run_scenario(scn, tmp_path / "out", progress=False)
    assert e.value.contact == "tyre" and e.value.frequency == pytest.approx(2.5e4, rel=1e-12)
    assert e.value.time < 100 * 2e-5


@pytest.mark.integration
def test_normal_runs_never_trip_and_the_guard_is_cheap(tmp_path):
    """The default quarter car at 36 km/h on an ISO class-G road (the wheel leaves the road: contact forces 0
    to 390 kN, with the 0 / 2 kN flicker after lift-off) for 0.15 s (7 500 steps) finishes; the guard's compiled call costs < 20 us per step (a regression
    bound: measured 0.5-2 us here, against ~1 ms for the coupled step of this mesh) and is printed."""
    from cosim.jobs import run_scenario

    from cosim.results import read_results

    scn = write(tmp_path, "", road="G", duration=0.15)
    s = run_scenario(scn, tmp_path / "out", progress=False)
    assert s.status == "finished" and s.steps == 7500
    f = read_results(tmp_path / "out" / "results.nc")["contact_force"].values[:, 0]
    assert (f == 0.0).sum() > 100 and f.max() > 10 * 2.6e4  # it did hop and land hard
    f = np.full(6, 2.0e4)
    g = ch.new_guard(6)
    ch.chatter_update(f, g, ch.N_GROWING, ch.N_TOGGLING, ch.N_RUNAWAY)  # compiled
    n = 20000
    t0 = time.perf_counter()
    for k in range(n):
        f[0] = 2.0e4 + (k & 7)
        ch.chatter_update(f, g, ch.N_GROWING, ch.N_TOGGLING, ch.N_RUNAWAY)
    us = (time.perf_counter() - t0) / n * 1e6
    per_step = s.wall / s.steps * 1e6
    print(f"chatter guard: {us:.2f} us per call (6 contacts); coupled step {per_step:.0f} us")
    assert us < 20.0


def _env() -> dict:
    import os

    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    return env
