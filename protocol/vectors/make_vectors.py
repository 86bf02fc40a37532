#!/usr/bin/env python3
"""Write vectors.json from protocol/spec.md, using only the standard library.

This script is deliberately independent of mousepose's code: the CRC is the bitwise
definition of S3.1, COBS is a direct transcription of S2.1, and each message layout is a
`struct` format typed from the tables of S6/S8. The expected status of every bad vector is
stated by hand below (from S5.6), and `_check` re-derives it with a small reference reading of
the spec so a typo in this file cannot slip through.

    python3 protocol/vectors/make_vectors.py        # rewrites vectors.json next to it
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

VERSION_1_0 = 0x10
VERSION_1_1 = 0x11
VERSION_1_2 = 0x12
VERSION_1_3 = 0x13
VERSION_1_4 = 0x14  # this document (S4)
VERSION_NEWER = 0x15  # a minor version newer than this document

# S3.1 CRC-16/CCITT-FALSE, bit by bit.
def crc16(data: bytes) -> int:
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


assert crc16(b"123456789") == 0x29B1


# S2.1 COBS, shortest form.
def cobs_encode(body: bytes) -> bytes:
    out = bytearray([0])  # placeholder for the first code byte
    code_at, code, after_full_block = 0, 1, False
    for byte in body:
        after_full_block = False
        if byte == 0:
            out[code_at] = code
            code_at, code = len(out), 1
            out.append(0)
        else:
            out.append(byte)
            code += 1
            if code == 0xFF:
                out[code_at] = code
                code_at, code, after_full_block = len(out), 1, True
                out.append(0)
    if after_full_block:
        out.pop()  # shortest form: no final 0x01 after a full block that ends the body
    else:
        out[code_at] = code
    return bytes(out)


def cobs_decode(enc: bytes) -> bytes | None:
    out = bytearray()
    i = 0
    while i < len(enc):
        code = enc[i]
        if code == 0 or i + code > len(enc):
            return None
        out += enc[i + 1 : i + code]
        i += code
        if code != 0xFF and i < len(enc):
            out.append(0)
    return bytes(out)


assert cobs_encode(bytes.fromhex("11220033")) == bytes.fromhex("0311220233")
assert cobs_encode(b"\x01" * 254) == b"\xff" + b"\x01" * 254


def body(version: int, mtype: int, payload: bytes) -> bytes:
    head = bytes([version, mtype]) + payload
    return head + struct.pack("<H", crc16(head))


def wire(b: bytes) -> bytes:
    return cobs_encode(b) + b"\x00"


# ---- payload layouts, typed from the tables of S6 and S8 (all little-endian, S1.1) --------

def sample_payload(f: dict) -> bytes:
    out = struct.pack("<HIB", f["seq"], f["t_us"], f["n"])
    for s in f["sensors"]:
        out += struct.pack("<BiiB", s["status"], s["x_counts"], s["y_counts"], s["quality"])
    if "gyro" in f:  # S6.1.9 (1.4): u8 status, i32 x_sum, y_sum, z_sum after the sensors
        g = f["gyro"]
        out += struct.pack("<Biii", g["status"], g["x_sum"], g["y_sum"], g["z_sum"])
    return out


# S6.2, 1.4: the gyro fields (16 bytes, the gyro section) and the timing block (S6.2.3).
INFO_GYRO = (("gyro", "B"), ("gyro_chip", "B"), ("gyro_addr", "B"), ("gyro_who_am_i", "B"),
             ("gyro_range_dps", "H"), ("gyro_lsb_per_dps_x1000", "I"), ("gyro_read_hz", "H"),
             ("gyro_odr_hz", "H"), ("gyro_lpf_hz", "H"))
INFO_TIMING = (("info_kind", "B"), ("info_tag", "B"), ("latch_delay_ns", "H"),
               ("latch_jitter_ns", "H"), ("latch_step_ns", "H"), ("sclk_period_ns", "H"),
               ("hold_ns", "H"), ("burst_us", "H"), ("resync_low_us", "H"),
               ("resync_idle_us", "H"), ("resync_skip_ticks", "H"), ("resync_first_ms", "H"),
               ("resync_max_ms", "H"), ("fallback_resync_ms", "H"))
INFO_1_4 = INFO_GYRO + INFO_TIMING
GYRO_INFO = tuple(k for k, _ in INFO_GYRO)
NO_GYRO_INFO = dict.fromkeys(GYRO_INFO, 0)
assert struct.calcsize("<" + "".join(c for _, c in INFO_GYRO)) == 16
assert struct.calcsize("<" + "".join(c for _, c in INFO_TIMING)) == 26


def info_payload(f: dict) -> bytes:
    """INFO of 1.4 when the fields have its timing block, of 1.2/1.3 (with `board`) when they
    have one, of 1.0/1.1 otherwise."""
    out = struct.pack(
        "<BBBBHHHIBBI", f["fw_major"], f["fw_minor"], f["fw_patch"], f["n"], f["tick_hz"],
        f["frame_hz"], f["cpi"], f["baud"], f["wiring"], f["reset_cause"], f["build_id"])
    for s in f["sensors"]:
        out += struct.pack("<BB", s["product_id1"], s["product_id2"])
    if "board" in f:
        out += struct.pack("<B", f["board"])
    if "info_kind" in f:
        out += struct.pack("<" + "".join(c for _, c in INFO_1_4), *(f[k] for k, _ in INFO_1_4))
    return out


def health_payload(f: dict) -> bytes:
    out = struct.pack(
        "<IIIIIIIB", f["t_us"], f["ticks"], f["tick_overruns"], f["frames_sent"],
        f["frames_dropped"], f["tx_bytes_dropped"], f["bad_commands"], f["n"])
    for s in f["sensors"]:
        out += struct.pack("<HI", s["reinits"], s["read_errors"])
    return out


PAYLOADS = {
    "SAMPLE": (0x01, sample_payload),
    "INFO": (0x02, info_payload),
    "HEALTH": (0x03, health_payload),
    "ACK": (0x04, lambda f: struct.pack("<BBI", f["tag"], f["cmd"], f["value"])),
    "NAK": (0x05, lambda f: struct.pack("<BBB", f["tag"], f["cmd"], f["reason"])),
    "GET_INFO": (0x81, lambda f: struct.pack("<B", f["tag"])),
    "SET_FRAME_RATE": (0x82, lambda f: struct.pack("<BH", f["tag"], f["frame_hz"])),
    "SET_CPI": (0x83, lambda f: struct.pack("<BH", f["tag"], f["cpi"])),
    "RESET_COUNTERS": (0x84, lambda f: struct.pack("<B", f["tag"])),
    "PING": (0x85, lambda f: struct.pack("<BI", f["tag"], f["token"])),
    "GET_HEALTH": (0x86, lambda f: struct.pack("<B", f["tag"])),
    # S11.2: host-written, capture files only
    "MARK": (0x40, lambda f: struct.pack("<BHIq", f["kind"], f["seq"], f["t_us"], f["value_us"])),
}


def good(name: str, clause: list[str], mtype: str, fields: dict) -> dict:
    code, make = PAYLOADS[mtype]
    b = body(VERSION_1_4, code, make(fields))
    return {
        "name": name, "clause": clause, "wire": wire(b).hex(), "body": b.hex(),
        "events": [{"status": "OK", "type": mtype, "fields": fields}],
    }


def sensor(status, x, y, q):
    return {"status": status, "x_counts": x, "y_counts": y, "quality": q}


# seq 1 at t_us 6000: at 1 kHz with frame_hz 1000 the boot's seq 0 came at 5000 (S7.2, 1.4:
# the first SAMPLE is at least two tick periods after reset)
S1 = {"seq": 1, "t_us": 6000, "n": 1, "sensors": [sensor(0x03, 5, -3, 0)]}
S3 = {"seq": 0x1234, "t_us": 0x00ABCDEF, "n": 3, "sensors": [
    sensor(0x43, 1200, -340, 87),     # OK|MOTION|QFRESH
    sensor(0x01, -1, 0, 64),          # OK, no motion
    sensor(0x10, 77, 78, 0),          # FAULT: held counts
]}
S8 = {"seq": 65535, "t_us": 0xFFFFFFFF, "n": 8, "sensors": [
    sensor(0x0F, 2**31 - 1, -(2**31), 255),   # OK|MOTION|DXOVF|DYOVF, extreme counts
    sensor(0x21, -(2**31), 2**31 - 1, 1),     # OK|REINIT
    sensor(0x01, 0, 0, 0),
    sensor(0x43, 0x01020304, -0x01020304, 128),
    sensor(0x10, 0, 0, 0),
    sensor(0x03, 127, -127, 200),
    sensor(0x07, -128, 128, 33),
    sensor(0x0B, 100000, -100000, 99),
]}
# 1.1: SKIPPED (bit 7) next to OK on the healthy sensors, FAULT on the one being resynced.
S3_SKIPPED = {"seq": 7, "t_us": 12000, "n": 3, "sensors": [
    sensor(0x83, 10, -10, 64),        # OK|MOTION|SKIPPED
    sensor(0x90, 5, 5, 64),           # FAULT|SKIPPED: quality held at its last good value
    sensor(0x81, 0, 0, 64),           # OK|SKIPPED
]}
INFO3 = {"fw_major": 1, "fw_minor": 2, "fw_patch": 3, "n": 3, "tick_hz": 1000, "frame_hz": 500,
         "cpi": 1000, "baud": 1000000, "wiring": 0, "reset_cause": 0x01, "build_id": 0xDEADBEEF,
         "sensors": [{"product_id1": 0x30, "product_id2": 0x70},
                     {"product_id1": 0x31, "product_id2": 0x00},
                     {"product_id1": 0xFF, "product_id2": 0x00}], "board": 2}
# (sensor 2 is FAULT in S3: its line reads all ones, unplugged; 1.4 has no "0 before the first
# read", S6.2 product_id1)
GYRO_NONE = NO_GYRO_INFO  # no gyro configured (the gyro section)
# S6.2.3: the reference build's timing, shared clock, SLOW SCLK, short resync (S6.2's table)
TIMING_REF = {"latch_delay_ns": 37300, "latch_jitter_ns": 1200, "latch_step_ns": 0,
              "sclk_period_ns": 2000, "hold_ns": 4000, "burst_us": 140, "resync_low_us": 2,
              "resync_idle_us": 1700, "resync_skip_ticks": 1, "resync_first_ms": 16,
              "resync_max_ms": 1024, "fallback_resync_ms": 2048}
INFO3 = dict(INFO3, **GYRO_NONE, info_kind=0, info_tag=0, **TIMING_REF)  # a BOOT INFO
# 1.3: wiring 2 (no tick skipped by a resync); 1.4: FAST SCLK, long resync, fallback off,
# the ANSWER to GET_INFO tag 9
INFO8_PER_SENSOR = dict(INFO3, n=8, frame_hz=500, wiring=2, reset_cause=0x02, board=1,
                        sensors=[{"product_id1": 0x30, "product_id2": 0x70}] * 8,
                        info_kind=1, info_tag=9, latch_delay_ns=26900, sclk_period_ns=1120,
                        hold_ns=3250, burst_us=50, resync_low_us=10000, resync_idle_us=40000,
                        resync_skip_ticks=0, resync_first_ms=1024, resync_max_ms=8192,
                        fallback_resync_ms=0)
INFO3_13 = {k: v for k, v in INFO3.items() if k not in dict(INFO_1_4)}  # a 1.2/1.3 INFO
# At t_us 5 s of a power-on boot at 1 kHz, frame_hz 500: tick 5000, 2 of them overran, so 4998
# ticks run (S6.3 ticks, S6.1.2.exact); the stream began after boot tick 326 (S7.2), so its
# 4672 run ticks made 2336 SAMPLEs, 2 dropped (2 x 43 wire bytes). Sensor 2's counters are at
# their wire maxima (S6.3.layout's range), not reachable in 5 s.
HEALTH3 = {"t_us": 5_000_000, "ticks": 4998, "tick_overruns": 2, "frames_sent": 2334,
           "frames_dropped": 2, "tx_bytes_dropped": 86, "bad_commands": 1, "n": 3,
           "sensors": [{"reinits": 0, "read_errors": 0}, {"reinits": 1, "read_errors": 3},
                       {"reinits": 65535, "read_errors": 4294967295}]}


def bad(name, clause, wire_bytes: bytes, statuses: list, note: str) -> dict:
    return {"name": name, "clause": clause, "note": note, "wire": wire_bytes.hex(),
            "events": [s if isinstance(s, dict) else {"status": s} for s in statuses]}


def vectors() -> list[dict]:
    v = [
        good("sample_n1_basic", ["S6.1.layout", "S1.1", "S1.3", "S3.1", "S3.2", "S4.1", "S9.1"],
             "SAMPLE", S1),
        good("sample_n3_flags", ["S6.1.layout", "S6.1.status"], "SAMPLE", S3),
        good("sample_n8_extremes", ["S6.1.layout", "S1.2", "S6.1.status"], "SAMPLE", S8),
        good("sample_n3_skipped", ["S6.1.status"], "SAMPLE", S3_SKIPPED),
        # 1.4: a recovery seen both ways (S6.1.4 per tick): sensor 0 OK|REINIT (its first OK
        # tick opened the interval), sensor 1 FAULT|REINIT (a not-OK tick in the interval too)
        good("sample_reinit_both_ways", ["S6.1.4", "S6.1.status"], "SAMPLE",
             {"seq": 40, "t_us": 45000, "n": 2,
              "sensors": [sensor(0x21, 300, 12, 0), sensor(0x30, -7, 9, 0)]}),
        # S6.1.7: OK and FAULT both set is a device's fault; a receiver reports it as sent
        good("sample_ok_and_fault_as_sent", ["S6.1.7", "S5.5"], "SAMPLE",
             {"seq": 2, "t_us": 7000, "n": 1, "sensors": [sensor(0x11, 0, 0, 0)]}),
        good("info_n3", ["S6.2.layout", "S6.2.1", "S6.2.2", "S6.2.3"], "INFO", INFO3),
        good("info_n8_clock_per_sensor", ["S6.2.layout", "S6.2.1", "S6.2.3"], "INFO",
             INFO8_PER_SENSOR),
        good("health_n3", ["S6.3.layout"], "HEALTH", HEALTH3),
        good("ack_ping", ["S6.4.layout"], "ACK", {"tag": 7, "cmd": 0x85, "value": 0xCAFEF00D}),
        good("nak_bad_crc", ["S6.5.layout", "S8.3", "S3.5"], "NAK",
             {"tag": 0, "cmd": 0, "reason": 1}),
        # 1.4: NAK UNKNOWN_TYPE names the type byte as received (here the MARK type 0x40)
        dict(good("nak_unknown_type_cmd", ["S6.5.layout", "S5.4", "S5.5"], "NAK",
                  {"tag": 0, "cmd": 0x40, "reason": 5}),
             note="the NAK of a frame of type 0x40 whose body byte 2 is 0 (S6.5: tag = byte 2 "
                  "for every type; a MARK sent to a device would give its kind, 1..3)"),
        good("cmd_get_info", ["S8.layout"], "GET_INFO", {"tag": 1}),
        good("cmd_set_frame_rate", ["S8.layout"], "SET_FRAME_RATE", {"tag": 2, "frame_hz": 250}),
        good("cmd_set_cpi", ["S8.layout"], "SET_CPI", {"tag": 3, "cpi": 1600}),
        good("cmd_reset_counters", ["S8.layout"], "RESET_COUNTERS", {"tag": 4}),
        good("cmd_ping", ["S8.layout"], "PING", {"tag": 5, "token": 0x00000000}),
        good("cmd_get_health", ["S8.layout"], "GET_HEALTH", {"tag": 255}),
        good("mark_session", ["S11.2", "S1.2", "S1.4"], "MARK",
             {"kind": 1, "seq": 0, "t_us": 0, "value_us": 1_765_000_000_000_000}),
        good("mark_reboot", ["S11.2"], "MARK",
             {"kind": 3, "seq": 0, "t_us": 331_000, "value_us": 3_452_117}),
    ]
    s1_body = bytes.fromhex(v[0]["body"])
    s1_wire = wire(s1_body)
    s3_body = bytes.fromhex(v[1]["body"])
    ok1 = v[0]["events"][0]
    ok3 = v[1]["events"][0]
    # S10 (1.4): a SAMPLE event also says what S6.1.1, S6.2.4 and S6.1.5 make of it. The same
    # frame again (k = 0, the clock not back, no INFO between) is a duplicate; a SAMPLE of n = 3
    # after the stream's first SAMPLE of n = 1 is of another n
    dup1 = dict(ok1, duplicate=True)
    other3 = dict(ok3, other_n=True)

    # CRC_MISMATCH: flip bit 1 of the last CRC byte (kept non-zero, so the COBS structure holds).
    b = bytearray(s1_body); b[-1] ^= 0x02; assert b[-1] != 0
    v.append(bad("bad_crc", ["S3.3"], wire(bytes(b)), ["CRC_MISMATCH"],
                 "sample_n1_basic with bit 1 of the CRC's high byte flipped"))
    # One flipped bit in a payload byte of a frame between two good ones.
    b = bytearray(s3_body); b[10] ^= 0x40; assert b[10] != 0
    v.append(bad("bit_flip_middle_frame", ["S2.6", "S3.3"],
                 s1_wire + wire(bytes(b)) + s1_wire, [ok1, "CRC_MISMATCH", dup1],
                 "a flipped bit costs only the frame it hits"))
    # A byte dropped in transit: byte 12 of the encoded sample_n3 frame (a data byte).
    w = wire(s3_body)
    v.append(bad("dropped_byte", ["S2.6", "S3.3"], s1_wire + w[:12] + w[13:] + s1_wire,
                 [ok1, "CRC_MISMATCH", dup1], "encoded byte 12 of sample_n3_flags lost"))
    v.append(bad("dropped_code_byte", ["S2.6", "S2.7"], s1_wire + w[1:] + s1_wire,
                 [ok1, "FRAMING", dup1], "the first COBS code byte of sample_n3_flags lost"))
    # TRUNCATED: the sample_n3 payload cut after sensor 1, with a valid CRC over what is left.
    head = s3_body[:2 + 7 + 20]
    v.append(bad("truncated_sample", ["S5.3", "S5.6"], wire(head + struct.pack("<H", crc16(head))),
                 ["TRUNCATED"], "n = 3 but only two sensor blocks; CRC valid"))
    v.append(bad("body_too_short", ["S3.4"], bytes.fromhex("03100100"), ["TRUNCATED"],
                 "a 2-byte body: no room for a CRC"))
    # BAD_LENGTH: one extra byte at this minor version, and at an older one.
    head = s1_body[:-2] + b"\x99"
    v.append(bad("bad_length_same_minor", ["S5.3"], wire(head + struct.pack("<H", crc16(head))),
                 ["BAD_LENGTH"], "sample_n1 plus one trailing byte, version 1.4"))
    head = body(VERSION_1_0, 0x01, sample_payload(S1) + b"\x99")[:-2]
    v.append(bad("bad_length_older_minor", ["S5.3"], wire(head + struct.pack("<H", crc16(head))),
                 ["BAD_LENGTH"], "sample_n1 plus one trailing byte, version 1.0"))
    # An older minor version with its own length decodes as usual (not newer).
    b = body(VERSION_1_0, 0x01, sample_payload(S1))
    v.append({"name": "older_minor_sample", "clause": ["S5.3"], "wire": wire(b).hex(),
              "events": [{"status": "OK", "type": "SAMPLE", "fields": S1}]})
    # 1.2: an INFO of 1.1 has no `board`: its own length, reported as board 0; one of 1.2
    # without the board byte is TRUNCATED.
    zero14 = {k: 0 for k, _ in INFO_1_4}  # what a 1.4 receiver reports for an older INFO
    info11 = {k: val for k, val in INFO3_13.items() if k != "board"}
    b = body(VERSION_1_1, 0x02, info_payload(info11))
    v.append({"name": "older_minor_info_without_board", "clause": ["S5.3", "S6.2.layout"],
              "wire": wire(b).hex(),
              "events": [{"status": "OK", "type": "INFO",
                          "fields": dict(info11, board=0, **zero14)}]})
    b = body(VERSION_1_2, 0x02, info_payload(info11))
    v.append(bad("info_without_board_at_1_2", ["S5.3", "S6.2.layout"], wire(b), ["TRUNCATED"],
                 "a 1.2 INFO one byte short: no board"))
    # 1.3 changes no length: an INFO of 1.2 decodes as before (its wiring is 0 or 1).
    b = body(VERSION_1_2, 0x02, info_payload(INFO3_13))
    v.append({"name": "older_minor_info_1_2", "clause": ["S5.3", "S6.2.layout"],
              "wire": wire(b).hex(),
              "events": [{"status": "OK", "type": "INFO", "fields": dict(INFO3_13, **zero14)}]})
    # 1.4: an INFO of 1.3 (21 + 2n) has no gyro or timing fields: reported as 0; a 1.4 INFO of
    # 1.3's length is TRUNCATED.
    b = body(VERSION_1_3, 0x02, info_payload(INFO3_13))
    v.append({"name": "older_minor_info_1_3", "clause": ["S5.3", "S6.2.layout", "S6.2.1"],
              "wire": wire(b).hex(),
              "events": [{"status": "OK", "type": "INFO", "fields": dict(INFO3_13, **zero14)}]})
    b = body(VERSION_1_4, 0x02, info_payload(INFO3_13))
    v.append(bad("info_1_3_length_at_1_4", ["S5.3", "S6.2.layout"], wire(b), ["TRUNCATED"],
                 "a 1.4 INFO without its 42 gyro and timing bytes"))
    # Newer minor version: extra bytes are legal at 1.5 and ignored.
    b = body(VERSION_NEWER, 0x01, sample_payload(S1) + b"\x99\x98")
    v.append({"name": "newer_minor_extra_field", "clause": ["S5.2"], "wire": wire(b).hex(),
              "newer_minor": True,
              "events": [{"status": "OK", "type": "SAMPLE", "newer_minor": True, "fields": S1}]})
    # S11.2 (1.4): a MARK of a newer minor follows S5.3 too: 15 bytes and more, the rest ignored;
    # 16 bytes at 1.4 are BAD_LENGTH.
    mark = {"kind": 3, "seq": 0, "t_us": 331_000, "value_us": 3_452_117}
    b = body(VERSION_NEWER, 0x40, PAYLOADS["MARK"][1](mark) + b"\x97")
    v.append({"name": "newer_minor_mark_long", "clause": ["S11.2", "S5.2"], "wire": wire(b).hex(),
              "newer_minor": True,
              "events": [{"status": "OK", "type": "MARK", "newer_minor": True, "fields": mark}]})
    b = body(VERSION_1_4, 0x40, PAYLOADS["MARK"][1](mark) + b"\x97")
    v.append(bad("mark_long_at_1_4", ["S11.2", "S5.3"], wire(b), ["BAD_LENGTH"],
                 "a 1.4 MARK with 16 payload bytes"))
    b = body(VERSION_NEWER, 0x01, sample_payload(S1)[:-1])
    v.append(bad("newer_minor_short", ["S5.3"], wire(b), [{"status": "TRUNCATED"}],
                 "version 1.5 with a payload one byte shorter than this version's length"))
    v.append(bad("bad_version_major2", ["S5.1"], wire(body(0x20, 0x01, sample_payload(S1))),
                 ["BAD_VERSION"], "major version 2"))
    v.append(bad("unknown_type", ["S5.4", "S1.4"], wire(body(0x10, 0x7E, b"\x01\x02\x03")) + s1_wire,
                 ["UNKNOWN_TYPE", ok1], "type 0x7E; the stream goes on"))
    # S2.2: the largest body, 254 bytes (no zero in it: one full COBS block, S2.1's shortest
    # form), decodes (here as an unknown type); one byte more is an OVERSIZE run.
    big = body(VERSION_1_4, 0x7D, bytes(range(1, 251)))
    assert len(big) == 254 and 0 not in big
    v.append(bad("largest_body", ["S2.2", "S2.1"], wire(big), ["UNKNOWN_TYPE"],
                 "a 254-byte body: 255 encoded bytes and the delimiter"))
    big = body(VERSION_1_4, 0x7D, bytes(range(1, 252)))
    assert len(big) == 255 and 0 not in big
    v.append(bad("body_one_too_long", ["S2.2", "S2.5"], wire(big) + s1_wire, ["OVERSIZE", ok1],
                 "a 255-byte body is 256 encoded bytes: more than 255 before a delimiter"))
    zero = dict(S1, n=0, sensors=[])
    v.append(bad("bad_field_n0", ["S5.5"], wire(body(0x10, 0x01, sample_payload(zero))),
                 ["BAD_FIELD"], "SAMPLE with n = 0"))
    nine = dict(S1, n=9, sensors=[sensor(1, 0, 0, 0)] * 9)
    v.append(bad("bad_field_n9", ["S5.5"], wire(body(0x10, 0x01, sample_payload(nine))),
                 ["BAD_FIELD"], "SAMPLE with n = 9"))
    v.append(bad("framing_code_past_end", ["S2.7"], bytes.fromhex("0511223300") + s1_wire,
                 ["FRAMING", ok1], "code 0x05 announces 4 data bytes, 3 follow"))
    v.append(bad("oversize", ["S2.5"], b"\x55" * 300 + b"\x00" + s1_wire, ["OVERSIZE", ok1],
                 "300 non-zero bytes without a delimiter, then a good frame"))
    v.append(bad("garbage_between_frames", ["S2.3", "S2.6"],
                 s1_wire + bytes.fromhex("deadbeef00") + s1_wire,
                 [ok1, "FRAMING", dup1], "noise that happens to contain a 0x00"))
    v.append(bad("leading_garbage_and_empty_frames", ["S2.3", "S2.4"],
                 bytes.fromhex("414243") + b"\x00\x00\x00" + s1_wire + b"\x00",
                 ["FRAMING", ok1], "power-up noise, a run of delimiters, a frame"))
    v.append(bad("incomplete_tail", ["S5.6"], s1_wire + s1_wire[:-5], [ok1, "INCOMPLETE"],
                 "the stream ends inside a frame"))
    # 1.4, S5.6: bytes left without a delimiter are INCOMPLETE, with no S2.8 search inside
    # them even when a good frame ends them (the search runs at a delimiter only)
    v.append(bad("incomplete_holds_a_frame", ["S5.6", "S2.8"],
                 s1_wire + bytes.fromhex("7f3c") + s1_wire[:-1], [ok1, "INCOMPLETE"],
                 "noise, then a whole frame, and the stream ends before its delimiter: "
                 "INCOMPLETE once, no frame recovered"))
    v.append(bad("noise_glued_to_frame", ["S2.8"], s1_wire + bytes.fromhex("7f3c") + s1_wire,
                 [ok1, "FRAMING", dup1], "two noise bytes with no 0x00 before a frame cost no frame"))
    v.append(bad("oversize_glued_to_frame", ["S2.5", "S2.8"], b"\x55" * 300 + s1_wire,
                 ["OVERSIZE", ok1], "a long run of noise, then a frame, no delimiter between"))
    v.append(bad("oversize_at_end_of_stream", ["S2.5", "S5.6"], s1_wire + b"\x55" * 300,
                 [ok1, "OVERSIZE"], "the stream ends inside an OVERSIZE run: OVERSIZE, once, "
                 "no INCOMPLETE"))
    v.append(bad("lost_delimiter", ["S2.8"], s1_wire[:-1] + wire(s3_body), [ok1, other3],
                 "the 0x00 between two frames lost: both still decode"))
    # 1.4, S2.8: two delimiters lost in a row: the two glued frames before the last are one
    # frame of their own (one error), the last is recovered.
    v.append(bad("two_delimiters_lost", ["S2.8", "S2.6"],
                 s1_wire + s1_wire[:-1] + s1_wire[:-1] + s1_wire, [ok1, "CRC_MISMATCH", dup1],
                 "sample_n1_basic four times, the 2nd and 3rd delimiters lost: one error for "
                 "the two glued frames, the fourth frame recovered"))
    # 1.4, S2.5: a run of 256..510 bytes: the 240 noise bytes before the recovered frame are
    # classified as a frame (code 0x55 points past their end: FRAMING), not OVERSIZE.
    assert 240 + len(s1_wire) - 1 > 255
    v.append(bad("oversize_run_short_prefix", ["S2.5", "S2.8"], b"\x55" * 240 + s1_wire,
                 ["FRAMING", ok1], "240 noise bytes glued to a frame: a 262-byte run whose "
                 "prefix of 240 bytes is a frame of its own"))
    # 1.4, S2.8 (review 11's L8): in an OVERSIZE run the search starts with the whole 255-byte
    # window (a proper suffix of the run). The only frame that fills it is a 254-byte body
    # (255 encoded bytes): a newer minor's SAMPLE of n = 8 with its gyro block (100 payload
    # bytes) and 150 bytes of that minor's fields (2 + 250 + 2 = 254). Glued behind 10 noise
    # bytes: a 265-byte run, P = 10 bytes before it (code 0x55 past their end: FRAMING).
    big = dict(S8, gyro=gyro(0x01, 1, 2, 3))
    b = body(VERSION_NEWER, 0x01, sample_payload(big) + b"\x99" * 150)
    assert len(b) == 254 and len(wire(b)) == 256
    v.append({"name": "oversize_run_whole_window", "clause": ["S2.8", "S2.5"],
              "note": "10 noise bytes glued to a 255-byte frame (a newer minor's SAMPLE of a "
                      "254-byte body): the 255-byte window itself is the recovered frame",
              "wire": (b"\x55" * 10 + wire(b)).hex(), "newer_minor": True,
              "events": [{"status": "FRAMING"},
                         {"status": "OK", "type": "SAMPLE", "newer_minor": True, "fields": big}]})
    # S6.1.5, S6.2.1, S7.2 (1.4): a power-on boot: BOOT INFO (n = 3, tick_hz 1000, frame_hz
    # 500; sensor 2 an empty socket: its probe read 0xFF), then seq 0. S7.2: H = 320 idle ticks,
    # probe at 321, PRODUCT_ID2 at 322, init writes 323..326, boot tick B = 326, seq 0 at tick
    # B + 2: t_us 328000. Its interval is ticks 327, 328: sensors 0 and 1 read twice (at most
    # 127 counts a read, S6.1.6), IMAGE_QUALITY read at 328 (QFRESH); sensor 2 FAULT, counts 0.
    boot_info = dict(INFO3, sensors=[INFO3["sensors"][0], INFO3["sensors"][1],
                                     {"product_id1": 0xFF, "product_id2": 0x00}])
    first = {"seq": 0, "t_us": 328_000, "n": 3, "sensors": [
        sensor(0x43, 3, -2, 87),          # OK|MOTION|QFRESH
        sensor(0x41, 0, 0, 64),           # OK|QFRESH, no motion
        sensor(0x10, 0, 0, 0),            # FAULT since boot: counts and quality 0
    ]}
    b0 = body(VERSION_1_4, 0x02, info_payload(boot_info))
    b1 = body(VERSION_1_4, 0x01, sample_payload(first))
    v.append({"name": "boot_info_then_first_sample", "clause": ["S6.1.5", "S6.2.1", "S2.4"],
              "note": "S2.4's delimiter, the BOOT INFO, the boot's first SAMPLE with the "
                      "INFO's n, at S7.2's t_us of a power-on at 1 kHz, frame_hz 500",
              "wire": (b"\x00" + wire(b0) + wire(b1)).hex(),
              "events": [{"status": "OK", "type": "INFO", "fields": boot_info},
                         {"status": "OK", "type": "SAMPLE", "fields": first}]})
    v.append(bad("two_frames_back_to_back", ["S2.1"], s1_wire + wire(s3_body), [ok1, other3],
                 "no extra delimiters needed between frames"))
    return v + other_n_vectors() + stream_rule_vectors() + gyro_vectors()


# ---- S6.1.5 (1.4, review 11's M2): a SAMPLE of another n is as if it were not there ---------

def _n2(seq: int, t_us: int) -> dict:
    """A SAMPLE of the stream's n = 2 at 1 kHz, frame_hz 1000 (seq k at t_us 5000 + 1000 k, as S1)."""
    return {"seq": seq, "t_us": t_us, "n": 2,
            "sensors": [sensor(0x03, 10 * seq, -seq, 0), sensor(0x01, 0, 0, 0)]}


