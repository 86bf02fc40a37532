"""pySerial URL handler ``sim://``: the virtual rig behind any ``--port``.

    sim://TRAJECTORY?PARAM=VALUE&...       e.g.  sim://inverted_l?rig=paper3&speed=live

It builds (cached in ``build/``) and starts the real firmware ELF in simavr with emulated
FCT3065 chips moved by the kinematic simulator (``harness/rig.c``), and serves its UART0 like a
tty: ``read``/``write``/``in_waiting``/``timeout``/``close``. ``mousepose.device`` registers the
package with pySerial (``serial.protocol_handler_packages``).

TRAJECTORY is a kinesim trajectory (inverted_l, semicircle, zigzag, pivot, random, straight,
spin, pushes: `rig new`'s forward-then-left, calibration_runs: the four runs guided `calibrate`
--port asks for) or ``still`` (the robot never moves).

Times are **trajectory seconds** (tau); the trajectory starts at rig time ``lead`` (device
clock of the first boot, ``mousepose.vrig.motion``), so tau = 0 is device t_us = lead * 1e6.

Parameters:

- ``rig=NAME|PATH``: builtin rig (paper3, rect4, ring8) or a rig TOML; sets the sensor count.
- ``sensors=N``: without ``rig``: 3 -> paper3, 4 -> rect4, 8 -> ring8, other N -> the first N
  sensors of ring8. Default: paper3.
- ``seed=INT``: noise seed of the sensor model (default 0); ``noise=off`` for exact counts.
- ``speed=live|fast|FACTOR``: paced to real time (default, a 1 kHz device as on hardware),
  as fast as it runs, or FACTOR x real time.
- ``gt=PATH``: write the trajectory's ground truth (TUM) there, stamped in rig seconds
  (device clock of the first boot): ``t = device t_us / 1e6`` of the SAMPLEs that hold it.
- ``fault=SENSOR:KIND:T0-T1``, repeatable: KIND unplugged, frozen, poor_quality, slipping
  (``kinesim.FaultKind``); unplugged also unplugs the emulated chip.
- ``missing=I[,J...]``: sensors absent from power-up.
- ``pid=I:ID1:ID2``, repeatable: product ID registers of sensor I (default 0x30, 0x70).
- ``end=still|close``: after the trajectory the robot stands still and the stream goes on
  (default), or the device goes away: reads raise ``SerialException`` once the buffered bytes
  are read, so a daemon with ``--no-reconnect`` stops.
- ``reboot_at=T[,T...]``: external reset of the MCU at tau = T: the firmware reboots (counts
  restart at 0, INFO again, seq from 0) while the robot keeps moving.
- ``outage=T0-T1``, repeatable: the link is down in [T0, T1): I/O raises ``SerialException``
  and opening the URL fails; afterwards opening the same URL (same ``session``) attaches to
  the same running rig. What the device sent while nobody listened is lost.
- ``session=NAME``: a named rig lives until the interpreter exits, and every open of a URL
  with this session attaches to it (the other parameters of later opens are ignored).
- ``flip=P``, ``drop=P``: line noise between UART and host, per byte: probability of one
  flipped bit, of the byte being lost; seeded by ``line_seed`` (default: ``seed``).
- ``lead=SECONDS`` (default 0.5), ``step_us=US`` (motion step, default 250),
  ``duration=SECONDS``: stop the rig at this rig time (then as ``end=close``).
- trajectory parameters (kinesim's, e.g. ``speed_mm_s=300``, ``radius_mm=150``,
  ``length_mm=500``, ``duration_s=20`` for ``random``, ``legs=6``, ``heading_deg=90`` for a
  straight push to the left, ``turn_deg=20`` for one that curves, ``mistakes=1`` for
  ``calibration_runs``: spin where the first push is asked for).
- ``board=mega|nano``: the firmware and MCU (default mega: the MEGA 2560's ELF on an
  ATmega2560; nano: the ATmega328P build, env ``uno``, sensors on PORTC, N <= 6).
- ``wiring=shared|per_sensor``: the firmware's sensor clock wiring (default shared: one SCLK
  pin; per_sensor: one SCLK pin per sensor, each emulated chip on its own, INFO `wiring` 2).
- ``resync=short|long``: the firmware's serial-port resync (default short: 2 us low, 1.7 ms
  idle, one SKIPPED tick at 1 kHz; long: the FCT3065 SDK's 10 + 40 ms, 50 SKIPPED ticks, the
  fallback every 8.192 s; spec S6.1.8, INFO's resync fields).
- ``imu=mpu6050`` (or ``lsm6dso``, ``lsm6ds3``: ST's, at their own registers, 114.3 LSB/dps,
  the firmware's 400 Hz low-pass): an MPU-6050 on the MCU's TWI (the firmware's gyro build, MP_GYRO=1),
  emulated at register level and reading the trajectory's yaw rate through
  ``kinesim.gyro.GyroModel`` (bandwidth 98 Hz: the firmware's DLPF_CFG 2); its SAMPLEs carry
  the gyro block (spec S6.1.9). ``gyro_bias_dps``, ``gyro_scale_error``,
  ``gyro_noise_dps_per_sqrt_hz``, ``gyro_drift_dps_per_sqrt_s`` set the model (defaults:
  ``GyroModel``'s), ``gyro_seed`` its draws (default ``seed``).
- ``imu_fault=KIND:T0-T1``, repeatable: KIND unplugged (the board off the bus, replugged at T1
  powered up afresh: asleep, registers reset) or stuck (its outputs stop updating);
  ``imu_fault=missing``: a gyro build with no chip on the bus.
- Prompts: the virtual robot moves on the URL's schedule (from ``lead``), in every speed mode;
  it never waits for Enter. Tools that would wait (guided ``calibrate --port``) say so and go
  on as with ``--yes``; ``doctor`` and ``rig new`` only print what to do and watch for it.
- ``truth=1``: keep the emulated chips' true counts per tick and the clean stream in memory
  (``port.session.rig.truth()``, ``port.session.clean``): for tests.
"""

