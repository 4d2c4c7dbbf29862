"""Progress meters: silent by default, a one-line text meter on request.

Long runs accept any object with ``update(fraction, text)`` and ``close()``.
"""

from __future__ import annotations

import sys
import time

__all__ = ["NoProgress", "TextProgress"]


class NoProgress:
    def update(self, fraction: float, text: str = "") -> None:
        pass

    def close(self) -> None:
        pass


class TextProgress:
    """A single updating line on a stream (stderr by default), at most every ``interval`` s."""

    def __init__(self, stream=None, interval: float = 0.2, width: int = 30):
        self.stream = stream or sys.stderr
        self.interval = interval
        self.width = width
        self._last = 0.0
        self._shown = False

    def update(self, fraction: float, text: str = "") -> None:
        now = time.monotonic()
        if now - self._last < self.interval:
            return
        self._last = now
        f = min(max(float(fraction), 0.0), 1.0)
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