def _stream(name: str, clause: list[str], note: str, frames: list[tuple[dict, dict]]) -> dict:
    """A vector of several SAMPLEs at 1.4: (fields, what S6.1.1 / S6.2.4 / S6.1.5 make of it)."""
    data = b"".join(wire(body(VERSION_1_4, 0x01, sample_payload(f))) for f, _ in frames)
    return {"name": name, "clause": clause, "note": note, "wire": data.hex(),
            "events": [dict({"status": "OK", "type": "SAMPLE", "fields": f}, **told)
                       for f, told in frames]}


def other_n_vectors() -> list[dict]:
    # The stream's n is its first decoded SAMPLE's, 2 (no host n given). By S6.1.1 seq 11
    # after 10 is counted (k = 1, 0 lost); the n = 1 SAMPLE is other_n and takes no part in
    # S6.1.1 or S6.2.4, so seq 12 is judged against seq 11: k = 1, 0 lost, no boot (d = 1000
    # from a = seq 11). Were the n = 1 SAMPLE of the stream it would have lost_before 999 (k =
    # 1000), and seq 12 (d = 17 000 - 1 016 000 mod 2^32 >= 2^31) would begin a boot by
    # S6.2.4 (b1), asked before S6.1.1's out of order (review 12's L1).
    odd = {"seq": 1011, "t_us": 1_016_000, "n": 1, "sensors": [sensor(0x01, 0, 0, 0)]}
    v = [_stream("sample_of_another_n_skipped", ["S6.1.5", "S6.1.1"],
                 "SAMPLEs of n = 2 seq 10, 11; one of n = 1 seq 1011; n = 2 seq 12: the "
                 "third is other_n, the fourth loses nothing",
                 [(_n2(10, 15_000), {}), (_n2(11, 16_000), {}), (odd, {"other_n": True}),
                  (_n2(12, 17_000), {})])]
    # The n = 1 SAMPLE's clock is behind seq 11's (d = 5000 - 16000 mod 2^32 >= 2^31): read
    # as the stream's it would begin a boot by S6.2.4 (b1), and seq 12 (the same seq, d =
    # 12000 from it) would then be a duplicate of it. It is of another n: no boot, and seq
    # 12 is judged against seq 11 (a = c = seq 11: k = 1, s = 1, d = 1000): 0 lost, no boot.
    back = {"seq": 12, "t_us": 5_000, "n": 1, "sensors": [sensor(0x01, 0, 0, 0)]}
    v.append(_stream("sample_of_another_n_no_boot", ["S6.1.5", "S6.2.4", "S6.1.1"],
                     "SAMPLEs of n = 2 seq 10, 11; one of n = 1 seq 12 whose t_us went back "
                     "(S6.2.4 (b1) were it of the stream); n = 2 seq 12: no restart, 0 lost",
                     [(_n2(10, 15_000), {}), (_n2(11, 16_000), {}), (back, {"other_n": True}),
                      (_n2(12, 17_000), {})]))
    return v


