"""Reference trajectories to compare an estimate with: CCSDS OEM, trajectory CSV, NAIF SPK,
and fireball-network ECSV (DFN solutions, kiseki's trajectory.ecsv: their ``*_eci`` columns,
which are GCRS; DFN's are astropy's GCRS, checked to millimetres).

Every reader returns a :class:`~kiseki.products.compare.ReferenceTrajectory`: epochs and
GCRS states (m, m/s), Hermite-interpolated to any epoch inside its span. EME2000 / SPICE
``J2000`` states get the frame bias to GCRS (23 mas: 0.7 m at the Earth's radius). SPK
needs the ``spice`` extra (spiceypy); the paper compared with JPL's Stardust trajectory
from NAIF.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from astropy.time import Time, TimeDelta

from kiseki import _offline  # noqa: F401  (astropy offline before it is used)
from kiseki.epochs import parse_utc
from kiseki.errors import InputError
from kiseki.frames import j2000_to_gcrs
from kiseki.io.ecsv import read_ecsv_table
from kiseki.io.formats import recognise
from kiseki.io.oem import read_oem
from kiseki.io.trajectory_csv import read_trajectory_csv
from kiseki.products.compare import ReferenceTrajectory

#: J2000.0 (TDB) as an astropy Time: the origin of SPICE ephemeris time.
J2000_TDB = Time("2000-01-01T12:00:00", scale="tdb")


def _frame_bias(states: np.ndarray, epochs: Time) -> np.ndarray:
    """EME2000 (J2000 mean) to GCRS: ``x_gcrs = rb^T x_j2000``."""
    tt = epochs[0].tt
    return np.hstack([j2000_to_gcrs(states[:, 0:3], tt), j2000_to_gcrs(states[:, 3:6], tt)])


def read_reference(path: str | Path, body: int | None = None) -> ReferenceTrajectory:
    """Read a reference trajectory; the kind is chosen by content and extension.

    ``body`` is the NAIF id of the object in an SPK (e.g. -29 for Stardust's SRC).
    """
    path = Path(path)
    kind = recognise(path)
    if kind == "spk":
        if body is None:
            raise InputError("an SPK reference needs the NAIF body id (--body)", source=path)
        return read_spk(path, body)
    if kind == "oem":
        segs = read_oem(path, expect_center="EARTH", expect_frames=("GCRF", "EME2000", "ICRF"))
        utc = [s.epochs.utc for s in segs]  # two-part Julian dates: microseconds kept
        epochs = Time(np.concatenate([u.jd1 for u in utc]), np.concatenate([u.jd2 for u in utc]),
                      format="jd", scale="utc")
        states = np.concatenate([
            _frame_bias(s.states, s.epochs) if s.ref_frame.upper() == "EME2000" else s.states
            for s in segs])
        return ReferenceTrajectory(epochs, states, str(path))
    if kind == "ecsv":
        return _read_ecsv_reference(path)
    if kind != "csv":
        raise InputError("not a text file (expected a CCSDS OEM, a trajectory CSV, or an "
                         "SPK with extension .bsp)", source=path)
    epochs, states, _ = read_trajectory_csv(path)
    return ReferenceTrajectory(epochs, states, str(path))


ECI_COLUMNS = ("X_eci", "Y_eci", "Z_eci", "DX_DT_eci", "DY_DT_eci", "DZ_DT_eci")


def _read_ecsv_reference(path: Path) -> ReferenceTrajectory:
    t = read_ecsv_table(path)
    missing = [c for c in ("datetime", *ECI_COLUMNS) if c not in t.colnames]
    if missing:
        raise InputError("an ECSV reference needs datetime and the GCRS columns "
                         f"{', '.join(ECI_COLUMNS)}", source=path, field=missing[0])
    epochs = Time([parse_utc(str(v), source=str(path), field="datetime")
                   for v in t["datetime"]])
    states = np.stack([np.asarray(t[c], dtype=float) for c in ECI_COLUMNS], axis=1)
    if not np.all(np.isfinite(states)):
        raise InputError("non-finite states", source=path, field="X_eci")
    return ReferenceTrajectory(epochs, states, str(path))


def read_spk(path: str | Path, body: int, epochs: Time | None = None, step_s: float = 1.0
             ) -> ReferenceTrajectory:
    """States of NAIF ``body`` relative to the Earth (399) from an SPK, sampled every
    ``step_s`` over the body's coverage (or at ``epochs``), in GCRS."""
    try:
        import spiceypy as sp
        from spiceypy.utils.exceptions import SpiceyError
    except ImportError as exc:
        raise InputError("reading SPK needs the spice extra: pip install 'kiseki[spice]'",
                         source=path) from exc
    path = Path(path)
    if not path.exists():
        raise InputError("file not found", source=path)
    try:
        sp.furnsh(str(path))
        try:
            ids = set(sp.spkobj(str(path)))
            if body not in ids:
                raise InputError(f"the SPK has no data for body {body} (it has "
                                 f"{', '.join(str(i) for i in sorted(ids))})", source=path,
                                 field="body")
            cover = sp.spkcov(str(path), body)
            start, stop = sp.wnfetd(cover, 0)
            if epochs is None:
                et = np.arange(start, stop, step_s)
                et = np.append(et[et < stop - 1e-3], stop)  # always end at the coverage end
            else:
                et = (epochs.tdb - J2000_TDB).to_value("s")
            states = []
            for e in et:
                try:
                    state, _ = sp.spkgeo(body, float(e), "J2000", 399)
                except SpiceyError as exc:
                    raise InputError(
                        f"the SPK cannot give body {body} relative to the Earth (399) in "
                        f"J2000: {exc.short or exc}", source=path, field="body") from exc
                states.append(state)
        finally:
            sp.unload(str(path))
    except SpiceyError as exc:
        raise InputError(f"not a readable SPK ({exc.short or exc})", source=path) from exc
    t = (J2000_TDB + TimeDelta(np.asarray(et, dtype=float), format="sec")).utc
    return ReferenceTrajectory(t, _frame_bias(np.array(states) * 1e3, t), str(path))


def read_dfn_solution(path) -> dict:
    """A DFN solution table (``*_all_timesteps.ecsv``): epochs, ITRS positions and
    Earth-relative velocities, speed, and ``beta`` where present."""
    t = read_ecsv_table(path, "; --solution takes DFN solution tables (*_all_timesteps.ecsv, "
                              "or kiseki's trajectory.ecsv); compare OEM, CSV or SPK "
                              "trajectories with 'kiseki compare'")
    need = ["datetime", "X_geo", "Y_geo", "Z_geo"]
    missing = [c for c in need if c not in t.colnames]
    if missing:
        raise InputError("not a DFN solution table", source=path, field=missing[0])
    out = {
        "epochs": Time([str(v) for v in t["datetime"]], format="isot", scale="utc"),
        "r_itrs": np.stack([np.asarray(t[c], dtype=float) for c in need[1:]], axis=1),
    }
    if "DX_DT_geo" in t.colnames:
        out["v_itrs"] = np.stack([np.asarray(t[c], dtype=float)
                                  for c in ("DX_DT_geo", "DY_DT_geo", "DZ_DT_geo")], axis=1)
    if "beta" in t.colnames:
        out["beta"] = np.asarray(t["beta"], dtype=float)
    return out
