"""Writing a file so that nothing is half-written: what every layer's savers share (results, checkpoints,
datasets).

:func:`write_atomically` writes to a temporary file of its own (a unique name beside the target, so concurrent
writers never share one), flushes it to disk (``fsync``) and renames it over the target with ``os.replace``
(atomic on POSIX): a killed process, or a reader at any moment, sees the old file or the new one, never part of
one. The directory is synced too, so the rename survives a crash of the machine.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

_UMASK = os.umask(0o022)
os.umask(_UMASK)  # read once, at import: the mode a plain open() would give (mkstemp's own is 0600)
FILE_MODE = 0o666 & ~_UMASK
"""The permissions of a written file: what ``open()`` would give under this process's umask."""


def write_atomically(path: str | Path, write: Callable[[IO[bytes]], Any]) -> Path:
    """Write ``path`` through ``write(file)`` (a binary file open for writing: ``torch.save(obj, file)``,
    ``np.savez(file, ...)``, ``file.write(data)``) atomically; returns ``path``. The temporary file is removed if
    anything fails, leaving what was at ``path`` before."""
    path = Path(path)
    descriptor, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(descriptor, FILE_MODE)
        with os.fdopen(descriptor, "wb") as file:
            write(file)
            file.flush()
            os.fsync(file.fileno())
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    _sync_directory(path.parent)
    return path


def npz_path(path: str | Path) -> Path:
    """``path`` as ``np.savez`` names its file: ``.npz`` appended unless it ends so."""
    path = Path(path)
    return path if path.name.endswith(".npz") else path.with_name(path.name + ".npz")


def _sync_directory(directory: Path) -> None:
    try:
        descriptor = os.open(directory, os.O_RDONLY)
    except OSError:  # a platform without directory descriptors: the rename is still atomic
        return
    try:
        os.fsync(descriptor)
    except OSError:
        pass
    finally:
        os.close(descriptor)
