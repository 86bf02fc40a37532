"""`mousepose conformance` against the virtual rig (the real firmware in simavr, live), on
both boards' firmware (MEGA 2560 and ATmega328P: the suite is unchanged, the spec is the
contract), and against deliberately broken devices: a fault-injecting proxy breaks one clause
each, and the suite must fail exactly that clause.
"""

import json
import subprocess
import sys

import pytest

from faulty_port import FaultyPort
from mousepose.device.conformance import Verdict, run_checks
from mousepose.device.link import DeviceLink, open_port

LIVE = "sim://still?rig=paper3&speed=live"


def _results(url: str, fault: str | None = None):
    port = open_port(url)
    try:
        link = DeviceLink(FaultyPort(port, fault) if fault else port)
        return run_checks(link)
    finally:
        port.close()


@pytest.mark.parametrize("board", ["mega", "nano"])
def test_virtual_rig_passes_every_applicable_clause(board):
    proc = subprocess.run([sys.executable, "-m", "mousepose", "conformance", "--port",
                           f"{LIVE}&board={board}", "--json"],
                          capture_output=True, text=True, timeout=180)

    report = json.loads(proc.stdout)
    failed = [r for r in report["results"] if r["verdict"] == "fail"]
    assert proc.returncode == 0 and report["passed"], failed
    clauses = {r["clause"] for r in report["results"]}
    assert {"S6.1.1", "S7.4", "S8.1", "S8.2", "S8.3", "S8.4", "S6.3.1", "S6.3.2"} <= clauses
    # every check names a clause that exists in the spec
    spec = open("protocol/spec.md").read()
    assert all(f"[{c}]" in spec or f"## {c}." in spec or f"### {c} " in spec for c in clauses)


@pytest.mark.parametrize("board", ["mega", "nano"])
def test_faulted_sensor_makes_the_held_counts_clause_applicable(board):
    results = _results(f"sim://still?rig=paper3&speed=live&missing=2&board={board}")

    held = [r for r in results if r.clause == "S6.1.4"]
    assert [r.verdict for r in held] == [Verdict.PASS], held


@pytest.mark.parametrize("fault, clause", [
    ("seq_skip", "S6.1.1"),         # a sequence number skipped every 50 frames
    ("bad_crc_health", "S3.2"),     # the periodic HEALTH frames carry a bad CRC
    ("ignore_ping", "S8.1"),        # the device never answers PING
])
def test_broken_device_fails_exactly_the_clause_it_breaks(fault, clause):
    results = _results(LIVE, fault)

    failed = {r.clause for r in results if r.verdict is Verdict.FAIL}
    assert failed == {clause}, [r.line() for r in results if r.verdict is Verdict.FAIL]


def test_failure_evidence_names_what_was_seen():
    results = _results(LIVE, "seq_skip")

    (seq,) = [r for r in results if r.clause == "S6.1.1"]
    assert "SAMPLE seq increments by 1 mod 2^16" in seq.title
    assert "saw" in seq.evidence and "->" in seq.evidence
