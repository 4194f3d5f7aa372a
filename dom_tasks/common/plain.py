"""Config values as plain Python containers: what YAML and JSON write and read back."""

from __future__ import annotations

from typing import Any


def plain(value: Any) -> Any:
    """``value`` with every mapping (dict, OmegaConf ``DictConfig``) turned into a ``dict`` with ``str`` keys
    and every other non-string iterable (tuple, list, ``ListConfig``) into a ``list``, recursively; scalars
    unchanged. So a config compares equal to its JSON / YAML round trip."""
    if isinstance(value, dict) or hasattr(value, "items"):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)) or (hasattr(value, "__iter__") and not isinstance(value, (str, bytes))):
        return [plain(v) for v in value]
    return value
