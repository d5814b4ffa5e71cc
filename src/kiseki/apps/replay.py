"""``kiseki replay FILE... --to URL --token-file F``: stream recorded measurements to a service.

Reads the JSON-lines files and the station tokens, numbers each station's messages, and
sends them at the speed asked (:mod:`kiseki.service.client`). Exit 2 when the service
refused any message.
"""

from __future__ import annotations

from kiseki.io.campaign import read_message_lines, read_tokens
from kiseki.service.client import parse_speed, schedule, stream


def run(args) -> int:
    speed = parse_speed(args.speed)
    tokens = read_tokens(args.token_file)
    sched = schedule(read_message_lines(args.files))
    span = float(sched.offset_s[-1]) if sched.offset_s.size else 0.0
    print(f"kiseki replay: {len(sched.messages)} message(s) over {span:.1f} s of data"
          + (f" at {speed:g}x" if speed > 0 else " as fast as possible"), flush=True)
    rep = stream(sched, args.to, tokens, speed=speed, retry_s=args.retry_s)
    refused = sum(rep.refused.values())
    print(f"kiseki replay: sent {rep.sent}, accepted {rep.accepted}, duplicates "
          f"{rep.duplicates}, refused {refused}"
          + (f" ({dict(rep.refused)})" if refused else "")
          + (f", {rep.retries} retries" if rep.retries else ""))
    return 2 if refused else 0
