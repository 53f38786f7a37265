"""cbla.params and the identifier tables come from proto/cbla.proto."""

import subprocess
import sys

import pytest
from test_cli_support import REPO

from cbla import params
from cbla.bus import ids, messages, wire_tables
from cbla.bus.proto import pb

GENERATOR = REPO / "tools" / "gen_wire_tables.py"


def test_generated_tables_are_what_the_schema_gives():
    r = subprocess.run([sys.executable, str(GENERATOR), "--check"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_a_changed_option_makes_the_check_fail(tmp_path):
    """The check reads the schema: a priority changed in cbla.proto alone fails it."""
    proto = tmp_path / "proto"
    proto.mkdir()
    for f in [*(REPO / "proto").glob("*.proto"), REPO / "proto" / "cbla.options"]:
        (proto / f.name).write_text(f.read_text())
    text = (proto / "cbla.proto").read_text()
    heartbeat = "KIND_HEARTBEAT = 6 [(wire_kind) = {priority: "
    changed = text.replace(heartbeat + "3", heartbeat + "4")
    assert changed != text
    (proto / "cbla.proto").write_text(changed)
    r = subprocess.run(
        [sys.executable, str(GENERATOR), "--check", "--proto-dir", str(proto)], capture_output=True, text=True
    )
    assert r.returncode == 1, r.stdout + r.stderr
    assert "wire_kinds.h" in r.stderr and "wire_tables.py" in r.stderr


def test_param_ids_and_names_follow_the_proto_enum():
    values = [v for v in pb.ParamId.DESCRIPTOR.values if v.number != 0]
    assert len(values) >= 20
    assert params.PARAMS == {v.number: v.name.removeprefix("PARAM_").lower() for v in values}


def test_kind_priorities():
    # IrShare alone has the highest priority; tree dumps the lowest.
    assert [k for k, p in ids.DEFAULT_PRIORITY.items() if p == 0] == [ids.Kind.IR_SHARE]
    assert max(ids.DEFAULT_PRIORITY.values()) == ids.DEFAULT_PRIORITY[ids.Kind.TREE_REGION]


def test_types_and_ranges():
    assert params.INTEGER_PARAMS == {
        "split_lock_steps",
        "kga_window",
        "kga_delay",
        "idle_window",
        "idle_min_active_steps",
    }
    assert params.BOOL_PARAMS == {"idle_enabled", "virtual_inputs"}
    row = params.ROWS["kga_window"]
    assert (row.min, row.max, row.range_text) == (1.0, 16.0, "kga_window: an integer in [1, 16]")
    assert params.ROWS["value_smoothing"].range_text == "value_smoothing must be in (0, 1]"


def test_every_range_text_fits_a_config_reply():
    """The boards send these texts as ConfigReply.reason_text: none may arrive cut."""
    limit = messages.options_bounds()["cbla.ConfigReply.reason_text"]["max_length"]
    assert limit == 48
    for row in wire_tables.PARAM_ROWS:
        assert len(row.range_text.encode()) <= limit, row.range_text
        assert row.range_text.startswith(row.name), row.range_text


def test_the_generator_refuses_a_range_text_that_would_arrive_cut(tmp_path):
    proto = tmp_path / "proto"
    proto.mkdir()
    for f in [*(REPO / "proto").glob("*.proto"), REPO / "proto" / "cbla.options"]:
        (proto / f.name).write_text(f.read_text())
    text = (proto / "cbla.proto").read_text()
    row = "PARAM_IDLE_MIN_ACTIVE_STEPS = 18 [(wire_param) = {type: PARAM_TYPE_INTEGER min: 0 max: "
    changed = text.replace(row + "60000", row + "6000000")  # 'idle_min_active_steps: an integer in [0, 6000000]'
    assert changed != text
    (proto / "cbla.proto").write_text(changed)
    r = subprocess.run(
        [sys.executable, str(GENERATOR), "--check", "--proto-dir", str(proto)], capture_output=True, text=True
    )
    assert r.returncode != 0
    assert "idle_min_active_steps" in r.stderr and "49 bytes" in r.stderr and "holds 48" in r.stderr


def test_lookup_and_values():
    assert params.param_id("split-threshold") == 1
    assert params.parse_value("idle_enabled", "true") == 1.0
    assert params.format_value("kga_window", 10.0) == "10"
    for bad in ("nope", ""):
        with pytest.raises(params.ParamError):
            params.param_id(bad)
    with pytest.raises(params.ParamError, match="whole number"):
        params.parse_value("kga_window", "2.5")


def test_the_protocol_document_shows_the_schemas_kind_table():
    """proto/README.md's table of kinds is documentation; it must say what the schema says."""
    import re

    rows = re.findall(r"^\| (\d+) \| (\w+) \| (\d) \| (\w+) \|", (REPO / "proto" / "README.md").read_text(), re.M)
    assert [(int(k), name, int(prio), mode) for k, name, prio, mode in rows] == [
        (int(k), wire_tables.MESSAGE_NAME[k], wire_tables.DEFAULT_PRIORITY[k], wire_tables.ADDRESSING[k].value)
        for k in wire_tables.Kind
    ]