# ---- S6.1.1 and S6.2.4 (1.4, review 12's M1): the stream rules' worked examples ----------
# Every SAMPLE below is of n = 1 at tick_hz 1000 and lies where a legal device puts it: the
# j-th SAMPLE of a boot with boot tick B at frame_hz 1000 is at tick B + 1 + j, t_us (B + 1 +
# j) * 1000 mod 2^32 and seq j mod 2^16 (S7.2, S6.1.2.exact). What each vector's events say
# is reasoned from the text of S6.1.1 and S6.2.4 in the comments, not taken from a decoder.

INFO1 = dict(INFO3, fw_minor=4, n=1, frame_hz=1000, sensors=[INFO3["sensors"][0]])  # BOOT
INFO1_ANSWER = dict(INFO1, info_kind=1, info_tag=9)        # the answer to GET_INFO tag 9
INFO1_13 = {k: val for k, val in dict(INFO1, fw_minor=3).items() if k not in dict(INFO_1_4)}
ZERO14 = {k: 0 for k, _ in INFO_1_4}   # what a 1.4 receiver reports for a 1.3 INFO's lack


def _at(B: int, j: int) -> dict:
    """The j-th SAMPLE of a boot at frame_hz 1000 from boot tick B."""
    return {"seq": j % 2**16, "t_us": (B + 1 + j) * 1000 % 2**32, "n": 1,
            "sensors": [sensor(0x01, 0, 0, 0)]}