from __future__ import annotations

import atexit
import math
import threading
import time
import urllib.parse
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import serial
from serial.serialutil import SerialBase, SerialException, Timeout

from ..errors import UserError
from ..firmware.boards import DEFAULT_BOARD, DEFAULT_WIRING, get_board, wiring_defines
from ..firmware.build import vrig_problem
from ..kinesim import Fault, FaultKind, NoiseModel, SensorModelError, TrajectoryError
from ..kinesim.trajectories import PARAMS as TRAJECTORY_PARAMS, TrajectoryName, check_params
from ..validate import SEED, Number
from ..pose.rig import Rig
from ..protocol import MsgType, StreamDecoder
from ..io.rigfile import builtin_rig_path, load_rig
from . import motion as motion_mod
from .rigproc import RigProcess

_BUILTIN_BY_N = {3: "paper3", 4: "rect4", 8: "ring8"}
_GYRO_KEYS = {"gyro_bias_dps": "bias_dps", "gyro_scale_error": "scale_error",
              "gyro_noise_dps_per_sqrt_hz": "noise_density_dps_per_sqrt_hz",
              "gyro_drift_dps_per_sqrt_s": "bias_rw_dps_per_sqrt_s"}
# the firmware's MPU-6050 setting (firmware/src/mpu6050.c): DLPF_CFG 2, 98 Hz
VRIG_GYRO_BANDWIDTH_HZ = 98.0
# imu= -> (the harness's chip, LSB/dps at +-250 dps, the firmware's low-pass in Hz)
IMU_CHIPS = {"mpu6050": (0, 131.0, VRIG_GYRO_BANDWIDTH_HZ),
             "lsm6dso": (1, 1000 / 8.75, 400.0),    # firmware/src/lsm6ds.c
             "lsm6ds3": (2, 1000 / 8.75, 400.0)}
_MAX_BUFFER = 4 << 20


RESYNC_BUILDS = {"short": (), "long": ("-DMP_RESYNC_TIMING=1",)}


