"""Time in a bag: the log times the recorder (and the live view) give the messages they take in
batches, and the pacing by which the player publishes them again at those times.

The writer and the reader take log times as given; these are the two places where a bag meets
the graph's clock (on sim time: /clock, or a message's own stamp).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator

from irb1200_plumbing.cdr import leading_stamp_ns

CLOCK_TOPIC = "/clock"


class LogClock:
    """Log times for messages taken in batches (docs/design.md §7).

    On sim time a message's log time is its own stamp where it opens with one (a header's stamp,
    /clock's time): exact and deterministic whatever the rate of /clock. Other messages get the
    node clock at their reception. The recorder takes messages in batches (waking the executor
    per message costs more than the message), so "now" at take time would be up to a batch late:
    on wall time the middleware's reception stamp is exactly the node clock at reception; on sim
    time the node clock then read the last /clock message received before the message, so /clock
    is merged, in reception order, with the data. Per channel, log times never go backwards.
    """

    def __init__(self, sim_time: bool, now_ns: Callable[[], int]):
        self.sim_time = sim_time
        self._now_ns = now_ns
        self._sim_ns: int | None = None
        self._last: dict[int, int] = {}

    def on_clock(self, cdr: bytes) -> None:
        self._sim_ns = leading_stamp_ns(cdr)

    def stamp(self, received_ns: int) -> int:
        """The node clock at a message's reception."""
        if self.sim_time:
            return self._now_ns() if self._sim_ns is None else self._sim_ns
        return received_ns or self._now_ns()

    def log_time(self, channel: int, received_ns: int, stamped_cdr: bytes | None = None) -> int:
        """A message's log time on `channel`; stamped_cdr: the message, if it opens with a stamp."""
        own = leading_stamp_ns(stamped_cdr) if stamped_cdr is not None and self.sim_time else 0
        return self.at(channel, own or self.stamp(received_ns))

    def at(self, channel: int, time_ns: int) -> int:
        """The log time on `channel` of a message logged at time_ns (a stamp known to be one,
        zero included): the same unless that would go backwards."""
        t = max(time_ns, self._last.get(channel, 0))
        self._last[channel] = t
        return t


def paced(messages: Iterable[tuple[str, int, bytes]], start_ns: int, rate: float, stopped: Callable[[], bool],
          idle: Callable[[int], None] | None = None, period_ns: int = 10_000_000,
          now_ns: Callable[[], int] = time.monotonic_ns, sleep: Callable[[float], None] = time.sleep
          ) -> Iterator[tuple[str, int, bytes]]:
    """Replay pacing: each (topic, log_time, data) is yielded no earlier than its log time after
    `start_ns`, scaled by `rate`, counted from one start; a late message therefore never delays
    the ones after it. While waiting, `idle(bag_ns)` gets the bag time reached, at least every
    `period_ns` (for /clock); stops waiting when `stopped()`."""
    started = now_ns()
    for topic, log_time, data in messages:
        due = started + (log_time - start_ns) / rate
        while (wait := due - (now := now_ns())) > 0:
            if stopped():
                return
            if idle is not None:
                # the bag time reached, short of this message's own (it carries that one)
                idle(min(start_ns + round((now - started) * rate), log_time - 1))
            sleep(min(wait, period_ns) / 1e9)
        yield topic, log_time, data
