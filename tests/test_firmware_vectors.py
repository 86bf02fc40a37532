"""The firmware's framing, CRC, message encoders, TX ring and command receiver, compiled for
the host with gcc (firmware/test/host/test_vectors.c) and checked against
protocol/vectors/vectors.json, the file the Python decoder tests use.

Encoding: the vectors' fields go in, the vectors' exact wire bytes must come out of the TX ring.
Decoding: every vector's wire bytes go into the device's command receiver; each frame must
get the verdict spec S8.3 gives for it (commands decode to their fields; everything a device
never accepts gets the NAK reason its vector status implies).
"""

from __future__ import annotations

import binascii
import json
import subprocess

import pytest
from cobs import cobs

from mousepose.protocol import MsgType, Status, decode_bytes
from mousepose.firmware.build import FIRMWARE_DIR, REPO_ROOT, compile_host_program

VECTORS = json.loads((REPO_ROOT / "protocol" / "vectors" / "vectors.json").read_text())
CMD_BUF_SIZE = 32  # MP_CMD_BUF_SIZE in firmware/include/mousepose_config.h
COMMANDS = {  # S8 table: type -> argument field after the tag
    "GET_INFO": (0x81, None), "SET_FRAME_RATE": (0x82, "frame_hz"), "SET_CPI": (0x83, "cpi"),
    "RESET_COUNTERS": (0x84, None), "PING": (0x85, "token"), "GET_HEALTH": (0x86, None),
}
INFO_TIMING = ("info_kind", "info_tag", "latch_delay_ns", "latch_jitter_ns", "latch_step_ns",
               "sclk_period_ns", "hold_ns", "burst_us", "resync_low_us", "resync_idle_us",
               "resync_skip_ticks", "resync_first_ms", "resync_max_ms", "fallback_resync_ms")
NAK_BAD_CRC, NAK_FRAMING, NAK_OVERSIZE, NAK_BAD_VERSION, NAK_UNKNOWN_TYPE, NAK_BAD_LENGTH = (
    1, 2, 3, 4, 5, 6)


