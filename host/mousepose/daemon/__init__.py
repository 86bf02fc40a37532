"""The live daemon (`mousepose run`): connector, session timeline, health, outputs, the loop.

See ``loop`` for how the parts fit together.
"""

from .health import Health, HealthMonitor, HealthThresholds
from .loop import Daemon, RunStats
from .options import RunOptions

__all__ = ["Daemon", "Health", "HealthMonitor", "HealthThresholds", "RunOptions", "RunStats"]
