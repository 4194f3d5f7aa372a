"""Reading an ``.npz`` file of plain arrays, a bad one named: what dom's data loaders share.

``np.load(..., allow_pickle=False)`` never unpickles (an array of Python objects, or a pickle under an ``.npz``
name, raises instead of running code); what it raises on a file that is not an archive of plain arrays is a bare
``BadZipFile``, ``EOFError`` or ``ValueError`` that does not name the file. :func:`read_arrays` names it, says what
is wrong and what was expected.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def read_arrays(path: str | Path, required: tuple[str, ...] = (), expected: str = "") -> dict[str, np.ndarray]:
    """Every array of the ``.npz`` at ``path``, loaded with ``allow_pickle=False``.

    Raises ``FileNotFoundError`` if there is no file, ``ValueError`` naming it if it does not load as an archive of
    plain arrays (truncated, not an archive, holding pickled objects) or lacks a ``required`` array; ``expected``
    (e.g. ``"a dataset written by CloudDataset.save"``) ends the message.
    """
    path = Path(path)
    tail = f"; expected {expected}" if expected else ""
    if not path.is_file():
        raise FileNotFoundError(f"no file at {path}{tail}")
    try:
        loaded = np.load(path, allow_pickle=False)
        if not isinstance(loaded, np.lib.npyio.NpzFile):
            raise ValueError(f"a single .npy array {loaded.dtype}{loaded.shape}, not an archive")
        with loaded as archive:
            arrays = {name: archive[name] for name in archive.files}
    except Exception as err:  # zipfile.BadZipFile, EOFError, ValueError (pickled objects), OSError, zlib.error, ...
        found = "pickled Python objects, which dom never loads" if "pickle" in str(err) else \
            f"{type(err).__name__}: {err}"
        raise ValueError(f"{path} does not load as an .npz archive of plain arrays ({found}){tail}") from None
    missing = [name for name in required if name not in arrays]
    if missing:
        raise ValueError(f"{path} lacks {', '.join(missing)} (it holds {sorted(arrays)}){tail}")
    return arrays
