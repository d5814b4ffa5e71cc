"""What a peer that has not authenticated can hold: bounded connections, bounded time.

Before a request's headers are complete nobody knows who is connecting, so every open socket
is a file descriptor held for a stranger. uvicorn closes an idle keep-alive connection after
``timeout_keep_alive`` but gives a connection that never finishes its first request's headers
all the time it wants; with the usual limit of 1,024 open files a thousand such connections
exhaust the process (``accept`` fails with ``EMFILE``, and so does opening anything else).

:func:`guarded_protocol` closes that at its cause with a subclass of uvicorn's h11 protocol:

* a connection whose request headers are not complete ``header_timeout_s`` after it was
  opened (or after the first bytes of its next request, on a kept-alive connection) is
  closed; a request in progress is never cut by this;
* at most :func:`connection_cap` connections are open at once, a number kept below the
  process's file limit; a connection beyond it first evicts the oldest connection that is
  not in a request (still without its headers, or idle between two), and is itself closed
  when every open one is (then it was a real overload, not an attack by idle sockets); the
  listening backlog (:data:`BACKLOG`) is kept moderate because asyncio accepts that many at
  once before the cap sees them.

So a station that sends its request at once is always served, however many idle sockets are
open, and the process never reaches ``EMFILE`` through its sockets. A request body is bounded
in time by the route that reads it (:mod:`kiseki.service.app`); an upgraded WebSocket leaves
the h11 protocol and this accounting (its handshake was complete). :func:`quiet_loop_errors`
turns what the event loop would log with a traceback (an ``accept`` that failed regardless)
into one line a second at most.
"""

from __future__ import annotations

import asyncio
import logging
import resource
import time
from collections import OrderedDict

from uvicorn.protocols.http.h11_impl import H11Protocol

LOG = logging.getLogger("kiseki.service")
#: The listening socket's backlog. asyncio accepts up to this many connections in one go,
#: before any of them reaches the protocol (and the cap); a smaller one makes a client's
#: connect wait a second for its SYN to be resent whenever a burst fills it.
BACKLOG = 64
#: File descriptors kept free of connections: the process's own (about 20 at rest: the log,
#: the landing worker's pipes, static files, the listening socket) and the bursts accepted
#: while the first reaches the cap and an evicted socket is closed (measured: three or four
#: loop turns; five are kept).
FD_RESERVE = 64 + 5 * BACKLOG


def raise_file_limit(most: int = 65536) -> None:
    """Raise the soft limit of open files to the hard one (at most ``most``): the soft
    limit is often 1,024 where the hard one is far higher."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    want = most if hard == resource.RLIM_INFINITY else min(hard, most)
    if soft != resource.RLIM_INFINITY and soft < want:
        try:
            resource.setrlimit(resource.RLIMIT_NOFILE, (want, hard))
        except (ValueError, OSError):
            pass  # the cap below then follows the soft limit


def connection_cap(max_connections: int) -> int:
    """``max_connections``, lowered to stay :data:`FD_RESERVE` below the soft limit of open
    files (at least 8)."""
    soft, _ = resource.getrlimit(resource.RLIMIT_NOFILE)
    if soft == resource.RLIM_INFINITY:
        return max_connections
    return max(8, min(max_connections, soft - FD_RESERVE))


def guarded_protocol(header_timeout_s: float, cap: int) -> type[H11Protocol]:
    """An h11 protocol class for uvicorn's ``http=`` with the two bounds of the module
    docstring; its open connections are its own (one class per server)."""
    idle: OrderedDict[int, GuardedH11] = OrderedDict()  # not in a request; oldest first
    open_count = [0]

    class GuardedH11(H11Protocol):
        _timer: asyncio.TimerHandle | None = None
        _counted = False

        def connection_made(self, transport) -> None:
            super().connection_made(transport)
            if open_count[0] >= cap and not self._evict_one():
                LOG.warning("connection from %s closed: %d connections open, all busy",
                            _peer(self.client), open_count[0])
                transport.abort()
                return
            open_count[0] += 1
            self._counted = True
            self._now_idle()
            self._arm()  # its first request's headers are due

        def connection_lost(self, exc) -> None:
            self._forget()
            if self._counted:
                open_count[0] -= 1
                self._counted = False
            super().connection_lost(exc)

        def data_received(self, data: bytes) -> None:
            if self._timer is None and self._counted and not self._busy():
                self._arm()  # the next request on a kept-alive connection: due as well
            super().data_received(data)

        def handle_events(self) -> None:
            super().handle_events()
            if not self._counted:
                return
            if self not in self.connections:  # upgraded to a WebSocket (a whole handshake)
                self._forget()
                open_count[0] -= 1
                self._counted = False
            elif self._busy():  # a request's headers are in: no stranger's socket
                self._forget()

        def on_response_complete(self) -> None:
            super().on_response_complete()
            if self._counted and not self._busy() and not self.transport.is_closing():
                self._now_idle()  # (uvicorn's keep-alive timeout closes it if it stays so)

        def _busy(self) -> bool:
            return self.cycle is not None and not self.cycle.response_complete

        def _now_idle(self) -> None:
            idle[id(self)] = self
            idle.move_to_end(id(self))

        def _arm(self) -> None:
            self._timer = self.loop.call_later(header_timeout_s, self._headers_late)

        def _forget(self) -> None:
            idle.pop(id(self), None)
            if self._timer is not None:
                self._timer.cancel()
                self._timer = None

        def _evict_one(self) -> bool:
            if not idle:
                return False
            _, oldest = idle.popitem(last=False)
            oldest._close()
            return True

        def _headers_late(self) -> None:
            self._timer = None
            if not self._busy() and self in self.connections:
                self._close()

        def _close(self) -> None:
            self._forget()
            if self.transport is not None and not self.transport.is_closing():
                self.transport.abort()  # nothing to say to a peer that said nothing

    return GuardedH11


def _peer(client) -> str:
    return "?" if client is None else f"{client[0]}:{client[1]}"


def quiet_loop_errors(loop: asyncio.AbstractEventLoop) -> None:
    """Log what reaches the loop's exception handler as one line, at most one a second (an
    ``accept`` out of file descriptors would otherwise log a traceback on every retry)."""
    state = {"second": 0, "suppressed": 0}

    def handler(loop, context) -> None:
        now = int(time.monotonic())
        if now == state["second"]:
            state["suppressed"] += 1
            return
        exc = context.get("exception")
        more = f" ({state['suppressed']} more not shown)" if state["suppressed"] else ""
        state["second"], state["suppressed"] = now, 0
        LOG.error("%s%s%s", context.get("message", "event loop error"),
                  f": {type(exc).__name__}: {exc}" if exc is not None else "", more)

    loop.set_exception_handler(handler)
