"""Logging refused input without flooding the log (plain Python, no ROS).

:class:`Refused`: the ValueError of refused input, with the kind of fault it is.
:class:`RefusalLog`: a node refusing input (a bad command, an implausible sample) logs the
first refusal of each kind at once, then at most one line of that kind per ``period``
seconds of a steady clock; such a line also says how many of its kind were not logged
since the previous one. A burst of different faults thus shows every kind.
"""

from __future__ import annotations

import time


class Refused(ValueError):
    """Input refused; ``kind`` names the fault (a plural noun, e.g. "non-finite commands")."""

    def __init__(self, kind: str, reason: str):
        super().__init__(reason)
        self.kind = kind


class RefusalLog:
    """Rate-limited log lines per kind of refusal (``log``: e.g. a logger's ``warning``)."""

    def __init__(self, log, period: float = 1.0, clock=time.monotonic):
        self.log, self.period, self.clock = log, float(period), clock
        self._kinds = {}  # kind -> [time of its last line, count not logged since]

    def report(self, kind: str, text: str, count: int = 1) -> None:
        """Log ``text`` unless a line of ``kind`` (a plural noun, e.g. "refused commands") was
        logged less than ``period`` ago; ``count``: how many of the kind this report stands for."""
        now = self.clock()
        entry = self._kinds.get(kind)
        if entry is not None and now - entry[0] < self.period:
            entry[1] += count
            return
        held = entry[1] if entry is not None else 0
        self.log(f"{text} (and {held} more {kind} since the last such line)" if held else text)
        self._kinds[kind] = [now, 0]
