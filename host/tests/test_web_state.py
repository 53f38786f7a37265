"""What `cbla web` makes of frames: LiveView fed with frames from the real
encoder (cbla.bus), decoded by the real decoder; a settable clock stands in
for time so rates and staleness are exact."""

import json
import math

import can

import cbla.bus as cb
from cbla.bus import pb
from cbla.web.busload import frame_bits
from cbla.web.server import to_json
from cbla.web.state import LiveView


class Clock:
    def __init__(self):
        self.t = 1000.0

    def __call__(self):
        return self.t


def frames(msg, source, destination=0, tid=0):
    return [
        f.to_can(timestamp=0.0) for f in cb.message_frames(msg, source=source, destination=destination, transfer_id=tid)
    ]


def feed(view, msg, source, **kw):
    for m in frames(msg, source, **kw):
        view.on_frame(m)


def heartbeat(modes, **kw):
    return pb.Heartbeat(uptime_s=5, engine_mode=modes, config_version=3, **kw)


def strict(text):
    def no_constants(name):
        raise ValueError(f"not JSON: {name}")

    return json.loads(text, parse_constant=no_constants)


def test_heartbeat_and_telemetry_make_boards_and_nodes():
    clock = Clock()
    v = LiveView(clock=clock)
    feed(v, heartbeat([pb.ENGINE_IDLE, pb.ENGINE_ACTIVE, pb.ENGINE_ABSENT, pb.ENGINE_ABSENT], tx_overflow=2), 5)
    clock.t += 0.5
    feed(
        v,
        pb.StepTelemetry(
            node=1, step=9, m=[2.0], action_value=0.25, mean_error=1.5, idle=True, region=3, region_count=5
        ),
        5,
    )
    s = strict(to_json(v.snapshot(0)))
    assert s["board_ids"] == [5]
    b = s["boards"][0]
    assert b["heartbeat"]["tx_overflow"] == 2 and b["heartbeat"]["config_version"] == 3
    assert b["last_heard"] == 0.5
    nodes = {n["index"]: n for n in b["nodes"]}
    assert sorted(nodes) == [0, 1]  # absent slots are not nodes
    assert nodes[0]["mode"] == "idle" and nodes[0]["name"] == "protocell"
    # the newer telemetry says idle, over the heartbeat's "active"
    assert nodes[1]["mode"] == "idle" and nodes[1]["action"] == 2.0 and nodes[1]["step"] == 9
    assert nodes[1]["points"] == [[0.5, 0.25, 1.5, 2.0, 1]]
    # a later snapshot carries only what changed since
    assert v.snapshot(s["seq"])["boards"] == []
    clock.t += 0.5
    feed(v, heartbeat([pb.ENGINE_ACTIVE, pb.ENGINE_ACTIVE]), 5)
    later = v.snapshot(s["seq"])["boards"][0]
    assert {n["index"]: n["mode"] for n in later["nodes"]} == {0: "active", 1: "active"}
    assert all(n["points"] == [] for n in later["nodes"])


def test_non_finite_values_reach_the_page_as_null():
    v = LiveView(clock=Clock())
    feed(v, pb.StepTelemetry(node=0, step=1, m=[float("nan")], action_value=float("inf"), mean_error=float("-inf")), 2)
    feed(
        v,
        pb.TreeRegion(
            dump_id=4,
            node=0,
            region_index=0,
            region_count=1,
            region_id=0,
            parent=255,
            left=255,
            right=255,
            mean_error=float("nan"),
            is_leaf=True,
        ),
        2,
        destination=126,
    )
    n = strict(to_json(v.snapshot(0)))["boards"][0]["nodes"][0]
    assert n["action"] is None and n["action_value"] is None and n["mean_error"] is None
    assert n["points"][0][1:4] == [None, None, None]
    # the protobuf JSON mapping spells it "NaN": strict JSON, shown as NaN on the page
    assert strict(to_json(v.latest_tree(2, 0)))["regions"][0]["mean_error"] == "NaN"


