"""ctypes binding of the firmware core (firmware/include/rover_core.h) and its MAVLink radio
side (firmware/include/rover_link.h), built for the host by ``make firmware`` into
``firmware/build/host/librover_core.so``.

This module only moves bytes: the controller, estimator and mode logic live in C, the same
source that is compiled for the Arduino Mega. Struct layouts are declared here once and checked
against the library's own ``rc_sizeof`` when it is loaded.
"""

from __future__ import annotations

import ctypes
import math
from pathlib import Path

import numpy as np

from protocol.codec import FIRMWARE_MODES

REPO = Path(__file__).resolve().parent.parent
LIB_PATH = REPO / "firmware" / "build" / "host" / "librover_core.so"
ABI_VERSION = 4  # RC_ABI_VERSION of the header these structs mirror

MODES = FIRMWARE_MODES
"""rc_outputs.mode by value (the dialect's SB_FIRMWARE_MODE)."""
CALIB_STATES = ("done", "collecting", "gyro moved", "accel moved", "joint moved")
"""enum rc_calib_state: why a boot calibration has not completed yet (rc_outputs.calib_state)."""
STEER_MODES = ("yaw_rate", "lateral")
"""enum rc_steer_mode: rc_params.steer_mode is the index (0.0 or 1.0)."""


class FirmwareError(RuntimeError):
    """The firmware library is missing, stale, or refused its parameters."""


class RcInputs(ctypes.Structure):
    """rc_inputs: raw samples of one control tick."""

    _fields_ = [
        ("t_us", ctypes.c_uint32),
        ("gyro_pend", ctypes.c_int16 * 3),
        ("accel_pend", ctypes.c_int16 * 3),
        ("gyro_diff", ctypes.c_int16 * 3),
        ("accel_diff", ctypes.c_int16 * 3),
        ("encoder", ctypes.c_int32 * 2),
        ("adc_pack_v", ctypes.c_uint16),
        ("adc_pack_i", ctypes.c_uint16),
        ("adc_fresh", ctypes.c_uint8),
        ("pad", ctypes.c_uint8 * 3),
    ]


OUTPUT_FLOATS = (
    "speed_mps", "accel_mps2", "forward_rad", "forward_rate_rad_s", "lateral_rad",
    "lateral_joint_rad", "lateral_joint_rate", "shell_roll_rate", "forward_cmd_rad",
    "speed_ref_mps", "lateral_ref_rad", "pack_v", "pack_a",
    "heading_rad", "yaw_rate_rad_s", "yaw_rate_ref_rad_s", "heading_ref_rad",
)  # fmt: skip


class RcOutputs(ctypes.Structure):
    """rc_outputs: current setpoints and the estimates behind them."""

    _fields_ = [
        ("current_a", ctypes.c_float * 2),
        ("mode", ctypes.c_uint8),
        ("command_status", ctypes.c_uint8),
        ("saturated", ctypes.c_uint8),
        ("calib_state", ctypes.c_uint8),
        *((name, ctypes.c_float) for name in OUTPUT_FLOATS),
    ]


PARAM_NAMES = (
    "tick_s", "calibration_s", "failsafe_timeout_s", "still_speed_mps", "still_time_s",
    "shell_radius_m", "gear_ratio", "counts_per_turn", "torque_per_amp", "pendulum_weight_nm",
    "lateral_weight_nm", "current_limit_a",
    "gyro_lsb_per_dps", "accel_lsb_per_g", "adc_v_per_code", "pack_divider", "current_v_per_a",
    "current_zero_v",
    "tilt_tau_s", "rate_tau_s", "accel_tau_s", "accel_lpf_tau_s",
    "accel_gate_g",
    "speed_max_mps", "lateral_max_rad", "accel_max_mps2", "jerk_tau_s", "lateral_rate_max",
    "speed_kp", "speed_ki", "speed_kd", "speed_err_scale", "speed_derr_scale",
    "accel_ff_rad_per_mps2", "forward_cmd_max_rad", "speed_i_max_rad",
    "fwd_kp", "fwd_kd", "fwd_kv",
    "lat_kw1", "lat_ki", "lat_kw2", "lat_kw3", "lat_kr", "lat_kri", "lat_i_max_nm",
    "pack_low_v", "pack_low_s",
    "calib_gyro_tol_dps", "calib_accel_tol_g", "calib_joint_tol_rad",
    "hold_kp", "hold_kd", "hold_ki",
    "accel_off_x", "accel_off_y", "accel_off_z", "accel_scl_x", "accel_scl_y", "accel_scl_z",
    "steer_mode", "yaw_rate_max_rad_s", "yaw_curv_per_rad", "yaw_stiff_speed_mps",
    "head_kp", "head_ki", "head_i_max_rad", "yaw_rate_ki", "yaw_tau_s", "slope_lean_ff",
    "yaw_min_speed_mps", "steer_lat_rate_max",
    "brake_decel_mps2", "brake_jerk_tau_s", "brake_current_a", "brake_peak_s", "lat_kv",
    "rest_lean_max_rad",
)  # fmt: skip


