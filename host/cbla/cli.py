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
from pathlib import Path

from cbla import busio
from cbla.busio import EXIT_CODES, BusOptions, CliError
from cbla.numbers import decimal_float, decimal_int
from cbla.params import PARAMS

DEFAULT_HOST_ID = BusOptions.host_id  # the defaults are written once, in BusOptions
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
        raise CliError(busio.EXIT_FILE, f"{path}: malformed configuration file: {e}") from None
    return data if isinstance(data, dict) else {}


def epilog() -> str:
    codes = "\n".join(f"  {k:3d}  {v}" for k, v in EXIT_CODES.items())
    return (f"exit codes:\n{codes}\n  130  interrupted (Ctrl-C) outside of `log`\n\n"
            "Defaults for -i/-c/-b/--host-id/--bus-kwargs come from $CBLA_INTERFACE, $CBLA_CHANNEL, "
            "$CBLA_BITRATE, $CBLA_HOST_ID, $CBLA_BUS_KWARGS, then ~/.config/cbla.toml ($CBLA_CONFIG).\n"
            "Simulator example:  cbla -i socketcand --bus-kwargs host=127.0.0.1 port=29536 boards")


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
# Requests are bounded: every try is a request the board must answer, and
# tries shorter than a reply takes only flood its TX queue.
MAX_RETRIES = 10
retries_int = _number(decimal_int, "a decimal integer", lambda v: 0 <= v <= MAX_RETRIES,
                      f"0..{MAX_RETRIES}")
MIN_TIMEOUT_S, MAX_TIMEOUT_S = 0.05, 60.0
request_timeout = _number(decimal_float, "a decimal number", lambda v: MIN_TIMEOUT_S <= v <= MAX_TIMEOUT_S,
                          f"{MIN_TIMEOUT_S:g}..{MAX_TIMEOUT_S:g} s")


