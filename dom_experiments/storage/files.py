"""Writing result files so that nothing is half-written, and reading them so that a bad one is named.

Each write is atomic (:func:`dom_tasks.common.atomic_files.write_atomically`: a unique temporary file beside the
target, fsync, renamed over it, the directory synced): a killed run, or a reader at any moment, sees the old file
or the new one, never part of one. Readers raise ``ValueError`` naming the file and what is wrong with it.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from dom_tasks.common.atomic_files import write_atomically


def write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    write_bytes(path, text.encode())


def write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    write_atomically(path, lambda file: file.write(data))


def write_json(path: Path, value: Any) -> None:
    """Write ``value`` as indented JSON to ``path`` atomically."""
    write_text(path, json.dumps(value, indent=2))


def write_npz(path: Path, arrays: Mapping[str, np.ndarray]) -> None:
    """Write ``arrays`` compressed to ``path`` (``.npz``) atomically."""
    write_atomically(path, lambda file: np.savez_compressed(file, **arrays))


def read_json(path: Path, required: tuple[str, ...] = ()) -> Any:
    """Read a JSON file; ``ValueError`` naming it if it does not parse, or if ``required`` keys are asked for and
    it is not an object holding all of them."""
    try:
        value = json.loads(Path(path).read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{path} is not valid JSON ({err}): it was not written by dom (dom writes atomically); "
                         "move it away to recompute it") from None
    require_keys(path, value, required)
    return value


def require_keys(path: Path, value: Any, required: tuple[str, ...]) -> None:
    """``ValueError`` naming ``path`` unless ``value`` (read from it) is a JSON object holding every key of
    ``required``."""
    missing = [key for key in required if not isinstance(value, dict) or key not in value]
    if missing:
        raise ValueError(f"{path} lacks {', '.join(missing)} (it holds {_describe(value)}): it was not written "
                         "by dom; move it away to recompute it")


def read_npz(path: Path, required: tuple[str, ...] = ()) -> dict[str, np.ndarray]:
    """Every array of an ``.npz`` file, loaded (no pickled objects: ``allow_pickle=False``); ``ValueError`` naming the
    file if it does not load (truncated, not an archive, holding objects) or lacks a ``required`` array."""
    try:
        with np.load(path, allow_pickle=False) as archive:
            arrays = {name: archive[name] for name in archive.files}
    except FileNotFoundError:
        raise
    except Exception as err:  # zipfile.BadZipFile, EOFError, ValueError (objects), OSError, zlib.error, ...
        raise ValueError(f"{path} does not load as an .npz archive of arrays ({type(err).__name__}: {err}); move it "
                         "away to recompute it") from None
    missing = [name for name in required if name not in arrays]
    if missing:
        raise ValueError(f"{path} lacks the array(s) {', '.join(missing)}; move it away to recompute it")
    return arrays


def _describe(value: Any) -> str:
    if isinstance(value, dict):
        return f"the keys {sorted(value)}" if value else "an empty object"
    return f"a JSON {type(value).__name__}"
