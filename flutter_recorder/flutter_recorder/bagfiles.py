"""Locating the parts of a bag folder: metadata.yaml and its MCAP storage file."""

from __future__ import annotations

import struct
from pathlib import Path
from typing import NamedTuple

import yaml

from .errors import BagNotFoundError, InvalidBagError
from .metadata import METADATA_FILE

__all__ = ['DAMAGED_FILE_ERRORS', 'ORIGINAL_SUFFIX', 'BagFiles', 'locate']

#: Suffix of the untouched original MCAP file kept by the recover command.
ORIGINAL_SUFFIX = '.orig'
#: What rosbags' MCAP reader raises, beyond its own errors, on a damaged file: on a length field
#: it allocates what the field says (OverflowError, MemoryError), and a record shorter than its
#: fields is a struct.error. One 0xff byte at 1.2 % of a bag's positions (found by fuzzing).
DAMAGED_FILE_ERRORS: tuple[type[Exception], ...] = (OverflowError, MemoryError, struct.error)


class BagFiles(NamedTuple):
    """The files of a bag folder."""

    folder: Path
    storage: Path
    metadata: Path | None  # None when metadata.yaml is missing


def locate(path: Path | str) -> BagFiles:
    """Return the storage file and metadata of the bag folder ``path``.

    The storage file is the one ``metadata.yaml`` names or, without (usable) metadata, the
    only ``*.mcap`` file in the folder.

    Raises:
        BagNotFoundError: No such folder, or no MCAP file in it.
        InvalidBagError: Several MCAP files and no metadata to choose.

    """
    folder = Path(path)
    if not folder.is_dir():
        kind = 'is not a folder' if folder.exists() else 'does not exist'
        msg = f'bag {folder} {kind} (a rosbag2 bag is a folder with metadata.yaml)'
        raise BagNotFoundError(msg)
    meta = folder / METADATA_FILE
    if meta.is_file():
        try:
            info = yaml.safe_load(meta.read_text(encoding='utf-8'))
            files = info['rosbag2_bagfile_information']['relative_file_paths']
            storage = folder / Path(files[0]).name
        except (yaml.YAMLError, KeyError, TypeError, IndexError, OSError, UnicodeDecodeError):
            # UnicodeDecodeError: a damaged metadata.yaml (one flipped byte; found by fuzzing)
            storage = None
        if storage is not None and storage.is_file():
            return BagFiles(folder, storage, meta)
    candidates = sorted(folder.glob('*.mcap'))
    if not candidates:
        msg = f'no MCAP file in {folder}'
        raise BagNotFoundError(msg)
    if len(candidates) > 1:
        names = ', '.join(c.name for c in candidates)
        msg = f'several MCAP files in {folder} ({names}) and no metadata.yaml naming one'
        raise InvalidBagError(msg)
    return BagFiles(folder, candidates[0], meta if meta.is_file() else None)
