"""Who may do what on `cbla web`, on the real application (Starlette's test
client drives it in-process, so a non-loopback policy is tested without
listening anywhere) and a real python-can bus (the `virtual` interface):
denied requests must not put a single frame on the bus."""

import itertools
import json

import can
import pytest
from starlette.testclient import TestClient

from cbla.records import Decoder
from cbla.web.server import TOKEN_COOKIE, Access, WebApp, is_loopback
from cbla.web.state import LiveView

_channels = itertools.count()


class App:
    def __init__(self, allow_config: bool, bind: str):
        channel = f"cbla-web-test-{next(_channels)}"
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.board_side = can.Bus(interface="virtual", channel=channel)  # what a board would hear
        self.access = Access(allow_config, bind)
        self.view = LiveView()
        self.web = WebApp(
            self.bus,
            self.view,
            self.access,
            host_id=126,
            request_timeout=0.1,
            request_retries=0,
            tree_timeout=0.2,
            tree_retries=0,
        )
        self.web.start()
        host = "127.0.0.1" if is_loopback(bind) else bind
        self.client = TestClient(self.web.app, base_url=f"http://{host}:8080")

    def sent_kinds(self) -> list[str]:
        dec = Decoder()
        kinds = []
        while (msg := self.board_side.recv(timeout=0.3)) is not None:
            out = dec.push(msg)
            if out is not None:
                kinds.append(out[1]["kind"])
        return kinds

    def close(self):
        self.web.stop.set()
        self.web.reader.join(timeout=2)
        self.bus.shutdown()
        self.board_side.shutdown()


@pytest.fixture
def app_factory():
    apps = []

    def make(allow_config: bool, bind: str = "127.0.0.1") -> App:
        apps.append(App(allow_config, bind))
        return apps[-1]

    yield make
    for a in apps:
        a.close()


SET_BODY = json.dumps({"values": {"ridge": 0.002}})


def test_read_only_server_refuses_configuration_and_sends_nothing(app_factory):
    a = app_factory(allow_config=False)
    assert a.access.token is None
    assert a.client.get("/api/config/1/0").status_code == 403
    r = a.client.post("/api/config/1/0", content=SET_BODY)
    assert r.status_code == 403 and "--allow-config" in r.json()["error"]
    assert a.sent_kinds() == []
    # the page itself and the read-only API stay open on loopback
    assert a.client.get("/").status_code == 200
    assert a.client.get("/api/info").json()["config_allowed"] is False
    # a tree request is read-only: it goes out
    assert a.client.get("/api/tree/1/0").status_code == 504  # nobody answers on this bus
    assert "tree_request" in a.sent_kinds()


def test_configuration_needs_the_token(app_factory):
    a = app_factory(allow_config=True)
    token = a.access.token
    assert token and len(token) >= 20
    for headers in ({}, {"X-CBLA-Token": "wrong"}, {"Authorization": "Bearer " + token[:-1]}):
        r = a.client.post("/api/config/1/0", content=SET_BODY, headers=headers)
        assert r.status_code == 401, headers
        assert a.client.get("/api/config/1/0", headers=headers).status_code == 401
    assert a.sent_kinds() == []
    # with the token the request reaches the bus (no board answers here: 504)
    r = a.client.post("/api/config/1/0", content=SET_BODY, headers={"X-CBLA-Token": token})
    assert r.status_code == 504
    assert a.sent_kinds() == ["config_set"]
    # opening the printed URL stores the token in a cookie and drops it from the address
    r = a.client.get(f"/?token={token}", follow_redirects=False)
    assert r.status_code == 303 and r.headers["location"] == "/"
    assert TOKEN_COOKIE in r.headers["set-cookie"] and "httponly" in r.headers["set-cookie"].lower()
    assert a.client.get("/api/info").json()["authorized"] is True
    assert a.client.get("/api/config/2/1").status_code == 504  # cookie accepted
    assert a.sent_kinds() == ["config_get"]


def test_bad_configuration_values_are_refused_before_the_bus(app_factory):
    a = app_factory(allow_config=True)
    h = {"X-CBLA-Token": a.access.token}
    cases = [
        (b"not json", 400),
        (json.dumps({"values": {"no_such_param": 1}}).encode(), 404),
        (json.dumps({"values": {"ridge": "abc"}}).encode(), 400),
        (json.dumps({"values": [1, 2]}).encode(), 400),
        (b"x" * 20000, 413),
    ]
    for body, status in cases:
        assert a.client.post("/api/config/1/0", content=body, headers=h).status_code == status, body[:40]
    assert a.client.post("/api/config/0/0", content=SET_BODY, headers=h).status_code == 404  # board 0
    assert a.client.post("/api/config/1/4", content=SET_BODY, headers=h).status_code == 404  # node 4
    assert a.sent_kinds() == []


def test_non_loopback_server_needs_the_token_for_everything(app_factory):
    a = app_factory(allow_config=False, bind="0.0.0.0")
    token = a.access.token
    assert token, "a non-loopback server must have a token even when read-only"
    for path in ("/", "/api/info", "/api/state", "/api/stream", "/api/log", "/static/app.js", "/api/tree/1/0"):
        assert a.client.get(path).status_code == 401, path
    assert a.sent_kinds() == []
    assert a.client.get("/api/state", headers={"X-CBLA-Token": token}).status_code == 200
    assert a.client.get("/static/app.js", headers={"Authorization": f"Bearer {token}"}).status_code == 200
    # read-only still: configuration is 403 even with the token
    assert a.client.get("/api/config/1/0", headers={"X-CBLA-Token": token}).status_code == 403


def test_loopback_server_answers_only_to_loopback_names(app_factory):
    a = app_factory(allow_config=False)
    assert a.client.get("/api/info", headers={"Host": "localhost:8080"}).status_code == 200
    assert a.client.get("/api/info", headers={"Host": "[::1]:8080"}).status_code == 200
    # a rebound DNS name pointing at 127.0.0.1 must not read the page
    assert a.client.get("/api/info", headers={"Host": "attacker.example:8080"}).status_code == 403


def test_is_loopback():
    assert all(is_loopback(h) for h in ("127.0.0.1", "127.3.2.1", "::1", "[::1]", "localhost"))
    assert not any(is_loopback(h) for h in ("0.0.0.0", "::", "192.168.1.10", "example.org", ""))
