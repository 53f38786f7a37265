"""cbla — host tool for the CBLA sculpture bus.

Logs the bus, decodes recordings, lists boards, reads and changes engine
parameters, dumps region trees, plots runs and serves a live web page. It
never runs the learning.
Exit codes are listed in `cbla --help` and docs/host.md.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path

from cbla import transport
from cbla.errors import (
    BoardTimeout,
    BusLost,
    BusOpenError,
    CblaError,
    ConfigFileError,
    FileError,
    InterfaceError,
    ReplyRejected,
    UnknownTarget,
    UsageError,
    most_specific,
)
from cbla.logging_ import LOG_SUFFIXES
from cbla.numbers import decimal_float, decimal_int
from cbla.params import PARAMS, did_you_mean
from cbla.records import NODE_NAMES
from cbla.requester import (
    CONFIG_RETRIES,
    CONFIG_TIMEOUT_S,
    MAX_RETRIES,
    MAX_TIMEOUT_S,
    MIN_TIMEOUT_S,
    TREE_RETRIES,
    TREE_TIMEOUT_S,
)
from cbla.simulator import BUILD_DIR_ENV, SIM_NAME
from cbla.transport import BusOptions
from cbla.web import options as web_options

# ------------------------------------------------------------------ exit codes
EXIT_OK = 0
EXIT_ERROR = 1  # unexpected error (a bug: please report)
EXIT_USAGE = 2  # bad command line (argparse)
EXIT_INTERFACE = 3  # unknown python-can interface or bad interface options
EXIT_NO_BUS = 4  # no adapter / connection refused / bus lost while starting
EXIT_TIMEOUT = 5  # board did not answer (after retries) / nothing heard
EXIT_UNKNOWN = 6  # unknown board, node or parameter name
EXIT_FILE = 7  # input file missing, unreadable or malformed
EXIT_REJECTED = 8  # the board answered and rejected the request
EXIT_BUS_LOST = 9  # the bus went away while running (files were flushed)
EXIT_INTERRUPTED = 130  # Ctrl-C outside of `log` (which ends with 0)


@dataclass(frozen=True)
class ExitCode:
    code: int
    meaning: str  # as `cbla --help` and docs/host.md list it
    errors: tuple[type[CblaError], ...] = ()  # the library's exceptions that end with this code


# The one mapping from what went wrong to what the user's shell sees.
EXIT_CODES = (
    ExitCode(EXIT_OK, "success"),
    ExitCode(EXIT_ERROR, "unexpected internal error"),
    ExitCode(EXIT_USAGE, "bad command line", (UsageError,)),
    ExitCode(EXIT_INTERFACE, "unknown interface or bad interface options", (InterfaceError,)),
    ExitCode(EXIT_NO_BUS, "no adapter / connection refused", (BusOpenError,)),
    ExitCode(EXIT_TIMEOUT, "board not answering (timeout)", (BoardTimeout,)),
    ExitCode(EXIT_UNKNOWN, "unknown board, node or parameter", (UnknownTarget,)),
    ExitCode(EXIT_FILE, "missing or malformed file", (FileError,)),
    ExitCode(EXIT_REJECTED, "request rejected by the board", (ReplyRejected,)),
    ExitCode(EXIT_BUS_LOST, "bus lost while running (output flushed)", (BusLost,)),
)
_CODE_OF = {cls: row.code for row in EXIT_CODES for cls in row.errors}


def exit_code_for(error: CblaError) -> int:
    """The code of the most specific class of `error` that EXIT_CODES names
    (UnknownOnBoard is an UnknownTarget before it is a ReplyRejected)."""
    return most_specific(_CODE_OF, error, EXIT_ERROR)  # one nobody mapped is a defect of this table


CONFIG_PATH = Path(os.environ.get("CBLA_CONFIG", Path.home() / ".config" / "cbla.toml"))


def load_user_config(path: Path = CONFIG_PATH) -> dict:
    """~/.config/cbla.toml (or $CBLA_CONFIG): interface, channel, bitrate,
    host_id and a [bus_kwargs] table. Missing file = no defaults."""
    if not path.exists():
        return {}
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib  # type: ignore
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except Exception as e:
        raise ConfigFileError(f"{path}: malformed configuration file: {e}") from None
    return data if isinstance(data, dict) else {}


def epilog() -> str:
    codes = "\n".join(f"  {row.code:3d}  {row.meaning}" for row in EXIT_CODES)
    return (
        f"exit codes:\n{codes}\n  {EXIT_INTERRUPTED}  interrupted (Ctrl-C) outside of `log`\n\n"
        "Defaults for -i/-c/-b/--host-id/--bus-kwargs come from $CBLA_INTERFACE, $CBLA_CHANNEL, "
        "$CBLA_BITRATE, $CBLA_HOST_ID, $CBLA_BUS_KWARGS, then ~/.config/cbla.toml ($CBLA_CONFIG).\n"
        "Nodes: 0 = protocell, 1..3 = tentacle1..tentacle3 (either form is accepted).\n\n"
        "Example (the simulator, from the repository root):\n"
        "  $ cbla sim exp2 --out run --realtime --socketcand 127.0.0.1:29536 &\n"
        "  $ cbla -i socketcand --bus-kwargs host=127.0.0.1 port=29536 boards"
    )


def _number(parse, kind: str, ok, need: str):
    """An argparse type: `parse` the text, then require `ok(value)`."""

    def convert(s: str):
        try:
            v = parse(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not {kind}: {s}") from None
        if not ok(v):
            raise argparse.ArgumentTypeError(f"must be {need}: {s}")
        return v

    return convert


positive_float = _number(decimal_float, "a decimal number", lambda v: v > 0, "> 0")
nonneg_float = _number(decimal_float, "a decimal number", lambda v: v >= 0, "a finite number >= 0")
nonneg_int = _number(decimal_int, "a decimal integer", lambda v: v >= 0, ">= 0")
positive_int = _number(decimal_int, "a decimal integer", lambda v: v > 0, "> 0")
retries_int = _number(decimal_int, "a decimal integer", lambda v: 0 <= v <= MAX_RETRIES, f"0..{MAX_RETRIES}")
request_timeout = _number(
    decimal_float,
    "a decimal number",
    lambda v: MIN_TIMEOUT_S <= v <= MAX_TIMEOUT_S,
    f"{MIN_TIMEOUT_S:g}..{MAX_TIMEOUT_S:g} s",
)
NODE_HELP = "node: protocell (0), tentacle1 (1), tentacle2 (2) or tentacle3 (3)"


def node_arg(s: str) -> int:
    """A node by name or index: node 0 is the Protocell, 1..3 the Tentacles."""
    key = s.strip().lower()
    if key in NODE_NAMES:
        return NODE_NAMES.index(key)
    try:
        v = decimal_int(key)
    except ValueError:
        v = -1
    if v < 0:  # an index past 3 is the board's to refuse (exit 6, as an unknown board)
        hint = did_you_mean(key, NODE_NAMES)
        raise argparse.ArgumentTypeError(f"not a node: {s} ({hint}{NODE_HELP})")
    return v


# `cbla boards` listens this long by default: heartbeats come about once a second.
BOARDS_WAIT_S = 2.5


def add_request_options(p: argparse.ArgumentParser, timeout_s: float, retries: int, retry_when: str) -> None:
    """--timeout and --retries of a request command, with that command's defaults."""
    p.add_argument(
        "--timeout",
        type=request_timeout,
        default=timeout_s,
        metavar="S",
        help=f"wait per try, {MIN_TIMEOUT_S:g}..{MAX_TIMEOUT_S:g} s (default {timeout_s:g} s)",
    )
    p.add_argument(
        "--retries",
        type=retries_int,
        default=retries,
        help=f"extra tries when {retry_when}, 0..{MAX_RETRIES} (default {retries})",
    )


