"""A dependency-free progress line for long operations.

Contract
--------
:class:`Progress` writes one self-overwriting line to a stream (stderr by
default) when the stream is a terminal, and at most one line every
``interval`` seconds otherwise (so CI logs stay short).  ``Progress(enabled=False)``
prints nothing.  It never raises on a closed or odd stream.
"""
from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["Progress"]


class Progress:
    """Progress display: ``update(text, fraction=None)``, then ``close()``."""

    def __init__(self, label: str, *, stream: TextIO | None = None, enabled: bool = True,
                 interval: float = 2.0) -> None:
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.tty = enabled and getattr(self.stream, "isatty", lambda: False)()
        self.interval = interval if not self.tty else 0.1
        self.t0 = time.perf_counter()
        self._last = -1e9
        self._width = 0

    def update(self, text: str, fraction: float | None = None, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if not force and now - self._last < self.interval:
            return
        self._last = now
        bar = ""
        if fraction is not None:
            k = int(round(24 * min(max(fraction, 0.0), 1.0)))
            bar = "[" + "#" * k + "." * (24 - k) + f"] {100 * fraction:5.1f}% "
        line = f"{self.label}: {bar}{text} ({now - self.t0:.1f} s)"
        try:
            if self.tty:
                pad = max(self._width - len(line), 0)
                self.stream.write("\r" + line + " " * pad)
                self._width = len(line)
            else:
                self.stream.write(line + "\n")
            self.stream.flush()
        except (ValueError, OSError):
            self.enabled = False

    def close(self) -> None:
        if self.enabled and self.tty:
            try:
                self.stream.write("\n")
                self.stream.flush()
            except (ValueError, OSError):
                pass
