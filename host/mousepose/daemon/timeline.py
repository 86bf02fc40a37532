"""The session timeline: one continuous time axis over links and device boots (pure; no port).

The device stamps each SAMPLE with its own 32-bit microsecond clock (S6.1.2), which wraps and
restarts at every boot. The daemon keeps one axis, *session time*: device time since the first
boot seen, carried across reboots by the host-measured gap, so the pose, the TUM and the
health monitor never see time jump back. It also tells a reboot (counts restart) from a new
link to a device that kept counting (the cumulative counts bridge the outage), and counts the
frames lost across a reconnect, which a new link's decoder cannot see.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..protocol.samples import SEQ_MOD, WRAP32, clock_wrapped, is_reboot


@dataclass(frozen=True)
class Tick:
    """Where one SAMPLE sits on the timeline."""

    session_us: int   # device time since the first boot seen, continuous across reboots
    dev_us: int       # the device clock of this boot, unwrapped across its 32-bit wrap
    lost: int         # frames lost just before this one (sequence gap, also across a reconnect)


class SessionTimeline:
    def __init__(self):
        self._wraps = 0
        self._last_raw_t_us: int | None = None
        self._last_seq: int | None = None
        self._last_session_us = 0
        self._last_mono_s: float | None = None
        self._base_us = 0              # session time = device time + this
        self._new_link = False
        self._expect_restart = False

    def new_link(self) -> None:
        """A (re)connection: the next SAMPLE's sequence gap is counted against the last one."""
        self._new_link = True
        self._expect_restart = False

    def device_info(self) -> None:
        """An unsolicited INFO arrived: the device (re)booted, or says so."""
        self._expect_restart = True

    def is_reboot(self, t_us: int, seq: int, restart: bool) -> bool:
        """Whether this SAMPLE (raw ``t_us``, ``seq``; ``restart``: the decoder saw seq
        restart) starts a new device boot. Call before ``sample``."""
        return is_reboot(self._last_raw_t_us, t_us, seq, self._expect_restart, restart)

    def sample(self, t_us: int, seq: int, lost_before: int, mono_s: float,
               rebooted: bool) -> Tick:
        """Place one SAMPLE, received at ``mono_s`` (a monotonic host clock: an NTP step must
        not move session time); ``rebooted`` as ``is_reboot`` said."""
        last = self._last_raw_t_us
        if rebooted:
            self._wraps = 0
        elif clock_wrapped(last, t_us):
            self._wraps += 1
        self._expect_restart = False
        self._last_raw_t_us = t_us
        dev_us = self._wraps * WRAP32 + t_us
        if rebooted:
            # session time stays continuous: the reboot took the host-measured gap
            gap_us = int((mono_s - self._last_mono_s) * 1e6) if self._last_mono_s is not None else 0
            # never less than the new boot's own clock: the device has been up that long (two
            # frames read in one batch would otherwise share a timestamp across the reboot)
            gap_us = max(gap_us, dev_us)
            self._base_us = self._last_session_us + gap_us - dev_us
        session_us = dev_us + self._base_us
        lost = lost_before
        if self._new_link and not rebooted and self._last_seq is not None:
            # a new link's decoder starts afresh: count what the device sent meanwhile
            lost = (seq - self._last_seq - 1) % SEQ_MOD
        self._new_link = False
        self._last_seq = seq
        self._last_session_us = session_us
        self._last_mono_s = mono_s
        return Tick(session_us=session_us, dev_us=dev_us, lost=lost)
