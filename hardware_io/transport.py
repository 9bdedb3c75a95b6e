"""Links to the rig: a serial line (pyserial) or UDP, both carrying the frames of
:mod:`hardware_io.protocol` (COBS-framed, 0x00-delimited).

URLs: ``serial:///dev/ttyUSB0?baud=115200`` and ``udp://HOST:PORT`` (the rig's address;
the PC binds an ephemeral port). The virtual rig (``ip3d rig``) serves both.
"""
from __future__ import annotations

import select
import socket
import urllib.parse
from dataclasses import dataclass

__all__ = ["LinkError", "Link", "UdpLink", "SerialLink", "open_link", "parse_url"]


class LinkError(ConnectionError):
    """A link could not be opened or failed (names the URL)."""


@dataclass(frozen=True)
class Url:
    scheme: str
    host: str = ""
    port: int = 0
    path: str = ""
    baud: int = 115200


def parse_url(url: str) -> Url:
    """Check and split a rig URL."""
    parts = urllib.parse.urlparse(url)
    if parts.scheme == "udp":
        if not parts.hostname or not parts.port:
            raise LinkError(f"{url}: a UDP rig URL is udp://HOST:PORT")
        return Url("udp", parts.hostname, parts.port)
    if parts.scheme == "serial":
        query = urllib.parse.parse_qs(parts.query)
        try:
            baud = int(query.get("baud", ["115200"])[0])
        except ValueError:
            raise LinkError(f"{url}: baud must be an integer") from None
        if not parts.path:
            raise LinkError(f"{url}: a serial rig URL is serial:///dev/ttyUSB0?baud=115200")
        return Url("serial", path=parts.path, baud=baud)
    raise LinkError(f"{url}: unknown scheme {parts.scheme!r} (use serial:// or udp://)")


class Link:
    """A byte link: ``send(frame)``, ``receive(timeout) -> bytes`` (b"" when nothing came)."""

    url: str

    def send(self, data: bytes) -> None:
        raise NotImplementedError

    def receive(self, timeout: float) -> bytes:
        raise NotImplementedError

    def close(self) -> None:
        pass


class UdpLink(Link):
    """One datagram per frame, to the rig's address."""

    def __init__(self, url: str, host: str, port: int):
        self.url = url
        self.address = (host, port)
        self.socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.socket.bind(("0.0.0.0" if host not in ("127.0.0.1", "localhost") else "127.0.0.1", 0))
        self.socket.setblocking(False)

    def send(self, data: bytes) -> None:
        try:
            self.socket.sendto(data, self.address)
        except OSError as error:
            raise LinkError(f"{self.url}: send failed: {error}") from None

    def receive(self, timeout: float) -> bytes:
        # select() waits (with sub-millisecond resolution, unlike a socket timeout, which
        # rounds up to whole milliseconds); then drain without blocking
        if timeout > 0:
            readable, _, _ = select.select([self.socket], [], [], timeout)
            if not readable:
                return b""
        chunks = []
        try:
            while True:
                data, _ = self.socket.recvfrom(65536)
                chunks.append(data)
        except BlockingIOError:
            pass
        except ConnectionRefusedError:  # ICMP port unreachable: the rig is not there (yet)
            pass
        except OSError as error:
            raise LinkError(f"{self.url}: receive failed: {error}") from None
        return b"".join(chunks)

    def close(self) -> None:
        self.socket.close()


class SerialLink(Link):
    """A serial line through pyserial (also a pseudo-terminal of the virtual rig)."""

    def __init__(self, url: str, path: str, baud: int):
        import serial

        self.url = url
        try:
            self.port = serial.Serial(path, baudrate=baud, timeout=0)
        except (serial.SerialException, OSError) as error:
            raise LinkError(f"{url}: cannot open {path}: {error}") from None

    def send(self, data: bytes) -> None:
        try:
            self.port.write(data)
        except Exception as error:  # serial.SerialException, OSError
            raise LinkError(f"{self.url}: write failed: {error}") from None

    def receive(self, timeout: float) -> bytes:
        try:
            self.port.timeout = max(timeout, 0.0)
            first = self.port.read(1)
            if not first:
                return b""
            return first + self.port.read(self.port.in_waiting or 0)
        except Exception as error:
            raise LinkError(f"{self.url}: read failed: {error}") from None

    def close(self) -> None:
        self.port.close()


def open_link(url: str) -> Link:
    """Open the link a rig URL names."""
    parsed = parse_url(url)
    if parsed.scheme == "udp":
        return UdpLink(url, parsed.host, parsed.port)
    return SerialLink(url, parsed.path, parsed.baud)
