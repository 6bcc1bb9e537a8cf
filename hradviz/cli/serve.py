"""``hradviz serve DIR [DIR2]``: explore one solution, or two side by side, in a browser."""
from __future__ import annotations

import logging
import sys

from hradviz.errors import UsageError

#: Where the page is served: this machine only.
HOST = "127.0.0.1"
#: The loggers that report a page closed while the server was still sending to it.
CLOSED_PAGE_LOGGERS = ("asyncio", "aiohttp.server", "wslink.protocol")


def _from_open_page(record):
    """False for a log record about a page that went away mid-message (nothing to fix),
    or for wslink's header line, which it writes apart from the error's own lines."""
    error = record.exc_info[1] if record.exc_info else None
    text = record.getMessage()
    return not (isinstance(error, ConnectionResetError) or "ConnectionResetError" in text
                or text == "Exception raised")


def add_parser(subparsers):
    """Register the ``serve`` subcommand on ``subparsers`` (from add_subparsers)."""
    parser = subparsers.add_parser(
        "serve", help="explore a solution (or two side by side) in a browser",
        usage="hradviz serve [-h] [--port PORT] DIR [DIR2]",
        description="Serve a page on http://127.0.0.1:PORT/ showing the solution in DIR "
                    "(written by 'hradviz solve'), and DIR2 beside it: pick the field and "
                    "the camera, toggle the mesh edges, the importance sources and the links "
                    "of a clicked leaf, read each solve's stats. The pictures are rendered "
                    "here, off screen; the browser needs no WebGL. Ctrl-C stops it.")
    parser.add_argument("dirs", nargs="+", metavar="DIR",
                        help="one or two result folders (DIR, DIR2): solution.vtp and "
                             "stats.json")
    parser.add_argument("--port", type=int, default=8080,
                        help="port to listen on (0: a free one; default 8080)")
    parser.set_defaults(run=run)


def run(args):
    """Serve until Ctrl-C; returns the exit status."""
    # trame and its web server load only when a page is served (a second of start-up)
    from hradviz.serve import build_app

    if len(args.dirs) > 2:
        raise UsageError(f"one or two result folders, not {len(args.dirs)}")
    if not 0 <= args.port <= 65535:
        raise UsageError(f"--port {args.port}: not a port number (0 to 65535)")
    app = build_app(args.dirs)
    for name in CLOSED_PAGE_LOGGERS:
        logging.getLogger(name).addFilter(_from_open_page)
    server = app.server
    server.controller.on_server_ready.add(lambda **_: print(
        f"hradviz serve: http://{HOST}:{server.port}/ (Ctrl-C stops it)", flush=True))
    try:
        server.start(port=args.port, host=HOST, open_browser=False,
                     show_connection_info=False, disable_logging=True, timeout=0)
    except KeyboardInterrupt:
        pass
    except OSError as error:  # the port is taken, or not ours to bind
        raise UsageError(f"--port {args.port}: {error.strerror or error}") from None
    print("hradviz serve: stopped", file=sys.stderr, flush=True)
    return 0