class RcParams(ctypes.Structure):
    """rc_params: every gain and limit (all float32, SI units; see the header comments)."""

    _fields_ = [(name, ctypes.c_float) for name in PARAM_NAMES]


_libs: dict[Path, ctypes.CDLL] = {}


def load_library(path: Path = LIB_PATH) -> ctypes.CDLL:
    """Open a host build of the core (once per path) and check its struct sizes against
    these declarations."""
    if path in _libs:
        return _libs[path]
    if not path.exists():
        raise FirmwareError(f"firmware library {path} is not built: run `make firmware`")
    lib = ctypes.CDLL(str(path))
    lib.rc_abi_version.restype = ctypes.c_uint32
    lib.rc_abi_version.argtypes = []
    if lib.rc_abi_version() != ABI_VERSION:
        raise FirmwareError(
            f"{path} has ABI {lib.rc_abi_version()}, sim/firmware.py expects {ABI_VERSION}: "
            "run `make firmware`"
        )
    lib.rc_sizeof.restype = ctypes.c_uint32
    lib.rc_sizeof.argtypes = [ctypes.c_int]
    for which, struct in ((1, RcInputs), (2, RcOutputs), (3, RcParams)):
        if lib.rc_sizeof(which) != ctypes.sizeof(struct):
            raise FirmwareError(
                f"{path} does not match sim/firmware.py ({struct.__name__} is "
                f"{lib.rc_sizeof(which)} bytes there, {ctypes.sizeof(struct)} here): "
                "run `make firmware`"
            )
    lib.rc_params_default.argtypes = [ctypes.c_void_p]
    lib.rc_params_default.restype = None
    for scale in (lib.rc_steer_full_scale, lib.rc_escon_full_scale):
        scale.argtypes = [ctypes.c_void_p]
        scale.restype = ctypes.c_float
    lib.rc_init.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    lib.rc_init.restype = ctypes.c_int
    lib.rc_link_sizeof.restype = ctypes.c_uint32
    lib.rc_link_init.argtypes = [ctypes.c_void_p, ctypes.c_uint8, ctypes.c_uint8]
    lib.rc_link_init.restype = None
    lib.rc_link_rx.argtypes = [
        ctypes.c_void_p,
        ctypes.c_void_p,
        ctypes.c_char_p,
        ctypes.c_uint16,
        ctypes.c_uint32,
    ]
    lib.rc_link_rx.restype = None
    lib.rc_link_tx.argtypes = [ctypes.c_void_p] * 5 + [ctypes.c_uint16, ctypes.c_uint32]
    lib.rc_link_tx.restype = ctypes.c_uint16
    lib.rc_tick.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    lib.rc_tick.restype = None
    if not hasattr(lib, "rc_link_signing_set"):
        raise FirmwareError(f"{path} predates MAVLink signing: run `make firmware`")
    lib.rc_link_signing_set.argtypes = [
        ctypes.c_void_p,
        ctypes.c_char_p,
        ctypes.c_uint8,
        ctypes.c_uint64,
    ]
    lib.rc_link_signing_set.restype = None
    lib.rc_link_signing_config.argtypes = [ctypes.c_void_p, ctypes.c_uint8, ctypes.c_uint8]
    lib.rc_link_signing_config.restype = None
    lib.rc_link_signing_off.argtypes = [ctypes.c_void_p]
    lib.rc_link_signing_off.restype = None
    lib.rc_link_signing_timestamp.argtypes = [ctypes.c_void_p, ctypes.c_uint32]
    lib.rc_link_signing_timestamp.restype = ctypes.c_uint64
    lib.rc_link_counter.argtypes = [ctypes.c_void_p, ctypes.c_int]
    lib.rc_link_counter.restype = ctypes.c_uint32
    _libs[path] = lib
    return lib


