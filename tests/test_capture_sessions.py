"""A capture is a sequence of sessions and device boots (protocol/spec.md S11): replaying it
gives the daemon's own trajectory across reboots, and appending to one is explicit."""

import numpy as np
import pytest
from cobs import cobs

from mousepose.cli import main
from mousepose.io.tum import read_tum
from mousepose.protocol import MarkKind, MsgType, decode_body, decode_samples
from mousepose.protocol.samples import place_frames


# Every default on both sides (self-calibration on): replay runs the live estimator as the
# daemon did, so the two give the same poses from the first frame on.
def _run(tmp_path, out, url_params, *extra):
    url = f"sim://{url_params}&rig=paper3&speed=fast&end=close&gt={tmp_path / 'gt.tum'}"
    return main(["run", "--port", url, "--rig", "paper3", "--out", str(out), "--no-reconnect",
                 "--quiet", *extra])


def _replay(capture, tum, *extra):
    return main(["replay", "--rig", "paper3", "--capture", str(capture), "--tum", str(tum),
                 *extra])


def _us(t_s):
    return np.round(np.asarray(t_s) * 1e6).astype(np.int64)


def _assert_same_trajectory(daemon, replay):
    # the first read in both: the capture's first frame (the baseline, zero motion). The TUM
    # holds metres to 9 decimals (1e-6 mm): two poses equal to float rounding may still be
    # written one unit of that last digit apart, hence 1e-6 mm plus that float rounding
    assert _us(replay.t_s).tolist() == _us(daemon.t_s).tolist()
    np.testing.assert_allclose(replay.xy_mm, daemon.xy_mm, rtol=0, atol=1e-6 + 1e-9)
    np.testing.assert_allclose(replay.yaw_rad, daemon.yaw_rad, rtol=0, atol=1e-9)


def _without_reboot_marks(data: bytes) -> bytes:
    """The capture as an older host would have written it: no REBOOT marks."""
    keep = []
    for chunk in data.split(b"\x00"):
        try:
            status, mtype, fields, *_ = decode_body(cobs.decode(chunk)) if chunk else (None, None, None)
        except cobs.DecodeError:
            mtype = None
        if not (mtype is MsgType.MARK and fields["kind"] == MarkKind.REBOOT):
            keep.append(chunk)
    return b"\x00".join(keep)


@pytest.fixture(scope="module")
def reboot_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("reboot")
    assert _run(tmp, tmp / "D", "inverted_l?reboot_at=3") == 0
    return tmp, read_tum(tmp / "D" / "pose.tum")


def test_replay_across_a_reboot_gives_the_daemons_own_trajectory(reboot_run):
    tmp, daemon = reboot_run

    assert _replay(tmp / "D" / "capture.bin", tmp / "r.tum") == 0

    replay = read_tum(tmp / "r.tum")
    _assert_same_trajectory(daemon, replay)
    assert np.all(np.diff(replay.t_s) > 0)     # no 2^32 us jump at the reboot
    place = place_frames(decode_samples((tmp / "D" / "capture.bin").read_bytes()))
    assert place.reboot.sum() == 1 and place.reboot_marked == 1


def test_two_reboots_whose_first_samples_look_alike_each_get_their_own_mark(tmp_path):
    """After every MCU-only reset the first SAMPLE is seq 0 at the same t_us (fast resume):
    each REBOOT mark belongs to the new boot it follows (S11.2), not to the last with that key."""
    assert _run(tmp_path, tmp_path / "D", "inverted_l?reboot_at=2,4") == 0
    daemon = read_tum(tmp_path / "D" / "pose.tum")
    assert _replay(tmp_path / "D" / "capture.bin", tmp_path / "r.tum") == 0

    replay = read_tum(tmp_path / "r.tum")
    _assert_same_trajectory(daemon, replay)
    batch = decode_samples((tmp_path / "D" / "capture.bin").read_bytes())
    firsts = {(int(batch.seq[i]), int(batch.t_us[i])) for i in np.flatnonzero(place_frames(batch).reboot)}
    assert len(firsts) == 1            # the two keys are the same: only the position tells
    assert place_frames(batch).reboot_marked == 2


