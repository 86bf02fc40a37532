"""Live view in Foxglove (`mousepose run --foxglove`): a Foxglove SDK WebSocket server, bound to
127.0.0.1 unless told otherwise, serving what the daemon knows as it publishes:

| topic | schema | what |
|---|---|---|
| `/mousepose/pose` | foxglove.PoseInFrame | the robot's pose in the odom frame |
| `/mousepose/sensors` | foxglove.PosesInFrame | every sensor's pose in the odom frame (its track) |
| `/tf` | foxglove.FrameTransforms | odom -> base_link and base_link -> mouse_i |
| `/mousepose/status` | JSON | per-sensor health and reason, the link's figures, the clock |

Open Foxglove, "Open connection", ws://127.0.0.1:8765, and load `tools/foxglove-layout.json`.
"""

from __future__ import annotations

import math

import numpy as np

DEFAULT_PORT = 8765


def _ts(stamp_ns: int):
    from foxglove.messages import Timestamp

    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return Timestamp(sec, nsec)


def _quat(yaw: float):
    from foxglove.messages import Quaternion

    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def _pose(x: float, y: float, yaw: float):
    from foxglove.messages import Pose, Vector3

    return Pose(position=Vector3(x=x, y=y, z=0.0), orientation=_quat(yaw))


class FoxgloveView:
    def __init__(self, rig, names, port: int = DEFAULT_PORT, host: str = "127.0.0.1"):
        import foxglove
        from foxglove.channels import FrameTransformsChannel, PoseInFrameChannel, PosesInFrameChannel

        self.rig, self.names = rig, names
        self.server = foxglove.start_server(name="mousepose", host=host, port=port)
        self.port = self.server.port
        self._pose = PoseInFrameChannel("/mousepose/pose")
        self._sensors = PosesInFrameChannel("/mousepose/sensors")
        self._tf = FrameTransformsChannel("/tf")
        self._status = foxglove.Channel("/mousepose/status", message_encoding="json")
        self._mount = [(float(x) / 1000, float(y) / 1000, float(a))
                       for (x, y), a in zip(rig.positions_mm, rig.angles_rad)]

    def odometry(self, stamp_ns: int, row) -> None:
        from foxglove.messages import FrameTransform, FrameTransforms, PoseInFrame, PosesInFrame, Vector3

        x_m, y_m, yaw = row.x_m, row.y_m, row.yaw_rad
        ts, n = _ts(stamp_ns), self.names
        self._pose.log(PoseInFrame(timestamp=ts, frame_id=n.frame_id, pose=_pose(x_m, y_m, yaw)),
                       log_time=stamp_ns)
        c, s = math.cos(yaw), math.sin(yaw)
        sensors = [_pose(x_m + c * sx - s * sy, y_m + s * sx + c * sy, yaw + a)
                   for sx, sy, a in self._mount]
        self._sensors.log(PosesInFrame(timestamp=ts, frame_id=n.frame_id, poses=sensors),
                          log_time=stamp_ns)
        tfs = [FrameTransform(timestamp=ts, parent_frame_id=n.frame_id,
                              child_frame_id=n.child_frame_id,
                              translation=Vector3(x=x_m, y=y_m, z=0.0), rotation=_quat(yaw))]
        tfs += [FrameTransform(timestamp=ts, parent_frame_id=n.child_frame_id,
                               child_frame_id=n.sensor_frame(i),
                               translation=Vector3(x=sx, y=sy, z=0.0), rotation=_quat(a))
                for i, (sx, sy, a) in enumerate(self._mount)]
        self._tf.log(FrameTransforms(transforms=tfs), log_time=stamp_ns)

    def status(self, stamp_ns: int, health, info, link: dict, clock: dict) -> None:
        self._status.log({
            "stamp_ns": int(stamp_ns),
            "sensors": [{"sensor": i, "state": t.state.name.lower(), "reason": t.reason,
                         "quality": int(t.quality), "reinits": int(t.reinits)}
                        for i, t in enumerate(health.sensors)],
            "link": {k: (v.item() if isinstance(v, np.generic) else v) for k, v in link.items()},
            "clock": clock}, log_time=stamp_ns)

    def close(self) -> None:
        self.server.stop()
