"""A wall-clock time-out on another node's progress that the watcher's own process being held
up cannot trip: what it waits for may have come meanwhile, unread. Pure: the caller passes
the monotonic time."""

from __future__ import annotations


class Watchdog:
    """`check(now)` every `period` s: True once `timeout` s have passed since the last
    `progress(now)` with every check on time. A check later than `late_factor` periods means
    this process did not run its timers (busy, starved): the window starts over."""

    def __init__(self, timeout: float, period: float, now: float, name: str = "timeout", late_factor: float = 3.0):
        if not timeout > 0:
            raise ValueError(f"{name} must be > 0 s, got {timeout}")
        self.timeout, self.late = timeout, late_factor * period
        self.since = self.last_check = now

    def progress(self, now: float) -> None:
        self.since = now

    def check(self, now: float) -> bool:
        if now - self.last_check >= self.late:
            self.since = now
        self.last_check = now
        return now - self.since > self.timeout
