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
import io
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
from cbla.params import PARAMS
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
HTTP_STATUS = {BoardTimeout: 504, ReplyRejected: 409, UnknownTarget: 404, UsageError: 400, BusLost: 503}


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

    def _request(self, board: int, node: int, work):
        """Runs `work(requester)` for one board, in a worker thread."""
        C.check_target(board, node)
        if self.replay is not None:
            raise UsageError(f"this page replays {self.replay}: there is no bus to ask")
        if self.view.bus_lost:
            raise BusLost(f"bus lost: {self.view.bus_lost}")
        lock = self.board_locks[board]
        if not lock.acquire(timeout=5.0):
            raise BoardBusy(f"board {board} is busy with another request")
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
                "push_interval_s": self.push_interval,
                "stale_after_s": self.stale_after,
                "host_id": self.host_id,
                "replay": self.replay,
                "reconnect_first_s": options.RECONNECT_FIRST_S,
                "reconnect_max_s": options.RECONNECT_MAX_S,
            }
        )

    def _json(self, obj, status: int = 200) -> Response:
        return Response(to_json(obj), status_code=status, media_type="application/json")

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

    async def tree(self, request: Request) -> Response:
        board, node = request.path_params["board"], request.path_params["node"]
        try:
            dump = await run_in_threadpool(
                self._request,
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
        frames, truncated = self.view.frames_since(since)
        buf = io.StringIO()
        writer = can.CanutilsLogWriter(buf, channel="can0")
        for msg in frames:
            writer.on_message_received(msg)
        name = time.strftime("cbla-web-%Y%m%d-%H%M%S.log")
        return Response(
            buf.getvalue(),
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
            m, rec = await run_in_threadpool(self._request, board, node, work)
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
        return self._json({"error": str(e)}, status)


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
