"""`sts-studio sessions`: check a session file, or regenerate the example sessions."""
from __future__ import annotations

import argparse
import sys
from typing import Any

from studio.cli import add_json_flag
from studio.commands._common import Progress, resolve_input_path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sessions",
        help="check a session file, or regenerate sessions/example_*.json",
        description="--check loads and validates a session (and says whether its saved results "
        "can be used); --write-examples retargets and simulates the built-in clips with default "
        "settings and writes sessions/example_<style>.json.",
        epilog="examples:\n"
        "  sts-studio sessions --check sessions/example_natural.json\n"
        "  sts-studio sessions --write-examples",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--check", metavar="SESSION", default=None, help="load and validate a session file")
    p.add_argument("--write-examples", action="store_true",
                   help="retarget the built-in clips and write sessions/example_*.json")
    add_json_flag(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict[str, Any]:
    from solvers.errors import InputError

    if not args.check and not args.write_examples:
        raise InputError("nothing to do: give --check SESSION or --write-examples")
    out: dict[str, Any] = {}
    if args.write_examples:
        from solvers.session.rerun import write_example_sessions

        bars: list[Progress] = []

        def bar(desc: str) -> Progress:
            # One bar at a time: the step before this one has finished.
            for b in bars:
                b.close()
            bars.append(Progress(desc))
            return bars[-1]

        try:
            out["written"] = [str(p) for p in write_example_sessions(progress_factory=bar)]
        finally:
            for b in bars:
                b.close()
    if args.check:
        from solvers.session.files import load_session

        session = load_session(resolve_input_path(args.check, "session"))
        for warning in session.warnings:
            print(f"warning: {warning}", file=sys.stderr)
        out["checked"] = str(args.check)
        out["results"] = "needs recompute" if session.needs_recompute else "loaded"
        out["warnings"] = list(session.warnings)
    return out
