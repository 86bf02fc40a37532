"""Device 10's findings (issue 26, a second independent device written from spec.md alone, run
over socket://): the suite's false FAILs on legal behaviour and the broken rules it let
through.

As device 9's (tests/test_conformance_device9.py): broken devices are the real firmware on the
virtual rig behind ``FaultyPort``, one rule broken each, run with ``only`` the checks that
judge it; the checks whose verdict is a matter of the stream alone on synthetic streams.
"""

import pytest

from faulty_port import FaultyPort
from mousepose.device.conformance import Verdict, _boot_delimiter, _Inconclusive
from mousepose.protocol import ST_OK, MsgType, StreamDecoder, encode_frame
from test_conformance_device9 import _Scripted, _session
from test_conformance_vrig import STILL, _failed, _lines, _report

# fault, rig, the checks run (``only``), the checks that must fail
DEVICE10: list = []


@pytest.mark.parametrize("fault, url, only, checks", DEVICE10, ids=[f for f, *_ in DEVICE10])
def test_device10_mutant_fails_the_check_of_its_rule(fault, url, only, checks):
    report = _report(url, lambda p: FaultyPort(p, fault), only=only, byte_exact=True)

    assert _failed(report) == checks, _lines(report, Verdict.FAIL, Verdict.INCONCLUSIVE)


# ---- 2.1: S2.4's delimiter, before the first byte this host read -------------------------

def test_a_boot_frame_at_the_first_byte_read_is_inconclusive_not_failed():
    # device 10's 2.1: a device that boots as the socket is accepted sends 0x00 first, and
    # pySerial's open discards it when it comes within the open; the suite cannot tell that
    # from a device without it, and S2.4 is a SHOULD: never a FAIL, whatever the timing
    boot = _Scripted(hold=0, period=1)._info(0, 0)
    frames = encode_frame(MsgType.INFO, boot) + b"".join(
        encode_frame(MsgType.SAMPLE, {"seq": k, "t_us": 1000 * (k + 1), "sensors": [
            {"status": ST_OK, "x_counts": 0, "y_counts": 0, "quality": 30}]}) for k in range(5))
    with pytest.raises(_Inconclusive, match="first byte this host read.*SHOULD"):
        _boot_delimiter(_session(StreamDecoder().feed(frames)))
    assert "at stream offset 1, after a delimiter" in _boot_delimiter(
        _session(StreamDecoder().feed(b"\x00" + frames)))


def test_the_real_firmware_without_its_boot_delimiter_gets_no_fail():
    # the rig's stream with the boot's 0x00 taken out (the proxy's no_boot_delimiter)
    report = _report(STILL, lambda p: FaultyPort(p, "no_boot_delimiter"), only=["S2.4"],
                     byte_exact=True)

    (r,) = report.results
    assert r.verdict is Verdict.INCONCLUSIVE and "SHOULD" in r.evidence, r.line()
