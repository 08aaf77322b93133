"""Progress of long work on stderr: a bar on a terminal, a line every 10% elsewhere; silent when quiet."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    def __init__(self, label: str, total: int, quiet: bool = False, stream: TextIO | None = None):
        self.label = label
        self.total = max(int(total), 1)
        self.quiet = quiet
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.started = time.perf_counter()
        self._last_decile = -1

    def update(self, done: int, detail: str = "") -> None:
        if self.quiet:
            return
        frac = min(max(done / self.total, 0.0), 1.0)
        elapsed = time.perf_counter() - self.started
        if self.tty:
            filled = int(30 * frac)
            bar = "#" * filled + "-" * (30 - filled)
            self.stream.write(f"\r{self.label} [{bar}] {done}/{self.total} {elapsed:5.1f}s {detail}\033[K")
            if done >= self.total:
                self.stream.write("\n")
            self.stream.flush()
            return
        decile = int(frac * 10)
        if decile > self._last_decile:
            self._last_decile = decile
            self.stream.write(f"{self.label}: {done}/{self.total} ({100 * frac:.0f}%) {elapsed:.1f}s {detail}\n")
            self.stream.flush()

    def message(self, text: str) -> None:
        if not self.quiet:
            self.stream.write(text + "\n")
            self.stream.flush()
