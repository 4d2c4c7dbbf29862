"""Progress meters: the one protocol every long run of the package speaks.

A meter is any object with ``update(fraction, text)`` (``fraction`` in [0, 1], ``text`` a short
description of where the run is) and, for the caller, ``close()``.  Every long-running API --
:func:`~gear_casadi.periodic.analysis.frequency_response` and the other continuation entry
points, :func:`~gear_casadi.ni.sweep.sweep`, :func:`~gear_casadi.studies.study.run_study`,
:func:`~gear_casadi.ni.coexistence.coexisting_motions`, :func:`~gear_casadi.ni.integration.simulate`
-- takes one as ``progress=`` and only calls its ``update``: the caller that made the meter
closes it (one meter can then follow several runs, e.g. every branch of a frequency response).
Per-point data (a continuation point, a finished sweep step) goes to a run's ``callback=``, not
to the meter.

Silent by default (:class:`NoProgress`); :class:`TextProgress` draws a one-line meter on a
stream, or with ``lines=True`` writes one line per update (for logs).
"""

from __future__ import annotations

import sys
import time

from .errors import ParameterError

__all__ = ["NoProgress", "TextProgress", "as_meter"]


class NoProgress:
    """A meter that shows nothing (what ``progress=None`` means)."""

    def update(self, fraction: float, text: str = "") -> None:
        pass

    def close(self) -> None:
        pass


class TextProgress:
    """Progress on a stream (stderr by default).

    By default a single updating line, redrawn at most every ``interval`` seconds (and always
    when the run is complete); with ``lines=True`` every update is written as a line of its
    own, unthrottled (a log of every step).
    """

    def __init__(self, stream=None, interval: float = 0.2, width: int = 30, *, lines: bool = False):
        self.stream = stream or sys.stderr
        self.interval = interval
        self.width = width
        self.lines = bool(lines)
        self._last = None  # the first update is always drawn (time.monotonic() may start near 0)
        self._shown = False

    def update(self, fraction: float, text: str = "") -> None:
        f = min(max(float(fraction), 0.0), 1.0)
        if self.lines:
            self.stream.write(f"{100 * f:5.1f}% {text}\n")
            self.stream.flush()
            return
        now = time.monotonic()
        # the end is always drawn: a throttled meter must not stop short of 100 %
        if self._last is not None and now - self._last < self.interval and f < 1.0:
            return
        self._last = now
        filled = int(round(f * self.width))
        bar = "#" * filled + "-" * (self.width - filled)
        self.stream.write(f"\r[{bar}] {100 * f:5.1f}% {text[:60]:<60}")
        self.stream.flush()
        self._shown = True

    def close(self) -> None:
        if self._shown:
            self.stream.write("\n")
            self.stream.flush()
            self._shown = False


def as_meter(progress, name: str = "progress"):
    """The meter a long run reports to.

    Takes None (silent: a :class:`NoProgress`) or an object with a callable
    ``update(fraction, text)``, and the argument's name for the error message.  Returns the
    meter.  Raises ParameterError for anything else (a plain callable included: per-point
    callbacks go to the run's ``callback=``).
    """
    if progress is None:
        return NoProgress()
    if callable(getattr(progress, "update", None)):
        return progress
    raise ParameterError(f"{name}: expected None or a meter with update(fraction, text) (see "
                         f"gear_casadi.progress), got {progress!r}")
