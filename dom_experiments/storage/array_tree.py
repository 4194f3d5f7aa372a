"""Trees of arrays, tensors, plain values and known dataclasses as an ``.npz`` file: the arrays as its members, the
structure as JSON beside them in the same archive, read back with ``allow_pickle=False`` (nothing in the file can
run code, and only the dataclasses the reader names can be built).

    save_tree(path, {"identity": {...}, "recording": recording})
    tree = load_tree(path, dataclasses=(PathRecording, Frame, ...))

A tree is built from ``None``, ``bool``, ``int``, ``float``, ``str``, numpy scalars and arrays (not of objects),
torch tensors (read back as CPU tensors), ``list``, ``tuple``, ``dict`` with ``str`` keys and dataclass instances
(their fields); anything else raises ``TypeError`` naming where in the tree it is.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dom_experiments.storage.files import write_npz
from dom_tasks.common.npz import read_arrays

STRUCTURE = "__structure__.json"
"""The archive member holding the tree's structure (a 0-d unicode array of JSON)."""
FORMAT = "dom.array_tree.v1"


def save_tree(path: str | Path, tree: Any) -> None:
    """Write ``tree`` to ``path`` (``.npz``, compressed, atomically); ``TypeError`` naming a value it cannot hold."""
    arrays: dict[str, np.ndarray] = {}
    structure = {"format": FORMAT, "tree": _encode(tree, arrays, "tree")}
    arrays[STRUCTURE] = np.array(json.dumps(structure))
    write_npz(Path(path), arrays)


def load_tree(path: str | Path, dataclasses: Iterable[type] = ()) -> Any:
    """The tree written by :func:`save_tree` at ``path``, its dataclasses built from ``dataclasses`` (by name);
    ``FileNotFoundError`` if there is none, ``ValueError`` naming the file if it is not one (not an archive of plain
    arrays, no structure, a dataclass not named, a missing array)."""
    path = Path(path)
    arrays = read_arrays(path, (STRUCTURE,), f"a {FORMAT} file written by dom_experiments.storage.array_tree.save_tree")
    try:
        structure = json.loads(str(arrays.pop(STRUCTURE)))
        if structure.get("format") != FORMAT:
            raise ValueError(f"format {structure.get('format')!r}")
        return _decode(structure["tree"], arrays, {cls.__name__: cls for cls in dataclasses})
    except (KeyError, TypeError, ValueError, AttributeError, json.JSONDecodeError) as err:
        raise ValueError(f"{path}: not a {FORMAT} file written by dom_experiments.storage.array_tree.save_tree "
                         f"({type(err).__name__}: {err})") from None


def _encode(value: Any, arrays: dict[str, np.ndarray], where: str) -> Any:
    """The JSON node of ``value``; its arrays go into ``arrays`` under fresh names."""
    if value is None or isinstance(value, bool | int | float | str):
        return {"value": value}
    if isinstance(value, torch.Tensor):
        return {"tensor": _store(value.detach().cpu().numpy(), arrays, where)}
    if isinstance(value, np.ndarray | np.generic):
        return {"array": _store(np.asarray(value), arrays, where), "scalar": isinstance(value, np.generic)}
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {"dataclass": type(value).__name__,
                "fields": {f.name: _encode(getattr(value, f.name), arrays, f"{where}.{f.name}")
                           for f in dataclasses.fields(value)}}
    if isinstance(value, list | tuple):
        return {type(value).__name__: [_encode(v, arrays, f"{where}[{i}]") for i, v in enumerate(value)]}
    if isinstance(value, Mapping):
        bad = [k for k in value if not isinstance(k, str)]
        if bad:
            raise TypeError(f"{where}: a mapping with keys {bad[:3]} that are not str cannot be saved")
        return {"dict": {k: _encode(v, arrays, f"{where}[{k!r}]") for k, v in value.items()}}
    raise TypeError(f"{where}: a {type(value).__name__} cannot be saved (arrays, tensors, plain values, lists, "
                    "dicts and dataclasses can)")


def _store(array: np.ndarray, arrays: dict[str, np.ndarray], where: str) -> str:
    if array.dtype.hasobject:
        raise TypeError(f"{where}: an array of Python objects cannot be saved")
    name = f"a{len(arrays)}"
    arrays[name] = array
    return name


def _decode(node: Any, arrays: Mapping[str, np.ndarray], classes: Mapping[str, type]) -> Any:
    if not isinstance(node, dict) or len(node) not in (1, 2):
        raise ValueError(f"a malformed node {str(node)[:80]}")
    if "value" in node:
        return node["value"]
    if "tensor" in node:
        return torch.from_numpy(np.array(arrays[node["tensor"]]))
    if "array" in node:
        array = arrays[node["array"]]
        return array[()] if node.get("scalar") else array
    if "dataclass" in node:
        cls = classes.get(node["dataclass"])
        if cls is None:
            raise ValueError(f"a {node['dataclass']!r}, not one of the dataclasses the reader builds {sorted(classes)}")
        return cls(**{k: _decode(v, arrays, classes) for k, v in node["fields"].items()})
    if "list" in node:
        return [_decode(v, arrays, classes) for v in node["list"]]
    if "tuple" in node:
        return tuple(_decode(v, arrays, classes) for v in node["tuple"])
    if "dict" in node:
        return {k: _decode(v, arrays, classes) for k, v in node["dict"].items()}
    raise ValueError(f"a node of unknown kind {sorted(node)}")
