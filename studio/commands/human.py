"""`sts-studio human`: not implemented yet."""
from __future__ import annotations

import argparse
from typing import Any

from solvers.errors import InputError
from studio.cli import add_json_flag


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("human", help="(not implemented yet)")
    add_json_flag(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict[str, Any]:
    raise InputError("'human' is not implemented yet")