def build_parser() -> argparse.ArgumentParser:
    fmt = argparse.RawDescriptionHelpFormatter
    p = argparse.ArgumentParser(prog="cbla", description=__doc__, epilog=epilog(), formatter_class=fmt)
    g = p.add_argument_group("bus (python-can conventions)")
    g.add_argument(
        "-i",
        "--interface",
        default=None,
        help=f"python-can interface: {BusOptions.interface} (simulator, default), slcan, gs_usb, pcan, "
        "kvaser, socketcan, virtual ...",
    )
    g.add_argument("-c", "--channel", default=None, help=f"channel for the interface (default {BusOptions.channel})")
    g.add_argument(
        "-b", "--bitrate", type=positive_int, default=None, help=f"bus bitrate in bit/s (default {BusOptions.bitrate})"
    )
    g.add_argument(
        "--bus-kwargs",
        action="append",
        metavar="KEY=VALUE [KEY=VALUE ...]",
        default=None,
        help="extra keyword arguments for can.Bus, e.g. host=127.0.0.1 port=29536 (socketcand); "
        "numbers and true/false are converted",
    )
    g.add_argument(
        "--host-id",
        type=nonneg_int,
        default=None,
        help=f"this host's node id on the bus for requests, 1..127 (default {BusOptions.host_id})",
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)

    s = sub.add_parser(
        "log",
        help="record every frame and the decoded messages",
        formatter_class=fmt,
        description=textwrap.fill(
            "Records every frame with python-can's writer for the file suffix "
            f"({' '.join(LOG_SUFFIXES)}: formats python-can reads back; can.Logger / "
            "can.SizedRotatingLogger) and every decoded message as JSON Lines in FILE.jsonl. "
            "Ctrl-C, SIGTERM, --duration or a lost bus end the session; files are always flushed and closed.",
            78,
        )
        + "\n\nExample (the simulator, from the repository root):\n"
        "  $ cbla sim exp2 --out run --realtime --socketcand 127.0.0.1:29536 &\n"
        "  $ cbla --bus-kwargs host=127.0.0.1 port=29536 log -o session.blf --duration 5\n"
        "  $ cbla decode session.blf -o session.csv",
    )
    s.add_argument(
        "-o", "--output", required=True, type=Path, metavar="FILE", help="recording file; suffix picks the format"
    )
    s.add_argument("--duration", type=positive_float, metavar="S", help="stop after S seconds (default: until Ctrl-C)")
    r = s.add_mutually_exclusive_group()
    r.add_argument("--rotate-size", type=positive_float, metavar="MB", help="start a new file every MB megabytes")
    r.add_argument("--rotate-time", type=positive_float, metavar="S", help="start a new file every S seconds")
    s.add_argument("--jsonl", type=Path, metavar="PATH", help="decoded messages here instead of FILE.jsonl")
    st = s.add_mutually_exclusive_group()
    st.add_argument(
        "--status",
        dest="status",
        action="store_true",
        default=None,
        help="show the live status line (default when stderr is a terminal)",
    )
    st.add_argument("--no-status", dest="status", action="store_false", help="no live status line")

    s = sub.add_parser(
        "decode",
        help="decode a recorded file to JSON Lines or CSV",
        formatter_class=fmt,
        description="Reads any python-can recording (can.LogReader: .blf .asc .log .csv .db ...) "
        "or a cbla .jsonl and writes one decoded message per line/row.",
    )
    s.add_argument("file", type=Path, metavar="FILE", help="recording to decode")
    s.add_argument(
        "--format",
        choices=("jsonl", "csv"),
        default=None,
        help="output format (default jsonl, or csv when -o ends in .csv)",
    )
    s.add_argument("-o", "--output", type=Path, metavar="OUT", help="output file (default stdout)")
    s.add_argument(
        "--kind",
        nargs="+",
        metavar="KIND",
        help="only these kinds, e.g. step_telemetry heartbeat config_reply tree_region ir_share",
    )

    s = sub.add_parser("boards", help="list the boards heard on the bus (from heartbeats)")
    s.add_argument(
        "--wait",
        type=positive_float,
        default=BOARDS_WAIT_S,
        metavar="S",
        help=f"listen this long (default {BOARDS_WAIT_S:g} s; heartbeats come about once a second)",
    )
    s.add_argument("--json", action="store_true", help="print JSON instead of a table")

    s = sub.add_parser("config", help="read or change a node's engine parameters")
    csub = s.add_subparsers(dest="config_command", metavar="ACTION", required=True)
    for name in ("get", "set"):
        c = csub.add_parser(
            name,
            formatter_class=fmt,
            help=("read parameters" if name == "get" else "change parameters (all or none are applied)"),
            description=textwrap.fill(
                "Parameter names: "
                + ", ".join(PARAMS.values())
                + (
                    ". `telemetry_decimation=N` sets the telemetry rate (every Nth step, 0 = off)."
                    if name == "set"
                    else ""
                ),
                78,
            ),
        )
        c.add_argument("board", type=nonneg_int, metavar="BOARD", help="board id (1..127)")
        c.add_argument("node", type=node_arg, metavar="NODE", help=NODE_HELP)
        if name == "get":
            c.add_argument("keys", nargs="*", metavar="KEY", help="only these parameters (default all)")
        else:
            c.add_argument("assignments", nargs="*", metavar="KEY=VALUE", help="parameters to set")
            c.add_argument(
                "--file",
                type=Path,
                metavar="PARAMS",
                help="parameters from a .toml or .json table "
                "(name = value, optionally under [params]); KEY=VALUE arguments override it",
            )
        add_request_options(c, CONFIG_TIMEOUT_S, CONFIG_RETRIES, "unanswered")
        c.add_argument("--json", action="store_true", help="print the reply as JSON")

    s = sub.add_parser(
        "commission",
        help="set every board's installation and parameters from one file (or --dump it)",
        formatter_class=fmt,
        description=textwrap.dedent("""\
            Applies an installation file (TOML or JSON, docs/installation.md) to every board it
            lists: the installation settings (name, nodes fitted, neighbours, seed; used from the
            board's next start) and engine parameters (at once). Reads each back to verify, writes
            nothing that is unchanged, prints a table of what it did. A scenario file of the
            simulator is an installation file too. Board ids are changed with `cbla set-id`.

            With --dump, FILE is written instead: the installation of every board that answers,
            as the boards store it.

            Example (the simulator, from the repository root):
              $ cbla sim row4 --out run --realtime --socketcand 127.0.0.1:29536 &
              $ cbla --bus-kwargs host=127.0.0.1 port=29536 commission scenarios/row4.json
              $ cbla --bus-kwargs host=127.0.0.1 port=29536 commission --dump installation.toml"""),
    )
    s.add_argument("file", type=Path, metavar="FILE", help="installation file (.toml or .json)")
    s.add_argument("--dump", action="store_true", help="write FILE from the boards instead of applying it")
    s.add_argument(
        "--wait",
        type=positive_float,
        default=BOARDS_WAIT_S,
        metavar="S",
        help=f"--dump: listen this long for boards (default {BOARDS_WAIT_S:g} s)",
    )
    add_request_options(s, CONFIG_TIMEOUT_S, CONFIG_RETRIES, "unanswered")

    s = sub.add_parser(
        "set-id",
        help="change a board's id (asks for confirmation; used from its next start)",
        description="Changes the CAN id of board OLD to NEW in two steps: the board asks for a "
        "confirmation token, and you confirm by typing NEW (or give --yes). Refused when NEW is "
        "heard on the bus. The board answers as OLD until it restarts.",
    )
    s.add_argument("old", type=nonneg_int, metavar="OLD", help="the board's id now (1..127)")
    s.add_argument("new", type=nonneg_int, metavar="NEW", help="its id from its next start (1..127)")
    s.add_argument("--yes", action="store_true", help="do not ask (scripts)")
    add_request_options(s, CONFIG_TIMEOUT_S, CONFIG_RETRIES, "unanswered")

    s = sub.add_parser(
        "tree",
        help="dump a node's region tree",
        formatter_class=fmt,
        description="Sends a TreeRequest and collects the TreeRegion transfers of one dump, or reads "
        "the latest complete dump from a recording (--from).",
    )
    s.add_argument("board", type=nonneg_int, metavar="BOARD", help="board id (1..127)")
    s.add_argument("node", type=node_arg, metavar="NODE", help=NODE_HELP)
    s.add_argument("--json", type=Path, metavar="FILE", help="also save the dump as JSON")
    s.add_argument(
        "--from",
        dest="from_log",
        type=Path,
        metavar="LOGFILE",
        help="read the latest dump from a recording (python-can log or .jsonl) instead of the bus",
    )
    add_request_options(s, TREE_TIMEOUT_S, TREE_RETRIES, "incomplete")

    s = sub.add_parser("plot", help="draw the figures of a simulator run or a bus recording")
    s.add_argument(
        "source",
        type=Path,
        metavar="RUN_OR_LOG",
        help="cbla-sim run folder (steps.csv ...) or a bus recording (python-can log or .jsonl)",
    )
    s.add_argument("--out", required=True, type=Path, metavar="DIR", help="folder for the figures")
    s.add_argument(
        "--entry",
        action="append",
        type=nonneg_float,
        metavar="S",
        help="mark a person entering at S seconds (repeatable; a run folder's summary.json "
        "gives them by default, a recording has none)",
    )

    s = sub.add_parser(
        "web",
        help="serve a live web page of the whole sculpture",
        formatter_class=fmt,
        description=textwrap.dedent("""\
                           Serves a live page of every board heard on the bus (the bus options -i/-c/-b/
                           --bus-kwargs/--host-id go before `web`, as for every command): nodes active/idle
                           with their action, action value and mean error as trailing charts, every heartbeat
                           counter, "last heard" (stale boards marked), bus frames/s and load; a node's region
                           tree on click; a "someone entered" button that marks the charts; a download of what
                           the page has seen as a python-can .log file. Read-only unless --allow-config.

                           Access: with --allow-config a random token is printed at start; opening the printed
                           URL (?token=...) stores it in a cookie, and every configuration request needs it
                           (401 without). Without --allow-config configuration answers 403. A --bind other than
                           loopback makes every request need the token, configuration or not.

                           A lost bus (an unplugged adapter, a restarted simulator) is opened again with
                           back-off (0.5 s, doubling up to 5 s); the page says so meanwhile. --replay FILE plays a
                           recording into the page instead of a bus.

                           Example (the simulator, from the repository root):
                             $ cbla sim row4 --out run --realtime --socketcand 127.0.0.1:29536 &
                             $ cbla --bus-kwargs host=127.0.0.1 port=29536 web --layout scenarios/row4.json"""),
    )
    s.add_argument(
        "--bind",
        default=web_options.BIND,
        metavar="ADDR",
        help=f"address to listen on (default {web_options.BIND}; anything but loopback requires the "
        "token on every request)",
    )
    s.add_argument(
        "--port",
        type=_number(int, "an integer", lambda v: 1 <= v <= 65535, "1..65535"),
        default=web_options.PORT,
        help=f"TCP port of the page (default {web_options.PORT})",
    )
    s.add_argument(
        "--allow-config",
        action="store_true",
        help="let the page read and change node parameters (ConfigGet/ConfigSet); prints the "
        "access token those requests need",
    )
    s.add_argument(
        "--layout",
        type=Path,
        metavar="FILE",
        help='board positions: JSON {"<board id>": [x, y], ...} or a cbla-sim scenario file '
        "(boards[].position); default: boards in id order",
    )
    w = web_options
    s.add_argument(
        "--keep-frames",
        type=_number(int, "an integer", lambda v: v >= w.MIN_KEEP_FRAMES, f">= {w.MIN_KEEP_FRAMES}"),
        default=w.KEEP_FRAMES,
        metavar="N",
        help=f"frames kept for the page's log download, about 55 bytes each (default {w.KEEP_FRAMES}: "
        "about 2 min of a 64-board bus, 2 h of one board)",
    )
    push_range = f"{w.MIN_PUSH_INTERVAL_S:g}..{w.MAX_PUSH_INTERVAL_S:g}"
    s.add_argument(
        "--push-interval",
        type=_number(float, "a number", lambda v: w.MIN_PUSH_INTERVAL_S <= v <= w.MAX_PUSH_INTERVAL_S, push_range),
        default=w.PUSH_INTERVAL_S,
        metavar="S",
        help=f"how often the page is updated, {push_range} s (default {w.PUSH_INTERVAL_S:g})",
    )
    s.add_argument(
        "--stale-after",
        type=positive_float,
        default=w.STALE_AFTER_S,
        metavar="S",
        help=f"a board unheard this long is shown as stale (default {w.STALE_AFTER_S:g} s; heartbeats come every 1 s)",
    )
    s.add_argument("--open", dest="open_browser", action="store_true", help="also open the page in a browser")
    s.add_argument(
        "--replay",
        type=Path,
        metavar="FILE",
        help="play a recording (any python-can format, e.g. from `cbla log` or the page's download) into "
        "the page at its recorded pace instead of reading a bus: post-mortems, demos without a simulator",
    )
    s.add_argument(
        "--speed",
        type=_number(float, "a number", lambda v: 0.1 <= v <= 100, "0.1..100"),
        default=1.0,
        metavar="X",
        help="--replay: play X times faster than recorded (default 1)",
    )

    s = sub.add_parser(
        "sim",
        help=f"run the simulator (wraps the {SIM_NAME} binary)",
        formatter_class=fmt,
        description=f"Runs {SIM_NAME} with the given arguments (`{SIM_NAME} --help` lists them). The binary "
        f"is taken from --build-dir, else ${BUILD_DIR_ENV}, else build/native/ of the current folder, "
        "else the PATH.\n\n"
        "Example:\n"
        "  $ cbla sim exp2 --out run --duration 60",
    )
    s.add_argument(
        "--build-dir",
        type=Path,
        metavar="DIR",
        help=f"CMake build folder holding {SIM_NAME} (`make build` makes build/native)",
    )
    s.add_argument("sim_args", nargs=argparse.REMAINDER, metavar="ARGS", help="arguments for cbla-sim")
    return p


