"""Keep astropy offline.

kiseki is used in the field with no network. Earth orientation and leap seconds come from
the ``astropy-iers-data`` package; astropy is told never to download anything. Epochs outside
the bundled tables raise an error instead of silently degrading (see
:func:`kiseki.epochs.check_iers_coverage`).
"""

from __future__ import annotations

from astropy.utils import data as _data
from astropy.utils import iers as _iers


def configure_astropy_offline() -> None:
    """Switch off every astropy download and make out-of-table epochs an error."""
    _iers.conf.auto_download = False
    _iers.conf.auto_max_age = None
    _iers.conf.iers_degraded_accuracy = "error"
    _data.conf.allow_internet = False


configure_astropy_offline()
