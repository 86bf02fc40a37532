"""Talking to a mousepose device over any pySerial URL: open, command, handshake, stream.

``open_port`` turns the ways opening a port can fail into one clear ``UserError`` each.
``DeviceLink`` owns the decoder for what the device sends and numbers the commands it sends
(protocol/spec.md S8: a tag per command, echoed in ACK/NAK).
"""

from __future__ import annotations

import errno
import os
import select
import time
from collections import deque
from collections.abc import Callable

import serial
from cobs import cobs
try:
    from serial import serialposix
except ImportError:     # pragma: no cover - not a POSIX system: pySerial's read everywhere
    serialposix = None
from serial.urlhandler import protocol_socket

from ..errors import UserError
from ..protocol import (
    VERSION_MAJOR,
    Event,
    MsgType,
    NakReason,
    SampleRun,
    Status,
    StreamDecoder,
    encode_frame,
)

DEFAULT_BAUD = 1_000_000
serial.protocol_handler_packages.append("mousepose.vrig")  # sim://, the virtual rig


class PortError(UserError):
    """The port cannot be opened or used."""


class DeviceError(UserError):
    """The device does not answer like a mousepose device."""


class LinkLost(Exception):
    """The port went away while streaming (unplugged, device reset the USB bridge)."""


def open_port(url: str, baud: int = DEFAULT_BAUD, timeout: float = 0.05) -> serial.SerialBase:
    """Open a tty path or pySerial URL (``socket://``, ``loop://``, ``sim://``...)."""
    try:
        # exclusive: a second program on the same tty fails here instead of sharing bytes.
        port = serial.serial_for_url(url, baudrate=baud, timeout=timeout, write_timeout=1.0,
                                     exclusive=True)
    except serial.SerialException as exc:
        raise PortError(_explain(url, exc)) from None
    except (OSError, ValueError) as exc:
        raise PortError(f"{url}: {exc}") from None
    # open by now: what arrives from here on is kept for the reader (conformance's
    # S6.2.1.boot_info judges a boot that began after it by host time)
    port.mp_opened_s = time.monotonic()
    return port


def _explain(url: str, exc: serial.SerialException) -> str:
    err = exc.args[0] if exc.args and isinstance(exc.args[0], int) else getattr(exc, "errno", None)
    text = str(exc)
    if err == errno.ENOENT or "No such file" in text or "could not open port" in text and \
            "[Errno 2]" in text:
        return f"no such port: {url} (is the device plugged in? try `ls /dev/ttyACM*`)"
    if err == errno.EACCES or "Permission denied" in text or "[Errno 13]" in text:
        return (f"permission denied: {url} (add yourself to the 'dialout' group, "
                "then log in again)")
    if err in (errno.EBUSY, errno.EAGAIN) or "busy" in text.lower() or \
            "Could not exclusively lock" in text:
        return f"port busy: {url} (another program has it open)"
    if "unknown URL scheme" in text or "invalid URL" in text.lower():
        return f"{url}: {text}"
    return f"cannot open {url}: {text}"


