"""kiseki never downloads: IERS tables come from astropy-iers-data, out-of-table is an error."""

import socket

import pytest
from astropy.time import Time
from astropy.utils import data, iers

import kiseki  # noqa: F401
from kiseki.epochs import check_iers_coverage, parse_utc
from kiseki.errors import InputError
from kiseki.frames import EarthRotation


def test_astropy_is_configured_offline():
    assert iers.conf.auto_download is False
    assert data.conf.allow_internet is False
    assert iers.conf.iers_degraded_accuracy == "error"


def test_frames_work_with_the_network_cut(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("kiseki tried to open a network connection")

    monkeypatch.setattr(socket.socket, "connect", refuse)
    monkeypatch.setattr(socket, "create_connection", refuse)
    earth = EarthRotation.at(Time("2006-01-15T09:56:40.855", scale="utc"))
    assert earth.q.shape == (3, 3)


def test_epoch_outside_bundled_tables_is_a_clear_error():
    with pytest.raises(InputError, match="outside the bundled Earth orientation tables"):
        check_iers_coverage(parse_utc("2045-01-01T00:00:00"))
    with pytest.raises(InputError, match="astropy-iers-data"):
        EarthRotation.at(parse_utc("1950-01-01T00:00:00"))


def test_the_cli_options_match_the_registries():
    """``kiseki.apps.options`` keeps the CLI light (no astropy or scipy before a command
    runs); its copies of the estimator names, landing methods and shapes are the real ones."""
    from kiseki.apps.options import ESTIMATOR_NAMES
    from kiseki.descent.drag import DRAG_TABLES
    from kiseki.descent.options import METEORITE_SHAPES
    from kiseki.estimation.registry import ESTIMATORS

    assert ESTIMATOR_NAMES == tuple(ESTIMATORS)
    assert set(METEORITE_SHAPES) <= set(DRAG_TABLES)


def test_help_does_not_import_astropy():
    """``kiseki --help`` answers without astropy (0.15 s instead of 1 s)."""
    import subprocess
    import sys

    code = ("import sys, kiseki.cli; kiseki.cli.build_parser(); "
            "print('astropy' in sys.modules, 'scipy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["False", "False"]


_EOP = ("import sys; from astropy.time import Time; from kiseki import _offline; "
        "t = _offline.earth_orientation_table(); "
        "print(type(t).__name__, repr(t.ut1_utc(Time('2010-06-13T13:51:00', scale='utc')).value))")


def _eop(cache_dir) -> str:
    import os
    import subprocess
    import sys

    env = dict(os.environ, KISEKI_CACHE_DIR=str(cache_dir))
    done = subprocess.run([sys.executable, "-c", _EOP], capture_output=True, text=True, env=env,
                          check=True)
    return done.stdout.strip()


def test_the_parsed_earth_orientation_table_is_cached_and_a_bad_cache_remade(tmp_path):
    """The parsed IERS table is kept in kiseki's cache (0.4 s of parsing per process saved);
    the cached one gives the same UT1-UTC as astropy's own; a damaged cache file is parsed
    again and re-written; an unwritable cache folder only means parsing each time."""
    expected = repr(iers.earth_orientation_table.get().ut1_utc(
        Time("2010-06-13T13:51:00", scale="utc")).value)
    first = _eop(tmp_path)
    files = list(tmp_path.glob("eop-*.pickle"))
    assert len(files) == 1 and first.endswith(expected)
    assert _eop(tmp_path) == first  # read from the cache
    files[0].write_bytes(b"not a pickle")
    assert _eop(tmp_path) == first
    assert files[0].stat().st_size > 1_000_000  # re-written
    blocked = tmp_path / "file-not-folder"
    blocked.write_text("x")
    assert _eop(blocked / "cache") == first
