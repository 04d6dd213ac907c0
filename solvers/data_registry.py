"""The public recordings the docs use: each file's source at a pinned commit and its sha256.

``fetch`` downloads a recording into the user's cache with pooch and keeps it only if its hash
matches, so a command in the docs reads the same bytes everywhere. The recordings are other
people's (their licences are listed with them); the project never ships a copy.
"""
from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import unquote, urlparse

from solvers.errors import InputError

# Where a fetch writes unless told otherwise: the platform's user cache (~/.cache/sts-studio/recordings
# on Linux), or this variable's folder.
CACHE_ENV = "STS_STUDIO_DATA_DIR"


@dataclass(frozen=True)
class RemoteFile:
    """One file of a recording: its name in the cache, where it comes from, and its hash."""

    name: str
    url: str
    sha256: str
    size_bytes: int


@dataclass(frozen=True)
class Recording:
    name: str
    what: str
    licence: str
    files: tuple[RemoteFile, ...]


def _github(repo: str, commit: str, path: str) -> str:
    return f"https://raw.githubusercontent.com/{repo}/{commit}/{path}"


_ADDB = ("keenon/AddBiomechanics", "6722a05809da1811c761d4da0b01f8214fad8063")
_NIMBLE = ("keenon/nimblephysics", "c405b056fc35068027e03e0c384e84e12870b475")
_ADDB_LICENCE = "GPL-3.0, data-sharing agreement"
_NIMBLE_LICENCE = "BSD-style"

RECORDINGS: dict[str, Recording] = {r.name: r for r in (
    Recording("vaila_sts_rise", "one sit-to-stand of a child, Vicon, one plate under the feet",
              "AGPL-3.0", (RemoteFile(
                  "vaila_sts_rise.c3d",
                  _github("vaila-multimodaltoolbox/vaila", "4f44811fe80955b946781a25327eda612cc1fe1c",
                          "tests/C3D_to_CSV/C3D_to_CSV_01.c3d"),
                  "245c4e0f8cd80033b36a1016dc70d9609bdc6ba431523818817b1c459c80ec0c", 2123584),)),
    Recording("labval_sts_5cycles", "OpenCap LabValidation (Uhlrich et al. 2023): five sit-stand-sit cycles, markers only", _ADDB_LICENCE,
              (RemoteFile("labval_sts_5cycles.trc", _github(*_ADDB, "paper_data/Expert1/STS1.trc"),
                          "acbfb40320fe5145c66c8c04e840d4cc7bcc2d7cec01fe56718e0afb0bddf899", 2347645),)),
    Recording("labval_sts_asym_5cycles", "the same person, five asymmetric cycles", _ADDB_LICENCE,
              (RemoteFile("labval_sts_asym_5cycles.trc", _github(*_ADDB, "paper_data/Expert1/STSAsym1.trc"),
                          "00e794266bd02e8cfa03973d0af801bdcf2d9499e6f54bb8729ffaf84c7ab1cb", 2289143),)),
    Recording("labval_static", "the same person's static trial (a negative case)", _ADDB_LICENCE,
              (RemoteFile("labval_static.trc", _github(*_ADDB, "paper_data/Expert1/static1.trc"),
                          "0565c85d75bcf759bac239160b66c4f39769320f0d81b3ce5e02204c6a2d83c0", 473866),)),
    Recording("s4_STS1", "LabValidation subject 4: five cycles, markers and feet plates (.mot)", _NIMBLE_LICENCE, (
        RemoteFile("s4_STS1.trc", _github(*_NIMBLE, "data/grf/Subject4/MarkerData/STS1.trc"),
                   "61db3f6b731190eae3c583370192cc9087ddfe89623a2307351eafe6f963570a", 2060807),
        RemoteFile("s4_STS1.mot", _github(*_NIMBLE, "data/grf/Subject4/ID/STS1_grf.mot"),
                   "3cfbcbd626c2ef3ba82c9b06ee0c3b3b7bf06f2792863e1a1befc47706c83cf2", 188727))),
    Recording("s4_squats1", "the same person's five squats (a negative case)", _NIMBLE_LICENCE, (
        RemoteFile("s4_squats1.trc", _github(*_NIMBLE, "data/grf/Subject4/MarkerData/squats1.trc"),
                   "85c05feb566f666641415188873a078c238203252462a9f774ebc3f3075366f2", 1980271),
        RemoteFile("s4_squats1.mot", _github(*_NIMBLE, "data/grf/Subject4/ID/squats1_grf.mot"),
                   "7a8490e31f1cbae762d68fbb3ec192a35d69c5ee651f44327b0ab5cba779e8fc", 202262))),
    Recording("qualisys_walk_2plates", "walking, Qualisys, two plates (a negative case)", "GPL-3.0",
              (RemoteFile("qualisys_walk_2plates.c3d",
                          _github("pyomeca/ezc3d-testFiles", "e40a8f8e84769dfe397404d3d8522aa69ba8fb02",
                                  "Qualisys.c3d"),
                          "f0b18ab990203b57a43ee0db44dd3424890be6424dea06e55d8618e09a87979c", 1252352),)),
    Recording("c3dorg_sample01_walk_2plates", "walking, c3d.org sample 01 (a negative case)",
              "public c3d.org sample",
              (RemoteFile("c3dorg_sample01_walk_2plates.c3d",
                          _github("Biomechanical-ToolKit/BTKData", "6aee093370ded0b6d649b36f75664c0e7a78d0a2",
                                  "Input/C3DSamples/c3d.org/sample01/Eb015pi.c3d"),
                          "f785cd5ef172aec238327291dc0389ab1ab28e4bf79c69be6edbde188f8b19e6", 156672),)),
)}
ALL = "all"


