"""What can go wrong in the host library, one exception class per thing
that happened (python-can's style: `can.CanError` and its subclasses).

The library raises these and knows nothing of exit codes; `cbla.cli.main`
maps each to the exit code users see, in its one table (EXIT_CODES).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TypeVar

T = TypeVar("T")


class CblaError(Exception):
    """Base of every error the host library raises on purpose."""


def most_specific(table: Mapping[type[CblaError], T], error: CblaError, default: T) -> T:
    """The entry of `table` for the most specific class of `error` it names
    (a table keyed by base classes covers their subclasses)."""
    for cls in type(error).__mro__:
        if cls in table:
            return table[cls]
    return default


# ------------------------------------------------------------------ input given
class UsageError(CblaError):
    """A value on the command line, in the environment or in a request is not
    acceptable (bad KEY=VALUE, host id out of range, unsupported suffix ...)."""


class HostIdInUse(UsageError):
    """A board on the bus uses the host's id, so replies to the host cannot be
    told apart from that board's own frames."""


class SameFileError(UsageError):
    """An output file is one of the inputs, or two outputs are one file (also
    through a symbolic or hard link): refused before anything is opened."""


class ListenError(UsageError):
    """`cbla web` cannot listen on the address and port asked for."""


class UnknownTarget(CblaError):
    """No such board id, node index or parameter name."""


# ------------------------------------------------------------------ the bus
class InterfaceError(CblaError):
    """python-can has no such interface, it is unavailable here, or its options are wrong."""


class BusOpenError(CblaError):
    """The interface exists but the bus cannot be reached: no adapter, connection refused."""


class SendError(BusOpenError):
    """A frame could not be put on the bus."""


class BusLost(CblaError):
    """The bus went away while running (the server closed it, the adapter failed)."""


# ------------------------------------------------------------------ the boards
class BoardTimeout(CblaError):
    """A board did not answer a request in time, after every retry."""


class NoBoardHeard(BoardTimeout):
    """Nothing at all was heard on the bus while listening for boards."""


class BoardBusy(BoardTimeout):
    """Another request to the same board is still under way."""


class ReplyRejected(CblaError):
    """The board answered and refused the request; `reason` is its reason code."""

    def __init__(self, message: str, reason: int):
        super().__init__(message)
        self.reason = reason


class UnknownOnBoard(UnknownTarget, ReplyRejected):
    """The board refused because it has no such node or parameter."""


# ------------------------------------------------------------------ files
class FileError(CblaError):
    """A file is missing, unreadable or malformed, or cannot be written."""


class RecordingError(FileError):
    """A bus recording cannot be read, holds no frames/records, or lacks what was asked for."""


class TruncatedRecording(RecordingError):
    """A recording is shorter than its own header says: the file was cut."""


class ConfigFileError(FileError):
    """The user configuration file (~/.config/cbla.toml) is malformed."""


class ParamFileError(FileError):
    """A parameter file (`config set --file`) is missing or malformed."""


class LayoutFileError(FileError):
    """A `cbla web --layout` file is missing or malformed."""


class RunFolderError(FileError):
    """A `cbla plot` source is not a run folder or has nothing to plot."""


class OutputFileError(FileError):
    """An output file cannot be created."""


class SimulatorNotFound(FileError):
    """No cbla-sim binary where the options, $CBLA_BUILD_DIR or PATH point."""


class ScenarioNotFound(FileError):
    """A scenario file the host needs to read is not where it was pointed to."""
