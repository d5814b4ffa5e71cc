"""``kiseki compare``: an estimate file and a reference -> differences -> CSV, JSON, plot."""

from __future__ import annotations

from pathlib import Path

from kiseki.errors import InputError
from kiseki.io.comparison import read_estimate_trajectory, write_comparison
from kiseki.io.reference import read_reference
from kiseki.io.staging import staged_folder
from kiseki.io.summary import run_header
from kiseki.products.compare import compare


def run(args) -> int:
    est_path = Path(args.estimate)
    for path, field in ((est_path, "estimate"), (Path(args.reference), "--reference")):
        if not path.is_file():
            raise InputError("file not found", source=path, field=field)
    reference = read_reference(args.reference, args.body)
    epochs, states, cov = read_estimate_trajectory(est_path)
    cmp = compare(epochs, states, reference, cov)
    command = getattr(args, "command_line", None)
    with staged_folder(args.out, command, getattr(args, "force", False)) as folder:
        summary = write_comparison(cmp, folder, plots=not args.no_plots,
                                   header=run_header(command))
    print(f"{summary['epochs']} epochs: RMS position difference "
          f"{summary['rms_position_m']:.1f} m, RMS velocity difference "
          f"{summary['rms_velocity_m_s']:.2f} m/s; wrote {args.out}/")
    return 0
