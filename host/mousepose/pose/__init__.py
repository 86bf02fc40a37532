"""Numeric core of mousepose (numpy only): rig model, exact estimator, seed-paper baseline,
metrics and calibration. File I/O, plotting and the CLI live outside this package.
"""

from .estimator import estimate
from .types import Estimate, EstimatorError, EstimatorOptions, FrameFlag, Reads, SensorState
from .rig import Rig, RigError, counts_to_body_mm, sensor_displacements_mm

__all__ = [
    "Estimate",
    "EstimatorError",
    "EstimatorOptions",
    "FrameFlag",
    "Reads",
    "Rig",
    "RigError",
    "SensorState",
    "counts_to_body_mm",
    "estimate",
    "sensor_displacements_mm",
]
