"""The view server: a process of its own that reads a :class:`~ip3d.hardware_io.view.channel.ViewChannel`
and serves the page, its scripts and a WebSocket stream to browsers (ASGI on uvicorn).

Run by :class:`ip3d.hardware_io.view.ViewServer` as ``python -m ip3d.hardware_io.view.server CHANNEL_FD
SOCKET_FD LAYOUT_JSON``; it inherits the channel's memory and the listening socket, so the
address is known (and a port in use refused) before it starts. It runs at a lower priority
than the loop (nice), and whatever a browser does (slow, gone, many of them) stays in
this process.

The stream (one WebSocket per page, ``/stream``), JSON text messages:

- ``layout``: once, the plots and the record's columns (:mod:`ip3d.hardware_io.view.layout`);
- ``records``: the new records, thinned to :data:`PLOT_RATE_HZ` (columns of the layout), and
  the figures of every record since the start (``stats``);
- ``state``: the run's state, its stop reason and messages;
- ``frame``: a camera frame's detection and window, followed by one binary message, its PNG;
- ``closed``: the run is over (the last records and state were sent before it).

The page sends ``{"stop": true}`` for the Stop button (``POST /stop`` does the same) and
``{"took": "records" or "frames", "count": N}`` when it has taken the N-th of them: at
most :data:`IN_FLIGHT` records messages and one frame are on the way to a page, so a slow
page falls behind by no more (each has its own budget: records cannot starve frames).
"""
from __future__ import annotations

import asyncio
import json
import math
import os
import socket
import sys
from importlib import resources

import numpy as np

from ip3d.hardware_io.view.channel import ViewReader

__all__ = ["Hub", "make_app", "main", "PLOT_RATE_HZ", "POLL_HZ"]

POLL_HZ = 60  # reads of the channel per second, each a message to every page that took the last: a
#              page draws a frame per message, so the plots can keep 30 frames/s with margin
PLOT_RATE_HZ = 100  # records per second kept for the plots (a 10 s window: 1000 points a trace, about a
#                    point a pixel; a software-rendered canvas draws each segment)
HISTORY_S = 10.0  # [s] of records a page gets when it connects
HISTOGRAM_BIN_S = 1e-5  # [s] the resolution of the period and latency percentiles
HISTOGRAM_MAX_S = 0.5  # [s] the largest period or latency told apart (longer ones count in the last bin)
FRAME_POLL_S = 0.1  # [s] how often a new camera frame is looked for
IN_FLIGHT = 2  # records messages sent to a page and not yet acknowledged by it (frames: 1)
CLOSING_S = 3.0  # [s] the pages have after the run to take what is left (within LiveView's SERVER_EXIT_S)

STATIC = {  # path -> (package resource, content type)
    "/": ("page/index.html", "text/html; charset=utf-8"),
    "/view.js": ("page/view.js", "text/javascript; charset=utf-8"),
    "/view.css": ("page/view.css", "text/css; charset=utf-8"),
    "/uPlot.iife.min.js": ("vendor/uplot/dist/uPlot.iife.min.js", "text/javascript; charset=utf-8"),
    "/uPlot.min.css": ("vendor/uplot/dist/uPlot.min.css", "text/css; charset=utf-8"),
    "/uPlot.LICENSE": ("vendor/uplot/LICENSE", "text/plain; charset=utf-8"),
}


def resource(name: str) -> bytes:
    """A file of the view's package data (the page, the vendored uPlot)."""
    return resources.files("ip3d.hardware_io.view").joinpath(name).read_bytes()


class Histogram:
    """Counts of durations [s] in bins of :data:`HISTOGRAM_BIN_S`, for percentiles over a
    whole run in constant memory."""

    def __init__(self):
        self.counts = np.zeros(int(HISTOGRAM_MAX_S / HISTOGRAM_BIN_S) + 1, np.int64)
        self.total = 0

    def add(self, values: np.ndarray) -> None:
        values = values[np.isfinite(values)]
        if len(values):
            bins = np.clip((values / HISTOGRAM_BIN_S).astype(np.int64), 0, len(self.counts) - 1)
            np.add.at(self.counts, bins, 1)
            self.total += len(values)

    def percentile(self, share: float) -> float:
        """The duration [s] below which ``share`` (0..1) of them lie (the bin's upper edge); NaN without any."""
        if not self.total:
            return math.nan
        index = int(np.searchsorted(np.cumsum(self.counts), math.ceil(share * self.total)))
        return (index + 1) * HISTOGRAM_BIN_S