class DeviceLink:
    """A session with one device: decode what arrives, send numbered commands.

    ``on_bytes`` (if given) sees every received chunk first: the daemon's raw capture.
    Events that arrive while waiting for a command's answer are queued, not lost; ``poll``
    returns them first.
    """

    def __init__(self, port: serial.SerialBase, on_bytes: Callable[[bytes], None] | None = None,
                 n: int | None = None):
        self.port = port
        # n: the sensor count the host is configured for (S6.1.5: a SAMPLE of another n is
        # flagged other_n); None: the first decoded SAMPLE's
        self.decoder = StreamDecoder(n)
        self.on_bytes = on_bytes
        self._tag = 0
        self._pending: deque[Event] = deque()
        self.info: dict | None = None
        self.peer_major: int | None = None  # major version seen in BAD_VERSION frames
        self.samples_seen = 0               # SAMPLEs decoded: the device is talking
        # a tty opened by pySerial (not a URL handler, not a test's wrapper): read its fd
        self._posix = (serialposix is not None and isinstance(getattr(port, "fd", None), int)
                       and type(port).read is serialposix.Serial.read)
        # pySerial's socket:// says 1 byte waiting whenever any does: its read would then
        # take one byte per call (a frame of 43 bytes in 43 select + recv calls), which at
        # 1000 SAMPLEs/s of 3 sensors is more than a loaded host keeps up with (device 9's
        # F5: a backlog of 0.4 s, the device blamed for it). Read the socket itself
        self._socket_port = isinstance(port, protocol_socket.Serial)

    # -- receiving ----------------------------------------------------------------------

    def _read(self) -> bytes:
        try:
            if self._posix:
                data = self._read_fd()
            elif self._socket_port:
                data = self._read_socket()
            else:
                n = self.port.in_waiting
                data = self.port.read(max(1, min(n, 65536)))
        except (serial.SerialException, OSError) as exc:
            raise LinkLost(str(exc)) from None
        if data and self.on_bytes is not None:
            self.on_bytes(data)
        return data

    def _read_fd(self) -> bytes:
        """What a tty has, read from its descriptor: pySerial's ``read`` (the same wait, at
        most the port's timeout for a first byte; the same error when a readable port gives
        nothing: it is gone) without its Python loop, which costs the daemon, reading every
        20 ms, 2.7 % of a core of this machine's 3.4 % for the read alone."""
        fd = self.port.fd
        if fd is None:
            raise serial.PortNotOpenError()
        try:
            data = os.read(fd, 65536)    # a raw tty (VMIN 0) with nothing to read gives b""
        except BlockingIOError:
            data = b""
        if data:
            return data
        if not select.select([fd], [], [], self.port.timeout)[0]:
            return b""
        try:
            data = os.read(fd, 65536)
        except BlockingIOError:
            return b""
        if not data:
            raise serial.SerialException("device reports readiness to read but returned no "
                                         "data (device disconnected or multiple access on port?)")
        return data

    def _read_socket(self) -> bytes:
        """What a ``socket://`` port has, in one ``recv`` (waits at most the port's timeout
        for a first byte, as pySerial's ``read`` does; the same error when the peer closed)."""
        sock = self._socket()
        if sock is None:
            raise serial.PortNotOpenError()
        if not select.select([sock], [], [], self.port.timeout)[0]:
            return b""
        try:
            data = sock.recv(65536)
        except BlockingIOError:
            return b""
        if not data:
            raise serial.SerialException("socket disconnected")
        return data

    def _socket(self):
        """A ``socket://`` port's socket (None: another kind of port, or not open): pySerial
        keeps it in a private attribute, read here only."""
        return getattr(self.port, "_socket", None) if self._socket_port else None

    def waiting(self) -> bool:
        """Whether decoded events or received bytes wait to be read."""
        if self._pending:
            return True
        try:
            sock = self._socket()
            if sock is not None:
                return bool(select.select([sock], [], [], 0)[0])
            return self.port.in_waiting > 0
        except (serial.SerialException, OSError):
            return False

    def poll(self, runs: bool = False) -> list:
        """Events decoded from what the port has now (waits at most the port's timeout);
        ``runs``: consecutive SAMPLEs as ``SampleRun``s (``StreamDecoder.feed_runs``)."""
        if self._pending:
            out = list(self._pending)
            self._pending.clear()
            return out
        data = self._read()
        events = self.decoder.feed_runs(data) if runs else self.decoder.feed(data)
        for e in events:
            self._note(e)
        return events

    def _note(self, e: "Event | SampleRun") -> None:
        if type(e) is SampleRun:
            self.samples_seen += len(e)
            return
        if e.ok and e.type is MsgType.SAMPLE:
            self.samples_seen += 1
        if e.ok and e.type is MsgType.INFO:
            self.info = e.fields
        elif e.status is Status.BAD_VERSION:
            try:
                self.peer_major = cobs.decode(e.raw)[0] >> 4
            except cobs.DecodeError:  # pragma: no cover - it decoded once already
                pass

    # -- commands -----------------------------------------------------------------------

    def next_tag(self) -> int:
        """The tag for the next command (1..255, wrapping); hand-built frames take theirs here
        too, so no two commands in flight share one."""
        self._tag = self._tag % 255 + 1
        return self._tag

    def send(self, mtype: MsgType, **args) -> int:
        """Send one command; returns its tag."""
        self.next_tag()
        try:
            self.port.write(encode_frame(mtype, {"tag": self._tag, **args}))
            self.port.flush()
        except (serial.SerialException, OSError) as exc:
            raise LinkLost(str(exc)) from None
        return self._tag

    def command(self, mtype: MsgType, timeout: float = 1.0, **args) -> Event:
        """Send a command and wait for its ACK or NAK; returns that event.

        Everything else that arrives meanwhile is kept for ``poll``.
        """
        tag = self.send(mtype, **args)
        return self._wait(lambda e: e.type in (MsgType.ACK, MsgType.NAK) and e.fields["tag"] == tag,
                          timeout, f"no answer to {mtype.name} within {timeout:g} s")

    def _wait(self, match, timeout: float, error: str) -> Event:
        """The first OK event (queued or new) that ``match``es; everything else stays queued
        for ``poll``, in order, including what arrived in the same read after the match."""
        deadline = time.monotonic() + timeout
        kept: list[Event] = []
        found = None
        queued = list(self._pending)
        self._pending.clear()
        try:
            for i, e in enumerate(queued):
                if e.ok and match(e):
                    kept += queued[i + 1:]
                    return e
                kept.append(e)
            while time.monotonic() < deadline:
                for e in self.decoder.feed(self._read()):
                    self._note(e)
                    if found is None and e.ok and match(e):
                        found = e
                    else:
                        kept.append(e)
                if found is not None:
                    return found
        finally:
            self._pending.extend(kept)
        raise DeviceError(error)

    def expect(self, mtype: MsgType, timeout: float = 1.0) -> Event:
        """Wait for the next message of ``mtype`` (keeping the others for ``poll``)."""
        return self._wait(lambda e: e.type is mtype, timeout, f"no {mtype.name} within {timeout:g} s")

    def handshake(self, timeout: float = 3.0, attempts: int = 3) -> dict:
        """GET_INFO until INFO arrives; refuse a device of another major version.

        An attempt during which the device streamed SAMPLEs does not count (up to
        ``attempts`` more): the device is there, our command or its answer was lost, e.g. on
        a line that came back after a cut. Failing then would close the port and throw away
        the frames queued meanwhile (a soak's reconnect lost 0.3 s of stream so)."""
        tries = streaming = 0
        while tries < attempts:
            seen = self.samples_seen
            try:
                ack = self.command(MsgType.GET_INFO, timeout=timeout / attempts)
            except DeviceError:
                if self.peer_major is not None and self.peer_major != VERSION_MAJOR:
                    break
                if self.samples_seen > seen and streaming < attempts:
                    streaming += 1
                else:
                    tries += 1
                continue
            if ack.type is MsgType.NAK:
                raise DeviceError(
                    f"device refused GET_INFO: {NakReason(ack.fields['reason']).name}")
            info = self.expect(MsgType.INFO, timeout=timeout / attempts)
            self.info = info.fields
            return info.fields
        if self.peer_major is not None and self.peer_major != VERSION_MAJOR:
            raise DeviceError(
                f"device speaks protocol version {self.peer_major}.x; this host speaks "
                f"{VERSION_MAJOR}.x: update the firmware (`mousepose flash`) or the host")
        raise DeviceError("no INFO from the device: is it a mousepose device, at this baud rate?")

    def configure(self, frame_hz: int | None = None, cpi: int | None = None) -> None:
        """Apply settings; a NAK is one clear error naming the setting."""
        for mtype, key, value in ((MsgType.SET_FRAME_RATE, "frame_hz", frame_hz),
                                  (MsgType.SET_CPI, "cpi", cpi)):
            if value is None:
                continue
            ans = self.command(mtype, **{key: value})
            if ans.type is MsgType.NAK:
                raise DeviceError(f"device refused {key} = {value}: "
                                  f"{NakReason(ans.fields['reason']).name}")
            if self.info is not None:
                self.info[key] = ans.fields["value"]
