"""Generated protobuf classes for proto/cbla.proto, built on demand.

``cbla_pb2.py`` and ``cbla_tables_pb2.py`` (the options that define the
shared tables, which cbla.proto imports) are generated with grpc_tools' protoc
into ``cbla/proto_gen/`` (gitignored) on first import, and again whenever a
``.proto`` is newer. Generation writes to a temporary directory and renames,
so concurrent first imports (parallel test runs) are safe.

protoc's Python code imports a dependency by its file name
(``import cbla_tables_pb2``), so the two modules are loaded as top-level
modules from that directory.
"""

from __future__ import annotations

import importlib
import os
import sys
import tempfile
from pathlib import Path
from types import ModuleType

_PACKAGE_DIR = Path(__file__).resolve().parents[1]  # host/cbla
GEN_DIR = _PACKAGE_DIR / "proto_gen"
# In a source checkout proto/ is beside host/; an installed package is told
# where it is (or uses the modules it already generated).
PROTO_DIR = Path(os.environ.get("CBLA_PROTO_DIR", _PACKAGE_DIR.parents[1] / "proto"))
PROTO_FILES = (PROTO_DIR / "cbla_tables.proto", PROTO_DIR / "cbla.proto")
PROTO_FILE = PROTO_FILES[1]
OPTIONS_FILE = PROTO_DIR / "cbla.options"


def _targets() -> list[Path]:
    return [GEN_DIR / (f.stem + "_pb2.py") for f in PROTO_FILES]


def _stale() -> bool:
    targets = _targets()
    if not all(t.exists() for t in targets):
        return True
    if not all(f.exists() for f in PROTO_FILES):
        return False  # installed without the sources: use what is there
    newest_source = max(f.stat().st_mtime for f in PROTO_FILES)
    return min(t.stat().st_mtime for t in targets) < newest_source


def generate(force: bool = False) -> list[Path]:
    """(Re)generates the *_pb2.py modules when missing or older than a .proto."""
    if not force and not _stale():
        return _targets()
    missing = [str(f) for f in PROTO_FILES if not f.exists()]
    if missing:
        raise FileNotFoundError(f"cannot generate protobuf code: {', '.join(missing)} not found (set CBLA_PROTO_DIR)")
    from grpc_tools import protoc  # imported lazily: only needed to generate

    well_known = Path(protoc.__file__).parent / "_proto"  # google/protobuf/descriptor.proto
    GEN_DIR.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=GEN_DIR) as tmp:
        rc = protoc.main(
            ["grpc_tools.protoc", f"-I{PROTO_DIR}", f"-I{well_known}", f"--python_out={tmp}", *map(str, PROTO_FILES)]
        )
        if rc != 0:
            raise RuntimeError(f"protoc failed ({rc}) on {PROTO_FILE}")
        for target in _targets():
            os.replace(Path(tmp) / target.name, target)
    return _targets()


def load() -> ModuleType:
    """Returns the cbla_pb2 module, generating it first if needed."""
    generate()
    if "cbla_pb2" in sys.modules:
        return sys.modules["cbla_pb2"]
    importlib.invalidate_caches()
    sys.path.insert(0, str(GEN_DIR))
    try:
        return importlib.import_module("cbla_pb2")
    finally:
        sys.path.remove(str(GEN_DIR))


pb = load()
