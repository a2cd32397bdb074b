"""Logging refused and lost input without flooding the log (plain Python, no ROS).

:class:`RefusalLog`: a node refusing input (a bad command, an implausible sample) logs the
first refusal of each kind at once, then at most one line of that kind per ``period``
seconds of a steady clock; such a line also says how many of its kind were not logged
since the previous one. A burst of different faults thus shows every kind.

:class:`LostMessages`: messages lost between a publisher and a subscription (a queue
overflowing when they come faster than they are taken), counted from the gaps in the
publication sequence numbers rmw reports in a message's info (1, 2, ... per publisher).
"""

from __future__ import annotations

import time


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


class LostMessages:
    """Messages lost before the ones taken, from gaps in their publication sequence numbers.

    rclpy does not say which publisher sent a message: a number continues the stream (one
    per publisher, up to ``streams`` kept) whose last number is the nearest below it; a
    number with no stream below it starts one (a new or restarted publisher), counting nothing.
    """

    def __init__(self, streams: int = 8):
        self.streams = streams
        self._last = []  # the last number of each stream, most recently continued last

    def lost_before(self, sequence_number) -> int:
        """How many messages of this one's publisher were lost just before it (0 when rmw
        reports no sequence number)."""
        if sequence_number is None:
            return 0
        below = [s for s in self._last if s < sequence_number]
        if below:
            last = max(below)
            self._last.remove(last)
        else:
            last = sequence_number - 1
            if len(self._last) >= self.streams:
                self._last.pop(0)  # the least recently continued stream
        self._last.append(sequence_number)
        return sequence_number - last - 1
