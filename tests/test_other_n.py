"""S6.1.5 (1.4, review 11's M2): a SAMPLE whose ``n`` is not the stream's is reported and
counted, and is as if it were not in the stream for S6.1.1 and S6.2.4, in every host.

Random device histories (tests/test_boot_rule.py's: reboots anywhere in both wraps, damaged
BOOT INFOs, outages) with SAMPLEs of another ``n`` (any ``seq``, any ``t_us``) put anywhere
between frames: every other SAMPLE's ``lost_before``, ``restart``, ``duplicate`` and
``out_of_order`` are those of the stream without them, in the reference decoder (frame by
frame and as runs, in any chunks), the capture reader and the spec-only decoder; and the
daemon's ``frames_lost`` equals the decoder's and the capture reader's on a simulated run."""

from __future__ import annotations

import random

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import spec_decoder
from mousepose.protocol import MsgType, StreamDecoder, decode_samples, encode_frame
from mousepose.protocol.samples import place_frames
from test_boot_rule import _BOOT, _history

_OTHER = st.tuples(st.integers(0, 2**16 - 1), st.integers(0, 2**32 - 1), st.integers(2, 8))
FLAGS = ("lost_before", "restart", "duplicate", "out_of_order")


def _frames(data: bytes) -> list[bytes]:
    """The history's frames, each with its delimiter (the stream starts with a lone 0x00)."""
    return [f + b"\x00" for f in data.split(b"\x00")[:-1]]


def _other(seq: int, t_us: int, n: int) -> bytes:
    return encode_frame(MsgType.SAMPLE, {"seq": seq, "t_us": t_us, "n": n, "sensors": [
        {"status": 1, "x_counts": 7 * i, "y_counts": -i, "quality": 3} for i in range(n)]})


def _decoded(data: bytes, n: int | None, cuts: list[int], runs: bool):
    dec = StreamDecoder(n)
    events, last = [], 0
    for cut in cuts + [len(data)]:
        for e in (dec.feed_runs if runs else dec.feed)(data[last:cut]):
            events += e.events() if hasattr(e, "events") else [e]
        last = cut
    events += dec.flush()
    smp = [e for e in events if e.ok and e.type is MsgType.SAMPLE]
    return smp, dec.counters


def _told(e) -> tuple:
    return tuple(getattr(e, k) for k in FLAGS)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(_BOOT, min_size=1, max_size=3),
       st.lists(st.tuples(st.floats(0, 1), _OTHER), min_size=1, max_size=6),
       st.booleans(), st.integers(0, 2**32 - 1))
def test_samples_of_another_n_change_no_other_sample_s_count_or_boot(boots, others, told, seed):
    clean, _ = _history(boots)
    frames = _frames(clean)
    first = next(i for i, f in enumerate(frames) if _is_sample(f))
    mixed = list(frames)
    where = []
    for at, (seq, t, n) in sorted(others, reverse=True):
        # a host given the rig's n takes them anywhere; one that takes the first SAMPLE's n
        # has them after the stream's first SAMPLE (else that one would set the stream's n)
        lo = 0 if told else first + 1
        i = lo + int(at * (len(frames) - lo))
        mixed.insert(i, _other(seq, t, n))
        where.append(i)
    data = b"".join(mixed)
    n = 1 if told else None
    rng = random.Random(seed)
    cuts = sorted(rng.sample(range(1, len(data)), min(8, len(data) - 1)))

    want, want_c = _decoded(clean, n, [], runs=False)
    for runs in (False, True):
        got, c = _decoded(data, n, cuts, runs)
        assert sum(e.other_n for e in got) == c.other_n == len(others)
        kept = [e for e in got if not e.other_n]
        assert [_told(e) for e in kept] == [_told(e) for e in want]
        assert all(_told(e) == (0, False, False, False) for e in got if e.other_n)
        assert (c.frames_lost, c.restarts, c.duplicates, c.out_of_order, c.seq_gaps) == \
            (want_c.frames_lost, want_c.restarts, want_c.duplicates, want_c.out_of_order,
             want_c.seq_gaps)

    # the capture reader: the same placement and losses, the others counted
    batch, clean_batch = decode_samples(data, n), decode_samples(clean, n)
    assert batch.frames_other_n == len(others)
    p, q = place_frames(batch), place_frames(clean_batch)
    assert p.lost.tolist() == q.lost.tolist() == [e.lost_before for e in want]
    assert p.reboot.tolist() == q.reboot.tolist()

    # the spec-only decoder, from the text
    spec = [e for e in _spec_events(data, n) if e.get("type") == "SAMPLE"]
    assert [e.get("other_n", False) for e in spec] == [e.other_n for e in got]
    assert [tuple(e.get(k, 0 if k == "lost_before" else False) for k in FLAGS)
            for e in spec if not e.get("other_n")] == [_told(e) for e in want]


