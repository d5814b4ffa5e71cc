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
