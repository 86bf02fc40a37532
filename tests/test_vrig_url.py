"""The sim:// pySerial URL: the virtual rig behind any --port (real firmware in simavr, real
host decoder and device session). All runs are in fast mode and end in simulated time. The
runs that exercise the firmware (noise, reboot) run on both boards' firmware."""

from __future__ import annotations

import numpy as np
import pytest
import serial

from mousepose.device.link import DeviceLink, LinkLost, open_port
from mousepose.protocol import MsgType, Status, StreamDecoder, decode_bytes
from mousepose.io.tum import read_tum
from mousepose.vrig.protocol_sim import parse_url

LEAD_S = 0.4


def _read_all(port) -> bytes:
    """Everything until the port raises (end=close, duration, outage)."""
    data = bytearray()
    while True:
        try:
            data += port.read(4096)
        except serial.SerialException:
            return bytes(data)


def _run_url(url: str):
    """Open ``url``, read it to its end; (bytes, session)."""
    port = serial.serial_for_url(url)
    data = _read_all(port)
    session = port.session
    port.close()
    return data, session


def _samples(data: bytes):
    events, _ = decode_bytes(data)
    return events, [e for e in events if e.ok and e.type is MsgType.SAMPLE]


def _counts(e) -> np.ndarray:
    return np.array([[s["x_counts"], s["y_counts"]] for s in e.fields["sensors"]])


def test_url_parameters_are_parsed_and_bad_ones_named():
    o = parse_url("sim://inverted_l?sensors=8&seed=3&speed=fast&fault=2:unplugged:1-1.5"
                  "&reboot_at=2.5&outage=3-3.5&end=close&flip=0.001&drop=0.002&session=a")
    assert o.rig.n_sensors == 8 and o.seed == 3 and o.live_rate == 0.0 and o.end_close
    assert o.faults[0].sensor == 2 and (o.faults[0].start_s, o.faults[0].end_s) == (1.0, 1.5)
    assert o.reboot_at_s == [2.5] and o.outages_s == [(3.0, 3.5)]
    assert (o.flip, o.drop, o.session) == (0.001, 0.002, "a")
    assert parse_url("sim://still?rig=rect4").rig.n_sensors == 4
    assert parse_url("sim://spin").live_rate == 1.0  # live by default, like hardware
    with pytest.raises(ValueError, match="frobnicate"):
        parse_url("sim://still?frobnicate=1")
    with pytest.raises(serial.SerialException, match="outage"):
        serial.serial_for_url("sim://still?outage=2-1")


def test_board_parameter_picks_the_firmware_and_refuses_what_it_cannot_read():
    assert parse_url("sim://still").board == "mega"
    assert parse_url("sim://still?board=nano&sensors=6").board == "nano"
    assert parse_url("sim://still?board=uno").board == "nano"  # the same 328P build
    with pytest.raises(ValueError, match="board=nano.*1..6"):
        parse_url("sim://still?rig=ring8&board=nano")
    with pytest.raises(ValueError, match="unknown board 'teensy'"):
        parse_url("sim://still?board=teensy")


def test_wiring_parameter_picks_the_clock_wiring_and_names_a_bad_one():
    assert parse_url("sim://still").wiring == "shared"
    assert parse_url("sim://still?wiring=per_sensor&board=nano").wiring == "per_sensor"
    with pytest.raises(ValueError, match="unknown wiring 'daisy'.*shared, per_sensor"):
        parse_url("sim://still?wiring=daisy")


