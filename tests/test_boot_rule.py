"""S6.2.4 (1.4), the one reboot rule, on random device histories: random reboot instants
(the old boot's clock anywhere in its 32-bit range, after any number of wraps, ``seq``
anywhere), damaged BOOT INFOs, lost SAMPLEs and outages across both wraps.

Four implementations follow the same stream and must mark the same boots: the stream decoder
(``restart``), the capture reader (``place_frames``), the daemon's ``SessionTimeline`` and the
spec-only ``SpecBoots`` (tests/spec_decoder.py, from the text). Against the truth: no false
boot ever, and a reboot is missed only where S6.2.4's numbers say it can be."""

from __future__ import annotations

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import spec_decoder
from mousepose.daemon.timeline import SessionTimeline
from mousepose.protocol import (LAYOUTS, MsgType, StreamDecoder, decode_samples, encode_frame)
from mousepose.protocol.samples import place_frames, reads_from_batch

TICK_HZ = 1000
TICK_US = 1_000_000 // TICK_HZ
W32, M16 = 2**32, 2**16
_SENSOR = {"status": 1, "x_counts": 0, "y_counts": 0, "quality": 0}
_INFO = {"fw_major": 1, "fw_minor": 4, "fw_patch": 0, "n": 1, "tick_hz": TICK_HZ,
         "frame_hz": 1000, "cpi": 1000, "baud": 1000000, "wiring": 0, "reset_cause": 1,
         "build_id": 0, "sensors": [{"product_id1": 0x30, "product_id2": 0x70}], "board": 1,
         **dict.fromkeys(LAYOUTS[MsgType.INFO].tail_groups[1][1], 0)}
_INFO.update(latch_delay_ns=37300, sclk_period_ns=2000, hold_ns=4000, burst_us=140,
             resync_low_us=2, resync_idle_us=1700, resync_skip_ticks=1, resync_first_ms=16,
             resync_max_ms=1024, fallback_resync_ms=2048)


def _t(boot: dict, k: int) -> int:
    """S7.2, S6.1.2.exact: the k-th SAMPLE of a boot at one frame rate from boot tick B."""
    return (boot["B"] + (k + 1) * boot["tpf"]) * TICK_US % W32


