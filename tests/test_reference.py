"""Reference trajectories (OEM, CSV, SPK written by the test itself) and the comparison."""

import numpy as np
import pytest
import spiceypy as sp
from astropy.time import TimeDelta

from kiseki.cli import main
from kiseki.errors import InputError
from kiseki.io.oem import OemSegment, write_oem
from kiseki.io.reference import J2000_TDB, read_reference, read_spk
from kiseki.io.trajectory_csv import read_trajectory_csv
from kiseki.products.compare import compare, rsw_axes

one_millimetre = 1e-3
one_metre = 1.0


@pytest.fixture(scope="module")
def truth(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim")
    assert main(["simulate", "stardust", "--out", str(out)]) == 0
    epochs, states, _ = read_trajectory_csv(out / "truth.csv")
    return out, epochs, states


def _write_spk(path, epochs, states_gcrs, body=-29, center=399, frame="J2000"):
    """A type 13 (Hermite) SPK of the states, in SPICE's J2000 (the GCRS minus the bias)."""
    import erfa

    tt = epochs[0].tt
    rb, _, _ = erfa.bp06(tt.jd1, tt.jd2)
    j2000 = np.hstack([states_gcrs[:, 0:3] @ rb.T, states_gcrs[:, 3:6] @ rb.T]) / 1e3
    et = (epochs.tdb - J2000_TDB).to_value("s")
    handle = sp.spkopn(str(path), "kiseki test", 0)
    sp.spkw13(handle, body, center, frame, et[0], et[-1], "TEST", 7, len(et), j2000, et)
    sp.spkcls(handle)


def test_rsw_axes_are_orthonormal(truth):
    _, _, states = truth
    a = rsw_axes(states)
    np.testing.assert_allclose(a @ np.swapaxes(a, -1, -2), np.broadcast_to(np.eye(3), a.shape),
                               atol=1e-12)


def test_oem_csv_and_spk_references_agree(truth, tmp_path):
    out, epochs, states = truth
    write_oem(tmp_path / "ref.oem", [OemSegment("SRC", "SRC", "EARTH", "GCRF", "UTC", epochs,
                                                states, None, None, "")])
    _write_spk(tmp_path / "ref.bsp", epochs, states)
    inner = epochs[2:-2]
    for ref in (read_reference(tmp_path / "ref.oem"), read_reference(out / "truth.csv"),
                read_reference(tmp_path / "ref.bsp", body=-29)):
        got = ref.at(inner)
        np.testing.assert_allclose(got[:, 0:3], states[2:-2, 0:3], atol=one_metre)
    spk = read_spk(tmp_path / "ref.bsp", -29, epochs=epochs)
    np.testing.assert_allclose(spk.states[:, 0:3], states[:, 0:3], atol=one_millimetre * 10)


def test_comparison_of_a_shifted_trajectory(truth):
    _, epochs, states = truth
    ref = read_reference(truth[0] / "truth.csv")
    axes = rsw_axes(states)
    moved = states.copy()
    moved[:, 0:3] += 100.0 * axes[:, 1]  # 100 m along-track
    cmp = compare(epochs[1:-1], moved[1:-1], ref)
    np.testing.assert_allclose(cmp.dr_rsw_m[:, 1], 100.0, atol=0.01)
    np.testing.assert_allclose(cmp.dr_rsw_m[:, [0, 2]], 0.0, atol=0.01)
    assert abs(cmp.summary()["rms_position_m"] - 100.0) < 0.01


def test_wrong_body_frame_or_span(truth, tmp_path):
    _, epochs, states = truth
    _write_spk(tmp_path / "mars.bsp", epochs, states, center=499)
    with pytest.raises(InputError, match="relative to the Earth"):
        read_reference(tmp_path / "mars.bsp", body=-29)
    with pytest.raises(InputError, match="no data for body"):
        read_reference(tmp_path / "mars.bsp", body=-140)
    write_oem(tmp_path / "moon.oem", [OemSegment("SRC", "SRC", "MOON", "GCRF", "UTC", epochs,
                                                 states, None, None, "")])
    with pytest.raises(InputError, match="(?i)moon|body|center"):
        read_reference(tmp_path / "moon.oem")
    write_oem(tmp_path / "itrf.oem", [OemSegment("SRC", "SRC", "EARTH", "ITRF2000", "UTC",
                                                 epochs, states, None, None, "")])
    with pytest.raises(InputError, match="ITRF2000"):
        read_reference(tmp_path / "itrf.oem")
    short = read_reference(truth[0] / "truth.csv")
    with pytest.raises(InputError, match="does not cover"):
        short.at(epochs[-1] + TimeDelta(np.array([0.0, 10.0]), format="sec"))


def test_compare_command(truth, tmp_path, capsys):
    out, epochs, states = truth
    est = tmp_path / "est"
    assert main(["estimate", "--sensors", str(out / "sensors.toml"), "--initial",
                 str(out / "initial.toml"), "--vehicle", str(out / "vehicle.toml"), "--out",
                 str(est), "--no-plots", "--estimate", "cd", str(out / "measurements.tdm")]) == 0
    _write_spk(tmp_path / "ref.bsp", epochs, states)
    assert main(["compare", str(est / "trajectory.oem"), "--reference",
                 str(tmp_path / "ref.bsp"), "--body", "-29", "--out",
                 str(tmp_path / "cmp")]) == 0
    assert (tmp_path / "cmp" / "comparison.png").exists()
    import json

    s = json.loads((tmp_path / "cmp" / "comparison.json").read_text())
    # The comparison through the SPK equals the direct difference of the two CSV files
    # (measured 4e-6 m apart: the Hermite SPK is exact at its nodes, km in doubles).
    est_epochs, est_states, _ = read_trajectory_csv(est / "trajectory.csv")
    k = [int(np.argmin(np.abs((epochs - e).to_value("s")))) for e in est_epochs]
    direct = np.sqrt(np.mean(np.sum((est_states[:, :3] - states[k, :3]) ** 2, axis=1)))
    assert abs(s["rms_position_m"] - direct) < one_millimetre
    # Measured 98.8 m; the estimate's own RMS 1-sigma over the arc is 623 m, which is how far
    # another seed may move this one-run figure.
    assert 0 < s["rms_position_m"] < 725.0


def test_csv_epochs_keep_microseconds(tmp_path):
    from kiseki.io.trajectory_csv import read_trajectory_csv

    p = tmp_path / "t.csv"
    p.write_text("epoch_utc,x_m,y_m,z_m,vx_m_s,vy_m_s,vz_m_s\n"
                 "2006-01-15T09:56:57.190539,7e6,0,0,0,7e3,0\n"
                 "2006-01-15T09:56:58.190539,7e6,7e3,0,0,7e3,0\n")
    t, _, _ = read_trajectory_csv(p)
    t.precision = 6
    assert list(t.isot) == ["2006-01-15T09:56:57.190539", "2006-01-15T09:56:58.190539"]
