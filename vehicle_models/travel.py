"""Prescribed longitudinal travel: a speed profile ``v(t)`` and the position ``x(t) = x0 + int_0^t v dt``.

The vehicles' longitudinal motion is kinematic (prescribed, not integrated):
every vpcosim vehicle puts its reference point at ``x0 + speed t`` (constant
speed, the default) or, with a :class:`SpeedProfile`, at ``x0 +
profile.distance(t)``. The profile is the one copy of the travel: the contact
points, the coupling's road lookup and longitudinal tyre forces, the placement
checks, the run-time estimate and the recorded tyre positions all read it.

A profile is a table of ``(t, v)`` breakpoints, linear in between (constant
acceleration per segment), like an ABAQUS ``*AMPLITUDE`` table of the
velocity; after the last breakpoint the last speed is held. Distances are the
exact integrals (piecewise quadratic)::

    >>> p = SpeedProfile([0.0, 2.0], [20.0, 10.0])     # braking 20 -> 10 m/s in 2 s
    >>> p.acceleration(1.0), p.speed(1.0), p.distance(2.0)
    (-5.0, 15.0, 30.0)
    >>> round(p.time_at_distance(30.0), 12)
    2.0

A profile of one constant speed gives ``distance(t) == v * t`` exactly (the
constant-speed path bit for bit).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass

__all__ = ["SpeedProfile", "travel_distance"]


@dataclass(frozen=True, init=False)
class SpeedProfile:
    """Piecewise-linear speed ``v(t)`` from breakpoints (held after the last one).

    Parameters
    ----------
    times : sequence of float
        Breakpoint times [s]: the first 0, strictly increasing, finite; at least two.
    speeds : sequence of float
        Speeds at the breakpoints [m/s], finite and >= 0 (travel along +x; 0 = at rest).

    Raises
    ------
    ValueError
        Naming the entry and the allowed range.
    """

    times: tuple[float, ...]
    speeds: tuple[float, ...]
    #: distance travelled at each breakpoint [m]
    distances: tuple[float, ...]
    #: acceleration of each segment [m/s^2]; the last entry (0) holds after the last breakpoint
    accelerations: tuple[float, ...]

    def __init__(self, times: Sequence[float], speeds: Sequence[float]) -> None:
        t = tuple(float(x) for x in times)
        v = tuple(float(x) for x in speeds)
        if len(t) != len(v):
            raise ValueError(f"speed profile: {len(t)} times but {len(v)} speeds")
        if len(t) < 2:
            raise ValueError(f"speed profile needs at least 2 breakpoints (t, v), got {len(t)}")
        if t[0] != 0.0:
            raise ValueError(f"speed profile: the first time must be 0 s, got {t[0]!r}")
        for i, (ti, vi) in enumerate(zip(t, v)):
            if not math.isfinite(ti):
                raise ValueError(f"speed profile: time[{i}] = {ti!r} must be finite")
            if i and not ti > t[i - 1]:
                raise ValueError(f"speed profile: times must increase strictly, time[{i}] = {ti!r} "
                                 f"<= time[{i - 1}] = {t[i - 1]!r}")
            if not (math.isfinite(vi) and vi >= 0.0):
                raise ValueError(f"speed profile: speed[{i}] = {vi!r} must be finite and >= 0 m/s")
        a = [(v[i + 1] - v[i]) / (t[i + 1] - t[i]) for i in range(len(t) - 1)] + [0.0]
        s = [0.0]
        for i in range(len(t) - 1):
            h = t[i + 1] - t[i]
            s.append(s[-1] + v[i] * h + 0.5 * a[i] * h * h)
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "speeds", v)
        object.__setattr__(self, "distances", tuple(s))
        object.__setattr__(self, "accelerations", tuple(a))

    @classmethod
    def from_pairs(cls, pairs: Sequence[Sequence[float]]) -> "SpeedProfile":
        """From ``[[t, v], ...]`` rows ([s], [m/s])."""
        return cls([p[0] for p in pairs], [p[1] for p in pairs])

    def _segment(self, t: float) -> int:
        return max(0, bisect.bisect_right(self.times, t) - 1)

    def speed(self, t: float) -> float:
        """``v(t)`` [m/s] (``t < 0``: the first speed)."""
        k = self._segment(t)
        return self.speeds[k] + self.accelerations[k] * (max(t, 0.0) - self.times[k])

    def acceleration(self, t: float) -> float:
        """``dv/dt`` [m/s^2] of the segment holding ``t`` (right-continuous at breakpoints; 0 after the last)."""
        return self.accelerations[self._segment(t)]

    def distance(self, t: float) -> float:
        """``int_0^t v dt`` [m] (``t <= 0``: 0)."""
        if t <= 0.0:
            return 0.0
        k = self._segment(t)
        h = t - self.times[k]
        return self.distances[k] + self.speeds[k] * h + 0.5 * self.accelerations[k] * h * h

    def time_at_distance(self, d: float) -> float:
        """The first time [s] at which the distance ``d`` [m] is reached.

        Raises
        ------
        ValueError
            If the profile ends at rest before reaching ``d``.
        """
        if d <= 0.0:
            return 0.0
        k = max(0, bisect.bisect_left(self.distances, d) - 1)
        if k == len(self.times) - 1 or self.distances[-1] < d:
            k = len(self.times) - 1
            if self.speeds[-1] <= 0.0:
                raise ValueError(f"speed profile never reaches the distance {d:g} m: it stops after "
                                 f"{self.distances[-1]:g} m")
            return self.times[-1] + (d - self.distances[-1]) / self.speeds[-1]
        r = d - self.distances[k]
        v, a = self.speeds[k], self.accelerations[k]
        if a == 0.0:
            return self.times[k] + r / v
        disc = max(v * v + 2.0 * a * r, 0.0)
        # the smaller positive root of a/2 h^2 + v h - r = 0, in the cancellation-free form
        return self.times[k] + 2.0 * r / (v + math.sqrt(disc))

    @property
    def end_time(self) -> float:
        """Time of the last breakpoint [s]."""
        return self.times[-1]

    @property
    def max_speed(self) -> float:
        """Largest speed of the profile [m/s]."""
        return max(self.speeds)

    @property
    def max_deceleration(self) -> float:
        """Largest braking deceleration ``max(-a, 0)`` [m/s^2]."""
        return max(0.0, -min(self.accelerations))

    def pairs(self) -> tuple[tuple[float, float], ...]:
        """The breakpoints as ``((t, v), ...)``."""
        return tuple(zip(self.times, self.speeds))


def travel_distance(speed: float, profile: SpeedProfile | None, t: float) -> float:
    """Distance travelled at ``t`` [m]: ``speed * t`` without a profile, else ``profile.distance(t)``."""
    return speed * t if profile is None else profile.distance(t)