def cache_dir() -> Path:
    """The folder fetched recordings go to: ``$STS_STUDIO_DATA_DIR``, else the user cache."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV]).expanduser()
    import pooch

    return Path(pooch.os_cache("sts-studio")) / "recordings"


def recordings_named(names: list[str]) -> list[Recording]:
    """The recordings ``names`` asks for (``all`` is every one), or an InputError naming the choices."""
    if ALL in names:
        return list(RECORDINGS.values())
    unknown = [n for n in names if n not in RECORDINGS]
    if unknown or not names:
        raise InputError(f"unknown recording(s) {unknown}; choose from {ALL}, {', '.join(RECORDINGS)}")
    return [RECORDINGS[n] for n in dict.fromkeys(names)]


def is_cached(file: RemoteFile, folder: Path) -> bool:
    """Whether ``folder`` holds the file with its registered hash."""
    import pooch

    path = folder / file.name
    return path.is_file() and pooch.file_hash(str(path)) == file.sha256


def _copy_local(url: str, output_file: str, _pooch: object) -> None:
    """A pooch downloader for ``file://`` URLs (a local mirror)."""
    source = Path(unquote(urlparse(url).path))
    if not source.is_file():
        raise InputError(f"no file {source} in the local mirror")
    with open(source, "rb") as src, open(output_file, "wb") as dst:
        shutil.copyfileobj(src, dst)


def fetch(recording: Recording, folder: Path | None = None, base_url: str | None = None) -> list[Path]:
    """Download ``recording``'s files into ``folder`` (the cache by default), each kept only if its
    sha256 is the registered one; files already there with that hash are not fetched again.

    ``base_url``: a mirror holding the files under their cache names (``file://`` or http), instead
    of each file's pinned source.
    """
    import pooch
    import requests

    folder = cache_dir() if folder is None else folder
    paths: list[Path] = []
    for file in recording.files:
        url = file.url if base_url is None else f"{base_url.rstrip('/')}/{file.name}"
        downloader = _copy_local if url.startswith("file://") else None
        try:
            path = pooch.retrieve(url, known_hash=f"sha256:{file.sha256}", fname=file.name,
                                  path=folder, downloader=downloader)
        except ValueError as exc:
            if "hash" not in str(exc).lower():
                raise
            raise InputError(
                f"{file.name} from {url} is not the registered file: its sha256 differs from "
                f"{file.sha256} (refused: the download was deleted)") from None
        except requests.exceptions.RequestException as exc:
            raise InputError(f"could not download {file.name} from {url}: {exc}") from None
        paths.append(Path(path))
    return paths


__all__ = ["ALL", "CACHE_ENV", "RECORDINGS", "Recording", "RemoteFile", "cache_dir", "fetch", "is_cached",
           "recordings_named"]
