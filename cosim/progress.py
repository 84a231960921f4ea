"""Progress of a run in simulated time: a bar on a terminal, plain log lines when stderr is redirected.

On a terminal (``stderr.isatty()``) a tqdm bar counts simulated seconds
(``0.123/0.550 s``) with the elapsed wall time and an ETA. Redirected to a
file or a pipe, a bar would fill the log with ``\\r``-separated redraws, so
instead an INFO line is logged every ``log_every`` (10 %) of the run::

    progress: t = 0.110 / 0.550 s (20 %), step 22000, wall 41 s, ETA 2.7 min
"""

from __future__ import annotations

import logging
import sys
import time as _time
from typing import IO

logger = logging.getLogger("cosim.runner")

__all__ = ["SimProgress"]


class SimProgress:
    """Progress over simulated time ``[t0, t_end]`` [s].

    Parameters
    ----------
    t_end : float
        Simulated end time [s].
    t0 : float
        Simulated start time [s] (a resumed run starts later).
    enabled : bool
        False: nothing is shown.
    stream : file, optional
        Where the bar goes (default ``sys.stderr``); its ``isatty()`` chooses bar or log lines.
    log_every : float
        Fraction of the run between two log lines when not on a terminal.
    """

    def __init__(self, t_end: float, t0: float = 0.0, *, enabled: bool = True, stream: IO | None = None,
                 log_every: float = 0.1) -> None:
        self.t0, self.t_end = float(t0), float(t_end)
        self.enabled = enabled
        self.stream = sys.stderr if stream is None else stream
        self.log_every = log_every
        self._wall0 = _time.perf_counter()
        self._next = log_every
        self._bar = None
        if enabled and _isatty(self.stream):
            from tqdm import tqdm

            self._bar = tqdm(total=round(self.t_end, 9), initial=round(self.t0, 9), unit="s", unit_scale=False,
                             dynamic_ncols=True, mininterval=0.5, file=self.stream,
                             bar_format="{l_bar}{bar}| t = {n:.4f}/{total:.4f} s [{elapsed}<{remaining}]")

    @property
    def tty(self) -> bool:
        """True when a bar is drawn (enabled, on a terminal)."""
        return self._bar is not None

    def update(self, t: float, step: int | None = None) -> None:
        """Report the simulated time ``t`` [s] reached (and the step number, for the log lines)."""
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.update(round(min(t, self.t_end), 9) - self._bar.n)
            return
        span = self.t_end - self.t0
        frac = (t - self.t0) / span if span > 0 else 1.0
        if frac + 1e-12 >= self._next and frac < 1.0 - 1e-12:
            wall = _time.perf_counter() - self._wall0
            eta = wall * (1.0 - frac) / frac if frac > 0 else float("nan")
            logger.info("progress: t = %.4f / %.4f s (%.0f %%)%s, wall %.0f s, ETA %s", t, self.t_end, 100 * frac,
                        "" if step is None else f", step {step}", wall, _minutes(eta))
            while self._next <= frac + 1e-12:
                self._next += self.log_every

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


def _minutes(s: float) -> str:
    if s != s:  # NaN
        return "?"
    return f"{s:.0f} s" if s < 120 else f"{s / 60:.1f} min"


def _isatty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False
