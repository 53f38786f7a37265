"""Issue 22 R3 R4 R11: `cbla web` under a careless or hostile load, on the
real application served by the real uvicorn (in a thread, on a loopback
port) over a real python-can bus (`virtual`): downloads stream without
holding up the rest and are bounded, requests that cost bus traffic are
bounded per kind of requester, cross-origin requests are refused, and the
held frames are written out as python-can writes them."""

from __future__ import annotations

import http.client
import io
import itertools
import json
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import can
import pytest
import uvicorn
from test_cli_support import free_port

from cbla.records import Decoder
from cbla.web import server as web_server
from cbla.web.server import Access, WebApp
from cbla.web.state import LiveView

_channels = itertools.count()
HELD = 300_000


class Served:
    def __init__(self, allow_config: bool, keep_frames: int = 1000):
        channel = f"cbla-web-bounds-{next(_channels)}"
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.board_side = can.Bus(interface="virtual", channel=channel)
        self.access = Access(allow_config, "127.0.0.1")
        self.view = LiveView(keep_frames=keep_frames)
        self.web = WebApp(
            self.bus, self.view, self.access, host_id=126, request_timeout=0.3, request_retries=0, tree_timeout=0.5
        )
        self.web.start()
        self.port = free_port()
        self.server = uvicorn.Server(
            uvicorn.Config(self.web.app, host="127.0.0.1", port=self.port, log_level="warning", lifespan="off")
        )
        self.web.shutting_down = lambda: self.server.should_exit
        self.thread = threading.Thread(target=self.server.run, daemon=True)
        self.thread.start()
        end = time.monotonic() + 10
        while not self.server.started and time.monotonic() < end:
            time.sleep(0.02)
        assert self.server.started

    def request(self, path: str, method: str = "GET", headers: dict | None = None, body: bytes | None = None):
        c = http.client.HTTPConnection("127.0.0.1", self.port, timeout=60)
        c.request(method, path, body=body, headers={"Host": f"127.0.0.1:{self.port}", **(headers or {})})
        r = c.getresponse()
        data = r.read()
        c.close()
        return r.status, data

    def sent_kinds(self) -> list[str]:
        dec = Decoder()
        kinds = []
        while (msg := self.board_side.recv(timeout=0.3)) is not None:
            out = dec.push(msg)
            if out is not None:
                kinds.append(out[1]["kind"])
        return kinds

    def close(self):
        self.server.should_exit = True
        self.thread.join(timeout=5)
        self.web.stop.set()
        self.web.reader.join(timeout=2)
        self.bus.shutdown()
        self.board_side.shutdown()


@pytest.fixture
def served():
    made = []

    def make(*args, **kwargs) -> Served:
        made.append(Served(*args, **kwargs))
        return made[-1]

    yield make
    for s in made:
        s.close()


def fill(view: LiveView, n: int) -> list[can.Message]:
    """n frames of a busy bus straight into the view (as its reader thread
    would put them), both identifier kinds, every data length."""
    msgs = [
        can.Message(
            timestamp=1000.0 + k * 0.0005,
            arbitration_id=(0x1000 + k % 97) if k % 11 else 0x123,
            is_extended_id=bool(k % 11),
            data=bytes((k + i) % 256 for i in range(k % 9)),
        )
        for k in range(n)
    ]
    for m in msgs:
        view.on_frame(m)
    return msgs


def test_the_download_is_what_python_can_writes(served):
    s = served(allow_config=False, keep_frames=5000)
    msgs = fill(s.view, 6000)  # the first 1000 fell out of the ring
    status, body = s.request("/api/log")
    assert status == 200
    ref = io.StringIO()
    w = can.CanutilsLogWriter(ref, channel="can0")
    for m in msgs[-5000:]:
        w.on_message_received(m)
    assert body.decode() == ref.getvalue()
    got = list(can.io.CanutilsLogReader(io.StringIO(body.decode())))
    assert [m.data for m in got] == [m.data for m in msgs[-5000:]]


