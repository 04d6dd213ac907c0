"""`sts-studio serve`: the studio in the browser (also what `sts-studio` with no arguments runs)."""
from __future__ import annotations

import argparse
import ipaddress
import logging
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
        "  sts-studio serve --host 0.0.0.0      # reachable from other machines (prints a warning)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("session", nargs="?", type=Path, default=None, help="a session .json to open")
    p.add_argument("--clip", type=Path, default=None, help="a .c3d/.trc to open instead of the natural clip")
    p.add_argument("--robot", default=None, metavar="ID",
                   help="robot to open the studio on (default: cb; a SESSION opens on the robot it "
                   "was made on); the Robot tab's picker switches later")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default: %(default)s, loopback only)")
    p.add_argument("--port", type=int, default=8080, help="port (default: %(default)s)")
    add_json_flag(p)
    p.set_defaults(func=run)


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_robot(robot_id: str | None) -> str:
    """The robot to start on; an unknown id is one line that lists the known ones."""
    from solvers.robot.description import DEFAULT_ROBOT, ROBOTS

    if robot_id is None:
        return DEFAULT_ROBOT
    if robot_id not in ROBOTS:
        raise InputError(f"--robot {robot_id!r}: unknown robot; known robots: {', '.join(sorted(ROBOTS))}")
    return robot_id


def run(args: argparse.Namespace) -> dict[str, Any] | None:
    if not 0 < args.port < 65536:
        raise InputError(f"--port {args.port}: expected 1..65535")
    if args.session is not None and not args.session.is_file():
        raise InputError(f"session file not found: {args.session}")
    if args.clip is not None and not args.clip.is_file():
        raise InputError(f"clip not found: {args.clip}")
    robot_id = check_robot(args.robot)
    if not is_loopback(args.host):
        print(f"WARNING: serving on {args.host}: anyone who can reach this machine on port {args.port} "
              "can drive the studio and read and write its sessions/ folder.", file=sys.stderr)
    # Listen before the solvers import: a browser spends about two seconds loading viser's own
    # page, which then overlaps the imports and the first clip's load.
    from studio.server import open_server

    server = open_server(args.host, args.port)
    try:
        from studio.app import Studio
    except BaseException:
        server.stop()
        raise
    studio = Studio(host=args.host, port=args.port, session_path=args.session, clip_path=args.clip,
                    robot_id=robot_id, server=server)
    url_host = "127.0.0.1" if args.host in ("0.0.0.0", "::") else args.host
    print(f"sts-studio: serving on http://{url_host}:{studio.server.get_port()} "
          f"(up in {studio.startup_s:.2f} s; Ctrl-C to stop)", file=sys.stderr, flush=True)
    studio.serve_forever()
    return None
