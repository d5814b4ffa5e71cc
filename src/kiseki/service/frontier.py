"""The accepted-epoch frontier: how far the data have got, which one station's clock cannot
move on its own.

The filter's reorder window follows the latest epoch it has been given, and the service's
``max_gap_s`` check follows the latest accepted one. Left to any single message, one rogue
clock moves both: a first message a day early (a camera clock unset) made every later real
message ``far_future``, and one message 300 s ahead released the window so that most of the
next ones were late. So a message goes to the filter only where the data already are, and
the frontier ``F`` moves only with the messages the filter was given:

* a message at most ``window_s`` after ``F`` is filtered at once (and may move ``F`` to its
  epoch); one before ``F`` too (the filter calls it late if it is);
* any other message is *held*: accepted, logged and acknowledged (nothing acknowledged is
  lost), not filtered;
* held messages are filtered once ``F`` has come within ``window_s`` of them, or once
  messages of two stations (in a one-station campaign, two messages) agree within
  ``window_s``: the data have jumped (a gap in the pass, or the start), and ``F`` with them;
* at the start ``F`` is set by that agreement alone. Held messages not connected to the
  agreeing ones (a chain of epochs at most ``window_s`` apart) are left out for good: they
  are a clock that disagrees with every other station (counted as ``quarantined``).

Every decision depends only on the order and content of the accepted messages, so a replay
of the log makes the same ones. Nothing here knows the filter or the wall clock.
"""

from __future__ import annotations

from kiseki.service.protocol import Message


class Frontier:
    """The frontier of the module docstring over a campaign of ``stations`` stations."""

    def __init__(self, stations: int, window_s: float) -> None:
        self.window_s = window_s
        self.two_stations = stations >= 2
        self.epoch_unix_s: float | None = None  # F: None until the data agree
        self.held: list[Message] = []  # arrival order
        self._held_count: dict[str, int] = {}
        self._held_min = float("inf")  # earliest held epoch: most messages skip the scan
        self.quarantined: list[Message] = []

    def would_hold(self, msg: Message) -> bool:
        """Whether ``msg`` would be held rather than filtered at once."""
        f = self.epoch_unix_s
        return f is None or msg.epoch_unix_s > f + self.window_s

    def held_of(self, station: str) -> int:
        """How many of ``station``'s messages are held."""
        return self._held_count.get(station, 0)

    def take(self, msg: Message) -> list[Message]:
        """An accepted message in; the messages to filter now, in order (maybe none)."""
        f = self.epoch_unix_s
        if f is not None and msg.epoch_unix_s <= f + self.window_s:
            self.epoch_unix_s = max(f, msg.epoch_unix_s)
            return [msg, *self._reachable()]
        self.held.append(msg)
        self._held_min = min(self._held_min, msg.epoch_unix_s)
        self._held_count[msg.sensor] = self._held_count.get(msg.sensor, 0) + 1
        group = self._agreeing(msg)
        if not group:
            return []
        hi = max(m.epoch_unix_s for m in group)
        if f is None:
            self._quarantine_unconnected(group)
        self.epoch_unix_s = hi if f is None else max(f, hi)
        return self._reachable()

    def _agreeing(self, msg: Message) -> list[Message]:
        """Held messages within ``window_s`` of ``msg`` (itself included) if they come from
        two stations (or, with one station, are two), else none."""
        near = [m for m in self.held if abs(m.epoch_unix_s - msg.epoch_unix_s) <= self.window_s]
        if self.two_stations:
            return near if len({m.sensor for m in near}) >= 2 else []
        return near if len(near) >= 2 else []

    def _quarantine_unconnected(self, group: list[Message]) -> None:
        """At the start: keep the held messages whose epochs chain to the agreeing group's
        (gaps of at most ``window_s``), leave the others out."""
        order = sorted(self.held, key=lambda m: m.epoch_unix_s)
        anchor = group[0].epoch_unix_s
        lo = hi = next(k for k, m in enumerate(order) if m.epoch_unix_s == anchor)
        while lo > 0 and order[lo].epoch_unix_s - order[lo - 1].epoch_unix_s <= self.window_s:
            lo -= 1
        while (hi + 1 < len(order)
               and order[hi + 1].epoch_unix_s - order[hi].epoch_unix_s <= self.window_s):
            hi += 1
        keep = {id(m) for m in order[lo:hi + 1]}
        self.quarantined += [m for m in self.held if id(m) not in keep]
        self._set_held([m for m in self.held if id(m) in keep])

    def _set_held(self, held: list[Message]) -> None:
        self.held = held
        self._held_min = min((m.epoch_unix_s for m in held), default=float("inf"))
        self._held_count = {}
        for m in held:
            self._held_count[m.sensor] = self._held_count.get(m.sensor, 0) + 1

    def _reachable(self) -> list[Message]:
        """Held messages ``F`` has come within reach of (``F`` follows them), in arrival
        order per round."""
        out: list[Message] = []
        while self._held_min <= self.epoch_unix_s + self.window_s:
            limit = self.epoch_unix_s + self.window_s
            ready = [m for m in self.held if m.epoch_unix_s <= limit]
            self._set_held([m for m in self.held if m.epoch_unix_s > limit])
            self.epoch_unix_s = max(self.epoch_unix_s, *(m.epoch_unix_s for m in ready))
            out += ready
        return out
