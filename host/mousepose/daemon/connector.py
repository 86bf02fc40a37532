"""Getting a link to the device and getting it back: open, handshake, check, configure; retry
with backoff when a reconnect fails."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from ..device.link import DEFAULT_BAUD, DeviceError, DeviceLink, LinkLost, PortError, open_port
from ..errors import UserError

BACKOFF_FIRST_S = 0.2
BACKOFF_MAX_S = 5.0


@dataclass(frozen=True)
class LinkSettings:
    port: str
    n_sensors: int                 # what the rig file describes: the device must read as many
    baud: int = DEFAULT_BAUD
    frame_hz: int | None = None    # ask the device for these (None: keep the device's)
    cpi: int | None = None


class Connector:
    def __init__(self, settings: LinkSettings, on_bytes: Callable[[bytes], None] | None = None,
                 log: Callable[[str], None] = print,
                 should_stop: Callable[[], bool] = lambda: False):
        self.settings = settings
        self.on_bytes = on_bytes
        self.log = log
        self.should_stop = should_stop

    def open(self) -> DeviceLink:
        """One attempt: a configured link, or PortError / DeviceError / LinkLost."""
        s = self.settings
        port = open_port(s.port, s.baud)
        try:
            link = DeviceLink(port, on_bytes=self.on_bytes, n=s.n_sensors)
            info = link.handshake()
            if info["n"] != s.n_sensors:
                raise DeviceError(f"the device reads {info['n']} sensors but the rig file "
                                  f"describes {s.n_sensors}")
            link.configure(s.frame_hz, s.cpi)
        except BaseException:
            port.close()
            raise
        self.log(describe(s.port, link.info))
        return link

    def connect(self, first: bool, reconnect: bool = True) -> DeviceLink | None:
        """A link; the first attempt (or any, without ``reconnect``) fails with one UserError,
        later ones retry with a doubling delay until they succeed or ``should_stop``."""
        delay = BACKOFF_FIRST_S
        while not self.should_stop():
            try:
                return self.open()
            except (PortError, DeviceError, LinkLost) as exc:
                if first or not reconnect:
                    raise UserError(str(exc)) from None
                self.log(f"reconnect failed ({exc}); retrying in {delay:.1f} s")
                time.sleep(delay)
                delay = min(delay * 2, BACKOFF_MAX_S)
        return None


def describe(port: str, info: dict) -> str:
    """The 'connected' line: firmware, sensors, rates and product ids, from INFO."""
    return (f"connected: {port}, firmware {info['fw_major']}.{info['fw_minor']}."
            f"{info['fw_patch']}, {info['n']} sensors, tick {info['tick_hz']} Hz, frames "
            f"{info['frame_hz']} Hz, cpi {info['cpi']}, product ids "
            + " ".join(f"{s['product_id1']:02x}{s['product_id2']:02x}" for s in info["sensors"]))
