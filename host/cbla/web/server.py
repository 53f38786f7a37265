"""`cbla web`: a live page of the whole sculpture (Starlette + uvicorn).

One thread reads the bus (python-can) into a LiveView; the page gets
server-sent events (`/api/stream`) a few times a second with what changed.
Tree dumps and configuration go out on the same bus through a Requester
that takes its replies from the reader thread instead of reading the bus.

Access: without --allow-config the configuration endpoints answer 403 and
send nothing. With it, a random token is printed at start and every
configuration request must carry it (cookie set by opening the printed URL,
or an `X-CBLA-Token` / `Authorization: Bearer` header), else 401. When the
server listens on anything but loopback, every request needs the token.
"""

from __future__ import annotations

import asyncio
import hmac
import ipaddress
import json
import queue
import secrets
import signal
import socket
import sys
import threading
import time
from pathlib import Path
from urllib.parse import parse_qs

import can
from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.requests import Request
from starlette.responses import (
    FileResponse,
    JSONResponse,
    RedirectResponse,
    Response,
    StreamingResponse,
)
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from cbla import config as C
from cbla.bus import ids
from cbla.bus.proto import pb
from cbla.errors import (
    BoardBusy,
    BoardTimeout,
    BusLost,
    CblaError,
    ListenError,
    RecordingError,
    ReplyRejected,
    UnknownTarget,
    UsageError,
    most_specific,
)
from cbla.params import PARAMS, UNITS
from cbla.requester import CONFIG_RETRIES, CONFIG_TIMEOUT_S, HEARD_ALL_AFTER_S, TREE_TIMEOUT_S, Requester
from cbla.transport import bus_alive, open_bus
from cbla.tree import request_tree
from cbla.web import options
from cbla.web.state import LiveView, json_safe

STATIC = Path(__file__).parent / "static"
TOKEN_COOKIE = "cbla_token"
TOKEN_HEADER = "x-cbla-token"
MAX_BODY = 16 * 1024
LOOPBACK_NAMES = ("localhost",)
# What a failed request answers over HTTP (the most specific class first
# wins, as for exit codes); anything else is a 500.
HTTP_STATUS = {
    BoardBusy: 429,
    BoardTimeout: 504,
    ReplyRejected: 409,
    UnknownTarget: 404,
    UsageError: 400,
    BusLost: 503,
}
# Requests that cost bus traffic: what the page's users (holding the token)
# may ask at once and per second, and what anybody else may (a tree dump on
# a loopback server without --allow-config) -- separate, so a flood of the
# second kind cannot hold up the first.
AUTHORIZED_IN_FLIGHT, AUTHORIZED_RATE_PER_S, AUTHORIZED_BURST = 4, 10.0, 20
ANONYMOUS_IN_FLIGHT, ANONYMOUS_RATE_PER_S, ANONYMOUS_BURST = 2, 2.0, 4
# How long a request of the token's holders waits for another one to the same board.
BOARD_WAIT_S = 5.0
# Log downloads at once; each holds a 29-byte-a-frame copy of what it sends.
MAX_DOWNLOADS = 2


def is_loopback(host: str) -> bool:
    if host in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


class Access:
    """Who may do what. `token` is None when nothing needs one."""

    def __init__(self, allow_config: bool, bind: str, token: str | None = None):
        self.allow_config = allow_config
        self.token_everywhere = not is_loopback(bind)
        needs = allow_config or self.token_everywhere
        self.token = (token or secrets.token_urlsafe(18)) if needs else None

    def presented(self, headers, cookies: dict, query: str) -> str | None:
        auth = headers.get("authorization", "")
        if auth.lower().startswith("bearer "):
            return auth[7:].strip()
        if headers.get(TOKEN_HEADER):
            return headers.get(TOKEN_HEADER)
        q = parse_qs(query).get("token")
        if q:
            return q[0]
        return cookies.get(TOKEN_COOKIE)

    def valid(self, presented: str | None) -> bool:
        return (
            self.token is not None
            and presented is not None
            and hmac.compare_digest(presented.encode(), self.token.encode())
        )


