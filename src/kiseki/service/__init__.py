"""The live service (issue 13): stations stream measurements, the dashboard watches.

``protocol`` (what a message is and why one is refused), ``log`` (the fsync'd append-only
log), ``core`` (:class:`LiveCore`: authenticate, check, log, filter; no sockets),
``publish`` (the dashboard's snapshots), ``app`` (the Starlette ASGI app, the ``serve``
extra), ``client`` (what ``kiseki replay`` sends with). See ``docs/live.md``.
"""

from kiseki.service.core import Ack, LiveCore
from kiseki.service.log import MeasurementLog
from kiseki.service.protocol import Message, Refusal, parse_message

__all__ = ["Ack", "LiveCore", "MeasurementLog", "Message", "Refusal", "parse_message"]