@dataclass
class SimOptions:
    trajectory: str = "still"
    rig: Rig | None = None
    seed: int = 0
    noise: bool = True
    live_rate: float = 1.0
    gt: str | None = None
    faults: list[Fault] = field(default_factory=list)
    missing: list[int] = field(default_factory=list)
    pids: dict[int, tuple[int, int]] = field(default_factory=dict)
    end_close: bool = False
    reboot_at_s: list[float] = field(default_factory=list)
    outages_s: list[tuple[float, float]] = field(default_factory=list)
    session: str | None = None
    flip: float = 0.0
    drop: float = 0.0
    line_seed: int | None = None
    lead_s: float = motion_mod.DEFAULT_LEAD_US / 1e6
    step_us: int = motion_mod.DEFAULT_STEP_US
    duration_s: float = 0.0
    truth: bool = False
    board: str = DEFAULT_BOARD
    wiring: str = DEFAULT_WIRING
    resync: str = "short"   # the firmware's serial-port resync (S6.1.8): short, or the SDK's long
    params: dict[str, float] = field(default_factory=dict)  # the trajectory's own
    imu: str | None = None  # "mpu6050": the emulated gyro on the TWI
    imu_faults: list[tuple[str, float, float]] = field(default_factory=list)
    imu_missing: bool = False
    gyro: dict[str, float] = field(default_factory=dict)  # GyroModel fields
    gyro_seed: int | None = None


# The numeric parameters' domains (validate.Number): one line names the parameter and unit.
TAU_S = Number("trajectory seconds", 0, 604_800)          # a week of driving
NUMBERS = {
    "sensors": Number("sensors", 1, 8, integer=True),
    "seed": SEED, "line_seed": SEED,
    "speed": Number("x real time; or live, fast", 0, 1000, lo_open=True),
    "reboot_at": TAU_S,
    "flip": Number("probability per byte", 0, 1, hi_open=True),
    "drop": Number("probability per byte", 0, 1, hi_open=True),
    "lead": Number("s of rig time before the trajectory", 0, 3600),   # rig time is u32 us
    "step_us": Number("us per motion step", 10, 10_000, integer=True),
    "duration": Number("s of rig time", 0, 604_800, lo_open=True),
    "gyro_seed": SEED,
    # the emulated MPU-6050's errors (kinesim.gyro.GyroModel), within what the chip can show
    "gyro_bias_dps": Number("dps", -250, 250),
    "gyro_scale_error": Number("relative scale error", -0.5, 0.5),
    "gyro_noise_dps_per_sqrt_hz": Number("dps/sqrt(Hz)", 0, 1),
    "gyro_drift_dps_per_sqrt_s": Number("dps/sqrt(s)", 0, 1),
}
SENSOR_INDEX = Number("sensor index", 0, 7, integer=True)
REGISTER = Number("register byte", 0, 255, integer=True)
_FLAGS = {"on": True, "1": True, "true": True, "yes": True,
          "off": False, "0": False, "false": False, "no": False}


def _flag(key: str, value: str) -> bool:
    try:
        return _FLAGS[value.strip().lower()]
    except KeyError:
        raise ValueError(f"sim://: {key}={value}: want on or off") from None


def _num(key: str, text: str, domains=None):
    try:
        return (NUMBERS if domains is None else domains)[key].param(key, text)
    except ValueError as exc:
        raise ValueError(f"sim://: {exc}") from None


def _interval(text: str, what: str) -> tuple[float, float]:
    try:
        a, b = text.split("-", 1)
        t0, t1 = TAU_S.parse(a), TAU_S.parse(b)
    except ValueError:
        raise ValueError(f"sim://: {what}={text}: want T0-T1, each {TAU_S.describe()}") from None
    if not t1 > t0:
        raise ValueError(f"sim://: {what}={text}: need T0 < T1")
    return t0, t1


def _rig_for(n: int) -> Rig:
    if n in _BUILTIN_BY_N:
        return load_rig(builtin_rig_path(_BUILTIN_BY_N[n]))
    if not 1 <= n <= 8:
        raise ValueError(f"sim://: sensors={n}: the firmware reads 1..8 sensors")
    return load_rig(builtin_rig_path("ring8")).subset(range(n))