def test_a_capture_without_reboot_marks_still_replays_across_the_reboot(reboot_run, tmp_path):
    tmp, daemon = reboot_run
    old = tmp_path / "old.bin"
    old.write_bytes(_without_reboot_marks((tmp / "D" / "capture.bin").read_bytes()))

    assert _replay(old, tmp_path / "r.tum") == 0

    replay = read_tum(tmp_path / "r.tum")
    # the same motion; only the session time of the new boot is estimated (S11.3)
    np.testing.assert_allclose(replay.xy_mm, daemon.xy_mm, rtol=0, atol=1e-6)
    assert np.all(np.diff(replay.t_s) > 0)
    jump = int(np.argmax(np.diff(daemon.t_s))) + 1
    assert _us(replay.t_s[:jump]).tolist() == _us(daemon.t_s[:jump]).tolist()


def test_appending_to_a_capture_is_explicit_and_each_session_replays(tmp_path, capsys):
    cap = tmp_path / "capture.bin"
    params = "straight?length_mm=150"
    assert _run(tmp_path, tmp_path / "A", params, "--capture", str(cap)) == 0
    before = cap.read_bytes()
    capsys.readouterr()

    assert _run(tmp_path, tmp_path / "B", params, "--capture", str(cap)) == 2
    err = capsys.readouterr().err
    assert cap.read_bytes() == before
    assert err.count("\n") == 1 and "capture file exists already" in err and "--append" in err

    assert _run(tmp_path, tmp_path / "B", params, "--capture", str(cap), "--append") == 0
    capsys.readouterr()
    assert _replay(cap, tmp_path / "all.tum") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "2 capture sessions" in err and "--session" in err
    assert not (tmp_path / "all.tum").exists()

    for k, run in ((1, "A"), (2, "B")):
        assert _replay(cap, tmp_path / f"s{k}.tum", "--session", str(k)) == 0
        _assert_same_trajectory(read_tum(tmp_path / run / "pose.tum"), read_tum(tmp_path / f"s{k}.tum"))
    assert _replay(cap, tmp_path / "s3.tum", "--session", "3") == 2


def test_the_reboots_unobserved_interval_is_flagged_and_grows_the_covariance(reboot_run, tmp_path):
    tmp, _ = reboot_run
    log = tmp_path / "health.csv"

    assert main(["replay", "--rig", "paper3", "--capture", str(tmp / "D" / "capture.bin"),
                 "--tum", str(tmp_path / "r.tum"), "--sensor-log", str(log)]) == 0

    rows = np.genfromtxt(log, delimiter=",", names=True, dtype=None, encoding=None)
    flagged = np.flatnonzero(rows["unobserved"] == 1)
    place = place_frames(decode_samples((tmp / "D" / "capture.bin").read_bytes()))
    assert flagged.tolist() == np.flatnonzero(place.reboot).tolist()    # the reboot, only
    k = flagged[0]
    dt_s = (rows["t_us"][k] - rows["t_us"][k - 1]) * 1e-6
    # at least the motion the robot could have made unseen (EstimatorOptions defaults)
    assert rows["sigma_x_mm"][k] >= 300.0 * dt_s * 0.999
    assert rows["sigma_x_mm"][k] > 100 * np.median(rows["sigma_x_mm"])


def test_a_60_s_run_with_reboots_replays_to_the_daemons_poses_with_every_default(tmp_path):
    """Issue 28.1: the daemon (self-calibration on, fault detection on: every default) and the
    replay of its capture give the same pose at every read to 1e-6 mm, the first read in
    both, across two reboots of a 60 s drive, however the frames arrived in polls. Sensor 0's
    scale drifts to +8 % so that self-calibration has something to correct (on a right rig it
    leaves the pose alone)."""
    assert _run(tmp_path, tmp_path / "D",
                "random?duration_s=60&reboot_at=17,41&fault=0:scale_drift:0-60") == 0
    daemon = read_tum(tmp_path / "D" / "pose.tum")
    assert _replay(tmp_path / "D" / "capture.bin", tmp_path / "r.tum") == 0

    replay = read_tum(tmp_path / "r.tum")
    frames = decode_samples((tmp_path / "D" / "capture.bin").read_bytes())
    assert len(daemon.t_s) == len(frames) and place_frames(frames).reboot.sum() == 2
    assert daemon.t_s[-1] - daemon.t_s[0] > 60.0
    _assert_same_trajectory(daemon, replay)
    # self-calibration was on and moved: the agreement is not that of two unchanged filters
    assert _replay(tmp_path / "D" / "capture.bin", tmp_path / "off.tum", "--self-cal", "off") == 0
    assert np.abs(read_tum(tmp_path / "off.tum").xy_mm - daemon.xy_mm).max() > 1e-3


