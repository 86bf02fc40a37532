"""The session timeline, without a port: one time axis over links and device boots."""

from mousepose.daemon.timeline import SessionTimeline, arrival_estimates


def _feed(tl, seqs, t0_us=0, host0_s=100.0, lost=0):
    ticks = []
    for k, seq in enumerate(seqs):
        t_us = t0_us + k * 1000
        rebooted = tl.is_reboot(t_us, seq, restart=False)
        ticks.append((tl.sample(t_us, seq, lost if k == 0 else 0, host0_s + k * 1e-3, rebooted),
                      rebooted))
    return ticks


def test_session_time_is_device_time_while_the_device_keeps_running():
    tl = SessionTimeline()

    ticks = _feed(tl, range(5000, 5010), t0_us=7_000_000)

    assert [t.session_us for t, _ in ticks] == [7_000_000 + k * 1000 for k in range(10)]
    assert not any(r for _, r in ticks)


def test_a_reboot_continues_session_time_by_the_host_measured_gap():
    tl = SessionTimeline()
    before = _feed(tl, range(3000, 3010), t0_us=5_000_000, host0_s=100.0)
    tl.device_info()                      # the boot INFO arrives first

    # the device is back 0.5 s (host clock) after its last frame, its clock restarted
    after = _feed(tl, range(0, 3), t0_us=1_000, host0_s=100.009 + 0.5)

    assert after[0][1] is True and not any(r for _, r in after[1:])
    gap_us = after[0][0].session_us - before[-1][0].session_us
    assert abs(gap_us - 500_000) <= 1
    assert [t.session_us - after[0][0].session_us for t, _ in after] == [0, 1000, 2000]


def test_a_clock_step_back_is_a_reboot_whatever_the_seq():
    tl = SessionTimeline()
    _feed(tl, range(5000, 5010), t0_us=5_000_000)

    # S6.2.4 (1.4): a decoded frame's clock never goes back within a boot; 1.3's guard (an
    # old sequence number meant line damage) missed reboots whose BOOT INFO was damaged
    assert tl.is_reboot(4_000_000, 5011, restart=False) is True
    assert tl.is_reboot(4_000_000, 3, restart=False) is True
    # forward, and across the 2^32 wrap: the same boot
    assert tl.is_reboot(5_010_000, 5010, restart=False) is False


def test_more_samples_than_ticks_is_a_reboot():
    from mousepose.protocol.samples import is_reboot

    # S6.2.4 (b): seq went back to 3 from 65000 (through the wrap: 539 SAMPLEs) in 10 ms of
    # device time, which holds 10 ticks
    assert is_reboot(5_000_000, 5_010_000, 3, False, False, last_seq=65000, tick_us=1000) is True
    # a seq that jumps forward is a loss (or a broken device), not a boot
    assert is_reboot(5_000_000, 5_010_000, 200, False, False, last_seq=0, tick_us=1000) is False
    # lost SAMPLEs and a seq wrap: 70 s, seq moved 70000 - 65536
    assert is_reboot(5_000_000, 75_000_000, 4464, False, False, last_seq=0,
                     tick_us=1000) is False


def test_a_new_link_counts_the_frames_the_device_sent_meanwhile():
    tl = SessionTimeline()
    _feed(tl, range(100, 110))

    tl.new_link()
    tick = tl.sample(500_000, 250, 0, 101.0, rebooted=False)
    again = tl.sample(501_000, 251, 0, 101.001, rebooted=False)

    assert tick.lost == 250 - 109 - 1
    assert again.lost == 0


def test_sequence_numbers_wrap_across_a_reconnect():
    tl = SessionTimeline()
    _feed(tl, [65534, 65535])

    tl.new_link()
    tick = tl.sample(10_000, 3, 0, 101.0, rebooted=False)

    assert tick.lost == 3   # 0, 1 and 2 went by while nobody listened


def test_device_time_is_unwrapped_across_the_32_bit_wrap():
    tl = SessionTimeline()
    t0 = 2**32 - 2000

    ticks = [tl.sample((t0 + k * 1000) % 2**32, 10 + k, 0, 1.0 + k * 1e-3, rebooted=False)
             for k in range(5)]

    assert [t.dev_us for t in ticks] == [t0 + k * 1000 for k in range(5)]
    assert [t.session_us for t in ticks] == [t0 + k * 1000 for k in range(5)]


def test_a_reboot_is_placed_by_when_its_first_frame_arrived_not_when_it_was_polled():
    # Fixture: the old boot's last frame was the newest of its poll at 100.000 s; the new
    # boot's first frames (its clock 5..24 ms) came in the next poll, 20 ms later, so the
    # first of them arrived ~19 ms before that poll read it
    tl = SessionTimeline()
    old = [4_998_000, 4_999_000, 5_000_000]
    for seq, (t, arrived) in enumerate(zip(old, arrival_estimates(old, 100.000)), 3000):
        last = tl.sample(t, seq, 0, arrived, tl.is_reboot(t, seq, False))
    tl.device_info()
    new = [5_000 + k * 1000 for k in range(20)]

    # Act
    ticks = []
    for seq, (t, arrived) in enumerate(zip(new, arrival_estimates(new, 100.024))):
        ticks.append(tl.sample(t, seq, 0, arrived, tl.is_reboot(t, seq, False)))

    # Assert: the gap is the new boot's 5 ms clock plus what the host saw (~0), not 24 ms
    gap_us = ticks[0].session_us - last.session_us
    assert 5_000 <= gap_us <= 6_000
    assert [t.session_us - ticks[0].session_us for t in ticks] == [k * 1000 for k in range(20)]


def test_old_and_new_boot_in_one_poll_take_the_new_boots_own_clock():
    # an INFO (None) between the old boot's last frame and the new boot's first
    got = arrival_estimates([7_000_000, None, 3_000, 4_000], 50.0)

    assert got == [50.0 - 0.001, 50.0 - 0.001, 50.0 - 0.001, 50.0]