class AccessMiddleware:
    """Pure ASGI (keeps the event stream unbuffered): 401 without the token
    where one is needed, 403 for configuration when it is not allowed."""

    def __init__(self, app, access: Access):
        self.app = app
        self.access = access

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        request = Request(scope)
        path = scope["path"]
        a = self.access
        ok = a.valid(a.presented(request.headers, request.cookies, scope.get("query_string", b"").decode()))
        if not a.token_everywhere and not is_loopback(_host_name(request.headers.get("host", ""))):
            # A loopback server answers only to loopback names: a web page
            # elsewhere cannot reach it through a rebound DNS name.
            return await _deny(403, "unexpected Host header for a loopback server", scope, receive, send)
        why = cross_origin(request.headers, scope["method"], path)
        if why is not None:
            # Another site's page (a fetch, a form, an <img>) must not make
            # this server use the bus or its memory, token or not.
            return await _deny(403, why, scope, receive, send)
        if path.startswith("/api/config"):
            if not a.allow_config:
                return await _deny(
                    403, "configuration is off: start `cbla web` with --allow-config", scope, receive, send
                )
            if not ok:
                return await _deny(
                    401, "configuration needs the access token printed by `cbla web`", scope, receive, send
                )
        elif a.token_everywhere and not ok:
            return await _deny(
                401, "this server needs the access token: open the URL `cbla web` printed", scope, receive, send
            )
        await self.app(scope, receive, send)


# Where another site may still send the browser (a link to the page).
NAVIGABLE_FROM_ELSEWHERE = ("/", "/favicon.ico")


def cross_origin(headers, method: str, path: str) -> str | None:
    """Why a request comes from another site's page, or None. Browsers send
    `Origin` on cross-origin fetches and every POST, and `Sec-Fetch-Site` on
    every request to a trustworthy origin (loopback is one); tools such as
    curl or python-can's users send neither and are not affected."""
    site = headers.get("sec-fetch-site")
    if site is not None and site not in ("same-origin", "none"):
        if method == "GET" and headers.get("sec-fetch-mode") == "navigate" and path in NAVIGABLE_FROM_ELSEWHERE:
            return None
        return f"cross-site request refused (Sec-Fetch-Site: {site}); open the page itself"
    origin = headers.get("origin")
    if origin is not None:
        host = headers.get("host", "")
        if origin.lower() not in (f"http://{host}".lower(), f"https://{host}".lower()):
            return f"cross-origin request refused (Origin {origin} is not this server)"
    return None


class BusBudget:
    """At most `in_flight` requests on the bus at once and `rate_per_s` a
    second on average (bursts of `burst`); beyond, a request is refused at
    once (HTTP 429) instead of queueing: a flood cannot exhaust the worker
    threads or the bus. Used from the event loop only."""

    def __init__(self, in_flight: int, rate_per_s: float, burst: int, clock=time.monotonic):
        self.in_flight = in_flight
        self.rate_per_s = rate_per_s
        self.burst = burst
        self.clock = clock
        self.tokens = float(burst)
        self.stamp = clock()
        self.busy = 0
        self.refused = 0

    def take(self) -> str | None:
        """None when the request may go; else why not (it was not counted)."""
        now = self.clock()
        self.tokens = min(float(self.burst), self.tokens + (now - self.stamp) * self.rate_per_s)
        self.stamp = now
        if self.busy >= self.in_flight:
            self.refused += 1
            return f"{self.busy} requests to the boards are under way; try again in a moment"
        if self.tokens < 1.0:
            self.refused += 1
            return f"more than {self.rate_per_s:g} requests to the boards a second; try again in a moment"
        self.tokens -= 1.0
        self.busy += 1
        return None

    def give_back(self) -> None:
        self.busy -= 1


def to_json(obj) -> str:
    return json.dumps(json_safe(obj), separators=(",", ":"), allow_nan=False)


def _host_name(host: str) -> str:
    if host.startswith("["):
        return host[1 : host.find("]")] if "]" in host else host
    return host.rsplit(":", 1)[0] if host.count(":") == 1 else host


async def _deny(status: int, text: str, scope, receive, send):
    await JSONResponse({"error": text}, status_code=status)(scope, receive, send)