def _whole(v) -> int:
    """An integer from the command line, the environment or the TOML file."""
    if isinstance(v, bool):
        raise ValueError(f"not an integer: {v!r}")
    return v if isinstance(v, int) else decimal_int(str(v))


def bus_options(args) -> BusOptions:
    cfg = load_user_config()
    env = os.environ
    interface = args.interface or env.get("CBLA_INTERFACE") or cfg.get("interface") or BusOptions.interface
    channel = args.channel or env.get("CBLA_CHANNEL") or cfg.get("channel") or BusOptions.channel
    try:
        bitrate = _whole(args.bitrate or env.get("CBLA_BITRATE") or cfg.get("bitrate") or BusOptions.bitrate)
        host_id = _whole(
            args.host_id
            if args.host_id is not None
            else env.get("CBLA_HOST_ID") or cfg.get("host_id") or BusOptions.host_id
        )
    except ValueError as e:
        raise UsageError(f"bad bitrate or host id: {e}") from None
    kwargs = {}
    if isinstance(cfg.get("bus_kwargs"), dict):
        kwargs.update(cfg["bus_kwargs"])
    if env.get("CBLA_BUS_KWARGS"):
        kwargs.update(transport.parse_bus_kwargs(env["CBLA_BUS_KWARGS"].split()))
    kwargs.update(transport.parse_bus_kwargs(args.bus_kwargs))
    return BusOptions(interface=str(interface), channel=str(channel), bitrate=bitrate, kwargs=kwargs, host_id=host_id)


