"""A one-line progress bar on stderr: groups done, failed and remaining, and an ETA."""

from __future__ import annotations

import sys
import time

_BAR_WIDTH = 24


def format_duration(seconds: float) -> str:
    seconds = max(0, round(seconds))
    hours, rest = divmod(seconds, 3600)
    return f"{hours}:{rest // 60:02d}:{rest % 60:02d}" if hours else f"{rest // 60}:{rest % 60:02d}"


class ProgressBar:
    """Redrawn in place on a terminal, one line per change otherwise (logs); silent when disabled.

    Parameters
    ----------
    total : int
        Groups in the library.
    skipped : int
        Groups already up to date (counted as done from the start; not part of the ETA).
    failed : int
        Groups whose earlier failure is kept (counted as failed from the start).
    """

    def __init__(self, total: int, skipped: int = 0, failed: int = 0, *, enabled: bool = True, stream=None) -> None:
        self.total, self.skipped, self.kept_failed, self.enabled = total, skipped, failed, enabled
        self.stream = stream or sys.stderr
        self.computed = self.failed = 0
        self.started = time.perf_counter()
        self._in_place = hasattr(self.stream, "isatty") and self.stream.isatty()

    def advance(self, status: str) -> None:
        """One group finished with ``status`` "ok" or "failed"."""
        self.computed += 1
        self.failed += status == "failed"
        self.draw()

    def line(self) -> str:
        done = self.skipped + self.computed - self.failed
        remaining = self.total - self.skipped - self.kept_failed - self.computed
        filled = round(_BAR_WIDTH * (self.total - remaining) / max(1, self.total))
        elapsed = time.perf_counter() - self.started
        eta = "?" if not self.computed else format_duration(elapsed / self.computed * remaining)
        return (f"[{'#' * filled}{'.' * (_BAR_WIDTH - filled)}] {done} done ({self.skipped} skipped), "
                f"{self.failed + self.kept_failed} failed, {remaining} remaining, "
                f"elapsed {format_duration(elapsed)}, ETA {eta}")

    def draw(self) -> None:
        if not self.enabled:
            return
        if self._in_place:
            self.stream.write("\r\033[K" + self.line())
        else:
            self.stream.write(self.line() + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self._in_place:
            self.stream.write("\n")
            self.stream.flush()
