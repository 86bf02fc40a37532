"""Property tests of the declarations, framing and streaming decoder (protocol/spec.md)."""

from __future__ import annotations

import contextlib

import pytest
from cobs import cobs
from construct import Array, FormatField, Rebuild, Renamed, Select
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mousepose.protocol import (
    DECLARATIONS,
    LAYOUTS,
    MsgType,
    Status,
    StreamDecoder,
    build_body,
    decode_body,
    decode_bytes,
    decode_samples,
    encode_frame,
    parse_body,
    unwrap_counts,
)

# ---- strategies derived from the declarations (so a new field is covered automatically) ---

_RANGES = {"B": (0, 255), "H": (0, 65535), "L": (0, 2**32 - 1), "l": (-(2**31), 2**31 - 1),
           "q": (-(2**63), 2**63 - 1)}


def _scalar(sub):
    while not isinstance(sub, FormatField):
        sub = sub.subcon
    lo, hi = _RANGES[sub.fmtstr[-1]]
    return st.integers(lo, hi)


def _struct_strategy(decl, n_strategy=st.integers(1, 8)):
    parts, optional, block = {}, {}, None
    for sub in decl.subcons:
        if not isinstance(sub, Renamed):
            continue  # Check
        inner = sub.subcon
        if isinstance(inner, Array):
            block = _struct_strategy(inner.subcon)
        elif isinstance(inner, Rebuild):
            continue  # n: rebuilt from the sensor list
        elif isinstance(inner, Select):  # Optional: SAMPLE's gyro block (S6.1.9), or none
            optional[sub.name] = _struct_strategy(inner.subcons[0])
        else:
            parts[sub.name] = _scalar(inner)
    fixed = st.fixed_dictionaries(parts, optional=optional)
    if block is None:
        return fixed
    return st.tuples(fixed, n_strategy.flatmap(lambda n: st.lists(block, min_size=n, max_size=n))
                     ).map(lambda t: {**t[0], "sensors": t[1]})


MESSAGES = st.sampled_from(list(MsgType)).flatmap(
    lambda t: _struct_strategy(DECLARATIONS[t]).map(lambda f: (t, f)))
SAMPLES_N = lambda n: _struct_strategy(DECLARATIONS[MsgType.SAMPLE], st.just(n))  # noqa: E731


def _with_n(fields):
    return {**fields, "n": len(fields["sensors"])} if "sensors" in fields else fields


def _order(mtype, fields):
    """Fields in declaration order, as the decoders return them."""
    names = LAYOUTS[mtype].head_names
    out = {k: fields[k] for k in names if k in fields}
    if "sensors" in fields:
        out["n"] = len(fields["sensors"])
        out = {k: out[k] for k in names}
        out["sensors"] = fields["sensors"]
    out.update({k: fields[k] for k in LAYOUTS[mtype].tail_names})  # 1.2: INFO's board
    if "gyro" in fields and LAYOUTS[mtype].opt is not None:  # 1.4: SAMPLE's gyro block
        out["gyro"] = fields["gyro"]
    return out


def _stream(msgs):
    return b"".join(encode_frame(t, f) for t, f in msgs)


def _summary(events):
    return [e.to_json() for e in events]


# ---- round trips ---------------------------------------------------------------------------

@given(MESSAGES)
def test_build_then_parse_round_trips(msg):
    mtype, fields = msg
    body = build_body(mtype, fields)

    status, got_type, got, _, newer = decode_body(body)
    assert (status, got_type, newer) == (Status.OK, mtype, False)
    assert got == _order(mtype, fields)
    assert parse_body(body) == (mtype, _with_n(fields))  # the declaration agrees


@given(st.lists(MESSAGES, max_size=20))
def test_stream_of_frames_decodes_in_order(msgs):
    events, counters = decode_bytes(_stream(msgs))

    assert [(e.status, e.type, e.fields) for e in events] == [
        (Status.OK, t, _order(t, f)) for t, f in msgs]
    assert counters.bytes_discarded == 0


# ---- chunking invariance -------------------------------------------------------------------

NOISY_STREAM = st.lists(
    st.one_of(MESSAGES.map(lambda m: encode_frame(*m)), st.binary(max_size=300)), max_size=12
).map(b"".join)


def _decode_chunked(data: bytes, cuts: list[int]):
    dec = StreamDecoder()
    events, last = [], 0
    for cut in sorted(set(c % (len(data) + 1) for c in cuts)) + [len(data)]:
        events += dec.feed(data[last:cut])
        last = cut
    events += dec.flush()
    return _summary(events), dec.counters.to_json()