class BusRequester(Requester):
    """A Requester on the bus the reader thread owns: sends under a lock and
    takes the records addressed to the host from the LiveView, not the bus."""

    def __init__(self, bus: can.BusABC, host_id: int, view: LiveView, send_lock: threading.Lock):
        super().__init__(bus, host_id)
        self.view = view
        self.send_lock = send_lock
        self.queue = view.add_waiter(lambda rec: rec["destination"] == host_id)

    def close(self) -> None:
        self.view.remove_waiter(self.queue)

    def send(self, kind, board, message) -> None:
        with self.send_lock:
            super().send(kind, board, message)

    def absent(self, board: int) -> bool:
        """This requester sees only replies to the host: whether a board is on
        the bus is what the page's view has heard of every frame."""
        heard = self.view.heard_boards()
        return bool(heard) and board not in heard and self.view.now() >= HEARD_ALL_AFTER_S

    def next_record(self, timeout: float):
        try:
            return self.queue.get(timeout=timeout)
        except queue.Empty:
            if self.view.bus_lost:
                raise BusLost(f"bus lost: {self.view.bus_lost}") from None
            return None


class WebApp:
    def __init__(
        self,
        bus: can.BusABC,
        view: LiveView,
        access: Access,
        host_id: int,
        layout: dict[int, tuple[float, float]] | None = None,
        push_interval: float = options.PUSH_INTERVAL_S,
        stale_after: float = options.STALE_AFTER_S,
        request_timeout: float = CONFIG_TIMEOUT_S,
        request_retries: int = CONFIG_RETRIES,
        tree_timeout: float = TREE_TIMEOUT_S,
        tree_retries: int = options.TREE_RETRIES,
        reopen=None,
        replay: str | None = None,
    ):
        self.bus = bus
        # Opens the bus again after it was lost (None: a lost bus stays lost).
        self.reopen = reopen
        self.replay = replay  # the recording played into the page, or None for a live bus
        self.view = view
        self.access = access
        self.host_id = host_id
        self.layout = layout or {}
        self.push_interval = push_interval
        self.stale_after = stale_after
        self.request_timeout = request_timeout
        self.request_retries = request_retries
        self.tree_timeout = tree_timeout
        self.tree_retries = tree_retries
        self.send_lock = threading.Lock()
        # One request per board at a time: its replies are told apart by board only.
        self.board_locks = {b: threading.Lock() for b in range(ids.MIN_NODE_ID, ids.MAX_NODE_ID + 1)}
        self.budgets = {
            True: BusBudget(AUTHORIZED_IN_FLIGHT, AUTHORIZED_RATE_PER_S, AUTHORIZED_BURST),
            False: BusBudget(ANONYMOUS_IN_FLIGHT, ANONYMOUS_RATE_PER_S, ANONYMOUS_BURST),
        }
        self.downloads = 0
        self.downloads_refused = 0
        self.stop = threading.Event()
        self.reader_errors = 0
        self.shutting_down = lambda: False  # run_web: true once uvicorn is asked to stop
        self.reader = threading.Thread(target=self._read_bus, name="cbla-web-bus", daemon=True)
        routes = [
            Route("/", self.index),
            Route("/favicon.ico", lambda request: Response(status_code=204)),
            Route("/api/info", self.info),
            Route("/api/state", self.state),
            Route("/api/stream", self.stream),
            Route("/api/tree/{board:int}/{node:int}", self.tree),
            Route("/api/tree/{board:int}/{node:int}/latest", self.tree_latest),
            Route("/api/log", self.log),
            Route("/api/config/{board:int}/{node:int}", self.config, methods=["GET", "POST"]),
            Mount("/static", StaticFiles(directory=STATIC), name="static"),
        ]
        self.app = AccessMiddleware(Starlette(routes=routes), access)

    # ---------------------------------------------------------------- bus
    def start(self) -> None:
        self.reader.start()

    def _read_bus(self) -> None:
        while not self.stop.is_set():
            why = self._read_until_lost()
            if why is None:
                return  # stopped
            self._lost(why)
            if self.reopen is None or not self._reconnect(why):
                return

    def _read_until_lost(self) -> str | None:
        """Feeds the view until the bus goes; why it went, or None when stopped."""
        last_check = time.monotonic()
        while not self.stop.is_set():
            try:
                msg = self.bus.recv(timeout=0.2)
            except can.CanError as e:
                return str(e)
            if msg is None:
                if getattr(self.bus, "finished", False):
                    return f"end of the recording ({self.view.frames_total} frames replayed)"
                if time.monotonic() - last_check > 0.5:
                    last_check = time.monotonic()
                    if not bus_alive(self.bus):
                        return "the server closed the connection"
                continue
            try:
                self.view.on_frame(msg)
            except Exception as e:  # a defect must not freeze the page: report it, keep reading
                self.reader_errors += 1
                if self.reader_errors == 1:
                    print(
                        f"cbla web: frame {msg} not handled: {type(e).__name__}: {e} (please report)",
                        file=sys.stderr,
                        flush=True,
                    )
        return None

    def _reconnect(self, why: str) -> bool:
        """Opens the bus again, waiting RECONNECT_FIRST_S, then twice as long
        after every failure up to RECONNECT_MAX_S. True once it is back."""
        try:
            self.bus.shutdown()
        except Exception:  # the old connection is gone already
            pass
        delay = options.RECONNECT_FIRST_S
        while not self.stop.is_set():
            self.view.next_try_t = self.view.now() + delay
            if self.stop.wait(delay):
                return False
            try:
                bus = self.reopen()
            except CblaError as e:
                self.view.bus_lost = f"{why}; retrying: {e}"
                delay = min(delay * 2.0, options.RECONNECT_MAX_S)
                continue
            self.bus = bus
            self.view.next_try_t = None
            self.view.bus_lost = None
            self.view.reconnects += 1
            print(f"cbla web: bus back (reconnect {self.view.reconnects})", file=sys.stderr, flush=True)
            return True
        return False

    def _lost(self, why: str) -> None:
        self.view.bus_lost = why
        then = "reconnecting with back-off" if self.reopen is not None else "the page shows it"
        print(f"cbla web: bus lost: {why}; {then}, Ctrl-C to stop", file=sys.stderr, flush=True)

    def _request(self, board: int, node: int, work, wait_s: float = 0.0):
        """Runs `work(requester)` for one board, in a worker thread, waiting
        up to `wait_s` for a request to the same board to end."""
        C.check_target(board, node)
        if self.replay is not None:
            raise UsageError(f"this page replays {self.replay}: there is no bus to ask")
        if self.view.bus_lost:
            raise BusLost(f"bus lost: {self.view.bus_lost}")
        lock = self.board_locks[board]
        if not (lock.acquire(timeout=wait_s) if wait_s > 0 else lock.acquire(blocking=False)):
            raise BoardBusy(f"board {board} is busy with another request; try again in a moment")
        req = BusRequester(self.bus, self.host_id, self.view, self.send_lock)
        try:
            return work(req)
        except (OSError, can.CanError) as e:
            raise BusLost(f"bus lost: {e}") from None
        finally:
            req.close()
            lock.release()

    # ---------------------------------------------------------------- pages
    async def index(self, request: Request) -> Response:
        token = request.query_params.get("token")
        if token is not None and self.access.valid(token):
            # Keep the token in a cookie and drop it from the address bar.
            r = RedirectResponse("/", status_code=303)
            r.set_cookie(TOKEN_COOKIE, token, httponly=True, samesite="strict")
            return r
        return FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-store"})

    async def info(self, request: Request) -> Response:
        authorized = self.access.valid(self.access.presented(request.headers, request.cookies, request.url.query))
        return JSONResponse(
            {
                "config_allowed": self.access.allow_config,
                "authorized": authorized,
                "layout": {str(k): v for k, v in self.layout.items()},
                "params": list(PARAMS.values()),
                "param_units": UNITS,  # shown beside each value (proto/cbla.proto, wire_param unit)
                "push_interval_s": self.push_interval,
                "stale_after_s": self.stale_after,
                "host_id": self.host_id,
                "replay": self.replay,
                "reconnect_first_s": options.RECONNECT_FIRST_S,
                "reconnect_max_s": options.RECONNECT_MAX_S,
            }
        )

    def _json(self, obj, status: int = 200, headers: dict | None = None) -> Response:
        return Response(to_json(obj), status_code=status, media_type="application/json", headers=headers)

    async def state(self, request: Request) -> Response:
        return self._json(self.view.snapshot(0))

    async def stream(self, request: Request) -> Response:
        async def events():
            since = 0
            while True:
                snap = self.view.snapshot(since)
                since = snap["seq"]
                yield f"data: {to_json(snap)}\n\n"
                await asyncio.sleep(self.push_interval)
                if self.shutting_down() or await request.is_disconnected():
                    return

        return StreamingResponse(
            events(), media_type="text/event-stream", headers={"Cache-Control": "no-store", "X-Accel-Buffering": "no"}
        )

    async def _on_bus(self, request: Request, board: int, node: int, work):
        """Runs `work` for one board in a worker thread, within the budget of
        the requester's kind (token or not); a refused one raises BoardBusy."""
        authorized = self._authorized(request)
        budget = self.budgets[authorized]
        why = budget.take()
        if why is not None:
            raise BoardBusy(why)
        # The token's holders wait for the board (their few requests are
        # bounded); anybody else is refused at once rather than hold a thread.
        try:
            return await run_in_threadpool(self._request, board, node, work, BOARD_WAIT_S if authorized else 0.0)
        finally:
            budget.give_back()

    def _authorized(self, request: Request) -> bool:
        return self.access.valid(self.access.presented(request.headers, request.cookies, request.url.query))

    async def tree(self, request: Request) -> Response:
        board, node = request.path_params["board"], request.path_params["node"]
        try:
            dump = await self._on_bus(
                request,
                board,
                node,
                lambda req: request_tree(req, board, node, self.tree_timeout, self.tree_retries),
            )
        except CblaError as e:
            return self._error(e)
        heard = self.view.latest_tree(board, node)  # the same dump, stamped when the reader completed it
        return self._json(heard if heard is not None and heard["dump_id"] == dump["dump_id"] else dump)

    async def tree_latest(self, request: Request) -> Response:
        dump = self.view.latest_tree(request.path_params["board"], request.path_params["node"])
        if dump is None:
            return self._json({"error": "no tree of this node heard yet"}, 404)
        return self._json(dump)

    async def log(self, request: Request) -> Response:
        try:
            since = float(request.query_params.get("since", "0"))
        except ValueError:
            return self._json({"error": "since must be a number (server seconds)"}, 400)
        if self.downloads >= MAX_DOWNLOADS:
            self.downloads_refused += 1
            return self._json(
                {"error": f"{self.downloads} log downloads are under way; try again when one is done"},
                429,
                headers={"Retry-After": "5"},
            )
        self.downloads += 1
        try:
            # A compact copy (29 bytes a frame, taken in a few ms under the
            # view's lock), written out in chunks by a worker thread: the event
            # loop never formats, so every other request and stream goes on.
            frames, truncated = await run_in_threadpool(self.view.frame_copy_since, since)
        except BaseException:
            self.downloads -= 1
            raise
        chunks = frames.log_chunks()

        async def body():
            try:
                while True:
                    chunk = await run_in_threadpool(next, chunks, None)
                    if chunk is None or self.shutting_down():
                        return
                    yield chunk
            finally:
                self.downloads -= 1

        name = time.strftime("cbla-web-%Y%m%d-%H%M%S.log")
        return StreamingResponse(
            body(),
            media_type="text/plain",
            headers={
                "Content-Disposition": f'attachment; filename="{name}"',
                "X-CBLA-Frames": str(len(frames)),
                "X-CBLA-Truncated": "1" if truncated else "0",
            },
        )

    async def config(self, request: Request) -> Response:
        board, node = request.path_params["board"], request.path_params["node"]
        if request.method == "GET":
            work = self._config_get(board, node)
        else:
            body = await request.body()
            if len(body) > MAX_BODY:
                return self._json({"error": "request too large"}, 413)
            try:
                data = json.loads(body or b"{}")
                items = [f"{k}={v}" for k, v in dict(data.get("values", {})).items()]
                if "telemetry_decimation" in data:
                    items.append(f"{C.TELEMETRY_KEY}={data['telemetry_decimation']}")
            except (ValueError, TypeError, AttributeError):
                return self._json({"error": 'expected JSON {"values": {"name": number, ...}}'}, 400)
            try:
                values, decimation = C.parse_assignments(items, None)
            except CblaError as e:
                return self._error(e)
            work = self._config_set(board, node, values, decimation)
        try:
            m, rec = await self._on_bus(request, board, node, work)
        except CblaError as e:
            return self._error(e)
        out = C.reply_dict(m, rec, None)
        if not m.accepted:
            out["reason"] = C.reason_of(m)
            return self._json(out, 409)
        return self._json(out)

    def _config_get(self, board: int, node: int):
        return lambda req: C.request_reply(
            req, ids.Kind.CONFIG_GET, board, pb.ConfigGet(node=node), node, self.request_timeout, self.request_retries
        )

    def _config_set(self, board: int, node: int, values: dict, decimation: int | None):
        return lambda req: C.apply_config(
            req, board, node, values, decimation, self.request_timeout, self.request_retries
        )

    def _error(self, e: CblaError) -> Response:
        status = most_specific(HTTP_STATUS, e, 500)
        return self._json({"error": str(e)}, status, headers={"Retry-After": "1"} if status == 429 else None)


