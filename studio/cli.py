"""The ``sts-studio`` command line.

Every subcommand lives in ``studio/commands/<name>.py`` and exposes ``register(subparsers)``. A
subcommand's handler returns a JSON-serialisable dict. With ``--json`` that dict is printed as the
last line of stdout and everything else goes to stderr. Exit codes: 0 success, 2 bad input (one-line
message), 1 internal error.
"""
from __future__ import annotations

import argparse
import importlib
import json
import logging
import os
import sys
import traceback
from typing import Any, Callable

from solvers.errors import InputError
from solvers.jsonable import to_jsonable

COMMANDS: tuple[str, ...] = (
    "serve",
    "demo",
    "build_robot",
    "human",
    "identify",
    "retarget",
    "simulate",
    "ablation",
    "batch",
    "export",
    "sessions",
    "data",
)

Handler = Callable[[argparse.Namespace], dict[str, Any]]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sts-studio",
        description="Sit-to-stand retargeting studio. With no subcommand, serves the studio.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  sts-studio                       # open the studio on the built-in clip\n"
        "  sts-studio human assets/clips/sts_natural.c3d --json\n"
        "  sts-studio retarget assets/clips/sts_natural.c3d --session sessions/tmp.json --json",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        module = importlib.import_module(f"studio.commands.{name}")
        module.register(sub)
    return parser


def add_json_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--json", action="store_true", help="print one JSON object as the last line of stdout"
    )


def emit(result: dict[str, Any], as_json: bool) -> None:
    """Print a command's result: JSON on the last stdout line, or a readable listing."""
    if as_json:
        sys.stdout.write(json.dumps(to_jsonable(result), sort_keys=False) + "\n")
        return
    for key, value in result.items():
        if isinstance(value, float):
            value = f"{value:.6g}"
        print(f"{key}: {value}")


def main(argv: list[str] | None = None) -> int:
    # Nothing here renders with MuJoCo. Without this, importing mujoco loads its GLFW backend,
    # whose version probe starts a second Python (0.07 s at every start, in every batch worker).
    os.environ.setdefault("MUJOCO_GL", "disable")
    logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stderr)
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    # `sts-studio --port 8081` means `sts-studio serve --port 8081`: serve is the default command.
    if argv and argv[0].startswith("-") and argv[0] not in ("-h", "--help"):
        argv = ["serve", *argv]
    args = parser.parse_args(argv)
    if args.command is None:
        args = parser.parse_args(["serve"])
    as_json = bool(getattr(args, "json", False))
    real_stdout = sys.stdout
    try:
        # In --json mode nothing but the final object may reach stdout.
        if as_json:
            sys.stdout = sys.stderr
        result = args.func(args)
    except InputError as exc:
        sys.stdout = real_stdout
        print(f"sts-studio {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        sys.stdout = real_stdout
        return 130
    except Exception as exc:  # noqa: BLE001 - last-resort handler of the CLI
        sys.stdout = real_stdout
        # A read-only, full or forbidden disk is the user's to fix, not a bug: one line, exit 2.
        from solvers.session.outputs import disk_error_message

        message = disk_error_message(exc) if isinstance(exc, OSError) else None
        if message is not None:
            print(f"sts-studio {args.command}: error: {message}", file=sys.stderr)
            return 2
        traceback.print_exc()
        print(f"sts-studio {args.command}: internal error (see traceback above)", file=sys.stderr)
        return 1
    sys.stdout = real_stdout
    if result is not None:
        emit(result, as_json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