@settings(max_examples=150, suppress_health_check=[HealthCheck.too_slow])
@given(NOISY_STREAM, st.lists(st.integers(0, 10**6), max_size=30))
def test_chunking_does_not_change_events_or_counters(data, cuts):
    whole_events, whole_counters = decode_bytes(data)
    whole = (_summary(whole_events), whole_counters.to_json())

    assert _decode_chunked(data, cuts) == whole
    assert _decode_chunked(data, list(range(len(data)))) == whole  # byte by byte


# ---- corruption ------------------------------------------------------------------------------

FRAMES = st.lists(MESSAGES, min_size=3, max_size=10)


def _ok_fields(events):
    return [(e.type, e.fields) for e in events if e.ok]


def _flip_bit(wire: bytes, data) -> bytes:
    pos = data.draw(st.integers(0, len(wire) - 2))  # inside the frame, not its delimiter
    damaged = bytearray(wire)
    damaged[pos] ^= 1 << data.draw(st.integers(0, 7))
    return bytes(damaged)


def _drop_byte(wire: bytes, data) -> bytes:
    pos = data.draw(st.integers(0, len(wire) - 2))
    return wire[:pos] + wire[pos + 1:]


@pytest.mark.parametrize("damage", [_flip_bit, _drop_byte], ids=["flipped_bit", "dropped_byte"])
@given(msgs=FRAMES, data=st.data())
def test_damage_inside_a_frame_loses_only_that_frame(damage, msgs, data):
    wires = [encode_frame(t, f) for t, f in msgs]
    hit = data.draw(st.integers(0, len(wires) - 1))
    wires[hit] = damage(wires[hit], data)

    events, _ = decode_bytes(b"".join(wires))

    want = [(t, _order(t, f)) for i, (t, f) in enumerate(msgs) if i != hit]
    assert _ok_fields(events) == want


@given(FRAMES, st.data())
def test_garbage_between_frames_loses_no_frame(msgs, data):
    """S2.8: noise before a frame, with or without a 0x00 in it, costs no good frame."""
    wires = [encode_frame(t, f) for t, f in msgs]
    at = data.draw(st.integers(0, len(wires)))
    garbage = data.draw(st.binary(min_size=1, max_size=600))
    stream = b"".join(wires[:at]) + garbage + b"".join(wires[at:])

    events, counters = decode_bytes(stream)

    got = _ok_fields(events)
    want = [(t, _order(t, f)) for t, f in msgs]
    # Every good frame survives; the garbage may (rarely) itself hold a valid frame.
    it = iter(got)
    assert all(any(w == g for g in it) for w in want)
    assert counters.bytes_in == len(stream)


@settings(max_examples=300)
@given(st.binary(max_size=2000))
def test_random_bytes_never_raise_and_never_yield_a_bad_crc_frame(data):
    events, counters = decode_bytes(data)

    for e in events:
        if e.ok:
            assert decode_body(cobs.decode(e.raw))[0] is Status.OK
    assert sum(e.length for e in events) <= len(data)
    assert counters.frames_ok == sum(e.ok for e in events)


# ---- sequence accounting ---------------------------------------------------------------------

@given(st.integers(0, 65535), st.lists(st.booleans(), min_size=2, max_size=200), SAMPLES_N(2))
def test_dropped_frames_are_reported_exactly_as_gaps(seq0, keep, sample):
    keep[0] = True  # the first frame sets the reference
    seqs = [(seq0 + i) % 65536 for i in range(len(keep))]
    stream = b"".join(encode_frame(MsgType.SAMPLE, {**sample, "seq": s})
                      for s, k in zip(seqs, keep) if k)

    events, counters = decode_bytes(stream)

    kept = [i for i, k in enumerate(keep) if k]
    expected_gaps = [b - a - 1 for a, b in zip(kept, kept[1:])]
    assert [e.lost_before for e in events[1:]] == expected_gaps
    assert counters.frames_lost == sum(expected_gaps)
    assert counters.seq_gaps == sum(g > 0 for g in expected_gaps)
    assert counters.duplicates == counters.out_of_order == 0


