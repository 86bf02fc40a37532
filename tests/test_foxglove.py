"""The Foxglove live view: a WebSocket client (Foxglove's protocol, decoded here by hand: the
frame header and the protobuf wire format) subscribes to the daemon's pose and status."""

import asyncio
import json
import socket
import struct
import subprocess
import sys

import numpy as np
import websockets


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _protobuf(data: bytes) -> dict:
    """Field number -> values of one protobuf message (varints, doubles, nested bytes)."""
    out, i = {}, 0
    while i < len(data):
        key, i = _varint(data, i)
        field, wire = key >> 3, key & 7
        if wire == 0:
            value, i = _varint(data, i)
        elif wire == 1:
            value, i = struct.unpack_from("<d", data, i)[0], i + 8
        elif wire == 2:
            n, i = _varint(data, i)
            value, i = data[i:i + n], i + n
        else:
            raise AssertionError(f"unexpected wire type {wire}")
        out.setdefault(field, []).append(value)
    return out


def _varint(data: bytes, i: int):
    shift = value = 0
    while True:
        b = data[i]
        i += 1
        value |= (b & 0x7F) << shift
        shift += 7
        if not b & 0x80:
            return value, i


async def _collect(port: int, n_pose: int):
    for _ in range(600):   # bounded wait for the daemon to start serving
        try:
            ws = await websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"])
            break
        except OSError:
            await asyncio.sleep(0.1)
    async with ws:
        chans = {}
        while "/mousepose/status" not in chans or "/mousepose/pose" not in chans:
            m = json.loads(await asyncio.wait_for(ws.recv(), 60))
            if m["op"] == "advertise":
                chans.update({c["topic"]: c for c in m["channels"]})
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": 1, "channelId": chans["/mousepose/pose"]["id"]},
            {"id": 2, "channelId": chans["/mousepose/status"]["id"]}]}))
        poses, status = [], []
        while len(poses) < n_pose or not status:
            m = await asyncio.wait_for(ws.recv(), 60)
            if isinstance(m, bytes) and m[0] == 1:    # messageData
                _, sub, log_time = struct.unpack_from("<BIQ", m)
                (poses if sub == 1 else status).append((log_time, m[13:]))
        return chans, poses, status


def _x(pose: dict) -> float:
    # proto3 leaves out fields at their default: no position, or no x, means 0
    position = _protobuf(pose[1][0]) if 1 in pose else {}
    return position.get(1, [0.0])[0]


def test_a_websocket_client_gets_pose_and_status_at_the_publish_rate(tmp_path):
    port = _free_port()
    daemon = subprocess.Popen(
        [sys.executable, "-m", "mousepose", "run", "--port",
         "sim://straight?rig=paper3&speed=live&length_mm=300&end=close", "--rig", "paper3",
         "--foxglove", str(port), "--no-reconnect", "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        chans, poses, status = asyncio.run(_collect(port, 60))
        listening = open("/proc/net/tcp").read()
    finally:
        daemon.kill()
        daemon.wait(timeout=30)

    assert chans["/mousepose/pose"]["schemaName"] == "foxglove.PoseInFrame"
    assert f"0100007F:{port:04X}" in listening          # bound to 127.0.0.1 only
    assert f"00000000:{port:04X}" not in listening
    t = np.array([lt for lt, _ in poses])
    assert np.all(np.diff(t) > 0)
    assert abs(np.median(np.diff(t)) * 1e-9 - 0.02) < 0.002   # 50 Hz, decimated in device time
    msgs = [_protobuf(p) for _, p in poses]
    assert {m[2][0] for m in msgs} == {b"odom"}               # frame_id
    x = [_x(_protobuf(m[3][0])) for m in msgs]               # pose.position.x
    assert np.all(np.diff(x) > -1e-4) and x[-1] > 0.0         # moving forward
    st = json.loads(status[0][1])
    assert [s["state"] for s in st["sensors"]] == ["ok"] * 3 and "frames" in st["link"]
