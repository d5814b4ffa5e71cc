"""Make us76_reference.csv: temperature, pressure, density from the ``ambiance`` package.

``ambiance`` (ICAO Standard Atmosphere 1993, identical to the US Standard Atmosphere 1976
below 80 km) is an independent implementation. Run once with ``pip install ambiance``:

    python tests/authorities/make_us76_reference.py
"""

from pathlib import Path

import numpy as np
from ambiance import Atmosphere

heights_m = np.array([-1000.0, 0.0, 500.0, 2000.0, 5000.0, 10000.0, 11000.0, 15000.0,
                      20000.0, 25000.0, 32000.0, 40000.0, 47000.0, 50000.0, 60000.0,
                      70000.0, 79000.0])
atm = Atmosphere(heights_m)
out = Path(__file__).with_name("us76_reference.csv")
with open(out, "w") as fh:
    fh.write("height_m,temperature_k,pressure_pa,density_kg_m3,speed_of_sound_m_s\n")
    for row in zip(heights_m, atm.temperature, atm.pressure, atm.density, atm.speed_of_sound,
                   strict=True):
        fh.write(",".join(f"{v:.10g}" for v in row) + "\n")
