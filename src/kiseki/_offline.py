"""Keep astropy offline.

kiseki is used in the field with no network. Earth orientation and leap seconds come from
the ``astropy-iers-data`` package; astropy is told never to download anything. Epochs outside
the bundled tables raise an error instead of silently degrading (see
:func:`kiseki.epochs.check_iers_coverage`).
"""

from __future__ import annotations

import os
import pickle
import tempfile
from pathlib import Path

import astropy
from astropy.utils import data as _data
from astropy.utils import iers as _iers


def configure_astropy_offline() -> None:
    """Switch off every astropy download and make out-of-table epochs an error."""
    _iers.conf.auto_download = False
    _iers.conf.auto_max_age = None
    _iers.conf.iers_degraded_accuracy = "error"
    _data.conf.allow_internet = False


def _cache_file() -> Path | None:
    """Where the parsed Earth orientation table is kept: one file per astropy version and
    bundled table files (``KISEKI_CACHE_DIR``, else ``~/.cache/kiseki``)."""
    try:
        stamps = [f"{os.path.getsize(f)}-{int(os.path.getmtime(f))}"
                  for f in (_iers.IERS_A_FILE, _iers.IERS_B_FILE)]
    except OSError:
        return None
    root = os.environ.get("KISEKI_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(Path.home(), ".cache"), "kiseki")
    return Path(root) / f"eop-astropy{astropy.__version__}-{'-'.join(stamps)}.pickle"


_LOADED: list = []


def earth_orientation_table():
    """astropy's Earth orientation table (the bundled IERS-A with IERS-B), made current.

    Parsing the text tables takes about 0.4 s, as long as a whole estimate at video rate,
    so the parsed table is kept in a cache file written by kiseki itself (keyed by the
    astropy version and the bundled files' sizes and dates) and read from there by later
    processes; a missing, unreadable or unwritable cache just means parsing again."""
    if _LOADED:
        return _LOADED[0]
    path = _cache_file()
    table = None
    if path is not None and path.is_file():
        try:
            with open(path, "rb") as fh:
                table = pickle.load(fh)
        except Exception:  # a damaged cache: parsed again and re-written below
            table = None
        if not isinstance(table, _iers.IERS):
            table = None
    if table is None:
        table = _iers.earth_orientation_table.get()
        if path is not None:
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
                fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
                with os.fdopen(fd, "wb") as fh:
                    pickle.dump(table, fh, protocol=pickle.HIGHEST_PROTOCOL)
                os.replace(tmp, path)
            except OSError:
                pass
    _iers.earth_orientation_table.set(table)
    _LOADED.append(table)
    return table


configure_astropy_offline()
