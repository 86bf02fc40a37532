"""File formats: rig files, TUM trajectories, raw CSV logs, raw captures, sensor logs, plots."""
