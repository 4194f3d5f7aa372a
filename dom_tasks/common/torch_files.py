"""Reading a ``torch.save`` file without running code: ``weights_only=True``, and a bad file described in words.

``torch.load(..., weights_only=True)`` unpickles only tensors and plain containers (dict, list, tuple, str,
numbers, None), so a crafted file cannot run code; what it raises on a file that is not such a one is a long
``UnpicklingError`` or ``RuntimeError``. :func:`load_tensors` turns that into a short description for the
caller's error, which names the file and what was expected.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch


def load_tensors(path: Path, refuse: Callable[[str], Exception], map_location: str | torch.device = "cpu") -> Any:
    """``torch.load(path, weights_only=True)``; ``FileNotFoundError`` if ``path`` is not a file, else
    ``refuse(found)`` raised for an empty file, one holding other objects (a class or function to rebuild: e.g. a
    pickled model) or bytes that torch cannot read (garbage, truncated), ``found`` saying which."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no file at {path}")
    size = path.stat().st_size
    if size == 0:
        raise refuse("an empty file (0 bytes)")
    try:
        return torch.load(path, map_location=map_location, weights_only=True)
    except Exception as err:  # UnpicklingError (objects, garbage), RuntimeError (truncated zip), EOFError, ...
        if "Unsupported global" in str(err):
            raise refuse("a torch file holding objects other than tensors and plain containers (loading it would "
                         "run code)") from None
        raise refuse(f"{size} bytes that torch.load cannot read ({type(err).__name__}), starting "
                     f"{_head(path)}") from None


def _head(path: Path, count: int = 16) -> str:
    with path.open("rb") as f:
        return repr(f.read(count))