def test_daemon_style_session_handshake_commands_and_stream():
    port = open_port(f"sim://semicircle?rig=paper3&speed=fast&lead={LEAD_S}&duration=1.5")
    link = DeviceLink(port)
    info = link.handshake()
    assert info["n"] == 3 and [s["product_id1"] for s in info["sensors"]] == [0x30] * 3
    ack = link.command(MsgType.PING, token=0x1234)
    assert ack.type is MsgType.ACK and ack.fields["value"] == 0x1234
    link.configure(frame_hz=250)
    samples = []
    with pytest.raises(LinkLost):
        while True:
            samples += [e for e in link.poll() if e.ok and e.type is MsgType.SAMPLE]
    port.close()
    t = [e.fields["t_us"] for e in samples[-50:]]
    assert set(np.diff(t)) == {4000}  # SET_FRAME_RATE 250 took effect
    assert samples[-1].fields["t_us"] >= 1_490_000  # ran to duration=1.5 in device time


def test_end_close_stops_after_the_trajectory_and_gt_is_in_rig_time(tmp_path):
    gt = tmp_path / "gt.tum"
    data, session = _run_url(f"sim://straight?sensors=1&speed=fast&lead={LEAD_S}&end=close"
                             f"&noise=off&gt={gt}&length_mm=0&truth=1")
    _, samples = _samples(data)
    end_us = session.plan.end_us
    assert samples[-1].fields["t_us"] >= end_us
    traj = read_tum(gt)
    assert traj.t_s[0] == 0.0 and abs(traj.t_s[1] - LEAD_S) < 1e-9
    assert abs(traj.t_s[-1] - end_us / 1e6) <= 0.001
    assert abs(traj.xy_mm[-1, 0] - 0.0) < 1e-6


@pytest.mark.parametrize("board", ["mega", "nano"])
def test_line_noise_loses_only_the_hit_frames_and_no_motion(board):
    data, session = _run_url(f"sim://semicircle?sensors=3&speed=fast&lead={LEAD_S}&board={board}"
                             "&duration=1.4&truth=1&flip=0.0005&drop=0.0005&line_seed=5")
    truth = session.rig.truth()
    events, samples = _samples(data)
    assert any(e.status is Status.CRC_MISMATCH or not e.ok for e in events)
    # Frames of the clean stream (by byte range) that a noisy byte fell into.
    clean = bytes(session.clean)
    ends = [i for i, b in enumerate(clean) if b == 0]
    hit_frames = {int(np.searchsorted(ends, h)) for h in session.hits}
    clean_events, clean_samples = _samples(clean)
    assert len(session.hits) > 10
    frame_of_seq = {}
    dec = StreamDecoder()
    pos = 0
    for i, end in enumerate(ends):
        for e in dec.feed(clean[pos:end + 1]):
            if e.ok and e.type is MsgType.SAMPLE:
                frame_of_seq[e.fields["seq"]] = i
        pos = end + 1
    got = {e.fields["seq"] for e in samples}
    lost = {s for s in frame_of_seq if s not in got}
    assert lost and all(frame_of_seq[s] in hit_frames for s in lost)
    for e in samples:  # what arrived is exact, so the cumulative counts lose no motion
        np.testing.assert_array_equal(_counts(e), truth.reported[truth.at(e.fields["t_us"])])
    assert samples[-1].fields["seq"] >= clean_samples[-1].fields["seq"] - 2


@pytest.mark.parametrize("board", ["mega", "nano"])
def test_reboot_restarts_counts_and_seq_while_the_robot_moves(board):
    data, session = _run_url(f"sim://inverted_l?sensors=3&speed=fast&lead={LEAD_S}&board={board}"
                             "&duration=1.6&truth=1&reboot_at=0.4&speed_mm_s=300")
    truth = session.rig.truth()
    events, samples = _samples(data)
    infos = [e for e in events if e.ok and e.type is MsgType.INFO]
    assert len(infos) == 2 and infos[1].fields["reset_cause"] & 0x02  # external reset
    restart = next(i for i in range(1, len(samples))
                   if samples[i].fields["seq"] < samples[i - 1].fields["seq"])
    before, after = samples[:restart], samples[restart:]
    assert after[0].fields["seq"] == 0 and after[0].fields["t_us"] < before[-1].fields["t_us"]
    for e in before:
        np.testing.assert_array_equal(_counts(e), truth.reported[truth.at(e.fields["t_us"])])
    k0 = truth.at(after[0].fields["t_us"], resets=1)
    base = _counts(after[0])
    assert np.abs(base).max() < 50  # counts restarted near 0
    for e in after[1:]:
        k = truth.at(e.fields["t_us"], resets=1)
        np.testing.assert_array_equal(_counts(e) - base, truth.reported[k] - truth.reported[k0])
    assert np.abs(truth.reported[-1] - truth.reported[k0]).max() > 500  # it kept moving