def parse_url(url: str) -> SimOptions:
    """The options of a ``sim://`` URL; ValueError names the bad parameter."""
    parts = urllib.parse.urlsplit(url)
    if parts.scheme != "sim":
        raise ValueError(f"not a sim:// URL: {url!r}")
    name = (parts.netloc + parts.path).strip("/")
    if not name:
        raise ValueError("sim://: no trajectory: sim://NAME?..., NAME one of still, "
                         + ", ".join(t.value for t in TrajectoryName))
    o = SimOptions(trajectory=name)
    n_sensors = None
    for key, value in urllib.parse.parse_qsl(parts.query, keep_blank_values=True):
        try:
            if key == "rig":
                path = Path(value)
                o.rig = load_rig(path if path.suffix == ".toml" or path.exists()
                                 else builtin_rig_path(value))
            elif key == "sensors":
                n_sensors = _num(key, value)
            elif key == "seed":
                o.seed = _num(key, value)
            elif key == "noise":
                o.noise = _flag(key, value)
            elif key == "speed":
                o.live_rate = {"live": 1.0, "fast": 0.0}.get(value.lower()) \
                    if value.lower() in ("live", "fast") else _num(key, value)
            elif key == "gt":
                o.gt = value
            elif key == "fault":
                sensor, kind, span = value.split(":")
                t0, t1 = _interval(span, "fault")
                o.faults.append(Fault(SENSOR_INDEX.parse(sensor), FaultKind(kind), t0, t1))
            elif key == "missing":
                o.missing += [SENSOR_INDEX.parse(v) for v in value.split(",") if v]
            elif key == "pid":
                i, a, b = value.split(":")
                o.pids[SENSOR_INDEX.parse(i)] = (REGISTER.check(int(a, 16)), REGISTER.check(int(b, 16)))
            elif key == "end":
                if value not in ("still", "close"):
                    raise ValueError
                o.end_close = value == "close"
            elif key == "reboot_at":
                o.reboot_at_s += [_num(key, v) for v in value.split(",") if v]
            elif key == "outage":
                o.outages_s.append(_interval(value, "outage"))
            elif key == "session":
                o.session = value
            elif key in ("flip", "drop"):
                setattr(o, key, _num(key, value))
            elif key == "line_seed":
                o.line_seed = _num(key, value)
            elif key == "lead":
                o.lead_s = _num(key, value)
            elif key == "step_us":
                o.step_us = _num(key, value)
            elif key == "duration":
                o.duration_s = _num(key, value)
            elif key == "board":
                try:
                    o.board = get_board(value).name
                except UserError as exc:
                    raise ValueError(f"sim://: {exc}") from None
            elif key == "wiring":
                try:
                    wiring_defines(value)
                except UserError as exc:
                    raise ValueError(f"sim://: {exc}") from None
                o.wiring = value
            elif key == "resync":
                if value not in RESYNC_BUILDS:
                    raise ValueError(f"sim://: resync={value!r}: want short or long")
                o.resync = value
            elif key == "imu":
                if value not in IMU_CHIPS:
                    raise ValueError(f"sim://: imu={value!r}: the virtual rig emulates "
                                     f"{', '.join(IMU_CHIPS)}")
                o.imu = value
            elif key == "imu_fault":
                if value == "missing":
                    o.imu_missing = True
                else:
                    kind, span = value.split(":")
                    if kind not in ("unplugged", "stuck"):
                        raise ValueError(f"sim://: imu_fault kind {kind!r}: want unplugged, "
                                         f"stuck or missing")
                    o.imu_faults.append((kind, *_interval(span, "imu_fault")))
            elif key in _GYRO_KEYS:
                o.gyro[_GYRO_KEYS[key]] = float(_num(key, value))
            elif key == "gyro_seed":
                o.gyro_seed = int(_num(key, value))
            elif key == "truth":
                o.truth = _flag(key, value)
            elif key in TRAJECTORY_PARAMS:
                o.params[key] = _num(key, value, TRAJECTORY_PARAMS)
            else:
                raise ValueError(f"sim://: no parameter {key!r} (the URL's own, or a "
                                 f"trajectory's: {', '.join(TRAJECTORY_PARAMS)})")
        except ValueError as exc:
            if str(exc).startswith("sim://"):
                raise
            raise ValueError(f"sim://: bad value for {key}: {value!r}") from None
    if o.rig is None:
        o.rig = _rig_for(n_sensors if n_sensors is not None else 3)
    elif n_sensors is not None and n_sensors != o.rig.n_sensors:
        raise ValueError(f"sim://: sensors={n_sensors} but the rig has {o.rig.n_sensors}")
    max_n = get_board(o.board).max_sensors
    if o.rig.n_sensors > max_n:
        raise ValueError(f"sim://: a {o.rig.n_sensors}-sensor rig on board={o.board}: its "
                         f"firmware reads 1..{max_n} sensors")
    for i in o.missing + list(o.pids):
        if not 0 <= i < o.rig.n_sensors:
            raise ValueError(f"sim://: sensor {i} is not on a {o.rig.n_sensors}-sensor rig")
    if o.trajectory != "still":
        try:     # the trajectory's own parameters, before anything is simulated
            check_params(o.trajectory, o.params)
        except TrajectoryError as exc:
            raise ValueError(f"sim://: {exc}") from None
    elif o.params:
        raise ValueError(f"sim://still has no parameter {next(iter(o.params))!r}")
    if (o.imu_faults or o.imu_missing or o.gyro or o.gyro_seed is not None) and o.imu is None:
        raise ValueError("sim://: imu_fault and gyro_* need imu=mpu6050")
    if o.imu is not None and int(round(o.lead_s * 1e6)) % 1000:
        raise ValueError("sim://: with imu, lead must be whole milliseconds")
    _check_ranges(o)
    return o


