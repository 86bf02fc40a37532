"""Rig files (TOML): load into ``mousepose.pose.Rig``, and write one back (calibration output).

Format (pose issue): top-level ``cpi`` and optional ``nonholonomic``; one ``[[sensor]]`` table
per sensor in wire order with ``x_mm``, ``y_mm``, ``angle_deg``, ``flip_y``, ``scale``,
``speed_scale_per_m_s`` (``angle_deg``, ``flip_y``, ``scale`` and ``speed_scale_per_m_s``
default to 0, false, 1 and 0; the last, k: the sensor reads ``scale (1 - k v)`` of its motion,
v its own floor speed in m/s over each read, see ``pose.rig.speed_corrected``). Mistakes raise
``RigFileError`` (a ``UserError``) naming the file and the problem.
"""

from __future__ import annotations

import json
import math
try:  # Python 3.11+; tomli is the same parser for 3.10 (ROS 2 Humble)
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib
from importlib import resources
from pathlib import Path

import numpy as np

from ..errors import UserError
from .atomic import write_atomic
from ..pose.rig import Imu, Rig, RigError
from ..protocol.messages import N_MAX, N_MIN
from ..validate import Number

_SENSOR_KEYS = {"x_mm": float, "y_mm": float, "angle_deg": float, "flip_y": bool, "scale": float,
                "speed_scale_per_m_s": float}
_REQUIRED = ("x_mm", "y_mm")
_TOP_KEYS = {"cpi", "nonholonomic", "sensor", "name", "health", "ros2", "imu"}
# Optional [health] table: the daemon's sensor-health thresholds (mousepose.health).
# Each key's domain; `mousepose run` takes the same names as options, with the same domains.
HEALTH_KEYS = {
    "quality_min": Number("IMAGE_QUALITY", 0, 255, integer=True),   # an 8-bit register
    "stale_ms": Number("ms", 0, 60_000, lo_open=True),
    "frozen_frames": Number("frames", 1, 10_000_000, integer=True),
    "hold_ms": Number("ms", 0, 60_000),
    # a sensor's floor speed above it is flagged too fast (default: the PAW3204 family's 28 in/s)
    "max_speed_m_s": Number("m/s", 0, 10, lo_open=True),
}


class RigFileError(UserError):
    """A rig file that cannot be read or does not describe a rig."""


def builtin_rig_path(name: str) -> Path:
    """Path of a rig shipped with the package (``paper3``, ``rect4``, ``ring8``)."""
    p = resources.files("mousepose") / "rigs" / f"{name}.toml"
    return Path(str(p))


