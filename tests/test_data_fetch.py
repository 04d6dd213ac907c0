"""`sts-studio data`: the registry matches the shared recordings, fetch keeps only files whose
sha256 is registered, and a corrupted source is refused. Runs against local copies, never the network."""
from __future__ import annotations

import functools
import hashlib
import http.server
import json
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from solvers import data_registry as registry
from solvers.errors import InputError

ROOT = Path(__file__).resolve().parents[1]


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture()
def http_mirror(real_data):
    """``real_data`` served over http on a free local port, as a mirror's base URL."""
    handler = functools.partial(_QuietHandler, directory=str(real_data))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args: object) -> None:
        pass


def test_the_registry_holds_the_shared_recordings_with_their_hashes(real_data):
    registered = {f.name: f for r in registry.RECORDINGS.values() for f in r.files}
    on_disk = {p.name for p in real_data.iterdir() if p.suffix in (".c3d", ".trc", ".mot")}
    assert set(registered) == on_disk
    for name, file in registered.items():
        assert sha256(real_data / name) == file.sha256, name
        assert (real_data / name).stat().st_size == file.size_bytes, name
        # A pinned source: a full commit hash in every URL, never a branch.
        assert any(len(part) == 40 and all(c in "0123456789abcdef" for c in part)
                   for part in file.url.split("/")), file.url


def test_fetch_over_http_writes_the_registered_bytes_and_reuses_them(real_data, http_mirror, tmp_path):
    recording = registry.RECORDINGS["s4_STS1"]
    paths = registry.fetch(recording, tmp_path, base_url=http_mirror)
    assert [p.name for p in paths] == ["s4_STS1.trc", "s4_STS1.mot"]
    for path in paths:
        assert path.read_bytes() == (real_data / path.name).read_bytes()
        assert registry.is_cached(next(f for f in recording.files if f.name == path.name), tmp_path)
    # A second fetch finds the files by hash and downloads nothing: the mirror may be gone.
    again = registry.fetch(recording, tmp_path, base_url="http://127.0.0.1:9/nothing-listens-here")
    assert again == paths


def test_a_corrupted_source_file_is_refused_by_hash_and_not_kept(real_data, tmp_path):
    mirror = tmp_path / "mirror"
    mirror.mkdir()
    data = bytearray((real_data / "vaila_sts_rise.c3d").read_bytes())
    data[5000] ^= 0xFF
    (mirror / "vaila_sts_rise.c3d").write_bytes(bytes(data))
    cache = tmp_path / "cache"
    with pytest.raises(InputError, match=r"vaila_sts_rise\.c3d .* is not the registered file: its sha256 "
                                         r"differs from 245c4e0f"):
        registry.fetch(registry.RECORDINGS["vaila_sts_rise"], cache, base_url=mirror.as_uri())
    assert not (cache / "vaila_sts_rise.c3d").exists()
    assert not any(cache.iterdir())  # no temporary file left behind either


def test_a_corrupted_cached_file_is_fetched_again(real_data, tmp_path):
    cache = tmp_path / "cache"
    cache.mkdir()
    (cache / "labval_static.trc").write_text("not the recording")
    file = registry.RECORDINGS["labval_static"].files[0]
    assert not registry.is_cached(file, cache)
    registry.fetch(registry.RECORDINGS["labval_static"], cache, base_url=real_data.as_uri())
    assert sha256(cache / "labval_static.trc") == file.sha256


def test_unknown_names_are_refused_with_the_choices():
    with pytest.raises(InputError, match=r"unknown recording\(s\) \['nope'\]; choose from all, vaila_sts_rise"):
        registry.recordings_named(["nope"])
    assert len(registry.recordings_named(["all"])) == len(registry.RECORDINGS)


def test_the_cli_fetches_lists_and_locates_the_cache(real_data, tmp_path):
    cache = tmp_path / "cache"

    def cli(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "studio", "data", *args, "--dir", str(cache)],
                              cwd=ROOT, capture_output=True, text=True, timeout=120)

    fetched = cli("fetch", "labval_static", "s4_squats1", "--base-url", real_data.as_uri(), "--json")
    assert fetched.returncode == 0, fetched.stderr
    result = json.loads(fetched.stdout.splitlines()[-1])
    assert sorted(Path(f).name for f in result["files"]) == ["labval_static.trc", "s4_squats1.mot",
                                                             "s4_squats1.trc"]
    listed = json.loads(cli("list", "--json").stdout.splitlines()[-1])
    cached = {r["name"] for r in listed["recordings"] if r["cached"]}
    assert cached == {"labval_static", "s4_squats1"}
    assert cli("path").stdout.strip() == str(cache)
    bad = cli("fetch", "no_such_recording")
    assert bad.returncode == 2 and "unknown recording" in bad.stderr


def test_the_cache_folder_follows_its_variable(tmp_path, monkeypatch):
    monkeypatch.setenv(registry.CACHE_ENV, str(tmp_path / "mine"))
    assert registry.cache_dir() == tmp_path / "mine"
    monkeypatch.delenv(registry.CACHE_ENV)
    assert registry.cache_dir().name == "recordings" and "sts-studio" in str(registry.cache_dir())


def test_no_recording_is_copied_into_the_repository():
    registered = {f.sha256 for r in registry.RECORDINGS.values() for f in r.files}
    tracked = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, text=True,
                             check=True).stdout.split("\0")
    for name in tracked:
        path = ROOT / name
        if path.suffix in (".c3d", ".trc", ".mot") and path.is_file():
            assert sha256(path) not in registered, f"{name} is a copy of a public recording"