def test_a_frame_cut_by_the_end_of_the_link_stays_cut_when_a_session_is_appended(tmp_path):
    # the live decoder never saw the last frame's delimiter, so it never had that read; an
    # appended session's MARK (0x00 first) must not complete it in the file
    from mousepose.io.capture import CaptureWriter
    from mousepose.protocol import encode_frame

    def sample(seq):
        return encode_frame(MsgType.SAMPLE, {"seq": seq, "t_us": 1000 * (seq + 1), "n": 1, "sensors": [
            {"status": 1, "x_counts": seq, "y_counts": 0, "quality": 100}]})

    cap = tmp_path / "capture.bin"
    with CaptureWriter(cap) as w:
        w.write(sample(0) + sample(1))
        w.write(sample(2)[:-1])            # the link ends before the delimiter
    with CaptureWriter(cap, append=True) as w:
        w.write(sample(0))
    batch = decode_samples(cap.read_bytes())
    assert list(batch.seq) == [0, 1, 0]
    assert place_frames(batch).session.tolist() == [0, 0, 1]


def test_a_frame_cut_by_a_reconnect_is_not_completed_by_the_next_links_bytes(tmp_path):
    # S11.1 (1.4, review 18's M2): a reconnect within a session; the old link ended after a
    # whole frame's bytes but before its delimiter, so the live decoder never had that read.
    # Glued to the new link's first frame, S2.8 would recover it in the file
    from mousepose.io.capture import CaptureWriter
    from mousepose.protocol import encode_frame

    def sample(seq):
        return encode_frame(MsgType.SAMPLE, {"seq": seq, "t_us": 1000 * (seq + 1), "n": 1, "sensors": [
            {"status": 1, "x_counts": seq, "y_counts": 0, "quality": 100}]})

    def capture(reconnect: bool) -> list[int]:
        cap = tmp_path / f"capture{reconnect}.bin"
        with CaptureWriter(cap) as w:
            w.write(sample(0) + sample(1))
            w.write(sample(2)[:-1])           # the link ends before the delimiter
            if reconnect:
                w.new_link()
            w.write(sample(3))                 # the new link joins at a frame start
        return list(decode_samples(cap.read_bytes()).seq)

    assert capture(reconnect=True) == [0, 1, 3]
    assert capture(reconnect=False) == [0, 1, 2, 3]   # what the glue would have recovered


def test_replay_across_a_reconnect_gives_the_daemons_own_trajectory(tmp_path):
    # S11.1 (1.4, review 18's M2): a link lost and opened again within one run continues its
    # session: the stream rules carry on across it live and in the replay alike
    url = (f"sim://inverted_l?rig=paper3&speed=fast&end=still&outage=2.0-2.6"
           f"&session=reconnect-replay&gt={tmp_path / 'gt.tum'}")
    out = tmp_path / "D"
    assert main(["run", "--port", url, "--rig", "paper3", "--out", str(out), "--frames", "6000",
                 "--quiet"]) == 0
    capture = out / "capture.bin"
    assert _replay(capture, tmp_path / "r.tum") == 0

    daemon, replay = read_tum(out / "pose.tum"), read_tum(tmp_path / "r.tum")
    _assert_same_trajectory(daemon, replay)
    place = place_frames(decode_samples(capture.read_bytes()))
    assert place.lost.sum() > 100 and place.reboot.sum() == 0   # the outage, and no boot
    assert len(set(place.session.tolist())) == 1                 # one session across it