def _num(path, where, key, value, kind):
    if kind is bool:
        if not isinstance(value, bool):
            raise RigFileError(f"{path}: {where}: {key} must be true or false, not {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise RigFileError(f"{path}: {where}: {key} must be a number, not {value!r}")
    if not math.isfinite(value):
        raise RigFileError(f"{path}: {where}: {key} must be finite")
    return float(value)


def parse_rig(data: dict, path: str = "<rig>") -> Rig:
    unknown = set(data) - _TOP_KEYS
    if unknown:
        raise RigFileError(f"{path}: unknown top-level key(s): {', '.join(sorted(unknown))}")
    if "cpi" not in data:
        raise RigFileError(f"{path}: missing top-level cpi (nominal counts per inch)")
    cpi = _num(path, "top level", "cpi", data["cpi"], float)
    if cpi <= 0:
        raise RigFileError(f"{path}: cpi must be positive, not {cpi:g}")
    nh = data.get("nonholonomic", False)
    if not isinstance(nh, bool):
        raise RigFileError(f"{path}: nonholonomic must be true or false, not {nh!r}")
    sensors = data.get("sensor")
    if not isinstance(sensors, list) or not sensors:
        raise RigFileError(f"{path}: no [[sensor]] tables (one per sensor, in wire order)")
    if not N_MIN <= len(sensors) <= N_MAX:   # before anything builds a firmware for it
        raise RigFileError(f"{path}: {len(sensors)} sensors; the firmware and protocol (S6.1) "
                           f"read {N_MIN}..{N_MAX}")
    vals = {k: [] for k in _SENSOR_KEYS}
    for i, s in enumerate(sensors):
        where = f"sensor {i}"
        if not isinstance(s, dict):
            raise RigFileError(f"{path}: {where} must be a [[sensor]] table")
        bad = set(s) - set(_SENSOR_KEYS)
        if bad:
            raise RigFileError(f"{path}: {where}: unknown key(s): {', '.join(sorted(bad))}")
        for k in _REQUIRED:
            if k not in s:
                raise RigFileError(f"{path}: {where}: missing {k}")
        defaults = {"angle_deg": 0.0, "flip_y": False, "scale": 1.0, "speed_scale_per_m_s": 0.0}
        for k, kind in _SENSOR_KEYS.items():
            v = _num(path, where, k, s.get(k, defaults.get(k)), kind)
            if k == "scale" and v <= 0:
                raise RigFileError(f"{path}: {where}: scale must be positive, not {v:g}")
            if k == "speed_scale_per_m_s" and not -1.0 < v < 1.0:
                raise RigFileError(f"{path}: {where}: speed_scale_per_m_s must be within -1..1 "
                                   f"(fraction of the motion lost per m/s), not {v:g}")
            vals[k].append(v)
    try:
        rig = Rig(
            cpi=cpi,
            positions_mm=np.column_stack([vals["x_mm"], vals["y_mm"]]),
            angles_rad=np.radians(vals["angle_deg"]),
            flip_y=np.array(vals["flip_y"], bool),
            scale=np.array(vals["scale"]),
            speed_k=np.array(vals["speed_scale_per_m_s"]),
            nonholonomic=nh,
            imu=parse_imu(data, path),
        )
    except RigError as exc:  # pragma: no cover - parse checks cover these
        raise RigFileError(f"{path}: {exc}") from None
    problem = rig.undetermined()
    if problem:
        raise RigFileError(f"{path}: {problem}")
    return rig


def _read_toml(path) -> tuple[dict, str]:
    p = Path(path)
    if not p.exists() and p.suffix == "" and builtin_rig_path(str(path)).exists():
        p = builtin_rig_path(str(path))
    try:
        text = p.read_bytes()
    except OSError as exc:
        raise RigFileError(f"{path}: cannot read rig file: {exc.strerror or exc}") from None
    try:
        return tomllib.loads(text.decode("utf-8")), str(path)
    except UnicodeDecodeError:
        raise RigFileError(f"{path}: not a text (UTF-8) file") from None
    except tomllib.TOMLDecodeError as exc:
        raise RigFileError(f"{path}: not valid TOML: {exc}") from None


def load_rig(path) -> Rig:
    """Read a rig TOML file; a bare name like ``paper3`` picks a built-in rig."""
    data, where = _read_toml(path)
    return parse_rig(data, where)


def _table(data: dict, path: str, name: str, keys) -> dict:
    """The optional ``[name]`` table, checked to be a table of known keys."""
    table = data.get(name, {})
    if not isinstance(table, dict):
        raise RigFileError(f"{path}: {name} must be a [{name}] table")
    bad = set(table) - set(keys)
    if bad:
        raise RigFileError(f"{path}: [{name}]: unknown key(s): {', '.join(sorted(bad))}")
    return table


# Optional [imu] table: the gyro's calibration (pose.rig.Imu; issue 25), each key optional.
IMU_KEYS = ("lsb_per_dps", "sign", "scale", "scale_sd", "tick_hz")


def parse_imu(data: dict, path: str = "<rig>") -> Imu:
    """The optional ``[imu]`` table: ``lsb_per_dps`` (131.0, the MPU-6050 at +-250 dps),
    ``sign`` (1: the chip flat, component side up; -1: upside down), ``scale`` (1.0; the
    gyro reads this times the true rate), ``scale_sd`` (0.002) and ``tick_hz`` (1000, one
    reading per tick). A file without it gets these defaults."""
    table = _table(data, path, "imu", IMU_KEYS)
    vals = {k: _num(path, "[imu]", k, v, float) for k, v in table.items()}
    if "sign" in vals:
        if vals["sign"] not in (1.0, -1.0):
            raise RigFileError(f"{path}: [imu]: sign must be 1 or -1, not {table['sign']!r}")
        vals["sign"] = int(vals["sign"])
    try:
        return Imu(**vals)
    except RigError as exc:
        raise RigFileError(f"{path}: {exc}") from None


def format_imu(imu: Imu) -> list[str]:
    """The ``[imu]`` table's lines (none when every key has its default)."""
    if imu == Imu():
        return []
    return ["", "[imu]", f"lsb_per_dps = {imu.lsb_per_dps!r}", f"sign = {imu.sign}",
            f"scale = {imu.scale:.6f}", f"scale_sd = {imu.scale_sd:.6f}",
            f"tick_hz = {imu.tick_hz!r}"]


def parse_health(data: dict, path: str = "<rig>") -> dict:
    """The optional ``[health]`` table: ``quality_min``, ``stale_ms``, ``frozen_frames``,
    ``hold_ms`` (see ``mousepose.health.HealthThresholds``); only the keys given."""
    table = _table(data, path, "health", HEALTH_KEYS)
    out = {}
    for key, value in table.items():
        try:
            out[key] = HEALTH_KEYS[key].check(value)
        except ValueError as exc:
            raise RigFileError(f"{path}: [health]: {key} = {value!r}: {exc}") from None
    return out


# Optional [ros2] table: how `mousepose run` publishes (its options of the same names override).
ROS2_KEYS = {"frame_id": str, "child_frame_id": str, "sensor_frame_prefix": str,
             "odom_topic": str, "namespace": str, "tf": bool, "publish_rate": float,
             "domain_id": int, "stamp": str}


def parse_ros2(data: dict, path: str = "<rig>") -> dict:
    """The optional ``[ros2]`` table (keys ``ROS2_KEYS``); only the keys given, type-checked.
    Whether a name is one ROS 2 accepts is checked where the names are used."""
    table = _table(data, path, "ros2", ROS2_KEYS)
    out = {}
    for key, value in table.items():
        kind = ROS2_KEYS[key]
        ok = isinstance(value, kind) and not (kind is not bool and isinstance(value, bool))
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            ok, value = True, float(value)
        if not ok:
            raise RigFileError(f"{path}: [ros2]: {key} must be a {kind.__name__}, not {value!r}")
        out[key] = value
    return out


def load_ros2(path) -> dict:
    """The ``[ros2]`` table of a rig file (empty if it has none)."""
    data, where = _read_toml(path)
    return parse_ros2(data, where)


def load_health(path) -> dict:
    """The ``[health]`` table of a rig file (empty if it has none)."""
    data, where = _read_toml(path)
    return parse_health(data, where)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)   # a TOML basic string is a JSON string
    return repr(v)