def test_duplicates_out_of_order_and_reboot_are_told_apart():
    s = {"t_us": 0, "sensors": [{"status": 1, "x_counts": 0, "y_counts": 0, "quality": 0}]}
    info = {"fw_major": 1, "fw_minor": 0, "fw_patch": 0, "tick_hz": 1000, "frame_hz": 1000,
            "cpi": 1000, "baud": 1000000, "wiring": 0, "reset_cause": 1, "build_id": 0,
            "sensors": [{"product_id1": 0x30, "product_id2": 0x70}], "board": 1,
            **dict.fromkeys(LAYOUTS[MsgType.INFO].tail_groups[1][1], 0)}  # 1.4: no gyro
    seqs = [10, 11, 11, 9, 12]
    stream = b"".join(encode_frame(MsgType.SAMPLE, {**s, "seq": q}) for q in seqs)
    stream += encode_frame(MsgType.INFO, info) + encode_frame(MsgType.SAMPLE, {**s, "seq": 0})

    events, c = decode_bytes(stream)

    samples = [e for e in events if e.type is MsgType.SAMPLE]
    assert [e.duplicate for e in samples] == [False, False, True, False, False, False]
    assert [e.out_of_order for e in samples] == [False, False, False, True, False, False]
    assert samples[-1].restart and c.restarts == 1
    assert (c.frames_lost, c.duplicates, c.out_of_order) == (0, 1, 1)


# ---- batch path agrees with the stream decoder -------------------------------------------

@settings(max_examples=80, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(1, 8).flatmap(lambda n: st.lists(SAMPLES_N(n), min_size=1, max_size=30)),
       st.lists(st.binary(max_size=40), max_size=5))
def test_batch_decoder_matches_stream_decoder(samples, noise):
    parts = [encode_frame(MsgType.SAMPLE, f) for f in samples]
    for i, g in enumerate(noise):
        parts.insert((i * 7) % (len(parts) + 1), g)
    data = b"".join(parts)

    batch = decode_samples(data)
    events, _ = decode_bytes(data)

    stream = [e.fields for e in events if e.ok and e.type is MsgType.SAMPLE
              and e.fields["n"] == batch.n]
    assert len(batch) == len(stream)
    assert batch.seq.tolist() == [f["seq"] for f in stream]
    assert batch.x_counts.tolist() == [[s["x_counts"] for s in f["sensors"]] for f in stream]
    assert batch.status.tolist() == [[s["status"] for s in f["sensors"]] for f in stream]


@given(st.integers(-(2**31), 2**31 - 1), st.lists(st.integers(-127 * 50, 127 * 50), max_size=50))
def test_cumulative_counts_unwrap_across_int32_wrap(start, deltas):
    import numpy as np

    true = np.cumsum([start] + deltas)
    wrapped = ((true + 2**31) % 2**32 - 2**31).astype(np.int32)

    d = unwrap_counts(wrapped[:, None])[:, 0]

    assert d[1:].tolist() == deltas


# ---- SAMPLE runs (feed_runs): the same frames, as arrays ---------------------------------

def _expand(items):
    from mousepose.protocol import SampleRun
    out = []
    for e in items:
        out += e.events() if isinstance(e, SampleRun) else [e]
    return out


@st.composite
def _sample_stream(draw):
    """SAMPLEs mostly one sequence number apart (so runs form), with gaps, duplicates, other
    messages, noise and damage in between."""
    n = draw(st.integers(1, 8))
    seq = draw(st.integers(0, 65535))
    parts = []
    for _ in range(draw(st.integers(1, 40))):
        kind = draw(st.sampled_from(["next"] * 8 + ["gap", "dup", "other", "noise", "flip"]))
        if kind == "other":
            parts.append(encode_frame(*draw(MESSAGES)))
            continue
        if kind == "noise":
            parts.append(draw(st.binary(max_size=60)))
            continue
        seq = (seq + {"next": 1, "gap": draw(st.integers(2, 40000)), "dup": 0, "flip": 1}[kind]) % 65536
        wire = bytearray(encode_frame(MsgType.SAMPLE, {**draw(SAMPLES_N(n)), "seq": seq}))
        if kind == "flip":
            wire[draw(st.integers(0, len(wire) - 2))] ^= 1 << draw(st.integers(0, 7))
        parts.append(bytes(wire))
    return b"".join(parts)


@contextlib.contextmanager
def _frame_loop(path: str):
    """feed_runs' frame loop: "c" (_wire.c, what the daemon runs) or "python"."""
    from mousepose.protocol import stream
    saved = stream._wire
    assert saved is not None, "mousepose.protocol._wire was not built (a C compiler?)"
    stream._wire = saved if path == "c" else None
    try:
        yield
    finally:
        stream._wire = saved