def _ack(cmd: int, value: int) -> dict:
    return {"tag": 9, "cmd": cmd, "value": value}


def _damaged(b: bytes) -> bytes:
    """The frame with bit 0 of its first payload byte flipped: CRC_MISMATCH, COBS intact."""
    b = bytearray(b)
    b[2] ^= 0x01
    assert b[2] != 0
    return wire(bytes(b))


def _frames(name: str, clause: list[str], note: str, frames: list[tuple]) -> dict:
    """A stream vector: frames (type, fields, what S6.1.1 / S6.2.4 make of a SAMPLE[, version])
    or ("DAMAGED", type, fields[, version]): that frame with a flipped bit, CRC_MISMATCH."""
    data, events = bytearray(), []
    for f in frames:
        if f[0] == "DAMAGED":
            version = f[3] if len(f) > 3 else VERSION_1_4
            data += _damaged(body(version, PAYLOADS[f[1]][0], PAYLOADS[f[1]][1](f[2])))
            events.append({"status": "CRC_MISMATCH"})
            continue
        mtype, fields, told = f[0], f[1], f[2]
        version = f[3] if len(f) > 3 else VERSION_1_4
        code, make = PAYLOADS[mtype]
        data += wire(body(version, code, make(fields)))
        shown = dict(fields, **ZERO14) if mtype == "INFO" and version < VERSION_1_4 else fields
        events.append(dict({"status": "OK", "type": mtype, "fields": shown}, **told))
    return {"name": name, "clause": clause, "note": note, "wire": data.hex(), "events": events}