class Device:
    """The compiled test program: one request line in, one answer line out."""

    def __init__(self, program):
        self.proc = subprocess.Popen(
            [str(program)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
        )

    def ask(self, line: str) -> str:
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()
        return self.proc.stdout.readline().strip()

    def close(self):
        self.proc.stdin.close()
        assert self.proc.wait(timeout=10) == 0


@pytest.fixture(scope="module")
def device():
    src = FIRMWARE_DIR / "src"
    program = compile_host_program(
        "test_vectors",
        [FIRMWARE_DIR / "test" / "host" / "test_vectors.c", src / "frame.c",
         src / "messages.c", src / "link.c"],
        defines=["MP_HOST_TEST"],
        include_dirs=[FIRMWARE_DIR / "include", src],
    )
    d = Device(program)
    yield d
    d.close()


def _request(mtype: str, f: dict) -> str:
    """The test program's request line for a vector's fields (names as in the spec)."""
    if mtype == "SAMPLE":
        per = [f"{s['status']} {s['x_counts']} {s['y_counts']} {s['quality']}" for s in f["sensors"]]
        return " ".join(["sample", str(f["seq"]), str(f["t_us"]), str(f["n"])] + per)
    if mtype == "INFO":
        head = [f[k] for k in ("fw_major", "fw_minor", "fw_patch", "n", "tick_hz", "frame_hz",
                               "cpi", "baud", "wiring", "reset_cause", "build_id")]
        per = [f"{s['product_id1']} {s['product_id2']}" for s in f["sensors"]]
        gyro = [f[k] for k in ("gyro", "gyro_chip", "gyro_addr", "gyro_who_am_i", "gyro_range_dps",
                               "gyro_lsb_per_dps_x1000", "gyro_read_hz", "gyro_odr_hz",
                               "gyro_lpf_hz")]  # 1.4 (the gyro section)
        timing = [f[k] for k in INFO_TIMING]  # 1.4 (S6.2.3)
        return " ".join(["info"] + [str(v) for v in head] + per + [str(f["board"])]
                        + [str(v) for v in gyro + timing])
    if mtype == "HEALTH":
        head = [f[k] for k in ("t_us", "ticks", "tick_overruns", "frames_sent", "frames_dropped",
                               "tx_bytes_dropped", "bad_commands", "n")]
        per = [f"{s['reinits']} {s['read_errors']}" for s in f["sensors"]]
        return " ".join(["health"] + [str(v) for v in head] + per)
    if mtype == "ACK":
        return f"ack {f['tag']} {f['cmd']} {f['value']}"
    if mtype == "NAK":
        return f"nak {f['tag']} {f['cmd']} {f['reason']}"
    raise AssertionError(mtype)


# SAMPLE's gyro block (S6.1.9) is the tick's packed snapshot (app.c), not mp_encode_sample:
# test_firmware_gyro decodes the real ELF's gyro SAMPLEs instead.
ENCODABLE = [
    v for v in VECTORS["vectors"]
    if "body" in v and v["events"][0]["type"] in ("SAMPLE", "INFO", "HEALTH", "ACK", "NAK")
    and not (v["events"][0]["type"] == "SAMPLE" and "gyro" in v["events"][0]["fields"])
]


def test_crc_check_value(device):
    check = VECTORS["crc_check"]
    assert device.ask("crc " + check["input_ascii"].encode().hex()) == check["crc16"]


def test_cobs_check(device):
    check = VECTORS["cobs_check"]
    assert device.ask("cobs " + check["body"]) == check["encoded"]


@pytest.mark.parametrize("body_len", [1, 253, 254])
def test_cobs_full_block_has_no_trailing_code_byte(device, body_len):
    body = bytes((i % 255) + 1 for i in range(body_len))
    assert device.ask("cobs " + body.hex()) == cobs.encode(body).hex()


@pytest.mark.parametrize("vector", ENCODABLE, ids=lambda v: v["name"])
def test_encoder_reproduces_vector_bytes(device, vector):
    event = vector["events"][0]
    assert device.ask(_request(event["type"], event["fields"])) == vector["wire"]


def _chunks(wire: bytes):
    """Delimited non-empty frames of a stream (S2.3), as a receiver splits it."""
    parts = wire.split(b"\x00")
    return [p for p in parts[:-1] if p]


def _check(frame: bytes) -> str:
    """S8.3 verdict for one COBS-encoded command frame, written from the spec's tables."""
    try:
        body = cobs.decode(frame)
    except cobs.DecodeError:
        return f"nak {NAK_FRAMING} 0 0"
    if len(body) < 4:
        return f"nak {NAK_FRAMING} 0 0"
    if binascii.crc_hqx(body[:-2], 0xFFFF) != int.from_bytes(body[-2:], "little"):
        return f"nak {NAK_BAD_CRC} 0 0"
    version, mtype, payload = body[0], body[1], body[2:-2]
    tag = payload[0] if payload else 0
    if version >> 4 != 1:
        return f"nak {NAK_BAD_VERSION} {tag} {mtype}"
    sizes = {0x81: 1, 0x82: 3, 0x83: 3, 0x84: 1, 0x85: 5, 0x86: 1}
    if mtype not in sizes:
        return f"nak {NAK_UNKNOWN_TYPE} {tag} {mtype}"
    want = sizes[mtype]
    if len(payload) < want or ((version & 0x0F) <= 4 and len(payload) != want):  # S8.3, 1.4
        return f"nak {NAK_BAD_LENGTH} {tag} {mtype}"
    arg = int.from_bytes(payload[1:want], "little")
    return f"ok {mtype} {tag} {arg}"


def _device_verdicts(chunk: bytes) -> list[str]:
    """What a device answers to one delimited frame: its verdict, or with S2.8 the noise's
    verdict and the command recovered from a suffix. An over-long run is OVERSIZE and only
    its last CMD_BUF_SIZE bytes are kept for the search."""
    oversize = len(chunk) > CMD_BUF_SIZE
    if oversize:
        chunk = chunk[-CMD_BUF_SIZE:]
        first = [f"nak {NAK_OVERSIZE} 0 0"]
    else:
        first = [_check(chunk)]
        if first[0].startswith("ok"):
            return first
    for start in range(0 if oversize else 1, len(chunk) - 3):
        if chunk[start] >= 2 and chunk[start + 1] >> 4 == 1:
            recovered = _check(chunk[start:])
            if recovered.startswith("ok"):
                return (first if oversize else [_check(chunk[:start])]) + [recovered]
    return first


def test_reference_verdicts_agree_with_the_vectors():
    # The test's S8.3 reference is anchored to the vectors wherever their events map 1:1
    # onto delimited frames.
    mapping = {"CRC_MISMATCH": f"nak {NAK_BAD_CRC} 0 0", "FRAMING": f"nak {NAK_FRAMING} 0 0"}
    checked = 0
    for vector in VECTORS["vectors"]:
        events = [e for e in vector["events"] if e["status"] != "INCOMPLETE"]
        chunks = _chunks(bytes.fromhex(vector["wire"]))
        if len(chunks) != len(events):
            continue
        for chunk, event in zip(chunks, events):
            if len(chunk) > CMD_BUF_SIZE:
                continue
            verdict = _device_verdicts(chunk)[0]
            if event["status"] in mapping:
                assert verdict == mapping[event["status"]], vector["name"]
                checked += 1
            elif event["status"] == "OK" and event["type"] in COMMANDS:
                code, arg = COMMANDS[event["type"]]
                value = event["fields"][arg] if arg else 0
                assert verdict == f"ok {code} {event['fields']['tag']} {value}", vector["name"]
                checked += 1
    assert checked >= 8


@pytest.mark.parametrize("vector", VECTORS["vectors"], ids=lambda v: v["name"])
def test_command_receiver_verdict_for_every_vector(device, vector):
    wire = bytes.fromhex(vector["wire"])
    want = ";".join(v for c in _chunks(wire) for v in _device_verdicts(c)) or "-"
    assert device.ask("rx " + wire.hex()) == want


def _command(mtype: int, payload: bytes, version: int = 0x10) -> bytes:
    body = bytes([version, mtype]) + payload
    body += binascii.crc_hqx(body, 0xFFFF).to_bytes(2, "little")
    return cobs.encode(body) + b"\x00"


@pytest.mark.parametrize(
    "frame, want",
    [
        (_command(0x82, bytes([9, 0xFA])), f"nak {NAK_BAD_LENGTH} 9 130"),  # frame_hz cut short
        (_command(0x81, bytes([7, 0])), f"nak {NAK_BAD_LENGTH} 7 129"),  # extra byte, minor 0
        (_command(0x81, bytes([7, 0]), version=0x15), "ok 129 7 0"),  # newer minor (1.5): ignored
        (_command(0x81, b""), f"nak {NAK_BAD_LENGTH} 0 129"),  # no tag at all
        (_command(0x87, bytes([3])), f"nak {NAK_UNKNOWN_TYPE} 3 135"),
        (_command(0x85, bytes([1]) + (0xDEADBEEF).to_bytes(4, "little")), "ok 133 1 3735928559"),
        (b"\x00\x00", "-"),  # empty frames get no answer (S8.1)
        (bytes(range(1, 40)) + b"\x00" + _command(0x86, bytes([2])),
         f"nak {NAK_OVERSIZE} 0 0;ok 134 2 0"),  # oversize costs only itself
        (b"\x41\x42" + _command(0x85, bytes([4, 1, 2, 3, 4])),
         f"nak {NAK_FRAMING} 0 0;ok 133 4 67305985"),  # S2.8: noise glued in front
        (bytes(range(1, 60)) + _command(0x81, bytes([6])),
         f"nak {NAK_OVERSIZE} 0 0;ok 129 6 0"),  # S2.8 behind an oversize run
    ],
    ids=["short", "long", "newer_minor", "no_tag", "unknown", "ping", "empty", "oversize",
         "glued_noise", "glued_oversize"],
)
def test_command_receiver_edge_cases(device, frame, want):
    assert device.ask("rx " + frame.hex()) == want


def test_full_ring_drops_whole_frames_and_counts_their_bytes(device):
    queued, dropped_bytes, wire = device.ask("fill 8 20").split()
    queued, dropped_bytes = int(queued), int(dropped_bytes)
    events, _ = decode_bytes(bytes.fromhex(wire))
    # Every byte that went out belongs to a whole, valid SAMPLE: nothing was half-queued.
    assert [e.status for e in events] == [Status.OK] * queued
    assert all(e.type is MsgType.SAMPLE for e in events)
    assert [e.fields["seq"] for e in events] == list(range(queued))
    frame_bytes = 13 + 10 * 8  # S9 wire bytes per SAMPLE
    assert 0 < queued < 20
    assert dropped_bytes == (20 - queued) * frame_bytes