def format_rig(rig: Rig, header: str = "", health: dict | None = None,
               ros2: dict | None = None, sensor_notes: list[str] | None = None) -> str:
    """TOML text of ``rig`` (round-trips through ``parse_rig``); ``sensor_notes`` (one text
    per sensor) become comment lines above each ``[[sensor]]``."""
    lines = [f"# {ln}" if ln else "#" for ln in header.splitlines()]
    lines.append(f"cpi = {rig.cpi:g}")
    lines.append(f"nonholonomic = {'true' if rig.nonholonomic else 'false'}")
    for i in range(rig.n_sensors):
        x, y = rig.positions_mm[i]
        lines.append("")
        if sensor_notes:
            lines += [f"# {ln}" for ln in sensor_notes[i].splitlines()]
        lines += [
            "[[sensor]]",
            f"x_mm = {x:.4f}",
            f"y_mm = {y:.4f}",
            f"angle_deg = {math.degrees(rig.angles_rad[i]):.5f}",
            f"flip_y = {'true' if rig.flip_y[i] else 'false'}",
            f"scale = {rig.scale[i]:.6f}",
        ]
        if rig.speed_k[i]:
            lines.append(f"speed_scale_per_m_s = {rig.speed_k[i]:.6f}")
    lines += format_imu(rig.imu)
    if health:
        lines += ["", "[health]"] + [f"{k} = {v!r}" for k, v in health.items()]
    if ros2:
        lines += ["", "[ros2]"] + [f"{k} = {_toml_value(v)}" for k, v in ros2.items()]
    return "\n".join(lines) + "\n"


def save_rig(rig: Rig, path, header: str = "", health: dict | None = None,
             ros2: dict | None = None, sensor_notes: list[str] | None = None) -> None:
    try:
        write_atomic(path, format_rig(rig, header, health, ros2, sensor_notes))
    except OSError as exc:
        raise RigFileError(f"{path}: cannot write rig file: {exc.strerror or exc}") from None