def stream_rule_vectors() -> list[dict]:
    S, A, I, ok = "SAMPLE", "ACK", "INFO", {}
    v = []
    # S6.1.1, an outage the clock measures: seq 0, 1, 2 of a boot (B = 4) give it P = 1000
    # (two pairs in a row, s = 1, d = 1000); 40 000 SAMPLEs lost, then j = 40 003: k = 40 001
    # >= 2^15 (out of order by seq alone), but d_c = 40 001 000 µs, m = 40 001 >= 2^15, q =
    # 40 001 + 2^16 * floor((40 001 - 40 001 + 2^15) / 2^16) = 40 001: lost_before 40 000,
    # counted; the next one k = 1. No boot: no INFO, the clock up by less than 2^31.
    v.append(_frames("outage_40000_counted_by_the_clock", ["S6.1.1"],
                     "seq 0, 1, 2, then 40 000 SAMPLEs lost at 1000 frames/s: seq 40003 has "
                     "lost_before 40 000 (k = m = 40 001)",
                     [(S, _at(4, 0), ok), (S, _at(4, 1), ok), (S, _at(4, 2), ok),
                      (S, _at(4, 40_003), {"lost_before": 40_000}), (S, _at(4, 40_004), ok)]))
    # 100 000 lost: j = 100 003 has seq 34 467, k = 34 465 (below 2^15: 34 464 lost by seq
    # alone), m = 100 001 >= 2^15, q = 34 465 + 2^16 * floor((100 001 - 34 465 + 2^15) /
    # 2^16) = 34 465 + 65 536 = 100 001: lost_before 100 000.
    v.append(_frames("outage_100000_counted_by_the_clock", ["S6.1.1"],
                     "seq 0, 1, 2, then 100 000 SAMPLEs lost: seq 34467 (k = 34 465, m = 100 "
                     "001) has lost_before 100 000",
                     [(S, _at(4, 0), ok), (S, _at(4, 1), ok), (S, _at(4, 2), ok),
                      (S, _at(4, 100_003), {"lost_before": 100_000}), (S, _at(4, 100_004), ok)]))
    # The same outage behind only two SAMPLEs (one pair: no P): j = 40 002 is judged by k =
    # 40 001 >= 2^15 alone, out of order (c stays seq 1); 40 003 (k = 40 002) too, its pair
    # s = 1 but the pair before s = 40 001; 40 004 (k = 40 003) too, its pair and the one
    # before both s = 1, d = 1000: P = 1000 after it. 40 005 has P: m = 40 004 periods from c,
    # q = 40 004: lost_before 40 003 (40 000 lost and 3 not counted).
    oo = {"out_of_order": True}
    v.append(_frames("outage_40000_behind_two_samples", ["S6.1.1"],
                     "seq 0, 1, then 40 000 lost: 40002-40004 out of order (no P yet), "
                     "40005 lost_before 40 003",
                     [(S, _at(4, 0), ok), (S, _at(4, 1), ok), (S, _at(4, 40_002), oo),
                      (S, _at(4, 40_003), oo), (S, _at(4, 40_004), oo),
                      (S, _at(4, 40_005), {"lost_before": 40_003})]))
    # S6.1.1: seq 12 then a SAMPLE of seq 5 whose clock went on (a broken device: seq went
    # back, t_us forward): k = 65 529 >= 2^15, the clock no outage (m = 1), so out of order;
    # no INFO, so (b2) is not asked; (b1) d = 1000 < 2^31; (b3) the clock went up. Seq 13 is
    # judged against c = seq 12: k = 1, 0 lost.
    v.append(_frames("sample_out_of_order", ["S6.1.1", "S6.2.4"],
                     "seq 10, 11, 12, then seq 5 with t_us going on (no INFO decoded), then "
                     "13: 5 is out of order, 13 loses nothing",
                     [(S, _at(4, 10), ok), (S, _at(4, 11), ok), (S, _at(4, 12), ok),
                      (S, dict(_at(4, 13), seq=5), oo), (S, dict(_at(4, 14), seq=13), ok)]))
    # S6.2.4 (a) at minor 4 whatever b's seq: seq 10, 11 (B = 4), a BOOT INFO, then the new
    # boot's seq 20 (20 SAMPLEs lost, B = 4 again: t_us 25 000, the clock forward): restart,
    # and no SAMPLE counted lost at a boot (lost_before 0, not the 8 of k = 9); seq 21 k = 1.
    v.append(_frames("boot_info_restart_at_seq_20", ["S6.2.4", "S6.2.1"],
                     "seq 10, 11, a BOOT INFO, the new boot's seq 20 (its clock ahead): a "
                     "restart with nothing lost",
                     [(S, _at(4, 10), ok), (S, _at(4, 11), ok), (I, INFO1, ok),
                      (S, _at(4, 20), {"restart": True}), (S, _at(4, 21), ok)]))
    # S6.2.4 (a) "whatever that INFO's n" (review 112's L3): the same with a BOOT INFO of n
    # = 2 (the stream's n is its first SAMPLE's, 1): S6.1.5 sets aside SAMPLEs of another n
    # only, so the INFO still begins a boot at the next SAMPLE of the stream's n.
    info_n2 = dict(INFO1, n=2, sensors=INFO3["sensors"][:2])
    v.append(_frames("boot_info_of_another_n_restarts", ["S6.2.4", "S6.1.5"],
                     "seq 10, 11 of n = 1, a BOOT INFO saying n = 2, the new boot's seq 20 of "
                     "n = 1: a restart (a boot INFO whatever its n) with nothing lost",
                     [(S, _at(4, 10), ok), (S, _at(4, 11), ok), (I, info_n2, ok),
                      (S, _at(4, 20), {"restart": True}), (S, _at(4, 21), ok)]))
    # (b1): seq 100, 101 (B = 4, t_us 105 000, 106 000), a reboot whose BOOT INFO was lost
    # and whose seq 0 was lost too: seq 1 at 6000: d = 6000 - 106 000 mod 2^32 >= 2^31.
    v.append(_frames("reboot_clock_back", ["S6.2.4"],
                     "seq 100, 101, then a new boot's seq 1, 2 (BOOT INFO and seq 0 lost): "
                     "the clock went back, (b1)",
                     [(S, _at(4, 100), ok), (S, _at(4, 101), ok),
                      (S, _at(4, 1), {"restart": True}), (S, _at(4, 2), ok)]))
    # (b2): a BOOT INFO (tick_hz 1000), an MCU-only reset's young boot (B = 3) seq 0 .. 3 at
    # 4000 .. 7000, then a power-on (B = 326) whose BOOT INFO and seq 0 were lost: seq 1 at
    # 328 000: d = 321 000, s = 65 534, (d + s) * 1000 < s * 10^6: (b2); the first SAMPLE
    # after the first BOOT INFO is the stream's first, no boot.
    v.append(_frames("reboot_more_samples_than_ticks", ["S6.2.4"],
                     "BOOT INFO, a young boot's seq 0-3, then another boot's seq 1, 2 with its "
                     "clock ahead (BOOT INFO lost): seq went back with 65 534 SAMPLEs in 321 "
                     "ticks, (b2)",
                     [(I, INFO1, ok)] + [(S, _at(3, j), ok) for j in range(4)]
                     + [(S, _at(326, 1), {"restart": True}), (S, _at(326, 2), ok)]))
    # (b3): the old boot (B = 326) in the upper half of its clock: j = 2 999 673 .. 2 999 675
    # (seq 50 553 .. 50 555, t_us 3 000 000 000 .. 3 000 002 000, P = 1000), then a new boot
    # (B = 4, BOOT INFO lost) seq 0 at 5000: d = 2^32 - 3 000 002 000 + 5000 = 1 294 970 296 <
    # 2^31 (no (b1)), the raw clock down, m = 1 294 970, s = 14 981, e = (m - s) mod 2^16 =
    # 34 805: neither <= 16 nor >= 65535: a boot. No INFO, so (b2) is not asked.
    j0 = 2_999_673
    v.append(_frames("reboot_from_the_upper_half_of_the_clock", ["S6.2.4"],
                     "three SAMPLEs at t_us 3.0e9 (P = 1000), a new boot's seq 0, 1 at 5000, "
                     "6000 (BOOT INFO lost): the wrap does not fit seq, (b3)",
                     [(S, _at(326, j0 + i), ok) for i in range(3)]
                     + [(S, _at(4, 0), {"restart": True}), (S, _at(4, 1), ok)]))
    # The same with a periodic HEALTH (n = 1) after each SAMPLE, as at frame_hz 1: pairs are
    # next to each other among the decoded SAMPLEs alone (S6.2.4, 1.4), so the HEALTHs break
    # no row, P = 1000 all the same and (b3) finds the boot.
    h1 = dict(HEALTH3, n=1, sensors=HEALTH3["sensors"][:1])
    v.append(_frames("reboot_from_the_upper_half_with_healths_between", ["S6.2.4"],
                     "as reboot_from_the_upper_half_of_the_clock with a HEALTH after every "
                     "SAMPLE: frames between two SAMPLEs break no pair, (b3)",
                     [f for i in range(3) for f in ((S, _at(326, j0 + i), ok), ("HEALTH", h1, ok))]
                     + [(S, _at(4, 0), {"restart": True}), ("HEALTH", h1, ok), (S, _at(4, 1), ok)]))
    # P = 0 (a broken device's equal t_us): seq 0, 1, 2 one tick apart give P = 1000; seq 3
    # and 4 at seq 2's t_us make a triple with d = 0: P = 0, which is no P. Seq 5 then comes
    # 40 001 000 µs after seq 4: with no P only k decides (k = 1, nothing lost); the old P
    # kept would have made it an outage by the clock (m = 40 001, lost_before 65 536).
    t2 = _at(4, 2)["t_us"]
    v.append(_frames("frame_step_zero_is_no_frame_step", ["S6.2.4", "S6.1.1"],
                     "P = 1000, then two SAMPLEs at the same t_us set P = 0, no P: the next "
                     "SAMPLE 40 s later is counted by seq alone (lost_before 0)",
                     [(S, _at(4, 0), ok), (S, _at(4, 1), ok), (S, _at(4, 2), ok),
                      (S, dict(_at(4, 3), t_us=t2), ok), (S, dict(_at(4, 4), t_us=t2), ok),
                      (S, dict(_at(4, 5), t_us=t2 + 40_001_000), ok)]))
    # An ACK of SET_FRAME_RATE whose value is above 10^6 (review 112's L3; no legal device
    # ACKs one, S8.3) sets P = floor(10^6 / value) = 0, no P (S6.2.4): seq 3 then comes 40 001
    # 000 us after seq 2 and only k decides (k = 1, nothing lost), where the old P would have
    # counted 40 000 lost by the clock.
    v.append(_frames("rate_ack_above_a_megahertz_leaves_no_frame_step", ["S6.2.4", "S6.1.1"],
                     "P = 1000, then an ACK of SET_FRAME_RATE with value 2 000 000 (P = 0, no "
                     "P): a SAMPLE 40 s later is counted by seq alone (lost_before 0)",
                     [(S, _at(4, 0), ok), (S, _at(4, 1), ok), (S, _at(4, 2), ok),
                      (A, _ack(0x82, 2_000_000), ok),
                      (S, dict(_at(4, 3), t_us=t2 + 40_001_000), ok)]))
    # A pair with another d only ends a triple (review 30's L5): P = 1000 from seq 0..2, then
    # steps of 3000, 2000, 2000 us: (2,3) fits no triple, (3,4) and (4,5) share d = 2000 and
    # set P = 2000. Seq 6 comes 40 001 000 us after seq 5, k = 1: m = floor((40 001 000 + 1000)
    # / 2000) = 20 001 < 2^15, so no clock count, lost_before 0 (had (3,4) broken the row, the
    # kept P = 1000 would give m = 40 001 >= 2^15 and lost_before 65 536).
    t3 = _at(4, 2)["t_us"]
    v.append(_frames("a_pair_with_another_step_starts_the_next_triple", ["S6.2.4", "S6.1.1"],
                     "P = 1000, then steps of 3000, 2000 and 2000 us set P = 2000: a SAMPLE "
                     "40.001 s later is counted by seq alone (lost_before 0)",
                     [(S, _at(4, 0), ok), (S, _at(4, 1), ok), (S, _at(4, 2), ok),
                      (S, dict(_at(4, 3), t_us=t3 + 3000), ok),
                      (S, dict(_at(4, 4), t_us=t3 + 5000), ok),
                      (S, dict(_at(4, 5), t_us=t3 + 7000), ok),
                      (S, dict(_at(4, 6), t_us=t3 + 7000 + 40_001_000), ok)]))
    # No boot at a seq wrap: an ANSWER INFO (tick_hz 1000, not a boot INFO), seq 65 533 ..
    # 65 535 of a boot (B = 326), 65 536 and 65 537 lost, seq 2 (j = 65 538): s = 3, d = 3000,
    # (d + s) * 1000 >= s * 10^6, no (b2); the clock up (no (b1), (b3)); k = 3: 2 lost.
    v.append(_frames("seq_wrap_no_boot", ["S6.2.4", "S6.1.1"],
                     "seq 65533-65535, two lost, seq 2: the seq wrap is no boot, 2 lost",
                     [(I, INFO1_ANSWER, ok)] + [(S, _at(326, j), ok) for j in (65_533, 65_534)]
                     + [(S, _at(326, 65_535), ok), (S, _at(326, 65_538), {"lost_before": 2}),
                        (S, _at(326, 65_539), ok)]))
    # No boot at the 32-bit wrap: B = 326, j = 4 294 638 .. 4 294 640 at ticks 4 294 965 ..
    # 4 294 967 (seq 34 798 .. 34 800, t_us 4 294 965 000 .. 4 294 967 000, P = 1000), two
    # lost, j = 4 294 643 at tick 4 294 970: t_us 2704, the raw clock down, d = 3000, s = 3,
    # m = 3, e = 0: no boot; 2 lost.
    j0 = 4_294_638
    v.append(_frames("clock_wrap_no_boot", ["S6.2.4", "S6.1.2"],
                     "three SAMPLEs below 2^32 µs, two lost, one at 2704: the 32-bit wrap "
                     "fits seq (e = 0), no boot, 2 lost",
                     [(S, _at(326, j0 + i), ok) for i in range(3)]
                     + [(S, _at(326, j0 + 5), {"lost_before": 2}), (S, _at(326, j0 + 6), ok)]))
    # A frame-rate change at the 32-bit wrap (S6.2.4, review 5's H3): seq 34 798 .. 34 800 at
    # 1000 frames/s (P = 1000) up to tick K = 4 294 967, the ACK of SET_FRAME_RATE 20, then
    # the new rate's SAMPLEs 50 ticks apart (S8.4), the first at tick K + 50: t_us 49 704.
    # With the ACK decoded P = 50 000 at once and the pair across it is not asked (b3): no
    # boot. With the ACK damaged the old P holds: m = 50, s = 1, e = 49: a boot by (b3), the
    # false boot S6.2.4 counts; the new boot has no P until its third SAMPLE.
    old = [_at(326, j0 + i) for i in range(3)]
    new = [{"seq": 34_801 + i, "t_us": (4_294_967 + 50 * (i + 1)) * 1000 % 2**32, "n": 1,
            "sensors": [sensor(0x01, 0, 0, 0)]} for i in range(3)]
    rate = _ack(0x82, 20)
    v.append(_frames("frame_rate_change_at_the_clock_wrap", ["S6.2.4"],
                     "1000 frames/s, the ACK of SET_FRAME_RATE 20, the first 20 frames/s "
                     "SAMPLE across the 32-bit wrap: no boot",
                     [(S, f, ok) for f in old] + [(A, rate, ok)] + [(S, f, ok) for f in new]))
    v.append(_frames("frame_rate_change_at_the_clock_wrap_ack_damaged", ["S6.2.4", "S3.3"],
                     "the same with the ACK damaged: e = 49 against the old P, a false boot",
                     [(S, f, ok) for f in old] + [("DAMAGED", A, rate)]
                     + [(S, new[0], {"restart": True}), (S, new[1], ok), (S, new[2], ok)]))
    # S6.1.1's clock count uses S6.2.4's one P, the ACK-set one included: seq 0, 1, 2 at 1000
    # frames/s (P = 1000), the decoded ACK of SET_FRAME_RATE 100 sets P = 10 000 at once, seq 3
    # one new period later, then 40 000 SAMPLEs lost: seq 40 004 is 40 001 periods of 10 000 µs
    # after seq 3: k = 40 001, m = 40 001, lost_before 40 000 (with P = 1000 still, m would be
    # 400 010 and lost_before 367 680).
    t3 = _at(4, 2)["t_us"] + 10_000
    v.append(_frames("outage_after_a_frame_rate_ack", ["S6.1.1", "S6.2.4"],
                     "P = 1000, the ACK of SET_FRAME_RATE 100 sets P = 10 000 at once, one new "
                     "SAMPLE, then 40 000 lost: lost_before 40 000 by the new P",
                     [(S, _at(4, 0), ok), (S, _at(4, 1), ok), (S, _at(4, 2), ok),
                      (A, _ack(0x82, 100), ok), (S, dict(_at(4, 3), t_us=t3), ok),
                      (S, dict(_at(4, 40_004), t_us=t3 + 40_001 * 10_000),
                       {"lost_before": 40_000})]))
    # E (S6.2.4 (b3), S8.4.cpi): frame_hz 1 (1000 ticks a SAMPLE; seq k at tick 326 + 1000 (k +
    # 1)), seq 4290 .. 4293 (P = 10^6), a at tick K = 4 294 326 (t_us 4 294 326 000); two
    # SET_CPIs each close a frame 3 ticks early (ticks K + 3, K + 6: seq 4294, 4295, both
    # lost), the grid then from K + 6, so seq 4296 at tick K + 1006: t_us 364 704 across the
    # wrap, d = 1 006 000, s = 3, m = 1, e = 65 534. With both ACKs decoded E = 2 and e >=
    # 65 535 - 2: no boot, k = 3, 2 lost. Without them (both damaged) e < 65 535: a (b3) boot.
    cpi = [{"seq": k, "t_us": (326 + 1000 * (k + 1)) * 1000, "n": 1,
            "sensors": [sensor(0x01, 0, 0, 0)]} for k in range(4290, 4294)]
    b = {"seq": 4296, "t_us": (4_294_326 + 1006) * 1000 % 2**32, "n": 1,
         "sensors": [sensor(0x01, 0, 0, 0)]}
    v.append(_frames("set_cpi_early_samples_lost_at_the_clock_wrap", ["S6.2.4"],
                     "frame_hz 1; two ACKs of SET_CPI, both early closing SAMPLEs lost, the next "
                     "across the 32-bit wrap: e = -2 allowed by E = 2, no boot, 2 lost",
                     [(S, f, ok) for f in cpi] + [(A, _ack(0x83, 1600), ok),
                                                 (A, _ack(0x83, 800), ok),
                                                 (S, b, {"lost_before": 2})]))
    v.append(_frames("set_cpi_early_samples_lost_at_the_clock_wrap_acks_damaged",
                     ["S6.2.4", "S3.3"],
                     "the same with both ACKs damaged: E = 0, e = -2, a false boot",
                     [(S, f, ok) for f in cpi] + [("DAMAGED", A, _ack(0x83, 1600)),
                                                 ("DAMAGED", A, _ack(0x83, 800)),
                                                 (S, b, {"restart": True})]))
    # S6.2.4 (a) at minor 3 (no info_kind): a 1.3 device (B = 326) at seq 65 533, 65 534;
    # GET_INFO's ACK, then its INFO (an ANSWER INFO: the next decoded frame after that ACK);
    # SAMPLE 65 535 lost; seq 0: s = 2, no boot ((b2): d = 2000, (d + s) * 1000 >= 2 * 10^6),
    # 1 lost. With the ACK damaged the INFO is 1.1's boot INFO, and seq 0 with s != 1 begins
    # a boot: the false boot S6.2.4 counts at minors 0..3 (lost_before 0 at a boot).
    v13 = VERSION_1_3
    olds = [(S, _at(326, j), ok, v13) for j in (65_533, 65_534)]
    get = _ack(0x81, 0)
    v.append(_frames("minor_3_answer_info_then_seq_wrap", ["S6.2.4", "S6.2.1"],
                     "1.3: seq 65533, 65534, ACK of GET_INFO, its INFO, 65535 lost, seq 0: "
                     "no boot, 1 lost",
                     olds + [(A, get, ok, v13), (I, INFO1_13, ok, v13),
                             (S, _at(326, 65_536), {"lost_before": 1}, v13)]))
    v.append(_frames("minor_3_damaged_ack_false_boot", ["S6.2.4", "S6.2.1", "S3.3"],
                     "1.3: the same with the ACK damaged: the INFO reads as a boot INFO and "
                     "seq 0 with s = 2 begins a boot",
                     olds + [("DAMAGED", A, get, v13), (I, INFO1_13, ok, v13),
                             (S, _at(326, 65_536), {"restart": True}, v13)]))
    # (b2) at a tick_hz that does not divide 10^6 (legal at minors 0..3, S5.5; review 12's
    # M2): a 1.3 device at tick_hz = frame_hz = 1024, t_us of tick k = floor(k * 10^6 / 1024),
    # boot tick 326: seq 65 535 (tick 65 862) at 64 318 359, seq 0 (tick 65 863) at 64 319 335,
    # a 976 µs step across the seq wrap. (d + s) * tick_hz = 977 * 1024 >= 10^6: no boot (the
    # bare d * tick_hz = 999 424 < 10^6 made one); 0 lost. The 1.3 INFO first is the stream's
    # start (no SAMPLE before it: no boot), its tick_hz lets (b2) be asked.
    info1024 = dict(INFO1_13, tick_hz=1024, frame_hz=1024)
    at1024 = [{"seq": q % 2**16, "t_us": (327 + q) * 10**6 // 1024, "n": 1,
               "sensors": [sensor(0x01, 0, 0, 0)]} for q in range(65_534, 65_538)]
    assert at1024[2]["t_us"] - at1024[1]["t_us"] == 976 and at1024[2]["t_us"] == 64_319_335
    v.append(_frames("seq_wrap_at_1024_hz_no_boot", ["S6.2.4", "S5.5"],
                     "1.3, tick_hz 1024: a 976 µs step across the seq wrap is no boot "
                     "((b2)'s 1 µs a SAMPLE of rounding)",
                     [(I, info1024, ok, v13)] + [(S, f, ok, v13) for f in at1024]))
    # Rules review 20 found no vector pinned (each a one-rule mutation of a decoder passed):
    # S6.2.4 (a) at minor 3: a MARK between GET_INFO's ACK and its INFO is no device frame,
    # so the INFO is still the next decoded frame after the ACK (an ANSWER INFO): as
    # minor_3_answer_info_then_seq_wrap, no boot, 1 lost. Counted as a frame it would make
    # the INFO 1.1's boot INFO and seq 0 (s = 2) a boot.
    mk = {"kind": 2, "seq": 0, "t_us": 0, "value_us": 1_700_000_000_000_000}
    v.append(_frames("minor_3_mark_between_ack_and_info", ["S6.2.4", "S6.2.1", "S11.2"],
                     "1.3: seq 65533, 65534, ACK of GET_INFO, a MARK, its INFO, 65535 lost, "
                     "seq 0: the MARK is no frame of the device, no boot, 1 lost",
                     olds + [(A, get, ok, v13), ("MARK", mk, ok), (I, INFO1_13, ok, v13),
                             (S, _at(326, 65_536), {"lost_before": 1}, v13)]))
    # S6.2.4 (a) at minor 3, 1.1's boot INFO begins a boot only when the next SAMPLE has seq 0
    # and s != 1: seq 10, 11, an INFO that follows no ACK of GET_INFO (a boot INFO by 1.1's
    # rule), seq 12: s = 1 and seq != 0, no boot, nothing lost.
    v.append(_frames("minor_3_boot_info_but_the_stream_goes_on", ["S6.2.4", "S6.2.1"],
                     "1.3: seq 10, 11, an INFO after no ACK (1.1's boot INFO), seq 12: not seq "
                     "0, so no boot",
                     [(S, _at(326, 10), ok, v13), (S, _at(326, 11), ok, v13),
                      (I, INFO1_13, ok, v13), (S, _at(326, 12), ok, v13)]))
    # S6.2.4 (a) at minor 4: only info_kind 0 is BOOT; a value a newer minor may define (2) is
    # no boot INFO: seq 10, 11, an INFO of info_kind 2, seq 12: no boot.
    v.append(_frames("info_kind_2_is_no_boot_info", ["S6.2.4", "S6.2.1", "S5.5"],
                     "seq 10, 11, an INFO with info_kind 2, seq 12: only kind 0 is a BOOT INFO",
                     [(S, _at(4, 10), ok), (S, _at(4, 11), ok),
                      (I, dict(INFO1, info_kind=2), ok), (S, _at(4, 12), ok)]))
    # (b3) and an ACK of SET_FRAME_RATE with value 0 (no conforming device sends it): it counts
    # for nothing, so (b3) is still asked: as reboot_from_the_upper_half_of_the_clock, a boot.
    v.append(_frames("frame_rate_ack_of_value_0_counts_for_nothing", ["S6.2.4"],
                     "three SAMPLEs at t_us 3.0e9 (P = 1000), an ACK of SET_FRAME_RATE with "
                     "value 0, a new boot's seq 0 at 5000: (b3) still asked, a boot",
                     [(S, _at(326, j0 + i), ok) for i in range(3)] + [(A, _ack(0x82, 0), ok)]
                     + [(S, _at(4, 0), {"restart": True}), (S, _at(4, 1), ok)]))
    # (b2)'s strict "<": an ANSWER INFO (tick_hz 1000), seq 65 535 at t, then seq 0 at t + 999
    # (s = 1): (999 + 1) * 1000 = 10^6 is not < 10^6, no boot, counted (k = 1); at t + 998,
    # 999 * 1000 < 10^6: a boot. (A 1 kHz device's steps are whole ms: decoder tests.)
    t = _at(326, 65_535)["t_us"]
    for name, dt, told, note in (
            ("more_samples_than_ticks_boundary_no_boot", 999, ok,
             "(d + s) * tick_hz = s * 10^6 exactly: not more SAMPLEs than ticks, no boot"),
            ("more_samples_than_ticks_by_one_us_boot", 998, {"restart": True},
             "(d + s) * tick_hz one tick_hz below s * 10^6: more SAMPLEs than ticks, (b2)")):
        v.append(_frames(name, ["S6.2.4"], "ANSWER INFO at 1 kHz, seq 65535, seq 0 "
                         f"{dt} us later: " + note,
                         [(I, INFO1_ANSWER, ok), (S, _at(326, 65_535), ok),
                          (S, dict(_at(326, 65_536), t_us=t + dt), told)]))
    # (b3)'s 16 frame periods of lateness: P = 1000 (three SAMPLEs just below 2^32 µs), then
    # seq + 1 across the 32-bit wrap 17 000 µs after a: m = 17, s = 1, e = 16: allowed, no
    # boot (k = 1, nothing lost); 18 000 µs after: e = 17, a boot.
    jw = 4_294_635          # (327 + jw) * 1000 = 4 294 962 000, 5296 µs below 2^32
    near = [(S, _at(326, jw + i), ok) for i in range(3)]
    ta = _at(326, jw + 2)["t_us"]
    for name, late, told, note in (
            ("wrap_16_periods_late_no_boot", 17_000, ok, "e = 16, allowed: no boot"),
            ("wrap_17_periods_late_boot", 18_000, {"restart": True}, "e = 17: a boot, (b3)")):
        v.append(_frames(name, ["S6.2.4"], "P = 1000 below 2^32, the next seq across the wrap "
                         f"{late} us later: " + note,
                         near + [(S, dict(_at(326, jw + 3), t_us=(ta + late) % 2**32), told)]))
    # S6.2.4 (b3), S8.4.cpi (review 22's M1): a decoded ACK of SET_CPI breaks the row. At
    # frame_hz 1 (1000 ticks a SAMPLE) seq 4290 .. 4292 set P = 10^6; two SET_CPIs close their
    # frames early, seq 4293 three ticks after 4292 and seq 4294 three ticks after that (each
    # followed by its ACK), then seq 4295 one frame period after 4294 across the 32-bit wrap:
    # the two early pairs (d = 3000) are in no triple, so P stays 10^6: m = 1, s = 1, e = 0,
    # no boot, nothing lost (with P = 3000, m = 333 and e = 332: a false boot).
    k0 = 4_294_967 - 1000                      # the tick of seq 4292: seq 4295 past 2^32 µs
    g = [{"seq": 4290 + i, "t_us": (k0 - 2000 + 1000 * i) * 1000, "n": 1,
          "sensors": [sensor(0x01, 0, 0, 0)]} for i in range(3)]
    c1 = dict(g[2], seq=4293, t_us=(k0 + 3) * 1000)
    c2 = dict(g[2], seq=4294, t_us=(k0 + 6) * 1000)
    nxt = dict(g[2], seq=4295, t_us=(k0 + 1006) * 1000 % 2**32)
    assert nxt["t_us"] < c2["t_us"]
    v.append(_frames("two_set_cpis_set_no_frame_step", ["S6.2.4"],
                     "frame_hz 1, P = 10^6; two SET_CPIs' closing SAMPLEs 3 ticks apart, each "
                     "then its ACK; the next SAMPLE across the wrap: no boot (the ACKs break "
                     "the row, P stays 10^6)",
                     [(S, f, ok) for f in g] + [(S, c1, ok), (A, _ack(0x83, 1600), ok),
                                                (S, c2, ok), (A, _ack(0x83, 800), ok),
                                                (S, nxt, ok)]))
    # The pair across a decoded ACK of SET_CPI is the first pair of the next row (reviews 24's
    # and 25's M2): a boot with no P at 100 frames/s: seq 0, 1; seq 2 closes its frame 3 ticks
    # after seq 1 (S8.4.cpi), the ACK, then seq 3, 4 one period apart each: the pairs 2 -> 3
    # and 3 -> 4 (10 000 µs each) are a triple, P = 10 000. 40 000 SAMPLEs lost: seq 40 005
    # 40 001 periods after seq 4: k = m = 40 001, lost_before 40 000 (were the pair across the
    # ACK in no row there would be no P: k >= 2^15, out of order).
    def at100(q, tick):
        return {"seq": q, "t_us": tick * 1000, "n": 1, "sensors": [sensor(0x01, 0, 0, 0)]}
    row = [at100(0, 14), at100(1, 24), at100(2, 27), at100(3, 37), at100(4, 47)]
    v.append(_frames("pair_across_a_set_cpi_ack_starts_a_row", ["S6.2.4", "S6.1.1"],
                     "100 frames/s, no P yet; seq 2 closes early, the ACK of SET_CPI, seq 3, "
                     "4 one period apart: a triple (P = 10 000), then 40 000 lost, counted by "
                     "the clock",
                     [(S, f, ok) for f in row[:3]] + [(A, _ack(0x83, 1600), ok)]
                     + [(S, f, ok) for f in row[3:]]
                     + [(S, at100(40_005 % 2**16, 47 + 10 * 40_001), {"lost_before": 40_000})]))
    # S6.2.4, S10 (review 16's M1): a MARK is no device frame and changes no stream state: a
    # stream decoder (the vectors' layer) judges seq 20 against seq 11 across an APPEND mark:
    # k = 9, 8 lost, no restart; only a capture reader splits sessions there (S11.3).
    mark = {"kind": 2, "seq": 0, "t_us": 0, "value_us": 1_700_000_000_000_000}
    v.append(_frames("mark_between_samples_changes_no_stream_state", ["S6.2.4", "S6.1.1", "S11.2"],
                     "seq 10, 11, a MARK APPEND, seq 20: the stream decoder counts 8 lost "
                     "across the mark (a capture reader starts a session there, S11.3)",
                     [(S, _at(4, 10), ok), (S, _at(4, 11), ok), ("MARK", mark, ok),
                      (S, _at(4, 20), {"lost_before": 8}), (S, _at(4, 21), ok)]))
    return v