def test_bad_frames_are_counted_not_boards():
    v = LiveView(clock=Clock())
    good = frames(pb.ConfigReply(node=0, accepted=True, reason_text="x" * 40), 7, destination=126)
    assert len(good) > 1
    bad_crc = list(good)
    last = bad_crc[-1]
    bad_crc[-1] = can.Message(
        arbitration_id=last.arbitration_id,
        is_extended_id=True,
        data=bytes([last.data[0] ^ 0xFF]) + bytes(last.data[1:]),
    )
    for m in bad_crc:
        v.on_frame(m)
    v.on_frame(can.Message(arbitration_id=0x123, is_extended_id=False, data=b"\x01"))
    v.on_frame(can.Message(arbitration_id=0x1FFFFFFF, is_extended_id=True, data=b""))
    s = v.snapshot(0)
    assert s["board_ids"] == []
    assert s["bus"]["host_drops"] >= 3
    assert s["bus"]["frames"] == len(good) + 2


def test_requests_of_hosts_are_not_boards():
    v = LiveView(host_id=126, clock=Clock())
    feed(v, pb.ConfigGet(node=0), 126, destination=3)  # ours
    feed(v, pb.ConfigGet(node=0), 125, destination=3)  # another cbla
    feed(v, pb.TreeRequest(node=1), 120, destination=3)
    assert v.snapshot(0)["board_ids"] == []


def test_tree_dumps_are_kept_whoever_asked():
    v = LiveView(clock=Clock())
    regions = [
        pb.TreeRegion(
            dump_id=9,
            node=2,
            region_index=i,
            region_count=3,
            region_id=i,
            parent=255 if i == 0 else 0,
            left=1 if i == 0 else 255,
            right=2 if i == 0 else 255,
            exemplar_count=10 * i,
            is_leaf=i > 0,
            coefficients=[0.5] * 5 if i else [],
        )
        for i in range(3)
    ]
    for i, r in enumerate(regions[:2]):
        feed(v, r, 4, destination=125, tid=i)
    assert v.latest_tree(4, 2) is None  # incomplete
    feed(v, regions[2], 4, destination=125, tid=2)
    d = v.latest_tree(4, 2)
    assert d is not None and d["dump_id"] == 9 and [r["exemplar_count"] for r in d["regions"]] == [0, 10, 20]
    assert v.snapshot(0)["dumps"] == {"4/2": 9}


def test_rates_and_load_over_the_last_second():
    clock = Clock()
    v = LiveView(bitrate=500_000, clock=clock)
    msgs = frames(pb.Heartbeat(uptime_s=1), 3)
    assert len(msgs) == 1
    bits = frame_bits(msgs[0].arbitration_id, bytes(msgs[0].data))
    clock.t += 5.0
    for i in range(300):  # 100 frames in one second, then 200 in the last one
        clock.t += 0.01 if i < 100 else 0.005
        v.on_frame(msgs[0])
    bus = v.snapshot(0)["bus"]
    assert 199 <= bus["frames_per_s"] <= 201  # the frame exactly 1 s old may count
    assert math.isclose(bus["load_pct"], 100 * bus["frames_per_s"] * bits / 500_000, rel_tol=1e-3)
    clock.t += 2.0
    assert v.snapshot(0)["bus"]["frames_per_s"] == 0
    assert v.snapshot(0)["boards"][0]["last_heard"] == 7.0


def test_download_ring_is_bounded():
    clock = Clock()
    v = LiveView(keep_frames=50, clock=clock)
    msg = frames(pb.Heartbeat(uptime_s=1), 3)[0]
    for _ in range(80):
        clock.t += 0.1
        v.on_frame(msg)
    got, truncated = v.frames_since(0.0)
    assert len(got) == 50 and truncated
    got, truncated = v.frames_since(7.05)  # the last 10 frames: all still kept
    assert len(got) == 10 and not truncated
