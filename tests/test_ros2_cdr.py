"""Our DDS structs serialise to the bytes ROS 2 puts on the wire: every message type we publish,
serialised by us (Cyclone DDS IDL) and by rosbags' ROS 2 typestores (Humble and Jazzy), for
random contents."""

import dataclasses

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from rosbags.typesys import Stores, get_typestore

from mousepose.ros2 import convert
from mousepose.ros2.bag import ROS_TYPES
from mousepose.ros2.cdr import OdomPacker

STORES = {"humble": get_typestore(Stores.ROS2_HUMBLE), "jazzy": get_typestore(Stores.ROS2_JAZZY)}


def _to_rosbags(obj, typename, store):
    """The rosbags message with the same contents as our struct ``obj`` of ``typename``."""
    cls = store.types[typename]
    fields = store.fielddefs[typename][1]
    kwargs = {}
    for name, desc in fields:
        value = getattr(obj, name)
        kind, spec = desc
        if kind == 2:   # a nested message
            kwargs[name] = _to_rosbags(value, spec[0] if isinstance(spec, tuple) else spec, store)
        elif kind in (3, 4):   # array / sequence
            inner = spec[0]
            if inner[0] == 2:
                kwargs[name] = [_to_rosbags(v, inner[1], store) for v in value]
            elif inner[1] == "string":
                kwargs[name] = list(value)
            else:
                kwargs[name] = np.array(value, dtype=np.float64 if inner[1] == "float64" else None)
        else:
            kwargs[name] = value
    return cls(**kwargs)


finite = st.floats(-1e6, 1e6, allow_nan=False)
text = st.text(st.characters(min_codepoint=32, max_codepoint=126), max_size=20)
cov3 = st.lists(finite, min_size=9, max_size=9).map(lambda v: np.array(v).reshape(3, 3))


def _odom(stamp_ns, x, y, yaw, vx, vy, wz, pc, tc, frame, child):
    s = convert.OdomSample(stamp_ns=stamp_ns, x_m=x, y_m=y, yaw_rad=yaw, vx_mps=vx, vy_mps=vy,
                           wz_radps=wz, pose_cov=pc, twist_cov=tc)
    return {"/odom": convert.odometry(s, frame, child), "/tf": convert.odom_tf(s, frame, child)}, s


@settings(max_examples=40, deadline=None)
@given(st.integers(0, (2**31 - 1) * 10**9), finite, finite, st.floats(-10, 10), finite, finite, finite, cov3,
       cov3, text.filter(bool), text.filter(bool),
       st.lists(st.tuples(finite, finite, st.floats(-4, 4)), max_size=8),
       st.lists(st.tuples(st.integers(0, 3), text, text, st.dictionaries(text, text, max_size=4)),
                max_size=5))
def test_every_published_type_serialises_like_ros2(stamp_ns, x, y, yaw, vx, vy, wz, pc, tc,
                                                   frame, child, sensors, diags):
    msgs, sample = _odom(stamp_ns, x, y, yaw, vx, vy, wz, pc, tc, frame, child)
    # what the daemon publishes at the publish rate: packed straight to CDR (ros2.cdr)
    packer = OdomPacker(frame, child)
    assert packer.odometry(sample) == msgs["/odom"].serialize()
    assert packer.odom_tf(sample) == msgs["/tf"].serialize()
    msgs["/tf_static"] = convert.static_tf(stamp_ns, sensors, parent=child, prefix="m")
    msgs["/diagnostics"] = convert.diagnostics(stamp_ns, [
        convert.SensorDiagnostic(name=n, level=lv, message=m, values=v) for lv, n, m, v in diags])
    msgs["/imu"] = convert.imu(stamp_ns, child, wz, abs(tc[2, 2]))   # a device with a gyro

    for role, ours in msgs.items():
        for name, store in STORES.items():
            theirs = _to_rosbags(ours, ROS_TYPES[role], store)
            assert ours.serialize() == bytes(store.serialize_cdr(theirs, ROS_TYPES[role])), (role, name)


def test_the_cross_check_covers_every_role_we_publish():
    assert set(ROS_TYPES) == {"/odom", "/tf", "/tf_static", "/diagnostics", "/imu"}
    assert all(dataclasses.is_dataclass(STORES["jazzy"].types[t]) for t in ROS_TYPES.values())