def default_params() -> dict[str, float]:
    """The core's tuned parameter table, by name (float32 values as float)."""
    lib = load_library()
    p = RcParams()
    lib.rc_params_default(ctypes.byref(p))
    return {name: float(getattr(p, name)) for name in PARAM_NAMES}


def params_of(p: RcParams) -> dict[str, float]:
    """An rc_params struct as a name -> value table."""
    return {name: float(getattr(p, name)) for name in PARAM_NAMES}


def _struct(params: dict[str, float]) -> RcParams:
    return RcParams(**{name: params[name] for name in PARAM_NAMES})


def steer_full_scale(params: dict[str, float]) -> float:
    """What MANUAL_CONTROL y = +-1000 means under ``params`` (a full table by name): the
    yaw-rate limit (rad/s) or the lateral angle limit (rad), as the core reads its
    steer_mode (rc_steer_full_scale)."""
    return float(load_library().rc_steer_full_scale(ctypes.byref(_struct(params))))


def escon_full_scale(params: dict[str, float]) -> float:
    """The ESCON set-value full scale ``params`` asks for, A (rc_escon_full_scale: the larger
    of the continuous and the braking current limit)."""
    return float(load_library().rc_escon_full_scale(ctypes.byref(_struct(params))))


LINK_COUNTERS = (
    "frames_ok", "frames_bad", "frames_ignored", "sign_unsigned", "sign_bad", "sign_replay",
    "sign_skipped",
)  # fmt: skip
"""rc_link's counters in enum rc_link_counter_id order (firmware/include/rover_link.h)."""


