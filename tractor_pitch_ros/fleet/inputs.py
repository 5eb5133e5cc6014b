"""
The recordings of a batch: found from the command line's inputs, each with its config.

An input is a recording (a bag folder with ``metadata.yaml``, or a ``.mcap``/``.db3``
storage file), a folder searched recursively for recordings (a bag folder is one recording:
its storage files are not searched again), or a text file listing inputs one per line
(``#`` starts a comment; relative entries are relative to the list's folder).

A recording's configuration is the first ``config.yaml`` found in the bag folder itself, then
in the folder that holds the recording; otherwise ``--config``; otherwise the shipped paper
tractor. ``config_sha256`` is the SHA-256 of the bytes of the file used, so a changed config
is a different analysis.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Optional, Sequence

from tractor_pitch_ros.bag.reader import STORAGE_SUFFIXES
from tractor_pitch_ros.config import shipped_config_path
from tractor_pitch_ros.core.errors import ParameterError, TractorPitchError

BESIDE_CONFIG = 'config.yaml'
"""Name of the per-recording configuration file (it wins over ``--config``)."""


class InputsError(TractorPitchError, FileNotFoundError):
    """An input of the batch does not exist or holds no recording."""


@dataclass(frozen=True)
class Recording:
    """One recording of the batch and the configuration it is analysed with."""

    path: Path
    """Absolute path of the bag folder or storage file."""
    relative: str
    """Its path relative to the input it was found through (POSIX separators)."""
    name: str
    """Unique folder name of its results under ``DIR/runs``."""
    config: Optional[Path]
    """Absolute path of its parameter file; None: the shipped paper tractor."""
    config_sha256: str
    """SHA-256 (hex) of the parameter file's bytes (the shipped file's when None)."""


def _is_bag_folder(path: Path) -> bool:
    return path.is_dir() and (path / 'metadata.yaml').is_file()


def _is_storage_file(path: Path) -> bool:
    return path.is_file() and path.suffix in STORAGE_SUFFIXES


def _search(folder: Path) -> Iterator[Path]:
    """Yield the recordings under ``folder`` in sorted order (not inside bag folders)."""
    for root, dirs, files in os.walk(folder, followlinks=True):
        here = Path(root)
        if (here / 'metadata.yaml').is_file():
            dirs[:] = []
            yield here
            continue
        dirs[:] = sorted(d for d in dirs if not d.startswith('.'))
        for name in sorted(files):
            if Path(name).suffix in STORAGE_SUFFIXES:
                yield here / name


def _list_entries(listing: Path) -> list[Path]:
    try:
        lines = listing.read_text(encoding='utf-8').splitlines()
    except (OSError, UnicodeDecodeError) as err:
        raise InputsError(f'cannot read the list of recordings {listing}: {err}') from err
    entries = [line.split('#', 1)[0].strip() for line in lines]
    return [listing.parent / e if not Path(e).is_absolute() else Path(e) for e in entries if e]


def _expand(path: Path, relative_to: Path, seen_lists: frozenset[Path]
            ) -> Iterator[tuple[Path, str]]:
    """Yield (recording, path relative to its input) for one input."""
    if not path.exists():
        raise InputsError(f'input {path}: no such file or directory')
    if _is_bag_folder(path) or _is_storage_file(path):
        yield path, os.path.relpath(path, relative_to)
    elif path.is_dir():
        for found in _search(path):
            yield found, found.relative_to(path).as_posix()
    else:
        resolved = path.resolve()
        if resolved in seen_lists:
            raise InputsError(f'list {path} includes itself')
        for entry in _list_entries(path):
            yield from _expand(entry, path.parent, seen_lists | {resolved})


def _config_of(recording: Path, default: Optional[Path]) -> Optional[Path]:
    candidates = [recording / BESIDE_CONFIG] if recording.is_dir() else []
    candidates.append(recording.parent / BESIDE_CONFIG)
    return next((c for c in candidates if c.is_file()), default)


def file_sha256(path: Optional[Path]) -> str:
    """SHA-256 (hex) of a parameter file's bytes; None: the shipped paper tractor's."""
    path = shipped_config_path() if path is None else path
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError as err:
        raise ParameterError(f'cannot read parameter file {path}: {err.strerror}') from err


def run_name(relative: str) -> str:
    """Folder name of a recording's results: its relative path with ``/`` as ``__``."""
    parts = [p for p in Path(relative).parts if p not in ('.', '..', '/')]
    return '__'.join(parts) or 'recording'


def find_recordings(inputs: Sequence[Path], config: Optional[Path] = None,
                    exclude: Optional[Path] = None) -> list[Recording]:
    """
    Every recording of ``inputs`` once (first occurrence wins), with its config and run name.

    ``exclude`` (the output folder) is never searched. Raises :class:`InputsError` for a
    missing input or when no input holds a recording.
    """
    default = config.resolve() if config is not None else None
    excluded = exclude.resolve() if exclude is not None else None
    recordings: list[Recording] = []
    seen: set[Path] = set()
    names: set[str] = set()
    hashes: dict[Optional[Path], str] = {}
    for item in inputs:
        base = item.parent if (_is_bag_folder(item) or _is_storage_file(item)) else item
        for path, relative in _expand(item, base, frozenset()):
            path = path.resolve()
            if path in seen or (excluded is not None and excluded in path.parents):
                continue
            seen.add(path)
            name = stem = run_name(relative)
            count = 1
            while name in names:
                count += 1
                name = f'{stem}-{count}'
            names.add(name)
            chosen = _config_of(path, default)
            if chosen not in hashes:
                hashes[chosen] = file_sha256(chosen)
            recordings.append(Recording(path, relative, name, chosen, hashes[chosen]))
    if not recordings:
        raise InputsError(f'no recording (bag folder with metadata.yaml, .mcap or .db3 file) '
                          f'in {", ".join(str(i) for i in inputs)}')
    return recordings