def build_parser() -> argparse.ArgumentParser:
    fmt = argparse.RawDescriptionHelpFormatter
    p = argparse.ArgumentParser(prog="cbla", description=__doc__, epilog=epilog(), formatter_class=fmt)
    g = p.add_argument_group("bus (python-can conventions)")
    g.add_argument("-i", "--interface", default=None,
                   help="python-can interface: socketcand (simulator, default), slcan, gs_usb, pcan, kvaser, "
                        "socketcan, virtual ...")
    g.add_argument("-c", "--channel", default=None, help=f"channel for the interface (default {BusOptions.channel})")
    g.add_argument("-b", "--bitrate", type=positive_int, default=None,
                   help=f"bus bitrate in bit/s (default {BusOptions.bitrate})")
    g.add_argument("--bus-kwargs", action="append", metavar="KEY=VALUE [KEY=VALUE ...]", default=None,
                   help="extra keyword arguments for can.Bus, e.g. host=127.0.0.1 port=29536 (socketcand); "
                        "numbers and true/false are converted")
    g.add_argument("--host-id", type=nonneg_int, default=None,
                   help=f"this host's node id on the bus for requests, 1..127 (default {DEFAULT_HOST_ID})")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)

    s = sub.add_parser("log", help="record every frame and the decoded messages", formatter_class=fmt,
                       description="Records every frame with python-can's writer for the file suffix "
                                   "(.blf .asc .log .csv .db; can.Logger / can.SizedRotatingLogger) and every "
                                   "decoded message as JSON Lines in FILE.jsonl. Ctrl-C, SIGTERM, --duration or "
                                   "a lost bus end the session; files are always flushed and closed.")
    s.add_argument("-o", "--output", required=True, type=Path, metavar="FILE",
                   help="recording file; suffix picks the format")
    s.add_argument("--duration", type=positive_float, metavar="S", help="stop after S seconds (default: until Ctrl-C)")
    r = s.add_mutually_exclusive_group()
    r.add_argument("--rotate-size", type=positive_float, metavar="MB", help="start a new file every MB megabytes")
    r.add_argument("--rotate-time", type=positive_float, metavar="S", help="start a new file every S seconds")
    s.add_argument("--jsonl", type=Path, metavar="PATH", help="decoded messages here instead of FILE.jsonl")
    st = s.add_mutually_exclusive_group()
    st.add_argument("--status", dest="status", action="store_true", default=None,
                    help="show the live status line (default when stderr is a terminal)")
    st.add_argument("--no-status", dest="status", action="store_false", help="no live status line")

    s = sub.add_parser("decode", help="decode a recorded file to JSON Lines or CSV", formatter_class=fmt,
                       description="Reads any python-can recording (can.LogReader: .blf .asc .log .csv .db ...) "
                                   "or a cbla .jsonl and writes one decoded message per line/row.")
    s.add_argument("file", type=Path, metavar="FILE", help="recording to decode")
    s.add_argument("--format", choices=("jsonl", "csv"), default=None,
                   help="output format (default jsonl, or csv when -o ends in .csv)")
    s.add_argument("-o", "--output", type=Path, metavar="OUT", help="output file (default stdout)")
    s.add_argument("--kind", nargs="+", metavar="KIND",
                   help="only these kinds, e.g. step_telemetry heartbeat config_reply tree_region ir_share")

    s = sub.add_parser("boards", help="list the boards heard on the bus (from heartbeats)")
    s.add_argument("--wait", type=positive_float, default=2.5, metavar="S",
                   help="listen this long (default 2.5 s; heartbeats come about once a second)")
    s.add_argument("--json", action="store_true", help="print JSON instead of a table")

    s = sub.add_parser("config", help="read or change a node's engine parameters")
    csub = s.add_subparsers(dest="config_command", metavar="ACTION", required=True)
    for name in ("get", "set"):
        c = csub.add_parser(name, formatter_class=fmt, help=("read parameters" if name == "get" else
                                                            "change parameters (all or none are applied)"),
                            description=textwrap.fill("Parameter names: " + ", ".join(PARAMS.values())
                            + (". `telemetry_decimation=N` sets the telemetry rate (every Nth step, 0 = off)."
                               if name == "set" else ""), 78))
        c.add_argument("board", type=nonneg_int, metavar="BOARD", help="board id (1..127)")
        c.add_argument("node", type=nonneg_int, metavar="NODE", help="node index on the board (0..3)")
        if name == "get":
            c.add_argument("keys", nargs="*", metavar="KEY", help="only these parameters (default all)")
        else:
            c.add_argument("assignments", nargs="*", metavar="KEY=VALUE", help="parameters to set")
            c.add_argument("--file", type=Path, metavar="PARAMS", help="parameters from a .toml or .json table "
                           "(name = value, optionally under [params]); KEY=VALUE arguments override it")
        c.add_argument("--timeout", type=request_timeout, default=0.5, metavar="S",
                       help=f"wait per try, {MIN_TIMEOUT_S:g}..{MAX_TIMEOUT_S:g} s (default 0.5 s)")
        c.add_argument("--retries", type=retries_int, default=3,
                       help=f"extra tries when unanswered, 0..{MAX_RETRIES} (default 3)")
        c.add_argument("--json", action="store_true", help="print the reply as JSON")

    s = sub.add_parser("tree", help="dump a node's region tree", formatter_class=fmt,
                       description="Sends a TreeRequest and collects the TreeRegion transfers of one dump, or reads "
                                   "the latest complete dump from a recording (--from).")
    s.add_argument("board", type=nonneg_int, metavar="BOARD", help="board id (1..127)")
    s.add_argument("node", type=nonneg_int, metavar="NODE", help="node index on the board (0..3)")
    s.add_argument("--json", type=Path, metavar="FILE", help="also save the dump as JSON")
    s.add_argument("--from", dest="from_log", type=Path, metavar="LOGFILE",
                   help="read the latest dump from a recording (python-can log or .jsonl) instead of the bus")
    s.add_argument("--timeout", type=request_timeout, default=2.0, metavar="S",
                   help=f"wait per try, {MIN_TIMEOUT_S:g}..{MAX_TIMEOUT_S:g} s (default 2 s)")
    s.add_argument("--retries", type=retries_int, default=2,
                   help=f"extra tries when incomplete, 0..{MAX_RETRIES} (default 2)")

    s = sub.add_parser("plot", help="draw the figures of a simulator run or a bus recording")
    s.add_argument("source", type=Path, metavar="RUN_OR_LOG",
                   help="cbla-sim run folder (steps.csv ...) or a bus recording (python-can log or .jsonl)")
    s.add_argument("--out", required=True, type=Path, metavar="DIR", help="folder for the figures")
    s.add_argument("--entry", action="append", type=nonneg_float, metavar="S",
                   help="mark a person entering at S seconds (repeatable; a run folder's summary.json "
                        "gives them by default, a recording has none)")

    s = sub.add_parser("web", help="serve a live web page of the whole sculpture", formatter_class=fmt,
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

                           Simulator: cbla-sim row4 --realtime --socketcand 127.0.0.1:29536 &
                                      cbla --bus-kwargs host=127.0.0.1 port=29536 web --layout scenarios/row4.json"""))
    s.add_argument("--bind", default="127.0.0.1", metavar="ADDR",
                   help="address to listen on (default 127.0.0.1; anything but loopback requires the token "
                        "on every request)")
    s.add_argument("--port", type=_number(int, "an integer", lambda v: 1 <= v <= 65535, "1..65535"), default=8080,
                   help="TCP port of the page (default 8080)")
    s.add_argument("--allow-config", action="store_true",
                   help="let the page read and change node parameters (ConfigGet/ConfigSet); prints the "
                        "access token those requests need")
    s.add_argument("--layout", type=Path, metavar="FILE",
                   help="board positions: JSON {\"<board id>\": [x, y], ...} or a cbla-sim scenario file "
                        "(boards[].position); default: boards in id order")
    s.add_argument("--keep-frames", type=_number(int, "an integer", lambda v: v >= 1000, ">= 1000"),
                   default=300_000, metavar="N",
                   help="frames kept for the page's log download, about 200 bytes each (default 300000: "
                        "about 2 min of a 64-board bus, 2 h of one board)")
    s.add_argument("--push-interval", type=_number(float, "a number", lambda v: 0.05 <= v <= 1.0, "0.05..1"),
                   default=0.25, metavar="S", help="how often the page is updated, 0.05..1 s (default 0.25)")
    s.add_argument("--stale-after", type=positive_float, default=3.0, metavar="S",
                   help="a board unheard this long is shown as stale (default 3 s; heartbeats come every 1 s)")
    s.add_argument("--open", dest="open_browser", action="store_true", help="also open the page in a browser")

    s = sub.add_parser("sim", help="run the simulator (wraps the cbla-sim binary)",
                       description="Runs $CBLA_BUILD_DIR/cbla-sim (default build dir "
                                   "build/native) with the given arguments, e.g. "
                                   "`cbla sim exp2 --out run --realtime --socketcand 127.0.0.1:29536`.")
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
        host_id = _whole(args.host_id if args.host_id is not None else env.get("CBLA_HOST_ID") or cfg.get("host_id")
                         or DEFAULT_HOST_ID)
    except ValueError as e:
        raise CliError(busio.EXIT_USAGE, f"bad bitrate or host id: {e}") from None
    kwargs = {}
    if isinstance(cfg.get("bus_kwargs"), dict):
        kwargs.update(cfg["bus_kwargs"])
    if env.get("CBLA_BUS_KWARGS"):
        kwargs.update(busio.parse_bus_kwargs(env["CBLA_BUS_KWARGS"].split()))
    kwargs.update(busio.parse_bus_kwargs(args.bus_kwargs))
    if not 1 <= host_id <= 127:
        raise CliError(busio.EXIT_USAGE, f"--host-id must be 1..127, got {host_id}")
    return BusOptions(interface=str(interface), channel=str(channel), bitrate=bitrate, kwargs=kwargs, host_id=host_id)


def dispatch(args) -> int:
    cmd = args.command
    if cmd == "decode":
        from cbla.logging_ import run_decode
        return run_decode(args.file, args.format, args.output, args.kind)
    if cmd == "plot":
        from cbla.plotting import run_plot
        return run_plot(args.source, args.out, args.entry)
    if cmd == "sim":
        from cbla.plotting import run_sim
        return run_sim(args.sim_args)
    if cmd == "tree" and args.from_log:
        from cbla.tree import run_tree
        return run_tree(None, args.board, args.node, args.json, args.from_log, args.timeout, args.retries)
    opts = bus_options(args)
    if cmd == "log":
        from cbla.logging_ import run_log
        return run_log(opts, args.output, args.duration, args.rotate_size, args.rotate_time, args.jsonl, args.status)
    if cmd == "boards":
        from cbla.config import run_boards
        return run_boards(opts, args.wait, args.json)
    if cmd in ("config", "tree") and args.board == opts.host_id:
        raise CliError(busio.EXIT_USAGE, f"--host-id {opts.host_id} is the id of the board addressed; the host "
                       f"needs an id no board uses (default {DEFAULT_HOST_ID})")
    if cmd == "config":
        from cbla import config
        if args.config_command == "get":
            return config.run_config_get(opts, args.board, args.node, args.keys, args.timeout, args.retries, args.json)
        return config.run_config_set(opts, args.board, args.node, args.assignments, args.file, args.timeout,
                                     args.retries, args.json)
    if cmd == "web":
        from cbla.web.server import run_web
        return run_web(opts, args.bind, args.port, args.allow_config, args.layout, args.keep_frames,
                       args.push_interval, args.stale_after, args.open_browser)
    if cmd == "tree":
        from cbla.tree import run_tree
        return run_tree(opts, args.board, args.node, args.json, None, args.timeout, args.retries)
    raise CliError(busio.EXIT_USAGE, f"unknown command {cmd}")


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
        return dispatch(args)
    except CliError as e:
        print(f"cbla: error: {e.message}", file=sys.stderr)
        return e.code
    except KeyboardInterrupt:
        print("cbla: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return busio.EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
