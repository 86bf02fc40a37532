import json
import re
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


@pytest.fixture
def tmpfs(tmp_path):
    """``tmpfs(size)``: a new tmpfs of ``size`` ("160k", "2m") under tmp_path, unmounted after
    the test (a full disk on demand; mounting one needs root, else the test is skipped)."""
    import subprocess

    mounted = []

    def mount(size: str) -> Path:
        mnt = tmp_path / f"tmpfs{len(mounted)}"
        mnt.mkdir()
        if subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(mnt)],
                          capture_output=True).returncode != 0:
            pytest.skip("cannot mount a tmpfs here (needs root)")
        mounted.append(mnt)
        return mnt

    try:
        yield mount
    finally:
        for mnt in mounted:
            subprocess.run(["umount", str(mnt)], check=False)


# Tests that run the firmware (simavr, the virtual rig, PlatformIO builds) or a second stack
# (ROS 2 from PyPI) carry the marker `sim`, found from their module's text so that no list can
# drift: tools/test-pythons runs the rest (`-m "not sim"`) on Python 3.10 and 3.13 too.
_SIM_WORDS = re.compile(r"sim://|mousepose\.(vrig|demo|bench)|firmware_for|build_firmware|"
                        r"compile_host_program|simavr|ros2-venv|tools/demo|colcon")
_sim_modules: dict[str, bool] = {}


def _needs_sim(path: Path) -> bool:
    key = str(path)
    if key not in _sim_modules:
        _sim_modules[key] = bool(_SIM_WORDS.search(path.read_text(encoding="utf-8")))
    return _sim_modules[key]


def pytest_collection_modifyitems(config, items):
    for item in items:
        if _needs_sim(Path(item.fspath)):
            item.add_marker(pytest.mark.sim)
