import json
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

# No per-example deadline: a loaded machine makes any example slow now and then, and a
# property test must fail on the property, never on the clock.
settings.register_profile("mousepose", deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("mousepose")

ROOT = Path(__file__).resolve().parents[1]
VECTORS_PATH = ROOT / "protocol" / "vectors" / "vectors.json"


def load_vectors() -> dict:
    return json.loads(VECTORS_PATH.read_text())


@pytest.fixture(scope="session")
def vectors() -> dict:
    return load_vectors()