class ReplayBus(can.BusABC):
    """A recording played back in real time (`cbla web --replay`): frames come
    out at their recorded pace (times `speed`); nothing can be sent."""

    def __init__(self, path: Path, speed: float = 1.0):
        from cbla.logging_ import iter_frames

        self.path = path
        self.speed = speed
        self.finished = False
        self._frames = iter_frames(path)  # RecordingError for a file it cannot read
        self._first = next(self._frames, None)
        if self._first is None:
            raise RecordingError(f"{path}: no frames to replay")
        self._pending: can.Message | None = self._first
        self._start = time.monotonic()
        super().__init__(channel="replay")

    def _recv_internal(self, timeout):
        if self._pending is None:
            self._pending = next(self._frames, None)
            if self._pending is None:
                self.finished = True
                time.sleep(min(timeout or 0.0, 0.2))
                return None, False
        due = self._start + float(self._pending.timestamp) / self.speed
        wait = due - time.monotonic()
        if timeout is not None and wait > timeout:
            time.sleep(max(timeout, 0.0))
            return None, False
        if wait > 0:
            time.sleep(wait)
        msg, self._pending = self._pending, None
        msg.timestamp = time.time()  # heard now, as a live frame
        return msg, False

    def send(self, msg, timeout=None):
        raise can.CanOperationError(f"a replay of {self.path} cannot send")