# ---- S6.1.9 the gyro (1.4) ------------------------------------------------------------------

def gyro(status, x, y, z):
    return {"status": status, "x_sum": x, "y_sum": y, "z_sum": z}


# A GY-521 found at 0x68: +-250 dps (131 LSB/dps), read every tick of 1 kHz, ODR 1 kHz, DLPF 98 Hz.
INFO3_MPU6050 = dict(INFO3, gyro=1, gyro_chip=1, gyro_addr=0x68, gyro_who_am_i=0x68,
                     gyro_range_dps=250, gyro_lsb_per_dps_x1000=131000, gyro_read_hz=1000,
                     gyro_odr_hz=1000, gyro_lpf_hz=98)
# A gyro build whose probe found nothing yet: the last WHO_AM_I answered was 0x12 (a wrong chip).
INFO3_GYRO_NONE = dict(INFO3, gyro=1, gyro_chip=0, gyro_addr=0, gyro_who_am_i=0x12,
                       gyro_range_dps=0, gyro_lsb_per_dps_x1000=0, gyro_read_hz=1000, gyro_odr_hz=0,
                       gyro_lpf_hz=0)
# S6.1.9.8 (1.4): a chip of the device's own probe list that is none of the three: gyro_chip
# 255, its fields as configured (here an MPU-6500, WHO_AM_I 0x70, at 0x69: +-500 dps, 65.5
# LSB/dps, 1 kHz, a 92 Hz low-pass).
INFO3_GYRO_OTHER = dict(INFO3, gyro=1, gyro_chip=255, gyro_addr=0x69, gyro_who_am_i=0x70,
                        gyro_range_dps=500, gyro_lsb_per_dps_x1000=65500, gyro_read_hz=1000,
                        gyro_odr_hz=1000, gyro_lpf_hz=92)