def test_outage_then_reopen_attaches_to_the_same_running_rig():
    url = (f"sim://semicircle?sensors=3&speed=fast&lead={LEAD_S}&duration=1.6&truth=1"
           "&outage=0.2-0.4&session=test-outage")
    port = serial.serial_for_url(url)
    first = _read_all(port)
    session = port.session
    port.close()
    while True:  # the daemon's reconnect loop: fails while the link is down
        try:
            port = serial.serial_for_url(url)
            break
        except serial.SerialException as exc:
            assert "outage" in str(exc)
    assert port.session is session
    second = _read_all(port)
    port.close()
    truth = session.rig.truth()
    _, s1 = _samples(first)
    _, s2 = _samples(second)
    assert s1[-1].fields["t_us"] < (LEAD_S + 0.2) * 1e6 + 2000
    assert s2[0].fields["t_us"] >= (LEAD_S + 0.4) * 1e6
    assert s2[0].fields["seq"] > s1[-1].fields["seq"]  # same boot: seq and counts go on
    for e in s1 + s2:
        np.testing.assert_array_equal(_counts(e), truth.reported[truth.at(e.fields["t_us"])])


def test_pty_bridge_serves_the_rig_on_a_tty_path():
    import threading
    import time

    from mousepose.protocol import encode_frame
    from mousepose.vrig.pty import bridge

    paths: list[str] = []
    th = threading.Thread(target=bridge, args=(f"sim://spin?sensors=3&speed=live&lead={LEAD_S}"
                                               "&duration=2.5", paths.append), daemon=True)
    th.start()
    while not paths and th.is_alive():
        time.sleep(0.01)
    port = serial.Serial(paths[0], timeout=0.05)
    port.write(encode_frame(MsgType.GET_INFO, {"tag": 9}))
    data = _read_all(port)  # until the bridge closes the tty at the rig's end
    port.close()
    th.join(timeout=60)
    events, samples = _samples(data)
    answers = [(e.type, e.fields.get("tag")) for e in events if e.ok and e.type is not MsgType.SAMPLE
               and e.type is not MsgType.HEALTH]
    at = answers.index((MsgType.ACK, 9))
    assert answers[at + 1] == (MsgType.INFO, None)
    # opening a tty flushes what it had queued (pySerial's open), so a test that opens the pty
    # late on a loaded machine joins mid-frame: at most that first frame may be damaged; and
    # the rig ends (the device is gone) wherever its UART was, so the last may be cut short
    assert all(e.ok for e in events[1:-1]) and len(samples) > 500
    assert events[-1].ok or events[-1].status is Status.INCOMPLETE
    assert not th.is_alive()  # the bridge ends with the rig



@pytest.mark.parametrize("line_seed", [1, 2, 3])
def test_a_very_noisy_line_still_opens_because_the_boot_is_judged_on_the_clean_side(line_seed):
    # at flip >= 5e-3 the boot INFO rarely survives the line; the port opens all the same
    data, session = _run_url(f"sim://straight?sensors=1&speed=fast&lead={LEAD_S}&end=close"
                             f"&length_mm=20&truth=1&flip=1e-2&line_seed={line_seed}")

    events, samples = _samples(data)
    assert session.booted and session.hits       # the line did hit bytes
    assert any(not e.ok for e in events) and samples