@pytest.mark.parametrize("path", ["c", "python"])
@settings(max_examples=150, suppress_health_check=[HealthCheck.too_slow])
@given(data=_sample_stream(), cuts=st.lists(st.integers(0, 10**6), max_size=20))
def test_sample_runs_expand_to_exactly_the_frames_feed_gives(path, data, cuts):
    with _frame_loop(path):
        _runs_equal_feed(data, cuts)


def _runs_equal_feed(data: bytes, cuts: list[int]) -> None:
    a, b = StreamDecoder(), StreamDecoder()
    plain, runs, last = [], [], 0
    for cut in sorted(set(c % (len(data) + 1) for c in cuts)) + [len(data)]:
        plain += a.feed(data[last:cut])
        runs += b.feed_runs(data[last:cut])
        last = cut
    plain += a.flush()
    runs += b.flush()

    assert _summary(_expand(runs)) == _summary(plain)
    assert [e.lost_before for e in _expand(runs)] == [e.lost_before for e in plain]
    assert [bytes(e.raw) for e in _expand(runs)] == [bytes(e.raw) for e in plain]
    assert b.counters.to_json() == a.counters.to_json()


@pytest.mark.parametrize("path", ["c", "python"])
def test_a_clean_stream_comes_as_one_run_per_read_after_the_first_frame(path):
    from mousepose.protocol import SampleRun
    s = {"t_us": 0, "sensors": [{"status": 1, "x_counts": k, "y_counts": -k, "quality": 9}
                                for k in range(3)]}
    frames = [encode_frame(MsgType.SAMPLE, {**s, "seq": q % 65536, "t_us": q})
              for q in range(65530, 65560)]
    dec = StreamDecoder()

    with _frame_loop(path):
        first, rest = dec.feed_runs(frames[0]), dec.feed_runs(b"".join(frames[1:]))

    # the first SAMPLE is decoded alone (it sets the sequence and the run's layout)
    assert len(first) == 1 and not isinstance(first[0], SampleRun)
    assert first[0].type is MsgType.SAMPLE
    assert len(rest) == 1 and isinstance(rest[0], SampleRun) and len(rest[0]) == 29
    assert rest[0].seq.tolist() == [q % 65536 for q in range(65531, 65560)]
    assert rest[0].x_counts[0].tolist() == [0, 1, 2]


# ---- SampleReads: the quality carried across frames and calls ----------------------------

@st.composite
def _frames_in_chunks(draw):
    """(status, x, y, quality) (F, N) arrays of frames, QFRESH set at random, and cuts."""
    import numpy as np
    from mousepose.protocol.messages import ST_OK, ST_QFRESH
    n, F = draw(st.integers(1, 4)), draw(st.integers(1, 60))
    fresh = np.array(draw(st.lists(st.booleans(), min_size=F * n, max_size=F * n))).reshape(F, n)
    q = np.array(draw(st.lists(st.integers(0, 255), min_size=F * n, max_size=F * n))).reshape(F, n)
    x = np.cumsum(np.array(draw(st.lists(st.integers(-300, 300), min_size=F * n,
                                         max_size=F * n))).reshape(F, n), axis=0)
    status = np.where(fresh, ST_OK | ST_QFRESH, ST_OK).astype(np.int64)
    cuts = sorted(set(draw(st.lists(st.integers(1, F), max_size=8))) | {F})
    return status, x, -x, q, cuts, draw(st.booleans())


@pytest.mark.parametrize("path", ["c", "python"])
@settings(max_examples=80, suppress_health_check=[HealthCheck.too_slow])
@given(case=_frames_in_chunks())
def test_sample_reads_carry_quality_as_the_whole_capture_would(path, case):
    """Frames taken in any chunks, as runs or one by one, carry each sensor's last fresh
    quality across every cut exactly as ``carry_quality`` over all of them at once."""
    import numpy as np
    from mousepose.protocol import SampleReads
    from mousepose.protocol.messages import ST_QFRESH
    from mousepose.protocol.samples import carry_quality
    status, x, y, q, cuts, as_runs = case
    F, n = status.shape
    reads = SampleReads(n)
    got_q, got_raw = [], []
    with _frame_loop(path):
        last = 0
        for cut in cuts:
            if as_runs:
                reads.add_run(np.arange(last, cut) * 1000, status[last:cut], x[last:cut],
                              y[last:cut], q[last:cut])
            else:
                for i in range(last, cut):
                    reads.add(i * 1000, [{"status": int(status[i, s]), "x_counts": int(x[i, s]),
                                          "y_counts": int(y[i, s]), "quality": int(q[i, s])}
                                         for s in range(n)])
            r, st_, raw = reads.take_frames()
            got_q.append(np.zeros((0, n), np.int64) if r.quality is None else r.quality)
            got_raw.append(raw)
            if r.quality is None:   # all zero: says nothing, but must still be all zero
                assert not np.any(carry_quality(q, (status & ST_QFRESH) != 0)[last:cut])
                got_q[-1] = np.zeros((cut - last, n), np.int64)
            last = cut
    want = carry_quality(q, (status & ST_QFRESH) != 0)   # frame 0 too: the baseline's read
    np.testing.assert_array_equal(np.concatenate(got_q), want)
    np.testing.assert_array_equal(np.concatenate(got_raw), q)