def listen_socket(bind: str, port: int) -> socket.socket:
    """The page's listening socket, opened here so that a busy port or a bad
    address is a clear error before anything else starts."""
    family = socket.AF_INET6 if ":" in bind else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind((bind, port))
    except OSError as e:
        sock.close()
        raise ListenError(f"cannot listen on {bind}:{port}: {e.strerror or e}") from None
    return sock


def run_web(
    opts,
    bind: str,
    port: int,
    allow_config: bool,
    layout: Path | None,
    keep_frames: int,
    push_interval: float,
    stale_after: float,
    open_browser: bool,
    replay: Path | None = None,
    speed: float = 1.0,
) -> None:
    import uvicorn

    from cbla.web.state import load_layout

    positions = load_layout(layout) if layout else {}
    access = Access(allow_config, bind)
    sock = listen_socket(bind, port)
    try:
        bus = ReplayBus(replay, speed) if replay is not None else open_bus(opts)
    except CblaError:
        sock.close()
        raise
    view = LiveView(bitrate=opts.bitrate, keep_frames=keep_frames, host_id=opts.host_id)
    if replay is not None:
        view.source = f"replay of {replay.name}"
    web = WebApp(
        bus,
        view,
        access,
        opts.host_id,
        positions,
        push_interval,
        stale_after,
        reopen=None if replay is not None else (lambda: open_bus(opts)),
        replay=str(replay) if replay is not None else None,
    )
    web.start()
    host = f"[{bind}]" if ":" in bind else bind
    url = f"http://{host}:{port}/"
    if access.token:
        print(f"cbla web: access token {access.token}", flush=True)
        url += f"?token={access.token}"
    print(f"cbla web: open {url}  ({'configuration allowed' if allow_config else 'read-only'})", flush=True)
    if open_browser:
        import webbrowser

        webbrowser.open(url)
    server = uvicorn.Server(
        uvicorn.Config(
            web.app,
            host=bind,
            port=port,
            log_level="warning",
            access_log=False,
            lifespan="off",
            timeout_graceful_shutdown=2,
        )
    )
    web.shutting_down = lambda: server.should_exit  # the event streams end themselves on Ctrl-C
    # uvicorn catches SIGINT/SIGTERM while it runs and raises them again when
    # it is done; these handlers take that second delivery, so Ctrl-C and
    # SIGTERM end with exit 0 after the bus is closed, as for `cbla log`.
    quiet = {s: signal.signal(s, lambda *_: None) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        server.run(sockets=[sock])
    finally:
        for s, h in quiet.items():
            signal.signal(s, h)
        web.stop.set()
        web.reader.join(timeout=2.0)
        bus.shutdown()
        sock.close()