def _is_sample(frame: bytes) -> bool:
    from cobs import cobs
    try:
        body = cobs.decode(frame[:-1])
    except cobs.DecodeError:
        return False
    return len(body) > 2 and body[1] == MsgType.SAMPLE


def _spec_events(data: bytes, n: int | None) -> list[dict]:
    dec = spec_decoder.SpecDecoder(n)
    return dec.feed(data) + dec.flush()


def test_the_daemon_the_decoder_and_the_capture_reader_count_the_same_losses(tmp_path):
    """A simulated run of paper3 (n = 3) with lost SAMPLEs, a duplicate, and SAMPLEs of n = 2
    whose seq and t_us would read as 999 lost, an out-of-order SAMPLE and a boot by (b1) were
    they of the stream: the daemon's frames_lost and reboots equal its decoder's and the
    capture reader's, which equal those of the stream without them."""
    from mousepose import kinesim
    from mousepose.bench.pose import synth_capture
    from mousepose.daemon.loop import Daemon
    from mousepose.daemon.options import RunOptions
    from mousepose.io.rigfile import load_rig

    rig = load_rig("paper3")
    run = kinesim.simulate(rig, kinesim.make("random", duration_s=2), seed=4)
    frames = [f + b"\x00" for f in synth_capture(run).split(b"\x00")[:-1]]
    clean, wire, inserted = bytearray(), bytearray(), 0
    for k, f in enumerate(frames):
        if k % 89 == 40:
            continue                                     # lost
        if k % 301 == 11:
            clean += f
            wire += f                                    # duplicated
        if k % 150 == 75:                                # another n: seq + 1000, clock back
            wire += _other((k + 1000) % 2**16, run.t_us[k] + 1_000_000, 2)
            wire += _other(k % 2**16, 5000, 2)
            inserted += 2
        clean += f
        wire += f
    cuts = list(range(900, len(wire), 900)) + [len(wire)]

    def daemon_over(data: bytes, cuts: list[int]):
        opts = RunOptions(port="x", rig=rig, capture=None)
        d = Daemon(opts, log=lambda s: None)
        dec, last = StreamDecoder(rig.n_sensors), 0     # as the daemon's link makes it
        for k, cut in enumerate(cuts):
            d._handle(dec.feed_runs(data[last:cut]), 1_700_000_000.0 + k * 0.02, 50.0 + k * 0.02)
            d._step(force=True)
            last = cut
        return d.stats, dec.counters

    stats, counters = daemon_over(bytes(wire), cuts)
    clean_stats, clean_counters = daemon_over(bytes(clean), [len(clean)])
    batch = decode_samples(bytes(wire), rig.n_sensors)
    place = place_frames(batch)
    assert inserted > 0 and stats.frames_lost > 0
    assert stats.frames_lost == counters.frames_lost == int(place.lost.sum()) \
        == clean_stats.frames_lost == clean_counters.frames_lost
    assert stats.reboots == counters.restarts == int(place.reboot.sum()) == 0
    assert stats.other_errors == counters.other_n == batch.frames_other_n == inserted
    assert stats.frames == clean_stats.frames == len(batch)