# ---- the gyro block (S6.1.9): batch = stream, live = batch, the 32-bit wrap ---------------

_GYRO_ST = st.sampled_from([0x01, 0x02, 0x05, 0x06, 0x09, 0x12, 0x22])


@st.composite
def _gyro_capture(draw):
    """SAMPLEs of one boot with a gyro block: seq one apart, cumulative z sums of i16
    readings per tick (wrapping mod 2^32 from any start), random statuses."""
    n = draw(st.integers(1, 8))
    k = draw(st.integers(1, 40))
    z = draw(st.integers(-(2**31), 2**31 - 1))
    seq0 = draw(st.integers(0, 65535 - k))
    frames = []
    for i in range(k):
        z = (z + draw(st.integers(-32768, 32767)) * draw(st.integers(1, 4)) + 2**31) % 2**32 - 2**31
        frames.append({"seq": seq0 + i, "t_us": 1000 * (i + 1), "sensors": [
            {"status": 1, "x_counts": 0, "y_counts": 0, "quality": 0}] * n,
            "gyro": {"status": draw(_GYRO_ST), "x_sum": 0, "y_sum": 0, "z_sum": z}})
    return frames


@settings(max_examples=80, suppress_health_check=[HealthCheck.too_slow])
@given(_gyro_capture(), st.lists(st.integers(1, 40), max_size=6))
def test_gyro_reads_live_equal_batch_and_unwrap_the_z_sum(frames, cuts):
    import numpy as np

    from mousepose.protocol import SampleReads, reads_from_batch
    from mousepose.protocol.messages import GST_FAULT, GST_OK

    data = b"".join(encode_frame(MsgType.SAMPLE, f) for f in frames)
    batch = decode_samples(data)
    assert batch.gyro_status.tolist() == [f["gyro"]["status"] for f in frames]
    assert batch.gyro_sums[:, 2].tolist() == [f["gyro"]["z_sum"] for f in frames]
    reads = reads_from_batch(batch)
    z = np.array([f["gyro"]["z_sum"] for f in frames], np.int64)
    want = np.concatenate([[0], (np.diff(z) + 2**31) % 2**32 - 2**31])   # true per-read sums
    assert reads.gz_raw.tolist() == want.tolist()
    st_ = np.array([f["gyro"]["status"] for f in frames])
    assert reads.gyro_ok.tolist() == (((st_ & GST_OK) != 0) & ((st_ & GST_FAULT) == 0)).tolist()
    # live: frames added in chunks, taken between them; the first frame is a read (no motion)
    live = SampleReads(len(frames[0]["sensors"]))
    got_gz, got_ok, i = [], [], 0
    for c in cuts + [len(frames)]:
        for f in frames[i:i + c]:
            live.add(f["t_us"], f["sensors"], gyro=f["gyro"])
        i += c
        r = live.take()
        if r.n_reads:
            got_gz += r.gz_raw.tolist()
            got_ok += r.gyro_ok.tolist()
    assert got_gz == reads.gz_raw.tolist() and got_ok == reads.gyro_ok.tolist()


@given(_gyro_capture(), st.data())
def test_a_lost_gyro_sample_loses_no_reading(frames, data):
    # S6.1.9.2: cumulative sums, so dropping frames changes how the readings are grouped into
    # reads, never their total
    from mousepose.protocol import reads_from_batch

    keep = [f for i, f in enumerate(frames)
            if i in (0, len(frames) - 1) or data.draw(st.booleans(), label=f"keep {i}")]
    full = reads_from_batch(decode_samples(b"".join(encode_frame(MsgType.SAMPLE, f)
                                                    for f in frames)))
    lossy = reads_from_batch(decode_samples(b"".join(encode_frame(MsgType.SAMPLE, f)
                                                     for f in keep)))
    assert int(lossy.gz_raw.sum()) == int(full.gz_raw.sum())