# a boot: its boot tick, its frame rate, and the windows of SAMPLEs the host decodes
# (first SAMPLE index, length); the gap between windows is an outage shorter than 2^31 µs
_BOOT = st.fixed_dictionaries({
    "B": st.sampled_from([4, 326, 328]),
    "tpf": st.sampled_from([1, 2, 4, 10]),
    "start": st.one_of(st.integers(0, 4), st.integers(0, 3 * 2**32 // 1000),
                       st.integers(2**32 // 1000 - 40, 2**32 // 1000 + 5),      # clock wrap
                       st.integers(M16 - 8, M16 + 3)),                          # seq wrap
    "windows": st.lists(st.tuples(st.integers(1, 2_000_000), st.integers(1, 6)),
                        min_size=1, max_size=4),
    "first_len": st.integers(1, 6),
    "info": st.sampled_from(["ok", "damaged", "lost"]),
})


def _history(boots: list[dict]) -> tuple[bytes, list[tuple[int, int, int]]]:
    """The stream, and its SAMPLEs as (boot, seq, t_us)."""
    out, truth = bytearray(b"\x00"), []
    for i, b in enumerate(boots):
        if i and b["info"] != "lost":
            frame = encode_frame(MsgType.INFO, {**_INFO, "frame_hz": TICK_HZ // b["tpf"]})
            if b["info"] == "damaged":
                frame = frame[:10] + bytes([frame[10] ^ 0x55]) + frame[11:]
            out += frame
        k = b["start"] if i == 0 else b["start"] % 5       # a later boot is seen from its start
        spans = [(k, b["first_len"])]
        for gap, n in b["windows"]:
            gap = min(gap, (2**31 - 1) // (b["tpf"] * TICK_US) - 8)
            k = spans[-1][0] + spans[-1][1] + gap
            spans.append((k, n))
        for k0, n in spans:
            for k in range(k0, k0 + n):
                seq, t = k % M16, _t(b, k)
                out += encode_frame(MsgType.SAMPLE, {"seq": seq, "t_us": t, "n": 1,
                                                     "sensors": [_SENSOR]})
                truth.append((i, seq, t))
    return bytes(out), truth


def _stream_boots(data: bytes, chunk: int) -> tuple[list[bool], list[int]]:
    dec = StreamDecoder()
    evs = []
    for i in range(0, len(data), chunk):
        for e in dec.feed_runs(data[i:i + chunk]):
            evs += e.events() if hasattr(e, "events") else [e]
    evs += dec.flush()
    smp = [e for e in evs if e.ok and e.type is MsgType.SAMPLE]
    return [e.restart for e in smp], [e.lost_before for e in smp]


def _timeline_boots(data: bytes) -> list[bool]:
    dec, tl, out = StreamDecoder(), SessionTimeline(), []
    for k, e in enumerate(dec.feed(data) + dec.flush()):
        if not e.ok:
            continue
        if e.type is MsgType.INFO:
            tl.device_info(e.fields, e.version)
        elif e.type is not MsgType.SAMPLE:
            tl.other_frame(e.type, e.fields)
        else:
            f = e.fields
            rb = tl.is_reboot(f["t_us"], f["seq"], False)
            tl.sample(f["t_us"], f["seq"], e.lost_before, 1.0 + k * 1e-3, rb)
            out.append(rb)
    return out


def _spec_boots(data: bytes) -> tuple[list[bool], list]:
    boots, flags, lost = spec_decoder.SpecBoots(), [], []
    for ev in spec_decoder.decode(data):
        if ev["status"] != "OK":
            continue
        got = boots.feed(ev, 0x14)
        if got is not None:
            flags.append(got["boot"] is not None)
            lost.append(got["lost"])
    return flags, lost


def _may_miss(prev: tuple, cur: tuple, old_has_p: bool, tpf: int, tick_known: bool) -> bool:
    """S6.2.4's stated misses for a reboot whose BOOT INFO did not arrive."""
    (_, sa, ta), (_, sb, tb) = prev, cur
    d, s = (tb - ta) % W32, (sb - sa) % M16
    if d >= 2**31 or (tick_known and sb < sa and (d + s) * TICK_HZ < s * 10**6):
        return False
    if tb < ta and old_has_p:
        p = tpf * TICK_US
        e = ((d + p // 2) // p - s) % M16
        return e <= 16 or e == M16 - 1
    return True


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(_BOOT, min_size=1, max_size=4), st.integers(1, 400))
def test_every_host_marks_the_same_boots_and_only_true_ones(boots, chunk):
    data, truth = _history(boots)

    restart, lost = _stream_boots(data, chunk)
    batch = place_frames(decode_samples(data))
    timeline = _timeline_boots(data)
    spec, spec_lost = _spec_boots(data)

    # one rule: the same boots everywhere, and the same losses (S6.1.1)
    assert restart == batch.reboot.tolist() == timeline == spec
    assert lost == batch.lost.tolist() == [x if isinstance(x, int) else 0 for x in spec_lost]
    # no false boot; a reboot missed only where S6.2.4 says it can be
    for j in range(1, len(truth)):
        new = truth[j][0] != truth[j - 1][0]
        if not new:
            assert not restart[j], (j, truth[j - 1], truth[j])
            continue
        b = boots[truth[j][0]]
        if b["info"] == "ok" or restart[j]:
            assert restart[j]
            continue
        old = [x for x in truth[:j] if x[0] == truth[j - 1][0]]
        ta_steps = {(y[2] - x[2]) % W32 for x, y, z in zip(old, old[1:], old[2:])
                    if (y[1] - x[1]) % M16 == 1 == (z[1] - y[1]) % M16
                    and (y[2] - x[2]) % W32 == (z[2] - y[2]) % W32}
        tpf = boots[truth[j - 1][0]]["tpf"]
        tick_known = any(x["info"] == "ok" for x in boots[1:truth[j][0]])   # an INFO decoded
        assert _may_miss(truth[j - 1], truth[j], bool(ta_steps), tpf, tick_known), \
            (truth[j - 1], truth[j])


def test_a_reboot_from_the_upper_half_of_the_clock_with_its_boot_info_damaged():
    # the H1 case: the old clock at 3.0e9 µs (upper half), the new boot's first SAMPLE at
    # 5000 µs: d = 2^32 - 3e9 + 5000 < 2^31 looks forward; (b3) sees the wrap does not fit seq
    old = {"B": 326, "tpf": 1, "start": 3_000_000 - 327, "windows": [], "first_len": 5,
           "info": "ok"}
    new = {"B": 4, "tpf": 1, "start": 0, "windows": [], "first_len": 3, "info": "damaged"}
    data, truth = _history([old, new])
    assert truth[4][2] > 2**31 and truth[5][2] == 5000
    restart, _ = _stream_boots(data, 64)
    assert restart == [False] * 5 + [True, False, False]
    assert place_frames(decode_samples(data)).reboot.tolist() == restart
    assert _spec_boots(data)[0] == restart == _timeline_boots(data)


def test_the_stream_s_first_sample_is_a_baseline_even_after_its_boot_info():
    # S6.2.4 (1.4, M1): a BOOT INFO then seq 0 carrying 40 counts since boot (an MCU-only
    # reset's held motion): the first decoded SAMPLE is the reference, no motion credited;
    # the next one's 7 counts are
    out = bytearray(b"\x00") + encode_frame(MsgType.INFO, _INFO)
    for seq, x in ((0, 40), (1, 47)):
        out += encode_frame(MsgType.SAMPLE, {"seq": seq, "t_us": (5 + seq) * 1000, "n": 1,
                                             "sensors": [dict(_SENSOR, x_counts=x)]})
    reads = reads_from_batch(decode_samples(bytes(out)))
    assert reads.dx_counts[:, 0].tolist() == [0, 7]
    assert not place_frames(decode_samples(bytes(out))).reboot.any()


def test_a_reboot_mark_names_a_sample_of_its_own_session_and_judges_those_after_it():
    # S11.3 (1.4, M3): a REBOOT mark two frames after the SAMPLE it names makes that SAMPLE a
    # boot and the SAMPLEs between are counted against the new boot; a mark whose pair exists
    # only in an earlier session names nothing and is ignored
    from mousepose.io.capture import mark_frame
    from mousepose.protocol import MarkKind

    def smp(seq, t):
        return encode_frame(MsgType.SAMPLE, {"seq": seq, "t_us": t, "n": 1, "sensors": [_SENSOR]})

    out = bytearray(mark_frame(MarkKind.SESSION))
    out += b"".join(smp(k, 5000 + 1000 * k) for k in range(4))
    out += b"".join(smp(k, 5000 + 1000 * k) for k in range(3))    # a reboot no rule can see
    out += mark_frame(MarkKind.REBOOT, 0, 5000, 9_000_000)
    out += mark_frame(MarkKind.SESSION)
    out += b"".join(smp(k, 10_000 + 1000 * k) for k in range(3))
    out += mark_frame(MarkKind.REBOOT, 3, 8000, 1)                # seq 3 only in session 0
    place = place_frames(decode_samples(bytes(out)))
    assert place.reboot.tolist() == [False] * 4 + [True] + [False] * 5
    assert place.session_us[4:7].tolist() == [9_000_000, 9_001_000, 9_002_000]
    assert place.lost.tolist() == [0] * 10 and place.reboot_marked == 1


def test_frames_before_the_first_session_mark_are_a_session_and_a_later_mark_wins():
    # S11.2 (1.4, a reader): SAMPLEs before a file's first SESSION mark (a file cut at its
    # head) are a session of their own; two REBOOT marks naming one SAMPLE give it the later
    # mark's value_us
    from mousepose.io.capture import mark_frame
    from mousepose.protocol import MarkKind

    def smp(seq, t):
        return encode_frame(MsgType.SAMPLE, {"seq": seq, "t_us": t, "n": 1, "sensors": [_SENSOR]})

    out = bytearray(b"".join(smp(k, 5000 + 1000 * k) for k in range(40, 43)))
    out += mark_frame(MarkKind.SESSION)
    out += b"".join(smp(k, 5000 + 1000 * k) for k in range(3))
    out += b"".join(smp(k, 5000 + 1000 * k) for k in range(2))    # a reboot no rule can see
    out += mark_frame(MarkKind.REBOOT, 0, 5000, 7_000_000)
    out += mark_frame(MarkKind.REBOOT, 0, 5000, 8_000_000)
    place = place_frames(decode_samples(bytes(out)))
    assert place.session.tolist() == [0] * 3 + [1] * 5
    assert place.reboot.tolist() == [False] * 6 + [True, False]
    assert place.session_us[6:].tolist() == [8_000_000, 8_001_000]


def test_the_frame_step_is_kept_across_losses():
    # S6.2.4 (b3), the frame step exactly (H3): P is set by three SAMPLEs in a row and kept
    # when later pairs lose a SAMPLE (s = 2), so a reboot from the upper half of the clock
    # whose BOOT INFO was lost after a lossy stretch is still found by (b3)
    old = {"B": 326, "tpf": 1, "start": 3_000_000 - 327, "windows": [(1, 1), (1, 1), (1, 2)],
           "first_len": 3, "info": "ok"}
    new = {"B": 4, "tpf": 1, "start": 0, "windows": [], "first_len": 2, "info": "lost"}
    data, truth = _history([old, new])
    assert truth[6][2] > 2**31 > truth[7][2]
    want = [False] * 7 + [True, False]
    assert _stream_boots(data, 64)[0] == want == _spec_boots(data)[0] == _timeline_boots(data)
    assert place_frames(decode_samples(data)).reboot.tolist() == want
    # the old boot alone: its P after the pairs s = 2, 2, 2, 1 is still the first triple's
    dec = StreamDecoder()
    dec.feed(_history([old])[0])
    assert dec._boots.period == 1000 and dec._boots.last_t == truth[6][2]


def test_a_plain_clock_wrap_is_no_boot_whatever_was_lost():
    # the same boot across its 32-bit wrap, with 30 SAMPLEs lost at the wrap
    b = {"B": 326, "tpf": 1, "start": 2**32 // 1000 - 340, "windows": [(30, 4)],
         "first_len": 4, "info": "ok"}
    data, truth = _history([b])
    assert truth[3][2] > truth[4][2]      # the raw clock went down
    restart, lost = _stream_boots(data, 7)
    assert restart == [False] * 8 and lost == [0] * 4 + [30, 0, 0, 0]


def test_an_outage_of_2_15_or_more_samples_is_counted_from_the_clock():
    # S6.1.1 (1.4, H2): 40 000 SAMPLEs lost within a boot at 1 kHz (k = 40 001 >= 2^15 reads
    # as out of order by seq alone, and froze the count: every later SAMPLE out of order until
    # a "duplicate"); the clock says m = 40 001 frame periods, so the SAMPLE after the outage
    # is counted with 40 000 lost and the count goes on. 100 000 lost (k = 34 465) likewise;
    # and at 250 frames/s, 70 000 lost (k = 4 465 < 2^15 by seq alone: 4 464 lost)
    for tpf, gap in ((1, 40_000), (1, 100_000), (4, 70_000), (1, 2**16)):
        b = {"B": 326, "tpf": tpf, "start": 7, "windows": [(gap, 5)], "first_len": 4,
             "info": "ok"}
        data, truth = _history([b])
        want = [0] * 4 + [gap] + [0] * 4
        for chunk in (5, 4096):
            restart, lost = _stream_boots(data, chunk)
            assert restart == [False] * 9 and lost == want, (gap, lost)
        place = place_frames(decode_samples(data))
        assert place.lost.tolist() == want and not place.reboot.any()
        assert _spec_boots(data) == ([False] * 9, want)
    # without a P (two SAMPLEs of the boot before the outage) only k decides, as S6.1.1 says,
    # until three SAMPLEs after it give the boot a P: the next is m >= 2^15 periods after the
    # last counted one and counted, its lost_before the 40 000 plus the 3 not counted
    b = {"B": 326, "tpf": 1, "start": 7, "windows": [(40_000, 6)], "first_len": 2, "info": "ok"}
    data, _ = _history([b])
    ooo = "out of order"
    for chunk in (5, 4096):
        assert _stream_boots(data, chunk) == ([False] * 8, [0] * 5 + [40_003, 0, 0])
    assert place_frames(decode_samples(data)).lost.tolist() == [0] * 5 + [40_003, 0, 0]
    assert _spec_boots(data) == ([False] * 8, [0, 0, ooo, ooo, ooo, 40_003, 0, 0])


def test_runs_cut_where_the_rule_must_look_give_the_frame_by_frame_events():
    # a reboot from the upper half (BOOT INFO lost) and a clock wrap, in one chunk: feed_runs
    # (the C run path) stops its runs before those SAMPLEs and asks S6.2.4 of them alone
    wrap = {"B": 326, "tpf": 1, "start": 2**32 // 1000 - 330, "windows": [(3, 20)],
            "first_len": 20, "info": "ok"}
    new = {"B": 4, "tpf": 1, "start": 0, "windows": [], "first_len": 20, "info": "lost"}
    data, truth = _history([wrap, new])
    dec = StreamDecoder()
    runs = [x for e in dec.feed_runs(data) + dec.flush()
            for x in (e.events() if hasattr(e, "events") else [e])]
    one = StreamDecoder().feed(data)
    assert [(e.fields, e.restart, e.lost_before) for e in runs if e.ok] == \
        [(e.fields, e.restart, e.lost_before) for e in one if e.ok]
    flags = [e.restart for e in one if e.ok and e.type is MsgType.SAMPLE]
    assert flags == [False] * 40 + [True] + [False] * 19


def test_reboots_with_their_boot_info_lost_are_found_wherever_the_old_clock_was():
    # the figure in S6.2.4 and the README: 3000 reboots, the old boot's clock uniform over its
    # first 20 wraps (so in the upper half about half the time), either kind of boot before
    # and after, 0-4 of the new boot's first SAMPLEs lost, the BOOT INFO lost
    import random
    rng = random.Random(1)
    missed = []
    for _ in range(3000):
        tpf = rng.choice([1, 2])
        old = {"B": rng.choice([4, 326]), "tpf": tpf, "first_len": rng.randint(3, 5),
               "start": rng.randrange(0, 20 * 2**32 // (1000 * tpf)), "windows": [],
               "info": "ok"}
        new = {"B": rng.choice([4, 326]), "tpf": rng.choice([1, 2]), "start": rng.randrange(5),
               "windows": [], "first_len": 2, "info": "lost"}
        data, truth = _history([old, new])
        restart, _ = _stream_boots(data, 4096)
        if not restart[old["first_len"]]:
            missed.append(truth[old["first_len"] - 1:old["first_len"] + 1])
    assert missed == []


# ---- minors 0..3 (H2): no info_kind on the wire, 1.1's boot INFO and S6.2.4 (a)'s seq 0 ----

def _frame13(mtype: MsgType, fields: dict) -> bytes:
    """A 1.3 frame: version 0x13, an INFO cut to 1.3's 21 + 2n payload bytes (S5.3)."""
    from cobs import cobs
    from mousepose.protocol import build_body, crc16
    body = build_body(mtype, fields, 0x13)[:-2]
    if mtype is MsgType.INFO:
        body = body[:2 + 21 + 2 * fields["n"]]
    return cobs.encode(body + crc16(body).to_bytes(2, "little")) + b"\x00"


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, M16 - 1), st.lists(st.tuples(st.integers(1, 40), st.booleans()),
                                         min_size=1, max_size=6),
       st.sampled_from(["ok", "damaged", "lost", "none"]), st.integers(1, 300))
def test_a_1_3_device_s_boots_are_the_same_everywhere(seq0, answers, reboot, chunk):
    # a 1.3 device streaming from seq0 (through the seq wrap), answering GET_INFOs (ACK then
    # INFO; the ACK damaged when asked: the ANSWER INFO then looks like a boot INFO), and maybe
    # rebooting (its boot INFO delivered, damaged or lost): S6.2.4 (a) at minor 3 takes a boot
    # INFO as a boot only with a seq 0 after it that does not follow by one
    out, truth, k = bytearray(b"\x00"), [], seq0
    for run, damage in answers:
        for _ in range(run):
            out += _frame13(MsgType.SAMPLE, {"seq": k % M16, "t_us": (326 + k + 1) * 1000 % W32,
                                             "n": 1, "sensors": [_SENSOR]})
            truth.append(0)
            k += 1
        ack = _frame13(MsgType.ACK, {"tag": 9, "cmd": MsgType.GET_INFO, "value": 0})
        out += ack[:3] + bytes([ack[3] ^ 0x5A]) + ack[4:] if damage else ack
        out += _frame13(MsgType.INFO, _INFO)
    if reboot != "none":
        info = _frame13(MsgType.INFO, _INFO)
        out += {"ok": info, "damaged": info[:12] + bytes([info[12] ^ 0x33]) + info[13:],
                "lost": b""}[reboot]
        for j in range(3):
            out += _frame13(MsgType.SAMPLE, {"seq": j, "t_us": (4 + j + 1) * 1000, "n": 1,
                                             "sensors": [_SENSOR]})
            truth.append(1)
    data = bytes(out)
    restart, lost = _stream_boots(data, chunk)
    batch = place_frames(decode_samples(data))
    timeline = _timeline_boots(data)
    boots, spec = spec_decoder.SpecBoots(), []
    for ev in spec_decoder.decode(data):
        if ev["status"] == "OK":
            got = boots.feed(ev, 0x13)
            if got is not None:
                spec.append(got["boot"] is not None)
    assert restart == batch.reboot.tolist() == timeline == spec
    # a damaged ACK alone makes no boot; the reboot is found, by (a) or by the clock (b1)
    assert restart == [j > 0 and truth[j] != truth[j - 1] for j in range(len(truth))]


def test_a_mark_or_a_command_between_an_ack_of_get_info_and_its_info_is_skipped():
    # S6.2.4 (a), S11.3 (1.4, review 4's Q5): at minor 3 an INFO right after an ACK of GET_INFO
    # answers it; a MARK the host wrote between them (a capture) or a command decoded off a
    # loop-back link is no device frame and does not make it a boot INFO, so the seq wrap
    # after it (65535 lost: seq 0 with s = 2) is no boot, as the live host saw it
    from mousepose.io.capture import mark_frame
    from mousepose.protocol import MarkKind

    v13 = 0x13
    # (a REBOOT mark that names no SAMPLE of its session is ignored as a boot, S11.3)
    for between in (mark_frame(MarkKind.REBOOT, seq=1, t_us=1, value_us=0),
                    encode_frame(MsgType.GET_HEALTH, {"tag": 9}, v13)):
        out = bytearray(b"\x00")
        for seq in range(65530, 65535):
            out += encode_frame(MsgType.SAMPLE, {"seq": seq, "t_us": (seq + 1) * 1000, "n": 1,
                                                 "sensors": [_SENSOR]}, v13)
        out += encode_frame(MsgType.ACK, {"tag": 7, "cmd": MsgType.GET_INFO, "value": 0}, v13)
        out += between + encode_frame(MsgType.INFO, _INFO, v13)
        out += encode_frame(MsgType.SAMPLE, {"seq": 0, "t_us": 65537 * 1000, "n": 1,
                                             "sensors": [_SENSOR]}, v13)
        data = bytes(out)
        restart, _ = _stream_boots(data, 7)
        assert restart == [False] * 6
        assert place_frames(decode_samples(data)).reboot.tolist() == restart
        assert _spec_boots(data)[0] == restart == _timeline_boots(data)


def _smp(seq: int, t: int) -> bytes:
    return encode_frame(MsgType.SAMPLE, {"seq": seq % M16, "t_us": t % W32, "n": 1,
                                         "sensors": [_SENSOR]})


def _ack(cmd: int, value: int) -> bytes:
    return encode_frame(MsgType.ACK, {"tag": 1, "cmd": cmd, "value": value})


def _every_host(data: bytes) -> list[bool]:
    restart, _ = _stream_boots(data, 11)
    assert place_frames(decode_samples(data)).reboot.tolist() == restart
    assert _spec_boots(data)[0] == restart == _timeline_boots(data)
    return restart


def test_a_frame_rate_change_at_a_clock_wrap_is_no_boot():
    # S6.2.4 (b3) (1.4, review 5's H3): SET_FRAME_RATE 1000 -> 20 frames/s with the 32-bit wrap
    # in one of the first new-rate pairs: d = 50 000 us, s = 1 read against the old P = 1000
    # us was e = 49, a false boot; the decoded ACK sets P to 50 000 at once and the pair
    # across it is not asked (b3), so no boot, wherever the wrap falls
    for wrap_pair in (1, 2, 3, 4):
        new_t = [999_000 + 50_000 * (k + 1) for k in range(6)]
        below = new_t[wrap_pair - 2] if wrap_pair > 1 else 999_000
        off = W32 - below - 1          # the SAMPLE before the pair just below 2^32
        out = bytearray(b"\x00") + encode_frame(MsgType.INFO, _INFO)
        out += b"".join(_smp(k, k * 1000 + off) for k in range(1000))
        out += _ack(MsgType.SET_FRAME_RATE, 20)
        out += b"".join(_smp(1000 + k, new_t[k] + off) for k in range(6))
        assert _every_host(bytes(out)) == [False] * 1006, wrap_pair
    # five old-rate SAMPLEs lost before the ACK: d = 5 ms + 50 ms, s = 6 fits neither P
    out = bytearray(b"\x00") + encode_frame(MsgType.INFO, _INFO)
    off = W32 - 999_000 - 1
    out += b"".join(_smp(k, k * 1000 + off) for k in range(995))
    out += _ack(MsgType.SET_FRAME_RATE, 20)
    out += b"".join(_smp(1000 + k, 999_000 + 50_000 * (k + 1) + off) for k in range(4))
    assert _every_host(bytes(out)) == [False] * 999
    # and the other way (1 -> 1000 frames/s: the step across the change is up to 1 s late)
    out = bytearray(b"\x00") + encode_frame(MsgType.INFO, _INFO)
    off = W32 - 5 * 10**6 - 400_000
    out += b"".join(_smp(k, (k + 1) * 10**6 + off) for k in range(5))
    out += _ack(MsgType.SET_FRAME_RATE, 1000)
    out += b"".join(_smp(5 + k, 5 * 10**6 + 900_000 + 1000 * k + off) for k in range(5))
    assert _every_host(bytes(out)) == [False] * 10


def test_two_set_cpi_closing_samples_lost_at_a_clock_wrap_are_no_boot():
    # S6.2.4 (b3) (1.4, review 5's H3): frame_hz 1; two SET_CPIs close their frames early (3
    # ticks each, S8.4.cpi) and both closing SAMPLEs are lost (dropped, legal); b comes one
    # period after the second: s = 3, d = 1.006 s, e = -2. Each decoded ACK of SET_CPI allows
    # one more period early
    out = bytearray(b"\x00") + encode_frame(MsgType.INFO, _INFO)
    off = W32 - 4 * 10**6 - 500_000
    out += b"".join(_smp(k, (k + 1) * 10**6 + off) for k in range(4))    # a: seq 3 at 4 s
    out += _ack(MsgType.SET_CPI, 1600) + _ack(MsgType.SET_CPI, 800)       # seq 4, 5 lost
    out += _smp(6, 4 * 10**6 + 6000 + 10**6 + off)                        # across the wrap
    assert _every_host(bytes(out)) == [False] * 5
    # without the ACKs (both damaged) it reads as a boot: a false boot S6.2.4 lists
    out = out.replace(_ack(MsgType.SET_CPI, 1600) + _ack(MsgType.SET_CPI, 800), b"")
    assert _every_host(bytes(out)) == [False] * 4 + [True]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 10**6), st.integers(0, M16 - 1),
       st.lists(st.tuples(st.sampled_from([1, 2, 5, 10, 20, 50, 1000]), st.integers(1, 6),
                          st.sampled_from(["rate", "cpi"]), st.integers(0, 10**6)),
                min_size=2, max_size=5),
       st.lists(st.booleans(), min_size=40, max_size=40))
def test_frame_rate_changes_and_set_cpis_near_a_clock_wrap_are_never_a_boot(
        wrap_at, seq0, segments, lost):
    # S6.2.4 (b3) (1.4, review 5's H3) over random legal streams of one boot: frame-rate
    # changes (the first new SAMPLE one new period up to one new plus one old period less a
    # tick after the last old one, S8.4) and SET_CPIs (a closing SAMPLE 1 .. tick_hz /
    # frame_hz ticks after the one before, the grid on from it, S8.4.cpi), each with its
    # decoded ACK, any SAMPLE lost, the 32-bit clock wrap after any SAMPLE: no host finds a boot
    frames, t, tpf = [], 0, 1         # ("S", t_us) or ("A", cmd, value), t from 0
    for new_tpf, n, how, pick in segments:
        if not frames or how == "rate":
            if frames:
                frames.append(("A", MsgType.SET_FRAME_RATE, TICK_HZ // new_tpf))
                t += (new_tpf + pick % tpf - new_tpf) * TICK_US   # + one new period below
            tpf = new_tpf
        else:
            t += (1 + pick % tpf) * TICK_US                      # the closing SAMPLE
            frames += [("S", t), ("A", MsgType.SET_CPI, 800)]
        for _ in range(n):
            t += tpf * TICK_US
            frames.append(("S", t))
    times = [f[1] for f in frames if f[0] == "S"]
    off = W32 - 1 - times[wrap_at % len(times)]                 # that SAMPLE just below 2^32
    out = bytearray(b"\x00") + encode_frame(MsgType.INFO, _INFO)
    sent = seq = 0
    for f in frames:
        if f[0] == "A":
            out += _ack(f[1], f[2])
            continue
        if not lost[seq % len(lost)]:
            out += _smp(seq0 + seq, f[1] + off)
            sent += 1
        seq += 1
    assert _every_host(bytes(out)) == [False] * sent


def _spec_boots13(data: bytes) -> tuple[list[bool], list]:
    boots, flags, lost = spec_decoder.SpecBoots(), [], []
    for ev in spec_decoder.decode(data):
        if ev["status"] == "OK":
            got = boots.feed(ev, 0x13)
            if got is not None:
                flags.append(got["boot"] is not None)
                lost.append(got["lost"])
    return flags, lost


def test_seq_wraps_at_a_tick_hz_not_dividing_10_6_are_no_boot_and_reboots_are_still_found():
    # S6.2.4 (b2) (1.4, review 12's M2): a 1.3 device at tick_hz = frame_hz = 1024 (legal at
    # minors 0..3, S5.5) with t_us = floor(k * 10^6 / 1024) of tick k steps 976 or 977 µs; a
    # 976 µs step across a seq wrap was d * tick_hz < s * 10^6, a false boot at every wrap of
    # 28 of 64 boot ticks. With (b2)'s 1 µs a SAMPLE no wrap is a boot, for every boot tick B,
    # over 30 wraps (the SAMPLEs around each wrap, the outages between counted by the clock,
    # S6.1.1, its P a µs off the mean step: m off by under 30 of 65 517),
    # and a reboot whose BOOT INFO was lost is still found: by (b1) after those wraps, and by
    # (b2) from a boot that died young (old clock below the new one, seq back)
    hz = 1024
    info = dict(_INFO, fw_minor=3, tick_hz=hz, frame_hz=hz)

    def smp(seq, tick):
        return _frame13(MsgType.SAMPLE, {"seq": seq % M16, "t_us": tick * 10**6 // hz % W32,
                                         "n": 1, "sensors": [_SENSOR]})

    def hosts(data):
        restart, lost = _stream_boots(data, 13)
        assert place_frames(decode_samples(data)).reboot.tolist() == restart
        assert _timeline_boots(data) == restart
        spec, spec_lost = _spec_boots13(data)
        assert spec == restart and [x if isinstance(x, int) else 0 for x in spec_lost] == lost
        return restart, lost

    for B in range(64):
        out, want_lost = bytearray(b"\x00") + _frame13(MsgType.INFO, info), []
        for j in range(30):       # 20 SAMPLEs a window: three in a row share a step, a P
            seqs = range(j * M16 - 10, j * M16 + 10) if j else range(20)
            out += b"".join(smp(q, B + 1 + q) for q in seqs)
            want_lost += ([65_516] if j > 1 else [65_506] if j else [0]) + [0] * 19
        out += b"".join(smp(q, 5 + q) for q in range(3))       # reboot, B 4, BOOT INFO lost
        restart, lost = hosts(bytes(out))
        assert restart == [False] * (len(restart) - 3) + [True, False, False], B
        assert lost == want_lost + [0] * 3, B
    # (b2): an MCU-only reset's young boot (B 3, seq 0..3) then a power-on's (B 326, its seq 0
    # lost): d = 313 477 µs, s = 65 534
    out = bytearray(b"\x00") + _frame13(MsgType.INFO, info)
    out += b"".join(smp(q, 4 + q) for q in range(4))
    out += b"".join(smp(q, 327 + q) for q in range(1, 4))
    assert hosts(bytes(out))[0] == [False] * 4 + [True, False, False]
    # (review 12's L8) after an INFO whose tick_hz is 0 (S5.5: reported OK) (b2) is not asked
    # until an INFO with tick_hz >= 1: the same pair is then no boot, everywhere
    out = bytearray(b"\x00") + _frame13(MsgType.INFO, dict(info, tick_hz=0))
    out += b"".join(smp(q, 4 + q) for q in range(4))
    out += b"".join(smp(q, 327 + q) for q in range(1, 4))
    assert hosts(bytes(out))[0] == [False] * 7
