"""A connection through fingerd's gate: how a process of another user than the daemon's reaches a
hand (docs/access.md). The daemon listens on two Unix sockets, `<dir>/<instance>.command` and
`<dir>/<instance>.watch`, whose groups say who may connect; frames are a little-endian u32 kind
and u32 length, then the payload: a wire type's bytes, as in shared memory. The constants are the
Rust crate's (`softfinger_shared::gate`; a test compares them)."""

from __future__ import annotations

import ctypes
import os
import socket
import stat
import struct
import time
from collections import deque
from typing import Optional, TypeVar

from . import _wire as wire

SOCKET_DIR = "/run/softfinger"
SOCKET_DIR_ENV = "SOFTFINGER_SOCKET_DIR"
COMMAND_GROUP = "softfinger"
WATCH_GROUP = "softfinger-watch"
MAX_CONNECTIONS = 32
HEADER_LEN = 8
MAX_PAYLOAD = wire.CONFIG_TEXT_LEN

# Frame kinds.
SETPOINT = 1
REPLY = 2
STATUS = 3
TELEMETRY = 4
WATCH_TELEMETRY = 5
EVENT = 6
CLOSED = 7
CONFIG_REQUEST = 8
CONFIG = 9

# Why the daemon closed a connection: the first byte of a CLOSED frame.
CLOSED_PROTOCOL = 1
CLOSED_LIMIT = 2
CLOSED_SHUTDOWN = 3

# Most statuses, verdicts and events kept unread; most telemetry samples.
KEPT = 64
TELEMETRY_KEPT = 4096


class Ended(Exception):
    """The connection ended: `why` is one of "gone", "restarted", "limit", "protocol"."""

    def __init__(self, why: str, text: str) -> None:
        super().__init__(text)
        self.why = why


class NotAMember(Exception):
    """Neither socket lets this user in."""


def socket_dir() -> str:
    return os.environ.get(SOCKET_DIR_ENV) or SOCKET_DIR


def socket_path(instance: str, access: str) -> str:
    return os.path.join(socket_dir(), f"{instance}.{access}")


Payload = TypeVar("Payload", bound=ctypes.Structure)


def _read(payload: bytes, kind: type[Payload]) -> Optional[Payload]:
    if len(payload) != ctypes.sizeof(kind):
        return None
    return kind.from_buffer_copy(payload)


class GateLink:
    """One connection through the gate, keeping what arrived by kind until asked for."""

    def __init__(self, instance: str, sock: socket.socket, path: str, access: str) -> None:
        self.instance = instance
        self.access = access
        self._sock = sock
        self._path = path
        self._buffer = bytearray()
        self.statuses: deque[wire.Status] = deque(maxlen=KEPT)
        self.replies: deque[wire.SetpointReply] = deque(maxlen=KEPT)
        self.telemetry: deque[wire.Telemetry] = deque(maxlen=TELEMETRY_KEPT)
        self.events: deque[int] = deque(maxlen=KEPT)
        self.config: Optional[str] = None
        self._ended: Optional[Ended] = None

    @staticmethod
    def for_instance(instance: str) -> Optional["GateLink"]:
        """The connection to `instance` through the gate, if this process must take it: when the
        instance's command socket is there and another user's."""
        command = socket_path(instance, "command")
        try:
            info = os.lstat(command)
        except OSError:
            return None
        if not stat.S_ISSOCK(info.st_mode) or info.st_uid == os.geteuid():
            return None
        for access in ("command", "watch"):
            path = socket_path(instance, access)
            sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            try:
                sock.connect(path)
            except PermissionError:
                sock.close()
                continue
            except OSError as e:
                sock.close()
                raise Ended("gone", f"no fingerd is running on instance {instance!r} ({path} takes no connection: {e})")
            return GateLink(instance, sock, path, access)
        raise NotAMember(
            f"permission denied on {command}: this user may not reach instance {instance!r}; join group "
            f"{COMMAND_GROUP} to command it, or {WATCH_GROUP} to watch it "
            f"(`sudo usermod -aG {COMMAND_GROUP} $USER`, then log in again)"
        )

    def again(self) -> "GateLink":
        """Another connection to the same daemon (for telemetry, or events)."""
        link = GateLink.for_instance(self.instance)
        if link is None:
            raise Ended("gone", f"fingerd on {self.instance!r} has gone")
        return link

    def close(self) -> None:
        self._sock.close()

    def send(self, kind: int, payload: bytes = b"") -> None:
        self.failed()
        try:
            self._sock.sendall(struct.pack("<II", kind, len(payload)) + payload)
        except OSError:
            self._ended = self._ending()
            self.failed()

    def failed(self) -> None:
        if self._ended is not None:
            raise Ended(self._ended.why, str(self._ended))

    def poll(self) -> None:
        """Reads what arrived, without waiting; raises once the connection has ended."""
        self._read(0.0)
        self.failed()

    def sleep(self, until: float) -> None:
        """Waits until something arrives or `until` (time.monotonic) passes."""
        self._read(max(until - time.monotonic(), 0.0))
        self.failed()

    def _read(self, wait_s: float) -> None:
        if self._ended is not None:
            return
        self._sock.settimeout(wait_s if wait_s > 0 else 0.0)
        try:
            data = self._sock.recv(65536)
        except (BlockingIOError, socket.timeout, InterruptedError):
            data = None
        except OSError:
            data = b""
        if data == b"":
            self._ended = self._ending()
        elif data:
            self._buffer += data
        while len(self._buffer) >= HEADER_LEN:
            kind, length = struct.unpack_from("<II", self._buffer)
            if length > MAX_PAYLOAD:
                self._ended = Ended("protocol", f"a frame of kind {kind} claims {length} bytes")
                return
            if len(self._buffer) < HEADER_LEN + length:
                return
            payload = bytes(self._buffer[HEADER_LEN : HEADER_LEN + length])
            del self._buffer[: HEADER_LEN + length]
            self._take(kind, payload)

    def _take(self, kind: int, payload: bytes) -> None:
        if kind == STATUS and (status := _read(payload, wire.Status)) is not None:
            self.statuses.append(status)
        elif kind == REPLY and (reply := _read(payload, wire.SetpointReply)) is not None:
            self.replies.append(reply)
        elif kind == TELEMETRY and (sample := _read(payload, wire.Telemetry)) is not None:
            self.telemetry.append(sample)
        elif kind == EVENT and len(payload) == 8:
            self.events.append(struct.unpack("<Q", payload)[0])
        elif kind == CONFIG:
            self.config = payload.decode("utf-8", "replace")
        elif kind == CLOSED:
            code, text = (payload[0] if payload else 0), payload[1:].decode("utf-8", "replace")
            if code == CLOSED_SHUTDOWN:
                self._ended = Ended("gone", f"fingerd on {self.instance!r} has gone (it shut down)")
            elif code == CLOSED_LIMIT:
                self._ended = Ended("limit", f"too many gate connections on instance {self.instance!r}: {text}")
            else:
                self._ended = Ended("protocol", f"fingerd on {self.instance!r} closed the connection: {text}")

    def _ending(self) -> Ended:
        """A connection closed with no word: a daemon that listens again restarted, else it went."""
        probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            probe.connect(self._path)
            return Ended("restarted", f"fingerd on {self.instance!r} restarted since this client connected")
        except OSError:
            return Ended("gone", f"fingerd on {self.instance!r} has gone (its process ended) while this client used it")
        finally:
            probe.close()
