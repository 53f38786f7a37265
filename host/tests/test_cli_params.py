"""cbla.params mirrors the engine's parameter table and ids: parse the C++."""
import re

from test_cli_support import REPO

from cbla import params
from cbla.bus.proto import pb


def cpp_table() -> list[tuple[str, str]]:
    src = (REPO / "firmware/lib/cbla/src/params.cpp").read_text()
    body = src[src.index("kTable[kParamCount] = {"):]
    body = body[:body.index("};")]
    return re.findall(r"\{ParamId::(k\w+),\s*\"(\w+)\"\}", body)


def cpp_ids() -> dict[str, int]:
    src = (REPO / "firmware/lib/cbla/include/cbla/params.h").read_text()
    body = src[src.index("enum class ParamId"):]
    body = body[:body.index("};")]
    return {k: int(v) for k, v in re.findall(r"(k\w+)\s*=\s*(\d+)", body)}


def test_names_and_ids_match_the_engine_table():
    table = cpp_table()
    ids = cpp_ids()
    assert len(table) == len(ids) >= 20
    from_cpp = {ids[enum]: name for enum, name in table}
    assert from_cpp == params.PARAMS
    assert list(params.PARAMS.values()) == [name for _, name in table]  # same order as kTable


def test_ids_match_the_proto_enum():
    for pid, name in params.PARAMS.items():
        assert pb.ParamId.Value("PARAM_" + name.upper()) == pid


def test_lookup_and_values():
    assert params.param_id("split-threshold") == 1
    assert params.parse_value("idle_enabled", "true") == 1.0
    assert params.format_value("kga_window", 10.0) == "10"
    for bad in ("nope", ""):
        try:
            params.param_id(bad)
        except params.ParamError:
            continue
        raise AssertionError(f"{bad!r} accepted")