def _check_ranges(o: SimOptions) -> None:
    """Values that parse but mean nothing (a negative time, a zero step): one ValueError."""
    def bad(what, value, need):
        raise ValueError(f"sim://: {what}={value!r}: {need}")
    finite = math.isfinite
    if not (finite(o.live_rate) and o.live_rate >= 0):
        bad("speed", o.live_rate, "want live, fast or a rate >= 0")
    for t in o.reboot_at_s:
        if not (finite(t) and t >= 0):
            bad("reboot_at", t, "want seconds >= 0")
    if not (finite(o.lead_s) and o.lead_s >= 0):
        bad("lead", o.lead_s, "want seconds >= 0")
    if o.step_us < 1:
        bad("step_us", o.step_us, "want a step of at least 1 us")
    if not (finite(o.duration_s) and o.duration_s >= 0):
        bad("duration", o.duration_s, "want seconds >= 0")
    if o.seed < 0 or (o.line_seed is not None and o.line_seed < 0):
        bad("seed", o.seed if o.seed < 0 else o.line_seed, "want an integer >= 0")


def make_plan(o: SimOptions) -> motion_mod.MotionPlan:
    plan = _make_plan(o)
    if o.imu is None:
        return plan
    from ..kinesim.gyro import GyroModel
    chip, lsb_per_dps, bandwidth_hz = IMU_CHIPS[o.imu]
    model = GyroModel(lsb_per_dps=lsb_per_dps, bandwidth_hz=bandwidth_hz, **o.gyro)
    try:
        return motion_mod.with_imu(plan, model, o.seed if o.gyro_seed is None else o.gyro_seed,
                                   o.imu_faults, o.imu_missing, chip=chip)
    except motion_mod.MotionError as exc:
        raise ValueError(f"sim://: {exc}") from None


def _make_plan(o: SimOptions) -> motion_mod.MotionPlan:
    lead_us = int(round(o.lead_s * 1e6))
    noise = NoiseModel() if o.noise else NoiseModel.off()
    reboots = [lead_us + int(round(t * 1e6)) for t in o.reboot_at_s]
    if o.trajectory == "still":
        plan = motion_mod.MotionPlan(rig=o.rig, step_us=o.step_us, lead_us=lead_us,
                                     steps=np.zeros((0, o.rig.n_sensors, 2), np.int16))
        base = int(round(noise.quality_mean))
        plan.events = [motion_mod.RigEvent(0, motion_mod.EventKind.QUALITY, i, base)
                       for i in range(o.rig.n_sensors)]
        plan.events += [motion_mod.RigEvent(t, motion_mod.EventKind.REBOOT) for t in reboots]
    try:
        if o.trajectory == "still":
            motion_mod.check_events(plan.events)
            return plan
        return motion_mod.stream_plan(o.trajectory, o.rig, seed=o.seed, noise=noise,
                                      faults=o.faults, step_us=o.step_us, lead_us=lead_us,
                                      reboot_at_us=reboots, **o.params)
    except (TrajectoryError, SensorModelError, motion_mod.MotionError) as exc:
        raise ValueError(f"sim://: {exc}") from None


