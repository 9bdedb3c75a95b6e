"""Links to the rig: a serial line (pyserial) or UDP, both carrying the frames of
:mod:`ip3d.hardware_io.protocol` (COBS-framed, 0x00-delimited).

URLs: ``serial:///dev/ttyUSB0?baud=115200`` and ``udp://HOST:PORT`` (the rig's address;
the PC binds an ephemeral port and takes datagrams from that address only). The virtual
rig (``ip3d rig``) serves both. ``receive`` gives decoded frames: a UDP datagram is one
frame on its own, a serial line a stream of 0x00-terminated frames.
"""
from __future__ import annotations

import select
import socket
import urllib.parse
from dataclasses import dataclass

from ip3d.hardware_io import protocol as P

__all__ = ["LinkError", "Link", "UdpLink", "SerialLink", "open_link", "parse_url", "resolve_udp"]


class LinkError(ConnectionError):
    """A link could not be opened or failed (names the URL)."""


DEFAULT_BAUD = 921600  # docs/protocol.md section 3: what 1 kHz telemetry needs
MAX_BAUD = 2**31 - 1  # the largest rate the serial drivers take (pyserial overflows above)


@dataclass(frozen=True)
class Url:
    scheme: str
    host: str = ""
    port: int = 0
    path: str = ""
    baud: int = DEFAULT_BAUD


def parse_url(url: str) -> Url:
    """Check and split a rig (or camera) URL.

    Raises
    ------
    LinkError
        Not ``udp://HOST:PORT`` (PORT 1..65535) or ``serial://PATH[?baud=N]`` (N 1..2^31-1);
        the message names the URL and what is wrong.
    """
    parts = urllib.parse.urlparse(url)
    if parts.scheme == "udp":
        try:
            port = parts.port
        except ValueError:  # out of 0..65535 or not a number
            port = None
        if not parts.hostname or not port or parts.path not in ("", "/") or parts.query:
            raise LinkError(f"{url}: a UDP URL is udp://HOST:PORT with PORT 1..65535")
        return Url("udp", parts.hostname, port)
    if parts.scheme == "serial":
        try:
            query = urllib.parse.parse_qs(parts.query, keep_blank_values=True, strict_parsing=bool(parts.query))
        except ValueError:
            query = {parts.query: []}
        unknown = sorted(set(query) - {"baud"})
        if unknown:
            raise LinkError(f"{url}: unknown parameter {unknown[0]!r} (a serial rig URL takes only baud)")
        values = query.get("baud", [str(DEFAULT_BAUD)])
        try:
            baud = int(values[0]) if len(values) == 1 else 0
        except ValueError:
            baud = 0
        if not 1 <= baud <= MAX_BAUD:
            raise LinkError(f"{url}: baud must be one integer 1..{MAX_BAUD}, got {', '.join(values)}")
        if not parts.path or parts.netloc:
            raise LinkError(f"{url}: a serial rig URL is serial:///dev/ttyUSB0?baud=115200")
        return Url("serial", path=parts.path, baud=baud)
    raise LinkError(f"{url}: unknown scheme {parts.scheme!r} (use serial:// or udp://)")


def resolve_udp(url: str, host: str, port: int) -> tuple[str, int]:
    """The IPv4 address datagrams from ``host`` come from (to tell the peer's from others)."""
    try:
        return socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)[0][4][:2]
    except (OSError, UnicodeError) as error:
        raise LinkError(f"{url}: cannot resolve {host!r}: {error}") from None


class Link:
    """A link to the rig: ``send(frame bytes)``, ``receive(timeout) -> list[Frame]``.

    ``decoder`` (a :class:`FrameDecoder`) counts what was dropped; ``foreign`` counts the
    datagrams from a host other than the rig (ignored).
    """

    url: str
    decoder: P.FrameDecoder
    foreign: int = 0

    def send(self, data: bytes) -> None:
        raise NotImplementedError

    def receive(self, timeout: float) -> list[P.Frame]:
        raise NotImplementedError

    def close(self) -> None:
        pass


class UdpLink(Link):
    """One datagram per frame, to and from the rig's address; each datagram is decoded on
    its own (docs/protocol.md section 3), and datagrams from other hosts are ignored."""

    def __init__(self, url: str, host: str, port: int):
        self.url = url
        self.address = resolve_udp(url, host, port)
        self.decoder = P.FrameDecoder()
        self.foreign = 0
        self.socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.socket.bind(("127.0.0.1" if self.address[0].startswith("127.") else "0.0.0.0", 0))
        self.socket.setblocking(False)

    def send(self, data: bytes) -> None:
        try:
            self.socket.sendto(data, self.address)
        except OSError as error:
            raise LinkError(f"{self.url}: send failed: {error}") from None

    def receive(self, timeout: float) -> list[P.Frame]:
        # select() waits (with sub-millisecond resolution, unlike a socket timeout, which
        # rounds up to whole milliseconds); then drain without blocking
        if timeout > 0:
            readable, _, _ = select.select([self.socket], [], [], timeout)
            if not readable:
                return []
        frames = []
        try:
            while True:
                data, sender = self.socket.recvfrom(65536)
                if sender[:2] != self.address:
                    self.foreign += 1
                    continue
                frame = self.decoder.feed_datagram(data)
                if frame is not None:
                    frames.append(frame)
        except BlockingIOError:
            pass
        except ConnectionRefusedError:  # ICMP port unreachable: the rig is not there (yet)
            pass
        except OSError as error:
            raise LinkError(f"{self.url}: receive failed: {error}") from None
        return frames

    def close(self) -> None:
        self.socket.close()


class SerialLink(Link):
    """A serial line through pyserial (also a pseudo-terminal of the virtual rig)."""

    def __init__(self, url: str, path: str, baud: int):
        import serial

        self.url = url
        self.decoder = P.FrameDecoder()
        self.foreign = 0
        try:
            self.port = serial.Serial(path, baudrate=baud, timeout=0)
        except (serial.SerialException, OSError, ValueError, OverflowError) as error:
            raise LinkError(f"{url}: cannot open {path}: {error}") from None

    def send(self, data: bytes) -> None:
        try:
            self.port.write(data)
        except Exception as error:  # serial.SerialException, OSError
            raise LinkError(f"{self.url}: write failed: {error}") from None

    def receive(self, timeout: float) -> list[P.Frame]:
        try:
            self.port.timeout = max(timeout, 0.0)
            first = self.port.read(1)
            if not first:
                return []
            data = first + self.port.read(self.port.in_waiting or 0)
        except Exception as error:
            raise LinkError(f"{self.url}: read failed: {error}") from None
        return self.decoder.feed(data)  # a byte stream: frames end at each 0x00

    def close(self) -> None:
        self.port.close()


def open_link(url: str) -> Link:
    """Open the link a rig URL names."""
    parsed = parse_url(url)
    if parsed.scheme == "udp":
        return UdpLink(url, parsed.host, parsed.port)
    return SerialLink(url, parsed.path, parsed.baud)