# The gyro SAMPLEs are of a power-on boot at 1 kHz (S7.2's reference B = 326: seq k at t_us
# 327000 + 1000 k at frame_hz 1000, 328000 + 2000 k at 500), an MPU-6050 at 0x68 summed from
# tick 42 (S6.1.9.5), so every one of them lies where a real device can send it.
# seq 1000 (tick 1327, 1286 readings summed): at rest, then 10 dps for the last 1 s at 131
# LSB/dps: 1310 LSB per reading, 1000 readings.
S1_GYRO = dict(S1, seq=1000, t_us=1_327_000, gyro=gyro(0x01, 352, -21, 1310000))
# The z sum wrapped (S6.1.9: mod 2^32 as i32), a reading at the limit in the interval: 99 959
# readings summed by tick 100 000 (seq 99 673 mod 2^16), enough for a sum of 2^31 at
# +-32767 a reading.
S1_GYRO_WRAP = dict(S1, seq=99_673 % 2**16, t_us=100_000_000, gyro=gyro(0x09, 0, 0, -(2**31)))
# Unplugged: FAULT and MISSING (a whole probe round unanswered), the sums held; n = 3 at
# frame_hz 500: seq 0x1234 = 4660 at t_us 328000 + 2000 * 4660.
S3_GYRO_MISSING = dict(S3, t_us=9_648_000, gyro=gyro(0x22, -5, 7, 1310000))
# Back: REINIT and OK (FAULT clear: both ticks of this interval summed a reading). The chip
# answered the probe of tick 9649 (p), its first reading is summed at p + 40 = 9689 (S6.1.9.5):
# the SAMPLE of ticks 9689-9690 (seq 4681, 21 frame periods after S3_GYRO_MISSING's; those
# between have FAULT, not MISSING), two readings of 655 LSB of z.
S3_GYRO_BACK = dict(S3, seq=4681, t_us=9_690_000, gyro=gyro(0x05, -5, 7, 1311310))
# Stuck: the readings froze for K = 100 ticks (S6.1.9.3), the chip is re-initialised (STUCK
# and FAULT): seq 200, tick 527, 100 equal readings after the first summed at tick 42.
S1_GYRO_STUCK = dict(S1, seq=200, t_us=527_000, gyro=gyro(0x12, 0, 0, 99))


