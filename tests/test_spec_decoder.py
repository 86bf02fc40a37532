"""The spec-only decoder (tests/spec_decoder.py, written from protocol/spec.md alone) against
every vector, against chunking, and against the real firmware's stream: captures of the
virtual rig (the firmware ELF in simavr) decode to the same events in it as in mousepose's
decoder, so the next ambiguity in the spec fails here instead of waiting for a stranger."""

from __future__ import annotations

import random
import re

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import spec_decoder
from conftest import load_vectors
from mousepose.firmware.build import REPO_ROOT
from mousepose.protocol import decode_bytes

VECTORS = load_vectors()
SPEC = (REPO_ROOT / "protocol" / "spec.md").read_text()


# S10 (1.4): what S6.1.1, S6.2.4 and S6.1.5 made of a SAMPLE (absent: 0 / false)
COUNTED = ("lost_before", "restart", "duplicate", "out_of_order", "other_n")


def _want(vector: dict) -> list[dict]:
    return [{k: e[k] for k in ("status", "type", "fields", "newer_minor") + COUNTED
             if e.get(k)} for e in vector["events"]]


@pytest.mark.parametrize("vector", VECTORS["vectors"], ids=lambda v: v["name"])
def test_every_vector_decodes_as_its_events(vector):
    assert spec_decoder.decode(bytes.fromhex(vector["wire"])) == _want(vector)


@pytest.mark.parametrize("vector", VECTORS["vectors"], ids=lambda v: v["name"])
def test_byte_by_byte_and_random_chunks_change_nothing(vector):
    wire = bytes.fromhex(vector["wire"])
    dec = spec_decoder.SpecDecoder()
    one = [e for b in wire for e in dec.feed(bytes([b]))] + dec.flush()
    rng = random.Random(vector["name"])
    cuts = sorted(rng.sample(range(1, len(wire)), min(5, len(wire) - 1))) if len(wire) > 1 else []
    dec = spec_decoder.SpecDecoder()
    parts = [wire[a:b] for a, b in zip([0] + cuts, cuts + [len(wire)])]
    chunked = [e for p in parts for e in dec.feed(p)] + dec.flush()
    assert one == chunked == _want(vector)


def test_crc_and_cobs_checks_of_the_vector_file():
    c = VECTORS["crc_check"]
    assert spec_decoder.crc16(c["input_ascii"].encode()) == int(c["crc16"], 16)
    c = VECTORS["cobs_check"]
    assert spec_decoder.cobs_decode(bytes.fromhex(c["encoded"])).hex() == c["body"]


def test_every_clause_has_a_vector_or_says_why_no_frame_shows_it():
    # S10 (1.4): every clause id is cited by a vector or listed in not_shown_by_a_frame, and
    # every cited id exists in the spec
    clauses = set(re.findall(r"\*\*\[(S[0-9][0-9A-Za-z.]*)\]\*\*", SPEC))
    cited = {c for v in VECTORS["vectors"] for c in v["clause"]}
    not_shown = set(VECTORS["not_shown_by_a_frame"])
    assert cited <= clauses, cited - clauses
    assert not_shown <= clauses, not_shown - clauses
    assert clauses - cited - not_shown == set()
    assert not cited & not_shown


def _same(spec_events: list[dict], events) -> bool:
    ours = [{"status": e.status.value, **({"type": e.type.name, "fields": e.fields}
                                           if e.ok else {}),
             **({"newer_minor": True} if e.newer_minor else {}),
             **{k: getattr(e, k) for k in COUNTED if e.ok and getattr(e, k)}} for e in events]
    return spec_events == ours


@settings(max_examples=300, deadline=None)
@given(st.lists(st.sampled_from([v["wire"] for v in VECTORS["vectors"]]), min_size=1,
                max_size=6),
       st.binary(max_size=40), st.integers(0, 2 ** 32 - 1))
def test_both_decoders_agree_on_glued_and_damaged_streams(wires, noise, seed):
    # streams of vectors back to back with noise spliced in at a random point
    data = bytearray(b"".join(bytes.fromhex(w) for w in wires))
    at = random.Random(seed).randrange(len(data) + 1)
    data[at:at] = noise
    events, _ = decode_bytes(bytes(data))
    assert _same(spec_decoder.decode(bytes(data)), events)


def _capture(url: str, nbytes: int) -> bytes:
    from mousepose.device.link import open_port

    port = open_port(url)
    try:
        out = bytearray()
        while len(out) < nbytes:
            out += port.read(max(1, min(4096, port.in_waiting or 1)))
        return bytes(out)
    finally:
        port.close()


@pytest.mark.parametrize("url", [
    "sim://random?rig=paper3&speed=fast&duration_s=3",
    "sim://random?rig=paper3&speed=fast&duration_s=3&missing=2&board=nano",
    "sim://still?rig=paper3&speed=fast&reboot_at=1.2&flip=0.001&line_seed=3",
    "sim://random?rig=paper3&speed=fast&duration_s=3&imu=mpu6050",
], ids=["moving", "faulted_nano", "reboot_and_line_noise", "gyro"])
def test_captures_of_the_real_firmware_decode_the_same_in_both(url):
    # the real ELF in simavr: its boot delimiter, BOOT INFO, SAMPLEs, periodic HEALTHs (and a
    # reboot, and line damage) decode identically by the spec text and by mousepose
    data = _capture(url, 120_000)
    mine = spec_decoder.decode(data)
    events, _ = decode_bytes(data)
    assert _same(mine, events)
    types = {e.get("type") for e in mine}
    assert {"INFO", "SAMPLE", "HEALTH"} <= types
    infos = [e["fields"] for e in mine if e.get("type") == "INFO"]
    assert infos[0]["info_kind"] == 0 and infos[0]["latch_delay_ns"] > 0    # a 1.4 BOOT INFO
    samples = [e["fields"] for e in mine if e.get("type") == "SAMPLE"]
    assert all(("gyro" in f) == ("imu=" in url) for f in samples)          # S6.1.9's block
    # S6.2.4 and S6.1.1 by the text: the same boots and losses as mousepose's decoder
    boots = spec_decoder.SpecBoots()
    told = [boots.feed(e, 0x14) for e in mine if e["status"] == "OK"]
    told = [t for t in told if t is not None]
    ours = [e for e in events if e.ok and e.type.name == "SAMPLE"]
    assert [t["boot"] is not None for t in told] == [e.restart for e in ours]
    assert [t["lost"] if isinstance(t["lost"], int) else 0 for t in told] == \
        [e.lost_before for e in ours]
    assert sum(t["boot"] is not None for t in told) == ("reboot_at" in url)