class FirmwareCore:
    """One instance of the C core: its context buffer, input and output structs.

    ``inputs_i16`` (12 int16: pendulum gyro, accel, differential gyro, accel), ``encoders``
    (2 int32) and ``adc`` (2 uint16) are numpy views straight into the input struct, so the
    caller fills them without per-field ctypes calls; ``tick`` then runs one control period.
    The radio is a MAVLink byte stream: ``link_rx`` feeds what arrived, ``link_tx`` collects
    what the core sends after a tick.
    """

    TX_CAPACITY = 512  # bytes the core may send per tick (several NRF24 packets' worth)

    def __init__(
        self, overrides: dict[str, float] | None = None, system_id: int = 1, component_id: int = 1
    ) -> None:
        lib = load_library()
        self._lib = lib
        self.params = RcParams()
        lib.rc_params_default(ctypes.byref(self.params))
        for name, value in (overrides or {}).items():
            if name not in PARAM_NAMES:
                raise FirmwareError(f"unknown firmware parameter {name!r}")
            if not math.isfinite(value):
                raise FirmwareError(f"firmware parameter {name} must be finite, got {value}")
            setattr(self.params, name, value)
        self._ctx = ctypes.create_string_buffer(lib.rc_sizeof(0))
        if lib.rc_init(self._ctx, ctypes.byref(self.params)) != 0:
            raise FirmwareError("the firmware refused its parameters (a gain or limit <= 0)")
        self.inputs = RcInputs()
        self.outputs = RcOutputs()
        self._link = ctypes.create_string_buffer(lib.rc_link_sizeof())
        lib.rc_link_init(self._link, system_id, component_id)
        self._tx = ctypes.create_string_buffer(self.TX_CAPACITY)
        self.system_id = system_id
        raw = (ctypes.c_uint8 * ctypes.sizeof(RcInputs)).from_buffer(self.inputs)
        buf = np.frombuffer(raw, dtype=np.uint8)
        self.t_us = buf[0:4].view(np.uint32)
        self.inputs_i16 = buf[4:28].view(np.int16)
        self.encoders = buf[28:36].view(np.int32)
        self.adc = buf[36:40].view(np.uint16)
        out_raw = (ctypes.c_uint8 * ctypes.sizeof(RcOutputs)).from_buffer(self.outputs)
        out_buf = np.frombuffer(out_raw, dtype=np.uint8)
        self.currents = out_buf[0:8].view(np.float32)
        self.estimates = out_buf[12:].view(np.float32)  # OUTPUT_FLOATS, in order
        self._p_ctx = ctypes.cast(self._ctx, ctypes.c_void_p)
        self._p_in = ctypes.cast(ctypes.pointer(self.inputs), ctypes.c_void_p)
        self._p_out = ctypes.cast(ctypes.pointer(self.outputs), ctypes.c_void_p)
        self._p_link = ctypes.cast(self._link, ctypes.c_void_p)
        self._p_tx = ctypes.cast(self._tx, ctypes.c_void_p)

    @property
    def tick_s(self) -> float:
        """Control period the core is tuned for, s."""
        return float(self.params.tick_s)

    def link_rx(self, data: bytes, now_us: int) -> None:
        """Bytes the rover's radio received at ``now_us`` (µs since boot): MAVLink frames,
        possibly cut or corrupted; the core parses and acts on whole, valid frames. Called
        every tick, with no bytes too: a signed frame held over from the last tick (over its
        check budget) is checked then."""
        if not data:
            self._lib.rc_link_rx(self._p_link, self._p_ctx, b"", 0, now_us & 0xFFFFFFFF)
        for k in range(0, len(data), 0xFFFF):
            chunk = data[k : k + 0xFFFF]
            self._lib.rc_link_rx(self._p_link, self._p_ctx, chunk, len(chunk), now_us & 0xFFFFFFFF)

    def link_tx(self, now_us: int) -> bytes:
        """The MAVLink frames the core sends after the tick at ``now_us`` (telemetry due,
        acks, parameter values), as bytes for the radio."""
        n = self._lib.rc_link_tx(
            self._p_link,
            self._p_ctx,
            self._p_in,
            self._p_out,
            self._p_tx,
            self.TX_CAPACITY,
            now_us & 0xFFFFFFFF,
        )
        return self._tx.raw[:n]

    def tick(self, adc_fresh: bool) -> None:
        """Run one control tick on the inputs already written into the views."""
        self.inputs.adc_fresh = 1 if adc_fresh else 0
        self._lib.rc_tick(self._p_ctx, self._p_in, self._p_out)

    def enable_signing(
        self,
        key: bytes,
        link_id: int = 0,
        timestamp: int = 0,
        checks_per_tick: int = 0,
        sign_all: bool = False,
    ) -> None:
        """Turn the link's MAVLink v2 signing on (rc_link_signing_set, docs/signing.md): a 32-byte
        secret key, our link id (0..255) and our starting timestamp (10 µs units since
        2015-01-01 UTC). From then on only frames signed with ``key`` and fresh are obeyed, at
        most ``checks_per_tick`` signature checks a tick (the rest dropped and counted as
        ``sign_skipped``; the Mega's firmware uses 1, the twin's default 0 is no limit); the
        low-rate telemetry goes out signed, the high-rate streams too with ``sign_all``
        (rc_link_signing_config)."""
        key = bytes(key)
        if len(key) != 32 or not any(key):
            raise FirmwareError("a signing key is 32 bytes, not all zero")
        if not (0 <= link_id <= 255 and 0 <= timestamp < 1 << 48):
            raise FirmwareError(f"signing link id {link_id} or timestamp {timestamp} out of range")
        if not 0 <= checks_per_tick <= 255:
            raise FirmwareError(f"signature checks per tick {checks_per_tick} not in 0..255")
        self._lib.rc_link_signing_set(self._p_link, key, link_id, timestamp)
        self._lib.rc_link_signing_config(self._p_link, checks_per_tick, 1 if sign_all else 0)

    def disable_signing(self) -> None:
        """Turn signing off (rc_link_signing_off): frames taken unchecked, sent unsigned."""
        self._lib.rc_link_signing_off(self._p_link)

    def signing_timestamp(self, now_us: int) -> int:
        """The link's own signing timestamp at ``now_us`` (10 µs units since 2015-01-01)."""
        return int(self._lib.rc_link_signing_timestamp(self._p_link, now_us & 0xFFFFFFFF))

    def link_counters(self) -> dict[str, int]:
        """The link's frame counters (LINK_COUNTERS): frames parsed, bad, ignored, and those
        signing refused by reason."""
        return {
            name: int(self._lib.rc_link_counter(self._p_link, k))
            for k, name in enumerate(LINK_COUNTERS)
        }

    @property
    def mode(self) -> str:
        """The core's mode after the last tick."""
        return MODES[self.outputs.mode]