class RigSession:
    """One running rig and the line between it and whichever port is attached."""

    def __init__(self, o: SimOptions):
        self.options = o
        self.plan = make_plan(o)
        if o.gt:
            if self.plan.trajectory is None:
                raise ValueError("sim://still has no trajectory to write as gt")
            self.plan.write_gt(o.gt)
        lead_us = self.plan.lead_us
        self.outages_us = [(lead_us + int(t0 * 1e6), lead_us + int(t1 * 1e6))
                           for t0, t1 in o.outages_s]
        stop_us = 0
        if o.duration_s:
            stop_us = int(o.duration_s * 1e6)
        elif o.end_close:
            stop_us = self.plan.end_us + 50_000  # the last SAMPLEs get out
        self.cond = threading.Condition()
        self.buffer = bytearray()
        self.attached = 1  # generation of the attached port, 0: none
        self.generation = 1
        self.down = False  # inside an outage
        self.rig_us = 0
        self.clean = bytearray() if o.truth else None
        self.hits: list[int] = []  # positions in ``clean`` of bytes the line noise hit
        self.booted = False  # the firmware's boot INFO went out
        self._boot_decoder = StreamDecoder()
        self._first = True  # the opener that made the session gets everything from power-up
        self._rng = np.random.default_rng(o.line_seed if o.line_seed is not None else o.seed)
        self.rig = RigProcess(self.plan, live_rate=o.live_rate, truth=o.truth, stop_us=stop_us,
                              missing=o.missing, pids=o.pids, on_uart=self._on_uart,
                              on_end=self._on_end, board=o.board, wiring=o.wiring,
                              build_flags=RESYNC_BUILDS[o.resync])

    # -- rig side (reader thread) ----------------------------------------------------------

    def _line(self, data: bytes) -> bytes:
        o = self.options
        if not (o.flip or o.drop):
            return data
        r = self._rng.random(len(data))
        bits = self._rng.integers(0, 8, len(data))
        arr = np.frombuffer(data, np.uint8).copy()
        flip = (r >= o.drop) & (r < o.drop + o.flip)
        arr[flip] ^= (1 << bits[flip]).astype(np.uint8)
        keep = r >= o.drop
        if self.clean is not None:
            base = len(self.clean) - len(data)
            self.hits += [base + int(i) for i in np.flatnonzero(~keep | flip)]
        return arr[keep].tobytes()

    def _on_uart(self, rig_us: int, data: bytes) -> None:
        if self.clean is not None:
            self.clean += data
        clean, data = data, self._line(data)
        with self.cond:
            self.rig_us = rig_us
            down = any(t0 <= rig_us < t1 for t0, t1 in self.outages_us)
            if down and not self.down:
                self.generation += 1  # the attached port is dead from here
                self.attached = 0
            self.down = down
            if not self.booted:   # on the clean side of the line: the board booted, whatever
                self.booted = any(e.ok and e.type is MsgType.INFO   # the noise did to it
                                  for e in self._boot_decoder.feed(clean))
            if self.attached and not down:
                while len(self.buffer) > _MAX_BUFFER and self.attached:
                    self.cond.wait(0.1)
                self.buffer += data
            self.cond.notify_all()

    def _on_end(self) -> None:
        with self.cond:
            self.cond.notify_all()

    @property
    def ended(self) -> bool:
        return self.rig.ended.is_set()

    # -- host side ---------------------------------------------------------------------------

    def attach(self) -> int:
        with self.cond:
            if self.ended:
                raise SerialException(f"virtual rig is gone ({self.rig.error or 'ended'})")
            if self.down:
                raise SerialException("virtual rig: link down (outage): could not open port")
            if not self._first:
                self.buffer.clear()
            self._first = False
            self.attached = self.generation
            return self.generation

    def detach(self, generation: int) -> None:
        with self.cond:
            if self.attached == generation:
                self.attached = 0
                self.buffer.clear()
            self.cond.notify_all()

    def close(self) -> None:
        self.rig.close()


