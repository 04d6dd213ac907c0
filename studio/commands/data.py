"""`sts-studio data`: the public recordings the docs use, fetched into the user's cache."""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from studio.cli import add_json_flag

EPILOG = """\
Each file comes from its source repository at a pinned commit and is kept only if its sha256 is
the registered one (solvers/data_registry.py). The cache is $STS_STUDIO_DATA_DIR if set, else
the platform's user cache (~/.cache/sts-studio/recordings on Linux). With --json each action prints
one JSON object as the last line of stdout.

examples:
  sts-studio data list
  sts-studio data fetch s4_STS1
  sts-studio data fetch all
  sts-studio batch "$(sts-studio data path)" assets/clips --json
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("data", help="list or fetch the public recordings the docs use",
                       description="List, fetch or locate the public real recordings.",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    actions = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    listing = actions.add_parser("list", help="the recordings, their files, licences and whether cached")
    add_json_flag(listing)
    fetch = actions.add_parser("fetch", help="download recordings (checked by sha256) into the cache")
    fetch.add_argument("names", nargs="+", metavar="NAME", help="recording names (see `data list`), or all")
    fetch.add_argument("--base-url", default=None, metavar="URL",
                       help="a mirror holding the files under their cache names (file:// or http), "
                            "instead of each file's pinned source")
    add_json_flag(fetch)
    where = actions.add_parser("path", help="print the cache folder")
    add_json_flag(where)
    for action in (listing, fetch, where):
        action.add_argument("--dir", default=None, metavar="DIR",
                            help="the cache folder (default: $STS_STUDIO_DATA_DIR, else the user cache)")
        action.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict[str, Any] | None:
    from solvers import data_registry as registry

    folder = Path(args.dir).expanduser() if args.dir else registry.cache_dir()
    if args.action == "path":
        if args.json:
            return {"folder": str(folder)}
        print(folder)
        return None
    if args.action == "list":
        rows = [{"name": r.name, "what": r.what, "licence": r.licence,
                 "files": [f.name for f in r.files],
                 "size_mb": round(sum(f.size_bytes for f in r.files) / 1e6, 2),
                 "cached": all(registry.is_cached(f, folder) for f in r.files),
                 "sources": [f.url for f in r.files]} for r in registry.RECORDINGS.values()]
        if not args.json:
            for row in rows:
                mark = "cached" if row["cached"] else "      "
                print(f"{row['name']:30s} {mark} {row['size_mb']:5.2f} MB  {row['what']} [{row['licence']}]")
            print(f"cache: {folder}")
            return None
        return {"folder": str(folder), "recordings": rows}
    files: list[str] = []
    for recording in registry.recordings_named(args.names):
        files += [str(p) for p in registry.fetch(recording, folder, base_url=args.base_url)]
    if not args.json:
        print("\n".join(files))
        return None
    return {"folder": str(folder), "files": files}
