"""The emulated FCT3065 flags a host that breaks the datasheet timing: a read that clocks data
sooner than tHOLD after its address, an access sooner than the recovery time after a write, an
SCLK half period under 50 ns (10 MHz).
Driven directly through the model (harness/model_check.c) with chosen timing; the firmware's
own timing is checked by the same counters in every rig run (test_vrig_exact)."""

from __future__ import annotations

import subprocess

import pytest

from mousepose.vrig import HARNESS_DIR
from mousepose.firmware.build import compile_host_program


@pytest.fixture(scope="module")
def model_check():
    return compile_host_program(
        "vrig_model_check", [HARNESS_DIR / "model_check.c", HARNESS_DIR / "fct3065_model.c"],
        include_dirs=[HARNESS_DIR])


def _run(binary, half_ns, hold_ns, gap_ns) -> dict[str, int]:
    out = subprocess.run([str(binary), str(half_ns), str(hold_ns), str(gap_ns)],
                         capture_output=True, text=True, check=True, timeout=30).stdout
    return {k: int(v) for k, v in (line.split() for line in out.splitlines())}


def test_access_within_the_datasheet_limits_is_clean(model_check):
    r = _run(model_check, half_ns=500, hold_ns=4000, gap_ns=150_000)
    assert (r["product_id1"], r["operation_mode"]) == (0x30, 0xA0)
    assert r["thold_violations"] == r["recovery_violations"] == r["contention"] == 0
    assert r["sclk_violations"] == 0


def test_sclk_at_the_datasheet_limit_is_clean_and_faster_is_a_violation(model_check):
    at_limit = _run(model_check, half_ns=50, hold_ns=4000, gap_ns=150_000)
    assert at_limit["sclk_violations"] == 0 and at_limit["product_id1"] == 0x30
    too_fast = _run(model_check, half_ns=49, hold_ns=4000, gap_ns=150_000)
    # every edge after the first of each access (the tHOLD and the gaps are long)
    assert too_fast["sclk_violations"] > 40


def test_read_data_clocked_before_thold_is_a_violation(model_check):
    r = _run(model_check, half_ns=500, hold_ns=1000, gap_ns=150_000)
    assert r["thold_violations"] == 1 and r["recovery_violations"] == 0


def test_access_too_soon_after_a_write_is_a_violation(model_check):
    r = _run(model_check, half_ns=500, hold_ns=4000, gap_ns=20_000)
    assert r["recovery_violations"] == 1 and r["thold_violations"] == 0
