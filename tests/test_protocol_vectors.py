"""protocol/vectors/vectors.json: every vector decodes to its events; good ones rebuild."""

import binascii

import pytest
from cobs import cobs

from conftest import load_vectors
from mousepose.protocol import MsgType, build_body, crc16, decode_bytes, encode_frame, parse_body

VECTORS = load_vectors()["vectors"]
GOOD = [v for v in VECTORS if "body" in v and not v.get("newer_minor")]


def test_crc_check_value_matches_spec(vectors):
    check = vectors["crc_check"]
    assert crc16(check["input_ascii"].encode()) == int(check["crc16"], 16) == 0x29B1


def test_cobs_check_value_matches_spec(vectors):
    c = vectors["cobs_check"]
    assert cobs.encode(bytes.fromhex(c["body"])).hex() == c["encoded"]


@pytest.mark.parametrize("vector", VECTORS, ids=[v["name"] for v in VECTORS])
def test_vector_decodes_to_expected_events(vector):
    events, counters = decode_bytes(bytes.fromhex(vector["wire"]))

    counted = ("lost_before", "restart", "duplicate", "out_of_order", "other_n")  # S10, 1.4
    got = [{"status": e.status.value, **({"type": e.type.name, "fields": e.fields} if e.ok else {}),
            **{k: getattr(e, k) for k in counted if e.ok and getattr(e, k)}}
           for e in events]
    want = [{k: e[k] for k in ("status", "type", "fields") + counted if e.get(k)}
            for e in vector["events"]]
    assert got == want
    assert counters.frames_ok == sum(e["status"] == "OK" for e in vector["events"])
    for e, w in zip(events, vector["events"]):
        assert e.newer_minor == w.get("newer_minor", False)


@pytest.mark.parametrize("vector", GOOD, ids=[v["name"] for v in GOOD])
def test_good_vector_rebuilds_to_same_bytes(vector):
    event = vector["events"][0]
    mtype = MsgType[event["type"]]
    fields = dict(event["fields"])
    fields.pop("n", None)  # the declaration rebuilds n from the sensor list

    assert build_body(mtype, fields).hex() == vector["body"]
    assert encode_frame(mtype, fields).hex() == vector["wire"]


@pytest.mark.parametrize("vector", GOOD, ids=[v["name"] for v in GOOD])
def test_construct_declaration_parses_good_vector(vector):
    mtype, fields = parse_body(bytes.fromhex(vector["body"]))

    assert mtype.name == vector["events"][0]["type"]
    assert fields == vector["events"][0]["fields"]


def test_every_message_type_has_a_good_vector():
    assert {v["events"][0]["type"] for v in GOOD} == {t.name for t in MsgType}


def test_every_error_status_has_a_vector():
    from mousepose.protocol import Status

    seen = {e["status"] for v in VECTORS for e in v["events"]}
    assert seen == {s.value for s in Status}


def test_crc_is_stored_little_endian():
    body = bytes.fromhex(GOOD[0]["body"])
    assert int.from_bytes(body[-2:], "little") == binascii.crc_hqx(body[:-2], 0xFFFF)
