"""Make the simulated five-network event of issue 11 (this folder's files).

    python tests/data/simulated-5-network/make_event.py

Needs kiseki with the ``geoid`` extra. Seeded: the same files on every run.
"""

from pathlib import Path

from kiseki.simulation_fireball import simulate_five_network_event, write_five_network_event

if __name__ == "__main__":
    here = Path(__file__).parent
    for old in here.glob("*.ecsv"):
        old.unlink()
    for p in write_five_network_event(simulate_five_network_event(seed=11), here):
        print(p.name)