def gyro_vectors() -> list[dict]:
    v = [
        good("sample_n1_gyro", ["S6.1.9.1", "S6.1.9.2"], "SAMPLE", S1_GYRO),
        good("sample_n1_gyro_wrapped_saturated", ["S6.1.9.3", "S6.1.9.4"], "SAMPLE", S1_GYRO_WRAP),
        good("sample_n3_gyro_missing", ["S6.1.9.4"], "SAMPLE", S3_GYRO_MISSING),
        good("sample_n3_gyro_reinit", ["S6.1.9.4"], "SAMPLE", S3_GYRO_BACK),
        good("sample_n1_gyro_stuck", ["S6.1.9.4"], "SAMPLE", S1_GYRO_STUCK),
        good("info_n3_gyro_mpu6050", ["S6.2.layout", "S6.1.9.8"], "INFO", INFO3_MPU6050),
        good("info_n3_gyro_not_found", ["S6.2.layout", "S6.1.9.8"], "INFO", INFO3_GYRO_NONE),
        good("info_n3_gyro_other_chip", ["S6.2.layout", "S6.1.9.8"], "INFO", INFO3_GYRO_OTHER),
    ]
    block = struct.pack("<Biii", 0x01, 352, -21, 1310000)
    # 1.4 SAMPLE: 7 + 10n bytes (no gyro) or 20 + 10n (the block); between is BAD_LENGTH.
    b = body(VERSION_1_4, 0x01, sample_payload(S1) + block[:12])
    v.append(bad("sample_gyro_block_short", ["S6.1.9.1", "S5.3"], wire(b), ["BAD_LENGTH"],
                 "sample_n1 plus 12 of the gyro block's 13 bytes, version 1.4"))
    b = body(VERSION_1_4, 0x01, sample_payload(S1_GYRO) + b"\x99")
    v.append(bad("sample_gyro_block_long", ["S6.1.9.1", "S5.3"], wire(b), ["BAD_LENGTH"],
                 "sample_n1_gyro plus one byte, version 1.4"))
    # 1.3 has no gyro block: the same 13 bytes are too many there.
    b = body(VERSION_1_3, 0x01, sample_payload(S1) + block)
    v.append(bad("sample_gyro_block_at_1_3", ["S6.1.9.1", "S5.3"], wire(b), ["BAD_LENGTH"],
                 "sample_n1 plus a gyro block, version 1.3"))
    # A newer minor: the block, then that minor's fields (ignored); fewer extra bytes than a
    # block no later minor sends (S6.1.9.1's MUST), and a 1.4 receiver reads them as a SAMPLE
    # without one, the extra bytes ignored (robustness only).
    b = body(VERSION_NEWER, 0x01, sample_payload(S1_GYRO) + b"\x99\x98")
    v.append({"name": "newer_minor_sample_gyro", "clause": ["S6.1.9.1", "S5.2"],
              "wire": wire(b).hex(), "newer_minor": True,
              "events": [{"status": "OK", "type": "SAMPLE", "newer_minor": True,
                          "fields": S1_GYRO}]})
    b = body(VERSION_NEWER, 0x01, sample_payload(S1) + b"\x99" * 12)
    v.append({"name": "newer_minor_sample_short_tail_no_gyro", "clause": ["S6.1.9.1", "S5.2"],
              "wire": wire(b).hex(), "newer_minor": True,
              "events": [{"status": "OK", "type": "SAMPLE", "newer_minor": True, "fields": S1}]})
    # INFO of 1.4 16 bytes short (as if a device left out the gyro fields): TRUNCATED.
    b = body(VERSION_1_4, 0x02, info_payload(INFO3)[:-16])
    v.append(bad("info_without_gyro_at_1_4", ["S6.2.layout", "S5.3"], wire(b), ["TRUNCATED"],
                 "a 1.4 INFO 16 bytes short: as if without its gyro fields"))
    return v


def _framing_status(c: bytes) -> str:
    """S5.6 up to the type check; message-level checks are stated by hand in the vectors."""
    if len(c) > 255:
        return "OVERSIZE"
    b = cobs_decode(c)
    if b is None:
        return "FRAMING"
    if len(b) < 4:
        return "TRUNCATED"
    if crc16(b[:-2]) != struct.unpack("<H", b[-2:])[0]:
        return "CRC_MISMATCH"
    if b[0] >> 4 != 1:
        return "BAD_VERSION"
    if b[1] not in {code for code, _ in PAYLOADS.values()}:
        return "UNKNOWN_TYPE"
    return "OK?"


_MESSAGE_LEVEL = ("OK", "TRUNCATED", "BAD_LENGTH", "BAD_FIELD")


def _check(v: dict) -> None:
    """Re-derive the statuses of a vector with a direct reading of S2, S3 and S5.6."""
    data = bytes.fromhex(v["wire"])
    got = []
    chunks = data.split(b"\x00")
    tail = chunks.pop()
    for c in chunks:
        if not c:
            continue
        st = _framing_status(c)
        if st != "OK?":  # S2.8: a good frame glued to the end of a bad one
            last = c[-255:]
            for i in range(1 if len(last) == len(c) else 0, len(last) - 4):
                if last[i] >= 2 and last[i + 1] >> 4 == 1 and _framing_status(last[i:]) == "OK?":
                    prefix = c[: len(c) - len(last) + i]
                    got += [_framing_status(prefix), "OK?"]
                    break
            else:
                got.append(st)
        else:
            got.append(st)
    if tail:
        got.append("OVERSIZE" if len(tail) > 255 else "INCOMPLETE")
    want = [e["status"] for e in v["events"]]
    want_framing = ["OK?" if s in _MESSAGE_LEVEL and v["name"] != "body_too_short" else s
                    for s in want]
    assert got == want_framing, (v["name"], got, want)


# S10 (1.4): the clause ids no vector can show, and why.
_SEQ = "a property of a sequence of frames over time, checked by conformance (S10.1)"
_DEV = "a device-side behaviour no received frame shows, checked by conformance or firmware tests"
_HOST = "a host-side rule over a stream, tested on the host's decoder"
_BOOTS = ("a host-side rule over a stream of frames: tests/test_boot_rule.py runs it on random "
          "device histories (reboots anywhere in both wraps, damaged BOOT INFOs) in the "
          "reference decoder, capture reader, daemon timeline and the spec-only decoder")
NOT_SHOWN = {
    "S1.5": "which passages bind a device (normative or informative): no frame shows it",
    "S6.1.2.exact": _SEQ, "S6.1.3": _SEQ, "S6.1.6": _SEQ,
    "S6.1.8": _SEQ, "S6.3.1": _SEQ, "S6.3.2": _SEQ,
    "S7.1": _DEV, "S7.2": _SEQ, "S7.3": _DEV, "S7.4": _SEQ, "S7.5": _DEV, "S7.6": _SEQ,
    "S8.1": _SEQ, "S8.2": _SEQ, "S8.4": _SEQ, "S8.4.cpi": _SEQ,
    "S11.1": "a rule on capture files (sessions, --append)", "S11.3": _BOOTS,
    "S12.1": _DEV, "S12.2": _DEV, "S12.3": _DEV, "S12.4": _DEV,
    # the gyro (S6.1.9): what the device does on its bus and clock
    "S6.1.9.5": _DEV, "S6.1.9.6": _DEV, "S6.1.9.7": _DEV,
}


def main() -> None:
    vs = vectors()
    for v in vs:
        _check(v)
    doc = {
        "spec_version": "1.4",
        "generated_by": "protocol/vectors/make_vectors.py from protocol/spec.md",
        "crc_check": {"input_ascii": "123456789", "crc16": f"{crc16(b'123456789'):04x}"},
        "cobs_check": {"body": "11220033", "encoded": cobs_encode(bytes.fromhex("11220033")).hex()},
        "not_shown_by_a_frame": NOT_SHOWN,
        "vectors": vs,
    }
    out = Path(__file__).with_name("vectors.json")
    out.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {len(vs)} vectors to {out}")


if __name__ == "__main__":
    main()
