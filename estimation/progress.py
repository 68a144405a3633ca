"""Progress on stderr for the long estimation commands: silent for the first ~2 s, then a line per
stage and at most one per second within a stage (``neuromech estimate-drive``, ``calibrate-subject``)."""
from __future__ import annotations

import sys
import time

#: A command that has run this long (s) starts saying what it is doing.
QUIET_FOR_S = 2.0
#: At most one line per this many seconds within a stage.
EVERY_S = 1.0


class Progress:
    """``Progress("estimate-drive")``; ``stage("solve")`` at each stage, ``step("iteration 3, ...")``
    inside one. ``enabled=False`` (``--quiet``) prints nothing. Lines go to ``stream`` (stderr)."""

    def __init__(self, command: str, enabled: bool = True, stream=None):
        self.command, self.enabled = command, enabled
        self.stream = stream if stream is not None else sys.stderr
        self.t0 = time.perf_counter()
        self._stage = ""
        self._stage_told = False
        self._last = -1e9

    def _say(self, text: str) -> None:
        print(f"neuromech: {self.command}: {text} [{time.perf_counter() - self.t0:.1f} s]", file=self.stream, flush=True)
        self._last = time.perf_counter()

    def stage(self, name: str) -> None:
        self._stage, self._stage_told = name, False
        if self.enabled and time.perf_counter() - self.t0 >= QUIET_FOR_S:
            self._say(name)
            self._stage_told = True

    def step(self, text: str) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self.t0 < QUIET_FOR_S or now - self._last < EVERY_S:
            return
        self._say(f"{self._stage}: {text}" if self._stage else text)
        self._stage_told = True


#: For the API: no output.
SILENT = Progress("", enabled=False)
