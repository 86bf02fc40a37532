"""File formats: rig files, TUM trajectories, raw CSV logs, raw captures, one reader for every
recording (``raw``), sensor logs, plots."""