_sessions: dict[str, RigSession] = {}
_sessions_lock = threading.Lock()


def _close_all() -> None:
    for s in list(_sessions.values()):
        s.close()
    _sessions.clear()


atexit.register(_close_all)


def _session_for(url: str) -> tuple[RigSession, bool]:
    o = parse_url(url)
    if o.session is None:
        return RigSession(o), True
    with _sessions_lock:
        s = _sessions.get(o.session)
        if s is None or (s.ended and not s.buffer):
            s = _sessions[o.session] = RigSession(o)
        return s, False


class Serial(SerialBase):
    """A port on the virtual rig (see the module docstring for the URL)."""

    session: RigSession | None = None
    _owned = False
    _generation = 0

    def open(self):
        if self._port is None:
            raise SerialException("Port must be configured before it can be used.")
        if self.is_open:
            raise SerialException("Port is already open.")
        problem = vrig_problem()
        if problem:
            raise SerialException(f"virtual rig: {problem}")
        try:
            self.session, self._owned = _session_for(self.portstr)
        except ValueError as exc:
            raise SerialException(str(exc)) from None
        except (OSError, RuntimeError) as exc:
            raise SerialException(f"virtual rig: cannot start: {exc}") from None
        self._generation = self.session.attach()
        deadline = time.monotonic() + 30.0
        with self.session.cond:  # a powered-up board: its boot is over before we talk
            while not self.session.booted and not self.session.ended:
                if time.monotonic() > deadline:
                    raise SerialException("virtual rig: firmware did not start")
                self.session.cond.wait(0.1)
        self.is_open = True

    def _reconfigure_port(self):
        pass  # baud rate and framing do not matter on a simulated wire

    def close(self):
        if self.session is not None:
            self.session.detach(self._generation)
            if self._owned:
                self.session.close()
            self.session = None
        self.is_open = False

    def _check(self, s: RigSession) -> None:
        """Raise when the link is down or over (with nothing left to read)."""
        if s.buffer:
            return
        if s.attached != self._generation:
            raise SerialException("virtual rig: link lost (outage)")
        if s.ended:
            raise SerialException("virtual rig: device gone (trajectory over)"
                                  if not s.rig.error else s.rig.error)

    @property
    def in_waiting(self):
        s = self._session()
        with s.cond:
            self._check(s)
            return len(s.buffer)

    def _session(self) -> RigSession:
        if not self.is_open or self.session is None:
            raise serial.PortNotOpenError()
        return self.session

    def read(self, size=1):
        s = self._session()
        timeout = Timeout(self._timeout)
        with s.cond:
            while len(s.buffer) < size:
                if s.buffer and (s.ended or s.attached != self._generation):
                    break  # the last bytes before the link went away
                self._check(s)
                if timeout.expired():
                    break
                s.cond.wait(timeout.time_left() if self._timeout is not None else 0.1)
            data = bytes(s.buffer[:size])
            del s.buffer[:size]
            s.cond.notify_all()
        return data

    def write(self, data):
        s = self._session()
        with s.cond:
            if s.attached != self._generation:
                raise SerialException("virtual rig: link lost (outage)")
            if s.ended:
                raise SerialException("virtual rig: device gone")
        try:
            s.rig.write(bytes(data))
        except (BrokenPipeError, OSError) as exc:
            raise SerialException(f"virtual rig: {exc}") from None
        return len(data)

    def flush(self):
        pass

    def reset_input_buffer(self):
        s = self._session()
        with s.cond:
            s.buffer.clear()
            s.cond.notify_all()

    def reset_output_buffer(self):
        pass

    @property
    def out_waiting(self):
        return 0
