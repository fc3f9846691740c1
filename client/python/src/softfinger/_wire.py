"""The payloads of fingerd's protocol 2 as ctypes structures, byte for byte as docs/ipc.md lays
them out, with the iceoryx2 type names the daemon's services expect."""

from __future__ import annotations

import ctypes

PROTOCOL_VERSION = 3
MAX_FINGERS = 8
NAME_LEN = 16
REASON_LEN = 96
CONFIG_TEXT_LEN = 65536


class FingerName(ctypes.Structure):
    """ASCII letters, digits, '_' or '-', NUL-padded (a 16-character name has no NUL)."""

    _fields_ = [("bytes", ctypes.c_uint8 * NAME_LEN)]

    @staticmethod
    def of(name: str) -> "FingerName":
        data = name.encode("ascii")
        field = FingerName()
        ctypes.memmove(field.bytes, data, len(data))
        return field

    def text(self) -> str:
        return bytes(self.bytes).split(b"\0", 1)[0].decode("ascii", "replace")


class Setpoint(ctypes.Structure):
    """A command for one finger: the request of the service `command` (72 bytes)."""

    _fields_ = [
        ("version", ctypes.c_uint16),
        ("kind", ctypes.c_uint8),
        ("priority", ctypes.c_uint8),
        ("lease_ms", ctypes.c_uint32),
        ("finger", FingerName),
        ("client_id", ctypes.c_uint64),
        ("sequence", ctypes.c_uint64),
        ("timestamp_ns", ctypes.c_uint64),
        ("angle_deg", ctypes.c_double),
        ("pressure_kpa", ctypes.c_double),
        ("epoch", ctypes.c_uint32),
        ("_reserved", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "softfinger::Command"


class SetpointReply(ctypes.Structure):
    """The daemon's verdict on one command: the response of `command` (136 bytes)."""

    _fields_ = [
        ("version", ctypes.c_uint16),
        ("accepted", ctypes.c_uint8),
        ("reason_code", ctypes.c_uint8),
        ("epoch", ctypes.c_uint32),
        ("client_id", ctypes.c_uint64),
        ("sequence", ctypes.c_uint64),
        ("finger", FingerName),
        ("reason", ctypes.c_uint8 * REASON_LEN),
    ]

    @staticmethod
    def type_name() -> str:
        return "softfinger::SetpointReply"

    def reason_text(self) -> str:
        return bytes(self.reason).split(b"\0", 1)[0].decode("utf-8", "replace")


class FingerTelemetry(ctypes.Structure):
    """One finger in one telemetry sample (104 bytes)."""

    _fields_ = [
        ("setpoint_deg", ctypes.c_double),
        ("plan_deg", ctypes.c_double),
        ("theta_est_deg", ctypes.c_double),
        ("p_ref_kpa", ctypes.c_double),
        ("p_meas_kpa", ctypes.c_double),
        ("z1_kpa", ctypes.c_double),
        ("z2_kpa_per_s", ctypes.c_double),
        ("e_hat_kpa_per_s", ctypes.c_double),
        ("openings_k1", ctypes.c_uint64),
        ("openings_k2", ctypes.c_uint64),
        ("faults", ctypes.c_uint32),
        ("mode", ctypes.c_uint8),
        ("k1", ctypes.c_uint8),
        ("k2", ctypes.c_uint8),
        ("_reserved", ctypes.c_uint8),
        ("theta_true_deg", ctypes.c_double),
        ("leak_ratio", ctypes.c_double),
    ]


class LoopTiming(ctypes.Structure):
    """The loop's timing in one telemetry sample (32 bytes)."""

    _fields_ = [
        ("period_ns", ctypes.c_uint64),
        ("wake_latency_ns", ctypes.c_uint64),
        ("execution_ns", ctypes.c_uint64),
        ("overruns", ctypes.c_uint64),
    ]


class Telemetry(ctypes.Structure):
    """One sample of the whole hand (888 bytes)."""

    _fields_ = [
        ("version", ctypes.c_uint16),
        ("finger_count", ctypes.c_uint8),
        ("_reserved", ctypes.c_uint8 * 5),
        ("cycle", ctypes.c_uint64),
        ("t_ns", ctypes.c_uint64),
        ("timing", LoopTiming),
        ("finger", FingerTelemetry * MAX_FINGERS),
    ]

    @staticmethod
    def type_name() -> str:
        return "softfinger::Telemetry"


class FingerStatus(ctypes.Structure):
    """A finger's configuration and state in the status (88 bytes)."""

    _fields_ = [
        ("name", FingerName),
        ("min_angle_deg", ctypes.c_double),
        ("max_angle_deg", ctypes.c_double),
        ("max_pressure_kpa", ctypes.c_double),
        ("setpoint_deg", ctypes.c_double),
        ("owner_client_id", ctypes.c_uint64),
        ("lease_left_ms", ctypes.c_uint64),
        ("setpoints_accepted", ctypes.c_uint64),
        ("setpoints_refused", ctypes.c_uint64),
        ("faults", ctypes.c_uint32),
        ("mode", ctypes.c_uint8),
        ("owner_priority", ctypes.c_uint8),
        ("_reserved", ctypes.c_uint8 * 2),
    ]


class Status(ctypes.Structure):
    """The hand's configuration, state and loop statistics (760 bytes)."""

    _fields_ = [
        ("version", ctypes.c_uint16),
        ("finger_count", ctypes.c_uint8),
        ("real_time", ctypes.c_uint8),
        ("epoch", ctypes.c_uint32),
        ("rate_hz", ctypes.c_double),
        ("cycles", ctypes.c_uint64),
        ("overruns", ctypes.c_uint64),
        ("max_wake_latency_ns", ctypes.c_uint64),
        ("max_execution_ns", ctypes.c_uint64),
        ("telemetry_dropped", ctypes.c_uint64),
        ("finger", FingerStatus * MAX_FINGERS),
    ]

    @staticmethod
    def type_name() -> str:
        return "softfinger::Status"


class ConfigRequest(ctypes.Structure):
    """Asks for the daemon's configuration: the request of the service `config` (8 bytes)."""

    _fields_ = [("version", ctypes.c_uint16), ("_reserved", ctypes.c_uint8 * 6)]

    @staticmethod
    def type_name() -> str:
        return "softfinger::ConfigRequest"


class ConfigText(ctypes.Structure):
    """The configuration in effect as TOML: the response of `config` (65544 bytes)."""

    _fields_ = [
        ("version", ctypes.c_uint16),
        ("truncated", ctypes.c_uint8),
        ("_reserved", ctypes.c_uint8),
        ("len", ctypes.c_uint32),
        ("text", ctypes.c_uint8 * CONFIG_TEXT_LEN),
    ]

    @staticmethod
    def type_name() -> str:
        return "softfinger::ConfigText"


SIZES = {ConfigRequest: 8, ConfigText: 8 + CONFIG_TEXT_LEN, Setpoint: 72, SetpointReply: 136, FingerTelemetry: 104, Telemetry: 888, FingerStatus: 88, Status: 760}
