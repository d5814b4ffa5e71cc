"""What every reader checks before it opens a file: that it is a regular file (a FIFO or a
device such as ``/dev/zero`` would hang or never end) and that reading it fits in memory.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from kiseki.errors import InputError
from kiseki.resources import available_memory_bytes, gigabytes

#: Memory a reader needs per byte of input text (measured: reading a 26 MB TDM of 250 000
#: angle pairs peaks at 22 times its size under tracemalloc; ``benchmarks/bench_safety.py``).
READ_BYTES_PER_BYTE = 22
#: Largest input file read whatever the machine (bytes): 2 million angle pairs of TDM are
#: about 200 MB, so this leaves ten times that room.
MAX_INPUT_BYTES = 2 * 1024**3


def check_input_file(path: str | os.PathLike[str], what: str = "file") -> Path:
    """``path`` as a :class:`Path` once it is known to be a regular file of a size that can
    be read (an :class:`InputError` otherwise, naming the file and the limit)."""
    p = Path(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise InputError(f"{what} not found", source=p) from None
    except OSError as exc:
        raise InputError(f"cannot read {what} ({exc.strerror or exc})", source=p) from None
    if stat.S_ISDIR(st.st_mode):
        raise InputError(f"is a folder, not a {what}", source=p)
    if not stat.S_ISREG(st.st_mode):
        raise InputError(f"is not a regular {what} (a FIFO, socket or device is never read: "
                         "it could block or never end)", source=p)
    need = st.st_size * READ_BYTES_PER_BYTE
    room = available_memory_bytes()
    if st.st_size > MAX_INPUT_BYTES or need > room:
        raise InputError(f"is {gigabytes(st.st_size)}: reading it would need about "
                         f"{gigabytes(need)} of memory ({gigabytes(room)} available; files "
                         f"above {gigabytes(MAX_INPUT_BYTES)} are never read); split it",
                         source=p)
    return p