def dispatch(args) -> int | None:
    """Runs the command; None when it succeeded, else the exit status of the
    program it ran (`sim`). Failures are raised (cbla.errors)."""
    cmd = args.command
    if cmd == "sim":
        from cbla.simulator import run_sim

        return run_sim(args.sim_args, args.build_dir)
    if cmd == "decode":
        from cbla.logging_ import run_decode

        run_decode(args.file, args.format, args.output, args.kind)
    elif cmd == "plot":
        from cbla.plot import run_plot

        run_plot(args.source, args.out, args.entry)
    elif cmd == "tree" and args.from_log:
        from cbla.tree import run_tree

        run_tree(None, args.board, args.node, args.json, args.from_log, args.timeout, args.retries)
    else:
        run_on_bus(args, bus_options(args))
    return None


def run_on_bus(args, opts: BusOptions) -> None:
    """The commands that talk to the bus."""
    cmd = args.command
    if cmd == "log":
        from cbla.logging_ import run_log

        run_log(opts, args.output, args.duration, args.rotate_size, args.rotate_time, args.jsonl, args.status)
        return
    if cmd == "boards":
        from cbla.config import run_boards

        run_boards(opts, args.wait, args.json)
        return
    if cmd == "commission":
        from cbla import commission

        if args.dump:
            commission.run_dump(opts, args.file, args.wait, args.timeout, args.retries)
        else:
            commission.run_commission(opts, args.file, args.timeout, args.retries)
        return
    if cmd == "set-id":
        from cbla.commission import run_set_id

        run_set_id(opts, args.old, args.new, args.yes, args.timeout, args.retries)
        return
    if cmd in ("config", "tree") and args.board == opts.host_id:
        raise UsageError(
            f"--host-id {opts.host_id} is the id of the board addressed; the host "
            f"needs an id no board uses (default {BusOptions.host_id})"
        )
    if cmd == "config":
        from cbla import config

        if args.config_command == "get":
            config.run_config_get(opts, args.board, args.node, args.keys, args.timeout, args.retries, args.json)
        else:
            config.run_config_set(
                opts, args.board, args.node, args.assignments, args.file, args.timeout, args.retries, args.json
            )
    elif cmd == "web":
        from cbla.web.server import run_web

        run_web(
            opts,
            args.bind,
            args.port,
            args.allow_config,
            args.layout,
            args.keep_frames,
            args.push_interval,
            args.stale_after,
            args.open_browser,
            args.replay,
            args.speed,
        )
    elif cmd == "tree":
        from cbla.tree import run_tree

        run_tree(opts, args.board, args.node, args.json, None, args.timeout, args.retries)
    else:
        raise UsageError(f"unknown command {cmd}")