class Hub:
    """Reads the channel :data:`POLL_HZ` times a second and keeps what the pages are sent:
    the thinned records of the last :data:`HISTORY_S`, the run's figures, the state, the
    newest frame."""

    def __init__(self, reader: ViewReader, layout: dict):
        self.reader = reader
        self.layout = layout
        self.columns = layout["columns"]
        self.sent = [self.columns.index(name) for name in layout["sent"]]  # the columns pages get
        stats = layout.get("stats", {})
        self._period = self.columns.index(stats["period"]) if "period" in stats else None
        self._miss = self.columns.index(stats["miss"]) if "miss" in stats else None
        self._latency = self.columns.index(stats["latency"]) if "latency" in stats else None
        self.periods, self.latencies = Histogram(), Histogram()
        self.cycles = self.misses = 0
        self.batches: list[tuple[int, list]] = []  # (number, rows) of the last HISTORY_S, thinned
        self.number = 0  # of the newest batch
        self._last_key = -math.inf
        self.state = {"state": "idle", "reason": "", "ok": None, "messages": []}
        self.state_number = 0
        self.frame = None  # (number, meta, png)
        self.closed = False
        self.pages = 0  # pages connected now
        self._polled: asyncio.Event | None = None  # set at the end of each poll of the pump

    async def next_poll(self) -> None:
        """Wait for the pump's next poll (at most two poll periods: a page's acknowledgement or
        its going away is looked at by then even if the pump stalls)."""
        if self._polled is None:
            self._polled = asyncio.Event()
        try:
            await asyncio.wait_for(self._polled.wait(), 2 / POLL_HZ)
        except asyncio.TimeoutError:
            pass

    def polled(self) -> None:
        """Wake the pages' streams: what the poll took is theirs to send."""
        if self._polled is not None:
            self._polled.set()
            self._polled = asyncio.Event()

    def poll(self) -> None:
        """Take what the loop wrote since the last poll."""
        closing = self.reader.closing  # before the reads: what was written before the close is taken
        rows = self.reader.records()
        if len(rows):
            self._account(rows)
            t = rows[:, 0]
            keys = np.floor(t * PLOT_RATE_HZ)
            keep = np.concatenate(([keys[0] > self._last_key], keys[1:] > keys[:-1]))
            self._last_key = keys[-1]
            kept = rows[keep][:, self.sent]
            if len(kept):
                self.number += 1
                self.batches.append((self.number, _finite_lists(kept)))
                newest = t[-1]
                while self.batches and self.batches[0][1][0][-1] < newest - HISTORY_S:
                    self.batches.pop(0)
        state = self.reader.state()
        if state is not None:
            self.state = state
            self.state_number += 1
        if closing:
            self.closed = True

    def _account(self, rows: np.ndarray) -> None:
        self.cycles += len(rows)
        if self._period is not None:
            self.periods.add(rows[1:, self._period] if self.cycles == len(rows) else rows[:, self._period])
        if self._miss is not None:
            self.misses += int(np.nansum(rows[:, self._miss]))
        if self._latency is not None:
            self.latencies.add(rows[:, self._latency])

    def stats(self) -> dict:
        """The run's figures so far (times in ms; None where there is no value yet)."""
        def ms(value):
            return None if math.isnan(value) else round(value * 1e3, 3)

        return {"cycles": self.cycles, "late": self.misses, "period_p99_ms": ms(self.periods.percentile(0.99)),
                "latency_p50_ms": ms(self.latencies.percentile(0.5)),
                "latency_p99_ms": ms(self.latencies.percentile(0.99)), "lost": self.reader.lost}

    def poll_frame(self) -> None:
        """Encode the newest frame the loop handed over (PNG: lossless, the page shows the
        pixels the loop measured)."""
        import cv2

        taken = self.reader.frame()
        if taken is None:
            return
        meta, image = taken
        ok, png = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, 1])
        if ok:
            meta = {key: (None if isinstance(v, float) and math.isnan(v) else v) for key, v in meta.items()}
            meta["window"] = [None if math.isnan(v) else v for v in meta["window"]]
            number = self.frame[0] + 1 if self.frame else 1
            self.frame = (number, meta, png.tobytes())


def _finite_lists(rows: np.ndarray) -> list:
    """Columns as lists, NaN and infinities as None (JSON has no NaN)."""
    return [[None if not math.isfinite(v) else v for v in column] for column in rows.T.tolist()]


