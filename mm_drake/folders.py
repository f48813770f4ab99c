"""Output folders: refused before anything runs when they cannot be made or written."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

STAGING_ROOM = 24
"""Characters a folder name leaves for the staging sibling's prefix and suffix."""


def check_output_folder(out_dir, what: str = "out") -> Path:
    """Refuses an output folder that cannot be made or written: an empty name, a name too
    long for the file system, an existing file, or a folder whose nearest existing ancestor
    is a file or not writable. Returns it as a Path.

    Raises:
      TypeError: if ``out_dir`` is not a str or Path.
      ValueError: starting with ``what`` (the option or argument) and the folder.
    """
    if not isinstance(out_dir, str | os.PathLike):
        raise TypeError(f"{what}: must be a folder path (str or Path), got {out_dir!r}")
    text = os.fspath(out_dir)
    if not isinstance(text, str) or not text.strip():
        raise ValueError(f"{what}: must be a folder name, got {text!r}")
    if "\0" in text:
        raise ValueError(f"{what} {text!r}: a folder name may not hold a NUL character")
    path = Path(text)
    longest = max(len(part.encode()) for part in path.parts)
    limit = os.pathconf("/", "PC_NAME_MAX") - STAGING_ROOM
    if longest > limit:
        raise ValueError(f"{what} {text[:40]}...: a name in it is {longest} bytes, at most {limit}")
    if path.exists() and not path.is_dir():
        raise ValueError(f"{what} {text}: exists and is not a folder")
    ancestor = path.absolute()
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ValueError(f"{what} {text}: {ancestor} is a file, not a folder")
    writable_dir = path.parent.absolute() if path.exists() else ancestor
    if not _writable(writable_dir):
        raise ValueError(f"{what} {text}: cannot write in {writable_dir} (permission denied)")
    return path


def _writable(folder: Path) -> bool:
    """True if a file can be created in ``folder`` (tried, so it holds for root too)."""
    try:
        with tempfile.TemporaryFile(dir=folder):
            return True
    except OSError:
        return False
