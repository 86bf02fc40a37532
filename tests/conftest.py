import json
import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

# No per-example deadline: a loaded machine makes any example slow now and then, and a
# property test must fail on the property, never on the clock. Derandomised: every clone runs
# the same examples, so a red run is reproducible by anyone (HYPOTHESIS_PROFILE=explore for a
# random search; what it finds goes into the test as an @example).
settings.register_profile("mousepose", deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("explore", deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "mousepose"))

ROOT = Path(__file__).resolve().parents[1]
VECTORS_PATH = ROOT / "protocol" / "vectors" / "vectors.json"


def load_vectors() -> dict:
    return json.loads(VECTORS_PATH.read_text())


@pytest.fixture(scope="session")
def vectors() -> dict:
    return load_vectors()
