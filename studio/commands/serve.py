"""`sts-studio serve`: the studio in the browser (also what `sts-studio` with no arguments runs)."""
from __future__ import annotations

import argparse
import logging
import os
import re
import sys
from pathlib import Path
from typing import Any

from solvers.errors import InputError
from studio.cli import add_json_flag

log = logging.getLogger(__name__)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "serve",
        help="serve the studio in the browser (the default command)",
        description="Serves the retargeting studio on http://HOST:PORT with the built-in natural clip, "
        "the default robot and the identified mass model, or with SESSION if given.",
        epilog="examples:\n  sts-studio\n  sts-studio serve sessions/example_natural.json --port 8081\n"
        "  sts-studio --robot g1                # the studio on the Unitree G1\n"
        "  sts-studio serve --host 0.0.0.0      # reachable from other machines, with the token\n\n"
        "The studio answers only the page it served, opened with the URL it prints\n"
        "(http://HOST:PORT/?token=...); the token is new on each run unless --token or\n"
        "$STS_STUDIO_TOKEN fixes it.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("session", nargs="?", type=Path, default=None, help="a session .json to open")
    p.add_argument("--clip", type=Path, default=None, help="a .c3d/.trc to open instead of the natural clip")
    p.add_argument("--robot", default=None, metavar="ID",
                   help="robot to open the studio on (default: cb; a SESSION opens on the robot it "
                   "was made on); the Robot tab's picker switches later")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default: %(default)s, loopback only)")
    p.add_argument("--port", type=int, default=8080, help="port (default: %(default)s)")
    p.add_argument("--token", default=None, metavar="TOKEN",
                   help="the token the page must hold (default: $STS_STUDIO_TOKEN, else a new one "
                   "each run); printed in the URL")
    p.add_argument("--no-token", action="store_true",
                   help="ask for no token (loopback --host only; Host and Origin are still checked)")
    add_json_flag(p)
    p.set_defaults(func=run)


TOKEN_ENV = "STS_STUDIO_TOKEN"
# Characters that pass a URL query and a cookie unquoted; 16 or more so that it is not guessed.
TOKEN_PATTERN = re.compile(r"[A-Za-z0-9._~-]{16,256}")


def is_loopback(host: str) -> bool:
    from studio.gate import is_loopback_host

    return is_loopback_host(host)


def check_token(args: argparse.Namespace) -> str | None:
    """The run's token (None with --no-token, which loopback alone may use)."""
    from studio.gate import new_token

    if args.no_token:
        if args.token is not None:
            raise InputError("--no-token and --token: pick one")
        if not is_loopback(args.host):
            raise InputError(f"--no-token with --host {args.host}: anyone on the network could drive "
                             "the studio; drop --no-token or serve on 127.0.0.1")
        return None
    given, source = (args.token, "--token") if args.token is not None else \
        (os.environ.get(TOKEN_ENV), f"${TOKEN_ENV}")
    if not given:
        return new_token()
    if not TOKEN_PATTERN.fullmatch(given):
        raise InputError(f"{source}: expected 16-256 characters of A-Z a-z 0-9 . _ ~ -")
    return given


def check_session(session: Path | None) -> None:
    """A SESSION is refused before the server starts unless it is in sessions/ or assets/, the
    rule the studio applies to every path it opens."""
    if session is None:
        return
    from solvers.paths import ASSETS_DIR, SESSIONS_DIR
    from solvers.session.paths import is_allowed_path

    if not session.is_file():
        raise InputError(f"session file not found: {session}")
    if not is_allowed_path(session.resolve(), (SESSIONS_DIR, ASSETS_DIR)):
        raise InputError(f"session {session}: outside sessions/ and assets/; copy it into sessions/")


def studio_url(host: str, port: int, token: str | None) -> str:
    """The URL to open: the page, with the token that lets it in."""
    url_host = "127.0.0.1" if host in ("0.0.0.0", "::") else f"[{host}]" if ":" in host else host
    return f"http://{url_host}:{port}/" + ("" if token is None else f"?token={token}")


def check_robot(robot_id: str | None) -> str:
    """The robot to start on; an unknown id is one line that lists the known ones."""
    from solvers.robot.registry import DEFAULT_ROBOT, robot_ids

    if robot_id is None:
        return DEFAULT_ROBOT
    if robot_id not in robot_ids():
        raise InputError(f"--robot {robot_id!r}: unknown robot; known robots: {', '.join(robot_ids())}")
    return robot_id


def run(args: argparse.Namespace) -> dict[str, Any] | None:
    if not 0 < args.port < 65536:
        raise InputError(f"--port {args.port}: expected 1..65535")
    check_session(args.session)
    token = check_token(args)
    if args.clip is not None and not args.clip.is_file():
        raise InputError(f"clip not found: {args.clip}")
    robot_id = check_robot(args.robot)
    if not is_loopback(args.host):
        print(f"WARNING: serving on {args.host} over plain http: anyone who can reach this machine on "
              f"port {args.port} and sees the URL's token (on the network, or in this terminal) can "
              "drive the studio and read and write its sessions/ folder.", file=sys.stderr)
    # Listen before the solvers import: a browser spends about two seconds loading viser's own
    # page, which then overlaps the imports and the first clip's load.
    from studio.server import open_server

    server = open_server(args.host, args.port, token)
    try:
        from studio.app import Studio
    except BaseException:
        server.stop()
        raise
    studio = Studio(host=args.host, port=args.port, session_path=args.session, clip_path=args.clip,
                    robot_id=robot_id, server=server)
    print(f"sts-studio: serving on {studio_url(args.host, studio.server.get_port(), token)} "
          f"(up in {studio.startup_s:.2f} s; Ctrl-C to stop)", file=sys.stderr, flush=True)
    studio.serve_forever()
    return None
