"""File formats: TOML inputs, CCSDS TDM and OEM, CSV trajectories."""