def test_downloads_are_bounded_and_never_hold_up_the_page(served):
    """R3: 8 downloads of 300 000 held frames at once used to run one after
    the other inside the event loop (/api/state waited 30 s, 278 MB)."""
    s = served(allow_config=False, keep_frames=HELD)
    fill(s.view, HELD)
    started = threading.Barrier(9)
    slow_readers_done = threading.Event()

    def download():
        c = http.client.HTTPConnection("127.0.0.1", s.port, timeout=120)
        started.wait()
        c.request("GET", "/api/log", headers={"Host": f"127.0.0.1:{s.port}"})
        r = c.getresponse()
        size = 0
        while chunk := r.read(256 * 1024):  # a slow reader: the download lasts seconds
            size += len(chunk)
            time.sleep(0.05)
        c.close()
        if r.status == 200:
            slow_readers_done.set()
        return r.status, size

    with ThreadPoolExecutor(8) as pool:
        futures = [pool.submit(download) for _ in range(8)]
        started.wait()
        time.sleep(0.5)
        t0 = time.monotonic()
        status, body = s.request("/api/state")
        state_s = time.monotonic() - t0
        during = not slow_readers_done.is_set()
        results = [f.result() for f in futures]
    assert status == 200 and json.loads(body)["bus"]["frames"] == HELD
    statuses = sorted(r[0] for r in results)
    assert statuses == [200] * web_server.MAX_DOWNLOADS + [429] * (8 - web_server.MAX_DOWNLOADS), statuses
    assert all(size > HELD * 20 for st, size in results if st == 200), results
    assert during, "/api/state answered while the downloads were still being sent"
    assert state_s < 5.0, f"/api/state took {state_s:.1f} s during the downloads"
    assert s.web.downloads == 0, "every download slot given back"
    # and once they are done, a new download is served again
    assert s.request("/api/log?since=1e9")[0] == 200


def test_bus_requests_are_bounded_per_kind_of_requester(served):
    """R4: 120 concurrent anonymous tree requests put 240 TreeRequests on the
    bus and held up a tokened configuration request for 7 s."""
    s = served(allow_config=True)
    token = s.access.token
    with ThreadPoolExecutor(40) as pool:
        trees = [pool.submit(s.request, f"/api/tree/{b}/0") for b in range(1, 121)]
        time.sleep(0.1)
        cfg = s.request("/api/config/1/0", headers={"X-CBLA-Token": token})
        tree_status = [f.result()[0] for f in trees]
    kinds = s.sent_kinds()
    assert cfg[0] == 504, cfg  # went on the bus (no board here answers), not refused
    assert kinds.count("config_get") == 1
    sent = kinds.count("tree_request")
    assert sent <= web_server.ANONYMOUS_BURST + 2, f"{sent} TreeRequests on the bus"
    assert tree_status.count(429) >= 120 - sent, tree_status
    assert s.web.budgets[False].refused >= 100


@pytest.mark.parametrize(
    "headers",
    [
        {"Origin": "http://attacker.example"},
        {"Origin": "null"},
        {"Sec-Fetch-Site": "cross-site", "Sec-Fetch-Mode": "no-cors"},  # an <img> or <script> of another page
        {"Sec-Fetch-Site": "same-site", "Sec-Fetch-Mode": "cors"},
    ],
)
def test_cross_origin_requests_are_refused_and_send_nothing(served, headers):
    s = served(allow_config=True)
    token = s.access.token
    for path, method, body in (
        ("/api/tree/1/0", "GET", None),
        ("/api/config/1/0", "GET", None),
        ("/api/config/1/0", "POST", json.dumps({"values": {"ridge": 0.002}}).encode()),
        ("/api/log", "GET", None),
        ("/api/state", "GET", None),
    ):
        status, text = s.request(path, method, {**headers, "X-CBLA-Token": token}, body)
        assert status == 403 and b"refused" in text, (path, status, text)
    assert s.sent_kinds() == []
    # the page's own requests and a link to the page from elsewhere still work
    same = {"Origin": f"http://127.0.0.1:{s.port}", "Sec-Fetch-Site": "same-origin", "X-CBLA-Token": token}
    assert s.request("/api/config/1/0", "GET", same)[0] == 504
    assert s.request("/", "GET", {"Sec-Fetch-Site": "cross-site", "Sec-Fetch-Mode": "navigate"})[0] == 200
    assert s.request("/api/state")[0] == 200  # curl, scripts: no browser headers