def expand_bus_kwargs(argv: list[str]) -> list[str]:
    """`--bus-kwargs a=1 b=2 log ...`: argparse would swallow the subcommand
    into a nargs='+' option, so take the KEY=VALUE words here."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        a = argv[i]
        if a == "--bus-kwargs":
            i += 1
            n = 0
            while i < len(argv) and "=" in argv[i] and not argv[i].startswith("-"):
                out.append(f"--bus-kwargs={argv[i]}")
                i += 1
                n += 1
            if n == 0:
                out.append(a)
            continue
        out.append(a)
        i += 1
    return out


def main(argv: list[str] | None = None) -> int:
    # python-can's socketcand client warns on every TCP read that splits a
    # frame ("Got incomplete message"); that is normal, not worth a line.
    logging.getLogger("can.interfaces.socketcand.socketcand").setLevel(logging.ERROR)
    parser = build_parser()
    try:
        args = parser.parse_args(expand_bus_kwargs(list(sys.argv[1:] if argv is None else argv)))
    except SystemExit as e:  # argparse: 0 for --help, 2 for usage errors
        return int(e.code or 0)
    try:
        status = dispatch(args)
    except CblaError as e:
        print(f"cbla: error: {e}", file=sys.stderr)
        return exit_code_for(e)
    except KeyboardInterrupt:
        print("cbla: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        return EXIT_OK
    return EXIT_OK if status is None else status


if __name__ == "__main__":
    sys.exit(main())
