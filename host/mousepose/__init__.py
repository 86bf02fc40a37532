"""mousepose: 2-D pose from N synchronised optical mouse sensors.

Layout (see README): ``protocol`` (wire format, streaming decoder), ``pose`` (numeric core),
``commands`` (one module per CLI subcommand), ``cli`` (argument parsing only).
"""

__version__ = "0.1.0"
