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

import numpy as np

from ..protocol.boots import BootRule
from ..protocol.samples import SEQ_MOD, WRAP32, clock_wrapped


@dataclass(frozen=True)
class Tick:
    """Where one SAMPLE sits on the timeline."""

    session_us: int   # device time since the first boot seen, continuous across reboots
    dev_us: int       # the device clock of this boot, unwrapped across its 32-bit wrap
    lost: int         # frames lost just before this one (sequence gap, also across a reconnect)


def arrival_estimates(t_us: list[int | None], polled_s: float) -> list[float]:
    """When each event of one poll's batch arrived (host monotonic seconds), ``t_us`` the raw
    device time of each SAMPLE (None for other events), ``polled_s`` when the batch was read.

    The daemon reads every ``step_ms`` (20 ms), so the poll time overstates an early frame's
    arrival by up to that; a device streaming in real time sent the batch's older frames
    earlier by their device-time distance from the newest. That is what places a reboot: the
    host-measured gap across it is the new boot's first arrival minus the old boot's last, and
    with poll times it was long by the new frames' age in their batch (17 ms of session time
    lost per reboot in a soak, so the pose drifted off the ground truth's time axis). Across a
    restart of the device clock within the batch, the old boot's frames get the arrival of the
    first new one (gap 0: the timeline then takes the new boot's own clock). Non-SAMPLE events
    get the next SAMPLE's arrival.
    """
    out, arrival, later_t = [], polled_s, None
    for t in reversed(t_us):
        if t is not None:
            if later_t is not None and 0 <= later_t - t < WRAP32 // 2:
                arrival -= (later_t - t) * 1e-6
            later_t = t
        out.append(arrival)
    return out[::-1]


class SessionTimeline:
    def __init__(self):
        self._wraps = 0
        self._last_raw_t_us: int | None = None
        self._last_seq: int | None = None
        self._last_session_us = 0
        self._last_mono_s: float | None = None
        self._base_us = 0              # session time = device time + this
        self._new_link = False
        # S6.2.4 over every frame the daemon decoded, across links (a new link's decoder
        # starts afresh; this follows the device)
        self._boots = BootRule()

    def new_link(self) -> None:
        """A (re)connection: the next SAMPLE's sequence gap is counted against the last one."""
        self._new_link = True

    def device_info(self, fields: dict | None = None, version: int = 0x14) -> None:
        """A decoded INFO (S6.2.1; no ``fields``: a 1.4 BOOT INFO)."""
        self._boots.info({"info_kind": 0} if fields is None else fields, version)

    def other_frame(self, mtype: int, fields: dict | None = None) -> None:
        """Any other decoded frame but a SAMPLE or INFO, by its type and fields (S6.2.4)."""
        self._boots.other(mtype, fields)

    def is_reboot(self, t_us: int, seq: int, restart: bool) -> bool:
        """Whether this SAMPLE (raw ``t_us``, ``seq``; ``restart``: the decoder's S6.2.4)
        starts a new device boot: S6.2.4 on the frames since the last one, across links.
        Frames only, as a capture reader decides (S6.2.4: the reference daemon does not add
        the host-clock test, so a replay finds the same boots). Call before ``sample``."""
        return restart or self._boots.test(seq, t_us) is not None

    def sample(self, t_us: int, seq: int, lost_before: int, mono_s: float,
               rebooted: bool) -> Tick:
        """Place one SAMPLE, received at ``mono_s`` (a monotonic host clock: an NTP step must
        not move session time); ``rebooted`` as ``is_reboot`` said."""
        last = self._last_raw_t_us
        if rebooted:
            self._wraps = 0
        elif clock_wrapped(last, t_us):
            self._wraps += 1
        self._boots.advance(seq, t_us, rebooted)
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

    def sample_run(self, t_us: np.ndarray, seq: np.ndarray, mono_s: float) -> np.ndarray | None:
        """``sample`` for the K SAMPLEs of a ``SampleRun`` (consecutive sequence numbers, the
        last received at ``mono_s``) when none of them can start a boot, wrap the clock or
        follow a reconnect: their session times (K,) int64. None when the run is not that
        plain (the device clock not strictly increasing from the last SAMPLE, a new link, an
        INFO since the last SAMPLE): then place it frame by frame."""
        last = self._last_raw_t_us
        if last is None or self._new_link or self._boots.plain_prefix(seq, t_us) < t_us.size:
            return None
        self._boots.advance_run(seq, t_us)
        session = t_us + (self._wraps * WRAP32 + self._base_us)
        self._last_raw_t_us = int(t_us[-1])
        self._last_seq = int(seq[-1])
        self._last_session_us = int(session[-1])
        self._last_mono_s = mono_s
        return session
