"""``kiseki simulate``: a scenario -> one run's input files."""

from __future__ import annotations

from kiseki.io.simulation_products import write_simulation
from kiseki.simulation.scenario import load_scenario


def run(args) -> int:
    scenario = load_scenario(args.scenario)
    written = write_simulation(scenario, args.out, run=args.run, rate_hz=args.rate,
                               sites=args.sites)
    print(f"wrote {', '.join(p.name for p in written)} to {args.out}/")
    return 0