def make_app(hub: Hub):
    """The ASGI application: the static files, ``POST /stop`` and the ``/stream`` WebSocket."""

    async def app(scope, receive, send):
        if scope["type"] == "lifespan":
            while True:
                message = await receive()
                if message["type"] == "lifespan.startup":
                    await send({"type": "lifespan.startup.complete"})
                elif message["type"] == "lifespan.shutdown":
                    await send({"type": "lifespan.shutdown.complete"})
                    return
        if scope["type"] == "http":
            await _http(scope, receive, send)
        elif scope["type"] == "websocket":
            await _stream(scope, receive, send)

    async def _http(scope, receive, send):
        path, method = scope["path"], scope["method"]
        if path == "/stop" and method == "POST":
            hub.reader.ask_stop()
            await _respond(send, 200, b"stop asked\n", "text/plain; charset=utf-8")
        elif path in STATIC and method in ("GET", "HEAD"):
            name, kind = STATIC[path]
            await _respond(send, 200, resource(name), kind)
        else:
            await _respond(send, 404, b"not found\n", "text/plain; charset=utf-8")

    async def _stream(scope, receive, send):
        message = await receive()
        if message["type"] != "websocket.connect":
            return
        await send({"type": "websocket.accept"})
        flow = dict.fromkeys(("records", "records_taken", "frames", "frames_taken"), 0)  # sent, and taken by the page
        listener = asyncio.create_task(_listen(receive, flow))
        hub.pages += 1
        hub.reader.watched(hub.pages)
        try:
            await send_text(send, {"type": "layout", **hub.layout})
            sent_batch, sent_state, sent_frame = 0, 0, 0
            while True:
                # a page gets records and frames as fast as it takes them (it acknowledges each):
                # a slow one gets fewer, larger batches instead of a backlog that delays its Stop
                ready = flow["records"] - flow["records_taken"] < IN_FLIGHT
                batches = [rows for number, rows in hub.batches if number > sent_batch] if ready else []
                if batches:
                    sent_batch = hub.batches[-1][0]
                    columns = [sum((rows[i] for rows in batches), []) for i in range(len(hub.layout["sent"]))]
                    await send_text(send, {"type": "records", "columns": columns, "stats": hub.stats()})
                    flow["records"] += 1
                if hub.state_number != sent_state:
                    sent_state = hub.state_number
                    await send_text(send, {"type": "state", **hub.state})
                if hub.frame is not None and hub.frame[0] != sent_frame and flow["frames"] - flow["frames_taken"] < 1:
                    sent_frame, meta, png = hub.frame
                    await send_text(send, {"type": "frame", **meta})
                    await send({"type": "websocket.send", "bytes": png})
                    flow["frames"] += 1
                if hub.closed:
                    await send_text(send, {"type": "closed", "stats": hub.stats()})
                    break
                if listener.done():  # the page went away
                    return
                await hub.next_poll()  # right after the pump's next poll: no second clock to beat against
            await send({"type": "websocket.close", "code": 1000})
        except (OSError, RuntimeError):  # the page went away while we sent
            return
        finally:
            hub.pages -= 1
            hub.reader.watched(hub.pages)
            listener.cancel()

    async def _listen(receive, flow):
        while True:
            message = await receive()
            if message["type"] == "websocket.disconnect":
                return
            text = message.get("text")
            if text:
                try:
                    asked = json.loads(text)
                except ValueError:
                    continue
                if isinstance(asked, dict) and asked.get("stop") is True:
                    hub.reader.ask_stop()
                elif isinstance(asked, dict) and asked.get("took") in ("records", "frames") and \
                        isinstance(asked.get("count"), int):
                    key = asked["took"] + "_taken"
                    flow[key] = max(flow[key], asked["count"])

    return app


async def send_text(send, data: dict) -> None:
    await send({"type": "websocket.send", "text": json.dumps(data, allow_nan=False)})


async def _respond(send, status: int, body: bytes, kind: str) -> None:
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", kind.encode()), (b"content-length", str(len(body)).encode()),
                            (b"cache-control", b"no-store")]})
    await send({"type": "http.response.body", "body": body})


async def _pump(hub: Hub, server, parent: int) -> None:
    """Poll the channel until the run is over (or the loop's process is gone), then let the
    pages take the last messages and end the server."""
    loop = asyncio.get_running_loop()
    next_frame = 0.0
    next_poll = loop.time()
    while not hub.closed:
        hub.poll()
        if loop.time() >= next_frame:
            hub.poll_frame()
            next_frame = loop.time() + FRAME_POLL_S
        if os.getppid() != parent:  # the loop's process died without closing the channel
            hub.closed = True
        hub.polled()
        # a fixed rate (a late poll does not push the later ones back), never two at once
        next_poll = max(next_poll + 1 / POLL_HZ, loop.time())
        await asyncio.sleep(next_poll - loop.time())
    hub.poll_frame()
    hub.polled()
    # the pages get the last records, the stop's state and "closed" (a slow page's backlog first)
    last = loop.time() + CLOSING_S
    while hub.pages and loop.time() < last:
        await asyncio.sleep(0.05)
    server.should_exit = True


def main(argv=None) -> int:
    import uvicorn

    channel_fd, socket_fd, layout = argv or sys.argv[1:]
    os.nice(5)  # below the loop when it runs in the normal class too (FIFO is above any nice)
    reader = ViewReader(int(channel_fd))
    hub = Hub(reader, json.loads(layout))
    listening = socket.socket(fileno=int(socket_fd))
    server = uvicorn.Server(uvicorn.Config(make_app(hub), log_level="warning", lifespan="on",
                                           ws="websockets-sansio", ws_ping_interval=None))

    async def serve():
        pump = asyncio.create_task(_pump(hub, server, os.getppid()))
        await server.serve(sockets=[listening])
        pump.cancel()

    asyncio.run(serve())
    return 0


if __name__ == "__main__":
    sys.exit(main())
