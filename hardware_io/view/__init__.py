"""The live view of a run in the browser (``ip3d bridge --view``, ``ip3d rig --view``).

The loop writes into a :class:`~ip3d.hardware_io.view.channel.ViewChannel` (shared memory, never
waiting); :class:`LiveView` starts the server process (:mod:`ip3d.hardware_io.view.server`) that
reads it and serves the page (:mod:`ip3d.hardware_io.view.page`'s files, plotted with the
vendored uPlot). See docs/bridge.md, "Live view".
"""
from __future__ import annotations

import json
import socket
import subprocess
import sys

from ip3d.hardware_io.view.channel import ViewChannel

__all__ = ["LiveView", "ViewChannel", "parse_address", "DEFAULT_HOST"]

DEFAULT_HOST = "127.0.0.1"  # this machine only, unless the user names another address
SERVER_EXIT_S = 5.0  # [s] for the server to send the last messages and end after the run


def parse_address(text: str, option: str = "--view") -> tuple[str, int]:
    """``[HOST:]PORT`` -> (host, port); OptionError naming ``option`` for anything else.

    >>> parse_address("8080")
    ('127.0.0.1', 8080)
    >>> parse_address("0.0.0.0:8080")
    ('0.0.0.0', 8080)
    """
    from ip3d.hardware_io.options import OptionError

    host, _, port = str(text).rpartition(":")
    host = host.strip("[]") or DEFAULT_HOST
    try:
        number = int(port)
    except ValueError:
        number = -1
    if not 0 <= number <= 65535:
        raise OptionError(f"{option} {text!r}: expected [HOST:]PORT with a port 0..65535 (0: one the system picks)")
    return host, number


class LiveView:
    """A channel and the server process that serves it at ``address`` (``[HOST:]PORT``).

    The listening socket is bound here, so a port in use is an :class:`OptionError` (naming
    ``option``) before the run opens anything, and port 0 gets a free port (``url``).
    ``layout``: the page's plots and the record's ``columns`` (:mod:`ip3d.hardware_io.view.layout`).
    """

    def __init__(self, address: str, layout: dict, option: str = "--view"):
        from ip3d.hardware_io.options import OptionError

        host, port = parse_address(address, option)
        try:
            family = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)[0][0]
            listening = socket.socket(family, socket.SOCK_STREAM)
        except (OSError, socket.gaierror) as error:
            raise OptionError(f"{option} {address}: {error.strerror or error}") from None
        try:
            listening.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            listening.bind((host, port))
            listening.listen(16)
        except OSError as error:
            listening.close()
            raise OptionError(f"{option} {address}: cannot listen there ({error.strerror or error})") from None
        bound = listening.getsockname()
        self.url = f"http://{f'[{bound[0]}]' if ':' in bound[0] else bound[0]}:{bound[1]}/"
        self.channel = ViewChannel(layout["columns"])
        try:
            self.process = subprocess.Popen(
                [sys.executable, "-m", "ip3d.hardware_io.view.server", str(self.channel.fd), str(listening.fileno()),
                 json.dumps(layout)], pass_fds=(self.channel.fd, listening.fileno()), stdin=subprocess.DEVNULL)
        except OSError:
            self.channel.close()
            raise
        finally:
            listening.close()  # the server's copy listens

    def close(self) -> None:
        """The run is over: the server sends the pages what is left and ends (killed if it
        does not within :data:`SERVER_EXIT_S`)."""
        self.channel.close()
        try:
            self.process.wait(SERVER_EXIT_S)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
