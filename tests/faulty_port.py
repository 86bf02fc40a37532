"""A fault-injecting proxy between a device port and the host, for conformance tests.

Wraps any pySerial-like port. Device -> host frames are decoded and re-encoded with one
deliberate protocol violation; host -> device bytes can be filtered. Each fault breaks one
clause of protocol/spec.md, so a test can check the suite fails exactly that clause.
"""

from __future__ import annotations

from cobs import cobs

from mousepose.protocol import MsgType, StreamDecoder, crc16


class FaultyPort:
    def __init__(self, inner, fault: str):
        self.inner = inner
        self.fault = fault
        self._dec = StreamDecoder()
        self._out = bytearray()
        self._host_dec = StreamDecoder()
        self._last_health_request = False

    # -- host -> device -----------------------------------------------------------------
    def write(self, data: bytes) -> int:
        events = self._host_dec.feed(data)
        if self.fault == "ignore_ping" and any(e.ok and e.type is MsgType.PING for e in events):
            return len(data)   # the device never sees a PING
        if any(e.ok and e.type is MsgType.GET_HEALTH for e in events):
            self._last_health_request = True
        return self.inner.write(data)

    # -- device -> host -----------------------------------------------------------------
    def _pump(self) -> None:
        data = self.inner.read(max(1, self.inner.in_waiting))
        for e in self._dec.feed(data):
            if not e.ok:
                self._out += e.raw + b"\x00"
                continue
            body = bytearray(cobs.decode(e.raw))
            if self.fault == "seq_skip" and e.type is MsgType.SAMPLE:
                seq = int.from_bytes(body[2:4], "little")
                seq = (seq + seq // 50) % 65536         # a seq number skipped every 50 frames
                body[2:4] = seq.to_bytes(2, "little")
                body[-2:] = crc16(bytes(body[:-2])).to_bytes(2, "little")
            if self.fault == "bad_crc_health" and e.type is MsgType.HEALTH:
                if not self._last_health_request:       # unsolicited HEALTH: corrupt its CRC
                    body[-1] ^= 0x01
                self._last_health_request = False
            self._out += cobs.encode(bytes(body)) + b"\x00"

    def read(self, n: int = 1) -> bytes:
        if not self._out:
            self._pump()
        out = bytes(self._out[:n])
        del self._out[:n]
        return out

    @property
    def in_waiting(self) -> int:
        return len(self._out) or self.inner.in_waiting

    def flush(self) -> None:
        self.inner.flush()

    def close(self) -> None:
        self.inner.close()

    @property
    def timeout(self):
        return self.inner.timeout
